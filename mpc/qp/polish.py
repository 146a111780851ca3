r"""Active-set polish of an approximate QP solution, robust to a degenerate active set.

An iterative solver (OSQP's ADMM) finds the right active set long before its iterate is
accurate. Given an approximate primal-dual pair, :class:`ActiveSetPolish` guesses the active
set by OSQP's own rule (row i at its lower bound if ``A_i x − l_i < −y_i``, at its upper one
if ``u_i − A_i x < y_i``) and solves the equality-constrained QP on it through its dual
system

.. math::

    (A_a P^{-1} A_a^T)\,ν = −(b_a + A_a P^{-1} q),\qquad x = −P^{-1}(q + A_a^T ν),

by a Cholesky factorisation with a relative regularisation of 1e-12 and two steps of
iterative refinement, so that linearly dependent active rows (a slew-limited run of moves
that ends exactly at a voltage limit: more active rows than variables, where OSQP's own
polish fails at every tolerance) still give the unique ``x``. Multipliers of a wrong sign
on dependent rows are refitted by non-negative least squares on the stationarity
condition. Up to :data:`ROUNDS` primal-dual active-set corrections follow (rows the point
violates are added, rows with a wrong-sign multiplier dropped). A point is returned only if
:meth:`QPProblem.is_optimal` accepts it: the polish can make a solution exact, never wrong.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dpotrf, dpotrs
from scipy.optimize import nnls

from .formulation import QPProblem, QPStructure

__all__ = ["ActiveSetPolish", "KKT_TOL", "ROUNDS"]

KKT_TOL = 1e-7
"""Relative KKT tolerance a polished point must meet (:meth:`QPProblem.is_optimal`)."""

ROUNDS = 8
"""Active-set correction rounds per polish."""


def _identical_row_pairs(A: np.ndarray) -> np.ndarray:
    """Pairs of identical rows (the first voltage row and the first slew row are both Δu(t))."""
    _, group = np.unique(A, axis=0, return_inverse=True)
    group = np.asarray(group).ravel()
    pairs = [(int(r[0]), int(j)) for g in np.unique(group)
             if (r := np.flatnonzero(group == g)).size > 1 for j in r[1:]]
    return np.array(pairs, dtype=int).reshape(-1, 2)


class ActiveSetPolish:
    """The polish (module docstring) for one :class:`QPStructure`.

    Parameters
    ----------
    structure : QPStructure
        The fixed matrices, with ``A P⁻¹`` and ``A P⁻¹ Aᵀ`` (``AP_inv``, ``S``).
    """

    def __init__(self, structure: QPStructure) -> None:
        self.structure = structure
        A = structure.A_dense
        self._AP = structure.AP_inv
        self._S = structure.S
        self._dup = _identical_row_pairs(A) if A.shape[0] else np.zeros((0, 2), dtype=int)

    def polish(self, problem: QPProblem, x: np.ndarray, y: np.ndarray,
               from_multipliers: bool = False) -> tuple[np.ndarray, np.ndarray] | None:
        """The exact solution from an approximate pair ``(x, y)``, or None if none verifies.

        Parameters
        ----------
        problem : QPProblem
            A QP of :attr:`structure`.
        x, y : numpy.ndarray
            Approximate primal and dual points (OSQP's sign convention).
        from_multipliers : bool, optional
            Guess the active set from the multipliers alone (rows with ``y ≠ 0``, at the
            side of its sign), for a pair that is the previous step's solution shifted,
            whose primal point need not be near this step's bounds. Default False: OSQP's
            rule on an ADMM iterate.
        """
        st = problem.structure
        if not st.n_rows:
            return None
        A, l, u = st.A_dense, problem.l, problem.u
        if from_multipliers:
            upper_all = y > 0.0
            active = y != 0.0
        else:
            Ax = A @ x
            upper_all = (u - Ax) < y
            active = ((Ax - l) < -y) | upper_all
        Pq = st.P_inv @ problem.q
        APq = self._AP @ problem.q
        for _ in range(ROUNDS):
            self._one_of_identical_rows(active, upper_all, l, u)
            act = np.flatnonzero(active)
            if not act.size:
                return None
            got = self._solve_on(problem, act, upper_all[act], Pq, APq)
            if got is None:
                return None
            xk, nu, violated_u, violated_l, wrong = got
            if not (violated_u.any() or violated_l.any()):
                yk = np.zeros(st.n_rows)
                yk[act] = nu
                if problem.is_optimal(xk, yk, KKT_TOL):
                    return xk, yk
                if not wrong.any():
                    return None
            active[act[wrong]] = False
            active |= violated_u | violated_l
            upper_all = np.where(violated_u, True, np.where(violated_l, False, upper_all))
        return None

    def _solve_on(self, problem: QPProblem, act: np.ndarray, upper: np.ndarray, Pq: np.ndarray,
                  APq: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """Equality-constrained QP on the rows ``act``: ``(x, ν, rows violated above,
        rows violated below, wrong-sign multipliers)``, or None if the system is singular."""
        st = problem.structure
        A, l, u = st.A_dense, problem.l, problem.u
        b = np.where(upper, u[act], l[act])
        Aa, AP = A[act], self._AP[act]
        S = self._S[np.ix_(act, act)]
        S.flat[:: act.size + 1] += 1e-12 * float(S.diagonal().max())
        c, info = dpotrf(S, lower=1)    # LAPACK directly: scipy's wrappers cost ~15 µs a call
        if info != 0:
            return None
        nu = dpotrs(c, -(b + APq[act]), lower=1)[0]
        for _ in range(2):   # iterative refinement of A_a x = b_a
            xk = -(Pq + nu @ AP)
            nu -= dpotrs(c, b - Aa @ xk, lower=1)[0]
        xk = -(Pq + nu @ AP)   # stationary with nu by construction
        Axk = A @ xk
        tol = 1e-9 * max(1.0, float(np.abs(Axk).max()))
        viol_u, viol_l = Axk - u > tol, l - Axk > tol
        sgn = np.where(upper, 1.0, -1.0)
        wrong = sgn * nu < 0.0
        if wrong.any() and not (viol_u.any() or viol_l.any()):   # dependent rows: refit signs
            mu, _ = nnls((Aa * sgn[:, None]).T, -(st.P_dense @ xk + problem.q))
            nu = sgn * mu
            wrong = np.zeros_like(wrong) if problem.is_optimal(xk, self._full(st, act, nu), KKT_TOL) else wrong
        return xk, nu, viol_u, viol_l, wrong

    @staticmethod
    def _full(st: QPStructure, act: np.ndarray, nu: np.ndarray) -> np.ndarray:
        y = np.zeros(st.n_rows)
        y[act] = nu
        return y

    def _one_of_identical_rows(self, active: np.ndarray, upper: np.ndarray, l: np.ndarray, u: np.ndarray) -> None:
        """Of two identical rows both in the guess, keep the one whose active bound binds
        (the smaller upper bound, the larger lower bound); in place."""
        for i, j in self._dup:
            if active[i] and active[j]:
                if upper[i] and upper[j]:
                    active[j if u[i] <= u[j] else i] = False
                elif not upper[i] and not upper[j]:
                    active[j if l[i] >= l[j] else i] = False
