r"""Exact finish of the constrained-DMC QP: a hot-started dual active-set method.

The QP of :mod:`mpc.qp.formulation`,

.. math::

    \min_x \tfrac12 x^T P x + q^T x \quad\text{s.t.}\quad l \le A x \le u,
    \qquad P = 2(G^TG + λI) \succ 0,

(eq 20 with the voltage, slew and stroke rows) is solved by the dual active-set method of
Goldfarb and Idnani (Math. Programming 27, 1983). Each finite side of a row is a constraint
``nᵀx ≥ b`` (upper side: ``n = −A_r, b = −u_r``; lower side: ``n = A_r, b = l_r``). The
method keeps a working set W of linearly independent constraints, the minimiser of the QP
with W as equalities, and multipliers ``≥ 0`` on W (a dual-feasible point). It adds the
most violated constraint (its violation over ``sqrt(n_pᵀ P⁻¹ n_p)``) by a step that keeps
the multipliers non-negative, dropping a constraint whose multiplier reaches 0 on the way
(a *partial step*). The objective grows strictly at every full step, so no working set
repeats: the method ends after finitely many steps at the exact solution, or proves the QP
infeasible (a violated constraint that depends linearly on W, with no multiplier of W able
to give way: no step can satisfy it).

``P`` and ``A`` are fixed per :class:`~mpc.qp.formulation.QPStructure`, so ``A P⁻¹`` and
``S = A P⁻¹ Aᵀ`` are computed once (:class:`DualActiveSet`); a step costs one Cholesky
factorisation of the signed ``S_WW`` (at most m × m) and a few products with the cached
matrices.

**Hot start.** The working set starts from a guessed active set (the rows an ADMM iterate
sees as active with a multiplier of the right sign, or the previous step's shifted
multipliers): rows linearly dependent on earlier ones are left out, and constraints whose
equality-constrained multiplier has the wrong sign are dropped (all at once, repeated) until
the point is dual feasible, the method's starting condition. Any guess is valid: a wrong or
stale one only costs steps.

**Bounded work.** The steps (each equality solve of the hot start and each full or partial
step) are capped (``max_steps``, default :data:`STEPS_PER_ROW` per row, at least
:data:`MIN_STEPS`); the final point is refined on its working set and returned as
``SOLVED`` only if :meth:`QPProblem.is_optimal` accepts it at :data:`~mpc.qp.polish.KKT_TOL`.
The method is deterministic (no clock).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np
from numba import njit

from ..errors import MPCValueError
from .formulation import QPProblem, QPStructure
from .kkt_kernel import kkt_worst
from .polish import KKT_TOL

__all__ = ["DualActiveSet", "DualResult", "DualStatus", "MIN_STEPS", "STEPS_PER_ROW", "load_kernel"]

STEPS_PER_ROW = 2
"""Default cap on the active-set steps per row of ``A`` (module docstring)."""

MIN_STEPS = 20
"""Smallest default step cap."""

_DEPENDENT = 1e-10
"""A pivot below this fraction of its diagonal marks a row as linearly dependent."""

_SOLVED, _INFEASIBLE, _LIMIT, _FAILED = 0, 1, 2, 3


class DualStatus(str, Enum):
    """How a :meth:`DualActiveSet.solve` ended.

    ``SOLVED``: the exact solution, verified. ``INFEASIBLE``: the QP has no solution (a
    violated constraint no step can satisfy). ``STEP_LIMIT``: the step cap was reached.
    ``FAILED``: rounding broke the method (a dependent working set, or a final point the
    KKT check rejects).
    """

    SOLVED = "solved"
    INFEASIBLE = "infeasible"
    STEP_LIMIT = "step_limit"
    FAILED = "failed"


_CODES = (DualStatus.SOLVED, DualStatus.INFEASIBLE, DualStatus.STEP_LIMIT, DualStatus.FAILED)


@dataclass(frozen=True)
class DualResult:
    """Outcome of :meth:`DualActiveSet.solve`.

    Attributes
    ----------
    status : DualStatus
        How it ended.
    x, y : numpy.ndarray or None
        The solution and its multipliers in OSQP's sign convention (``y > 0`` at an upper
        bound), only when ``status`` is ``SOLVED``.
    steps : int
        Active-set steps taken (hot-start equality solves included), ``<= max_steps``.
    objective : float
        ``½xᵀPx + qᵀx`` at ``x`` (NaN unless ``SOLVED``).
    """

    status: DualStatus
    x: np.ndarray | None
    y: np.ndarray | None
    steps: int
    objective: float = math.nan

    @property
    def ok(self) -> bool:
        """Whether the status is ``SOLVED``."""
        return self.status is DualStatus.SOLVED


class DualActiveSet:
    """The method of the module docstring for one :class:`QPStructure`.

    Parameters
    ----------
    structure : QPStructure
        The fixed matrices, with ``A P⁻¹`` and ``A P⁻¹ Aᵀ`` (``AP_inv``, ``S``).
    """

    def __init__(self, structure: QPStructure) -> None:
        self.structure = structure
        # writable C copies: the structure's arrays are read-only, and numba types a read-only
        # array differently, so the kernel loaded by load_kernel() would not serve them and
        # the first control step would compile (measured: 20-36 ms on the first QP step)
        self._A, self._AP, self._S, self._P, self._P_inv = (
            np.array(a, dtype=float, order="C")
            for a in (structure.A_dense, structure.AP_inv, structure.S, structure.P_dense, structure.P_inv))
        self._AT = np.ascontiguousarray(self._A.T)
        self._work = _Buffers(*self._A.shape)

    def default_steps(self) -> int:
        """The default step cap: :data:`STEPS_PER_ROW` per row, at least :data:`MIN_STEPS`."""
        return max(MIN_STEPS, STEPS_PER_ROW * self.structure.n_rows)

    def solve(self, problem: QPProblem, active: np.ndarray | None = None, upper: np.ndarray | None = None,
              max_steps: int | None = None) -> DualResult:
        """Solve ``problem`` exactly, hot-started from a guessed active set.

        Parameters
        ----------
        problem : QPProblem
            A QP of :attr:`structure`.
        active : numpy.ndarray of bool or None, shape (n_rows,), optional
            Rows guessed active (None: none, a cold start from eq 21's plan).
        upper : numpy.ndarray of bool or None, shape (n_rows,), optional
            For each guessed row, whether at its upper side (else its lower one); ignored
            where ``active`` is False. None: the upper side for every row.
        max_steps : int or None, optional
            Cap on the steps (default :meth:`default_steps`), ``>= 1``.

        Returns
        -------
        DualResult
        """
        st = problem.structure
        nr = st.n_rows
        cap = self.default_steps() if max_steps is None else int(max_steps)
        act = np.zeros(nr, dtype=np.bool_) if active is None else np.asarray(active, dtype=np.bool_)
        up = np.ones(nr, dtype=np.bool_) if upper is None else np.asarray(upper, dtype=np.bool_)
        b = self._work
        q = np.ascontiguousarray(problem.q, dtype=float)
        l = np.ascontiguousarray(problem.l, dtype=float)
        u = np.ascontiguousarray(problem.u, dtype=float)
        if q.shape != (st.n,) or l.shape != (nr,) or u.shape != (nr,) or act.shape != (nr,) or up.shape != (nr,):
            raise MPCValueError(f"q must have shape ({st.n},), l, u, active and upper ({nr},)")
        code, steps, x, y, obj = _solve_verified(self._S, self._AP, self._A, self._AT, self._P, self._P_inv,
                                                 q, l, u, act, up, cap, KKT_TOL,
                                                 b.rows, b.sides, b.mult, b.L, b.x, b.scratch)
        if code != _SOLVED:
            return DualResult(_CODES[code], None, None, int(steps))
        return DualResult(DualStatus.SOLVED, x, y, int(steps), float(obj))


def load_kernel() -> None:
    """Compile (or load from numba's cache) the compiled kernel now, on a 1 × 1 QP, so that
    the first control step does not pay for it (a backend calls this at construction)."""
    one = np.ones((1, 1))
    b = _Buffers(1, 1)
    _solve_verified(one, one, one, one, one, one, np.zeros(1), np.full(1, -1.0), np.ones(1),
                    np.zeros(1, dtype=np.bool_), np.ones(1, dtype=np.bool_), 4, KKT_TOL,
                    b.rows, b.sides, b.mult, b.L, b.x, b.scratch)


class _Buffers:
    """Work arrays of the kernel, allocated once per structure."""

    def __init__(self, nr: int, m: int) -> None:
        k = max(nr, 1)
        self.rows = np.zeros(k, dtype=np.int64)
        self.sides = np.zeros(k)
        self.mult = np.zeros(k)
        self.L = np.zeros((m + 1, m + 1))
        self.x = np.zeros(m)
        self.scratch = np.zeros((5, max(nr, m) + 1))


# ---------------------------------------------------------------------------- compiled kernel
@njit(cache=True)
def _factor(S, rows, sides, nw, L):  # pragma: no cover - compiled
    """Cholesky of the signed S_WW into L (lower); -1 or the first dependent index."""
    for a in range(nw):
        for c in range(a + 1):
            L[a, c] = sides[a] * sides[c] * S[rows[a], rows[c]]
    for j in range(nw):
        d = L[j, j]
        diag = d
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > _DEPENDENT * diag:
            return j
        d = np.sqrt(d)
        L[j, j] = d
        for i in range(j + 1, nw):
            s = L[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / d
    return -1


@njit(cache=True)
def _forward(L, n, b):  # pragma: no cover - compiled
    """Solve L z = b in place (first n entries)."""
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * b[k]
        b[i] = s / L[i, i]


@njit(cache=True)
def _backward(L, n, b):  # pragma: no cover - compiled
    """Solve Lᵀ z = b in place (first n entries)."""
    for i in range(n - 1, -1, -1):
        s = b[i]
        for k in range(i + 1, n):
            s -= L[k, i] * b[k]
        b[i] = s / L[i, i]


@njit(cache=True)
def _chol_solve(L, n, b):  # pragma: no cover - compiled
    """Solve L Lᵀ z = b in place (first n entries)."""
    _forward(L, n, b)
    _backward(L, n, b)


@njit(cache=True)
def _drop(rows, sides, mult, nw, k):  # pragma: no cover - compiled
    for a in range(k, nw - 1):
        rows[a] = rows[a + 1]
        sides[a] = sides[a + 1]
        mult[a] = mult[a + 1]
    return nw - 1


@njit(cache=True)
def _row_dot(A, r, x):  # pragma: no cover - compiled
    s = 0.0
    for i in range(x.size):
        s += A[r, i] * x[i]
    return s


@njit(cache=True)
def _equality_point(A, AP, Pq, APq, l, u, rows, sides, mult, nw, L, x, nu, res):  # pragma: no cover
    """x and the multipliers (GI's sign, >= 0 when dual feasible) of the equality-
    constrained QP on W (factorised), with two steps of iterative refinement."""
    m = x.size
    for a in range(nw):
        bnd = u[rows[a]] if sides[a] > 0 else l[rows[a]]
        nu[a] = -(bnd + APq[rows[a]]) * sides[a]
    _chol_solve(L, nw, nu)
    for it in range(3):
        for i in range(m):
            x[i] = -Pq[i]
        for a in range(nw):
            c = nu[a] * sides[a]
            for i in range(m):
                x[i] -= c * AP[rows[a], i]
        if it == 2:
            break
        for a in range(nw):
            bnd = u[rows[a]] if sides[a] > 0 else l[rows[a]]
            res[a] = (bnd - _row_dot(A, rows[a], x)) * sides[a]
        _chol_solve(L, nw, res)
        for a in range(nw):
            nu[a] -= res[a]
    for a in range(nw):
        mult[a] = nu[a]


@njit(cache=True)
def _hot_start(S, A, AP, Pq, APq, l, u, active, upper, cap, rows, sides, mult, L, x, scratch):  # pragma: no cover
    """The guess as a dual-feasible working set: (nw, steps)."""
    nr, m = A.shape
    nw = 0
    for r in range(nr):
        if not active[r]:
            continue
        bnd = u[r] if upper[r] else l[r]
        if np.isfinite(bnd):
            rows[nw] = r
            sides[nw] = 1.0 if upper[r] else -1.0
            nw += 1
    steps = 0
    while True:
        nw = min(nw, m)   # more rows than moves: dependent anyway
        dep = _factor(S, rows, sides, nw, L)
        while dep >= 0:
            nw = _drop(rows, sides, mult, nw, dep)
            dep = _factor(S, rows, sides, nw, L)
        _equality_point(A, AP, Pq, APq, l, u, rows, sides, mult, nw, L, x, scratch[0], scratch[1])
        steps += 1
        dropped = False
        for a in range(nw - 1, -1, -1):
            if mult[a] < 0.0:
                nw = _drop(rows, sides, mult, nw, a)
                dropped = True
        if not dropped:
            return nw, steps
        if steps >= cap:   # out of steps: start from nothing (always dual feasible)
            for i in range(m):
                x[i] = -Pq[i]
            return 0, steps


@njit(cache=True)
def _most_violated(S, A, AT, l, u, rows, sides, nw, x, inw, ax_all):  # pragma: no cover - compiled
    """The most violated constraint not in W by scaled violation: (row or -1, side)."""
    nr = A.shape[0]
    for r in range(nr):
        inw[r] = 0.0
    for a in range(nw):
        inw[rows[a]] = sides[a]
    for r in range(nr):
        ax_all[r] = 0.0
    for i in range(x.size):   # A x by columns of Aᵀ: independent sums, which the compiler vectorises
        xi = x[i]
        for r in range(nr):
            ax_all[r] += AT[i, r] * xi
    amax = 0.0
    for r in range(nr):
        amax = max(amax, abs(ax_all[r]))
    tol = 1e-9 * max(1.0, amax)
    best, bp, bs = 0.0, -1, 0.0
    for r in range(nr):
        ax = ax_all[r]
        sc = np.sqrt(S[r, r])
        v = ax - u[r]
        if inw[r] <= 0.0 and v > tol and v / sc > best:
            best, bp, bs = v / sc, r, 1.0
        v = l[r] - ax
        if inw[r] >= 0.0 and v > tol and v / sc > best:
            best, bp, bs = v / sc, r, -1.0
    return bp, bs


@njit(cache=True)
def _gi_step(S, A, AP, l, u, rows, sides, mult, nw, L, x, p, sp, up, v, r, z):  # pragma: no cover
    """One step towards constraint (p, sp): (1 full | 0 partial | -1 none, nw, up). On a
    full step L is extended by the new row in O(nw²) (the forward solve ``L⁻¹v`` is that
    row, ``sqrt(ztn)`` its diagonal), so only a drop needs a new factorisation."""
    m = x.size
    for a in range(nw):
        v[a] = sides[a] * sp * S[rows[a], p]
    _forward(L, nw, v)          # v <- L⁻¹ v
    ztn = S[p, p]
    for a in range(nw):
        r[a] = v[a]
        ztn -= v[a] * v[a]
    _backward(L, nw, r)         # r <- S_WW⁻¹ (signed column of p)
    dependent = nw >= m or ztn <= _DEPENDENT * S[p, p]
    t1, k = np.inf, -1
    for a in range(nw):
        if r[a] > 0.0 and mult[a] / r[a] < t1:
            t1, k = mult[a] / r[a], a
    bnd = u[p] if sp > 0 else l[p]
    c = -sp * (_row_dot(A, p, x) - bnd)   # slack, < 0
    t2 = np.inf if dependent else -c / ztn
    t = min(t1, t2)
    if not np.isfinite(t):
        return -1, nw, up
    if not dependent:
        for i in range(m):
            z[i] = -sp * AP[p, i]
        for a in range(nw):
            cc = r[a] * sides[a]
            for i in range(m):
                z[i] += cc * AP[rows[a], i]
        for i in range(m):
            x[i] += t * z[i]
    for a in range(nw):
        mult[a] = max(mult[a] - t * r[a], 0.0)   # >= 0 but for rounding
    up += t
    if t2 <= t1:
        rows[nw] = p
        sides[nw] = sp
        mult[nw] = up
        for c in range(nw):
            L[nw, c] = v[c]
        L[nw, nw] = np.sqrt(ztn)
        return 1, nw + 1, up
    return 0, _drop(rows, sides, mult, nw, k), up


@njit(cache=True)
def _solve_verified(S, AP, A, AT, P, P_inv, q, l, u, active, upper, cap, tol,
                    rows, sides, mult, L, x, scratch):  # pragma: no cover - compiled
    """:func:`_solve_kernel` for ``q``, then, when it solved, the answer ``(x, y)`` checked
    against the KKT conditions at ``tol`` (:func:`~mpc.qp.kkt_kernel.kkt_worst`, the
    check of :meth:`QPProblem.is_optimal`) and its objective: ``(code, steps, x, y, obj)``,
    code ``_FAILED`` when the check rejects it. One call: the wrapper's numpy work was
    most of a solve's time inside the closed loop (measured on the solver benchmark)."""
    m = q.size
    nr = A.shape[0]
    Pq = np.zeros(m)
    APq = np.zeros(nr)
    for i in range(m):
        for j in range(m):
            Pq[i] += P_inv[i, j] * q[j]
    for r in range(nr):
        for j in range(m):
            APq[r] += AP[r, j] * q[j]
    code, steps, nw = _solve_kernel(S, AP, A, AT, Pq, APq, l, u, active, upper, cap, rows, sides, mult, L, x, scratch)
    xs = x.copy()
    y = np.zeros(nr)
    if code != _SOLVED:
        return code, steps, xs, y, np.nan
    for a in range(nw):
        y[rows[a]] = sides[a] * mult[a]
    if not kkt_worst(P, A, q, l, u, xs, y) <= tol:
        return _FAILED, steps, xs, y, np.nan
    obj = 0.0
    for i in range(m):
        px = 0.0
        for j in range(m):
            px += P[i, j] * xs[j]
        obj += xs[i] * (0.5 * px + q[i])
    return code, steps, xs, y, obj


@njit(cache=True)
def _solve_kernel(S, AP, A, AT, Pq, APq, l, u, active, upper, cap, rows, sides, mult, L, x, scratch):  # pragma: no cover
    """The whole method: (code, steps, nw); x, rows[:nw], sides, mult hold the answer."""
    nw, steps = _hot_start(S, A, AP, Pq, APq, l, u, active, upper, cap, rows, sides, mult, L, x, scratch)
    fresh = False   # whether L is the factor of the current working set (kept over full steps)
    while steps < cap:
        p, sp = _most_violated(S, A, AT, l, u, rows, sides, nw, x, scratch[3], scratch[4])
        if p < 0:
            # a fresh factor for the final point: rounding of the updates does not reach it
            if _factor(S, rows, sides, nw, L) >= 0:
                return _FAILED, steps, nw
            _equality_point(A, AP, Pq, APq, l, u, rows, sides, mult, nw, L, x, scratch[0], scratch[1])
            return _SOLVED, steps, nw
        up = 0.0
        while True:
            if not fresh and _factor(S, rows, sides, nw, L) >= 0:
                return _FAILED, steps, nw
            got, nw, up = _gi_step(S, A, AP, l, u, rows, sides, mult, nw, L, x, p, sp, up,
                                   scratch[0], scratch[1], scratch[2])
            fresh = got == 1    # a drop (partial step) needs a new factorisation
            steps += 1
            if got < 0:
                return _INFEASIBLE, steps, nw
            if got == 1 or steps >= cap:
                break
    return _LIMIT, steps, nw
