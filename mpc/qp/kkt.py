"""Exact solution of the QP on a given active set: the equality-constrained KKT system.

Used to cross-check the backends: take the active set of a reference solution, solve

.. math::

    \\begin{bmatrix} P & A_a^T \\\\ A_a & 0 \\end{bmatrix}
    \\begin{bmatrix} x \\\\ ν \\end{bmatrix} = \\begin{bmatrix} -q \\\\ b_a \\end{bmatrix}

with numpy (``A_a`` the active rows, ``b_a`` their active bounds), and check optimality:
``x`` feasible and stationary with ``ν ≥ 0`` on rows active at their upper bound and
``ν ≤ 0`` at their lower bound (OSQP's sign convention for the dual ``y``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import nnls

from .problem import QPProblem

__all__ = ["ActiveSet", "KKTSolution", "active_set", "solve_kkt"]


@dataclass(frozen=True)
class ActiveSet:
    """Rows of ``A`` held at a bound: ``rows[i]`` at ``bounds[i]``, ``upper[i]`` tells which side."""

    rows: np.ndarray
    bounds: np.ndarray
    upper: np.ndarray


@dataclass(frozen=True)
class KKTSolution:
    """``x`` and the multipliers ``nu`` of the active rows; ``y`` the full dual (zeros off the
    active set); ``optimal`` whether ``x`` is feasible and stationary with multipliers of
    the right signs; ``dual_sign_error`` the relative stationarity residual with such
    multipliers."""

    x: np.ndarray
    nu: np.ndarray
    y: np.ndarray
    optimal: bool
    violation: float
    dual_sign_error: float


def active_set(problem: QPProblem, x: np.ndarray, tol: float = 1e-6) -> ActiveSet:
    """Rows of ``problem`` active at ``x`` within ``tol`` (absolute, in the row's units).

    Parameters
    ----------
    problem : QPProblem
        The QP whose rows ``l ≤ Ax ≤ u`` are tested; infinite sides are never active.
    x : numpy.ndarray, shape (n,)
        Point in the QP's variables (e.g. a backend's ``Solution.x``).
    tol : float, default 1e-6
        Largest ``|A_i x − b_i|`` at which row ``i`` counts as held at bound ``b_i``,
        ``>= 0`` (V for voltage and slew rows, mm for stroke rows). A row within ``tol``
        of both sides (an equality) is reported at its upper side.

    Returns
    -------
    ActiveSet
        Active rows in increasing order with their bounds and sides.
    """
    Ax = problem.structure.A_dense @ np.asarray(x, dtype=float)
    at_u = np.isfinite(problem.u) & (np.abs(Ax - problem.u) <= tol)
    at_l = np.isfinite(problem.l) & (np.abs(Ax - problem.l) <= tol) & ~at_u
    rows = np.concatenate([np.flatnonzero(at_u), np.flatnonzero(at_l)])
    bounds = np.concatenate([problem.u[at_u], problem.l[at_l]])
    upper = np.concatenate([np.ones(at_u.sum(), bool), np.zeros(at_l.sum(), bool)])
    order = np.argsort(rows, kind="stable")
    return ActiveSet(rows[order], bounds[order], upper[order])


def solve_kkt(problem: QPProblem, active: ActiveSet) -> KKTSolution:
    """Solve the KKT system of ``problem`` with the rows of ``active`` as equalities.

    ``x`` comes from the KKT system (least squares if the active rows are linearly
    dependent; ``x`` is unique because ``P`` is positive definite). The multipliers are then
    fitted with the right signs by non-negative least squares on the stationarity condition
    ``P x + q + A_aᵀ ν = 0`` (unique when the active rows are independent, one valid choice
    otherwise), and ``optimal`` says whether that condition holds (relative residual ≤ 1e-8)
    with ``x`` feasible (violation ≤ 1e-6 of the largest ``|A x|``, at least 1e-6).

    Parameters
    ----------
    problem : QPProblem
        The QP; ``P`` must be positive definite (it is for ``λ > 0`` or a full-rank ``G``).
    active : ActiveSet
        Rows of ``problem.A`` treated as equalities at their given bounds (e.g. from
        :func:`active_set` at a reference solution); may be empty (the unconstrained
        minimiser, eq 21 for the moves).

    Returns
    -------
    KKTSolution
    """
    st = problem.structure
    P, A = st.P_dense, st.A_dense
    Aa = A[active.rows]
    k, n = Aa.shape
    K = np.zeros((n + k, n + k))
    K[:n, :n] = P
    K[:n, n:] = Aa.T
    K[n:, :n] = Aa
    rhs = np.concatenate([-problem.q, active.bounds])
    x = np.linalg.lstsq(K, rhs, rcond=None)[0][:n]
    g = P @ x + problem.q
    nu = np.zeros(k)
    if k:
        sgn = np.where(active.upper, 1.0, -1.0)
        mu, _ = nnls((Aa * sgn[:, None]).T, -g)
        nu = sgn * mu
    res = g + Aa.T @ nu
    scale = max(1.0, float(np.abs(problem.q).max()), float(np.abs(P @ x).max()))
    y = np.zeros(A.shape[0])
    y[active.rows] = nu
    viol = problem.violation(x)
    stat = float(np.abs(res).max()) / scale
    row_scale = max(1.0, float(np.abs(A @ x).max())) if A.shape[0] else 1.0
    return KKTSolution(x, nu, y, optimal=bool(viol <= 1e-6 * row_scale and stat <= 1e-8),
                       violation=viol, dual_sign_error=stat)
