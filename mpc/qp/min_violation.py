r"""Phase 1 of the lexicographic softening of the stroke limits: the plan of least predicted
violation within the hard voltage and slew limits.

When no plan within the voltage and slew limits keeps the prediction inside the stroke
limits (a start outside them, a reference that drives the piston into them faster than it
can brake, hard limits that contradict each other), the controller solves

.. math::

    \min_{Δu,\,s^{lo},\,s^{up}} \sum_k (s^{lo}_k + s^{up}_k)\quad\text{s.t.}\quad
    y_{min} + δ_k - s^{lo}_k \le \hat y_k \le y_{max} - δ_k + s^{up}_k,\;
    s \ge 0,\; \text{voltage and slew rows of the QP},

a linear programme in m + (up to) 2p variables, here by HiGHS through
:func:`scipy.optimize.linprog` (simplex: an exact vertex, deterministic), and then phase 2:
the tracking QP with each stroke row widened by its own ``s_k`` (:meth:`QPProblem.relaxed`).
Lexicographic (violation first, tracking second) is exact by construction: when the hard
problem is feasible the minimum violation is 0, no row is widened and the answer is the
hard solution, whatever the horizon, weights or reference, with no penalty weight that
could be too small. One slack per row (not one for all) makes the plan return inside the
limits as early as it can, instead of spreading the largest violation over the horizon.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog

from .formulation import QPProblem

__all__ = ["FEASIBILITY_TOL", "MinimumViolation", "minimum_violation"]

FEASIBILITY_TOL = 1e-6
"""Total predicted violation (mm) below which the hard problem counts as feasible (HiGHS'
primal feasibility tolerance is 1e-7)."""


@dataclass(frozen=True)
class MinimumViolation:
    """Result of phase 1.

    Attributes
    ----------
    x : numpy.ndarray, shape (m,)
        A plan of least total predicted violation within the voltage and slew limits.
    s_lower, s_upper : numpy.ndarray, shape (k,)
        Its violation of each lower / upper stroke row, mm (zeros for an absent side).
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


def minimum_violation(problem: QPProblem) -> MinimumViolation | None:
    """Solve phase 1 (module docstring) for one QP; None if HiGHS finds no solution (the
    voltage and slew rows alone are infeasible, which a controller whose last command lies
    within its limits never meets).

    Parameters
    ----------
    problem : QPProblem
        The hard QP of this step; its stroke rows are softened, the others kept.
    """
    st = problem.structure
    A, l, u = st.A_dense, problem.l, problem.u
    rs, m = st.rows.stroke, st.n_du
    p = rs.stop - rs.start
    hard = np.ones(st.n_rows, dtype=bool)
    hard[rs] = False
    # a side of the stroke block is finite on all its rows or on none (the same y_min/y_max)
    has_lo = p > 0 and bool(np.isfinite(l[rs]).all())
    has_up = p > 0 and bool(np.isfinite(u[rs]).all())
    nlo, nup = (p if has_lo else 0), (p if has_up else 0)
    rows, rhs = [], []
    for sel, bound, sign in ((hard & np.isfinite(u), u, 1.0), (hard & np.isfinite(l), l, -1.0)):
        if sel.any():
            rows.append(np.hstack([sign * A[sel], np.zeros((int(sel.sum()), nlo + nup))]))
            rhs.append(sign * bound[sel])
    G = A[rs]
    if has_lo:   # -(G x) - s_lo <= -l
        rows.append(np.hstack([-G, -np.eye(p), np.zeros((p, nup))]))
        rhs.append(-l[rs])
    if has_up:   # G x - s_up <= u
        rows.append(np.hstack([G, np.zeros((p, nlo)), -np.eye(p)]))
        rhs.append(u[rs])
    c = np.r_[np.zeros(m), np.ones(nlo + nup)]
    bounds = [(None, None)] * m + [(0.0, None)] * (nlo + nup)
    res = linprog(c, A_ub=np.vstack(rows) if rows else None, b_ub=np.concatenate(rhs) if rhs else None,
                  bounds=bounds, method="highs")
    if res.status != 0 or res.x is None:
        return None
    z = np.asarray(res.x, dtype=float)
    zeros = np.zeros(p)
    s_lo = np.maximum(z[m : m + nlo], 0.0) if has_lo else zeros
    s_up = np.maximum(z[m + nlo :], 0.0) if has_up else zeros
    return MinimumViolation(z[:m].copy(), s_lo, s_up)
