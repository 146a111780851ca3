"""Nonlinear MPC of the pneumatic bench: multiple shooting, RK4, CasADi NLP solvers.

The optimal control problem over ``N = horizon`` samples, in the cost shape of DMC
(paper eq 20) with the limits of :class:`mpc.constraints.Constraints`::

    min   q_y Σ_{k=1..N} (y_k − w_k)²  +  λ Σ_{k=0..N-1} Δu_k²  +  slack_l1 Σ s_k + slack_l2 Σ s_k²
    s.t.  z_0 = ẑ(t),   z_{k+1} = F(z_k, u_k)                         (RK4 of eqs 1-10, smooth)
          u_min <= u_k <= u_max,   du_min <= Δu_k = u_k − u_{k−1} <= du_max,   u_{−1} = u(t−1)
          y_min − s_k <= y_k <= y_max + s_k,   s_k >= 0                (soft stroke limits)

with ``y_k`` the position of ``z_k`` in mm and ``w_k`` the setpoints in mm. Decision
variables are the scaled states ``z_0..z_N`` (multiple shooting), the commands ``u_0..u_{N-1}``
and the slacks (:mod:`.ocp` builds the NLP). ``F`` also takes the estimated force
disturbance ``F_d`` (a parameter, constant over the horizon; :meth:`NonlinearMPC.step`),
which makes the NMPC offset-free. With move blocking (``block`` > 1, the RTI's default) the
commands are held over intervals of ``block`` samples and the sums run over the interval
ends, the tracking weight multiplied by ``block`` (:mod:`.ocp`).

Solvers
-------
``"rti"`` (default): the real-time iteration, one Gauss-Newton SQP step per sample from the
shifted previous solution, condensed (:class:`.condensed_rti.CondensedRTI`: one evaluation of
the linearisation, the shooting states eliminated exactly, a dense QP in the commands and
slacks), its functions compiled with gcc whenever it is found, the libraries cached on disk
(:mod:`.jit_cache`): the configuration meant to meet the bench's sample (docs/nmpc.md
measures it). ``"rti-sqp"``: the same step taken by CasADi's ``sqpmethod`` limited to one
iteration on the uncondensed (sparse) QP, the earlier default, slower. ``"ipopt"``: IPOPT to
convergence at every sample, accurate but slower than the sample.

Cold start. From the trivial guess (the command held, the piston at rest) the valve sits in
its dead zone, where the model's sensitivity to the command vanishes: a single RTI step then
hardly moves (or moves the wrong way), and IPOPT needs many iterations or does not converge
(docs/nmpc-benchmarks.md). So the first call after construction or :meth:`~NonlinearMPC.reset`
(and the call after a solver error) solves to convergence: three Gauss-Newton steps (the
per-sample method's: condensed for ``"rti"``, ``sqpmethod``'s otherwise), which leave the
dead zone, then IPOPT with the exact Hessian and an iteration budget only. The RTI
continues from that optimum; its first move is the converged one.

``sqpmethod`` run to convergence is not offered: with a line search its iterates cycle on
this problem from rest (docs/nmpc-benchmarks.md); the RTI follows the optimum over time instead.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import threading
import time
import warnings
import weakref
from typing import Any, Mapping, Sequence

import numpy as np

from link.udp.protocol import check_actuation_offset

from .._validation import check_applied, check_horizon, check_int_in_range, check_period, check_real
from ..constraints import Constraints, initial_command
from ..errors import MPCTypeError, MPCValueError
from ..plausibility import Plausibility
from .arguments import (SOLVERS, check_block, check_budgets, check_method, check_options, default_qpsol,
                        is_ekf_name, is_scalar, option_error, resolve_constraints)
from .compiled import build_compiled, jit_flags, strip_jit_options
from .condensed_rti import CondensedRTI, DenseCall, linearisation
from .ekf import ExtendedKalmanFilter
from .estimators import EKFEstimator, Estimator, as_estimator
from .jit_cache import CacheEntry, CompiledCache, resolve_cache_dir
from .model import MAX_SUBSTEPS, SmoothCylinderModel, Smoothing
from .ocp import OCP, block_function, build_ocp, gauss_newton_hessian
from .records import NMPCCounters, SolveRecord
from .solvers import (COMPILER, SPARSE_QPSOL, condensed_qp_options, ipopt_options, rti_options,
                      uncondensed_qp_options)

__all__ = ["NonlinearMPC", "SOLVERS"]

_log = logging.getLogger(__name__)

_IPOPT_OK = {"Solve_Succeeded", "Solved_To_Acceptable_Level"}
_ITERATION_LIMIT = {"Maximum_Iterations_Exceeded", "Maximum_CpuTime_Exceeded", "Maximum_WallTime_Exceeded"}
_COLD_GN_STEPS = 3
"""Gauss-Newton SQP steps of a cold start before IPOPT (module docstring)."""
_COLD_IPOPT_ITER = 300
"""Iteration budget of the cold-start IPOPT solve (no time budget: deterministic)."""
_RELAX_TOL_MM = 1e-3
"""Slack (mm) above which a rescued plan counts as violating the hard stroke limits, so the
next sample starts with the rescue (:meth:`NonlinearMPC._solve_hard_or_relaxed`)."""
_RESCUE_ITER = 1000
"""Iteration budget of the minimum-violation rescue of hard stroke limits (rare; the
softened problem with its large L1 weight needs far more iterations than a warm solve)."""
_IPOPT_ITER = 150
"""Default iteration budget of a warm-started IPOPT solve: with an active stroke limit a
solve needs many more than without (docs/nmpc-benchmarks.md)."""
_HESS_REG = 1e-3
"""Levenberg-Marquardt term of the Gauss-Newton Hessian."""
_JIT_FLAGS = ("-O2",)
"""Compiler flags of the JIT (``solver_options={"jit_options": {"flags": [...]}}`` replaces them)."""


_COLD_CACHE: "weakref.WeakKeyDictionary[SmoothCylinderModel, dict]" = weakref.WeakKeyDictionary()
"""Cold-start solvers per model and problem (they hold no state of a controller, so the
controllers of one model and problem share them); each entry carries a lock, held over a
cold start, since a solver's ``stats()`` are those of its last call."""


def _is_power_of_ten(n: int) -> bool:
    """Rate limit of the warnings: the 1st, 10th, 100th, ... occurrence."""
    return n >= 1 and str(n).rstrip("0") == "1"


class NonlinearMPC:
    """Nonlinear MPC with the smooth physics model of the bench (see module docstring).

    Parameters
    ----------
    params : plant.CylinderParams
        Bench parameters; the prediction model is :class:`SmoothCylinderModel` of them.
    horizon : int, optional
        Prediction and control horizon N in samples, in ``[1, MAX_HORIZON]`` (1000). Default 20
        (the paper's p = m).
    Ts : float, optional
        Sampling period in s, within :data:`mpc._validation.SAMPLING_PERIOD_RANGE`
        (0.002-0.05 s: the bench's physics; the integration of the valves fails beyond).
        Default 0.01.
    constraints : Constraints, optional
        Voltage, slew and stroke limits. Default :data:`mpc.constraints.BENCH_CONSTRAINTS`.
        The command range must be finite (the valve model is defined on it).
    q_y : float, optional
        Weight of the squared tracking error in mm², >= 0. Default 1.0.
    lam : float, optional
        Weight λ of the squared moves in V², >= 0. Default 3.0, not the paper's 80 (which is
        tuned for DMC's linear model): with λ = 80 the optimum itself overshoots a step, even
        on its own model, and on the bench the stiction the smooth model lacks then holds
        the piston there, since the move back costs more in λ·Δu² than the remaining error
        saves; with λ = 3 the move back is cheap (figures: docs/nmpc.md).
    u0 : float or None, optional
        Command before the first step in V, within the command range. Default None:
        :data:`mpc.constraints.NEUTRAL_COMMAND` (5.0 V) when the range holds it, else the
        range's middle (:func:`mpc.constraints.initial_command`, every controller's default).
    solver : {"rti", "rti-sqp", "ipopt"}, optional
        NLP method, see :data:`SOLVERS`. Default ``"rti"`` (the condensed real-time iteration,
        the configuration meant to meet the sample); ``"rti-sqp"`` takes the same step with
        ``sqpmethod`` on the uncondensed QP (the earlier default, slower); ``"ipopt"`` solves
        to convergence every sample. With hard stroke limits (``constraints.soft_output``
        False) ``"rti"`` is taken as ``"rti-sqp"`` (the :attr:`solver` attribute says so): a
        linearised QP the hard limits make infeasible has no condensed answer, and the
        minimum-violation rescue of the condensed step let a piston run up to a hard limit
        overrun it by 0.6 mm where ``sqpmethod``'s step held it (``tests/mpc/test_nmpc.py``).
    substeps : int, optional
        RK4 steps per sample (the pressure dynamics are stiff near the ends), in
        ``[1, MAX_SUBSTEPS]`` (100). Default 4.
    max_iter : int or None, optional
        Iteration budget of one solve (default 150 for ipopt, 1 for rti). The cold start
        (module docstring) has its own budget.
    max_cpu_time : float or None, optional
        CPU- and wall-time budget of one IPOPT solve in s. Default None: no time budget,
        so whether a solve succeeds does not depend on the load of the machine.
    qpsol : str or None, optional
        QP solver of the Gauss-Newton steps, a CasADi conic plugin: for ``"rti"`` the dense
        solver of the condensed QP (an ill-conditioned one goes to ``"proxqp"`` on the
        uncondensed QP, :mod:`.condensed_rti`), for ``"rti-sqp"`` and the cold start of
        ``"ipopt"`` the solver of ``sqpmethod``'s sparse QP. Default None: ``"daqp"`` for
        ``"rti"`` (``"qpoases"``, which prints a banner on construction, gives the same
        moves), ``"proxqp"`` otherwise (the fastest measured on the sparse QP; ``"osqp"`` and
        ``"qpoases"`` give the same moves there, ``"qrqp"`` and ``"daqp"`` returned wrong steps).
    smoothing : Smoothing, optional
        Widths of the smooth approximations of the model.
    jit : bool or None, optional
        Compile the functions the solvers evaluate (the NLP's derivatives for the per-sample
        solver and the cold start, the warm-start simulation) with gcc, through the on-disk
        cache of :mod:`mpc.nmpc.jit_cache`: the first construction of a problem compiles
        (the times: docs/nmpc.md), every later one, in any process, loads the libraries; the
        evaluations are faster than interpreted. Default None: whenever gcc is
        found (said once through :mod:`logging` when it is not). The compiler flags (default
        ``-O2``, part of the cache key) can be set with
        ``solver_options={"jit_options": {"flags": [...]}}``; CasADi's own JIT options
        (``jit``, ``compiler``, ``jit_options``, ...) are not passed on.
    formulation : {"sx", "mx", None}, optional
        Expression graph of the NLP: ``"sx"`` (fully expanded, fastest interpreted) or
        ``"mx"`` (the RK4 stage function mapped over the horizon, small enough to JIT).
        Default None: ``"mx"`` with the JIT, else ``"sx"``.
    hessian : {"gauss-newton", "exact", None}, optional
        Hessian of the Lagrangian: ``"gauss-newton"``, the constant Hessian of the
        (quadratic) cost plus a 1e-3 Levenberg-Marquardt term (free to evaluate, positive
        definite, only linearly convergent), or ``"exact"`` (CasADi's AD). Default None:
        Gauss-Newton for ``rti`` (the classical real-time iteration), exact for ``ipopt``.
        The exact Hessian with ``rti`` is rejected (MPCValueError): one regularised
        exact-Hessian step per sample goes astray on this problem.
    solver_options : mapping, optional
        Extra options merged into the CasADi options of the per-sample solver: of the
        condensed QP's conic plugin for ``"rti"``, of ``sqpmethod`` or IPOPT otherwise (plugin
        options nested as CasADi expects, e.g. ``{"ipopt.tol": 1e-6}``).
    model : SmoothCylinderModel, optional
        A prebuilt model of ``params`` to share between controllers and filters
        (``smoothing`` is then ignored).
    block : int or None, optional
        Move blocking: samples per shooting interval, a divisor of ``horizon``; the command
        is held over each interval, the cost and the stroke limits still see every sample.
        Default None: 2 for ``solver="rti"`` or ``"rti-sqp"`` when ``horizon`` is even and the stroke limits
        are soft or absent (10 intervals for the default 20: a smaller QP than one interval
        per sample, what the default needs to meet the sample time, docs/nmpc-benchmarks.md),
        else 1. Hard stroke limits get 1: the plan's slew limit
        applies between intervals, so a blocked plan brakes at half the rate the bench can,
        and near a hard limit its QP would have no solution where the bench could still
        stop. IPOPT gets 1: it does not meet the sample either way, and its warm start
        suffers from a plan shifted only every other sample.
    cache_dir : str, os.PathLike or None, optional
        Folder of the compiled libraries (with the JIT). Default None:
        :func:`mpc.nmpc.jit_cache.default_cache_dir` (``$PNEUMATIC_MPC_NMPC_CACHE``, else
        ``$XDG_CACHE_HOME/pneumatic-mpc/nmpc``, else ``~/.cache/pneumatic-mpc/nmpc``).
        Created if missing; an existing file or a folder that cannot be written raises
        ``MPCValueError``, another type ``MPCTypeError``.
    estimator : "ekf", Estimator, ExtendedKalmanFilter or None, optional
        Where the state the OCP starts from comes from, when :meth:`step` is given the
        measured position (:mod:`mpc.nmpc.estimators`): ``"ekf"`` (default), an
        :class:`~mpc.nmpc.ExtendedKalmanFilter` of ``params`` on this controller's model,
        period and substeps, without a disturbance state;
        :class:`~mpc.nmpc.estimators.StateFeedback` ``(plant)`` for a plant that exposes its
        state; :class:`~mpc.nmpc.estimators.EKFEstimator` or a bare
        :class:`~mpc.nmpc.ExtendedKalmanFilter` (e.g. one with ``disturbance_std``, for
        offset-free control); None: no estimator, the controller is stepped with state
        vectors only (:meth:`step_state`). A filter takes this controller's ``Ts``; one built
        with another ``Ts`` raises ``MPCValueError`` naming both.
    u_min, u_max : float or None, optional
        Shorthand for ``constraints=Constraints(u_min=u_min, u_max=u_max)`` (the command
        range only, as for :class:`mpc.DMC`; :func:`mpc.constraints.command_limits`); with
        ``constraints`` they must equal its limits. The NMPC needs a finite range.
    actuation_offset : float, optional
        The loop's actuation offset ``D`` (s): a command computed at sample ``k`` acts at
        ``k·Ts + D`` (a bench over a link, :mod:`link.udp.session`; ``run_closed_loop(...,
        actuation_offset=D)``), the one before holding until then. The OCP then starts from
        the state advanced by ``D`` under the command in force (its intervals start at
        ``k·Ts + D``, where its first move acts), and the estimator predicts each sample
        with both commands (:meth:`ExtendedKalmanFilter.bind_offset`), as the DMC family's
        :func:`mpc.step_response.delayed` model does. 0, or in ``(0.1 ms, Ts − 0.1 ms]``.
        Default 0.

    Attributes
    ----------
    last_record : SolveRecord or None
        Record of the last ``step``.
    counters : NMPCCounters
        Totals since construction or ``reset``.
    jit : bool
        Whether the per-sample solver is JIT-compiled.
    estimator : Estimator or None
        The estimator of :meth:`step` (settable: a new one is bound to ``Ts`` and reset).
    u_prev : float
        The command in force at the plant (the last move, or :meth:`set_applied`'s).
    cache_entries : dict of str to CacheEntry
        With the JIT, the libraries loaded (``"rti"``: the Gauss-Newton step's functions, the
        condensed iteration's linearisation or ``sqpmethod``'s, and the simulation;
        ``"ipopt"``: the exact-Hessian ones), each with whether this construction compiled
        it; empty without the JIT.

    Notes
    -----
    The default's start-up, time per sample and 150 mm move against issue 30's targets:
    docs/nmpc.md (``benchmarks/bench_nmpc_targets.py``); the other configurations:
    docs/nmpc-benchmarks.md.
    """

    def __init__(
        self,
        params: Any,
        horizon: int = 20,
        Ts: float = 0.01,
        constraints: Constraints | None = None,
        q_y: float = 1.0,
        lam: float = 3.0,
        u0: float | None = None,
        solver: str = "rti",
        *,
        substeps: int = 4,
        max_iter: int | None = None,
        max_cpu_time: float | None = None,
        qpsol: str | None = None,
        smoothing: Smoothing | None = None,
        jit: bool | None = None,
        solver_options: Mapping[str, Any] | None = None,
        model: SmoothCylinderModel | None = None,
        formulation: str | None = None,
        hessian: str | None = None,
        cache_dir: str | os.PathLike | None = None,
        block: int | None = None,
        estimator: Any = "ekf",
        u_min: float | None = None,
        u_max: float | None = None,
        actuation_offset: float = 0.0,
    ) -> None:
        import casadi as ca

        N = check_horizon("horizon", horizon)
        Ts = check_period("Ts", Ts)
        offset = check_actuation_offset(actuation_offset, Ts, MPCValueError)
        c = resolve_constraints(constraints, u_min, u_max)
        estimator = as_estimator(estimator) if not is_ekf_name(estimator) else estimator
        q_y, lam, u0 = check_options(c, q_y, lam, u0, solver)
        if solver == "rti" and c.has_y_limits and not c.soft_output:   # hard stroke limits (docstring)
            solver = "rti-sqp"
        substeps = check_int_in_range("substeps", substeps, 1, MAX_SUBSTEPS)
        block = check_block(block, N, c, solver)
        max_iter, max_cpu_time = check_budgets(max_iter, max_cpu_time)
        qpsol = default_qpsol(solver) if qpsol is None else qpsol
        jit, hessian, use_mx = check_method(ca, solver, qpsol, jit, hessian, formulation, solver_options)

        self.params, self.horizon, self.Ts, self.constraints = params, N, Ts, c
        self.q_y, self.lam, self.u0, self.solver = q_y, lam, u0, solver
        self.substeps, self.hessian, self.jit = substeps, hessian, jit
        self._use_mx = use_mx
        self.model = model if model is not None else SmoothCylinderModel(params, smoothing)
        self._F = self.model.discretize(Ts, substeps, disturbance=True)
        self.actuation_offset = offset
        self._F_offset = self.model.discretize(offset, substeps, disturbance=True) if offset > 0.0 else None
        self.block = block
        self._sim = block_function(ca, self._F, block).mapaccum("sim", N // block)
        self._ocp = build_ocp(ca, self._F, self.model, params, N, c, q_y, lam, use_mx, block)
        self._qpsol = qpsol
        self._cold: tuple[Any, Any, Any] | None = None  # (Gauss-Newton step, IPOPT, lock), on first use
        self.cache_entries: dict[str, CacheEntry] = {}
        if jit:
            self._cache = CompiledCache(resolve_cache_dir(cache_dir), COMPILER,
                                        jit_flags(solver_options, _JIT_FLAGS))
        elif cache_dir is not None:
            resolve_cache_dir(cache_dir)  # checked even when unused
        self._build_solvers(ca, max_iter, max_cpu_time, dict(solver_options or {}))
        self._sim_dense = DenseCall(self._sim)           # the warm start's simulation, zero-copy
        self._soft: tuple[OCP, Any] | None = None        # minimum-violation rescue, on first use
        self._rule: Plausibility | None = None
        self._estimator: Estimator | None = None
        self.estimator = estimator
        self.reset()

    # ------------------------------------------------------------------ construction
    def _solver_options(self, ca: Any, ocp: OCP, solver: str, hessian: str, max_iter: int | None,
                        max_cpu_time: float | None, qpsol: str, extra: dict) -> dict[str, Any]:
        """The CasADi options of one ``nlpsol`` on ``ocp``: IPOPT or the one-step SQP of the RTI."""
        opts: dict[str, Any] = {}
        if solver == "ipopt":
            opts.update(ipopt_options(_IPOPT_ITER if max_iter is None else max_iter, max_cpu_time))
        else:
            opts.update(rti_options(qpsol, 1 if max_iter is None else max_iter))
        if hessian == "gauss-newton":
            opts["hess_lag"] = gauss_newton_hessian(ca, ocp, _HESS_REG, upper=solver == "ipopt")
        opts.update(extra)
        return opts

    def _make_solver(self, ca: Any, ocp: OCP, solver: str, hessian: str, max_iter: int | None,
                     max_cpu_time: float | None, qpsol: str, extra: dict) -> Any:
        """One interpreted CasADi ``nlpsol`` on ``ocp``: IPOPT or the one-step SQP of the RTI."""
        opts = self._solver_options(ca, ocp, solver, hessian, max_iter, max_cpu_time, qpsol, extra)
        return ca.nlpsol("nmpc", "ipopt" if solver == "ipopt" else "sqpmethod", ocp.nlp, opts)

    def _build_solvers(self, ca: Any, max_iter: int | None, max_cpu_time: float | None,
                       extra: dict) -> None:
        """The per-sample solver; with the JIT also the cold-start pair and the warm-start
        simulation, all loaded from the on-disk cache (:mod:`.jit_cache`, built on a miss).

        A CasADi error about one of ``extra``'s options becomes an ``MPCValueError`` naming it
        (:func:`option_error`); Ctrl-C during a compile surfaces as ``KeyboardInterrupt``
        from the cache's own compiler call (:meth:`.jit_cache.CompiledCache.entries`).
        """
        try:
            self._build_solvers_unchecked(ca, max_iter, max_cpu_time, extra)
        except RuntimeError as exc:
            bad = option_error(str(exc)) if strip_jit_options(extra) else None
            if bad is None:
                raise
            where = (f"options of the condensed QP's solver, CasADi's {self._qpsol!r} conic plugin"
                     if self.solver == "rti" else
                     f"options of the {self.solver!r} solver; an IPOPT option is given as 'ipopt.<name>'")
            raise MPCValueError(f"solver_options: {bad} ({where})") from None

    def _condensed(self, ca: Any, ocp: OCP, lin: Any, iterations: int, extra: Mapping[str, Any],
                   accept_unsolved: bool = False) -> CondensedRTI:
        """The condensed real-time iteration on ``ocp`` with the linearisation ``lin``."""
        return CondensedRTI(ca, ocp, lin, gauss_newton_hessian(ca, ocp, _HESS_REG, upper=False), self._qpsol,
                            {**condensed_qp_options(self._qpsol), **extra}, _HESS_REG, iterations,
                            SPARSE_QPSOL, uncondensed_qp_options(SPARSE_QPSOL), accept_unsolved)

    def _build_solvers_unchecked(self, ca: Any, max_iter: int | None, max_cpu_time: float | None,
                                 extra: dict) -> None:
        solver, hessian, qpsol, ocp = self.solver, self.hessian, self._qpsol, self._ocp
        condensed = solver == "rti"
        iterations = 1 if max_iter is None else max_iter
        if not self.jit:
            if condensed:
                self._nlp_solver = self._condensed(ca, ocp, linearisation(ca, ocp), iterations,
                                                   strip_jit_options(extra))
                return
            self._nlp_solver = self._make_solver(ca, ocp, solver, hessian, max_iter, max_cpu_time, qpsol,
                                                 strip_jit_options(extra))
            return
        per_sample = {} if condensed else self._solver_options(ca, ocp, solver, hessian, max_iter, max_cpu_time,
                                                               qpsol, strip_jit_options(extra))
        gn = {} if condensed else self._solver_options(ca, ocp, "rti-sqp", "gauss-newton", 1, None, qpsol, {})
        ip = self._solver_options(ca, ocp, "ipopt", "exact", _COLD_IPOPT_ITER, None, qpsol, {})
        built = build_compiled(ca, self._cache, ocp, self._sim, per_sample, solver, gn, ip, condensed)
        self._sim = built.sim
        if condensed:
            self._nlp_solver = self._condensed(ca, ocp, built.lin, iterations, strip_jit_options(extra))
            cold_gn = self._condensed(ca, ocp, built.lin, 1, {})
        else:
            self._nlp_solver, cold_gn = built.solver, built.cold_gauss_newton
        self._cold = (cold_gn, built.cold_ipopt, threading.Lock())
        self.cache_entries = built.entries

    def _cold_solvers(self) -> tuple[Any, Any]:
        """The cold-start pair (Gauss-Newton SQP step, exact-Hessian IPOPT), interpreted SX
        (with the JIT, the compiled pair of :meth:`_build_solvers_unchecked`).

        Built on the first cold start and shared through :data:`_COLD_CACHE` by the
        controllers of the same model and problem.
        """
        if self._cold is None:
            key = (self.horizon, self.Ts, self.substeps, self.constraints, self.q_y, self.lam,
                   self._qpsol, self.block, self.solver == "rti")
            entry = _COLD_CACHE.setdefault(self.model, {})
            if key not in entry:
                import casadi as ca

                sx = self._ocp if not self._use_mx else self._build_ocp(ca, self.constraints, use_mx=False)
                gn = (self._condensed(ca, sx, linearisation(ca, sx), 1, {}) if self.solver == "rti" else
                      self._make_solver(ca, sx, "rti-sqp", "gauss-newton", 1, None, self._qpsol, {}))
                ip = self._make_solver(ca, sx, "ipopt", "exact", _COLD_IPOPT_ITER, None, self._qpsol, {})
                entry[key] = (gn, ip, threading.Lock())
            self._cold = entry[key]
        return self._cold

    # ------------------------------------------------------------------ public API
    def reset(self, u0: float | None = None) -> None:
        """Forget the warm start, the plan and the counters; the next step is a cold start.

        Parameters
        ----------
        u0 : float or None, optional
            New initial command in V, within ``[constraints.u_min, constraints.u_max]``;
            ``None`` keeps the current one.
        """
        if u0 is not None:
            self.u0 = initial_command(u0, self.constraints)
        self.u_prev = self.u0
        self._guess: np.ndarray | None = None
        self._lam_g: np.ndarray | None = None
        self._lam_x: np.ndarray | None = None
        self._plan: np.ndarray | None = None
        self._plan_age = 0
        self._phase = 0  # samples since the warm start was last shifted by an interval
        self.last_record: SolveRecord | None = None
        self._steps = self._failures = self._iters = self._holds = self._relaxed = 0
        self._relaxing = False
        self._hold_streak = 0
        self._excursion = 0.0
        if self._estimator is not None:
            self._estimator.reset()

    @property
    def estimator(self) -> Estimator | None:
        """The estimator :meth:`step` turns measurements into states with (or None)."""
        return self._estimator

    @estimator.setter
    def estimator(self, estimator: Any) -> None:
        est = (EKFEstimator(ExtendedKalmanFilter(self.params, self.Ts, substeps=self.substeps, model=self.model))
               if is_ekf_name(estimator) else as_estimator(estimator))
        if est is not None:
            est.bind(self.params, self.Ts)
            if self.actuation_offset > 0.0:
                bind_offset = getattr(est, "bind_offset", None)
                if not callable(bind_offset):
                    raise MPCTypeError(f"estimator {est!r} has no bind_offset(offset): it cannot predict with "
                                       f"the actuation offset of {self.actuation_offset:g} s")
                bind_offset(self.actuation_offset)
            est.reset()
        self._estimator = est

    @property
    def nmpc(self) -> "NonlinearMPC":
        """The controller itself: where the deprecated adapters kept it (``adapter.nmpc``), for
        code written for them (goes with the adapters)."""
        return self

    @property
    def p(self) -> int:
        """Horizon, so that ``run_closed_loop(..., preview=True)`` passes a preview."""
        return self.horizon

    @property
    def plausibility(self) -> Plausibility:
        """The rule the loop's guards judge the measurements by: the NMPC's bench
        (:meth:`mpc.plausibility.Plausibility.from_bench` of its parameters and ``Ts``)."""
        if self._rule is None:
            self._rule = Plausibility.from_bench(self.params, self.Ts)
        return self._rule

    def note_bad_sample(self) -> None:
        """The next measurement given to :meth:`step` is a guard's stand-in for a bad
        sample: the estimator only predicts on it."""
        if self._estimator is not None:
            self._estimator.note_bad_sample()

    def __repr__(self) -> str:
        return f"NMPC({self.solver}, {self._estimator!r})" if self._estimator is not None else f"NMPC({self.solver})"

    @property
    def counters(self) -> NMPCCounters:
        """Totals since construction or :meth:`reset`."""
        return NMPCCounters(steps=self._steps, failures=self._failures,
                            total_iterations=self._iters, holds=self._holds, relaxed=self._relaxed)

    @property
    def fallback_count(self) -> int:
        """Steps whose move came from the fallback since construction or :meth:`reset`
        (``counters.failures``; :class:`mpc.protocol.CountsFallbacks`)."""
        return self._failures

    @property
    def relaxed_count(self) -> int:
        """Steps whose move came from the minimum-violation rescue of hard stroke limits
        (``counters.relaxed``)."""
        return self._relaxed

    @property
    def relaxed_excursion_max(self) -> float:
        """The largest slack (mm) beyond a stroke limit of the rescued plans (0 without one)."""
        return self._excursion

    @property
    def plan(self) -> np.ndarray | None:
        """Commands u_0..u_{N-1} of the last accepted solution (copy), or None."""
        return None if self._plan is None else self._plan.copy()

    def _check_state(self, state: Any) -> np.ndarray:
        try:
            s = np.asarray(state, dtype=float).ravel()
        except (TypeError, ValueError):
            raise MPCTypeError("state must be a sequence of 4 numbers (x [m], v [m/s], P1 [Pa], P2 [Pa])") from None
        if s.size != 4 or not np.all(np.isfinite(s)):
            raise MPCValueError(
                f"state must be 4 finite numbers (x [m], v [m/s], P1 [Pa], P2 [Pa]), got {state!r}")
        if not (s[2] > 0.0 and s[3] > 0.0):
            raise MPCValueError(f"state pressures P1, P2 must be > 0 Pa, got {s[2]}, {s[3]}")
        return s

    def _check_w(self, w: Any) -> np.ndarray:
        N = self.horizon
        if np.isscalar(w):
            wv = np.full(N, check_real("w", w))
        else:
            try:
                wv = np.asarray(w, dtype=float).ravel()
            except (TypeError, ValueError):
                raise MPCTypeError("w must be a number or a sequence of numbers (mm)") from None
            if wv.size != N:
                raise MPCValueError(f"w must be a scalar or have length horizon={N}, got length {wv.size}")
        if not np.all(np.isfinite(wv)):
            raise MPCValueError("w must be finite (mm)")
        return wv

    def _shifted_guess(self) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """The previous solution and its multipliers as the next step's guess: shifted by one
        interval once its first interval (``block`` samples) is used up, else as it is."""
        o = self._ocp
        self._phase = (self._phase + 1) % self.block
        ws, gs = (o.wshift, o.gshift) if self._phase == 0 else (slice(None), slice(None))
        lg = None if self._lam_g is None else self._lam_g[gs]
        lx = None if self._lam_x is None else self._lam_x[ws]
        return self._guess[ws].copy(), lg, lx

    def _initial_guess(self, z0: np.ndarray, d: float = 0.0) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """Shifted previous solution with the states re-simulated from the measured z0.

        The commands (and slacks, multipliers) are the previous ones shifted by one sample
        (on a cold start: ``u_prev`` held); the shooting states are the model's forward
        simulation of those commands from ``z0``, so the initial guess has no
        multiple-shooting gaps (a single RTI/SQP step from a gap-free guess is much more
        reliable than from accumulated gaps).
        """
        o = self._ocp
        M = o.nodes
        if self._guess is None:
            x = np.concatenate([np.tile(z0, M + 1), np.full(M, self.u_prev),
                                np.zeros(M) if o.soft else np.zeros(0)])
            lg = lx = None
        else:
            x, lg, lx = self._shifted_guess()
        U = np.clip(x[o.iU], self.constraints.u_min, self.constraints.u_max)
        x[o.iU] = U
        Z = self._sim_dense(z0, U.reshape(1, -1), np.full((1, M), d))[0].T.ravel()
        x[:4] = z0
        if np.all(np.isfinite(Z)):
            x[4:o.nZ] = np.clip(Z, o.lbx[4:o.nZ], o.ubx[4:o.nZ])
        return x, lg, lx

    def _call(self, nlp: Any, x0: np.ndarray, p: np.ndarray, lam_g0: Any, lam_x0: Any,
              ocp: OCP | None = None) -> tuple[Any, dict]:
        """Call ``nlp`` (on ``ocp``, default the controller's) from the guess; (solution or
        None on a crash, stats with the status)."""
        o = self._ocp if ocp is None else ocp
        args: dict[str, Any] = {"x0": x0, "p": p, "lbx": o.lbx, "ubx": o.ubx, "lbg": o.lbg, "ubg": o.ubg}
        if lam_g0 is not None:
            args["lam_g0"] = lam_g0
        if lam_x0 is not None:
            args["lam_x0"] = lam_x0
        try:
            sol = nlp(**args)
            stats = dict(nlp.stats())
        except RuntimeError as exc:  # solver crash
            return None, {"return_status": f"exception: {exc}", "iter_count": -1, "success": False}
        return sol, stats

    def _cold_start(self, x0: np.ndarray, p: np.ndarray) -> tuple[Any, str, int, bool]:
        """Solve to convergence from the trivial guess (module docstring): Gauss-Newton
        steps out of the valve's dead zone, then IPOPT with the exact Hessian."""
        gn, ipopt, lock = self._cold_solvers()
        x, lg, lx, iters = x0, None, None, 0
        with lock:
            for _ in range(_COLD_GN_STEPS):
                sol, stats = self._call(gn, x, p, lg, lx)
                if sol is None or not np.all(np.isfinite(np.asarray(sol["x"]))):
                    x, lg, lx = x0, None, None  # the Gauss-Newton steps went astray: IPOPT alone
                    break
                x, lg, lx = (np.asarray(sol[k]).ravel() for k in ("x", "lam_g", "lam_x"))
                iters += 1
            sol, stats = self._call(ipopt, x, p, None, None)
        status = str(stats.get("return_status", "unknown"))
        iters += max(int(stats.get("iter_count", -1)), 0)
        return sol, f"{status} (cold start)", iters, sol is not None and status in _IPOPT_OK

    def set_applied(self, u: float) -> None:
        """Tell the controller the command the plant really has, when it is not the one
        the last :meth:`step` returned (a lost command over a link): the next OCP starts
        from it (model input and slew limit).

        Parameters
        ----------
        u : float
            The command in force at the plant (V), finite and within the voltage limits
            of ``constraints``.

        Raises
        ------
        MPCValueError, MPCTypeError
            ``u`` not a finite real within the limits; the state is unchanged.
        """
        self.u_prev = check_applied(u, self.constraints.u_min, self.constraints.u_max)

    def step(self, y: Any, w: float | Sequence[float], disturbance: float | None = None) -> float:
        """One sample of the controller (:class:`mpc.Controller`): the measured position
        ``y`` through the :attr:`estimator` to a state, then :meth:`step_state`.

        How a measurement is told from a state vector: a real scalar (a Python or NumPy
        number, or a 0-d array) is the measured position in mm; anything else is taken as
        the state vector of the earlier API (``nmpc.step(cyl.state, w)``), which still works
        with a ``DeprecationWarning`` (use :meth:`step_state`).

        Parameters
        ----------
        y : float
            Measured position in mm (see :meth:`EKFEstimator.estimate
            <mpc.nmpc.estimators.EKFEstimator.estimate>` for its range).
        w : float or sequence of ``horizon`` floats
            Setpoint(s) in mm for samples t+1..t+N.
        disturbance : float or None, optional
            Only with a state vector (deprecated path): F_d in N, as in :meth:`step_state`.
            With a measurement the estimator gives it; passing one is an error.

        Returns
        -------
        float
            The command in V, within the hard command and slew limits (:meth:`step_state`).

        Raises
        ------
        MPCValueError
            A measurement without an estimator (``estimator=None``), or with ``disturbance``.
        """
        if isinstance(y, (str, bytes)) or y is None:
            raise MPCTypeError(f"y must be the measured position in mm (a real number), got {type(y).__name__}")
        if not is_scalar(y):
            warnings.warn("NonlinearMPC.step(state, w) with a state vector is deprecated: step(y, w) takes the "
                          "measured position in mm (the estimator gives the state); call step_state(state, w)",
                          DeprecationWarning, stacklevel=2)
            return self.step_state(y, w, 0.0 if disturbance is None else disturbance)
        if disturbance is not None:
            raise MPCValueError("disturbance is given by the estimator when step gets a measurement; "
                                "pass it to step_state(state, w, disturbance) instead")
        if self._estimator is None:
            raise MPCValueError("step(y, w) with a measured position needs an estimator (NonlinearMPC(..., "
                                "estimator='ekf' or StateFeedback(plant))); with a state vector call step_state")
        wv = self._check_w(w)  # before the estimator moves on
        state, d = self._estimator.estimate(y, self.u_prev)
        return self.step_state(state, wv, d)

    def step_state(self, state: Sequence[float], w: float | Sequence[float],
                   disturbance: float = 0.0) -> float:
        """One sample from a known state: solve the OCP from ``state`` and return u(t).

        For code that owns the state (a simulator's, its own estimator's); the estimator of
        :attr:`estimator` is not used.

        The first call after construction or :meth:`reset` (and the call after a solver
        error) is a cold start, solved to convergence (module docstring): it takes longer
        than a sample, so make it before the real-time loop starts.

        Parameters
        ----------
        state : sequence of 4 floats
            (x [m], v [m/s], P1 [Pa], P2 [Pa]) at the sample, e.g. ``PneumaticCylinder.state``
            or an :class:`ExtendedKalmanFilter` estimate; x within the stroke [0, L] (with a
            margin of 0.1·L for an estimate), else ``MPCValueError``. With an
            ``actuation_offset`` the OCP starts from it advanced by ``D`` under ``u_prev``.
        w : float or sequence of ``horizon`` floats
            Setpoint(s) in mm for samples t+1..t+N.
        disturbance : float, optional
            Estimated force disturbance F_d on the piston in N (positive towards +x; see
            :mod:`mpc.nmpc.model`), held constant over the horizon as DMC's disturbance
            (paper eq 13): with an estimate from an :class:`ExtendedKalmanFilter` with a
            disturbance state the NMPC is offset-free. Default 0 (the nominal model).

        Returns
        -------
        float
            The command in V, within the hard command and slew limits. On a failed solve,
            the next move of the last accepted plan projected onto the limits (counted in
            ``counters.failures``; without a plan left, a return to ``u0``, counted in
            ``counters.holds``; both logged as warnings, rate-limited).
        """
        s = self._check_state(state)
        if not -0.1 * self.params.L <= s[0] <= 1.1 * self.params.L:  # a mm position, or lost
            raise MPCValueError(f"state x = {float(s[0])!r} m is outside the stroke [0, {self.params.L!r}] m "
                                f"(10 % margin allowed): the state is in SI units, x in m, not mm")
        wv = self._check_w(w)
        d = check_real("disturbance", disturbance)  # finite force, N
        z0 = self.model.to_scaled(s)
        if self._F_offset is not None:   # the state where this step's move acts, k·Ts + D
            z0 = np.asarray(self._F_offset(z0, self.u_prev, d)).ravel()
        x0, lam_g0, lam_x0 = self._initial_guess(z0, d)
        p = np.concatenate([z0, [self.u_prev], wv, [d]])
        return self._solve_step(x0, p, lam_g0, lam_x0)

    def _solve_step(self, x0: np.ndarray, p: np.ndarray, lam_g0: Any, lam_x0: Any) -> Any:
        """The step after its checks: solve from the guess ``x0`` with parameters ``p``,
        take the move (or the fallback's), record it; the new command."""
        t0 = time.perf_counter()
        sol, status, iters, ok = self._solve_hard_or_relaxed(x0, p, lam_g0, lam_x0)
        dt = time.perf_counter() - t0
        self._steps += 1
        self._iters += max(iters, 0)
        du, ok, status, cost = self._use_solution(sol, status, ok)
        u = self._as_command(self.u_prev + du)
        self.u_prev = u
        self.last_record = SolveRecord(status=status, success=ok, iterations=iters,
                                       solve_time=dt, fallback=not ok, u=u, cost=cost)
        return u

    def _solve_hard_or_relaxed(self, x0: np.ndarray, p: np.ndarray, lam_g0: Any,
                               lam_x0: Any) -> tuple[Any, str, int, bool]:
        """The step's solve: a cold start or the per-sample solver; with hard stroke limits
        the minimum-violation rescue (:meth:`_relax`) when that fails, or first while the
        last rescue still needed a violation (the hard problem is then infeasible again,
        almost surely: trying it first would only spend its iteration budget)."""
        rescue = self.constraints.has_y_limits and not self.constraints.soft_output
        if rescue and self._relaxing and self._guess is not None:
            relaxed = self._relax(x0, p, "the last plan violated them")
            if relaxed is not None:
                sol, status, ok, iters = relaxed
                return sol, status, iters, ok
        if self._guess is None:
            sol, status, iters, ok = self._cold_start(x0, p)
        else:
            sol, stats = self._call(self._nlp_solver, x0, p, lam_g0, lam_x0)
            status = str(stats.get("return_status", "unknown"))
            iters = int(stats.get("iter_count", -1))
            ok = sol is not None and self._accept(status, stats)
        if ok or not rescue:
            return sol, status, iters, ok
        starts = [x0]
        if sol is not None and np.all(np.isfinite(np.asarray(sol["x"]))):
            starts.insert(0, np.asarray(sol["x"]).ravel())   # the unfinished iterate first: closer
        for start in starts:
            relaxed = self._relax(start, p, status)
            if relaxed is not None:
                sol, status, ok, extra = relaxed
                return sol, status, max(iters, 0) + extra, ok
        return sol, status, iters, ok

    def _relax(self, x0: np.ndarray, p: np.ndarray, status: str) -> tuple[dict, str, bool, int] | None:
        """The minimum-violation rescue of hard stroke limits (:attr:`NMPCCounters.relaxed`).

        The hard problem has no solution when no admissible command sequence keeps the
        predicted positions inside the stroke limits (a piston past a limit, or too fast
        to stop before it): IPOPT then reports infeasibility and a fallback that ignores
        the limit, or holds, is worse than a plan that returns as fast as the limits allow.
        As :class:`~mpc.constrained_dmc.ConstrainedDMC` does with ``soft_output=False``,
        the move then comes from the same problem with the stroke limits softened (slack
        weights of ``constraints``), solved from the hard guess by IPOPT to convergence, or
        with ``solver="rti"`` by one condensed Gauss-Newton step (the real-time iteration of
        the softened problem: every sample meets its budget, also while the rescue lasts);
        it is counted and logged. Returns None when the rescue does not converge either.
        """
        import casadi as ca

        if self._soft is None:
            c_soft = dataclasses.replace(self.constraints, soft_output=True)
            ocp = self._build_ocp(ca, c_soft, use_mx=False)
            self._soft = (ocp, self._condensed(ca, ocp, linearisation(ca, ocp), 1, {}, True) if self.solver == "rti" else
                          self._make_solver(ca, ocp, "ipopt", "exact", _RESCUE_ITER, None, self._qpsol, {}))
        ocp, nlp = self._soft
        n_hard = self._ocp.nlp["x"].shape[0]
        y = np.asarray(self.model.output_mm(x0[4:self._ocp.nZ].reshape(-1, 4).T)).ravel()
        c = self.constraints
        slack = np.maximum(0.0, np.maximum(y - c.y_max, c.y_min - y))
        sol, stats = self._call(nlp, np.concatenate([x0[:n_hard], slack]), p, None, None, ocp=ocp)
        st = str(stats.get("return_status", "unknown"))
        if sol is None or not (st in _IPOPT_OK or self._accept(st, stats) and self.solver == "rti"):
            _log.debug("NMPC (%s): the minimum-violation rescue did not converge either (%s)", self.solver, st)
            return None
        xs = np.asarray(sol["x"]).ravel()
        x = xs[:n_hard]
        excursion = float(xs[n_hard:].max(initial=0.0))
        self._relaxing = excursion > _RELAX_TOL_MM
        self._relaxed += 1
        self._excursion = max(self._excursion, excursion)
        if _is_power_of_ten(self._relaxed):
            _log.warning("NMPC (%s): the hard stroke limits cannot be met (%s); %d moves so far from the "
                         "minimum-violation problem", self.solver, status, self._relaxed)
        # in the hard problem's layout; its multipliers do not fit: the next solve starts without
        return ({"x": x, "lam_g": None, "lam_x": None, "f": sol["f"]}, f"relaxed after {status}", True,
                max(int(stats.get("iter_count", 0)), 0))

    def _use_solution(self, sol: Any, status: str, ok: bool) -> tuple[float, bool, str, float]:
        """Store an accepted, finite solution as warm start and plan, else fall back.

        Returns the move, whether it was accepted, the status and the cost (NaN on fallback).
        """
        finite, xo, lg, lx = False, None, None, None
        if sol is not None:
            xo, lg, lx = (None if sol[k] is None else np.asarray(sol[k]).ravel() for k in ("x", "lam_g", "lam_x"))
            finite = bool(all(a is None or np.all(np.isfinite(a)) for a in (xo, lg, lx)) and xo is not None)
        if ok and not finite:
            ok, status = False, status + " (non-finite result)"
        if ok:
            self._guess, self._lam_g, self._lam_x = xo, lg, lx
            self._plan = np.repeat(xo[self._ocp.iU], self.block, axis=0)  # one command per sample
            self._plan_age = self._hold_streak = 0
            return self._clip(self._plan[0] - self.u_prev), True, status, float(sol["f"])
        if finite and status in _ITERATION_LIMIT:
            # the unfinished iterate is the best warm start for the next sample, but the
            # move comes from the last accepted plan
            self._guess, self._lam_g, self._lam_x = xo, lg, lx
        else:
            # solver error or garbage: cold start next time
            self._guess = self._lam_g = self._lam_x = None
        return self._fallback(status), False, status, math.nan

    def _fallback(self, status: str) -> float:
        """Next move of the last accepted plan, or (no plan left) a return to ``u0``."""
        self._failures += 1
        self._plan_age += 1
        if _is_power_of_ten(self._failures):
            _log.warning("NMPC (%s): %d of %d solves not accepted (last: %s); the moves come from "
                         "the fallback", self.solver, self._failures, self._steps, status)
        if self._plan is not None and self._plan_age < self.horizon:
            k = self._plan_age
            return self._clip(self._plan[k] - self._plan[k - 1])
        # no plan left: return towards u0 (neutral on the bench: the valves hold the chamber
        # pressures and the piston stops) at the slew limit. That is not control: say so.
        self._holds += 1
        self._hold_streak += 1
        if _is_power_of_ten(self._hold_streak):
            _log.warning("NMPC (%s): no accepted plan for %d samples in a row: holding the command "
                         "at u0 = %s V, the piston is NOT controlled (last status: %s)",
                         self.solver, self._hold_streak, self.u0, status)
        return self._clip(self.u0 - self.u_prev)

    @staticmethod
    def _as_command(u: Any) -> Any:
        """The command as this controller returns it (a float; a vector of several axes)."""
        return float(u)

    def _clip(self, du: Any) -> Any:
        """The move ``du`` projected onto the hard command and slew limits from ``u_prev``."""
        return self.constraints.clip_move(float(du), self.u_prev)

    def _build_ocp(self, ca: Any, c: Constraints, use_mx: bool) -> OCP:
        """This controller's OCP with the limits ``c`` (the cold start's SX copy, the rescue's
        softened one)."""
        return build_ocp(ca, self._F, self.model, self.params, self.horizon, c, self.q_y, self.lam,
                         use_mx=use_mx, block=self.block)

    def _accept(self, status: str, stats: Mapping[str, Any]) -> bool:
        if self.solver == "ipopt":
            return status in _IPOPT_OK
        # rti: one SQP iteration by design: accept whenever the QP step was taken
        return bool(stats.get("success", False)) or status == "Maximum_Iterations_Exceeded"
