"""Independent reference solutions of constrained DMC, modelled directly in CVXPY from G, f,
w, λ and the limits (not from the project's QP matrices), solved by Clarabel."""

from __future__ import annotations

import math

import cvxpy as cp
import numpy as np

from mpc import Constraints


def _rows(G: np.ndarray) -> np.ndarray:
    """Prediction steps a plan can change (rows of G that are not zero)."""
    return np.flatnonzero(np.any(G != 0.0, axis=1))


def _hard_limits(x: cp.Variable, c: Constraints, u_prev: float) -> list:
    u = u_prev + cp.cumsum(x)
    cons = []
    if math.isfinite(c.u_max):
        cons.append(u <= c.u_max)
    if math.isfinite(c.u_min):
        cons.append(u >= c.u_min)
    if math.isfinite(c.du_max):
        cons.append(x <= c.du_max)
    if math.isfinite(c.du_min):
        cons.append(x >= c.du_min)
    return cons


def _violation(yhat, c: Constraints):
    terms = []
    if math.isfinite(c.y_max):
        terms.append(cp.sum(cp.pos(yhat - c.y_max)))
    if math.isfinite(c.y_min):
        terms.append(cp.sum(cp.pos(c.y_min - yhat)))
    return sum(terms) if terms else cp.Constant(0.0)


def minimum_violation(G, c: Constraints, f, u_prev) -> float:
    """Least total predicted stroke violation (mm) within the voltage and slew limits."""
    m = G.shape[1]
    r = _rows(G)
    x = cp.Variable(m)
    prob = cp.Problem(cp.Minimize(_violation(G[r] @ x + f[r], c)), _hard_limits(x, c, u_prev))
    prob.solve(solver=cp.CLARABEL)
    return float(prob.value)


def hard_plan(G, lam, c: Constraints, f, w, u_prev) -> np.ndarray | None:
    """The hard-constrained plan of eq 20 with every limit, or None if infeasible."""
    m = G.shape[1]
    r = _rows(G)
    x = cp.Variable(m)
    cons = _hard_limits(x, c, u_prev)
    yhat = G[r] @ x + f[r]
    if math.isfinite(c.y_max):
        cons.append(yhat <= c.y_max)
    if math.isfinite(c.y_min):
        cons.append(yhat >= c.y_min)
    obj = cp.sum_squares(G @ x + f - w) + lam * cp.sum_squares(x)
    prob = cp.Problem(cp.Minimize(obj), cons)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
    if prob.status not in ("optimal", "optimal_inaccurate"):
        return None
    return np.asarray(x.value, dtype=float)


def plan_violation(G, c: Constraints, f, du) -> float:
    """Total predicted stroke violation (mm) of a plan."""
    r = _rows(G)
    y = G[r] @ du + f[r]
    return float(np.sum(np.maximum(y - c.y_max, 0.0)) + np.sum(np.maximum(c.y_min - y, 0.0)))


def stroke_active(G, c: Constraints, f, du, tol: float = 1e-4) -> bool:
    """Whether some stroke row is at its bound in a plan."""
    r = _rows(G)
    y = G[r] @ du + f[r]
    return bool(np.any(np.abs(y - c.y_max) <= tol) or np.any(np.abs(y - c.y_min) <= tol))
