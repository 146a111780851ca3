"""Unconstrained Dynamic Matrix Control (paper §3, eqs 11-21).

The free response is computed in one of two forms:

*Position form* (paper eqs 15-16), for a stable model whose step response has settled at
``g_N``::

    f(t+k) = y(t) + sum_{i=1..N} (g_{k+i} - g_i) du(t-i),      k = 1..p

with ``g_{k+i} = g_N`` beyond ``N``.

*Increment form*, for an integrating model. Eq 15's truncation is wrong there: a move
``du(t-i)`` with ``i > N`` still drives a ramp that eq 15 drops. The increments
``h_i = g_i - g_{i-1}`` of an integrating plant do settle (at the final slope ``h_N``), so eq 15
is applied to the *increment* model, whose output is ``dy(t) = y(t) - y(t-1)``, with the
measured ``dy(t)`` playing the part of ``y_m(t)``; the predicted increments are then summed
into positions::

    f(t+k) = y(t) + sum_{j=1..k} [ dy(t) + sum_{i=1..N} (h_{j+i} - h_i) du(t-i) ]

with ``h_{j+i} = h_N`` beyond ``N``. The constant-disturbance assumption of eq 13 then
applies to the slope: an unexplained velocity is assumed to persist over the horizon. For a
stable model whose measurements agree with the model both forms give the same vector.

Recursive evaluation
--------------------
Both forms are ``y(t)`` plus differences of the model's open-loop prediction
``M_k(t) = sum_{i>=1} c_{k+i} du(t-i)`` (``c = g`` in the position form, ``c = h`` in the
increment form; ``M_0`` is the model's own output, ``y`` resp. ``dy``). Since
``M_k(t+1) = M_{k+1}(t) + c_{k+1} du(t)`` ("shift plus one column") and
``M_{L+1} = M_L`` for ``L >= N``, the controller keeps ``M_0..M_L`` with ``L = max(p, N)``
and updates it in O(N + p) per sample; the move itself costs O(p) (one row of ``K``).
For the move alone ``f`` need not be formed: ``K[0] @ f`` is a fixed combination of ``y``,
``dy − M_0`` and one dot product with ``M_1..M_p`` (:meth:`DMC._fused_move`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import LinAlgError, cho_factor, cho_solve

from .._validation import check_applied, check_horizon, check_nonneg, check_real
from .._compat import AcceptsCompensation
from ..constraints import Constraints, command_limits, initial_command
from ..errors import MPCTypeError, MPCValueError
from ..plausibility import PLAUSIBLE_RANGE_MM, Plausibility, check_measurement
from .multivariable import is_multivariable, multivariable_controller
from ..step_response import StepResponse

_Y_LO, _Y_HI = PLAUSIBLE_RANGE_MM

__all__ = [
    "DMC",
    "dynamic_matrix",
    "dmc_gain",
    "free_response_position",
    "free_response_increment",
]


def dynamic_matrix(model: StepResponse, p: int, m: int) -> np.ndarray:
    """Dynamic matrix ``G`` of paper eq 18, shape ``(p, m)``.

    ``G[i, j] = g_{i-j+1}`` for ``i >= j`` (0-based indices) and 0 above the diagonal, with
    the coefficients extended beyond ``N`` by :meth:`StepResponse.extended`.
    """
    g = model.extended(p)
    G = np.zeros((p, m))
    for j in range(m):
        G[j:, j] = g[: p - j]
    return G


def dmc_gain(G: np.ndarray, lam: float) -> np.ndarray:
    """Unconstrained DMC gain ``K = (GᵀG + λI)⁻¹Gᵀ`` of paper eq 21, shape ``(m, p)``.

    Computed by a Cholesky factorisation of ``GᵀG + λI`` (no explicit inverse).

    Raises
    ------
    MPCValueError
        If ``GᵀG + λI`` is singular or numerically so (only possible for ``λ = 0``, e.g.
        when the plant's dead time leaves columns of ``G`` zero).
    """
    m = G.shape[1]
    H = G.T @ G + lam * np.eye(m)
    if lam == 0.0 and np.linalg.matrix_rank(G) < m:
        raise MPCValueError(
            f"lam = 0 with a rank-deficient dynamic matrix (rank {np.linalg.matrix_rank(G)} < m = {m}): "
            "GᵀG is singular; use lam > 0 or a smaller control horizon m"
        )
    try:
        c = cho_factor(H, lower=True)
    except LinAlgError as exc:
        raise MPCValueError(
            f"GᵀG + λI is not positive definite (lam = {lam}): use lam > 0 or a smaller m"
        ) from exc
    K = cho_solve(c, G.T)
    if not np.all(np.isfinite(K)):
        raise MPCValueError(f"GᵀG + λI is numerically singular (lam = {lam}); use lam > 0")
    return K


def _past_moves(du_past: ArrayLike, N: int) -> np.ndarray:
    """Validate ``du_past`` (``[du(t-1), du(t-2), ...]``) and return its first ``N`` moves,
    zero-padded. Moves older than ``N`` samples do not enter eqs 15-16 (their coefficient
    differences vanish once the response has settled), so longer histories are truncated."""
    d = np.asarray(du_past, dtype=float)
    if d.ndim != 1:
        raise MPCValueError(f"du_past must be a 1-D array of past moves, got shape {d.shape}")
    if not np.all(np.isfinite(d)):
        raise MPCValueError("du_past must contain only finite values")
    out = np.zeros(N)
    n = min(N, d.size)
    out[:n] = d[:n]
    return out


def free_response_position(model: StepResponse, y: float, du_past: ArrayLike, p: int, N: int | None = None) -> np.ndarray:
    """Free response by the paper's eq 16 (matrix form of eq 15), length ``p``.

    Parameters
    ----------
    model : StepResponse
        Step response ``g``; extended beyond ``N`` by :meth:`StepResponse.extended`.
    y : float
        Measured output ``y_m(t)``.
    du_past : array_like
        ``[du(t-1), du(t-2), ...]``; the first ``N`` are used, missing ones are zero.
    p : int
        Prediction horizon.
    N : int, optional
        Number of past moves (default ``model.N``).
    """
    N = model.N if N is None else N
    d = _past_moves(du_past, N)
    g = model.extended(N + p)
    k = np.arange(1, p + 1)[:, None]
    i = np.arange(1, N + 1)[None, :]
    A = g[k + i - 1] - g[i - 1]          # (p, N): g_{k+i} - g_i
    return float(y) + A @ d


def free_response_increment(
    model: StepResponse, y: float, du_past: ArrayLike, p: int, dy: float | None = None, N: int | None = None
) -> np.ndarray:
    """Free response by the increment form (eq 15 applied to ``dy``, summed), length ``p``.

    ``f(t+k) = y(t) + sum_{j=1..k} [dy(t) + sum_{i=1..N} (h_{j+i} - h_i) du(t-i)]`` with
    ``h`` extended by :meth:`StepResponse.extended_increments`.

    Parameters
    ----------
    dy : float or None
        Measured ``y(t) - y(t-1)``. ``None`` takes the model's own increment
        ``sum_i h_i du(t-i)``, i.e. no slope disturbance (at rest with no past moves: 0).
    """
    N = model.N if N is None else N
    d = _past_moves(du_past, N)
    h = model.extended_increments(N + p)
    j = np.arange(1, p + 1)[:, None]
    i = np.arange(1, N + 1)[None, :]
    if dy is None:
        dy = float(h[:N] @ d)
    fz = float(dy) + (h[j + i - 1] - h[i - 1]) @ d   # predicted increments dy(t+j), j = 1..p
    return float(y) + np.cumsum(fz)


class DMC(AcceptsCompensation):
    """Unconstrained Dynamic Matrix Control of the paper (§3, eqs 11-21).

    Parameters
    ----------
    model : StepResponse
        Step-response model (eq 11). An integrating model (``model.integrating``) uses the
        increment form of the free response (see the module docstring); a stable one eq 15.
    p : int
        Prediction horizon, in ``[1, MAX_HORIZON]`` (1000, :mod:`mpc._validation`).
    m : int
        Control horizon, ``1 <= m <= p``.
    lam : float
        Move-suppression weight λ of eq 20, finite and ``>= 0`` (the paper's λ = 80 is for
        mm and V).
    u0 : float or None, optional
        Command applied before the first step, finite and within the voltage limits.
        Default :data:`mpc.constraints.NEUTRAL_COMMAND` (5.0 V, neutral on the bench) when
        the range holds it, else the range's midpoint (:func:`mpc.constraints.initial_command`).
    u_min, u_max : float or None, optional
        Shorthand for ``constraints=Constraints(u_min=..., u_max=...)``: the saturation of
        the command (the DAQ range). Default unbounded.
    N : int or None, optional
        Model horizon: number of past moves kept, in ``[1, MAX_HORIZON]``. Default ``model.N``. A larger
        ``N`` extends the model by :meth:`StepResponse.extended`; a smaller one truncates it
        (the response is then assumed settled at sample ``N``).
    compensation : StickSlipCompensation or None, optional
        Deprecated (``DeprecationWarning``): the construction then returns
        ``compensation.wrap(DMC(...))``, the controller inside
        :class:`mpc.friction.CompensatedController`; wrap it yourself instead.
    constraints : Constraints or None, optional
        Hard limits of the command: the eq 21 move is projected onto the voltage range and
        the slew limits (:meth:`Constraints.clip_move`) and the history records the move
        actually applied, so saturation does not wind the controller up. Eq 21 cannot plan
        for stroke limits: finite ``y_min``/``y_max`` raise (use
        :class:`~mpc.constrained_dmc.ConstrainedDMC`). Default: the shorthand's range.

    Attributes
    ----------
    G : numpy.ndarray
        ``(p, m)`` dynamic matrix of eq 18 (read-only).
    K : numpy.ndarray
        ``(m, p)`` gain ``(GᵀG + λI)⁻¹Gᵀ`` of eq 21 (read-only), by Cholesky factorisation.

    Notes
    -----
    One call of :meth:`step` runs these hooks in order; subclasses (e.g. a constrained
    DMC) override :meth:`_choose_move` only:

    1. ``_setpoint_vector(w)`` → ``(p,)`` setpoints ``w(t+1..t+p)`` (scalar broadcast),
       validated; raises before any state changes.
    2. ``_predict_free(y)`` → ``(p,)`` free response at this sample from the recursive state
       (equal to :meth:`free_response` on the stored history); does not mutate state.
    3. ``_choose_move(f, w)`` → the move Δu(t) to apply. Here ``K[0] @ (w - f)`` (only the
       first move is applied, receding horizon, as the paper explains after eq 21), clipped
       so that ``u_prev + Δu`` lies in ``[u_min, u_max]``.
    4. ``_commit(y, du)`` records the applied move and the measurement and advances the
       recursive free-response state.

    When a class overrides none of the hooks (plain :class:`DMC`), :meth:`step` computes
    steps 1-3 in one (``_fused_move``: ``K[0] @ f`` from a few precomputed constants and one
    dot product, without forming ``f``), the same move to rounding; the free-response state
    is two buffers swapped per step and the move history a ring, so a step costs two
    vector operations of length ``L + 1`` and one of length ``p``.

    :meth:`step` returns ``u_prev + Δu`` (the absolute command). The first measurement
    has no predecessor, so at the first step (and after :meth:`reset`) the measured
    increment is taken equal to the model's (no slope disturbance assumed).
    """

    def __new__(cls, model: Any = None, *args: Any, **kwargs: Any) -> Any:
        """A model of several inputs or outputs gets the multivariable controller
        (:func:`mpc.controllers.multivariable.multivariable_controller`, issue 28)."""
        if is_multivariable(model):
            return multivariable_controller(cls, model, *args, **kwargs)
        return super().__new__(cls, model, *args, **kwargs)

    def __init__(
        self,
        model: StepResponse,
        p: int,
        m: int,
        lam: float,
        u0: float | None = None,
        u_min: float | None = None,
        u_max: float | None = None,
        N: int | None = None,
        compensation: Any = None,
        *,
        constraints: Constraints | None = None,
    ) -> None:
        self._refuse_in_place(compensation)
        if not isinstance(model, StepResponse):
            raise MPCTypeError(f"model must be a StepResponse, got {type(model).__name__}")
        p = check_horizon("p", p)
        m = check_horizon("m", m)
        if m > p:
            raise MPCValueError(f"m (control horizon) must satisfy 1 <= m <= p = {p}, got m = {m}")
        lam = check_nonneg("lam", lam)
        limits = self._limits(command_limits(constraints, u_min, u_max))
        u0 = initial_command(u0, limits)
        N = check_horizon("N", model.N if N is None else N)
        self.p, self.m, self.lam, self.N = p, m, lam, N
        self.constraints = limits
        self.u0, self.u_min, self.u_max = u0, limits.u_min, limits.u_max
        self._L = max(p, N)
        self._install(model)
        self._cdu = np.empty(self._L + 1)             # c * du, scratch of _commit
        self._ones_p = np.ones(p)
        self._kvec = np.arange(1.0, p + 1.0)
        self._kvec.setflags(write=False)
        self._ones_p.setflags(write=False)
        # step() may skip the hooks only when none of them is overridden
        cls = type(self)
        self._fused = not limits.has_du_limits and all(
            getattr(cls, h) is getattr(DMC, h)
            for h in ("_setpoint_vector", "_predict_free", "_choose_move", "_commit"))
        self.reset(u0)

    def _limits(self, constraints: Constraints) -> Constraints:
        """The limits this controller keeps: eq 21 projects onto the voltage and slew limits
        and cannot plan for stroke limits (a subclass that can overrides this)."""
        if math.isfinite(constraints.y_min) or math.isfinite(constraints.y_max):
            raise MPCValueError(
                f"{type(self).__name__} cannot keep the stroke limits y_min = {constraints.y_min}, y_max = "
                f"{constraints.y_max} (eq 21 is a closed form): use ConstrainedDMC, or Constraints without them")
        return constraints

    @property
    def Ts(self) -> float:
        """The sampling period (s): the model's, its one owner."""
        return float(self.model.Ts)

    def _install(self, model: StepResponse) -> None:
        """Everything that depends on the model: ``G`` (eq 18), ``K`` (eq 21), the
        coefficients of the recursion and the constants of :meth:`_fused_move`."""
        p, m, N = self.p, self.m, self.N
        work = model if N >= model.N else StepResponse(model.g[:N], Ts=model.Ts, integrating=model.integrating)
        G = dynamic_matrix(work, p, m)
        K = dmc_gain(G, self.lam)
        G.setflags(write=False)
        K.setflags(write=False)
        self.model = model
        self._work = work
        self._G, self._K = G, K
        self._k0 = K[0].copy()
        # coefficients c_1..c_{L+1} of the recursion (g: position form, h: increment form)
        self._integrating = bool(model.integrating)
        self._c = self._coefficients(self._L + 1)
        self._c.setflags(write=False)
        # the first move k0 @ (w - f) without forming f (see _fused_move):
        #   k0 @ f = s0 y + s1 a + r @ M_1..p
        k0 = self._k0
        self._s0 = float(k0.sum())
        if self._integrating:
            self._s1 = float(k0 @ np.arange(1.0, p + 1.0))
            self._r = np.ascontiguousarray(np.cumsum(k0[::-1])[::-1])   # r_j = sum_{k>=j} k0_k
        else:
            self._s1 = self._s0
            self._r = k0

    def _coefficients(self, n: int) -> np.ndarray:
        """``c_1..c_n`` of the recursion: ``h`` (increment form) or ``g`` (position form)."""
        w = self._work
        return w.extended_increments(n) if self._integrating else w.extended(n)

    def replace_model(self, model: StepResponse) -> None:
        """Swap in another step response, keeping the history (self-tuning DMC).

        ``G`` (eq 18) and ``K`` (eq 21) are recomputed, and the recursive free-response
        state ``M_0..M_L`` is rebuilt from the applied moves under the new model (the last
        ``N`` moves, and the sum of the older ones, which all carry the settled
        coefficient ``c_N``). The next :meth:`step` then predicts as if the new model had
        been used from the start.

        Parameters
        ----------
        model : StepResponse
            The new model: same ``Ts`` and the same form (``integrating``) as the current one.

        Raises
        ------
        MPCTypeError
            ``model`` is not a :class:`StepResponse`.
        MPCValueError
            Another ``Ts`` or form, or a model whose ``GᵀG + λI`` is singular; the
            controller is unchanged.
        """
        if not isinstance(model, StepResponse):
            raise MPCTypeError(f"model must be a StepResponse, got {type(model).__name__}")
        if model.Ts != self.model.Ts or bool(model.integrating) != self._integrating:
            raise MPCValueError(
                f"model must have Ts = {self.model.Ts} and integrating = {self._integrating} like the current "
                f"one, got Ts = {model.Ts}, integrating = {model.integrating}")
        old = (self.model, self._work, self._G, self._K, self._k0, self._integrating, self._c,
               self._s0, self._s1, self._r)
        try:
            self._install(model)
        except MPCValueError:
            (self.model, self._work, self._G, self._K, self._k0, self._integrating, self._c,
             self._s0, self._s1, self._r) = old
            raise
        self._rebuild_state()

    def _rebuild_state(self) -> None:
        """``M_0..M_L`` (and ``predict_output``'s offset) from the move history under the
        current model (:meth:`replace_model`)."""
        N, L = self.N, self._L
        d = self.du_past                                   # du(t-1), ..., du(t-N)
        older = (self._u - self._u_reset) - float(d.sum())  # sum of the moves before t-N
        c = self._coefficients(L + N + 1)
        M = np.lib.stride_tricks.sliding_window_view(c, N)[: L + 1] @ d + c[-1] * older
        buf = self._Mbufs[self._Mlive][0]
        buf[: L + 1] = M
        buf[L + 1] = M[L]
        if not self._integrating and self._y_prev is not None:
            # M_0(t-1) = sum_i c_i du(t-1-i): the moves before the last one
            m0 = float(c[: N - 1] @ d[1:]) + c[-1] * older
            self._y_offset = self._y_prev - m0

    # ------------------------------------------------------------------ properties
    @property
    def G(self) -> np.ndarray:
        """Dynamic matrix of eq 18, ``(p, m)``, read-only."""
        return self._G

    @property
    def K(self) -> np.ndarray:
        """Gain of eq 21, ``(m, p)``, read-only."""
        return self._K

    @property
    def u_prev(self) -> float:
        """The last applied command (``u0`` before the first step)."""
        return self._u

    @property
    def u_model(self) -> float:
        """The last command of the model history (:attr:`u_prev`; a friction wrapper
        around the controller applies another)."""
        return self._u

    @property
    def du_past(self) -> np.ndarray:
        """Copy of the last ``N`` applied moves, ``[du(t-1), du(t-2), ...]``."""
        h = self._du_head
        return self._du_ring[h : h + self.N].copy()

    @property
    def y_prev(self) -> float | None:
        """The last measurement passed to :meth:`step`, or None."""
        return self._y_prev

    @property
    def plausibility(self) -> Plausibility:
        """The rule the loop's guards judge this controller's measurements by
        (:meth:`mpc.plausibility.Plausibility.from_model`): the largest jump the model can
        make per sample with commands in ``[u_min, u_max]``; no jump bound when the range
        is unbounded."""
        cached = getattr(self, "_plausibility", None)
        if cached is None or cached[0] is not self.model:
            cached = (self.model, Plausibility.from_model(self.model, self.u_min, self.u_max))
            self._plausibility = cached
        return cached[1]

    def predict_output(self) -> float | None:
        """The model's prediction of the current measurement ``y(t)``, or None before the
        first step (and after :meth:`reset`).

        From the last measurement ``y(t−1)`` and the moves applied up to ``t−1``, with the
        disturbance held constant (paper eq 13): ``y(t−1) + M_0 + a`` for an integrating model,
        whose disturbance is that of its increment model, the slope ``a = dy(t−1) − M_0(t−1)``
        the measured increment had beyond the model's (the free response carries the same
        ``a`` over its horizon, so this is its first sample: the controller's own expectation);
        ``y(t−1) − M_0(t−1) + M_0(t)`` for a stable one (``M_0``: the model's output from the
        past moves). On a moving piston the model's speed is off by the mismatch at that speed;
        holding the position's increment at the model's instead would make the next true
        sample's increment carry two samples' mismatch, taken by the free response as a slope
        twice as large (a braking move lost on the link: docs/hil.md). Passing it to :meth:`step` in
        place of a bad measurement leaves the disturbance estimate unchanged, which is what
        the loop's guards do with a bad sample, in process and on a link
        (:func:`mpc.loop.guards.stand_in`).

        Returns
        -------
        float or None
            Predicted ``y(t)`` in mm.
        """
        if self._y_prev is None:
            return None
        return self._y_offset + float(self._M[0]) + self._slope

    # ------------------------------------------------------------------ stateless
    def free_response(self, y: float, du_past: ArrayLike, y_prev: float | None = None) -> np.ndarray:
        """Free response ``f(t+1..t+p)`` from a measurement and a move history (stateless).

        Eqs 15-16 for a stable model; the increment form for an integrating model, with
        ``dy(t) = y - y_prev`` (``y_prev=None``: the model's own increment, see
        :func:`free_response_increment`). ``y_prev`` is ignored for a stable model.

        Parameters
        ----------
        y : float
            Measured output ``y_m(t)``, finite.
        du_past : array_like
            ``[du(t-1), du(t-2), ...]``; the first ``N`` are used, missing ones are zero.
        y_prev : float or None, optional
            Measurement at ``t - 1``.
        """
        y = check_real("y", y)
        if self.model.integrating:
            dy = None if y_prev is None else y - check_real("y_prev", y_prev)
            return free_response_increment(self._work, y, du_past, self.p, dy=dy, N=self.N)
        return free_response_position(self._work, y, du_past, self.p, N=self.N)

    # ------------------------------------------------------------------ stateful
    def reset(self, u0: float | None = None) -> None:
        """Forget the history: no past moves, no previous measurement, command ``u0``
        (default: the ``u0`` given at construction).

        Parameters
        ----------
        u0 : float or None, optional
            Command [V] taken as applied before the next step (the ``u(t-1)`` the first
            move of eq 21 is added to), finite and in ``[u_min, u_max]``. ``None`` keeps
            the current ``u0`` (the constructor's); a given value is used for this reset
            only.

        Raises
        ------
        MPCValueError
            ``u0`` outside ``[u_min, u_max]`` or not finite.
        MPCTypeError
            ``u0`` not a real number.
        """
        u = self.u0 if u0 is None else check_real("u0", u0)
        if not self.u_min <= u <= self.u_max:
            raise MPCValueError(f"u0 must lie in [u_min, u_max] = [{self.u_min}, {self.u_max}], got {u}")
        self._u = u
        self._u_reset = u
        # past moves in a ring of length 2N holding every move twice, so the last N moves
        # are always the contiguous slice [head, head + N) (no shift per step)
        self._du_ring = np.zeros(2 * self.N)
        self._du_head = 0
        # M_0..M_L of the module docstring, plus M_{L+1} = M_L, in one of two buffers: the
        # recursion writes the new state into the other buffer in place (no overlap, no
        # temporaries) and the two swap. _M is the live M_0..M_L, _M1p its M_1..M_p.
        L, p = self._L, self.p
        bufs = (np.zeros(L + 2), np.zeros(L + 2))
        self._Mbufs = [(b, b[: L + 1], b[1 : p + 1], b[1:]) for b in bufs]
        self._Mlive = 0
        self._M = self._Mbufs[0][1]
        self._M1p = self._Mbufs[0][2]
        self._y_prev: float | None = None
        self._y_offset = 0.0
        self._slope = 0.0

    def set_applied(self, u: float) -> None:
        """Tell the controller the command the plant really has, when it is not the one
        the last :meth:`step` returned (a lost command over a link: the plant held the
        one before; a friction wrapper that applied another).

        The last move of the history becomes the one that brings the command to ``u``
        and the recursive free-response state is corrected by ``c·δ`` (``δ`` the
        difference; the state is linear in the moves, eqs 15-16), so the next
        :meth:`step` predicts from what the plant received and departs from ``u`` (the
        slew limit of a constrained DMC included). Before the first step ``u`` becomes the
        initial command.

        Parameters
        ----------
        u : float
            The command in force at the plant (V), finite and in ``[u_min, u_max]``.

        Raises
        ------
        MPCValueError, MPCTypeError
            ``u`` not a finite real in ``[u_min, u_max]``; the state is unchanged.
        """
        self._correct_last_move(check_applied(u, self.u_min, self.u_max))

    def _correct_last_move(self, u_new: float) -> None:
        """Make the last recorded move end at ``u_new``; correct the recursive state it entered."""
        delta = u_new - self._u
        if delta == 0.0:
            return
        if self._y_prev is None:                 # no move recorded yet: a new initial command
            self._u = self._u_reset = u_new
            return
        self._M += self._c * delta               # M_k = ... + c_{k+1} du(t-1), k = 0..L
        buf = self._Mbufs[self._Mlive][0]
        buf[-1] = buf[-2]
        h = self._du_head
        self._du_ring[h] += delta
        self._du_ring[h + self.N] += delta
        self._u = u_new

    def step(self, y: float, w: float | ArrayLike) -> float:
        """One sample of the receding-horizon loop; returns the absolute command ``u(t)``.

        Parameters
        ----------
        y : float
            Measured output at this sample (mm), finite and within
            :data:`mpc.plausibility.PLAUSIBLE_RANGE_MM` (±1e5 mm); otherwise
            :class:`~mpc.plausibility.BadMeasurementError` (a ``ValueError``) and the state
            is unchanged. A measurement that far outside any stroke is a unit mistake or a
            sensor glitch, not a position to act on; :func:`mpc.run_closed_loop` counts
            such samples and steps the controller with :meth:`predict_output` instead.
        w : float or array_like
            Setpoint, a scalar held over the horizon, or ``w(t+1..t+p)`` (length ``p``).
        """
        if not (type(y) is float and _Y_LO <= y <= _Y_HI):   # False for NaN
            y = check_measurement("y", y)
        if self._fused:
            du = self._fused_move(y, w)
        else:
            wv = self._setpoint_vector(w)
            f = self._predict_free(y)
            du = float(self._choose_move(f, wv))
        if not math.isfinite(du):
            raise MPCValueError("the computed move is not finite (setpoint or measurement too large)")
        self._commit(y, du)
        return self._u

    def propose(self, y: float, w: float | ArrayLike) -> float:
        """The command :meth:`step` would return, recording nothing
        (:class:`~mpc.protocol.TwoPhaseController`): hooks 1-3 of the class notes.

        Parameters
        ----------
        y, w
            As :meth:`step`.
        """
        y = check_measurement("y", y)
        wv = self._setpoint_vector(w)
        du = float(self._choose_move(self._predict_free(y), wv))
        if not math.isfinite(du):
            raise MPCValueError("the computed move is not finite (setpoint or measurement too large)")
        return self._u + du

    def observe(self, y: float, u: float) -> None:
        """Record the measurement ``y`` of this sample and the command ``u`` applied after it
        (hook 4; the move ``u − u_prev``, clipped into the command range).

        Parameters
        ----------
        y : float
            Measured output (mm), as :meth:`step`.
        u : float
            The command applied from this sample on (V), finite.
        """
        y = check_measurement("y", y)
        self._commit(y, check_real("u", u) - self._u)

    def _fused_move(self, y: float, w: Any) -> float:
        """Hooks 1-3 of :class:`DMC` in one: the clipped first move of eq 21 without
        forming ``f`` or the setpoint vector (the per-step cost of plain DMC).

        With ``f_k = y + k·a + Σ_{j≤k} M_j`` (increment form, ``a = dy − M_0``) or
        ``f_k = y + a + M_k`` (position form, ``a = −M_0``),
        ``k0 @ f = s0·y + s1·a + r @ M_{1..p}`` with the constants ``s0 = Σ k0``,
        ``s1 = Σ_k k·k0_k`` (``s0``) and ``r_j = Σ_{k≥j} k0_k`` (``k0``) fixed at
        construction. Validates ``w`` like :meth:`_setpoint_vector`; mutates nothing.
        """
        M0 = self._M[0]
        if self._integrating:
            a = (0.0 if self._y_prev is None else y - self._y_prev - M0)
        else:
            a = -M0
        kf = self._s0 * y + self._s1 * a + self._r.dot(self._M1p)
        if type(w) is float and math.isfinite(w):
            kw = self._s0 * w
        else:
            kw = float(self._k0.dot(self._setpoint_vector(w)))
        du = float(kw - kf)
        u = min(max(self._u + du, self.u_min), self.u_max)
        return u - self._u

    # ------------------------------------------------------------------ hooks
    def _setpoint_vector(self, w: Any) -> np.ndarray:
        """Return the ``(p,)`` setpoint vector for a scalar or length-``p`` ``w``."""
        if type(w) is float and math.isfinite(w):
            return w * self._ones_p
        if np.isscalar(w) or (isinstance(w, np.ndarray) and w.ndim == 0):
            return np.full(self.p, check_real("w", float(w) if isinstance(w, np.ndarray) else w))
        wv = np.asarray(w, dtype=float)
        if wv.shape != (self.p,):
            raise MPCValueError(f"w must be a scalar or a length-p = {self.p} array, got shape {wv.shape}")
        if not np.all(np.isfinite(wv)):
            raise MPCValueError("w must contain only finite values")
        return wv

    def _predict_free(self, y: float) -> np.ndarray:
        """Free response ``f(t+1..t+p)`` at this sample from the recursive state (no mutation)."""
        M0 = self._M[0]
        if self._integrating:
            # y + Σ_{j≤k} (dy + M_j − M_0) = cumsum(M_1..M_p) + k·(dy − M_0) + y
            a = 0.0 if self._y_prev is None else y - self._y_prev - M0
            f = np.cumsum(self._M1p)
            f += self._kvec * a + y
            return f
        return self._M1p + (y - M0)

    def _choose_move(self, f: np.ndarray, w: np.ndarray) -> float:
        """First move of eq 21, ``K[0] @ (w - f)``, clipped into the command range."""
        return self.constraints.clip_move(float(self._k0 @ (w - f)), self._u)

    def _commit(self, y: float, du: float) -> None:
        """Record the applied move ``du`` and measurement ``y``; advance the recursion."""
        u_new = min(max(self._u + du, self.u_min), self.u_max)   # never outside, even by an ulp
        du = u_new - self._u
        # M_k <- M_{k+1} + c_{k+1} du for k = 0..L (M_{L+1} = M_L), into the other buffer
        old = self._Mbufs[self._Mlive]
        # predict_output() = _y_offset + new M_0 (disturbance held, eq 13)
        if self._integrating:     # the increment model's disturbance a (eq 13, held by predict_output)
            self._slope = 0.0 if self._y_prev is None else y - self._y_prev - float(old[1][0])
        self._y_offset = y if self._integrating else y - float(old[1][0])
        live = 1 - self._Mlive
        new = self._Mbufs[live]
        cdu = self._cdu
        np.multiply(self._c, du, out=cdu)
        np.add(old[3], cdu, out=new[1])
        buf = new[0]
        buf[-1] = buf[-2]
        self._Mlive = live
        self._M = new[1]
        self._M1p = new[2]
        h = self._du_head - 1 if self._du_head else self.N - 1
        ring = self._du_ring
        ring[h] = du
        ring[h + self.N] = du
        self._du_head = h
        self._y_prev = y
        self._u = u_new

    def __repr__(self) -> str:
        kind = "integrating" if self.model.integrating else "stable"
        return f"DMC(p={self.p}, m={self.m}, lam={self.lam}, N={self.N}, {kind} model, u_prev={self._u})"
