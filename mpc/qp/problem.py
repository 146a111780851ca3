r"""An application-free QP: ``min ½xᵀPx + qᵀx  s.t.  l ≤ Ax ≤ u``, its fixed structure, a
warm start and its KKT residuals.

Nothing here knows what the rows mean: a builder (for the constrained DMC,
:mod:`mpc.qp.dense_dmc`) names contiguous blocks of rows (:class:`RowBlocks`), and the
backends (:mod:`mpc.qp.backends`) translate a :class:`QPProblem` to a solver and its answer
back to a :class:`~mpc.qp.solution.Solution`, in the manner of qpsolvers' ``Problem``.

Absent sides are ``±inf`` in ``l``/``u``; :meth:`QPProblem.inequalities` gives only the
finite rows as ``G x ≤ h`` for solvers that take that form. The dual ``y`` follows OSQP's
sign convention (``y_i > 0`` at an upper bound, ``y_i < 0`` at a lower one).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np
import scipy.sparse as sp

from ..errors import MPCValueError
from .kkt_kernel import kkt_residuals, kkt_worst

__all__ = ["KKTResiduals", "QPProblem", "QPStructure", "RowBlocks", "WarmStart"]


class RowBlocks:
    """Named, contiguous blocks of a QP's rows in row order; an absent block is an empty
    slice. Immutable. The builder chooses the names (the constrained DMC's are ``voltage``,
    ``slew`` and ``stroke``: :mod:`mpc.qp.dense_dmc`); a block is read as an attribute.

    Parameters
    ----------
    **blocks : slice
        Name -> slice of rows, in row order.

    Examples
    --------
    >>> rows = RowBlocks(bounds=slice(0, 3), outputs=slice(3, 5))
    >>> rows.outputs, rows.names()
    (slice(3, 5, None), ('bounds', 'outputs'))
    """

    __slots__ = ("_blocks",)

    def __init__(self, **blocks: slice) -> None:
        for name, sl in blocks.items():
            if not isinstance(sl, slice):
                raise TypeError(f"row block {name!r} must be a slice, got {type(sl).__name__}")
        object.__setattr__(self, "_blocks", tuple(blocks.items()))

    def __getattr__(self, name: str) -> slice:
        for n, sl in object.__getattribute__(self, "_blocks"):
            if n == name:
                return sl
        raise AttributeError(f"no row block {name!r}")

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError("RowBlocks is immutable")

    def __eq__(self, other: object) -> bool:
        return isinstance(other, RowBlocks) and self._blocks == other._blocks

    def __hash__(self) -> int:
        return hash(tuple((n, (s.start, s.stop, s.step)) for n, s in self._blocks))

    def __repr__(self) -> str:
        return "RowBlocks(" + ", ".join(f"{n}={s!r}" for n, s in self._blocks) + ")"

    def __reduce__(self) -> tuple[Any, ...]:
        return (_row_blocks_from, (self._blocks,))

    def names(self) -> tuple[str, ...]:
        """The block names in row order."""
        return tuple(n for n, _ in self._blocks)

    def all(self) -> tuple[slice, ...]:
        """All blocks in row order."""
        return tuple(sl for _, sl in self._blocks)


def _row_blocks_from(blocks: tuple[tuple[str, slice], ...]) -> RowBlocks:
    return RowBlocks(**dict(blocks))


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
    n_du : int
        Number of variables n (for a DMC builder: the m moves).
    rows : RowBlocks
        Where each named block of rows lies (the builder names them).
    finite_l, finite_u : numpy.ndarray of bool
        Which sides of the rows are finite (fixed by the limits alone).
    G_ineq : numpy.ndarray
        ``[A[finite_u]; −A[finite_l]]``, the matrix of :meth:`QPProblem.inequalities`.
    P_inv : numpy.ndarray
        ``P⁻¹``: the unconstrained minimiser of a step is ``−P⁻¹ q``.
    """

    P: sp.csc_matrix
    A: sp.csc_matrix
    P_dense: np.ndarray
    A_dense: np.ndarray
    n_du: int
    rows: RowBlocks
    finite_l: np.ndarray = field(repr=False)
    finite_u: np.ndarray = field(repr=False)
    G_ineq: np.ndarray = field(repr=False)
    P_inv: np.ndarray = field(repr=False)

    @property
    def n(self) -> int:
        """Number of variables."""
        return self.n_du

    @property
    def n_rows(self) -> int:
        """Number of constraint rows."""
        return int(self.A.shape[0])


@dataclass(frozen=True)
class KKTResiduals:
    """Residuals of a primal-dual pair ``(x, y)`` of a QP (OSQP's sign convention for ``y``).

    Attributes
    ----------
    primal : float
        ``max(l − Ax, Ax − u, 0)``, absolute, in the rows' units.
    dual : float
        ``‖Px + q + Aᵀy‖∞`` relative to ``max(1, ‖q‖∞, ‖Px‖∞)``.
    complementarity : float
        The largest multiplier, relative to ``max(1, ‖y‖∞)``, that sits on a row away from
        its bound (``y_i > 0`` needs row i at its upper bound, ``y_i < 0`` at its lower
        one, within ``1e-7·max(1, ‖Ax‖∞)``).
    """

    primal: float
    dual: float
    complementarity: float

    def worst(self, scale: float = 1.0) -> float:
        """The largest of the three, the primal one divided by ``scale`` (a row scale).

        Parameters
        ----------
        scale : float, default 1.0
            Divides the primal residual (e.g. ``max(1, ‖Ax‖∞)``, making it relative).
        """
        return max(self.primal / scale, self.dual, self.complementarity)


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
            ``l_i``; infinite sides are left out (never replaced by large numbers).
        """
        st = self.structure
        return st.G_ineq, np.concatenate([self.u[st.finite_u], -self.l[st.finite_l]])

    def objective(self, x: np.ndarray) -> float:
        """``½xᵀPx + qᵀx``.

        Parameters
        ----------
        x : numpy.ndarray, shape (n,)
            A primal point.
        """
        return float(0.5 * x @ self.structure.P_dense @ x + self.q @ x)

    def violation(self, x: np.ndarray, rows: slice | None = None) -> float:
        """Largest violation of ``l ≤ Ax ≤ u`` by ``x`` (0 when feasible).

        Parameters
        ----------
        x : numpy.ndarray, shape (n,)
            A primal point.
        rows : slice or None, optional
            Only these rows (e.g. a block of ``structure.rows``); default all.

        Returns
        -------
        float
            ``max(l − Ax, Ax − u, 0)`` over the rows, in each row's units; ``inf`` when
            ``Ax`` has a NaN.
        """
        sl = slice(None) if rows is None else rows
        l, u = self.l[sl], self.u[sl]
        if not l.size:
            return 0.0
        Ax = self.structure.A_dense[sl] @ x
        v = max((l - Ax).max(), (Ax - u).max(), 0.0)
        return float(v) if v == v else math.inf

    def residuals(self, x: np.ndarray, y: np.ndarray) -> KKTResiduals:
        """Primal, dual and complementarity residuals of ``(x, y)`` (:class:`KKTResiduals`).

        Parameters
        ----------
        x : numpy.ndarray, shape (n,)
            Primal point.
        y : numpy.ndarray, shape (n_rows,)
            Dual point, OSQP's sign convention (``y > 0`` at an upper bound).
        """
        return KKTResiduals(*self._kkt(x, y)[:3])

    def is_optimal(self, x: np.ndarray, y: np.ndarray, tol: float = 1e-7) -> bool:
        """Whether ``(x, y)`` satisfies the KKT conditions within ``tol`` (relative; the
        primal residual relative to ``max(1, ‖Ax‖∞)``).

        Parameters
        ----------
        x : numpy.ndarray, shape (n,)
            Primal point.
        y : numpy.ndarray, shape (n_rows,)
            Dual point (OSQP's sign convention).
        tol : float, default 1e-7
            Tolerance.
        """
        return self._kkt(x, y, kkt_worst) <= tol

    def _kkt(self, x: np.ndarray, y: np.ndarray, kernel: Callable[..., Any] = kkt_residuals) -> Any:
        """``kernel`` (:func:`~mpc.qp.kkt_kernel.kkt_residuals` or
        :func:`~mpc.qp.kkt_kernel.kkt_worst`) of ``(x, y)`` for this QP, shapes checked."""
        st = self.structure
        x, y, q, l, u = (np.asarray(v, dtype=float) for v in (x, y, self.q, self.l, self.u))
        n, k = (st.n,), (st.n_rows,)
        if x.shape != n or y.shape != k or q.shape != n or l.shape != k or u.shape != k:
            raise MPCValueError(f"x and q must have shape {n}, y, l and u shape {k}; got x {x.shape}, "
                                f"y {y.shape}, q {q.shape}, l {l.shape}, u {u.shape}")
        return kernel(st.P_dense, st.A_dense, q, l, u, x, y)

    def widened(self, rows: slice, below: np.ndarray, above: np.ndarray) -> "QPProblem":
        """The same QP with the bounds of ``rows`` widened: ``l[rows] − below ≤ A x ≤
        u[rows] + above`` (same matrices, so a backend's set-up problem is reused).

        Parameters
        ----------
        rows : slice
            The rows to widen (e.g. a block of :attr:`QPStructure.rows`).
        below, above : numpy.ndarray
            How far each row's lower bound moves down and its upper bound up (``>= 0``,
            one per row of ``rows``).
        """
        l, u = self.l.copy(), self.u.copy()
        l[rows] -= below
        u[rows] += above
        return replace(self, l=l, u=u)


@dataclass(frozen=True)
class WarmStart:
    """A primal (and optionally dual) starting point, in the variables and rows of a QP.

    Attributes
    ----------
    x : numpy.ndarray, shape (n,)
        Primal start (a builder makes it, e.g. the previous solution shifted by one step:
        :meth:`mpc.qp.dense_dmc.DenseQP.shift`).
    y : numpy.ndarray or None, shape (k,), optional
        Dual start, one multiplier per row of ``A`` (OSQP's sign convention); ``None``
        (default) for a primal-only start.
    """

    x: np.ndarray
    y: np.ndarray | None = None

