"""The chain from one step's QP to a plan that is always applicable.

Every step of :class:`mpc.constrained_dmc.ConstrainedDMC` goes down this chain until a link
gives a plan that passes the hard-limit check (voltage and slew within :data:`HARD_TOL`):

1. **Unconstrained** (``path="unconstrained"``): eq 21's plan, when it breaks no row. Then
   it *is* the QP's solution (strictly convex QP, zero gradient, feasible: the KKT
   conditions hold with zero multipliers), so no backend is called. Exact, not an
   approximation.
2. **The requested backend** on the hard problem, warm-started (``path="qp"``).
3. When its answer is rejected and stroke limits exist: phase 1 of the lexicographic
   softening (:class:`~mpc.qp.min_violation.MinimumViolationLP`, its LP model kept for the
   structure) decides whether the hard problem is feasible. If it is not, the backend
   solves the minimum-violation relaxation (``path="relaxed"``; ``slack`` is the largest
   widening). With ``soft_output=True`` that is the designed answer (status ``SOLVED``);
   with hard limits it is a fallback with cause ``infeasible``. After a step whose stroke
   limits could not be met (and while the warm start carries on), phase 1 runs *before*
   link 2: a run of infeasible steps then skips the backend's attempt on a hard problem
   it cannot solve (an ADMM solver spends its whole iteration budget on it). Phase 1
   decides between the hard and the relaxed problem either way; the orders differ only
   where the least violation is below :data:`STROKE_TOL` (a backend's hard plan within
   that tolerance is accepted in the default order, the relaxation solved in this one).
   A backend that says ``proves_infeasibility`` (an active-set method: daqp, quadprog)
   keeps the default order: it proves an infeasible hard problem in a few steps, so trying
   it first costs little, and when the hard problem is feasible again it saves phase 1's
   LP.
4. **An exact second solver** (DAQP, or quadprog when DAQP was the first) on the same
   problem (hard or relaxed), when the backend fails or its plan is rejected
   (``path="exact_fallback"``).
5. **The minimum-violation plan** of phase 1 itself: within the voltage and slew limits, the
   least predicted stroke violation (``path="min_violation"``); when even phase 1 fails, the
   best of three braking plans (hold, full slew down, full slew up) by predicted violation
   (``path="brake"``).
6. Only where no stroke limit is set: eq 21's plan projected move by move onto the voltage
   and slew limits (``path="eq21_projected"``).

Links 4-6 give status ``FALLBACK`` with the first failure as ``cause``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import replace

import numpy as np

from .backends import QPBackend, available_backends, make_backend
from .dense_dmc import DenseQP, projected_plan
from .problem import QPProblem, WarmStart
from .min_violation import MinimumViolation, MinimumViolationLP
from .solution import Solution, SolveStatus

logger = logging.getLogger(__name__)

__all__ = ["HARD_TOL", "STROKE_TOL", "SolveChain", "projected_plan"]

HARD_TOL = 1e-4
"""Tolerance (V) of the hard-limit check on a plan before it is accepted.

0.1 mV, a twenty-fifth of the 2.4 mV step of a 12-bit DAQ on 0-10 V: an iterative solver's
plan that misses a limit by a few µV is accepted (the applied move is projected exactly by
:meth:`Constraints.clip_move` anyway); a plan that breaks a limit by more is rejected."""

STROKE_TOL = 0.05
"""Tolerance (mm) of the check of a plan's predicted stroke rows.

50 µm on a prediction: an ADMM point that OSQP reports converged misses rows of magnitude
~500 mm by a few hundredths of a millimetre at its default tolerances; the model's own
prediction error is of the order of a millimetre (``y_margin`` covers that). A plan that
misses a predicted stroke bound by more is rejected."""


def _exact_second(name: str) -> str | None:
    """The exact solver of link 4 for a requested backend (None if none is installed)."""
    avail = available_backends()
    for cand in ("daqp", "quadprog"):
        if cand != name and cand in avail:
            return cand
    return None


class SolveChain:
    """The chain of the module docstring for one :class:`DenseQP`.

    Parameters
    ----------
    qp : DenseQP or BlockQP
        The QP builder (fixed matrices): :class:`~mpc.qp.dense_dmc.DenseQP`, or
        :class:`~mpc.qp.block_dmc.BlockQP` for several inputs (the same methods).
    backend : QPBackend
        The requested backend object.
    unconstrained_first : bool, optional
        Run link 1 (default True); False sends every step to the backend.
    """

    def __init__(self, qp: DenseQP, backend: QPBackend, unconstrained_first: bool = True) -> None:
        self.qp = qp
        self.backend = backend
        self.unconstrained_first = unconstrained_first
        second = _exact_second(backend.name)
        self.second: QPBackend | None = make_backend(second) if second else None
        self._proves = bool(getattr(backend, "proves_infeasibility", False))
        c = qp.constraints
        self._soft = c.soft_output
        # phase 1's LP model, built now (not at the first step whose limits cannot be met)
        self._lp = MinimumViolationLP(qp.structure) if c.has_y_limits else None
        self._infeasible_before = False
        self.prepare()

    def prepare(self) -> None:
        """Set the backends up for the QP's current structure now (OSQP's setup and
        factorisation, DAQP's model, a first solve of phase 1's LP), not in the first
        control step that needs them; after
        :meth:`DenseQP.replace_G` rebuilt the structure, call it again (or the next solve
        sets up). Solver trouble here is left to that solve, which reports it."""
        probe = self.qp.probe()
        if self._lp is not None:
            self._lp.solve(probe)   # HiGHS' first solve allocates and factors: not in a control step
        for b in (self.backend, self.second):
            prepare = getattr(b, "prepare", None)
            if callable(prepare):
                try:
                    prepare(probe)
                except Exception:    # noqa: BLE001 - the first solve sets up again and reports it
                    logger.debug("backend %s: setup ahead of the first step failed", b.name, exc_info=True)

    # ------------------------------------------------------------------ links
    def solve(self, problem: QPProblem, u_prev: float, warm: WarmStart | None) -> Solution:
        """Go down the chain for one step's QP (module docstring).

        Parameters
        ----------
        problem : QPProblem
            The hard QP of this step (:meth:`DenseQP.problem`).
        u_prev : float
            Command applied at the previous sample [V].
        warm : WarmStart or None
            The previous plan shifted by one step.
        """
        infeasible_before, self._infeasible_before = self._infeasible_before and warm is not None, False
        infeasible_before = infeasible_before and not self._proves
        got = self.qp.unconstrained_step(problem) if self.unconstrained_first else None
        if got is not None:
            return Solution(du=got[0].copy(), status=SolveStatus.SOLVED, iterations=0, objective=got[2],
                            backend="eq21", x=got[0], y=got[1], path="unconstrained", problem=problem)
        mv = None
        if infeasible_before:   # the last step's stroke limits could not be met: phase 1 first
            mv = self._phase1(problem)
        if mv is None or mv.feasible:
            sol = _call(self.backend, problem, warm)
            why = self._reject(sol, problem, u_prev)
            if why is None:
                return sol
            if mv is None and self.qp.constraints.has_y_limits:
                mv = self._phase1(problem)
            if mv is None or mv.feasible:
                return self._fallback(problem, u_prev, warm, mv, False, why, sol)
        self._infeasible_before = True
        target = self.qp.relaxed(problem, mv.s_lower + 1e-6, mv.s_upper + 1e-6)
        relaxed = _call(self.backend, target, warm)
        why = self._reject(relaxed, target, u_prev)
        if why is None:
            return self._as_relaxed(relaxed, mv)
        return self._fallback(target, u_prev, warm, mv, True, why, relaxed)

    def _phase1(self, problem: QPProblem) -> MinimumViolation | None:
        """Phase 1 of the softening for this step, by the LP model kept for the structure."""
        if self._lp is None or self._lp.structure.A_dense is not problem.structure.A_dense:
            self._lp = MinimumViolationLP(problem.structure)
        return self._lp.solve(problem)

    def _reject(self, sol: Solution, target: QPProblem, u_prev: float) -> str | None:
        """Why a backend's solution may not be applied (None if it may)."""
        if sol.status is not SolveStatus.SOLVED:
            return f"{sol.status.value}{': ' + sol.cause if sol.cause else ''}"
        if sol.x is None or sol.du.shape != (target.structure.n_du,):
            return "error: no plan"
        v = self.qp.hard_violation(sol.du, u_prev)
        if v > HARD_TOL:
            return "error: non-finite plan" if v == math.inf else f"error: hard limits violated by {v:.3g} V"
        rs = target.structure.rows.stroke
        s = target.violation(sol.x, rows=rs)
        if s > STROKE_TOL:
            return f"error: stroke rows violated by {s:.3g} mm"
        return None

    def _as_relaxed(self, sol: Solution, mv: MinimumViolation) -> Solution:
        """The backend's accepted answer to the relaxed QP, marked as a relaxation (and, with
        hard stroke limits, as a fallback)."""
        if self._soft:
            return _with(sol, path="relaxed", slack=mv.peak)
        return _with(sol, status=SolveStatus.FALLBACK, cause="infeasible: hard stroke limits cannot be met",
                     path="relaxed", slack=mv.peak)

    def _fallback(self, target: QPProblem, u_prev: float, warm: WarmStart | None,
                  mv: MinimumViolation | None, relaxed: bool, why: str, failed: Solution) -> Solution:
        """Links 4-6 of the module docstring (``target``: the QP, relaxed if it had to be)."""
        problem = target
        if self.second is not None:
            sol = _call(self.second, target, warm)
            if self._reject(sol, target, u_prev) is None:
                return _with(sol, status=SolveStatus.FALLBACK, cause=why, path="exact_fallback",
                             slack=mv.peak if (mv is not None and relaxed) else 0.0)
        c = self.qp.constraints
        if c.has_y_limits:
            mv = mv if mv is not None else self._phase1(problem)
            if mv is not None and self.qp.hard_violation(mv.x, u_prev) <= HARD_TOL:
                return self._plan(problem, mv.x, why, "min_violation", failed, slack=mv.peak)
            return self._plan(problem, self._brake(problem, u_prev), why, "brake", failed)
        du = self.qp.projected(self.qp.unconstrained_plan(problem), u_prev)
        return self._plan(problem, du, why, "eq21_projected", failed)

    def _brake(self, problem: QPProblem, u_prev: float) -> np.ndarray:
        """Of holding the command and slewing fully down or up (each projected onto the
        hard limits), the plan of least predicted stroke violation."""
        plans = self.qp.brake_plans(u_prev)
        rs = problem.structure.rows.stroke
        return min(plans, key=lambda x: problem.violation(x, rows=rs))

    def _plan(self, problem: QPProblem, du: np.ndarray, why: str, path: str, failed: Solution,
              slack: float = 0.0) -> Solution:
        x = np.asarray(du, dtype=float)
        return Solution(du=x.copy(), status=SolveStatus.FALLBACK, iterations=failed.iterations,
                        solve_time=failed.solve_time, slack=slack, objective=problem.objective(x),
                        backend=path, x=x, cause=why, path=path, problem=problem)


def _call(backend: QPBackend, problem: QPProblem, warm: WarmStart | None) -> Solution:
    """``backend.solve``; an exception (a backend's own bug) becomes an ``ERROR`` solution."""
    try:
        return backend.solve(problem, warm)
    except Exception as exc:  # noqa: BLE001 - the controller's step must never raise for solver trouble
        return Solution(du=np.full(problem.structure.n_du, math.nan), status=SolveStatus.ERROR,
                        backend=getattr(backend, "name", "?"), cause=f"{type(exc).__name__}: {exc}", problem=problem)


def _with(sol: Solution, **changes: object) -> Solution:
    """``sol`` with some fields changed."""
    return replace(sol, **changes)  # type: ignore[arg-type]
