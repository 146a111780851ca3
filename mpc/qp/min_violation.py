r"""Phase 1 of the lexicographic softening of the stroke limits: the plan of least predicted
violation within the hard voltage and slew limits.

When no plan within the voltage and slew limits keeps the prediction inside the stroke
limits (a start outside them, a reference that drives the piston into them faster than it
can brake, hard limits that contradict each other), the controller solves

.. math::

    \min_{Δu,\,s^{lo},\,s^{up}} \sum_k (s^{lo}_k + s^{up}_k)\quad\text{s.t.}\quad
    y_{min} + δ_k - s^{lo}_k \le \hat y_k \le y_{max} - δ_k + s^{up}_k,\;
    s \ge 0,\; \text{voltage and slew rows of the QP},

a linear programme in m + (up to) 2p variables, and then phase 2: the tracking QP with each
stroke row widened by its own ``s_k`` (:meth:`~mpc.qp.dense_dmc.DenseQP.relaxed`). Lexicographic (violation
first, tracking second) is exact by construction: when the hard problem is feasible the
minimum violation is 0, no row is widened and the answer is the hard solution, whatever the
horizon, weights or reference, with no penalty weight that could be too small. One slack
per row (not one for all) makes the plan return inside the limits as early as it can,
instead of spreading the largest violation over the horizon.

The LP is solved by HiGHS' dual simplex (an exact vertex, deterministic: no time limit, one
thread, a fixed seed) through highspy, with the model of a :class:`QPStructure` built once
(:class:`MinimumViolationLP`) and only the row and column bounds changed per step; the
simplex starts from the previous step's optimal basis, which after a small change of the
bounds is a few pivots from the new optimum. The slew rows (``Δu`` itself) are column
bounds, not rows. :func:`scipy.optimize.linprog` (used before) runs the same HiGHS, but its
per-call input checks, option handling and a fresh model cost far more than the simplex on
LPs of this size. highspy's public ``Highs`` constructor calls a HiGHS method (it enables
its callbacks) before any option can switch the output off, so HiGHS writes its banner to
the C-level stdout then (upstream: ERGO-Code/HiGHS#1932, #2749); library code prints
nothing, so the constructor runs with file descriptor 1 sent to ``os.devnull``
(:func:`~mpc.qp._c_stdout.c_stdout_silenced`), once per QP structure, and ``output_flag`` is
off before the model is passed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from highspy import Highs, HighsLp, HighsModelStatus, MatrixFormat, kHighsInf

from ._c_stdout import c_stdout_silenced
from .problem import QPProblem, QPStructure

__all__ = ["FEASIBILITY_TOL", "MinimumViolation", "MinimumViolationLP", "minimum_violation"]

FEASIBILITY_TOL = 1e-6
"""Total predicted violation (mm) below which the hard problem counts as feasible (HiGHS'
primal feasibility tolerance is 1e-7)."""

HIGHS_OPTIONS = {"output_flag": False, "presolve": "off", "solver": "simplex", "simplex_strategy": 1,
                 "threads": 1, "random_seed": 0}
"""HiGHS options of phase 1: silent, dual simplex without presolve (which would discard the
previous basis), one thread, fixed seed."""


@dataclass(frozen=True)
class MinimumViolation:
    """Result of phase 1.

    Attributes
    ----------
    x : numpy.ndarray, shape (m,)
        A plan of least total predicted violation within the voltage and slew limits.
    s_lower, s_upper : numpy.ndarray, shape (k,)
        Its violation of each lower / upper stroke row, mm (zeros for an absent side),
        computed from ``x`` itself (``max(l − Gx, 0)``, ``max(Gx − u, 0)``).
    """

    x: np.ndarray
    s_lower: np.ndarray
    s_upper: np.ndarray

    @property
    def total(self) -> float:
        """``Σ s``, mm."""
        return float(self.s_lower.sum() + self.s_upper.sum())

    @property
    def peak(self) -> float:
        """Largest single violation, mm."""
        return float(max(self.s_lower.max(initial=0.0), self.s_upper.max(initial=0.0)))

    @property
    def feasible(self) -> bool:
        """Whether the hard problem is feasible (total violation ≤ :data:`FEASIBILITY_TOL`)."""
        return self.total <= FEASIBILITY_TOL


class MinimumViolationLP:
    """Phase 1 (module docstring) for the QPs of one :class:`QPStructure`, the HiGHS model
    built once.

    Columns: the m moves (bounded by the slew rows, which are ``Δu`` itself), then one
    slack per stroke row and finite side. Rows: the voltage rows, then one ranged row per
    stroke row, ``l_k ≤ (G Δu)_k + s^{lo}_k − s^{up}_k ≤ u_k`` (at the optimum at most one
    of the two slacks is positive, so their sum is the row's violation: the LP of the
    module docstring with half its rows). A side of the stroke block is finite on all its
    rows or on none (one ``y_min`` / ``y_max``), fixed by the limits alone.

    Parameters
    ----------
    structure : QPStructure
        The fixed matrices.

    Attributes
    ----------
    structure : QPStructure
        What the model was built for.
    solves : int
        LPs solved since construction.
    """

    def __init__(self, structure: QPStructure) -> None:
        self.structure, self.solves = structure, 0
        rows = structure.rows
        m, rs, vr = structure.n_du, rows.stroke, rows.voltage
        p, nv = rs.stop - rs.start, vr.stop - vr.start
        nlo = p if (p and bool(structure.finite_l[rs].all())) else 0
        nup = p if (p and bool(structure.finite_u[rs].all())) else 0
        M = np.zeros((nv + p, m + nlo + nup))
        M[:nv, :m] = structure.A_dense[vr]
        M[nv:, :m] = structure.A_dense[rs]
        M[nv:, m : m + nlo] = np.eye(p)[:, :nlo]
        M[nv:, m + nlo :] = -np.eye(p)[:, :nup]
        self._m, self._nv = m, nv
        self._rows_idx = np.arange(nv + p, dtype=np.int32)
        self._cols_idx = np.arange(m, dtype=np.int32)
        self._row_lo, self._row_up = np.full(nv + p, -kHighsInf), np.full(nv + p, kHighsInf)
        with c_stdout_silenced():
            self._h = Highs()
        for key, value in HIGHS_OPTIONS.items():   # output_flag first: nothing is ever printed
            self._h.setOptionValue(key, value)
        self._h.passModel(_lp(M, m, self._row_lo, self._row_up))

    def solve(self, problem: QPProblem) -> MinimumViolation | None:
        """Phase 1 for one QP of :attr:`structure`; None if HiGHS finds no optimum (the
        voltage and slew rows alone are infeasible, which a controller whose last command
        lies within its limits never meets).

        Parameters
        ----------
        problem : QPProblem
            The hard QP of this step; its stroke rows are softened, the others kept.
        """
        st = problem.structure
        l, u = problem.l, problem.u
        rows = st.rows
        rs, nv = rows.stroke, self._nv
        lo, up = self._row_lo, self._row_up
        lo[:nv], up[:nv] = l[rows.voltage], u[rows.voltage]
        lo[nv:], up[nv:] = l[rs], u[rs]
        h = self._h
        h.changeRowsBounds(lo.size, self._rows_idx, lo, up)
        if rows.slew.stop > rows.slew.start:
            h.changeColsBounds(self._m, self._cols_idx, l[rows.slew], u[rows.slew])
        h.run()
        self.solves += 1
        if h.getModelStatus() != HighsModelStatus.kOptimal:
            h.clearSolver()   # the next solve starts from scratch
            return None
        x = np.array(h.getSolution().col_value[: self._m], dtype=float)
        Gx = st.A_dense[rs] @ x
        s_lo = np.maximum(l[rs] - Gx, 0.0)   # 0 where the side is absent (l = -inf)
        s_up = np.maximum(Gx - u[rs], 0.0)
        return MinimumViolation(x, s_lo, s_up)


def minimum_violation(problem: QPProblem) -> MinimumViolation | None:
    """Solve phase 1 (module docstring) for one QP, from scratch (:class:`MinimumViolationLP`
    keeps its model between steps); None if HiGHS finds no solution (the voltage and slew
    rows alone are infeasible).

    Parameters
    ----------
    problem : QPProblem
        The hard QP of this step; its stroke rows are softened, the others kept.
    """
    return MinimumViolationLP(problem.structure).solve(problem)


def _lp(M: np.ndarray, m: int, row_lo: np.ndarray, row_up: np.ndarray) -> HighsLp:
    """The HiGHS model of :class:`MinimumViolationLP`: matrix ``M`` (columns: m moves, then
    slacks of cost 1 and lower bound 0), rows within ``row_lo``/``row_up``."""
    n = M.shape[1]
    Mc = sp.csc_matrix(M)
    lp = HighsLp()
    lp.num_col_, lp.num_row_ = n, M.shape[0]
    lp.col_cost_ = np.r_[np.zeros(m), np.ones(n - m)]
    lp.col_lower_ = np.r_[np.full(m, -kHighsInf), np.zeros(n - m)]
    lp.col_upper_ = np.full(n, kHighsInf)
    lp.row_lower_, lp.row_upper_ = row_lo, row_up
    lp.a_matrix_.format_ = MatrixFormat.kColwise
    lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = Mc.indptr, Mc.indices, Mc.data
    return lp
