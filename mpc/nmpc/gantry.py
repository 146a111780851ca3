r"""Nonlinear MPC of the multi-axis gantry: :class:`GantryNMPC`.

The NMPC of :mod:`.nmpc` (its cold start, JIT cache, warm start, move blocking, fallback and
counters are inherited, not copied; its real-time iteration is the same condensed
Gauss-Newton step: :mod:`.condensed_rti`) on the gantry's smooth model
(:mod:`.gantry_model`: N axes of eqs 1-10, the carried masses, the shared receiver) with the
OCP of :mod:`.gantry_ocp`::

    min   Σ_k block · e_kᵀ W_k e_k  +  Σ_j λ_j Σ_k Δu_{j,k}²  +  slack terms
    s.t.  z_0 = z(t),  z_{k+1} = F(z_k, u_k),  per-axis u, Δu limits,  lower <= A u_k <= upper,
          y_min − s_k <= y_k <= y_max + s_k

``e_k = y_k − w_k`` against the previewed path, ``W_k`` the contour weight of
:func:`mpc.contour_error.contour_weights` (output weights ``q``, contour
weight κ: the error normal to the path weighs κ times the lag along it), formed from the
preview at every step. The stroke limits are soft (the one-axis NMPC's slack penalty); the
command, slew and joint limits are hard, and the returned move is projected onto them
(:func:`mpc.constraints.clip_moves`) whatever the solver returned.

The state comes from state feedback (:class:`GantryStateFeedback`: ``PneumaticGantry.state`` and
its receiver pressure); there is no EKF of the gantry.
"""

from __future__ import annotations

import os
from typing import Any, Sequence

import numpy as np

from plant.params import SupplyParams

from .._validation import check_horizon, check_int_in_range, check_period, check_real
from ..constraints import Constraints, clip_moves, initial_command
from ..contour_error import contour_weights
from ..errors import MPCTypeError, MPCValueError
from .arguments import check_block, check_budgets, check_method
from .compiled import _fingerprint, _loads, jit_flags
from .gantry_model import SmoothGantryModel, check_model
from .gantry_ocp import build_gantry_ocp, interval_simulation
from .condensed_rti import CondensedRTI, DenseCall, linearisation
from .jit_cache import CompiledCache, function_source, resolve_cache_dir
from .model import MAX_SUBSTEPS, Smoothing
from .nmpc import _HESS_REG, _JIT_FLAGS, NonlinearMPC
from .ocp import OCP, gauss_newton_hessian
from .solvers import COMPILER, SPARSE_QPSOL, condensed_qp_options, uncondensed_qp_options

__all__ = ["GantryNMPC", "GantryStateFeedback"]


class GantryStateFeedback:
    """The state of a gantry that exposes it: ``plant.state`` (per axis x, v, P1, P2, SI) and
    ``plant.supply_pressure`` (the receiver, Pa), e.g. :class:`plant.PneumaticGantry`.

    Parameters
    ----------
    plant : object
        With ``state`` (``(n_axes, 4)``) and ``supply_pressure``.
    """

    def __init__(self, plant: Any) -> None:
        if not (hasattr(plant, "state") and hasattr(plant, "supply_pressure")):
            raise MPCTypeError(f"plant must have state and supply_pressure attributes (a PneumaticGantry), "
                               f"got {type(plant).__name__}")
        self.plant = plant

    def bind(self, params: Any, Ts: float) -> None:
        """Nothing to bind: the state is read, not estimated.

        Parameters
        ----------
        params : object
            The controller's bench (unused).
        Ts : float
            The controller's sampling period in s (unused).
        """

    def reset(self) -> None:
        """Nothing to forget."""

    def note_bad_sample(self) -> None:
        """Nothing to do: the measurement is not used."""

    def estimate(self, y: Any, u_applied: Any) -> tuple[np.ndarray, float]:
        """The plant's axes' states ``(n_axes, 4)`` and receiver pressure (Pa).

        Parameters
        ----------
        y : array_like
            Measured positions in mm (unused).
        u_applied : array_like
            Commands held over the last sample, V (unused).
        """
        return np.asarray(self.plant.state, dtype=float).copy(), float(self.plant.supply_pressure)

    def __repr__(self) -> str:
        return "state feedback"


def _per_axis(name: str, value: Any, n: int, low: float = 0.0) -> np.ndarray:
    """A weight given once or per axis, finite and >= ``low``, as a length-``n`` array."""
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    except (TypeError, ValueError):
        raise MPCValueError(f"{name} must be a number or one number per axis ({n}), got {value!r}") from None
    if not np.all(np.isfinite(arr)) or np.any(arr < low):
        raise MPCValueError(f"{name} must be finite and >= {low:g} (one or one per axis), got {value!r}")
    return arr


def _check_constraints(c: Any, n: int) -> Constraints:
    if not isinstance(c, Constraints):
        raise MPCTypeError(f"constraints must be a Constraints, got {type(c).__name__}")
    if c.n_axes not in (None, n) or (c.joint is not None and c.joint.nu != n):
        raise MPCValueError(f"constraints must be for {n} axes (per-axis limits and joint columns), got {c.n_axes}")
    if not (np.all(np.isfinite(c.vector("u_min", n))) and np.all(np.isfinite(c.vector("u_max", n)))):
        raise MPCValueError("constraints must have a finite command range u_min..u_max (V) on every axis")
    if c.has_y_limits and not c.soft_output:
        raise MPCValueError("constraints.soft_output must be True: the gantry NMPC softens the stroke limits "
                            "(slack penalty); the command, slew and joint limits are hard")
    return c


class GantryNMPC(NonlinearMPC):
    """Nonlinear MPC of an N-axis gantry with the contour weight (module docstring).

    Parameters
    ----------
    params : sequence of plant.CylinderParams
        One per axis (as :class:`plant.PneumaticGantry`).
    carried_by : sequence of (int or None), optional
        Mounting, as :class:`plant.PneumaticGantry`.
    supply : plant.SupplyParams, optional
        The shared supply; default ``SupplyParams()``.
    horizon : int, optional
        Prediction horizon N in samples. Default 20.
    Ts : float, optional
        Sampling period (s). Default 0.01.
    constraints : Constraints, optional
        Per-axis (or scalar) limits, finite command ranges, soft stroke limits, optional joint
        limits. Default: the bench's limits on every axis.
    q : float or sequence of float, optional
        Output weights (mm⁻²), >= 0. Default 1.
    lam : float or sequence of float, optional
        Move weights λ_j (V⁻²), >= 0. Default 3 (the one-axis NMPC's).
    contour_weight : float, optional
        κ >= 1 of :mod:`mpc.contour_error`. Default 1 (the plain tracking cost).
    u0 : float, sequence of float or None, optional
        Commands before the first step (V), each within its range. Default neutral.
    solver : {"rti", "ipopt"}, optional
        As :class:`~mpc.nmpc.NonlinearMPC`. Default ``"rti"``.
    estimator : GantryStateFeedback, a gantry or None, optional
        Where :meth:`step` gets the state: a :class:`GantryStateFeedback`, or a plant with
        ``state`` and ``supply_pressure`` (wrapped in one). None: only :meth:`step_state`.
    substeps, max_iter, max_cpu_time, smoothing, formulation, cache_dir, block
        As :class:`~mpc.nmpc.NonlinearMPC` (``smoothing``: default
        :data:`mpc.nmpc.gantry_model.GANTRY_SMOOTHING`).
    qpsol : str, optional
        CasADi conic plugin of the real-time iteration's condensed QP (dense,
        :mod:`.condensed_rti`) and of the cold start's Gauss-Newton steps. Default ``"qpoases"``
        (an active-set method, warm in its dense mode on the small condensed QP).
    jit : bool or None, optional
        Compile the per-sample RTI's linearisation and the warm-start simulation through the
        on-disk cache (default: whenever gcc is found). The cold start (IPOPT, exact Hessian)
        and ``solver="ipopt"`` run interpreted. The first construction of a problem compiles
        for about a minute; later ones load the library.
    model : SmoothGantryModel, optional
        A prebuilt model (``params``, ``carried_by``, ``supply`` and ``smoothing`` are then ignored).
    """

    def __init__(self, params: Sequence[Any] | None = None, carried_by: Sequence[int | None] | None = None,
                 supply: SupplyParams | None = None, horizon: int = 20, Ts: float = 0.01,
                 constraints: Constraints | None = None, q: Any = 1.0, lam: Any = 3.0, contour_weight: float = 1.0,
                 u0: Any = None, solver: str = "rti", *, estimator: Any = None, substeps: int = 4,
                 max_iter: int | None = None, max_cpu_time: float | None = None, qpsol: str = "qpoases",
                 smoothing: Smoothing | None = None, jit: bool | None = None, formulation: str | None = None,
                 cache_dir: str | os.PathLike | None = None, block: int | None = None,
                 model: SmoothGantryModel | None = None) -> None:
        import casadi as ca

        self.model = check_model(model) if model is not None else SmoothGantryModel(params, carried_by, supply,
                                                                                     smoothing)
        n = self.n_axes = self.model.n_axes
        N, Ts = check_horizon("horizon", horizon), check_period("Ts", Ts)
        c = _check_constraints(Constraints(u_min=[0.0] * n, u_max=[10.0] * n, du_max=[0.5] * n, y_min=[0.0] * n,
                                           y_max=[500.0] * n) if constraints is None else constraints, n)
        kappa = check_real("contour_weight", contour_weight)
        if not kappa >= 1.0:
            raise MPCValueError(f"contour_weight must be >= 1 (how much more the error normal to the path "
                                f"counts than the lag along it), got {kappa}")
        if not isinstance(solver, str) or solver not in ("rti", "ipopt"):
            raise MPCValueError(f"solver must be one of ('rti', 'ipopt'), got {solver!r}")
        self.q, self.contour_weight = _per_axis("q", q, n), kappa
        lam_v = _per_axis("lam", lam, n)
        self.params, self.horizon, self.Ts, self.constraints, self.solver = self.model.params, N, Ts, c, solver
        self.u0 = self._check_u(u0, "u0") if u0 is not None else np.array(
            [initial_command(None, c.axis(j)) for j in range(n)])
        self.substeps = check_int_in_range("substeps", substeps, 1, MAX_SUBSTEPS)
        self.block = check_block(block, N, c, solver)
        max_iter, max_cpu_time = check_budgets(max_iter, max_cpu_time)
        self.jit, self.hessian, self._use_mx = check_method(ca, solver, qpsol, jit, None, formulation, None)
        self.jit = self.jit and solver == "rti"                 # IPOPT runs interpreted (_build_solvers_unchecked)
        self._use_mx = self._use_mx if formulation is not None else self.jit
        self.q_y, self.lam = tuple(self.q), tuple(lam_v)      # the cold-start cache's key (hashable)
        self._lam_v, self._qpsol = lam_v, qpsol
        self._estimator = None
        self.estimator = estimator                           # checked before the (slow) build
        self._F = self.model.discretize(Ts, self.substeps, nested=self._use_mx)
        self._sim = interval_simulation(ca, self._F, self.model, self.block, N // self.block)
        self._ocp = self._build_ocp(ca, c, self._use_mx)
        self._cold, self.cache_entries, self._soft, self._rule = None, {}, None, None
        if self.jit:
            self._cache = CompiledCache(resolve_cache_dir(cache_dir), COMPILER, jit_flags(None, _JIT_FLAGS))
        elif cache_dir is not None:
            resolve_cache_dir(cache_dir)
        self._build_solvers(ca, max_iter, max_cpu_time, {})
        self._sim_dense = DenseCall(self._sim)              # the warm start's simulation, zero-copy
        self.reset()

    # ------------------------------------------------------------------ hooks of NonlinearMPC
    def _build_ocp(self, ca: Any, c: Constraints, use_mx: bool) -> OCP:
        return build_gantry_ocp(ca, self._F, self.model, self.horizon, c, self._lam_v, use_mx, self.block)

    def _clip(self, du: Any) -> np.ndarray:
        return clip_moves(self.constraints, du, self.u_prev)

    def _build_solvers_unchecked(self, ca: Any, max_iter: int | None, max_cpu_time: float | None,
                                 extra: dict) -> None:
        """``solver="rti"``: the condensed real-time iteration (:class:`.condensed_rti.CondensedRTI`:
        one evaluation of the linearisation per step, the states eliminated, a dense QP),
        its linearisation and the warm-start simulation compiled into one library of the
        on-disk cache with the JIT. ``"ipopt"`` runs interpreted, as the cold start's
        exact-Hessian IPOPT does (its source is too large to compile in reasonable time)."""
        if self.solver != "rti":
            super()._build_solvers_unchecked(ca, max_iter, max_cpu_time, extra)
            return
        ocp = self._ocp
        lin = linearisation(ca, ocp)
        if self.jit:
            index = self._cache.key(_fingerprint(ca, ocp, self._sim, "gantry-condensed-rti", {}, {}, condensed=True))
            found = self._cache.lookup(index)
            if found is None or not all(_loads(ca, e, lin.name()) for e in found.values()):
                found = self._cache.entries({"rti": function_source(ca, "gantry_rti", [lin, self._sim])})
                self._cache.record(index, found)
            lib = str(found["rti"].path)
            lin, self._sim = ca.external(lin.name(), lib), ca.external(self._sim.name(), lib)
            self.cache_entries = dict(found)
        hess = gauss_newton_hessian(ca, ocp, _HESS_REG, upper=False)
        self._nlp_solver = CondensedRTI(ca, ocp, lin, hess, self._qpsol, condensed_qp_options(self._qpsol),
                                        _HESS_REG, 1 if max_iter is None else max_iter, SPARSE_QPSOL,
                                        uncondensed_qp_options(SPARSE_QPSOL))

    # ------------------------------------------------------------------ public API
    @property
    def nu(self) -> int:
        """Inputs (one command per axis)."""
        return self.n_axes

    @property
    def ny(self) -> int:
        """Outputs (one position per axis)."""
        return self.n_axes

    @property
    def estimator(self) -> Any:
        """Where :meth:`step` gets the state (a :class:`GantryStateFeedback`, or None)."""
        return self._estimator

    @estimator.setter
    def estimator(self, estimator: Any) -> None:
        if estimator is not None and not isinstance(estimator, GantryStateFeedback):
            estimator = GantryStateFeedback(estimator)
        self._estimator = estimator

    @property
    def plausibility(self) -> None:
        """None: no rule of its own (the loop's guards judge one axis)."""
        return None

    def reset(self, u0: Any = None) -> None:
        """Forget the warm start, the plan and the counters (:meth:`NonlinearMPC.reset`).

        Parameters
        ----------
        u0 : float, sequence of float or None, optional
            New initial commands (V), each within its range; None keeps the current ones.
        """
        if u0 is not None:
            self.u0 = self._check_u(u0, "u0")
        super().reset()
        self.u_prev = self.u0.copy()

    def set_applied(self, u: Any) -> None:
        """Tell the controller the commands the plant really has (:meth:`NonlinearMPC.set_applied`).

        Parameters
        ----------
        u : float or sequence of float
            The commands in force (V), finite and within the command and joint limits; else
            ``MPCValueError``, the state unchanged.
        """
        self.u_prev = self._check_u(u, "u")

    def step(self, y: Any, w: Any) -> np.ndarray:
        """One sample (:class:`mpc.Controller`): the state from the estimator, then :meth:`step_state`.

        Parameters
        ----------
        y : array_like, shape (n_axes,)
            Measured positions (mm; state feedback does not use them).
        w : array_like, shape (n_axes,) or (horizon, n_axes)
            Setpoints (mm): held, or the previewed path ``w(t+1) … w(t+N)``.

        Returns
        -------
        numpy.ndarray, shape (n_axes,)
            The commands (V), within the hard limits.
        """
        if self._estimator is None:
            raise MPCValueError("step(y, w) needs an estimator (GantryNMPC(..., estimator=gantry)); "
                                "without one call step_state(states, w, receiver)")
        yv = np.asarray(y, dtype=float).ravel()
        if yv.size != self.n_axes:
            raise MPCValueError(f"y must hold one position per axis ({self.n_axes}), got shape {np.shape(y)}")
        wv = self._check_w(w)
        states, receiver = self._estimator.estimate(yv, self.u_prev)
        return self.step_state(states, wv, receiver)

    def step_state(self, states: Any, w: Any, receiver: float | None = None) -> np.ndarray:  # type: ignore[override]
        """One sample from a known state: solve the OCP and return u(t).

        Parameters
        ----------
        states : array_like, shape (n_axes, 4)
            (x [m], v [m/s], P1 [Pa], P2 [Pa]) per axis; x within 10 % of the stroke.
        w : array_like, shape (n_axes,) or (horizon, n_axes)
            Setpoints (mm).
        receiver : float or None
            Receiver pressure (Pa abs), > 0; needed unless the supply is constant.

        Returns
        -------
        numpy.ndarray
            The commands (V), within the hard limits; on a failed solve the fallback of
            :class:`~mpc.nmpc.NonlinearMPC` (counted in ``counters``).
        """
        S = self._check_states(states)
        if self.model.has_receiver:
            if receiver is None:
                raise MPCValueError("receiver (the receiver pressure, Pa) is needed: the model has a receiver state")
            receiver = check_real("receiver", receiver)
            if not receiver > 0.0:
                raise MPCValueError(f"receiver must be a pressure > 0 Pa, got {receiver}")
        wv = self._check_w(w)
        z0 = self.model.to_scaled(S, receiver)
        x0, lg0, lx0 = self._initial_guess(z0)
        Wk = contour_weights(wv, self.q, self.contour_weight).reshape(self.n_axes, self.horizon,
                                                                         self.n_axes, self.horizon)
        nodes = np.arange(self.block - 1, self.horizon, self.block)
        Wn = np.stack([Wk[:, k, :, k].ravel(order="F") for k in nodes], axis=1)
        p = np.concatenate([z0, self.u_prev, wv.ravel(), Wn.ravel(order="F")])
        return self._solve_step(x0, p, lg0, lx0).copy()

    @staticmethod
    def _as_command(u: Any) -> np.ndarray:
        return np.array(u, dtype=float)

    # ------------------------------------------------------------------ checks and warm start
    def _check_u(self, u: Any, name: str) -> np.ndarray:
        n, c = self.n_axes, self.constraints
        try:
            arr = np.broadcast_to(np.asarray(u, dtype=float), (n,)).copy()
        except (TypeError, ValueError):
            raise MPCValueError(f"{name} must be one command per axis ({n}) in V, got {u!r}") from None
        lo, hi = c.vector("u_min", n), c.vector("u_max", n)
        if not np.all(np.isfinite(arr)) or np.any(arr < lo) or np.any(arr > hi):
            raise MPCValueError(f"{name} must be finite and within [u_min, u_max] = [{lo.tolist()}, {hi.tolist()}] V, "
                                f"got {u!r}")
        if c.joint is not None and c.joint.violation(arr) > 0.0:
            raise MPCValueError(f"{name} = {arr.tolist()} breaks the joint limits of constraints")
        return arr

    def _check_states(self, states: Any) -> np.ndarray:
        n = self.n_axes
        try:
            S = np.asarray(states, dtype=float)
        except (TypeError, ValueError):
            raise MPCTypeError(f"states must be ({n}, 4) numbers (x [m], v [m/s], P1 [Pa], P2 [Pa] per axis)") from None
        if S.shape != (n, 4) or not np.all(np.isfinite(S)):
            raise MPCValueError(f"states must be ({n}, 4) finite numbers (x, v, P1, P2 per axis, SI), got shape "
                                f"{S.shape}")
        L = np.array([p.L for p in self.params])
        if np.any(S[:, 0] < -0.1 * L) or np.any(S[:, 0] > 1.1 * L) or np.any(S[:, 2:] <= 0.0):
            raise MPCValueError(f"states must have x within the strokes {L.tolist()} m (10 % margin; SI units: m, "
                                f"not mm) and pressures > 0 Pa, got {S.tolist()}")
        return S

    def _check_w(self, w: Any) -> np.ndarray:
        n, N = self.n_axes, self.horizon
        try:
            wv = np.asarray(w, dtype=float)
        except (TypeError, ValueError):
            raise MPCTypeError("w must be numbers (mm)") from None
        if wv.shape == (n,):
            wv = np.tile(wv, (N, 1))
        if wv.shape != (N, n) or not np.all(np.isfinite(wv)):
            raise MPCValueError(f"w must be finite setpoints (mm) of shape ({n},) or (horizon, {n}) = ({N}, {n}), "
                                f"got shape {wv.shape}")
        return wv

    def _initial_guess(self, z0: np.ndarray, d: float = 0.0) -> tuple[np.ndarray, Any, Any]:
        """The shifted previous solution (a cold start: ``u_prev`` held), the states
        re-simulated from ``z0`` (:meth:`NonlinearMPC._initial_guess`)."""
        o, nz, n = self._ocp, self.model.nz, self.n_axes
        M = o.nodes // n
        lg = lx = None
        if self._guess is None:
            x = np.zeros(o.lbx.size)
            x[o.iU] = self.u_prev
        else:
            x, lg, lx = self._shifted_guess()
        lo, hi = o.lbx[o.iU], o.ubx[o.iU]
        x[o.iU] = np.clip(x[o.iU], lo, hi)
        Z = self._sim_dense(z0, x[o.iU].T)[0].T.ravel()
        x[:nz] = z0
        x[nz:o.nZ] = np.clip(Z, o.lbx[nz:o.nZ], o.ubx[nz:o.nZ]) if np.all(np.isfinite(Z)) else np.tile(z0, M)
        return x, lg, lx

    def __repr__(self) -> str:
        return f"GantryNMPC({self.solver}, {self.n_axes} axes, κ = {self.contour_weight:g})"
