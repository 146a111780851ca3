"""Constrained DMC: the paper's DMC (eqs 11-21) with voltage, slew and stroke limits, one
dense QP per sample (built by :mod:`mpc.qp.dense_dmc`).

:class:`ConstrainedDMC` inherits the dynamic matrix, the free response and the history of
:class:`mpc.dmc.DMC` and replaces only the choice of the move: instead of eq 21 it goes down
the chain of :mod:`mpc.qp.chain` (eq 21 when it breaks no limit, else the QP with the chosen
backend, warm-started; the lexicographic minimum-violation relaxation when the stroke limits
cannot be met; an exact second solver, the minimum-violation plan or a braking plan when the
backend fails). The applied move always passes through :meth:`Constraints.clip_move` as the
final guard, so :meth:`step` never raises for solver trouble and never returns NaN or a
command outside the hard limits. Fallbacks are counted by cause and logged (a warning at
the 1st, 10th, 100th, ... of each cause).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import warnings
from collections import Counter
from typing import Any, Mapping

import numpy as np
from numpy.typing import ArrayLike

from .._validation import check_real
from ..constraints import Constraints
from .dmc import DMC
from ..errors import MPCTypeError, MPCValueError
from ..qp.backends import QPBackend, make_backend
from ..qp.chain import HARD_TOL, SolveChain, projected_plan
from ..qp.dense_dmc import DenseQP
from ..qp.problem import QPProblem, WarmStart
from ..qp.solution import Solution
from ..step_response import StepResponse
from identification.margins import SpeedMargins

__all__ = ["ClippedDMC", "ConstrainedDMC", "HARD_TOL", "projected_plan"]

logger = logging.getLogger(__name__)

RELAXED_OUTSIDE = "outside the stroke limits"
"""Cause of a relaxed stroke limit: the measured position is already beyond one."""

RELAXED_CANNOT_HOLD = "hard limits cannot keep the prediction inside"
"""Cause of a relaxed stroke limit: the position is inside, but no plan within the voltage
and slew limits keeps the prediction inside (a slew limit too slow to brake, a command
range that cannot hold the position)."""


class ClippedDMC(DMC):
    """Deprecated: :class:`~mpc.dmc.DMC` with ``constraints=`` is the same controller.

    The unconstrained DMC (eq 21) whose move is projected onto the hard limits afterwards
    (:meth:`Constraints.clip_move`); the stroke limits of ``constraints`` are dropped (eq 21
    does not know them). Construction warns (``DeprecationWarning``).

    Parameters
    ----------
    model : StepResponse
        Step-response model (eq 11).
    p, m : int
        Prediction and control horizons, ``1 <= m <= p``.
    lam : float
        Move weight λ of eq 20, ``>= 0``.
    constraints : Constraints
        Its voltage range and slew limits are kept; its stroke limits are dropped.
    u0 : float or None, optional
        Command before the first step, as for :class:`~mpc.dmc.DMC`.
    N : int or None, optional
        Model horizon, as for :class:`~mpc.dmc.DMC`.
    """

    def __init__(self, model: StepResponse, p: int, m: int, lam: float, constraints: Constraints,
                 u0: float | None = None, N: int | None = None) -> None:
        warnings.warn("ClippedDMC is deprecated: DMC(model, p, m, lam, constraints=c) is the same controller",
                      DeprecationWarning, stacklevel=2)
        if not isinstance(constraints, Constraints):
            raise MPCTypeError(f"constraints must be a Constraints, got {type(constraints).__name__}")
        super().__init__(model, p, m, lam, u0=u0, N=N,
                         constraints=dataclasses.replace(constraints, y_min=-math.inf, y_max=math.inf))

    def __repr__(self) -> str:
        return f"ClippedDMC(p={self.p}, m={self.m}, lam={self.lam}, constraints={self.constraints!r})"


class ConstrainedDMC(DMC):
    """DMC with limits, solving the dense QP of :mod:`mpc.qp.dense_dmc` when a limit is active.

    Parameters
    ----------
    model : StepResponse
        Step-response model (eq 11).
    p, m : int
        Prediction and control horizons, ``1 <= m <= p``.
    lam : float
        Move weight λ of eq 20, ``>= 0``.
    constraints : Constraints
        Voltage, slew and stroke limits; the voltage limits also bound ``u0``. With
        ``soft_output=True`` (default) the stroke limits are met whenever the model says
        they can be (the plan is then exactly the hard-constrained one) and violated as
        little as possible otherwise (:mod:`mpc.qp.min_violation`); with False the same
        minimum-violation plan is used when they cannot be met, counted as a fallback.
    solver : str, optional
        QP backend (:func:`mpc.qp.available_backends`), default ``"osqp"``. An unknown or
        uninstalled one raises :class:`~mpc.errors.SolverNotAvailableError` naming the
        available ones.
    u0 : float or None, optional
        Command before the first step, within ``[u_min, u_max]``; default as for
        :class:`~mpc.dmc.DMC` (5.0 V when the range holds it).
    solver_settings : mapping, optional
        Settings merged over the backend's defaults (see its module), checked here: an
        unknown key or a bad value raises :class:`~mpc.errors.MPCValueError` naming it.
    N : int or None, optional
        Model horizon, as for :class:`~mpc.dmc.DMC`.
    unconstrained_first : bool, optional
        Use eq 21's plan without calling the backend when it breaks no limit (default True:
        it is then exactly the QP's solution, :mod:`mpc.qp.chain`). False calls the
        backend at every step (for benchmarks of the backend itself).
    y_margin : float, array_like, SpeedMargins or None, optional
        Tightening of the stroke limits per prediction step (mm) against model mismatch,
        e.g. :meth:`identification.IdentificationResult.prediction_margins`; a number for
        every step, an array for steps 1.. (:func:`mpc.qp.dense_dmc.stroke_margins`);
        or :class:`identification.SpeedMargins` (:func:`identification.speed_margins`),
        looked up at each step with the measured speed ``y(t) − y(t−1)``: tight at rest,
        wide on a fast approach that the linear model brakes too early.
    compensation : StickSlipCompensation or None, optional
        Deprecated, as for :class:`~mpc.dmc.DMC`: wrap the controller instead,
        ``compensation.wrap(ConstrainedDMC(...))`` (the QP plans the model command within all
        limits; the compensated command is clipped again to the voltage and slew limits).

    Attributes
    ----------
    constraints : Constraints
    qp : DenseQP
        The QP builder (fixed matrices).
    backend : QPBackend
        The backend object (keeps OSQP's setup between steps).
    chain : SolveChain
        The chain from QP to applicable plan.
    fallback_count : int
        Number of steps since construction or :meth:`reset` that used a fallback.
    fallback_causes : collections.Counter
        Those steps by cause (the failed status: ``"infeasible"``, ``"iteration_limit"``,
        ``"error"``, ...).
    path_counts : collections.Counter
        Steps by the way their plan came (:attr:`Solution.path`).
    relaxed_count : int
        Steps since construction or :meth:`reset` whose plan relaxed a stroke limit (the
        hard voltage and slew limits could not keep the prediction inside the stroke
        limits: the plan of least predicted violation was used), whether ``soft_output``
        made that the designed answer or a fallback. Each is logged (a warning at the 1st,
        10th, 100th, ... of each cause) with its predicted excursion.
    relaxed_causes : collections.Counter
        Those steps by cause: :data:`RELAXED_OUTSIDE` (the measured position is already
        beyond a stroke limit) or :data:`RELAXED_CANNOT_HOLD` (inside, but no plan within
        the voltage and slew limits keeps the prediction inside: too slow a slew limit to
        brake, a command range that cannot hold the position).
    relaxed_excursion_max : float
        The largest predicted excursion beyond a stroke limit of those plans (mm; 0 if none).
    last_solution : Solution or None
        The solution of the last :meth:`solve` (and so of the last :meth:`step`).
    last_problem : QPProblem or None
        The QP of the last :meth:`solve` (its minimum-violation relaxation when the stroke
        limits could not be met).
    """

    def __init__(
        self,
        model: StepResponse,
        p: int,
        m: int,
        lam: float,
        constraints: Constraints,
        solver: str = "osqp",
        u0: float | None = None,
        solver_settings: Mapping[str, Any] | None = None,
        N: int | None = None,
        unconstrained_first: bool = True,
        y_margin: float | ArrayLike | SpeedMargins | None = None,
        compensation: Any = None,
    ) -> None:
        if not isinstance(constraints, Constraints):
            raise MPCTypeError(f"constraints must be a Constraints, got {type(constraints).__name__}")
        if not isinstance(unconstrained_first, bool):
            raise MPCTypeError(f"unconstrained_first must be a bool, got {type(unconstrained_first).__name__}")
        if solver_settings is not None and not isinstance(solver_settings, Mapping):
            raise MPCTypeError(f"solver_settings must be a mapping or None, got {type(solver_settings).__name__}")
        super().__init__(model, p, m, lam, u0=u0, N=N, compensation=compensation, constraints=constraints)
        self.solver = solver
        self.backend: QPBackend = make_backend(solver, solver_settings)
        self.qp = DenseQP(self.G, self.lam, constraints, y_margin=y_margin)
        self.chain = SolveChain(self.qp, self.backend, unconstrained_first=unconstrained_first)
        self.unconstrained_first = unconstrained_first

    def _limits(self, constraints: Constraints) -> Constraints:
        """Every limit of ``constraints``: the QP plans for the stroke limits too."""
        return constraints

    def reset(self, u0: float | None = None) -> None:
        """Forget the history and the warm start; zero the counters.

        Parameters
        ----------
        u0 : float or None, optional
            Command [V] taken as applied before the next step, finite and within the
            voltage limits ``[u_min, u_max]`` of ``constraints``; ``None`` (default) uses
            the constructor's ``u0``.

        Raises
        ------
        MPCValueError
            ``u0`` outside ``[u_min, u_max]`` or not finite (see :meth:`DMC.reset`).
        """
        super().reset(u0)
        self.fallback_count = 0
        self.fallback_causes: Counter[str] = Counter()
        self.path_counts: Counter[str] = Counter()
        self.relaxed_count = 0
        self.relaxed_causes: Counter[str] = Counter()
        self.relaxed_excursion_max = 0.0
        self.last_solution: Solution | None = None
        self.last_problem: QPProblem | None = None
        self._warm: WarmStart | None = None
        self._speed = 0.0
        self._y_now: float | None = None

    def replace_model(self, model: StepResponse) -> None:
        """Swap the step response keeping the history (:meth:`DMC.replace_model`), and the
        QP with it: :meth:`DenseQP.replace_G` keeps the rows and the sparsity pattern, and
        a backend that can (OSQP: ``update_structure``) takes the new matrix values into
        its set-up problem in place, without a new setup.

        Parameters
        ----------
        model : StepResponse
            The new model, same ``Ts`` and form as the current one.

        Raises
        ------
        MPCTypeError, MPCValueError
            As :meth:`DMC.replace_model`; the controller is unchanged.
        """
        old = self.model
        super().replace_model(model)
        try:
            in_place = self.qp.replace_G(self.G)
        except MPCValueError:
            super().replace_model(old)
            raise
        update = getattr(self.backend, "update_structure", None)
        if in_place and callable(update):
            update(self.qp.structure)

    # ------------------------------------------------------------------ one QP
    def solve(self, f: ArrayLike, w: float | ArrayLike, u_prev: float, speed: float = 0.0,
              y: float | None = None) -> Solution:
        """Solve one step's QP for a free response, setpoints and previous command.

        Parameters
        ----------
        f : array_like, shape (p,)
            Free response ``f(t+1..t+p)`` (mm), finite.
        w : float or array_like
            Setpoint, scalar or length ``p`` (mm), finite.
        u_prev : float
            Command applied at the previous sample (V), finite.
        speed : float, optional
            Measured ``y(t) − y(t−1)`` (mm per sample) for speed-dependent ``y_margin``
            (ignored otherwise), finite. Default 0 (at rest).
        y : float or None, optional
            Measured position (mm) for speed-dependent ``y_margin``; default ``f[0]``.

        Returns
        -------
        Solution
            ``du`` has length m; ``status``, ``cause`` and ``path`` say how it was found
            (:mod:`mpc.qp.chain`).
        """
        fv = np.asarray(f, dtype=float)
        if fv.shape != (self.p,) or not np.all(np.isfinite(fv)):
            raise MPCValueError(f"f must be a finite array of length p = {self.p}, got shape {fv.shape}")
        wv = self._setpoint_vector(w)
        u_prev = check_real("u_prev", u_prev)
        y = None if y is None else check_real("y", y)
        return self._solve(fv, wv, u_prev, check_real("speed", speed), y)

    def _solve(self, f: np.ndarray, w: np.ndarray, u_prev: float, speed: float = 0.0,
               y: float | None = None) -> Solution:
        problem = self.qp.problem(f, w, u_prev, speed, y)
        warm = self._warm if (self._warm is not None and self._warm.x.shape == (problem.structure.n,)) else None
        sol = self.chain.solve(problem, u_prev, warm)
        self._warm = self.qp.shift(sol.x, sol.y) if sol.x is not None else None
        self.last_solution, self.last_problem = sol, (sol.problem if sol.problem is not None else problem)
        return sol

    def _count(self, sol: Solution) -> None:
        """Count the step's path, a relaxed stroke limit and, for a fallback, its cause;
        warn at the 1st, 10th, 100th, ... relaxation and fallback of a cause (deterministic
        rate limit)."""
        self.path_counts[sol.path] += 1
        if sol.slack > 0.0:
            self._count_relaxed(sol)
        if not sol.fallback:
            return
        self.fallback_count += 1
        cause = sol.cause.split(":", 1)[0] or "unknown"
        self.fallback_causes[cause] += 1
        n = self.fallback_causes[cause]
        if n == 10 ** int(round(math.log10(n))):
            logger.warning("constrained DMC: fallback #%d for cause %r (%s), plan from %r", n, cause, sol.cause,
                           sol.path)

    def _count_relaxed(self, sol: Solution) -> None:
        """Count and log a plan that relaxes a stroke limit by ``sol.slack`` (mm)."""
        c, y = self.constraints, self._y_now
        outside = y is not None and not (c.y_min <= y <= c.y_max)
        cause = RELAXED_OUTSIDE if outside else RELAXED_CANNOT_HOLD
        self.relaxed_count += 1
        self.relaxed_causes[cause] += 1
        self.relaxed_excursion_max = max(self.relaxed_excursion_max, float(sol.slack))
        n = self.relaxed_causes[cause]
        if n == 10 ** int(round(math.log10(n))):
            logger.warning("constrained DMC: stroke limit relaxed #%d (%s): predicted excursion %.3g mm beyond "
                           "[%g, %g] mm at y = %s mm (plan from %r)", n, cause, sol.slack, c.y_min, c.y_max,
                           "?" if y is None else f"{y:.3f}", sol.path)

    # ------------------------------------------------------------------ DMC hooks
    def _predict_free(self, y: float) -> np.ndarray:
        """The free response (:meth:`DMC._predict_free`); also keeps the measured speed
        ``y(t) − y(t−1)`` and the position for speed-dependent margins (speed 0 at the
        first step)."""
        self._speed = 0.0 if self._y_prev is None else y - self._y_prev
        self._y_now = y
        return super()._predict_free(y)

    def _choose_move(self, f: np.ndarray, w: np.ndarray) -> float:
        """First move of the chain's plan, through ``clip_move``."""
        sol = self._solve(f, w, self._u, self._speed, self._y_now)
        self._count(sol)
        d = float(sol.du[0])
        if not math.isfinite(d):  # cannot happen after the chain; kept as the last guard
            d = 0.0
        return self.constraints.clip_move(d, self._u)

    def __repr__(self) -> str:
        return (f"ConstrainedDMC(p={self.p}, m={self.m}, lam={self.lam}, solver={self.solver!r}, "
                f"constraints={self.constraints!r}, u_prev={self._u})")
