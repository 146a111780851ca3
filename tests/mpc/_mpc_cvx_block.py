"""Independent reference of multivariable constrained DMC, modelled directly in CVXPY from
the SISO step responses, f, w, the weights and the limits (not from the builder's matrices),
solved by Clarabel."""

from __future__ import annotations

import math

import cvxpy as cp
import numpy as np

from mpc import Constraints


def siso_dynamic_matrix(g: np.ndarray, p: int, m: int) -> np.ndarray:
    """G of eq 18 for one pair from its (extended) coefficients."""
    G = np.zeros((p, m))
    for i in range(p):
        for j in range(min(i + 1, m)):
            G[i, j] = g[i - j]
    return G


def predictions(sr, x, f, p, m):
    """ŷ_i = f_i + Σ_j G_ij x_j, one CVXPY expression per output."""
    g = sr.extended(p)
    out = []
    for i in range(sr.ny):
        y = f[i]
        for j in range(sr.nu):
            y = y + siso_dynamic_matrix(g[:, i, j], p, m) @ x[j]
        out.append(y)
    return out


def _axis(v, n):
    return np.broadcast_to(np.asarray(v, dtype=float), (n,))


def hard_cons(x, c: Constraints, u_prev, nu):
    cons = []
    us = [u_prev[j] + cp.cumsum(x[j]) for j in range(nu)]
    for j in range(nu):
        lo, hi = _axis(c.u_min, nu)[j], _axis(c.u_max, nu)[j]
        dlo, dhi = _axis(c.du_min, nu)[j], _axis(c.du_max, nu)[j]
        for bound, expr, upper in ((hi, us[j], True), (lo, us[j], False), (dhi, x[j], True), (dlo, x[j], False)):
            if math.isfinite(bound):
                cons.append(expr <= bound if upper else expr >= bound)
    if c.joint is not None:
        for r in range(c.joint.A.shape[0]):
            expr = sum(c.joint.A[r, j] * us[j] for j in range(nu))
            if math.isfinite(c.joint.upper[r]):
                cons.append(expr <= c.joint.upper[r])
            if math.isfinite(c.joint.lower[r]):
                cons.append(expr >= c.joint.lower[r])
    return cons


def block_plan(sr, p, m, lam, c: Constraints, f, w, u_prev, q=None, r=None, W=None):
    """The hard-constrained block plan (stacked input by input), or None if infeasible.

    f, w: (ny, p); W: optional (ny·p, ny·p) output weight matrix (output by output)."""
    ny, nu = sr.ny, sr.nu
    q = np.ones(ny) if q is None else np.asarray(q, float)
    r = np.ones(nu) if r is None else np.asarray(r, float)
    x = [cp.Variable(m) for _ in range(nu)]
    yh = predictions(sr, x, f, p, m)
    cons = hard_cons(x, c, u_prev, nu)
    for i in range(ny):
        lo, hi = _axis(c.y_min, ny)[i], _axis(c.y_max, ny)[i]
        if math.isfinite(hi):
            cons.append(yh[i] <= hi)
        if math.isfinite(lo):
            cons.append(yh[i] >= lo)
    if W is None:
        track = sum(q[i] * cp.sum_squares(yh[i] - w[i]) for i in range(ny))
    else:
        e = cp.hstack([yh[i] - w[i] for i in range(ny)])
        L = np.linalg.cholesky(W + 1e-12 * np.eye(W.shape[0]))
        track = cp.sum_squares(L.T @ e)
    obj = track + lam * sum(r[j] * cp.sum_squares(x[j]) for j in range(nu))
    prob = cp.Problem(cp.Minimize(obj), cons)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
    if prob.status not in ("optimal", "optimal_inaccurate"):
        return None
    return np.concatenate([np.asarray(v.value, dtype=float) for v in x])


def block_min_violation(sr, p, m, c: Constraints, f, u_prev) -> float:
    """Least total predicted stroke violation (mm) within the hard limits."""
    ny, nu = sr.ny, sr.nu
    x = [cp.Variable(m) for _ in range(nu)]
    yh = predictions(sr, x, f, p, m)
    terms = []
    for i in range(ny):
        lo, hi = _axis(c.y_min, ny)[i], _axis(c.y_max, ny)[i]
        if math.isfinite(hi):
            terms.append(cp.sum(cp.pos(yh[i] - hi)))
        if math.isfinite(lo):
            terms.append(cp.sum(cp.pos(lo - yh[i])))
    prob = cp.Problem(cp.Minimize(sum(terms)), hard_cons(x, c, u_prev, nu))
    prob.solve(solver=cp.CLARABEL)
    return float(prob.value)
