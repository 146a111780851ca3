"""Self-tuning DMC: the paper's DMC (eqs 11-21) whose step response is re-estimated on line
(the future work the paper names in §6).

:class:`SelfTuningDMC` runs a :class:`~mpc.dmc.DMC` (or, with limits, a
:class:`~mpc.constrained_dmc.ConstrainedDMC`) on the model it is given and, beside it, an
:class:`identification.RecursiveARX` in the same form (increment form for an integrating
model), started from the ARX model closest to the given step response. Every
``check_every`` samples, when the estimator has learnt something since the last check, the
estimate's step response competes with the controller's on the last ``window`` samples:
the criterion is the mean squared error of the DMC predictor itself
(:func:`predictor_cost`, eq 13's disturbance held, in the form the controller uses), over
the steps ``k = 1..p`` ahead. The candidate replaces the current model only when it
predicts that window better by the fraction ``improvement``: a swap is a decision on
evidence, not on every wobble of the estimate. A swap recomputes ``G`` and the closed-form
gain ``K`` (eqs 18, 21) and rebuilds the free response from the move history
(:meth:`DMC.replace_model`); with limits it also replaces the QP's matrices in place
(:meth:`DenseQP.replace_G`, OSQP's ``update`` of the set-up problem, no new setup).

Glitches: every measurement is judged, before the estimator sees it, by the rule of the
*initial* model (:attr:`SelfTuningDMC.plausibility`; a model swapped in never widens it). A
rejected sample, or one a loop's guard replaced (``note_bad_sample()``), is a stand-in: the
controller steps on its own prediction, the estimator learns nothing from it
(``RecursiveARX.update(..., trusted=False)``), and no model is swapped in while the swap
test's record holds it. The jump bound needs a bounded command range (``u_min``/``u_max``
or ``constraints``; the bench's is 0-10 V): with the default unbounded one only the range
check of :data:`mpc.plausibility.PLAUSIBLE_RANGE_MM` applies.
"""

from __future__ import annotations

import math
import warnings
from collections import deque
from typing import Any, Mapping

import numpy as np
from numpy.typing import ArrayLike

from identification import RecursiveARX, RLSSettings, arx_from_step_response

from .._validation import MAX_SAMPLES, check_horizon, check_int_in_range, check_real
from .constrained_dmc import ConstrainedDMC
from ..constraints import Constraints
from .dmc import DMC
from ..errors import MPCTypeError, MPCValueError
from ..plausibility import Plausibility
from ..protocol import ForwardsCounts
from ..step_response import StepResponse

__all__ = ["SelfTuningDMC", "predictor_cost"]

#: Largest swap-test window and check interval (samples): ten times the 3 s default window
#: at 1 ms; the record is kept in memory and the swap test costs O(window·p).
MAX_WINDOW = 100_000


def predictor_cost(model: StepResponse, u: ArrayLike, y: ArrayLike, horizon: int, window: int) -> float:
    """Mean squared error of the DMC predictor of ``model`` on the last ``window`` origins.

    With ``y_m`` the model's output from the moves of the record (from rest at its start),
    the predictor of the controller is ``ŷ(t+k|t) = y(t) + [y_m(t+k) − y_m(t)]`` for a
    stable model (eq 13: the disturbance ``y − y_m`` held) and, for an integrating one, that
    plus ``k·[Δy(t) − Δy_m(t)]`` (the increment form: the unexplained slope held). Moves
    before the record add a constant (stable) or a constant slope (integrating) to
    ``y_m``, which both forms cancel once the model horizon has passed, so the record
    should hold ``model.N`` samples before the window.

    Parameters
    ----------
    model : StepResponse
        Step-response model (eq 11).
    u : array_like
        Commands [V]; ``u[t]`` is applied after ``y[t]`` is measured.
    y : array_like
        Measurements [mm], same length as ``u``.
    horizon : int
        Steps ahead ``k = 1..horizon`` (the DMC prediction horizon p), ``>= 1``.
    window : int
        Number of prediction origins, the last ones that have ``horizon`` samples after
        them, in ``[1, MAX_SAMPLES]``; the record needs at least ``window + horizon + 1`` samples.

    Returns
    -------
    float
        Mean of ``e_k(t)²`` over ``k`` and the origins, mm².
    """
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    horizon = check_horizon("horizon", horizon)
    window = check_int_in_range("window", window, 1, MAX_SAMPLES)
    n = y.size
    if u.shape != y.shape or u.ndim != 1 or n < window + horizon + 1:
        raise MPCValueError(f"u and y must be 1-D of the same length >= window + horizon + 1 = "
                            f"{window + horizon + 1}, got shapes {u.shape} and {y.shape}")
    du = np.diff(u, prepend=u[0])
    ym = np.convolve(du, np.concatenate([[0.0], model.extended(n)]))[:n]    # ym(t) = Σ g_i du(t-i)
    t = np.arange(n - horizon - window, n - horizon)
    k = np.arange(1, horizon + 1)[:, None]
    e = (y[t + k] - y[t]) - (ym[t + k] - ym[t])
    if model.integrating:
        e -= k * ((y[t] - y[t - 1]) - (ym[t] - ym[t - 1]))
    return float(np.mean(e * e))


def _dead_time(model: StepResponse) -> int:
    """Samples before the step shows, plus one: the ``nk`` of the matching ARX model."""
    return int(np.flatnonzero(model.g != 0.0)[0]) + 1


class SelfTuningDMC(ForwardsCounts):
    """A DMC-family controller whose step response is re-estimated on line and swapped in on
    evidence.

    ``SelfTuningDMC(ConstrainedDMC(sr, p=20, m=20, lam=80.0, constraints=c, y_margin=margins))``:
    the controller is built as usual (any DMC-family controller, any limits, margins,
    solver) and wrapped; a friction wrapper goes outside,
    ``compensation.wrap(SelfTuningDMC(...))``, so the estimator learns the model command.

    Parameters
    ----------
    controller : DMC
        The controller to tune (:class:`~mpc.dmc.DMC` or a subclass such as
        :class:`~mpc.constrained_dmc.ConstrainedDMC`); its model is the initial one
        (eq 11), e.g. from :func:`identification.identify_plant`, and the estimator starts
        from its closest ARX model (:func:`identification.arx_from_step_response`).
        Deprecated (``DeprecationWarning``): a :class:`StepResponse` here, with the
        controller's settings in ``p``, ``m``, ``lam``, ``u0``, ``u_min``, ``u_max``,
        ``constraints``, ``solver``, ``solver_settings``, ``N`` (a constrained DMC when
        ``constraints`` is given, eq 21 otherwise); with a controller they must be left out.
    p, m, lam, u0, u_min, u_max, constraints, solver, solver_settings, N : optional
        The deprecated form's controller settings (see ``controller``).
    na, nb : int, optional
        Orders of the estimator (default ``A*`` of degree 1 and 2 ``B`` coefficients: on
        the bench they beat (2, 3) and (3, 3) in docs/self-tuning.md).
    nk : int or None, optional
        Its input delay; default the dead time of ``model`` plus one.
    forgetting : float, default 0.995
        Forgetting factor of the estimator, in (0, 1].
    rls_settings : RLSSettings or None, optional
        The estimator's safeguards (:class:`identification.RLSSettings`).
    window : int, default 300
        Prediction origins of the swap test (3 s at 10 ms), in ``[1, MAX_WINDOW]``.
    check_every : int, default 25
        Samples between swap tests, in ``[1, MAX_WINDOW]``.
    improvement : float, default 0.1
        Fraction by which a candidate must lower the predictor cost, in ``[0, 1)``.

    Attributes
    ----------
    controller : DMC or ConstrainedDMC
        The controller running the current model.
    estimator : identification.RecursiveARX
        The on-line estimator.
    swaps : int
        Models swapped in since construction or :meth:`reset`.
    swap_log : list of (int, float, float)
        ``(sample, current cost, candidate cost)`` of each swap.
    held_samples : int
        Samples stepped on a stand-in (rejected here or replaced by a guard).
    """

    def __init__(self, controller: DMC | StepResponse, p: int | None = None, m: int | None = None,
                 lam: float | None = None, u0: float | None = None, u_min: float | None = None,
                 u_max: float | None = None, constraints: Constraints | None = None,
                 solver: str | None = None, *, solver_settings: Mapping[str, Any] | None = None,
                 N: int | None = None, na: int = 1, nb: int = 2, nk: int | None = None,
                 forgetting: float = 0.995, rls_settings: RLSSettings | None = None,
                 window: int = 300, check_every: int = 25, improvement: float = 0.1) -> None:
        settings = dict(p=p, m=m, lam=lam, u0=u0, u_min=u_min, u_max=u_max, constraints=constraints,
                        solver=solver, solver_settings=solver_settings, N=N)
        if isinstance(controller, StepResponse):
            warnings.warn("SelfTuningDMC(model, p, m, lam, ...) is deprecated: build the controller and wrap it, "
                          "SelfTuningDMC(DMC(model, p, m, lam, ...)) or SelfTuningDMC(ConstrainedDMC(...))",
                          DeprecationWarning, stacklevel=2)
            if p is None or m is None or lam is None:
                raise MPCValueError("SelfTuningDMC(model, p, m, lam, ...) needs p, m and lam")
            controller = self._controller(controller, p, m, lam, u0, u_min, u_max, constraints,
                                          "osqp" if solver is None else solver, solver_settings, N)
        elif isinstance(controller, DMC):
            given = [k for k, v in settings.items() if v is not None]
            if given:
                raise MPCValueError(f"{', '.join(given)} belong to the controller's constructor: with a controller, "
                                    "SelfTuningDMC takes only the estimator's and the swap test's settings")
        else:
            raise MPCTypeError("controller must be a DMC-family controller (DMC, ConstrainedDMC) or, deprecated, "
                               f"a model (StepResponse), got {type(controller).__name__}")
        self.controller = controller
        model = controller.model
        self.window = check_int_in_range("window", window, 1, MAX_WINDOW)
        self.check_every = check_int_in_range("check_every", check_every, 1, MAX_WINDOW)
        imp = check_real("improvement", improvement)
        if not 0.0 <= imp < 1.0:
            raise MPCValueError(f"improvement must lie in [0, 1), got {improvement!r}")
        self.improvement = imp
        nk = _dead_time(model) if nk is None else nk
        self._arx = dict(na=na, nb=nb, nk=nk)
        initial = arx_from_step_response(model, na, nb, nk)
        self.estimator = RecursiveARX(na, nb, nk, forgetting, settings=rls_settings, Ts=model.Ts,
                                      integrating=model.integrating, u_offset=self.controller.u0,
                                      initial=initial)
        self._initial = model
        self._rule = Plausibility.from_model(model, self.controller.u_min, self.controller.u_max)
        self.reset()

    @staticmethod
    def _controller(model: StepResponse, p: int, m: int, lam: float, u0: float | None, u_min: float | None,
                    u_max: float | None, constraints: Constraints | None, solver: str,
                    solver_settings: Mapping[str, Any] | None, N: int | None) -> DMC:
        """The deprecated form's controller: eq 21 without ``constraints``, the QP with them."""
        if constraints is None:
            return DMC(model, p, m, lam, u0=u0, u_min=u_min, u_max=u_max, N=N)
        if not isinstance(constraints, Constraints):
            raise MPCTypeError(f"constraints must be a Constraints or None, got {type(constraints).__name__}")
        unbounded = {None, -math.inf, math.inf}
        for name, given, own in (("u_min", u_min, constraints.u_min), ("u_max", u_max, constraints.u_max)):
            if given not in unbounded and check_real(name, given, allow_inf=True) != own:
                raise MPCValueError(
                    f"u_min/u_max = ({u_min}, {u_max}) disagree with the voltage limits of constraints "
                    f"({constraints.u_min}, {constraints.u_max}): leave them unbounded or equal")
        return ConstrainedDMC(model, p, m, lam, constraints=constraints, solver=solver, u0=u0,
                              solver_settings=solver_settings, N=N)

    # ------------------------------------------------------------------ state
    def reset(self, u0: float | None = None) -> None:
        """Back to the initial model and estimate; forget the history and the swaps.

        Parameters
        ----------
        u0 : float or None, optional
            Command [V] before the next step (default the constructor's), within the
            command range.
        """
        if self.controller.model is not self._initial:
            self.controller.replace_model(self._initial)
        self.controller.reset(u0)
        self.estimator.reset()
        n = self.window + self.p + self.controller.N + 1
        self._u_hist: deque[float] = deque(maxlen=n)
        self._y_hist: deque[float] = deque(maxlen=n)
        self._k = 0
        self._updates_at_check = 0
        self.swaps = 0
        self.swap_log: list[tuple[int, float, float]] = []
        self.last_costs: tuple[float, float] | None = None
        self.held_samples = 0
        self._held_next = False
        self._last_held = -n          # sample index of the last stand-in
        self._last_good: float | None = None
        self._gap = 1

    @property
    def model(self) -> StepResponse:
        """The step response the controller runs on now."""
        return self.controller.model

    @property
    def p(self) -> int:
        """Prediction horizon."""
        return self.controller.p

    @property
    def m(self) -> int:
        """Control horizon."""
        return self.controller.m

    @property
    def u0(self) -> float:
        """Command before the first step [V]."""
        return self.controller.u0

    @property
    def u_prev(self) -> float:
        """The last applied command [V]."""
        return self.controller.u_prev

    @property
    def Ts(self) -> float:
        """The sampling period (s): the controller's model's."""
        return self.controller.Ts

    @property
    def constraints(self) -> Constraints:
        """The controller's limits."""
        return self.controller.constraints

    @property
    def u_model(self) -> float:
        """The controller's last model command [V] (its :attr:`u_prev`)."""
        return self.controller.u_model

    def predict_output(self) -> float | None:
        """The controller's prediction of the current measurement (:meth:`DMC.predict_output`)."""
        return self.controller.predict_output()

    @property
    def plausibility(self) -> Plausibility:
        """The rule of the initial model (:meth:`mpc.plausibility.Plausibility.from_model`),
        by which this controller and the loop's guards judge the measurements."""
        return self._rule

    def note_bad_sample(self) -> None:
        """The next measurement passed to :meth:`step` is a stand-in for a bad sample (the
        loop's guard calls this): it is not learnt from (module docstring)."""
        self._held_next = True

    def set_applied(self, u: float) -> None:
        """Tell the controller the command the plant really has (:meth:`DMC.set_applied`);
        the estimator's regressor and the swap test's record take it too, so that neither
        the model history nor the identification data hold a command the plant never got.

        Parameters
        ----------
        u : float
            The command in force at the plant (V), within the command range.

        Raises
        ------
        MPCValueError, MPCTypeError
            As :meth:`DMC.set_applied`; the state is unchanged.
        """
        self.controller.set_applied(u)
        if self._u_hist:
            u = self.controller.u_prev
            self._u_hist[-1] = u
            self.estimator.replace_last_input(u)

    # ------------------------------------------------------------------ the loop
    def step(self, y: float, w: float | ArrayLike) -> float:
        """One sample: the controller's move on the current model, then the estimator's
        update with this sample and, every ``check_every`` samples, the swap test.

        A measurement that jumps further from the last good one than the rule
        :attr:`plausibility` allows is replaced by the controller's prediction and, like a
        sample after :meth:`note_bad_sample`, not learnt from (module docstring); one that
        is not finite or outside the plausible range raises, as :meth:`DMC.step`.

        Parameters
        ----------
        y : float
            Measured output [mm] (as :meth:`DMC.step`).
        w : float or array_like
            Setpoint, scalar or length ``p`` [mm].

        Returns
        -------
        float
            The command applied from now on [V].
        """
        y, held = self._screen(y)
        u = self.controller.step(y, w)
        y = float(y)
        self.estimator.update(u, y, trusted=not held)
        if held:
            self.held_samples += 1
            self._last_held = self._k
        self._u_hist.append(u)
        self._y_hist.append(y)
        self._k += 1
        if self._k % self.check_every == 0:
            self._maybe_swap()
        return u

    def _screen(self, y: Any) -> tuple[Any, bool]:
        """``(value to step on, whether it is a stand-in)`` for the measurement ``y``."""
        held, self._held_next = self._held_next, False
        if held:
            self._gap += 1
            return y, True
        if self._rule.reason(y) is not None:
            return y, False         # not a number or out of range: the controller's own check raises
        if self._rule.reason(y, self._last_good, self._gap) is None:
            self._last_good, self._gap = float(y), 1
            return y, False
        est = self.controller.predict_output()
        if est is None or not math.isfinite(est):
            return y, False         # nothing to stand in: the controller's own check decides
        self._gap += 1
        return est, True

    def _maybe_swap(self) -> None:
        """The swap test of the module docstring."""
        est = self.estimator
        if est.n_updates == self._updates_at_check or len(self._y_hist) < self._y_hist.maxlen:
            return
        if self._k - self._last_held <= self._y_hist.maxlen:   # the record holds a stand-in
            return
        self._updates_at_check = est.n_updates
        cand = est.step_response(self.controller.N)
        if cand.integrating != self.model.integrating:
            return
        u, y = np.fromiter(self._u_hist, float), np.fromiter(self._y_hist, float)
        cur = predictor_cost(self.model, u, y, self.p, self.window)
        new = predictor_cost(cand, u, y, self.p, self.window)
        self.last_costs = (cur, new)
        if new < (1.0 - self.improvement) * cur:
            try:
                self.controller.replace_model(cand)
            except MPCValueError:
                return
            self.swaps += 1
            self.swap_log.append((self._k, cur, new))

    def __repr__(self) -> str:
        return (f"SelfTuningDMC(p={self.p}, m={self.m}, lam={self.controller.lam}, "
                f"{type(self.controller).__name__}, swaps={self.swaps}, estimator={self.estimator!r})")
