"""OSQP, used natively (osqp 1.x): matrices set up once, then only ``update(q, l, u)`` and a
warm start per step.

Settings chosen for the constrained-DMC QP (m + 1 ≤ ~50 variables, dense ``G`` rows, a
sequence of closely related problems), all overridable through ``settings``:

Stages: loose ADMM (+ polishing), tighter ADMM only if no exact point is verified
    ADMM converges fast to a rough point and slowly to an accurate one (on this problem,
    with duals of order 1e4 from the L1 slack weight, a tight ``eps`` costs hundreds to
    thousands of iterations). Polishing (OSQP's reduced KKT solve on the guessed active
    set) turns a rough point into the exact solution when the guess is right. So stage 1
    runs with ``eps_abs = eps_rel = 1e-2`` (polishing as below); its result is accepted only
    if the unconstrained minimiser is feasible (then it is the exact solution: the polish of
    an empty active set), or if OSQP reports the polish successful **and** the polished
    point passes an independent KKT check (stationarity, feasibility, dual signs and
    complementarity, :func:`kkt_residuals`). Otherwise the later stages tighten to ``eps_abs = eps_rel`` =
    1e-3, 1e-5, 1e-7 (``stage_eps``), each continuing from the previous iterate and
    polishing again, until a polish verifies; the last stage's ADMM point is returned if
    none does. That keeps the applied move within 1 mV of the exact solution (tested
    against an exact KKT solution). A stage that hits the budget ends the solve.
KKT polish between chunks of iterations (``kkt_polish = True``, ``polish_every = 10``, ``polish_from = 25``)
    Measured on the benchmark's loops: where the QP's iterations jump (a setpoint jump that
    saturates the slew and then the voltage limit), the active set is **degenerate** (the
    slew rows of the first moves and the voltage row they end on are dependent: 22 active
    rows for 21 variables), so OSQP's polish fails at every tolerance and the solve ran
    through all stages to 1e-7 (300-1700 iterations). ADMM, though, has the right active
    set after a few tens of iterations. So every stage runs in chunks of 10, 20, 40, ...
    iterations (a chunk limit is not a failure), and between chunks (from 25 iterations on) and after convergence
    :meth:`Backend._kkt_polish` solves the equality-constrained QP of the guessed active set
    through its regularised, iteratively refined dual system (exact ``x`` also for
    dependent rows), fits multipliers of the right signs, corrects the guess a few times
    (primal-dual active-set steps) and accepts the point only if the independent KKT check
    passes. On the benchmark (``benchmarks/bench_solvers.py``) this took the iteration p99
    from ~425 to 30 (linear) and ~320 to 30 (bench), and the steps that needed the tighter
    stages from ~2 % to 0 (linear) and 3 of 2400 (bench); the step-time tail that remains
    is Python work (a polish round costs ~70 µs, about 20 ADMM iterations). The last stage
    runs in one piece, so its ADMM point, returned when nothing verifies, met 1e-7.
    ``kkt_polish_first = False``: OSQP's lazy polish is tried before the KKT polish after
    a converged stage 1 (cheaper when the active set is not degenerate).
``polishing = True``, ``polish_refine_iter = 3``, polished lazily (``lazy_polish = True``)
    Polishing costs more than the few ADMM iterations of a warm-started step. Stage 1 runs
    without it; when the unconstrained minimiser is feasible (most steps: no limit
    active) that is already the exact solution. Only otherwise is polishing switched on
    and ``solve()`` called again, continuing from the stage-1 iterate (it meets the
    tolerance at the first check and polishes). ``lazy_polish=False`` polishes every step.
``max_iter = 4000``, ``time_limit = 5e-3`` s for all stages together
    The budget: half a sample of the default 10 ms period. Hitting either gives status
    ``"max_iter"`` / ``"time_limit"`` and the controller falls back.
``check_termination = 5``
    Warm-started problems converge in a few tens of iterations; checking every 5 instead of
    the default 25 stops early.
``adaptive_rho = True`` (``adaptive_rho_interval = 0``, OSQP's automatic interval),
``adaptive_rho_tolerance = 10``
    ρ adapts when the active set changes (a setpoint jump, a slew limit switching on, an
    unreachable stroke limit making the slack active), which is where the iteration count
    and the tail of the step time come from (see ``benchmarks/bench_solvers.py``). With
    the default tolerance 5, ρ was seen to cycle between two values a factor ~8 apart
    without converging on slack-active problems (the time limit hit after >2000
    iterations); a tolerance of 10 suppresses the cycle.
``warm_starting = True``, ``verbose = False``, ``scaling = 10`` (OSQP default).

Per step the vectors go in through the extension object's ``update_data_vec`` and the solve
through its ``solve`` (what ``OSQP.update``/``OSQP.solve`` call, without their per-call
Python bookkeeping: derivative caches, the info namespace); the public methods are used if
the installed osqp lacks that object.

Absent limits arrive as ``±inf`` in ``l``/``u``; at setup the osqp wrapper, and per step
this backend in the same way, clamp them to ``±OSQP_INFTY``, which is how OSQP represents
an absent side (no other large number is ever used).
"""

from __future__ import annotations

import math
import time
from typing import Any, Mapping

import numpy as np
from scipy.linalg.lapack import dpotrf, dpotrs
from scipy.optimize import nnls

from ..formulation import QPProblem, QPStructure, WarmStart
from ..solution import SOLVED, Solution

NAME = "osqp"

DEFAULT_SETTINGS: dict[str, Any] = {
    "eps_abs": 1e-2,
    "eps_rel": 1e-2,
    "polishing": True,
    "polish_refine_iter": 3,
    "max_iter": 4000,
    "time_limit": 5e-3,
    "check_termination": 5,
    "adaptive_rho": True,
    "adaptive_rho_interval": 0,
    "adaptive_rho_tolerance": 10.0,
    "warm_starting": True,
    "scaling": 10,
    "verbose": False,
}
"""OSQP settings of stage 1 (module docstring)."""

POLISH_EVERY = 10
"""Size of the first chunk of ADMM iterations of a stage (doubling after each); between chunks
the unconstrained minimiser is checked and :meth:`Backend._kkt_polish` is tried on the
iterate (setting ``polish_every``; 0 runs every stage in one piece)."""

POLISH_FROM = 25
"""Between chunks the KKT polish is tried only once this many iterations have run (setting
``polish_from``): an ADMM iteration costs ~3.5 µs and a polish attempt ~10 times that, and
the bench's ordinary steps converge in 10-15 iterations."""

STAGE_EPS = (1e-3, 1e-5, 1e-7)
"""``eps_abs = eps_rel`` of the later stages (override with the setting ``stage_eps``)."""

KKT_TOL = 1e-7
"""Relative tolerance of the KKT check that accepts a polished stage-1 solution."""


def is_available() -> bool:
    """Whether ``osqp`` 1.x can be imported."""
    try:
        import osqp
    except ImportError:
        return False
    return int(str(getattr(osqp, "__version__", "0")).split(".")[0]) >= 1


def _status(osqp_mod: Any, status_val: int) -> str:
    S = osqp_mod.SolverStatus
    table = {
        int(S.OSQP_SOLVED): SOLVED,
        int(S.OSQP_SOLVED_INACCURATE): "solved_inaccurate",
        int(S.OSQP_MAX_ITER_REACHED): "max_iter",
        int(S.OSQP_TIME_LIMIT_REACHED): "time_limit",
        int(S.OSQP_PRIMAL_INFEASIBLE): "infeasible",
        int(S.OSQP_PRIMAL_INFEASIBLE_INACCURATE): "infeasible",
        int(S.OSQP_DUAL_INFEASIBLE): "dual_infeasible",
        int(S.OSQP_DUAL_INFEASIBLE_INACCURATE): "dual_infeasible",
        int(S.OSQP_NON_CVX): "non_convex",
    }
    return table.get(int(status_val), f"osqp_status_{int(status_val)}")


def kkt_residuals(problem: QPProblem, x: np.ndarray, y: np.ndarray) -> float:
    """Largest relative KKT residual of ``(x, y)`` (OSQP sign convention for ``y``).

    The maximum of: primal infeasibility (relative to ``max(1, ‖Ax‖∞)``); stationarity
    ``‖Px + q + Aᵀy‖∞`` (relative to ``max(1, ‖q‖∞, ‖Px‖∞)``); and the largest multiplier
    (relative to ``max(1, ‖y‖∞)``) that has the wrong sign or sits off its bound
    (``y_i > 0`` needs row i at its upper bound, ``y_i < 0`` at its lower bound, within
    ``1e-7·max(1, ‖Ax‖∞)``). ``inf`` for non-finite input.
    """
    st = problem.structure
    A = st.A_dense
    Px = st.P_dense @ x
    q = problem.q
    r = Px + q
    if A.shape[0]:
        r += y @ A
    scale_d = max(1.0, abs(q).max(), abs(Px).max())
    stat = abs(r).max() / scale_d
    if not A.shape[0]:
        return float(stat) if stat == stat else math.inf
    Ax = A @ x
    sa = max(1.0, abs(Ax).max())
    du = problem.u - Ax          # >= 0 when feasible
    dl = Ax - problem.l
    prim = max(0.0, -du.min(), -dl.min()) / sa
    tg = 1e-7 * sa
    bad = np.where(y > 0.0, du > tg, dl > tg) & (y != 0.0)
    comp = abs(y[bad]).max() / max(1.0, abs(y).max()) if bad.any() else 0.0
    v = max(prim, stat, comp)
    return float(v) if v == v else math.inf


class _Result:
    """``x``, ``y`` and ``info`` of one solve (the fields this backend reads)."""

    __slots__ = ("x", "y", "info")

    def __init__(self, x: Any, y: Any, info: Any) -> None:
        self.x, self.y, self.info = x, y, info


class Backend:
    """Native OSQP, two-stage as in the module docstring.

    The solver is set up on the first problem and again only when a problem of another
    :class:`~mpc.qp.formulation.QPStructure` arrives; otherwise each call is
    ``update(q=, l=, u=)``, ``warm_start(x=, y=)`` and ``solve()`` (plus, when the polished
    stage-1 point does not verify, ``update_settings(eps_abs=, eps_rel=)`` and a second
    ``solve()`` that continues from the first one's iterate).

    Attributes
    ----------
    setups : int
        How many times the solver was set up.
    stage2_count : int
        How many solves needed stage 2.
    """

    name = NAME
    _KKT_ROUNDS = 8

    def __init__(self, settings: Mapping[str, Any] | None = None) -> None:
        import osqp

        self._osqp = osqp
        user = dict(settings or {})
        self.stage_eps = tuple(float(e) for e in user.pop("stage_eps", STAGE_EPS))
        lazy = user.pop("lazy_polish", True)
        self._kkt_polish_on = bool(user.pop("kkt_polish", True))
        self._chunk = int(user.pop("polish_every", POLISH_EVERY)) if self._kkt_polish_on else 0
        self._kkt_first = bool(user.pop("kkt_polish_first", False))
        self._polish_from = int(user.pop("polish_from", POLISH_FROM))
        S = osqp.SolverStatus
        self._solved = int(S.OSQP_SOLVED)
        self._max_iter_status = int(S.OSQP_MAX_ITER_REACHED)
        # how a chunk that did not converge ends: at its limit, possibly "inaccurate"
        self._chunk_end = {self._max_iter_status, int(S.OSQP_SOLVED_INACCURATE)}
        self._hopeless = {int(S.OSQP_MAX_ITER_REACHED), int(S.OSQP_TIME_LIMIT_REACHED), int(S.OSQP_PRIMAL_INFEASIBLE), int(S.OSQP_PRIMAL_INFEASIBLE_INACCURATE),
                          int(S.OSQP_NON_CVX), int(S.OSQP_DUAL_INFEASIBLE), int(S.OSQP_DUAL_INFEASIBLE_INACCURATE)}
        self.settings = {**DEFAULT_SETTINGS, **user}
        self._lazy = bool(lazy) and bool(self.settings.get("polishing", False))
        self._solver: Any = None
        self._ext: Any = None
        self._inf = math.inf
        self._structure: QPStructure | None = None
        self._Hinv: np.ndarray | None = None
        self._Pinv: np.ndarray | None = None
        self._failed_guess: Any = None
        self.setups = 0
        self.stage2_count = 0

    def _setup(self, problem: QPProblem) -> None:
        s = self._osqp.OSQP()
        settings = dict(self.settings)
        if self._lazy:
            settings["polishing"] = False   # switched on only when needed (module docstring)
        settings["max_iter"] = self._stage1_max_iter()
        s.setup(problem.P, problem.q, problem.A, problem.l, problem.u, **settings)
        self._solver, self._structure = s, problem.structure
        ext = getattr(s, "_solver", None)
        self._ext = ext if hasattr(ext, "update_data_vec") else None
        self._inf = float(s.constant("OSQP_INFTY"))
        st = problem.structure
        self._Hinv = np.linalg.inv(st.P_dense[: st.n_du, : st.n_du])
        self._Pinv = None
        if self._kkt_polish_on and st.n_rows:
            Pinv = np.linalg.inv(st.P_dense) if np.linalg.matrix_rank(st.P_dense) == st.n else None
            self._Pinv = Pinv if Pinv is not None and np.isfinite(Pinv).all() else None
            if self._Pinv is not None:   # the KKT polish's fixed products: A P⁻¹ and A P⁻¹ Aᵀ
                self._AP = st.A_dense @ self._Pinv
                self._S = self._AP @ st.A_dense.T
                # pairs of identical rows (the first voltage row and the first slew row are
                # both Δu(t)): only the tighter of the two may be in an active-set guess
                _, group = np.unique(st.A_dense, axis=0, return_inverse=True)
                group = np.asarray(group).ravel()
                pairs = [(int(r[0]), int(j)) for g in np.unique(group) if (r := np.flatnonzero(group == g)).size > 1
                         for j in r[1:]]
                self._dup = np.array(pairs, dtype=int).reshape(-1, 2)
        self.setups += 1

    def _stopped_at_chunk(self, res: Any, st: Any) -> bool:
        """Whether a run ended at its chunk's iteration limit without converging. A run
        that used its whole limit counts as stopped even if OSQP reports it solved (seen
        with a limit of a few iterations right after a converged, polished run)."""
        s = int(res.info.status_val)
        return s in self._chunk_end or (s == self._solved and int(res.info.iter) >= int(st.max_iter))

    def _stage1_max_iter(self) -> int:
        """Iteration limit of stage 1's first run: the first chunk when polishing between
        chunks, else the whole budget."""
        total = int(self.settings["max_iter"])
        return min(self._chunk, total) if self._chunk > 0 else total

    def _unconstrained(self, problem: QPProblem) -> np.ndarray | None:
        """The minimiser with every limit inactive (eq 21 plan, ε = 0), if it is feasible:
        then it is the QP's solution (the KKT conditions hold with all multipliers zero
        except ``-slack_l1`` on the slack sign row)."""
        st = problem.structure
        x = np.zeros(st.n)
        x[: st.n_du] = -self._Hinv @ problem.q[: st.n_du]
        return x if problem.violation(x) <= 1e-9 * max(1.0, abs(x).max()) else None

    def _kkt_polish(self, problem: QPProblem, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Polish robust to a degenerate active set; the exact solution if it verifies.

        The active set is guessed from the ADMM point by OSQP's own rule (row i at its
        lower bound if ``A_i x − l_i < −y_i``, at its upper one if ``u_i − A_i x < y_i``).
        The equality-constrained QP on it is solved through its dual system
        ``(A_a P⁻¹ A_aᵀ) ν = −(b_a + A_a P⁻¹ q)``, ``x = −P⁻¹(q + A_aᵀ ν)``, by a Cholesky
        factorisation with a relative regularisation of 1e-12 and two steps of iterative
        refinement, so that linearly dependent active rows (a slew-limited run of moves
        that also ends exactly at a voltage limit: more active rows than variables, where
        OSQP's polish fails at every tolerance) still give the unique ``x``. If the
        multipliers have a wrong sign, those of the right signs are fitted by non-negative
        least squares on ``P x + q + A_aᵀ ν = 0`` (one valid choice among many when the rows
        are dependent). Up to ``_KKT_ROUNDS`` rounds with primal-dual active-set corrections of
        the guess in between: rows the point violates are added, rows whose multiplier has
        the wrong sign are dropped. Accepted
        only if :func:`kkt_residuals` ≤ ``KKT_TOL``.
        """
        Pinv = self._Pinv
        if Pinv is None:
            return None
        st = problem.structure
        A, q, l, u = st.A_dense, problem.q, problem.l, problem.u
        Ax = A @ x
        upper_all = (u - Ax) < y
        active = ((Ax - l) < -y) | upper_all
        key = (active.tobytes(), upper_all.tobytes())
        if key == self._failed_guess:
            return None   # the same guess as the last attempt of this solve, which failed
        self._failed_guess = key
        Pq = Pinv @ q
        APq = self._AP @ q
        for _ in range(self._KKT_ROUNDS):
            self._one_of_identical_rows(active, upper_all, l, u)
            act = np.flatnonzero(active)
            if not act.size:
                return None
            upper = upper_all[act]
            b = np.where(upper, u[act], l[act])
            Aa = A[act]
            AP = self._AP[act]
            S = self._S[np.ix_(act, act)]
            S.flat[:: act.size + 1] += 1e-12 * float(S.diagonal().max())
            c, info = dpotrf(S, lower=1)    # LAPACK directly: scipy's wrappers cost ~15 µs a call
            if info != 0:
                return None
            nu = dpotrs(c, -(b + APq[act]), lower=1)[0]
            for _ in range(2):   # iterative refinement of A_a x = b_a
                xk = -(Pq + nu @ AP)
                nu -= dpotrs(c, b - Aa @ xk, lower=1)[0]
            xk = -(Pq + nu @ AP)   # stationary with nu by construction
            Axk = A @ xk
            tol = 1e-9 * max(1.0, float(np.abs(Axk).max()))
            viol_u, viol_l = Axk - u > tol, l - Axk > tol
            violated = viol_u | viol_l
            sgn = np.where(upper, 1.0, -1.0)
            wrong = sgn * nu < 0.0
            if not violated.any():
                if wrong.any():   # dependent rows: fit multipliers of the right signs
                    mu, _ = nnls((Aa * sgn[:, None]).T, -(st.P_dense @ xk + q))
                    nu = sgn * mu
                yk = np.zeros(st.n_rows)
                yk[act] = nu
                if kkt_residuals(problem, xk, yk) <= KKT_TOL:
                    return xk, yk
            if not (violated.any() or wrong.any()):
                return None
            # primal-dual active-set correction: drop rows with a wrong-sign multiplier,
            # add the rows the point violates (at the side it violates)
            active[act[wrong]] = False
            active |= violated
            upper_all = np.where(viol_u, True, np.where(viol_l, False, upper_all))
        return None

    def _one_of_identical_rows(self, active: np.ndarray, upper: np.ndarray, l: np.ndarray, u: np.ndarray) -> None:
        """Of two identical rows both in the guess, keep the one whose active bound binds
        (the smaller upper bound, the larger lower bound); in place."""
        for i, j in self._dup:
            if active[i] and active[j]:
                if upper[i] and upper[j]:
                    active[j if u[i] <= u[j] else i] = False
                elif not upper[i] and not upper[j]:
                    active[j if l[i] >= l[j] else i] = False

    def _verified(self, problem: QPProblem, res: Any, own: bool = True) -> tuple[np.ndarray, np.ndarray] | None:
        """The exact solution from a stage's result, if its polish verifies (or the
        unconstrained minimiser is feasible, or, with ``own``, :meth:`_kkt_polish` of the
        ADMM point verifies); else None."""
        if int(res.info.status_val) != self._solved:
            return None
        x = np.array(res.x, dtype=float)
        y = np.array(res.y, dtype=float)
        st = problem.structure
        polished = int(res.info.status_polish) == 1
        # the polish's active set: none but the slack sign row -> the exact eq 21 plan below
        only_slack = polished and np.count_nonzero(y) == np.count_nonzero(y[st.rows.slack])
        if polished and not only_slack and kkt_residuals(problem, x, y) <= KKT_TOL:
            return x, y
        got = self._unconstrained_solution(problem)
        if got is None:
            if only_slack and kkt_residuals(problem, x, y) <= KKT_TOL:
                return x, y
            return self._kkt_polish(problem, x, y) if own else None
        return got

    def _unconstrained_solution(self, problem: QPProblem) -> tuple[np.ndarray, np.ndarray] | None:
        """``(x, y)`` of :meth:`_unconstrained` with its multipliers, or None."""
        xu = self._unconstrained(problem)
        if xu is None:
            return None
        st = problem.structure
        yu = np.zeros(st.n_rows)
        if st.n_slack:   # only the slack sign row is active: y = -slack_l1
            yu[st.rows.slack] = -problem.q[st.n_du]
        return xu, yu

    def _solve_staged(self, problem: QPProblem) -> tuple[np.ndarray, np.ndarray, Any, int, str | None]:
        """Stage 1 at the settings' eps, then (lazy polish and) tighter stages
        (``stage_eps``) continuing from the previous iterate until an exact point verifies;
        the last stage's ADMM point is returned if none does. Every stage runs in chunks of
        ``polish_every``, 2·``polish_every``, ... iterations with :meth:`_kkt_polish` of the
        iterate between chunks. ``max_iter`` and ``time_limit`` bound all stages together.
        The last item overrides OSQP's status: ``"solved"`` for a verified exact point,
        ``"max_iter"`` or ``"time_limit"`` when the total budget ran out between runs, else
        None."""
        t0 = time.perf_counter()
        self._failed_guess = None
        res = self._run()
        iters = int(res.info.iter)
        lazy = self._lazy
        own_first = self._kkt_first or not lazy
        got = self._verified(problem, res, own=own_first)
        if got is not None:
            return got[0], got[1], res, iters, SOLVED
        st = self._solver.settings
        max_iter, time_limit = int(self.settings["max_iter"]), float(self.settings["time_limit"])
        spent: str | None = None
        chunk0 = self._chunk

        def budget(chunk: int, eps: float | None = None, polish: bool | None = None) -> bool:
            """Settings of the next run: at most ``chunk`` iterations (0: all that is left)."""
            nonlocal spent
            left_it = max_iter - iters
            left_t = time_limit - (time.perf_counter() - t0)
            if left_it <= 0 or left_t <= 0.0:
                spent = "max_iter" if left_it <= 0 else "time_limit"
                return False
            st.max_iter = min(chunk, left_it) if chunk else left_it
            st.time_limit = left_t
            if eps is not None:
                st.eps_abs = st.eps_rel = eps
            if polish is not None:
                st.polishing = polish
            self._apply(st)
            return True

        def chunks(chunk: int) -> tuple[np.ndarray, np.ndarray] | None:
            """Continue a stage whose run stopped at its chunk limit: KKT polish of the
            iterate, then a chunk twice as long, until verified, converged or out of budget."""
            nonlocal res, iters
            while chunk and self._stopped_at_chunk(res, st) and iters < max_iter:
                got = self._unconstrained_solution(problem)
                if got is None and iters >= self._polish_from:
                    got = self._kkt_polish(problem, np.asarray(res.x, dtype=float), np.asarray(res.y, dtype=float))
                if got is not None:
                    return got
                chunk *= 2
                if not budget(chunk):
                    return None
                res = self._run()
                iters += int(res.info.iter)
                got = self._verified(problem, res)
                if got is not None:
                    return got
            return None

        try:
            got = chunks(chunk0)
            if got is not None:
                return got[0], got[1], res, iters, SOLVED
            if int(res.info.status_val) == self._max_iter_status and iters >= max_iter:
                spent = "max_iter"
            if lazy and not spent and int(res.info.status_val) not in self._hopeless and budget(0, polish=True):
                res = self._run()   # continues from the iterate: stops at once and polishes
                iters += int(res.info.iter)
                got = self._verified(problem, res, own=not own_first)
                if got is not None:
                    return got[0], got[1], res, iters, SOLVED
            self.stage2_count += 1
            for i, eps in enumerate(self.stage_eps):
                if spent or int(res.info.status_val) in self._hopeless - self._chunk_end:
                    break   # infeasible, or the budget is spent: tighter stages cannot help
                last = i == len(self.stage_eps) - 1
                # intermediate stages in chunks like stage 1; the last one in one piece, so
                # that its ADMM point, returned if nothing verifies, met its tolerance
                if not budget(0 if last else chunk0, eps, polish=True):
                    break
                res = self._run()
                iters += int(res.info.iter)
                got = self._verified(problem, res)
                if got is None and not last:
                    got = chunks(chunk0)
                if got is not None:
                    return got[0], got[1], res, iters, SOLVED
                if int(res.info.status_val) == self._max_iter_status and iters >= max_iter:
                    spent = "max_iter"
        finally:
            st.max_iter, st.time_limit = self._stage1_max_iter(), time_limit
            st.eps_abs, st.eps_rel = float(self.settings["eps_abs"]), float(self.settings["eps_rel"])
            st.polishing = bool(self.settings["polishing"]) and not lazy
            self._apply(st)
        return np.array(res.x, dtype=float), np.array(res.y, dtype=float), res, iters, spent

    def _run(self) -> Any:
        """One ``solve()``: through the extension object when available (osqp's Python
        ``solve`` also copies every info field into a namespace, ~10 µs per call)."""
        ext = self._ext
        if ext is None or not hasattr(ext, "solution"):
            return self._solver.solve(raise_error=False)
        ext.solve()
        sol = ext.solution
        return _Result(sol.x, sol.y, ext.info)

    def _apply(self, st: Any) -> None:
        """Hand a changed settings object to the solver."""
        if self._ext is not None and hasattr(self._ext, "update_settings"):
            self._ext.update_settings(st)
        else:   # pragma: no cover - older wrappers
            self._solver.update_settings(**{k: getattr(st, k) for k in
                                            ("max_iter", "time_limit", "eps_abs", "eps_rel", "polishing")})

    def solve(self, problem: QPProblem, warm: WarmStart | None = None) -> Solution:
        """Solve one QP; never raises for solver trouble (the status says what happened)."""
        st = problem.structure
        m = st.n_du
        t0 = time.perf_counter()
        try:
            if self._solver is None or self._structure is not st:
                self._setup(problem)
            elif self._ext is not None:
                # what osqp's update() does (±inf -> ±OSQP_INFTY, its representation of an
                # absent side), without its per-call bookkeeping for derivatives
                inf = self._inf
                self._ext.update_data_vec(q=problem.q, l=np.maximum(problem.l, -inf), u=np.minimum(problem.u, inf))
            else:
                self._solver.update(q=problem.q, l=problem.l, u=problem.u)
            if warm is not None:
                ws = self._ext.warm_start if self._ext is not None else self._solver.warm_start
                if warm.y is not None and warm.y.shape == (st.n_rows,):
                    ws(warm.x, warm.y)
                else:
                    ws(warm.x, None)
            x, y, res, iters, spent = self._solve_staged(problem)
            status = spent or _status(self._osqp, res.info.status_val)
        except Exception as exc:  # noqa: BLE001 - a backend failure must not stop the loop
            self._solver = None
            return Solution(
                du=np.full(m, math.nan), status=f"error: {type(exc).__name__}: {exc}",
                solve_time=time.perf_counter() - t0, backend=NAME,
            )
        dt = time.perf_counter() - t0
        # one reduction each instead of isfinite + all: a sum is finite iff every entry is
        if x.shape != (st.n,) or not math.isfinite(float(x.sum())):
            return Solution(du=np.full(m, math.nan), status=status if status != SOLVED else "nan_solution",
                            iterations=iters, solve_time=dt, backend=NAME)
        return Solution(
            du=x[:m].copy(),
            status=status,
            iterations=iters,
            solve_time=dt,
            slack=float(x[m]) if st.n_slack else 0.0,
            objective=problem.objective(x),
            backend=NAME,
            x=x,
            y=y if math.isfinite(float(y.sum())) else None,
        )
