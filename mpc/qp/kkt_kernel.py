r"""The KKT residuals of a primal-dual pair in one compiled pass.

:meth:`QPProblem.residuals <mpc.qp.problem.QPProblem.residuals>` and
:meth:`~mpc.qp.problem.QPProblem.is_optimal` both come from :func:`kkt_residuals`, so the
definitions live in one place. Why compiled: written with numpy the check is about fifteen
array operations on short vectors, each paying the interpreter's and numpy's dispatch, and
inside a closed loop (the plant's simulation and the rest of the step run in between) that
overhead grows several times; one compiled pass over ``P``, ``A`` and the vectors does not.

The signature is explicit (read-only, any layout, float64), so every caller, whatever the
flags of its arrays, uses the one compiled version (compiled, or loaded from numba's cache, at
import).
"""

from __future__ import annotations

import numpy as np
from numba import float64, njit, types

__all__ = ["COMPLEMENTARITY_GAP", "kkt_residuals", "kkt_worst"]

COMPLEMENTARITY_GAP = 1e-7
"""A row counts as at its bound within this fraction of ``max(1, ‖Ax‖∞)`` (complementarity)."""

_VEC = types.Array(float64, 1, "A", readonly=True)
_MAT = types.Array(float64, 2, "A", readonly=True)


@njit(types.UniTuple(float64, 4)(_MAT, _MAT, _VEC, _VEC, _VEC, _VEC, _VEC), cache=True)
def kkt_residuals(P, A, q, l, u, x, y):  # pragma: no cover - compiled
    """``(primal, dual, complementarity, ‖Ax‖∞)`` of ``(x, y)`` for ``min ½xᵀPx + qᵀx``
    s.t. ``l ≤ Ax ≤ u`` (OSQP's sign convention for ``y``); the definitions are those of
    :class:`~mpc.qp.problem.KKTResiduals`. A NaN anywhere makes the residual it
    enters infinite.

    Parameters
    ----------
    P : numpy.ndarray, shape (n, n)
        The whole (symmetric) Hessian.
    A : numpy.ndarray, shape (k, n)
        The constraint rows.
    q, l, u : numpy.ndarray
        The linear term and the bounds (``±inf`` for absent sides).
    x, y : numpy.ndarray
        Primal point (n) and dual point (k).
    """
    n = x.size
    k = A.shape[0]
    qmax, pxmax, rmax = 0.0, 0.0, 0.0
    bad = False
    for i in range(n):
        px = 0.0
        for j in range(n):
            px += P[i, j] * x[j]
        r = px + q[i]
        for a in range(k):
            r += A[a, i] * y[a]
        if r != r or px != px:
            bad = True
        qmax = max(qmax, abs(q[i]))
        pxmax = max(pxmax, abs(px))
        rmax = max(rmax, abs(r))
    dual = np.inf if bad else rmax / max(1.0, qmax, pxmax)
    if k == 0:
        return 0.0, dual, 0.0, 0.0
    Ax = np.empty(k)
    primal, axmax, ymax = 0.0, 0.0, 0.0
    for a in range(k):
        ax = 0.0
        for i in range(n):
            ax += A[a, i] * x[i]
        Ax[a] = ax
        below, above = l[a] - ax, ax - u[a]
        if ax != ax:
            primal = np.inf
        elif below > primal:
            primal = below
        if above > primal:
            primal = above
        axmax = max(axmax, abs(ax))
        ymax = max(ymax, abs(y[a]))
    gap = COMPLEMENTARITY_GAP * max(1.0, axmax)
    worst = 0.0
    for a in range(k):
        ya = y[a]
        if ya != ya:
            worst = np.inf
        elif ya > 0.0 and u[a] - Ax[a] > gap:
            worst = max(worst, ya)
        elif ya < 0.0 and Ax[a] - l[a] > gap:
            worst = max(worst, -ya)
    comp = worst if worst == np.inf else worst / max(1.0, ymax)
    return primal, dual, comp, axmax



@njit(float64(_MAT, _MAT, _VEC, _VEC, _VEC, _VEC, _VEC), cache=True)
def kkt_worst(P, A, q, l, u, x, y):  # pragma: no cover - compiled
    """The largest residual of :func:`kkt_residuals`, the primal one relative to
    ``max(1, ‖Ax‖∞)``: the number :meth:`QPProblem.is_optimal
    <mpc.qp.problem.QPProblem.is_optimal>` compares with its tolerance.

    Parameters
    ----------
    P, A, q, l, u, x, y : numpy.ndarray
        As for :func:`kkt_residuals`.
    """
    primal, dual, comp, ax = kkt_residuals(P, A, q, l, u, x, y)
    return max(primal / max(1.0, ax), dual, comp)
