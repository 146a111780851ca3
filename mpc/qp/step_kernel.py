r"""One step's QP vectors and eq 21's plan in one compiled pass, for one axis and for blocks.

:meth:`DenseQP.problem <mpc.qp.dense_dmc.DenseQP.problem>` (one axis) and
:meth:`BlockQP.problem <mpc.qp.block_dmc.BlockQP.problem>` (``ny`` outputs, ``nu`` inputs,
vectors stacked output by output and input by input) need, every sample,

.. math::

    q = 2G^T W_0 (f - w), \qquad d = B\,[f;\,u(t-1)], \qquad l = l_0 - d,\quad u = u_0 - d,

(``W_0`` the output weights, 1 for one axis; the kernel takes the product ``2GᵀW_0``, so a
block caller passes this step's weight matrix the same way; ``u(t−1)`` the ``nu`` previous
commands) with the live stroke rows moved in by the speed margins, and the chain's first link needs
eq 21's plan ``x = −P⁻¹q`` and whether it breaks a row (then, and only then, the QP must be
solved: :meth:`~mpc.qp.dense_dmc.DenseQP.unconstrained_solution`). Written with numpy
that is about fifteen small array operations; inside the closed loop each costs several
microseconds (the plant's simulation runs in between), which made these two calls most
of a step on which no limit is active, the common step. One compiled pass computes the
same numbers (and the plan's objective ``½xᵀPx + qᵀx = ½qᵀx``, exact at ``x = −P⁻¹q``).

The signature is explicit (read-only, any layout, float64 / int64): one compiled version
for every caller, loaded from numba's cache at import.
"""

from __future__ import annotations

import numpy as np
from numba import boolean, float64, int64, njit, types

__all__ = ["step_vectors"]

_VEC = types.Array(float64, 1, "A", readonly=True)
_MAT = types.Array(float64, 2, "A", readonly=True)
_IDX = types.Array(int64, 1, "A", readonly=True)
_OUT = types.Array(float64, 1, "C")


@njit(types.Tuple((_OUT, _OUT, _OUT, _OUT, float64, boolean))(
    _MAT, _MAT, _VEC, _VEC, _MAT, _MAT, _VEC, _VEC, _VEC, _VEC, _VEC, _IDX), cache=True)
def step_vectors(Gt2, B, l0, u0, P_inv, A, f, w, u_prev, up, lo, live):  # pragma: no cover - compiled
    """``(q, l, u, x, objective, feasible)`` of one step (module docstring).

    Parameters
    ----------
    Gt2 : numpy.ndarray, shape (n, nf)
        ``2GᵀW₀`` (``2Gᵀ`` for one axis; n moves, nf predictions).
    B : numpy.ndarray, shape (k, nf + nu)
        Shift of the bounds by ``[f; u(t−1)]``.
    l0, u0 : numpy.ndarray, shape (k,)
        Fixed parts of the bounds (``±inf`` for absent sides).
    P_inv, A : numpy.ndarray
        ``P⁻¹`` (n × n) and the rows (k × n).
    f, w : numpy.ndarray, shape (nf,)
        Free response and setpoints, mm.
    u_prev : numpy.ndarray, shape (nu,)
        Commands applied at the previous sample, V.
    up, lo : numpy.ndarray, shape (len(live),) or (0,)
        Speed margins of the live stroke rows for the upper / lower side (empty: none); a
        side whose limit is absent gets an empty array.
    live : numpy.ndarray of int, shape (len(live),)
        The rows of ``A`` that ``up``/``lo`` apply to.

    Returns
    -------
    q, l, u, x : numpy.ndarray
    objective : float
        ``½xᵀPx + qᵀx`` of ``x`` (``½qᵀx``).
    feasible : bool
        Whether ``l ≤ Ax ≤ u`` holds on every row (False when a NaN appears).
    """
    m, p = Gt2.shape
    k = A.shape[0]
    nu = u_prev.size
    # every sum in the order of its index, as independent accumulators (the inner loop over
    # the outputs of the sum, not along it), so the sums do not wait on each other
    q = np.zeros(m)
    for j in range(p):
        e = f[j] - w[j]
        for i in range(m):
            q[i] += Gt2[i, j] * e
    d = np.zeros(k)
    for j in range(nu):
        uj = u_prev[j]
        for r in range(k):
            d[r] += B[r, p + j] * uj
    for j in range(p):
        fj = f[j]
        for r in range(k):
            d[r] += B[r, j] * fj
    l = np.empty(k)
    u = np.empty(k)
    for r in range(k):
        l[r] = l0[r] - d[r]
        u[r] = u0[r] - d[r]
    for a in range(up.size):
        u[live[a]] -= up[a]
    for a in range(lo.size):
        l[live[a]] += lo[a]
    x = np.zeros(m)
    for j in range(m):
        qj = q[j]
        for i in range(m):
            x[i] -= P_inv[i, j] * qj
    obj = 0.0
    for i in range(m):
        obj += 0.5 * q[i] * x[i]
    ax = np.zeros(k)
    for i in range(m):
        xi = x[i]
        for r in range(k):
            ax[r] += A[r, i] * xi
    feasible = True
    for r in range(k):
        if not (l[r] - ax[r] <= 0.0 and ax[r] - u[r] <= 0.0):   # a NaN fails both
            feasible = False
            break
    return q, l, u, x, obj, feasible
