r"""The dense QP of constrained DMC (the builder): the paper's cost (eq 20) over the m future
moves with voltage, slew and stroke limits, as an application-free
:class:`~mpc.qp.problem.QPProblem` in OSQP form.

Decision variable
-----------------
``x = [Δu(t), …, Δu(t+m−1)]``: the m moves of the control horizon (n = m).

Cost
----
With the prediction ``ŷ = G·Δu + f`` (eqs 18-19) the cost of eq 20,
``J = ‖G·Δu + f − w‖² + λ‖Δu‖²``, is, up to the constant ``‖f − w‖²``,

.. math::

    J = \tfrac12 Δu^T P Δu + q^T Δu,\qquad P = 2(G^TG + λI),\qquad q = 2G^T(f − w).

Its unconstrained minimiser ``Δu = (G^TG + λI)^{-1}G^T(w − f)`` is eq 21. Only the upper
triangle of P is given to OSQP (CSC).

Constraints (OSQP form ``l ≤ A x ≤ u``), row blocks in this order
-----------------------------------------------------------------
1. **Voltage** (m rows, if a command limit is finite). With the lower-triangular matrix of
   ones ``C`` (``(C·Δu)_j = Δu(t) + … + Δu(t+j)``), ``u(t+j) = u(t−1) + (C·Δu)_j``:
   ``u_min − u(t−1) ≤ C·Δu ≤ u_max − u(t−1)``.
2. **Slew** (m rows, if a slew limit is finite): ``du_min ≤ Δu(t+j) ≤ du_max``.
3. **Stroke** on the prediction over the prediction horizon (if a stroke limit is finite):
   ``y_min + δ_k − f_k ≤ (G·Δu)_k ≤ y_max − δ_k − f_k``, where ``δ_k ≥ 0`` is the optional
   margin for model mismatch (``y_margin``), for the steps k whose row of G is not zero.
   With speed-dependent margins (:class:`identification.SpeedMargins`) the upper and the
   lower margin of each step are looked up at every step from the measured speed
   (:meth:`DenseQP.problem`'s ``speed``); where the two would leave no room between the
   limits they are scaled down together until the band is a single value.
   The first steps of a plant with dead time (``g_1 = … = g_d = 0``) are fixed by the past
   moves: no plan changes them, so a row for them could only make the problem infeasible
   (when the past already drives the prediction beyond a limit), never change the plan.
   :attr:`DenseQP.stroke_steps` lists the steps kept.

The QP is always the **hard** problem. How the controller keeps going when the stroke rows
cannot be met (the lexicographic minimum-violation relaxation) is in
:mod:`mpc.qp.min_violation` and :class:`mpc.constrained_dmc.ConstrainedDMC`: the relaxed
problem (:meth:`DenseQP.relaxed`) has the same matrices and only wider stroke bounds, so
a backend's set-up problem is reused.

Absent limits are ``±inf`` in ``l``/``u`` (OSQP clamps them to its ``OSQP_INFTY``); a block
whose two sides are both infinite is not built at all. Backends that take ``G x ≤ h`` get
only the finite rows (:meth:`QPProblem.inequalities`), never huge finite numbers. What
changes between steps is only ``q`` (through ``f − w``) and ``l``/``u`` (through
``u(t−1)`` and ``f``); ``P`` and ``A`` are fixed (:class:`QPStructure`).

Optimality
----------
:meth:`QPProblem.residuals` gives the primal and dual residuals and the complementarity
error of a primal-dual pair, :meth:`QPProblem.is_optimal` the check against a tolerance,
in the manner of qpsolvers' ``Solution``. The unconstrained plan is the QP's solution
exactly when it is feasible (:meth:`DenseQP.unconstrained_solution`): the QP is strictly
convex, and a feasible point with zero gradient satisfies the KKT conditions with all
multipliers zero.

Warm start
----------
The previous solution shifted by one step (:meth:`DenseQP.shift`): the moves
``[Δu(t+1), …, Δu(t+m−1), 0]`` and every row block of the dual shifted the same way (the
last row of a block repeated). The shifted moves are consistent with the new voltage rows:
their cumulative sums are the old ones minus the applied move.
"""

from __future__ import annotations

import math
from dataclasses import replace
from itertools import accumulate

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike

from identification.margins import SpeedMargins

from .._validation import check_real
from ..constraints import Constraints
from ..errors import MPCTypeError, MPCValueError
from .problem import QPProblem, QPStructure, RowBlocks, WarmStart
from .step_kernel import step_vectors

__all__ = ["DenseQP", "projected_plan", "stroke_margins", "stroke_multiplier_sum"]



def stroke_margins(y_margin: float | ArrayLike | None, p: int) -> np.ndarray:
    """The per-step stroke margins ``δ_1..δ_p`` (mm) from a number or an array.

    Parameters
    ----------
    y_margin : float, array_like or None
        ``None`` or 0: no margin. A number: the same margin at every prediction step. An
        array: ``δ_k`` for k = 1.. (e.g. from
        :meth:`identification.IdentificationResult.prediction_margins`); shorter than p is
        extended by its last value, longer is cut. Finite and ``>= 0``.
    p : int
        Prediction horizon.

    Raises
    ------
    MPCValueError
        A negative or non-finite margin, or an empty or non-1-D array.
    """
    if y_margin is None:
        return np.zeros(p)
    if np.isscalar(y_margin):
        d = check_real("y_margin", y_margin)
        if d < 0.0:
            raise MPCValueError(f"y_margin must be >= 0 mm, got {d}")
        return np.full(p, d)
    a = np.asarray(y_margin, dtype=float)
    if a.ndim != 1 or a.size == 0:
        raise MPCValueError(f"y_margin must be a number or a non-empty 1-D array (mm per step), got shape {a.shape}")
    if not np.all(np.isfinite(a)) or np.any(a < 0.0):
        raise MPCValueError("y_margin must hold finite values >= 0 mm")
    return np.concatenate([a[:p], np.full(max(0, p - a.size), a[-1])])


def stroke_multiplier_sum(problem: QPProblem, y: np.ndarray) -> float:
    """Sum of the absolute multipliers of the stroke rows of a dual solution ``y``.

    The smallest weight an L1 penalty on one shared slack would need to reproduce this
    hard solution: kept from the earlier penalty formulation, for analysis (the
    lexicographic softening of :mod:`mpc.qp.min_violation` needs no weight).

    Parameters
    ----------
    problem : QPProblem
        The QP the dual belongs to.
    y : numpy.ndarray, shape (n_rows,)
        Dual solution (e.g. ``Solution.y``).
    """
    return float(np.abs(np.asarray(y, dtype=float)[problem.structure.rows.stroke]).sum())


def _margins_may_cross(sm: SpeedMargins, c: Constraints) -> bool:
    """Whether speed margins can ever leave no room between the stroke limits: an offset
    plus the other side's largest margin (its offset, or its relative overrun times a
    distance of at most the band, :meth:`identification.SpeedMargins.margins`) beyond
    the band. False lets :meth:`DenseQP.problem` skip the per-step check."""
    band = c.y_max - c.y_min
    if not math.isfinite(band):
        return False
    k_up, k_lo = sm.upper_gain / (1.0 + sm.upper_gain), sm.lower_gain / (1.0 + sm.lower_gain)
    up = np.maximum(sm.upper, k_up * band).max()
    lo = np.maximum(sm.lower, k_lo * band).max()
    return bool(up + lo > band)


def _as_matrix(name: str, value: object) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.ndim != 2 or a.size == 0:
        raise MPCValueError(f"{name} must be a non-empty 2-D array, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise MPCValueError(f"{name} must be finite")
    return a


def _hessian(G: np.ndarray, lam: float) -> np.ndarray:
    """``P = 2(GᵀG + λI)`` (module docstring), checked positive definite."""
    m = G.shape[1]
    P = 2.0 * (G.T @ G + lam * np.eye(m))
    if lam == 0.0 and np.linalg.matrix_rank(P) < m:
        cond = np.linalg.cond(P)
        why = ("G is rank-deficient" if np.linalg.matrix_rank(G) < m else
               f"G has full rank but GᵀG is numerically singular (condition number {cond:.3g}, beyond 1/eps "
               f"= {1.0 / np.finfo(float).eps:.3g})")
        raise MPCValueError(f"lam = 0: {why}, so the QP's Hessian P = 2GᵀG is not positive definite and the QP "
                            "not strictly convex; use lam > 0 (e.g. 1e-6 · trace(GᵀG) / m)")
    return P


def _row_blocks(G: np.ndarray, c: Constraints, margins: np.ndarray,
                steps: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray], RowBlocks]:
    """The rows of ``A`` and their constant bounds (before the per-step shift), by block;
    the stroke block has the prediction steps ``steps`` (0-based)."""
    p, m = G.shape
    blocks: list[np.ndarray] = []
    lo: list[np.ndarray] = []
    hi: list[np.ndarray] = []
    slices: dict[str, slice] = {}
    start = 0
    specs = (
        ("voltage", c.has_u_limits, lambda: (np.tril(np.ones((m, m))), np.full(m, c.u_min), np.full(m, c.u_max))),
        ("slew", c.has_du_limits, lambda: (np.eye(m), np.full(m, c.du_min), np.full(m, c.du_max))),
        ("stroke", c.has_y_limits and steps.size > 0,
         lambda: (G[steps].copy(), c.y_min + margins[steps], c.y_max - margins[steps])),
    )
    for name, present, build in specs:
        if not present:
            slices[name] = slice(start, start)
            continue
        rows, l, u = build()
        blocks.append(rows)
        lo.append(l)
        hi.append(u)
        slices[name] = slice(start, start + rows.shape[0])
        start += rows.shape[0]
    return blocks, lo, hi, RowBlocks(**slices)


def _on_pattern(pattern: sp.csc_matrix, dense: np.ndarray) -> sp.csc_matrix | None:
    """``dense`` as a CSC matrix with exactly the sparsity pattern of ``pattern`` (explicit
    zeros kept), or None when ``dense`` has a nonzero outside it."""
    if pattern.shape != dense.shape:
        return None
    cols = np.repeat(np.arange(pattern.shape[1]), np.diff(pattern.indptr))
    vals = dense[pattern.indices, cols]
    if np.count_nonzero(vals) != np.count_nonzero(dense):
        return None
    return sp.csc_matrix((vals, pattern.indices.copy(), pattern.indptr.copy()), shape=pattern.shape)


def projected_plan(plan: np.ndarray, u_prev: float, constraints: Constraints) -> np.ndarray:
    """Project a plan of moves (e.g. eq 21's) move by move onto the hard limits.

    Each move goes through :meth:`Constraints.clip_move` from the command the previous
    projected moves reach, so the result keeps ``u`` and ``Δu`` within their limits over
    the whole horizon (non-finite moves become 0).

    Parameters
    ----------
    plan : numpy.ndarray, shape (m,)
        Moves [V per sample].
    u_prev : float
        Command before the first move [V].
    constraints : Constraints
        The voltage and slew limits.
    """
    du = np.empty(len(plan))
    u = u_prev
    for j, d in enumerate(plan):
        dj = constraints.clip_move(float(d) if math.isfinite(d) else 0.0, u)
        du[j] = dj
        u += dj
    return du


def _readonly(*arrays: np.ndarray) -> None:
    for a in arrays:
        a.setflags(write=False)


class DenseQP:
    """Builds the QP of constrained DMC for fixed ``G``, ``λ`` and limits (module docstring).

    Parameters
    ----------
    G : array_like, shape (p, m)
        Dynamic matrix of eq 18.
    lam : float
        Move weight λ of eq 20, ``>= 0``.
    constraints : Constraints
        Voltage, slew and stroke limits.
    y_margin : float, array_like, SpeedMargins or None, optional
        Tightening of the stroke limits per prediction step, mm (:func:`stroke_margins`),
        or speed-dependent margins looked up at each step (module docstring). The
        tightened band must stay non-empty at every step (at rest for SpeedMargins).

    Attributes
    ----------
    stroke_steps : numpy.ndarray of int
        The prediction steps (0-based) that have a stroke row: those whose row of G is not
        zero (module docstring).
    margins : numpy.ndarray, shape (p,)
        The constant stroke margins δ per prediction step, mm (zero with SpeedMargins).
    speed_margins : SpeedMargins or None
        The speed-dependent margins, if given.

    Notes
    -----
    :meth:`problem` builds the vectors of one step in a few numpy operations; everything
    else is computed once here.
    """

    def __init__(self, G: ArrayLike, lam: float, constraints: Constraints,
                 y_margin: float | ArrayLike | SpeedMargins | None = None) -> None:
        G = _as_matrix("G", G)
        lam = check_real("lam", lam)
        if lam < 0.0:
            raise MPCValueError(f"lam must be >= 0, got {lam}")
        if not isinstance(constraints, Constraints):
            raise MPCTypeError(f"constraints must be a Constraints, got {type(constraints).__name__}")
        p, m = G.shape
        self.speed_margins = y_margin if isinstance(y_margin, SpeedMargins) else None
        margins = stroke_margins(None if self.speed_margins is not None else y_margin, p)
        up, lo = (margins, margins) if self.speed_margins is None else self.speed_margins.at(0.0, p)   # offsets
        if constraints.has_y_limits and np.any(constraints.y_min + lo > constraints.y_max - up):
            raise MPCValueError(
                f"y_margin leaves no room between y_min = {constraints.y_min} and y_max = {constraints.y_max} "
                f"(largest margin {max(up.max(), lo.max()):.3g} mm{' at rest' if self.speed_margins else ''})")
        self.lam, self.constraints, self.p, self.m = lam, constraints, p, m
        self.margins = margins
        self._build(G, np.flatnonzero(np.any(G != 0.0, axis=1)))

    def _build(self, G: np.ndarray, steps: np.ndarray) -> None:
        """Build the structure and the per-step maps for ``G`` with stroke rows at ``steps``
        (0-based). A stroke row whose row of G is zero (only after :meth:`replace_G`) is
        identically 0: it gets the bounds ``[-1, 1]`` and no shift by ``f``, so it always
        holds and never binds (finite on both sides like its block, which
        :mod:`mpc.qp.min_violation` relies on)."""
        p, m, constraints = self.p, self.m, self.constraints
        self.G, self.stroke_steps = G, steps
        P = _hessian(G, self.lam)
        blocks, lo, hi, rows = _row_blocks(G, constraints, self.margins, steps)
        A = np.concatenate(blocks, axis=0) if blocks else np.zeros((0, m))
        self._l0 = np.concatenate(lo) if lo else np.zeros(0)
        self._u0 = np.concatenate(hi) if hi else np.zeros(0)
        idle = rows.stroke.start + np.flatnonzero(~np.any(A[rows.stroke] != 0.0, axis=1))
        live = np.setdiff1d(np.arange(rows.stroke.start, rows.stroke.stop), idle)
        self._stroke_live = (live, steps[live - rows.stroke.start])   # rows of A, their steps
        self._live_rows = np.ascontiguousarray(live, dtype=np.int64)
        self._speed_cols = (None if self.speed_margins is None or not live.size
                            else self.speed_margins.columns(self._stroke_live[1]))
        self._may_cross = self._speed_cols is not None and _margins_may_cross(self._speed_cols, self.constraints)
        self._l0[idle] = np.where(np.isfinite(self._l0[idle]), -1.0, -math.inf)
        self._u0[idle] = np.where(np.isfinite(self._u0[idle]), 1.0, math.inf)
        fin_l, fin_u = np.isfinite(self._l0), np.isfinite(self._u0)
        G_ineq = np.concatenate([A[fin_u], -A[fin_l]], axis=0)
        P_inv = np.linalg.inv(P)
        _readonly(P, A, fin_l, fin_u, G_ineq, P_inv)
        self.structure = QPStructure(P=sp.csc_matrix(np.triu(P)), A=sp.csc_matrix(A), P_dense=P, A_dense=A,
                                     n_du=m, rows=rows, finite_l=fin_l, finite_u=fin_u, G_ineq=G_ineq, P_inv=P_inv)
        self._Gt2 = 2.0 * G.T
        # per-step shift of the bounds: l = l0 - d, u = u0 - d with d = B [f; u(t-1)]
        nr = A.shape[0]
        B = np.zeros((nr, p + 1))
        if rows.stroke.stop > rows.stroke.start:
            B[rows.stroke, :p] = np.eye(p)[steps]
        B[idle, :p] = 0.0
        B[rows.voltage, p] = 1.0
        self._B = B
        self._no_margin = np.zeros(0)
        self._u_prev = np.zeros(1)
        self._plan: tuple[QPProblem, np.ndarray, float, bool] | None = None   # last problem() and its plan
        self._shift_x = np.r_[np.arange(1, m), m - 1] if m > 1 else np.arange(m)
        iy = np.arange(nr)
        for sl in rows.all():
            if sl.stop - sl.start > 1:
                iy[sl.start : sl.stop - 1] = np.arange(sl.start + 1, sl.stop)
        self._shift_y = iy

    def replace_G(self, G: ArrayLike) -> bool:
        """Take a new dynamic matrix (a new model, self-tuning DMC) with the same ``λ``,
        limits and margins, keeping the row set and the sparsity pattern of ``P`` and ``A``
        when the new matrices fit in them, so a backend can update the values of its
        set-up problem in place (OSQP's ``update(Px=, Ax=)``).

        The stroke rows stay at :attr:`stroke_steps`; a step whose new row of G is zero
        keeps a row that always holds (:meth:`_build`). Only when the new G has a nonzero row at a step
        without a row (less dead time than the model the QP was built for) is the row set
        rebuilt.

        Parameters
        ----------
        G : array_like, shape (p, m)
            The new dynamic matrix of eq 18, finite.

        Returns
        -------
        bool
            True when :attr:`structure` has the same rows and pattern as before (values
            only changed); False when it had to be rebuilt (a backend then sets up anew).

        Raises
        ------
        MPCValueError
            ``G`` not finite or of another shape, or ``lam = 0`` with a rank-deficient G
            (the QP is unchanged).
        """
        G = _as_matrix("G", G)
        if G.shape != (self.p, self.m):
            raise MPCValueError(f"G must have shape (p, m) = {(self.p, self.m)}, got {G.shape}")
        _hessian(G, self.lam)                 # raises before anything changes
        old = self.structure
        nonzero = np.flatnonzero(np.any(G != 0.0, axis=1))
        keep = not self.constraints.has_y_limits or bool(np.isin(nonzero, self.stroke_steps).all())
        self._build(G, self.stroke_steps if keep else nonzero)
        if not keep:
            return False
        st = self.structure
        P, A = _on_pattern(old.P, np.triu(st.P_dense)), _on_pattern(old.A, st.A_dense)
        if P is None or A is None:
            return False
        self.structure = replace(st, P=P, A=A)
        return True

    def problem(self, f: np.ndarray, w: np.ndarray, u_prev: float, speed: float = 0.0,
                y: float | None = None) -> QPProblem:
        """The QP of one step.

        Parameters
        ----------
        f : numpy.ndarray, shape (p,)
            Free response (eq 15 or its increment form), mm.
        w : numpy.ndarray, shape (p,)
            Setpoints over the prediction horizon, mm.
        u_prev : float
            Command applied at the previous sample, V.
        speed : float, optional
            Measured ``y(t) − y(t−1)`` (mm per sample), for :attr:`speed_margins` only
            (ignored otherwise). Default 0 (at rest).
        y : float or None, optional
            Measured ``y(t)`` (mm), for :attr:`speed_margins` only (the margins grow with
            the distance to each limit: :meth:`identification.SpeedMargins.margins`).
            Default ``f[0]``.

        Returns
        -------
        QPProblem
        """
        f, w = np.asarray(f, dtype=float), np.asarray(w, dtype=float)
        if f.shape != (self.p,) or w.shape != (self.p,):
            raise MPCValueError(f"f and w must have shape ({self.p},), got {f.shape} and {w.shape}")
        up, lo = self._no_margin, self._no_margin
        if self._speed_cols is not None:
            up, lo = self._tightening(speed, float(f[0]) if y is None else y)
            n = self._live_rows.size
            if up.size not in (0, n) or lo.size not in (0, n):   # the kernel would read past the rows
                raise MPCValueError(f"speed margins for {up.size} / {lo.size} rows, the QP has {n} live stroke rows")
        # 2Gᵀ(f − w), l0 − B[f; u(t−1)], u0 − B[f; u(t−1)] and eq 21's plan, in one pass
        self._u_prev[0] = u_prev        # the kernel's u(t−1) of nu = 1 inputs
        q, l, u, x, obj, ok = step_vectors(self._Gt2, self._B, self._l0, self._u0, self.structure.P_inv,
                                           self.structure.A_dense, f, w, self._u_prev, up, lo, self._live_rows)
        problem = QPProblem(self.structure, q, l, u)
        self._plan = (problem, x, obj, ok)
        return problem

    def _tightening(self, speed: float, y: float) -> tuple[np.ndarray, np.ndarray]:
        """The speed margins of the live stroke rows (upper, lower; empty for an absent
        limit), scaled down together where they would leave no room (module docstring)."""
        c = self.constraints
        up, lo = self._speed_cols.margins(speed, y, c.y_min, c.y_max)
        if self._may_cross and up.max() + lo.max() > c.y_max - c.y_min:
            band = c.y_max - c.y_min
            total = up + lo
            scale = np.where(total > band, band * (1.0 - 1e-9) / np.maximum(total, 1e-300), 1.0)
            up, lo = up * scale, lo * scale
        return (up if c.y_max != math.inf else self._no_margin), (lo if c.y_min != -math.inf else self._no_margin)

    def unconstrained_plan(self, problem: QPProblem) -> np.ndarray:
        """The minimiser with every limit ignored, ``−P⁻¹q``: eq 21's plan for this step.

        Parameters
        ----------
        problem : QPProblem
            The QP of this step.
        """
        return -(self.structure.P_inv @ problem.q)

    def unconstrained_solution(self, problem: QPProblem) -> tuple[np.ndarray, np.ndarray] | None:
        """``(x, y)`` of the unconstrained plan with zero multipliers when it breaks no row
        of ``problem`` (then it is the QP's exact solution: module docstring), else None.

        Parameters
        ----------
        problem : QPProblem
            The QP of this step (or its relaxation).
        """
        got = self.unconstrained_step(problem)
        return None if got is None else got[:2]

    def unconstrained_step(self, problem: QPProblem) -> tuple[np.ndarray, np.ndarray, float] | None:
        """:meth:`unconstrained_solution` with the plan's objective ``½xᵀPx + qᵀx``; for the
        problem :meth:`problem` built last, the numbers its compiled pass computed
        (:mod:`mpc.qp.step_kernel`), not computed again.

        Parameters
        ----------
        problem : QPProblem
            The QP of this step (or its relaxation).
        """
        cached = self._plan
        if cached is not None and cached[0] is problem:
            _, x, obj, ok = cached
            x = x.copy()
        else:
            x = self.unconstrained_plan(problem)
            ok, obj = not problem.violation(x) > 0.0, problem.objective(x)
        if not ok:
            return None
        return x, np.zeros(self.structure.n_rows), float(obj)

    @property
    def rows(self) -> RowBlocks:
        """The row blocks ``voltage``, ``slew`` and ``stroke`` of :attr:`structure`."""
        return self.structure.rows

    def relaxed(self, problem: QPProblem, s_lower: np.ndarray, s_upper: np.ndarray) -> QPProblem:
        """``problem`` with its stroke rows widened by ``s_lower``/``s_upper`` (mm, ``>= 0``,
        one per stroke row): the phase-2 problem of the minimum-violation relaxation
        (:mod:`mpc.qp.min_violation`), with the same matrices.

        Parameters
        ----------
        problem : QPProblem
            A QP of this builder.
        s_lower, s_upper : numpy.ndarray, shape (k,)
            How far each stroke row's lower bound moves down and its upper bound up.
        """
        return problem.widened(problem.structure.rows.stroke, s_lower, s_upper)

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

    def probe(self) -> QPProblem:
        """A QP of the structure for setting backends up ahead: zero free response and
        setpoints, the middle of the command range (0 where it is unbounded)."""
        c = self.constraints
        u = 0.5 * (c.u_min + c.u_max) if math.isfinite(c.u_min + c.u_max) else 0.0
        zeros = np.zeros(self.p)
        return self.problem(zeros, zeros, u)

    def projected(self, plan: np.ndarray, u_prev: float) -> np.ndarray:
        """``plan`` projected move by move onto the hard limits (:func:`projected_plan`
        with this builder's constraints).

        Parameters
        ----------
        plan : numpy.ndarray, shape (m,)
            A plan of the control horizon, e.g. eq 21's.
        u_prev : float
            The command ``u(t−1)`` the plan starts from [V].
        """
        return projected_plan(plan, u_prev, self.constraints)

    def brake_plans(self, u_prev: float) -> list[np.ndarray]:
        """Holding the command, slewing fully down and fully up, each projected onto the
        hard limits (the chain's braking fallback picks the least violating).

        Parameters
        ----------
        u_prev : float
            Command applied at the previous sample [V].
        """
        c, m = self.constraints, self.m
        step = min(abs(c.du_min), abs(c.du_max), 10.0) if c.has_du_limits else 1.0
        return [projected_plan(np.full(m, d), u_prev, c) for d in (0.0, -step, step)]

    def hard_violation(self, du: np.ndarray, u_prev: float) -> float:
        """Largest violation of the hard limits (command and slew) by a plan ``du`` (V).

        Parameters
        ----------
        du : numpy.ndarray, shape (m,)
            Planned moves ``Δu(t), …, Δu(t+m−1)`` [V per sample].
        u_prev : float
            Command applied at the previous sample ``u(t−1)`` [V], from which the plan's
            commands ``u(t+j) = u(t−1) + Δu(t) + … + Δu(t+j)`` are accumulated.

        Returns
        -------
        float
            Largest excess [V] over the voltage range ``[u_min, u_max]`` and the slew range
            ``[du_min, du_max]``, 0 when the plan is admissible, ``inf`` for a plan with a
            NaN or infinite move. The stroke limits are not checked here.
        """
        c = self.constraints
        d = np.asarray(du, dtype=float).tolist()   # m is small: Python floats beat numpy calls
        if not math.isfinite(sum(d)):
            return math.inf                          # NaN or inf in du
        u = list(accumulate(d, initial=float(u_prev)))
        del u[0]
        return max(c.du_min - min(d), max(d) - c.du_max, c.u_min - min(u), max(u) - c.u_max, 0.0)
