"""Pieces every backend module shares: the :class:`~mpc.qp.solution.Solution` of a solved,
a failed and a row-free QP (no logic of a particular solver)."""

from __future__ import annotations

import math
import time

import numpy as np

from ..formulation import QPProblem
from ..solution import SOLVED, Solution


def failed(problem: QPProblem, status: str, name: str, t0: float, iterations: int = -1) -> Solution:
    """A failed solve: NaN moves and the status that says why."""
    return Solution(du=np.full(problem.structure.n_du, math.nan), status=status, iterations=iterations,
                    solve_time=time.perf_counter() - t0, backend=name)


def solved(problem: QPProblem, x: np.ndarray, name: str, t0: float, iterations: int,
           objective: float | None = None, y: np.ndarray | None = None) -> Solution:
    """A solved QP from the solver's primal point ``x`` (and dual ``y`` in OSQP's sign
    convention, if known); ``"nan_solution"`` if ``x`` has the wrong shape or is not finite.
    ``objective`` is the solver's ``½xᵀPx + qᵀx`` at ``x`` (computed here if None)."""
    dt = time.perf_counter() - t0
    st = problem.structure
    if x.shape != (st.n,) or not math.isfinite(float(x.sum())):
        return Solution(du=np.full(st.n_du, math.nan), status="nan_solution", iterations=iterations,
                        solve_time=dt, backend=name)
    obj = problem.objective(x) if objective is None else float(objective)
    return Solution(du=x[: st.n_du].copy(), status=SOLVED, iterations=iterations, solve_time=dt,
                    slack=float(x[st.n_du]) if st.n_slack else 0.0, objective=obj, backend=name, x=x, y=y)


def without_rows(problem: QPProblem, name: str, t0: float) -> Solution:
    """A QP without any finite row: the linear system ``P x = −q`` (eq 21), by numpy."""
    x = np.linalg.solve(problem.structure.P_dense, -problem.q)
    return solved(problem, x, name, t0, 0)
