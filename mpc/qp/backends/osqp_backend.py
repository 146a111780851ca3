"""OSQP (ADMM, sparse), used through its public Python API (osqp 1.x): ``setup`` once per
:class:`~mpc.qp.formulation.QPStructure`, then, on a step where ADMM runs,
``update(q=, l=, u=)``, ``warm_start(x=, y=)`` and ``solve()`` (a step that stage 0 below
answers never calls OSQP: its vectors are sent when ADMM next runs). Between solves OSQP
keeps stage 1's settings; only the backup stages change them (``update_settings``) and
put them back.

The backend is **the project's exact dual active-set method with OSQP as its backup**
(it began as OSQP + an active-set finish: ADMM converges fast to a rough point, and a rough
point is all an active-set method needs to start near the answer; measured in the control
loop, starting the active-set method directly is faster on this QP, so that is the default
now, and ADMM runs only where the active-set method cannot end). The dual active-set method
(:class:`~mpc.qp.dual_active_set.DualActiveSet`, Goldfarb-Idnani, hot-started, at most
:meth:`~mpc.qp.dual_active_set.DualActiveSet.default_steps` steps) ends at the exact,
verified solution or proves the QP infeasible. Whether OSQP's ADMM ran on a step is in
``Solution.iterations`` (0: it did not), and how often each stage answered in
:attr:`Backend.finish_counts`; the solver benchmark reports both. A solve is staged:

0. With a dual warm start (the previous solution shifted) that has a nonzero multiplier, the
   dual method starts from its active set, **without any ADMM iteration**: on consecutive
   steps the active set rarely changes, so it usually ends in one or two steps. On those
   steps OSQP itself does not run (``Solution.iterations`` is 0; the active-set steps are in
   ``Solution.active_set_steps``, the counts per stage in :attr:`Backend.finish_counts`).
1. Otherwise (a first constrained step, or stage 0 not verified), by default
   (``finish_iter = 0``, :data:`FINISH_ITER`) the dual method **cold** from eq 21's plan
   (no multiplier: always a valid start). With ``finish_iter > 0`` a short ADMM run first
   (``eps_abs = eps_rel = 1e-2``, at most ``finish_iter`` iterations), then the dual method
   from the rows OSQP's iterate sees as active (OSQP's own rule: row i at its lower bound if
   ``A_i x − l_i < −y_i``, at its upper one if ``u_i − A_i x < y_i``). ``finish_steps`` caps
   the dual method's steps per attempt (default its
   :meth:`~mpc.qp.dual_active_set.DualActiveSet.default_steps`).
   When the dual method proves the hard QP infeasible (stage 0 or 1), the solve returns
   ``INFEASIBLE`` (the controller's chain then runs phase 1 of the softening).
2. Only when the dual method hits its step cap or rounding breaks it (not seen on the
   solver benchmark): OSQP's ADMM as the backup, warm-started from the shifted previous
   solution (or continuing from stage 1's iterate):
   ``eps`` 1e-2 (the rest of the stage-1 budget), then ``stage_eps`` (1e-3, 1e-5, 1e-7),
   each point accepted only if it passes the KKT check (:meth:`QPProblem.is_optimal`,
   tolerance :data:`~mpc.qp.polish.KKT_TOL`), else after the project's active-set polish
   (:mod:`mpc.qp.polish`). If nothing verifies, the tightest stage that OSQP reports
   converged is returned as ``SOLVED`` (OSQP's own criterion: :meth:`Solution.is_optimal`
   then tells it is not exact); when no stage converged, the last point is returned as
   ``INACCURATE`` or ``ITERATION_LIMIT`` (the controller's chain then checks it and falls
   back). OSQP's own polishing is off by default: it prints "Polishing not needed" from its
   C code whatever ``verbose`` says.

Determinism: the budgets are **counts** (``max_iter`` ADMM iterations for all stages
together, default 1000, and the dual method's step cap). OSQP's wall-clock ``time_limit`` is off unless given explicitly (for paced
real-time runs), and ρ adapts at a fixed interval (``adaptive_rho_interval = 25``): OSQP's
automatic interval (0) is chosen from the measured setup time, so a busy machine would
change the iterates. The same inputs give the same moves on an idle and a loaded machine.

``verbose = False``: OSQP's C code prints nothing. Settings are checked at construction
against :data:`SETTING_RULES` (OSQP's own validation rules, plus ``stage_eps``,
``finish_iter`` and ``finish_steps``); an unknown
key or a bad value raises :class:`~mpc.errors.MPCValueError` naming it.

Absent limits arrive as ``±inf`` in ``l``/``u``; osqp's ``setup`` and ``update`` clamp them
to ``±OSQP_INFTY``, its representation of an absent side.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any, Mapping

import numpy as np

from ..formulation import QPProblem, QPStructure, WarmStart
from ..dual_active_set import DualActiveSet, DualResult, DualStatus, load_kernel
from ..polish import KKT_TOL, ActiveSetPolish
from ..solution import Solution, SolveStatus
from ._common import SetUpAhead, check_settings, failed, is_bool, is_int, is_real, solved, without_rows

NAME = "osqp"

DEFAULT_SETTINGS: dict[str, Any] = {
    "eps_abs": 1e-2,
    "eps_rel": 1e-2,
    "polishing": False,
    "max_iter": 1000,
    "check_termination": 5,
    "adaptive_rho": True,
    "adaptive_rho_interval": 25,
    "warm_starting": True,
    "scaling": 10,
    "verbose": False,
}
"""OSQP settings of stage 1 (module docstring)."""

FINISH_ITER = 0
"""ADMM iterations of stage 1 before the dual active-set finish (setting ``finish_iter``).

0: stage 1 starts the dual method cold from eq 21's plan. Measured on the solver benchmark's
bench scenario (setpoint jumps, where no multiplier of the previous step exists): 39-45
active-set steps, 0.3-0.6 ms for the whole control step in the loop, against 1.0-1.2 ms with
25 ADMM iterations first (OSQP's update, its iterations and the finish from the rows its
iterate sees as active). ADMM then runs only in the backup (stage 2)."""

STAGE_EPS = (1e-3, 1e-5, 1e-7)
"""``eps_abs = eps_rel`` of the later stages (override with the setting ``stage_eps``)."""

SETTING_RULES = {
    "eps_abs": (is_real(0.0), "a real >= 0"),
    "eps_rel": (is_real(0.0), "a real >= 0"),
    "eps_prim_inf": (is_real(0.0, open_lo=True), "a real > 0"),
    "eps_dual_inf": (is_real(0.0, open_lo=True), "a real > 0"),
    "rho": (is_real(0.0, open_lo=True), "a real > 0"),
    "sigma": (is_real(0.0, open_lo=True), "a real > 0"),
    "alpha": (is_real(0.0, 2.0, open_lo=True, open_hi=True), "a real in (0, 2)"),
    "delta": (is_real(0.0, open_lo=True), "a real > 0"),
    "max_iter": (is_int(1), "an int >= 1"),
    "check_termination": (is_int(0), "an int >= 0"),
    "polishing": (is_bool, "a bool"),
    "polish_refine_iter": (is_int(0), "an int >= 0"),
    "adaptive_rho": (is_bool, "a bool"),
    "adaptive_rho_interval": (is_int(1), "an int >= 1 (0, OSQP's timing-based choice, is not deterministic)"),
    "adaptive_rho_tolerance": (is_real(1.0), "a real >= 1"),
    "adaptive_rho_fraction": (is_real(0.0, open_lo=True), "a real > 0"),
    "warm_starting": (is_bool, "a bool"),
    "scaling": (is_int(0), "an int >= 0"),
    "scaled_termination": (is_bool, "a bool"),
    "check_dualgap": (is_bool, "a bool"),
    "verbose": (lambda v: v is False or v == 0, "False (library code prints nothing)"),
    "time_limit": (is_real(0.0, open_lo=True), "a real > 0 (seconds, for paced real-time runs)"),
    "finish_iter": (is_int(0), "an int >= 0 (ADMM iterations before the active-set finish)"),
    "finish_steps": (is_int(1), "an int >= 1 (the active-set finish's step cap per attempt)"),
    "stage_eps": (lambda v: all(is_real(0.0, open_lo=True)(e) for e in v), "a sequence of reals > 0"),
}
"""Accepted settings -> (check, what is allowed)."""


def kkt_residuals(problem: QPProblem, x: np.ndarray, y: np.ndarray) -> float:
    """Largest relative KKT residual of ``(x, y)``: :meth:`QPProblem.residuals` reduced to one
    number (the primal part relative to ``max(1, ‖Ax‖∞)``). Kept under its earlier name.

    Parameters
    ----------
    problem : QPProblem
        The QP.
    x, y : numpy.ndarray
        Primal and dual points (OSQP's sign convention).
    """
    A = problem.structure.A_dense
    scale = max(1.0, float(np.abs(A @ x).max())) if A.shape[0] else 1.0
    return problem.residuals(x, y).worst(scale)


def is_available() -> bool:
    """Whether ``osqp`` 1.x can be imported."""
    try:
        import osqp
    except ImportError:
        return False
    return int(str(getattr(osqp, "__version__", "0")).split(".")[0]) >= 1


class Backend(SetUpAhead):
    """OSQP with the exact active-set finish, staged as in the module docstring.

    Parameters
    ----------
    settings : mapping or None
        Merged over :data:`DEFAULT_SETTINGS`; checked against :data:`SETTING_RULES`.

    Attributes
    ----------
    setups : int
        How many times the solver was set up.
    matrix_updates : int
        How many times :meth:`update_structure` replaced the matrix values in place.
    finish_counts : dict of str to int
        How many solves ended where: ``"shifted"`` (stage 0, no ADMM), ``"short"`` (stage 1),
        ``"backup"`` (stage 2 verified a point), ``"infeasible"`` (the dual method proved
        the QP infeasible), ``"unverified"`` (nothing verified).
    stage_counts : list of int
        How many solves were verified without the backup (stages 0-1), at each backup
        stage (eps 1e-2, then ``stage_eps``), and, last, how many verified none.
    """

    name = NAME
    proves_infeasibility = True   # an active-set method (the chain tries it before phase 1)

    def __init__(self, settings: Mapping[str, Any] | None = None) -> None:
        import osqp

        self._osqp = osqp
        user = check_settings(NAME, settings, SETTING_RULES)
        load_kernel()   # numba's compilation or cache load here, not in the first control step
        self.stage_eps = tuple(float(e) for e in user.pop("stage_eps", STAGE_EPS))
        self.finish_iter = int(user.pop("finish_iter", FINISH_ITER))
        self.finish_steps: int | None = user.pop("finish_steps", None)
        self.settings = {**DEFAULT_SETTINGS, **user}
        S = osqp.SolverStatus
        self._status = {
            int(S.OSQP_SOLVED): SolveStatus.SOLVED,
            int(S.OSQP_SOLVED_INACCURATE): SolveStatus.INACCURATE,
            int(S.OSQP_MAX_ITER_REACHED): SolveStatus.ITERATION_LIMIT,
            int(S.OSQP_TIME_LIMIT_REACHED): SolveStatus.TIME_LIMIT,
            int(S.OSQP_PRIMAL_INFEASIBLE): SolveStatus.INFEASIBLE,
            int(S.OSQP_PRIMAL_INFEASIBLE_INACCURATE): SolveStatus.INFEASIBLE,
        }
        self._solver: Any = None
        self._structure: QPStructure | None = None
        self._polish: ActiveSetPolish | None = None
        self._dual: DualActiveSet | None = None
        self._stale = False   # OSQP holds an older step's q, l, u (sent only before ADMM runs)
        self.setups = 0
        self.matrix_updates = 0
        self.finish_counts = {k: 0 for k in ("shifted", "short", "backup", "infeasible", "unverified")}
        self.stage_counts = [0] * (len(self.stage_eps) + 3)

    def _is_set_up_for(self, structure: QPStructure) -> bool:
        return self._solver is not None and self._structure is structure

    def _set_up(self, problem: QPProblem) -> None:
        self._setup(problem)

    def _setup(self, problem: QPProblem) -> None:
        s = self._osqp.OSQP()
        s.setup(problem.P, problem.q, problem.A, problem.l, problem.u, **{**self.settings, "max_iter": self._stage1_cap()})
        self._solver, self._structure, self._stale = s, problem.structure, False
        self._polish = ActiveSetPolish(problem.structure)
        self._dual = DualActiveSet(problem.structure)
        self.setups += 1

    def update_structure(self, structure: QPStructure) -> bool:
        """Take the matrices of ``structure`` into the set-up problem in place, with OSQP's
        public ``update(Px=, Ax=)`` (values only: OSQP keeps its scaling and refactors the
        KKT matrix), instead of a new setup at the next solve (self-tuning DMC,
        :meth:`mpc.qp.formulation.DenseQP.replace_G`).

        Parameters
        ----------
        structure : QPStructure
            The new fixed part; its ``P`` and ``A`` must have the sparsity pattern (shape,
            ``indptr``, ``indices``) of the set-up problem's.

        Returns
        -------
        bool
            True when updated in place; False when nothing is set up yet or the pattern
            differs (the next :meth:`solve` then sets up, counted in :attr:`setups`).
        """
        old = self._structure
        if self._solver is None or old is None or not (_same_pattern(old.P, structure.P)
                                                       and _same_pattern(old.A, structure.A)):
            return False
        self._solver.update(Px=np.asarray(structure.P.data, dtype=float), Ax=np.asarray(structure.A.data, dtype=float))
        self._structure = structure
        self._polish = ActiveSetPolish(structure)
        self._dual = DualActiveSet(structure)
        self._stale = True
        self.matrix_updates += 1
        return True

    def _accept(self, problem: QPProblem, res: Any) -> tuple[np.ndarray, np.ndarray] | None:
        """The verified exact solution from one backup stage's result, or None."""
        x = np.array(res.x, dtype=float)
        y = np.array(res.y, dtype=float)
        if not (np.isfinite(x).all() and np.isfinite(y).all()):
            return None
        if problem.is_optimal(x, y, KKT_TOL):
            return x, y
        return self._polish.polish(problem, x, y) if self._polish is not None else None

    def _stages(self, problem: QPProblem, iters: int) -> tuple[tuple[np.ndarray, np.ndarray] | None, Any, int, bool]:
        """The backup (stage 2 of the module docstring), after ``iters`` ADMM iterations:
        the verified solution (or None), the result to report otherwise, the iterations used
        and whether that result converged."""
        solver, budget = self._solver, int(self.settings["max_iter"])
        res, got, converged = None, None, None
        eps_list = (float(self.settings["eps_abs"]),) + self.stage_eps
        try:
            for k, eps in enumerate(eps_list):
                if iters >= budget:
                    break
                solver.update_settings(eps_abs=eps, eps_rel=eps, max_iter=budget - iters)
                run = solver.solve(raise_error=False)
                iters += int(run.info.iter)
                status = self._status.get(int(run.info.status_val))
                if status in (SolveStatus.SOLVED, SolveStatus.INACCURATE, SolveStatus.ITERATION_LIMIT):
                    got = self._accept(problem, run)
                if got is not None:
                    self.stage_counts[k + 1] += 1
                    break
                if status is SolveStatus.SOLVED:
                    converged = run
                else:
                    res = run
                if status is not SolveStatus.SOLVED or iters >= budget:
                    break   # infeasible, out of budget or broken: tighter stages cannot help
        finally:
            self._restore()
        if got is None:
            self.stage_counts[-1] += 1
        return got, (converged if converged is not None else res), iters, converged is not None

    def _stage1_cap(self) -> int:
        """OSQP's ``max_iter`` between solves: stage 1's ``finish_iter`` (the whole budget
        when stage 1 runs no ADMM), so that stage 1 changes no setting."""
        budget = int(self.settings["max_iter"])
        return min(self.finish_iter, budget) if self.finish_iter else budget

    def _restore(self) -> None:
        """Stage 1's settings back after the backup (the next solve starts with them)."""
        self._solver.update_settings(eps_abs=self.settings["eps_abs"], eps_rel=self.settings["eps_rel"],
                                     max_iter=self._stage1_cap())

    def _sync(self, problem: QPProblem) -> None:
        """Send this step's vectors to OSQP (``update(q=, l=, u=)``) before ADMM runs: a
        solve that stage 0 answers never touches OSQP (its update costs 80-170 µs inside
        the closed loop, measured on the solver benchmark)."""
        if self._stale:
            self._solver.update(q=problem.q, l=problem.l, u=problem.u)
            self._stale = False

    def _short_run(self, problem: QPProblem) -> tuple[DualResult, int]:
        """Stage 1: ``finish_iter`` ADMM iterations, then the dual method from the rows the
        iterate sees as active (cold from eq 21's plan when ``finish_iter`` is 0)."""
        if not self.finish_iter:
            return self._dual.solve(problem, max_steps=self.finish_steps), 0
        run = self._solver.solve(raise_error=False)   # max_iter is stage 1's between solves
        x, y = np.asarray(run.x, dtype=float), np.asarray(run.y, dtype=float)
        if not (np.isfinite(x).all() and np.isfinite(y).all()):
            return self._dual.solve(problem, max_steps=self.finish_steps), int(run.info.iter)
        Ax = problem.structure.A_dense @ x
        upper = (problem.u - Ax) < y
        active = ((Ax - problem.l) < -y) | upper
        return self._dual.solve(problem, active, upper, self.finish_steps), int(run.info.iter)

    def _finish(self, problem: QPProblem, warm: WarmStart | None, t0: float) -> tuple[Solution | None, int, int]:
        """Stages 0 and 1: the verified or infeasible answer (None if neither), the ADMM
        iterations and the active-set steps used."""
        y = _warm_dual(warm, problem.structure)
        steps = 0
        if y is not None and np.any(y != 0.0):
            got = self._dual.solve(problem, y != 0.0, y > 0.0, self.finish_steps)
            steps += got.steps
            if got.ok or got.status is DualStatus.INFEASIBLE:
                return self._finished(problem, got, "shifted", 0, steps, t0), 0, steps
        if self.finish_iter:
            self._admm_start(problem, warm)
        got, iters = self._short_run(problem)
        steps += got.steps
        if got.ok or got.status is DualStatus.INFEASIBLE:
            return self._finished(problem, got, "short", iters, steps, t0), iters, steps
        return None, iters, steps

    def _admm_start(self, problem: QPProblem, warm: WarmStart | None) -> None:
        """This step's vectors and the warm start into OSQP, before its first ADMM iteration."""
        self._sync(problem)
        if warm is not None:
            self._solver.warm_start(x=warm.x, y=_warm_dual(warm, problem.structure))

    def _finished(self, problem: QPProblem, got: DualResult, where: str, iters: int, steps: int,
                  t0: float) -> Solution:
        """The Solution of a dual-method result that solved or proved infeasibility."""
        if got.ok:
            self.finish_counts[where] += 1
            self.stage_counts[0] += 1
            return replace(solved(problem, got.x, NAME, t0, iters, objective=got.objective, y=got.y),
                           active_set_steps=steps)
        self.finish_counts["infeasible"] += 1
        return replace(failed(problem, SolveStatus.INFEASIBLE, NAME, t0, iters,
                              cause="primal infeasible (proved by the dual active-set method)"),
                       active_set_steps=steps)

    def solve(self, problem: QPProblem, warm: WarmStart | None = None) -> Solution:
        """Solve one QP; never raises for solver trouble (the status says what happened).

        Parameters
        ----------
        problem : QPProblem
            The QP.
        warm : WarmStart or None, optional
            Primal (and, when its length matches the rows, dual) starting point.
        """
        st = problem.structure
        t0 = time.perf_counter()
        if not st.n_rows:
            return without_rows(problem, NAME, t0)
        try:
            if self._solver is None or self._structure is not st:
                self._setup(problem)
            else:
                self._stale = True
            done, iters, steps = self._finish(problem, warm, t0)
            if done is not None:
                return done
            if not self.finish_iter:
                self._admm_start(problem, warm)
            got, res, iters, converged = self._stages(problem, iters)
        except Exception as exc:  # noqa: BLE001 - a backend failure must not stop the loop
            self._solver = None
            return failed(problem, SolveStatus.ERROR, NAME, t0, cause=f"{type(exc).__name__}: {exc}")
        self.finish_counts["backup" if got is not None else "unverified"] += 1
        if got is not None:
            return replace(solved(problem, got[0], NAME, t0, iters, y=got[1]), active_set_steps=steps)
        status = SolveStatus.SOLVED if converged else self._status.get(int(res.info.status_val), SolveStatus.ERROR)
        if status in (SolveStatus.SOLVED, SolveStatus.INACCURATE, SolveStatus.ITERATION_LIMIT):
            sol = solved(problem, np.array(res.x, dtype=float), NAME, t0, iters,
                         y=np.array(res.y, dtype=float), status=status)
            return replace(sol, active_set_steps=steps)
        return replace(failed(problem, status, NAME, t0, iters, cause=str(res.info.status)), active_set_steps=steps)


def _warm_dual(warm: WarmStart | None, structure: QPStructure) -> np.ndarray | None:
    """The warm start's dual point when it fits the structure's rows, else None."""
    if warm is None or warm.y is None or warm.y.shape != (structure.n_rows,):
        return None
    return warm.y


def _same_pattern(a: Any, b: Any) -> bool:
    """Whether two CSC matrices have the same shape and sparsity pattern."""
    return (a.shape == b.shape and a.nnz == b.nnz and np.array_equal(a.indptr, b.indptr)
            and np.array_equal(a.indices, b.indices))
