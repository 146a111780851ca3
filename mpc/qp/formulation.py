r"""The dense QP of constrained DMC: the paper's cost (eq 20) over the m future moves with
voltage, slew and stroke limits, in OSQP form.

Decision variable
-----------------
``x = [Δu(t), …, Δu(t+m−1), ε]``: the m moves of the control horizon and, when the stroke
limits are soft, **one scalar slack** ``ε ≥ 0`` (n = m + 1 variables; n = m without slack).

Cost
----
With the prediction ``ŷ = G·Δu + f`` (eqs 18-19) the cost of eq 20,
``J = ‖G·Δu + f − w‖² + λ‖Δu‖²``, is, up to the constant ``‖f − w‖²``,

.. math::

    J = \tfrac12 Δu^T H Δu + q^T Δu,\qquad H = 2(G^TG + λI),\qquad q = 2G^T(f − w).

Its unconstrained minimiser ``Δu = (G^TG + λI)^{-1}G^T(w − f)`` is eq 21. The slack adds
``ρ₁ ε + ρ₂ ε²`` (``ρ₁ = slack_l1``, the exact L1 penalty; ``ρ₂ = slack_l2``, a small
quadratic term that keeps the QP strictly convex), so

.. math::

    P = \begin{bmatrix} 2(G^TG + λI) & 0 \\ 0 & 2ρ_2 \end{bmatrix},\qquad
    q = \begin{bmatrix} 2G^T(f − w) \\ ρ_1 \end{bmatrix}.

Only the upper triangle of P is given to OSQP (CSC).

Constraints (OSQP form ``l ≤ A x ≤ u``), row blocks in this order
-----------------------------------------------------------------
1. **Voltage** (m rows, if a command limit is finite). With the lower-triangular matrix of
   ones ``C`` (``(C·Δu)_j = Δu(t) + … + Δu(t+j)``, the cumulative sum over the control
   horizon), ``u(t+j) = u(t−1) + (C·Δu)_j``:
   ``u_min − u(t−1) ≤ C·Δu ≤ u_max − u(t−1)``.
2. **Slew** (m rows, if a slew limit is finite): ``du_min ≤ Δu(t+j) ≤ du_max``, identity rows.
3. **Slack sign** (1 row, soft limits only): ``0 ≤ ε ≤ +∞``.
4. **Stroke** on the prediction over the prediction horizon (p rows per finite side). Soft:
   ``y_min − f ≤ G·Δu + ε`` (lower rows) and ``G·Δu − ε ≤ y_max − f`` (upper rows), i.e.
   ``y_min − ε ≤ ŷ(t+k) ≤ y_max + ε`` for k = 1..p. Hard (``soft_output=False``):
   ``y_min − f ≤ G·Δu ≤ y_max − f`` in one block.

Absent limits are ``±inf`` in ``l``/``u`` (OSQP takes them natively and clamps them to its
``OSQP_INFTY``); a block whose two sides are both infinite is not built at all. Backends that
take ``G x ≤ h`` get only the finite rows (:meth:`QPProblem.inequalities`), never huge finite
numbers. What changes between steps is only ``q`` (through ``f − w``) and ``l``/``u`` (through
``u(t−1)`` and ``f``); ``P`` and ``A`` are fixed (:class:`QPStructure`).

Why one scalar slack
--------------------
One slack for all 2p stroke rows keeps the QP at m + 1 variables (the solvers' cost grows
with n, and the rows stay as dense as ``G``), and it penalises the **largest** predicted
over-travel, which is what matters for an end stop. The price is the exactness condition:
an L1 penalty is exact when its weight exceeds the dual norm of the hard problem's
multipliers; for one slack shared by all rows that is their **sum**,

.. math::

    ρ_1 > \sum_k (μ^{low}_k + μ^{up}_k),

(one slack per row would only need ρ₁ > max μ). Then, whenever the hard problem is
feasible, the soft QP has ε = 0 and the hard solution (the ε² term vanishes at ε = 0, so
it does not move the solution). The default ρ₁ = 1e4 is large compared with the multipliers
of the bench in mm and V (each multiplier is a gradient of the cost, of order 2·|ŷ − w| per
row); :func:`stroke_multiplier_sum` computes the sum for a given solution so it can be checked.

Warm start
----------
The previous solution shifted by one step (:meth:`DenseQP.shift`): the moves
``[Δu(t+1), …, Δu(t+m−1), 0]``, the slack kept, and every row block of the dual shifted the
same way (the last row of a block repeated). The shifted moves are consistent with the new
voltage rows: their cumulative sums are the old ones minus the applied move.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from itertools import accumulate

import numpy as np
import scipy.sparse as sp

from ..constraints import Constraints
from .._validation import check_real
from ..errors import MPCTypeError, MPCValueError

__all__ = [
    "DenseQP",
    "QPProblem",
    "QPStructure",
    "RowBlocks",
    "WarmStart",
    "stroke_multiplier_sum",
]


@dataclass(frozen=True)
class RowBlocks:
    """Slices of the row blocks of ``A`` (an empty slice for an absent block)."""

    voltage: slice
    slew: slice
    slack: slice
    stroke_lower: slice
    stroke_upper: slice
    stroke_hard: slice

    def all(self) -> tuple[slice, ...]:
        """All blocks in row order."""
        return (self.voltage, self.slew, self.slack, self.stroke_lower, self.stroke_upper, self.stroke_hard)


@dataclass(frozen=True)
class QPStructure:
    """The part of the QP that does not change between steps.

    Attributes
    ----------
    P : scipy.sparse.csc_matrix
        Upper triangle of the Hessian (n, n), CSC, as OSQP wants it.
    A : scipy.sparse.csc_matrix
        Constraint matrix (n_rows, n), CSC.
    P_dense, A_dense : numpy.ndarray
        The full symmetric Hessian and the constraint matrix as dense arrays (read-only).
    finite_l, finite_u : numpy.ndarray of bool
        Which sides of the rows are finite. This follows from the limits alone (the
        per-step terms ``f`` and ``u(t−1)`` are finite), so it is fixed with the structure.
    G_ineq : numpy.ndarray
        ``[A[finite_u]; −A[finite_l]]``, the matrix of :meth:`QPProblem.inequalities`.
    n_du : int
        Number of moves m.
    n_slack : int
        0 or 1.
    rows : RowBlocks
        Where each row block lies.
    """

    P: sp.csc_matrix
    A: sp.csc_matrix
    P_dense: np.ndarray
    A_dense: np.ndarray
    n_du: int
    n_slack: int
    rows: RowBlocks
    finite_l: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    finite_u: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    G_ineq: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]

    @property
    def n(self) -> int:
        """Number of variables."""
        return self.n_du + self.n_slack

    @property
    def n_rows(self) -> int:
        """Number of constraint rows."""
        return int(self.A.shape[0])


@dataclass(frozen=True)
class QPProblem:
    """One QP ``min ½xᵀPx + qᵀx  s.t.  l ≤ Ax ≤ u`` (P and A from :attr:`structure`).

    Attributes
    ----------
    structure : QPStructure
        Fixed matrices.
    q, l, u : numpy.ndarray
        The vectors of this step; ``l``/``u`` may hold ``±inf`` for absent sides.
    """

    structure: QPStructure
    q: np.ndarray
    l: np.ndarray
    u: np.ndarray

    @property
    def P(self) -> sp.csc_matrix:
        """Upper triangle of the Hessian (CSC)."""
        return self.structure.P

    @property
    def A(self) -> sp.csc_matrix:
        """Constraint matrix (CSC)."""
        return self.structure.A

    def inequalities(self) -> tuple[np.ndarray, np.ndarray]:
        """The constraints as ``G x ≤ h`` with only the finite rows.

        Returns
        -------
        G : numpy.ndarray, shape (k, n)
        h : numpy.ndarray, shape (k,)
            Rows ``A_i x ≤ u_i`` for finite ``u_i`` followed by ``−A_i x ≤ −l_i`` for finite
            ``l_i``; infinite sides are left out (never replaced by large numbers). The
            selection fixed with the structure is used when it holds for this step's
            vectors (checked), else the rows are selected from this step's ``l``/``u``.
        """
        st = self.structure
        if st.G_ineq is not None:
            h = np.concatenate([self.u[st.finite_u], -self.l[st.finite_l]])
            if np.isfinite(h).all():   # the fixed selection holds for this step's vectors
                return st.G_ineq, h
        A = st.A_dense
        up = np.isfinite(self.u)
        lo = np.isfinite(self.l)
        G = np.concatenate([A[up], -A[lo]], axis=0)
        h = np.concatenate([self.u[up], -self.l[lo]])
        return G, h

    def objective(self, x: np.ndarray) -> float:
        """``½xᵀPx + qᵀx`` (the constant ``‖f − w‖²`` of eq 20 left out).

        Parameters
        ----------
        x : numpy.ndarray, shape (n,)
            Point in the QP's variables ``[Δu(t), …, Δu(t+m−1)]`` [V per sample], followed
            by the slack ``ε`` [mm] when the stroke limits are soft (n = m + 1).
        """
        return float(0.5 * x @ self.structure.P_dense @ x + self.q @ x)

    def violation(self, x: np.ndarray) -> float:
        """Largest violation of ``l ≤ Ax ≤ u`` by ``x`` (0 when feasible).

        Parameters
        ----------
        x : numpy.ndarray, shape (n,)
            Point in the QP's variables (moves, then the slack if any), as for
            :meth:`objective`.

        Returns
        -------
        float
            ``max(l − Ax, Ax − u, 0)`` over the rows, in each row's units (V for the
            voltage and slew rows, mm for the stroke rows); ``inf`` when ``Ax`` has a NaN.
        """
        if not self.l.size:
            return 0.0
        Ax = self.structure.A_dense @ x
        v = max((self.l - Ax).max(), (Ax - self.u).max(), 0.0)
        return float(v) if v == v else math.inf


@dataclass(frozen=True)
class WarmStart:
    """A primal (and optionally dual) starting point, in the variables and rows of a QP.

    Attributes
    ----------
    x : numpy.ndarray, shape (n,)
        Primal start in the QP's variables: the m moves [V per sample] and the slack (if
        any); :meth:`DenseQP.shift` makes it from the previous solution.
    y : numpy.ndarray or None, shape (k,), optional
        Dual start, one multiplier per row of ``A`` in the row order of the module
        docstring; ``None`` (default) for a primal-only start.
    """

    x: np.ndarray
    y: np.ndarray | None = None


def _as_matrix(name: str, value: object) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.ndim != 2 or a.size == 0:
        raise MPCValueError(f"{name} must be a non-empty 2-D array, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise MPCValueError(f"{name} must be finite")
    return a


class DenseQP:
    """Builds the QP of constrained DMC for fixed ``G``, ``λ`` and limits (module docstring).

    Parameters
    ----------
    G : array_like, shape (p, m)
        Dynamic matrix of eq 18.
    lam : float
        Move weight λ of eq 20, ``>= 0``.
    constraints : Constraints
        Voltage, slew and stroke limits and the softening of the stroke limits.

    Notes
    -----
    :meth:`problem` builds the vectors of one step in a few numpy operations; everything
    else is computed once here.
    """

    def __init__(self, G: np.ndarray, lam: float, constraints: Constraints) -> None:
        G = _as_matrix("G", G)
        lam = check_real("lam", lam)
        if lam < 0.0:
            raise MPCValueError(f"lam must be >= 0, got {lam}")
        if not isinstance(constraints, Constraints):
            raise MPCTypeError(f"constraints must be a Constraints, got {type(constraints).__name__}")
        p, m = G.shape
        c = constraints
        self.G, self.lam, self.constraints, self.p, self.m = G, lam, c, p, m
        soft = c.soft_output and c.has_y_limits
        ns = 1 if soft else 0
        n = m + ns
        H = 2.0 * (G.T @ G + lam * np.eye(m))
        if lam == 0.0 and np.linalg.matrix_rank(H) < m:
            raise MPCValueError("lam = 0 with a rank-deficient G gives a QP that is not strictly convex; use lam > 0")
        P = np.zeros((n, n))
        P[:m, :m] = H
        if ns:
            P[m, m] = 2.0 * c.slack_l2
        blocks: list[np.ndarray] = []
        l_parts: list[np.ndarray] = []
        u_parts: list[np.ndarray] = []
        start = 0

        def add(rows: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> slice:
            nonlocal start
            blocks.append(rows)
            l_parts.append(lo)
            u_parts.append(hi)
            s = slice(start, start + rows.shape[0])
            start += rows.shape[0]
            return s

        empty = slice(0, 0)
        v_sl = s_sl = e_sl = lo_sl = up_sl = hd_sl = empty
        pad = np.zeros((p, ns))
        if c.has_u_limits:
            rows = np.hstack([np.tril(np.ones((m, m))), np.zeros((m, ns))])
            v_sl = add(rows, np.full(m, c.u_min), np.full(m, c.u_max))   # shifted by u_prev per step
        if c.has_du_limits:
            rows = np.hstack([np.eye(m), np.zeros((m, ns))])
            s_sl = add(rows, np.full(m, c.du_min), np.full(m, c.du_max))
        if soft:
            rows = np.zeros((1, n))
            rows[0, m] = 1.0
            e_sl = add(rows, np.zeros(1), np.full(1, math.inf))
            if math.isfinite(c.y_min):
                lo_sl = add(np.hstack([G, pad + 1.0]), np.full(p, c.y_min), np.full(p, math.inf))
            if math.isfinite(c.y_max):
                up_sl = add(np.hstack([G, pad - 1.0]), np.full(p, -math.inf), np.full(p, c.y_max))
        elif c.has_y_limits:
            hd_sl = add(G.copy(), np.full(p, c.y_min), np.full(p, c.y_max))
        A = np.concatenate(blocks, axis=0) if blocks else np.zeros((0, n))
        self._l0 = np.concatenate(l_parts) if l_parts else np.zeros(0)
        self._u0 = np.concatenate(u_parts) if u_parts else np.zeros(0)
        # rows whose bounds move with f (stroke) and with u_prev (voltage)
        self._f_rows = [s for s in (lo_sl, up_sl, hd_sl) if s.stop > s.start]
        P.setflags(write=False)
        A.setflags(write=False)
        fin_l, fin_u = np.isfinite(self._l0), np.isfinite(self._u0)
        G_ineq = np.concatenate([A[fin_u], -A[fin_l]], axis=0)
        for a in (fin_l, fin_u, G_ineq):
            a.setflags(write=False)
        self.structure = QPStructure(
            P=sp.csc_matrix(np.triu(P)),
            A=sp.csc_matrix(A),
            P_dense=P,
            A_dense=A,
            n_du=m,
            n_slack=ns,
            rows=RowBlocks(v_sl, s_sl, e_sl, lo_sl, up_sl, hd_sl),
            finite_l=fin_l,
            finite_u=fin_u,
            G_ineq=G_ineq,
        )
        self._Gt2 = 2.0 * G.T
        self._q = np.zeros(n)
        if ns:
            self._q[m] = c.slack_l1
        # per-step shift of the bounds: l = l0 - d, u = u0 - d with d = B_f f + b_u u(t-1)
        nr = A.shape[0]
        self._Bf = np.zeros((nr, p))
        for sl in self._f_rows:
            self._Bf[sl] = np.eye(p)
        self._bu = np.zeros(nr)
        self._bu[v_sl] = 1.0
        self._has_f_rows = bool(self._f_rows)
        self._Gt2e = np.zeros((n, p))
        self._Gt2e[:m] = self._Gt2
        self._Bfu = np.hstack([self._Bf, self._bu[:, None]])
        self._fu = np.zeros(p + 1)
        # warm-start shift as one gather per vector (module docstring)
        self._shift_x = np.r_[np.arange(1, m), m - 1, np.arange(m, n)] if m > 1 else np.arange(n)
        iy = np.arange(nr)
        for sl in RowBlocks(v_sl, s_sl, e_sl, lo_sl, up_sl, hd_sl).all():
            if sl.stop - sl.start > 1:
                iy[sl.start : sl.stop - 1] = np.arange(sl.start + 1, sl.stop)
        self._shift_y = iy

    def problem(self, f: np.ndarray, w: np.ndarray, u_prev: float) -> QPProblem:
        """The QP of one step.

        Parameters
        ----------
        f : numpy.ndarray, shape (p,)
            Free response (eq 15 or its increment form).
        w : numpy.ndarray, shape (p,)
            Setpoints over the prediction horizon.
        u_prev : float
            Command applied at the previous sample, V.

        Returns
        -------
        QPProblem
        """
        q = self._Gt2e @ (f - w)            # 2Gᵀ(f − w), with a zero row for the slack
        if self.structure.n_slack:
            q[self.m] = self._q[self.m]
        fu = self._fu                        # [f; u(t−1)], the shift d = [B_f b_u] fu
        fu[: self.p] = f
        fu[self.p] = u_prev
        d = self._Bfu @ fu
        return QPProblem(self.structure, q, self._l0 - d, self._u0 - d)

    def shift(self, x: np.ndarray, y: np.ndarray | None = None) -> WarmStart:
        """The solution of the previous step shifted by one sample (module docstring).

        Parameters
        ----------
        x : numpy.ndarray, shape (n,)
            Previous primal solution.
        y : numpy.ndarray or None, shape (n_rows,)
            Previous dual solution in OSQP's sign convention.
        """
        xs = np.asarray(x, dtype=float)[self._shift_x]
        xs[self.m - 1] = 0.0
        ys = None if y is None else np.asarray(y, dtype=float)[self._shift_y]
        return WarmStart(xs, ys)

    def hard_violation(self, du: np.ndarray, u_prev: float) -> float:
        """Largest violation of the hard limits (command and slew) by a plan ``du`` (V).

        Parameters
        ----------
        du : numpy.ndarray, shape (m,)
            Planned moves ``Δu(t), …, Δu(t+m−1)`` [V per sample] (no slack).
        u_prev : float
            Command applied at the previous sample ``u(t−1)`` [V], from which the plan's
            commands ``u(t+j) = u(t−1) + Δu(t) + … + Δu(t+j)`` are accumulated.

        Returns
        -------
        float
            Largest excess [V] over the voltage range ``[u_min, u_max]`` and the slew range
            ``[du_min, du_max]``, 0 when the plan is admissible, ``inf`` for a plan with a
            NaN or infinite move. The stroke limits are not checked (they are soft).
        """
        c = self.constraints
        d = np.asarray(du, dtype=float).tolist()   # m is small: Python floats beat numpy calls
        if not math.isfinite(sum(d)):
            return math.inf                          # NaN or inf in du
        u = list(accumulate(d, initial=float(u_prev)))
        del u[0]
        return max(c.du_min - min(d), max(d) - c.du_max, c.u_min - min(u), max(u) - c.u_max, 0.0)


def stroke_multiplier_sum(problem: QPProblem, y: np.ndarray) -> float:
    """Sum of the absolute multipliers of the stroke rows of a dual solution ``y``.

    The L1 slack penalty with one scalar slack is exact when ``slack_l1`` exceeds this sum
    for the hard-constrained problem (module docstring).

    Parameters
    ----------
    problem : QPProblem
        The QP the dual belongs to; its structure locates the stroke rows (lower, upper
        and hard blocks; absent blocks contribute nothing).
    y : numpy.ndarray, shape (k,)
        Dual solution, one multiplier per row of ``problem.A`` (e.g. ``Solution.y``).

    Returns
    -------
    float
        ``Σ_k (|μ^low_k| + |μ^up_k|)``, to compare with ``ρ₁ = slack_l1``.
    """
    r = problem.structure.rows
    y = np.asarray(y, dtype=float)
    return float(sum(np.sum(np.abs(y[s])) for s in (r.stroke_lower, r.stroke_upper, r.stroke_hard)))
