"""Nonlinear MPC of the pneumatic bench: multiple shooting, RK4, CasADi NLP solvers.

The optimal control problem over ``N = horizon`` samples, in the cost shape of DMC
(paper eq 20) with the limits of :class:`mpc.constraints.Constraints`::

    min   q_y Σ_{k=1..N} (y_k − w_k)²  +  λ Σ_{k=0..N-1} Δu_k²  +  slack_l1 Σ s_k + slack_l2 Σ s_k²
    s.t.  z_0 = ẑ(t),   z_{k+1} = F(z_k, u_k)                         (RK4 of eqs 1-10, smooth)
          u_min <= u_k <= u_max,   du_min <= Δu_k = u_k − u_{k−1} <= du_max,   u_{−1} = u(t−1)
          y_min − s_k <= y_k <= y_max + s_k,   s_k >= 0                (soft stroke limits)

with ``y_k`` the position of ``z_k`` in mm and ``w_k`` the setpoints in mm. Decision
variables are the scaled states ``z_0..z_N`` (multiple shooting), the commands ``u_0..u_{N-1}``
and the slacks. ``F`` also takes the estimated force disturbance ``F_d`` (a parameter,
constant over the horizon; :meth:`NonlinearMPC.step`), which makes the NMPC offset-free.

Solvers
-------
``"ipopt"`` (default, to convergence) and ``"rti"`` (real-time iteration: one Gauss-Newton
SQP step of CasADi's ``sqpmethod`` per sample). **Only ``rti`` meets the 10 ms budget**
(figures in :class:`NonlinearMPC`, Notes).

CasADi's ``sqpmethod`` run *to convergence* ("sqp") is not offered: it does not work on
this problem. With the exact Hessian (regularised) it ended in
``Search_Direction_Becomes_Too_Small`` on every sample (400/400 in benchmarks/bench_nmpc.py);
with the Gauss-Newton Hessian and a dual tolerance scaled to the cost (10 mm² per unit) it
converged on the paper reference (19/400 iteration-limit failures, median 0.89 Ts, p99
10.8 Ts with JIT, rti 0.74 / 2.0 Ts in the same run), but from rest below a 120 mm step its
iterates cycle (full steps alternating with failed line searches, ‖d‖ ≈ 0.2 throughout) and
every one of 40 samples failed, for horizons 10 and 20, with proxqp, osqp or qpOASES, any
Levenberg-Marquardt term 1e-3..1 and 6 RK4 substeps. RTI takes one such step per sample and
follows the optimum over time instead, which is what works.
"""

from __future__ import annotations

import glob
import logging
import math
import os
import time
from typing import Any, Mapping, Sequence

import numpy as np

from .._validation import check_positive_int, check_real
from ..constraints import BENCH_CONSTRAINTS, Constraints
from ..errors import MPCTypeError, MPCValueError
from .model import STATE_SCALE, SmoothCylinderModel, Smoothing
from .records import NMPCCounters, SolveRecord

__all__ = ["NonlinearMPC", "SOLVERS"]

_log = logging.getLogger(__name__)

SOLVERS = ("ipopt", "rti")
"""Solver options of :class:`NonlinearMPC`: IPOPT (interior point, to convergence) and
real-time iterations (``sqpmethod`` limited to one Gauss-Newton SQP iteration per sample,
warm-started). Only ``rti`` meets the 10 ms budget. ``sqpmethod`` to convergence is not
offered (module docstring)."""

_IPOPT_OK = {"Solve_Succeeded", "Solved_To_Acceptable_Level"}
_ITERATION_LIMIT = {"Maximum_Iterations_Exceeded", "Maximum_CpuTime_Exceeded"}


class NonlinearMPC:
    """Nonlinear MPC with the smooth physics model of the bench (see module docstring).

    Parameters
    ----------
    params : plant.CylinderParams
        Bench parameters; the prediction model is :class:`SmoothCylinderModel` of them.
    horizon : int, optional
        Prediction and control horizon N in samples, >= 1. Default 20 (the paper's p = m).
    Ts : float, optional
        Sampling period in s, > 0. Default 0.01.
    constraints : Constraints, optional
        Voltage, slew and stroke limits. Default :data:`mpc.constraints.BENCH_CONSTRAINTS`.
        The command range must be finite (the valve model is defined on it).
    q_y : float, optional
        Weight of the squared tracking error in mm², >= 0. Default 1.0.
    lam : float, optional
        Weight λ of the squared moves in V², >= 0. Default 80.0 (the paper's λ).
    u0 : float, optional
        Command before the first step in V, within the command range. Default 5.0.
    solver : {"ipopt", "rti"}, optional
        NLP method, see :data:`SOLVERS`. Default ``"ipopt"`` (accurate, but *not* within
        the 10 ms budget); use ``"rti"`` with ``jit=True`` for real time (Notes).
    substeps : int, optional
        RK4 steps per sample (the pressure dynamics are stiff near the ends), >= 1.
        Default 4.
    max_iter : int or None, optional
        Iteration budget of one solve (default 50 for ipopt, 1 for rti).
    max_cpu_time : float or None, optional
        CPU- and wall-time budget of one IPOPT solve in s (default 0.05).
    qpsol : str, optional
        QP solver of ``rti``: a CasADi conic plugin. Default ``"proxqp"`` (the
        fastest measured, benchmarks/bench_nmpc.py); ``"osqp"`` and ``"qpoases"`` (prints a
        banner on construction) give the same moves; ``"qrqp"`` and ``"daqp"`` returned
        wrong steps on this problem (with the singular-free Gauss-Newton Hessian too).
    smoothing : Smoothing, optional
        Widths of the smooth approximations of the model.
    jit : bool, optional
        Compile the NLP functions with CasADi's JIT and gcc (10-20 s at construction,
        about 5-10x faster evaluations). Default False.
    formulation : {"sx", "mx", None}, optional
        Expression graph of the NLP: ``"sx"`` (fully expanded, fastest interpreted) or
        ``"mx"`` (the RK4 stage function mapped over the horizon, small enough to JIT).
        Default None: ``"mx"`` with ``jit``, else ``"sx"``.
    hessian : {"gauss-newton", "exact", None}, optional
        Hessian of the Lagrangian: ``"gauss-newton"``, the constant Hessian of the
        (quadratic) cost plus a 1e-3 Levenberg-Marquardt term (free to evaluate, positive
        definite, but only linearly convergent: IPOPT then often runs out of iterations
        after setpoint changes), or ``"exact"`` (CasADi's AD). Default None: Gauss-Newton
        for ``rti`` (the classical real-time iteration), exact for ``ipopt``. The exact
        Hessian with ``rti`` is rejected (MPCValueError): one regularised exact-Hessian
        step per sample overshot a 100 -> 200 mm step by 170 mm, with a 3.9 s QP solve.
    solver_options : mapping, optional
        Extra options merged into the CasADi solver options (plugin options nested as
        CasADi expects, e.g. ``{"ipopt.tol": 1e-6}``).
    model : SmoothCylinderModel, optional
        A prebuilt model of ``params`` to share between controllers and filters
        (``smoothing`` is then ignored).

    Notes
    -----
    **The option that meets the 10 ms budget is ``solver="rti"`` with ``jit=True``**; the
    default IPOPT does not. Measured on the 2-core machine (benchmarks/bench_nmpc.py,
    horizon 20, state feedback, 4 s of the paper reference, 400 samples): ``rti`` with JIT
    has a median solve of 0.35 Ts (p99 0.76 Ts) on an idle machine and 0.74 Ts (p99 2.0 Ts)
    with other jobs on both cores, no failures; without JIT about 0.8 Ts median (idle).
    IPOPT with the exact Hessian and JIT tracks as well (same IAE) but needs about 7
    iterations per sample: median 1.6-1.9 Ts, and it runs out of its 50 ms budget on
    40-45 % of the samples (177/400 in the loaded run; counted fallbacks). The
    Gauss-Newton IPOPT stalls.

    Attributes
    ----------
    last_record : SolveRecord or None
        Record of the last ``step``.
    counters : NMPCCounters
        Totals since construction or ``reset``.
    """

    def __init__(
        self,
        params: Any,
        horizon: int = 20,
        Ts: float = 0.01,
        constraints: Constraints | None = None,
        q_y: float = 1.0,
        lam: float = 80.0,
        u0: float = 5.0,
        solver: str = "ipopt",
        *,
        substeps: int = 4,
        max_iter: int | None = None,
        max_cpu_time: float | None = None,
        qpsol: str = "proxqp",
        smoothing: Smoothing | None = None,
        jit: bool = False,
        solver_options: Mapping[str, Any] | None = None,
        model: SmoothCylinderModel | None = None,
        formulation: str | None = None,
        hessian: str | None = None,
    ) -> None:
        import casadi as ca

        N = check_positive_int("horizon", horizon)
        Ts = check_real("Ts", Ts)
        if Ts <= 0.0:
            raise MPCValueError(f"Ts must be > 0 (seconds), got {Ts}")
        c = BENCH_CONSTRAINTS if constraints is None else constraints
        if not isinstance(c, Constraints):
            raise MPCTypeError(f"constraints must be a Constraints, got {type(constraints).__name__}")
        if not (math.isfinite(c.u_min) and math.isfinite(c.u_max)):
            raise MPCValueError("constraints must have a finite command range u_min..u_max (V)")
        q_y = check_real("q_y", q_y)
        if q_y < 0.0:
            raise MPCValueError(f"q_y must be >= 0, got {q_y}")
        lam = check_real("lam", lam)
        if lam < 0.0:
            raise MPCValueError(f"lam must be >= 0, got {lam}")
        u0 = check_real("u0", u0)
        if not c.u_min <= u0 <= c.u_max:
            raise MPCValueError(f"u0 must be within [{c.u_min}, {c.u_max}] V, got {u0}")
        if solver == "sqp":
            raise MPCValueError(
                "solver='sqp' (sqpmethod to convergence) is not offered: its iterates cycle on "
                "this problem (see the mpc.nmpc.nmpc module docstring); use 'rti' or 'ipopt'")
        if not isinstance(solver, str) or solver not in SOLVERS:
            raise MPCValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
        substeps = check_positive_int("substeps", substeps)
        if max_iter is not None:
            max_iter = check_positive_int("max_iter", max_iter, minimum=0)
        if max_cpu_time is not None:
            max_cpu_time = check_real("max_cpu_time", max_cpu_time)
            if max_cpu_time <= 0.0:
                raise MPCValueError(f"max_cpu_time must be > 0 (s), got {max_cpu_time}")
        if not isinstance(qpsol, str) or not ca.has_conic(qpsol):
            raise MPCValueError(f"qpsol must name an installed CasADi QP solver, got {qpsol!r}")
        if not isinstance(jit, bool):
            raise MPCTypeError(f"jit must be a bool, got {type(jit).__name__}")
        if solver_options is not None and not isinstance(solver_options, Mapping):
            raise MPCTypeError("solver_options must be a mapping of CasADi options")

        self.params = params
        self.horizon = N
        self.Ts = Ts
        self.constraints = c
        self.q_y = q_y
        self.lam = lam
        self.u0 = u0
        self.solver = solver
        self.substeps = substeps
        if hessian is None:
            hessian = "exact" if solver == "ipopt" else "gauss-newton"
        if hessian not in ("gauss-newton", "exact"):
            raise MPCValueError(f"hessian must be 'gauss-newton' or 'exact', got {hessian!r}")
        if solver != "ipopt" and hessian == "exact":
            raise MPCValueError(
                f"hessian='exact' is only available with solver='ipopt', not {solver!r} "
                "(one regularised exact-Hessian SQP step per sample goes astray on this "
                "problem); use 'gauss-newton'")
        if formulation is None:
            formulation = "mx" if jit else "sx"
        if formulation not in ("mx", "sx"):
            raise MPCValueError(f"formulation must be 'mx', 'sx' or None, got {formulation!r}")
        self.hessian = hessian
        self._use_mx = formulation == "mx"
        self._hess_reg = 1e-3
        self.model = model if model is not None else SmoothCylinderModel(params, smoothing)
        self._F = self.model.discretize(Ts, substeps, disturbance=True)
        self._sim = self._F.mapaccum("sim", N)
        self._build(ca, max_iter, max_cpu_time, qpsol, jit, dict(solver_options or {}))
        self.reset()

    # ------------------------------------------------------------------ construction
    def _build(self, ca: Any, max_iter: int | None, max_cpu_time: float | None, qpsol: str,
               jit: bool, extra: dict) -> None:
        N, c = self.horizon, self.constraints
        nz = 4
        soft = c.has_y_limits and c.soft_output
        SX = ca.MX if self._use_mx else ca.SX
        Z = SX.sym("Z", nz, N + 1)
        U = SX.sym("U", N)
        S = SX.sym("S", N) if soft else SX(0, 1)
        z0 = SX.sym("z0", nz)
        u_prev = SX.sym("u_prev")
        w = SX.sym("w", N)
        dist = SX.sym("F_d")  # force disturbance [N], constant over the horizon

        F_map = self._F.map(N, "serial") if self._use_mx else self._F.map(N)
        Znext = F_map(Z[:, :N], U.T, ca.repmat(dist, 1, N))
        g_dyn = [Z[:, 0] - z0, ca.vec(Znext - Z[:, 1:])]
        du = U - ca.vertcat(u_prev, U[:-1])
        y = self.model.output_mm(Z[:, 1:]).T
        J = self.q_y * ca.sumsqr(y - w) + self.lam * ca.sumsqr(du)
        g = g_dyn + [du]
        nx_dyn = nz * (N + 1)
        lbg = [np.zeros(nx_dyn), np.full(N, c.du_min)]
        ubg = [np.zeros(nx_dyn), np.full(N, c.du_max)]
        if c.has_y_limits:
            if soft:
                J = J + c.slack_l1 * ca.sum1(S) + c.slack_l2 * ca.sumsqr(S)
                g += [y + S, y - S]
            else:
                g += [y]
            lo = np.full(N, c.y_min)
            hi = np.full(N, c.y_max)
            if soft:
                lbg += [lo, np.full(N, -np.inf)]
                ubg += [np.full(N, np.inf), hi]
            else:
                lbg += [lo]
                ubg += [hi]
        wvar = ca.vertcat(ca.vec(Z), U, S)
        pvar = ca.vertcat(z0, u_prev, w, dist)
        gvec = ca.vertcat(*g)
        nlp = {"x": wvar, "p": pvar, "f": J, "g": gvec}
        hess_fun = None
        if self.hessian == "gauss-newton":
            # The objective is quadratic in the decision variables (y is linear in z), so
            # dropping the curvature of the dynamics leaves the constant Hessian of J:
            # the Gauss-Newton approximation, exact for the cost, PSD, free to evaluate.
            wsx = ca.SX.sym("w", wvar.shape[0])
            Jfun = ca.Function("J", [wvar, pvar], [J])
            Hc = ca.evalf(ca.hessian(Jfun(wsx, ca.SX.sym("p", pvar.shape[0])), wsx)[0])
            # small Levenberg-Marquardt term: the states without a cost (v, P1, P2) would
            # leave the QP Hessian singular
            Hc = Hc + self._hess_reg * ca.DM.eye(wvar.shape[0])
            if self.solver == "ipopt":
                Hc = ca.triu(Hc)  # IPOPT takes the upper triangle, sqpmethod the full matrix
            sig = ca.MX.sym("lam_f")
            hess_fun = ca.Function(
                "nlp_hess_l",
                [ca.MX.sym("x", wvar.shape[0]), ca.MX.sym("p", pvar.shape[0]), sig,
                 ca.MX.sym("lam_g", gvec.shape[0])],
                [sig * ca.MX(ca.DM(Hc))], ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])

        nw = wvar.shape[0]
        self._nw, self._ng = nw, gvec.shape[0]
        self._nZ = nx_dyn
        self._iU = np.arange(nx_dyn, nx_dyn + N)
        self._lbg = np.concatenate(lbg)
        self._ubg = np.concatenate(ubg)
        lbx = np.full(nw, -np.inf)
        ubx = np.full(nw, np.inf)
        lbx[self._iU] = c.u_min
        ubx[self._iU] = c.u_max
        # Physical box on the shooting states keeps every iterate where the model is
        # defined (positive chamber volumes and pressures); far outside normal operation.
        pp = self.params.as_tuple()
        from plant import physics as ph

        lo = np.array([-0.5 * pp[ph.I_X01], -5.0, 0.5 * pp[ph.I_PATM], 0.5 * pp[ph.I_PATM]])
        hi = np.array([pp[ph.I_L] + 0.5 * pp[ph.I_X02], 5.0, 1.2 * pp[ph.I_PSUP], 1.2 * pp[ph.I_PSUP]])
        lbx[:nx_dyn] = np.tile(lo / STATE_SCALE, N + 1)
        ubx[:nx_dyn] = np.tile(hi / STATE_SCALE, N + 1)
        if soft:
            lbx[nx_dyn + N:] = 0.0
        self._lbx, self._ubx = lbx, ubx
        self._soft = soft

        # Shift permutations: stage k+1 -> stage k, the last stage repeated.
        def stage_shift(n_stage: int, width: int) -> np.ndarray:
            idx = np.arange(n_stage * width).reshape(n_stage, width)
            src = np.minimum(np.arange(n_stage) + 1, n_stage - 1)
            return idx[src].ravel()

        wshift = [stage_shift(N + 1, nz), nx_dyn + stage_shift(N, 1)]
        if soft:
            wshift.append(nx_dyn + N + stage_shift(N, 1))
        self._wshift = np.concatenate(wshift)
        gshift = [stage_shift(N + 1, nz), nx_dyn + stage_shift(N, 1)]
        off = nx_dyn + N
        if c.has_y_limits:
            gshift.append(off + stage_shift(N, 1))
            if soft:
                gshift.append(off + N + stage_shift(N, 1))
        self._gshift = np.concatenate(gshift)

        opts: dict[str, Any] = {}
        if jit:
            import tempfile

            # objects go to a private temporary directory; CasADi 3.8 still writes one
            # generated source <jit_name><suffix>.c to the cwd and leaves it there, so the
            # name is unique to this instance and that file is removed after the build
            jit_dir = tempfile.mkdtemp(prefix="mpc_nmpc_jit_")
            jit_name = f"mpc_nmpc_jit_{os.getpid()}_{id(self):x}_"
            opts.update({"jit": True, "compiler": "shell", "jit_name": jit_name,
                         "jit_options": {"flags": ["-O2"], "verbose": False,
                                         "directory": jit_dir + "/"}})
        if self.solver == "ipopt":
            opts.update({
                "print_time": False,
                "ipopt.print_level": 0,
                "ipopt.sb": "yes",
                "ipopt.max_iter": 50 if max_iter is None else max_iter,
                "ipopt.max_cpu_time": 0.05 if max_cpu_time is None else max_cpu_time,
                "ipopt.max_wall_time": 0.05 if max_cpu_time is None else max_cpu_time,
                "ipopt.tol": 1e-3,
                "ipopt.acceptable_tol": 1e-2,
                "ipopt.acceptable_iter": 2,
                "ipopt.mu_strategy": "adaptive",
                "ipopt.warm_start_init_point": "yes",
                "ipopt.warm_start_bound_push": 1e-6,
                "ipopt.warm_start_slack_bound_push": 1e-6,
                "ipopt.warm_start_mult_bound_push": 1e-6,
                "ipopt.linear_solver": "mumps",
            })
            plugin = "ipopt"
        else:
            iters = 1 if max_iter is None else max_iter
            qopts: dict[str, Any] = {"error_on_fail": False}
            if qpsol == "qrqp":
                qopts["print_iter"] = False
                qopts["print_header"] = False
                qopts["print_info"] = False
            elif qpsol == "qpoases":
                qopts["printLevel"] = "none"
                qopts["sparse"] = True
            elif qpsol == "proxqp":
                qopts["proxqp"] = {"eps_abs": 1e-6, "verbose": False, "max_iter": 200}
            elif qpsol == "osqp":
                qopts["osqp"] = {"verbose": False, "eps_abs": 1e-5, "eps_rel": 1e-5,
                                 "max_iter": 4000, "polish": True}
            opts.update({
                "print_time": False,
                "print_header": False,
                "print_iteration": False,
                "print_status": False,
                "qpsol": qpsol,
                "qpsol_options": qopts,
                "max_iter": iters,
                "hessian_approximation": "exact",  # i.e. hess_lag: the Gauss-Newton one
                "error_on_fail": False,
                "tol_pr": 1e-4,
                "tol_du": 1e-2,
                "max_iter_ls": 0,
            })
            plugin = "sqpmethod"
        if hess_fun is not None:
            opts["hess_lag"] = hess_fun
        opts.update(extra)
        self._nlp_solver = ca.nlpsol("nmpc", plugin, nlp, opts)
        if jit:
            for leftover in glob.glob(glob.escape(jit_name) + "*.c"):
                try:
                    os.remove(leftover)
                except OSError:  # pragma: no cover - removed meanwhile
                    pass

    # ------------------------------------------------------------------ public API
    def reset(self, u0: float | None = None) -> None:
        """Forget the warm start, the plan and the counters.

        Parameters
        ----------
        u0 : float or None, optional
            New initial command in V, within ``[constraints.u_min, constraints.u_max]``;
            ``None`` keeps the current one.
        """
        if u0 is not None:
            u0 = check_real("u0", u0)
            if not self.constraints.u_min <= u0 <= self.constraints.u_max:
                raise MPCValueError(
                    f"u0 must be within [{self.constraints.u_min}, {self.constraints.u_max}] V, got {u0}")
            self.u0 = u0
        self.u_prev = self.u0
        self._guess: np.ndarray | None = None
        self._lam_g: np.ndarray | None = None
        self._lam_x: np.ndarray | None = None
        self._plan: np.ndarray | None = None
        self._plan_age = 0
        self.last_record: SolveRecord | None = None
        self._steps = self._failures = self._iters = 0

    @property
    def counters(self) -> NMPCCounters:
        """Totals since construction or :meth:`reset`."""
        return NMPCCounters(steps=self._steps, failures=self._failures,
                            fallbacks=self._failures, total_iterations=self._iters)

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

    def _initial_guess(self, z0: np.ndarray, d: float = 0.0) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """Shifted previous solution with the states re-simulated from the measured z0.

        The commands (and slacks, multipliers) are the previous ones shifted by one sample;
        the shooting states are the model's forward simulation of those commands from
        ``z0``, so the initial guess has no multiple-shooting gaps (a single RTI/SQP step
        from a gap-free guess is much more reliable than from accumulated gaps).
        """
        N = self.horizon
        if self._guess is None:
            x = np.concatenate([np.tile(z0, N + 1), np.full(N, self.u_prev),
                                np.zeros(N) if self._soft else np.zeros(0)])
            lg = lx = None
        else:
            x = self._guess[self._wshift]
            lg = None if self._lam_g is None else self._lam_g[self._gshift]
            lx = None if self._lam_x is None else self._lam_x[self._wshift]
        U = np.clip(x[self._iU], self.constraints.u_min, self.constraints.u_max)
        x[self._iU] = U
        Z = np.asarray(self._sim(z0, U.reshape(1, -1), np.full((1, N), d))).T.ravel()
        x[:4] = z0
        if np.all(np.isfinite(Z)):
            x[4:self._nZ] = np.clip(Z, self._lbx[4:self._nZ], self._ubx[4:self._nZ])
        return x, lg, lx

    def step(self, state: Sequence[float], w: float | Sequence[float],
             disturbance: float = 0.0) -> float:
        """One sample of the controller: solve the OCP from ``state`` and return u(t).

        Parameters
        ----------
        state : sequence of 4 floats
            (x [m], v [m/s], P1 [Pa], P2 [Pa]), e.g. ``PneumaticCylinder.state`` or an
            :class:`ExtendedKalmanFilter` estimate; x within the stroke [0, L] (with a
            margin of 0.1·L for an estimate), else ``MPCValueError``.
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
            the next move of the last accepted plan projected onto the limits (counted).
        """
        s = self._check_state(state)
        if not -0.1 * self.params.L <= s[0] <= 1.1 * self.params.L:  # a mm position, or lost
            raise MPCValueError(f"state x = {float(s[0])!r} m is outside the stroke [0, {self.params.L!r}] m "
                                f"(10 % margin allowed): the state is in SI units, x in m, not mm")
        wv = self._check_w(w)
        d = check_real("disturbance", disturbance)  # finite force, N
        z0 = self.model.to_scaled(s)
        x0, lam_g0, lam_x0 = self._initial_guess(z0, d)
        p = np.concatenate([z0, [self.u_prev], wv, [d]])
        args: dict[str, Any] = {"x0": x0, "p": p, "lbx": self._lbx, "ubx": self._ubx,
                                "lbg": self._lbg, "ubg": self._ubg}
        if lam_g0 is not None:
            args["lam_g0"] = lam_g0
        if lam_x0 is not None:
            args["lam_x0"] = lam_x0
        t0 = time.perf_counter()
        try:
            sol = self._nlp_solver(**args)
            stats = self._nlp_solver.stats()
            status = str(stats.get("return_status", "unknown"))
            iters = int(stats.get("iter_count", -1))
            ok = self._accept(status, stats)
        except RuntimeError as exc:  # solver crash
            sol, status, iters, ok = None, f"exception: {exc}", -1, False
        dt = time.perf_counter() - t0
        self._steps += 1
        self._iters += max(iters, 0)
        c = self.constraints
        cost = math.nan
        finite = False
        if sol is not None:
            xo = np.asarray(sol["x"]).ravel()
            lg = np.asarray(sol["lam_g"]).ravel()
            lx = np.asarray(sol["lam_x"]).ravel()
            finite = bool(np.all(np.isfinite(xo)) and np.all(np.isfinite(lg)) and np.all(np.isfinite(lx)))
        if ok:
            if finite:
                self._guess, self._lam_g, self._lam_x = xo, lg, lx
                self._plan = xo[self._iU].copy()
                self._plan_age = 0
                cost = float(sol["f"])
                du = c.clip_move(self._plan[0] - self.u_prev, self.u_prev)
            else:
                ok = False
                status = status + " (non-finite result)"
        if not ok:
            self._failures += 1
            self._plan_age += 1
            if self._plan is not None and self._plan_age < self.horizon:
                k = self._plan_age
                du = float(self._plan[k] - self._plan[k - 1])
            else:
                # no plan left: return towards u0 (neutral on the bench: the valves hold
                # the chamber pressures and the piston stops) at the slew limit
                du = self.u0 - self.u_prev
            du = c.clip_move(du, self.u_prev)
            if finite and status in _ITERATION_LIMIT:
                # the unfinished iterate is the best warm start for the next sample, but
                # the move comes from the last accepted plan
                self._guess, self._lam_g, self._lam_x = xo, lg, lx
            else:
                # solver error or garbage: cold start (forward simulation) next time
                self._guess = self._lam_g = self._lam_x = None
            _log.debug("NMPC solve not accepted (%s); fallback move %.3g V", status, du)
        u = float(self.u_prev + du)
        self.u_prev = u
        self.last_record = SolveRecord(status=status, success=ok, iterations=iters,
                                       solve_time=dt, fallback=not ok, u=u, cost=cost)
        return u

    def _accept(self, status: str, stats: Mapping[str, Any]) -> bool:
        if self.solver == "ipopt":
            return status in _IPOPT_OK
        if self.solver == "rti":
            # one SQP iteration by design: accept whenever the QP step was taken
            return bool(stats.get("success", False)) or status in ("Maximum_Iterations_Exceeded",)
        return bool(stats.get("success", False))
