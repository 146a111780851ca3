r"""The dense QP of multivariable constrained DMC (the block builder): the cost of eq 20 in
block form over the moves of every input, with per-axis voltage, slew and stroke limits and
joint limits on the inputs, as an application-free :class:`~mpc.qp.problem.QPProblem`.

Decision variable: ``x = [Δu_1(t..t+m−1), …, Δu_nu(t..t+m−1)]`` (input by input, n = nu·m);
predictions ``ŷ = G x + f`` output by output (``G``: ``ny·p × nu·m``,
:mod:`mpc.controllers.multivariable.model`).

Cost
----
``J = (ŷ − w)ᵀ W (ŷ − w) + xᵀ R x`` with ``W`` the output weights (``W = diag(q_i)`` for
every prediction step, or a weight matrix given per step, such as the contour weight of
:mod:`mpc.contour_error`) and ``R = λ·diag(r_j)`` the move weights, so

.. math::

    P = 2(G^T W G + R),\qquad q = 2 G^T W (f − w),

whose unconstrained minimiser ``(GᵀWG + R)⁻¹GᵀW(w − f)`` is eq 21 in block form. With the
fixed ``W`` the structure is built once; a per-step ``W`` gives a per-step structure with the
same ``A`` (the same arrays) and ``P`` on the same full upper-triangular pattern, so OSQP
takes it by ``update(Px=)`` and phase 1 of the softening keeps its LP.

Rows (``l ≤ A x ≤ u``), blocks in this order, as in :mod:`mpc.qp.dense_dmc`
------------------------------------------------------------------------------
1. **voltage**: per input j its m cumulative rows ``u_min,j − u_j(t−1) ≤ (C Δu_j)_s ≤
   u_max,j − u_j(t−1)``, then the joint rows ``lower − A_J u(t−1) ≤ A_J (C Δu)_s ≤ upper −
   A_J u(t−1)`` for every sample s of the control horizon (:class:`~mpc.constraints.JointLimits`).
   Joint rows are hard limits on the commands like the voltage rows, so phase 1 of the
   softening (:mod:`mpc.qp.min_violation`) keeps them as rows.
2. **slew**: ``du_min,j ≤ Δu_j(t+s) ≤ du_max,j``.
3. **stroke**: for every output with a stroke limit, ``y_min,i − f_i ≤ (G x)_i ≤ y_max,i − f_i``
   over the prediction horizon (a step whose row of G is zero gets ``[−1, 1]``, never
   binding, as in :mod:`mpc.qp.dense_dmc`). The limited outputs must have the same sides
   finite (phase 1 softens a side on all stroke rows or on none).

The warm start is the previous plan shifted by one sample input by input, and its dual the
multipliers of each limit's rows one sample earlier (:meth:`BlockQP.shift`). One step's vectors
and eq 21's plan come from the one-axis builder's compiled pass (:mod:`mpc.qp.step_kernel`).
"""

from __future__ import annotations

import math
from itertools import accumulate

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike

from .._validation import check_real
from ..constraints import Constraints, clip_moves
from ..errors import MPCTypeError, MPCValueError
from .dense_dmc import DenseQP
from .problem import QPProblem, QPStructure, RowBlocks, WarmStart
from .step_kernel import step_vectors

__all__ = ["BlockQP"]


def _triu_pattern(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row and column indices of every entry ``i <= j`` of an ``n × n`` matrix in CSC order,
    and the CSC column pointers."""
    rows, cols = np.triu_indices(n)
    order = np.lexsort((rows, cols))
    rows, cols = rows[order], cols[order]
    return rows, cols, np.concatenate([[0], np.cumsum(np.bincount(cols, minlength=n))])


def _full_triu(P: np.ndarray, pattern: tuple[np.ndarray, np.ndarray, np.ndarray]) -> sp.csc_matrix:
    """The upper triangle of ``P`` in CSC with every entry ``i <= j`` stored (zeros too), so
    all Hessians of a builder share one pattern (:func:`_triu_pattern`)."""
    rows, cols, indptr = pattern
    n = P.shape[0]
    return sp.csc_matrix((P[rows, cols], rows, indptr), shape=(n, n))


class BlockQP:
    """Builds the QP of multivariable constrained DMC (module docstring).

    Parameters
    ----------
    G : array_like, shape (ny·p, nu·m)
        Block dynamic matrix.
    ny, nu : int
        Outputs and inputs.
    lam : float
        Move weight λ, ``>= 0``.
    constraints : Constraints
        Per-axis (or scalar) voltage, slew and stroke limits and the joint limits.
    output_weights : array_like, shape (ny,)
        ``q_i > 0``.
    move_weights : array_like, shape (nu,)
        ``r_j > 0``.

    Attributes
    ----------
    p, m : int
        Prediction and control horizons.
    structure : QPStructure
        The fixed structure (with ``W = diag(q)``).
    """

    def __init__(self, G: ArrayLike, ny: int, nu: int, lam: float, constraints: Constraints,
                 output_weights: ArrayLike, move_weights: ArrayLike) -> None:
        G = np.array(G, dtype=float)
        if not isinstance(constraints, Constraints):
            raise MPCTypeError(f"constraints must be a Constraints, got {type(constraints).__name__}")
        if G.ndim != 2 or G.shape[0] % ny or G.shape[1] % nu or not np.all(np.isfinite(G)):
            raise MPCValueError(f"G must be a finite (ny·p, nu·m) matrix, got shape {G.shape} for ny={ny}, nu={nu}")
        if constraints.n_axes not in (None, nu) or (constraints.has_y_limits and constraints.n_axes not in (None, ny)):
            raise MPCValueError(f"constraints are for {constraints.n_axes} axes, the model has {nu} inputs and {ny} outputs")
        self.G, self.ny, self.nu = G, ny, nu
        self.p, self.m = G.shape[0] // ny, G.shape[1] // nu
        self.lam, self.constraints = check_real("lam", lam), constraints
        self.q = np.asarray(output_weights, dtype=float)
        self.R = lam * np.repeat(np.asarray(move_weights, dtype=float), self.m)
        self.W0 = np.repeat(self.q, self.p)
        self._Gt2W0 = np.ascontiguousarray(2.0 * self.G.T * self.W0)
        A, self.rows, self._l0, self._u0, self._B, self._shift_y = self._rows()
        self._shift_x = (np.arange(self.nu * self.m).reshape(self.nu, self.m) + 1).reshape(-1)
        self._last = np.arange(1, self.nu + 1) * self.m - 1
        self._shift_x[self._last] = self._last
        self._pattern = _triu_pattern(A.shape[1])
        self._A = A
        self.structure = self._structure(np.diag(self.W0))
        self._plan: tuple[QPProblem, np.ndarray, float, bool] | None = None
        self._u_prev = np.zeros(nu)
        c = constraints   # per input (du_min, du_max, u_min, u_max), for hard_violation
        self._hard = tuple(zip(*(c.vector(a, nu).tolist() for a in ("du_min", "du_max", "u_min", "u_max"))))
        self._no_margin, self._no_rows = np.zeros(0), np.zeros(0, dtype=np.int64)

    # ------------------------------------------------------------------ build
    def _rows(self) -> tuple[np.ndarray, RowBlocks, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``A``, its blocks, the fixed bounds, the map ``B`` of ``[f; u(t−1)]`` to the
        per-step shift of the bounds and the dual warm start's row map (:meth:`shift`)."""
        c, ny, nu, p, m = self.constraints, self.ny, self.nu, self.p, self.m
        n, nf = nu * m, ny * p
        blocks, lo, hi, shifts = [], [], [], []
        series: list[np.ndarray] = []     # the rows of one limit at successive samples
        C = np.tril(np.ones((m, m)))
        nv = 0
        if c.has_u_limits or c.joint is not None:
            umin, umax = c.vector("u_min", nu), c.vector("u_max", nu)
            for j in range(nu):
                blk = np.zeros((m, n))
                blk[:, j * m : (j + 1) * m] = C
                blocks.append(blk)
                lo.append(np.full(m, umin[j]))
                hi.append(np.full(m, umax[j]))
                s = np.zeros((m, nf + nu))
                s[:, nf + j] = 1.0
                shifts.append(s)
                series.append(j * m + np.arange(m))
            if c.joint is not None:
                J = c.joint
                k = J.A.shape[0]
                series += [nu * m + a + k * np.arange(m) for a in range(k)]
                for srow in range(m):
                    blk = np.kron(J.A, C[srow][None, :])
                    blocks.append(blk)
                    lo.append(J.lower.copy())
                    hi.append(J.upper.copy())
                    s = np.zeros((J.A.shape[0], nf + nu))
                    s[:, nf:] = J.A
                    shifts.append(s)
            nv = sum(b.shape[0] for b in blocks)
        ns = 0
        if c.has_du_limits:
            blocks.append(np.eye(n))
            lo.append(np.repeat(c.vector("du_min", nu), m))
            hi.append(np.repeat(c.vector("du_max", nu), m))
            shifts.append(np.zeros((n, nf + nu)))
            series += [nv + j * m + np.arange(m) for j in range(nu)]
            ns = n
        nst = 0
        if c.has_y_limits:
            ymin, ymax = c.vector("y_min", ny), c.vector("y_max", ny)
            limited = [i for i in range(ny) if math.isfinite(ymin[i]) or math.isfinite(ymax[i])]
            sides = {(math.isfinite(ymin[i]), math.isfinite(ymax[i])) for i in limited}
            if len(sides) != 1:
                raise MPCValueError("stroke limits must have the same sides finite on every limited output, got "
                                    f"y_min={ymin}, y_max={ymax}")
            for i in limited:
                Gi = self.G[i * p : (i + 1) * p]
                live = np.any(Gi != 0.0, axis=1)
                blocks.append(Gi)
                lo.append(np.where(live, ymin[i], np.where(np.isfinite(ymin[i]), -1.0, -math.inf)))
                hi.append(np.where(live, ymax[i], np.where(np.isfinite(ymax[i]), 1.0, math.inf)))
                s = np.zeros((p, nf + nu))
                s[np.flatnonzero(live), i * p + np.flatnonzero(live)] = 1.0
                shifts.append(s)
                series.append(nv + ns + nst + np.arange(p))
                nst += p
        rows = RowBlocks(voltage=slice(0, nv), slew=slice(nv, nv + ns), stroke=slice(nv + ns, nv + ns + nst))
        shift_y = np.arange(nv + ns + nst)
        for r in series:
            shift_y[r[:-1]] = r[1:]
        if not blocks:
            return np.zeros((0, n)), rows, np.zeros(0), np.zeros(0), np.zeros((0, nf + nu)), shift_y
        return (np.concatenate(blocks), rows, np.concatenate(lo), np.concatenate(hi), np.concatenate(shifts), shift_y)

    def _structure(self, W: np.ndarray) -> QPStructure:
        """The structure for the output weight matrix ``W`` (``ny·p`` square)."""
        G = self.G
        H = G.T @ W @ G
        P = 2.0 * (0.5 * (H + H.T) + np.diag(self.R))
        try:
            P_inv = np.linalg.inv(P)
        except np.linalg.LinAlgError:
            raise MPCValueError("GᵀWG + R is singular: use lam > 0 or a smaller control horizon m") from None
        if not np.isfinite(P_inv).all():
            raise MPCValueError("GᵀWG + R is numerically singular: use lam > 0")
        old = getattr(self, "structure", None)
        if old is not None:
            P_csc = _full_triu(P, self._pattern)
            P_dense, P_inv = P.copy(), P_inv
            for a in (P_dense, P_inv):
                a.setflags(write=False)
            return QPStructure(P=P_csc, A=old.A, P_dense=P_dense, A_dense=old.A_dense, n_du=old.n_du,
                               rows=old.rows, finite_l=old.finite_l, finite_u=old.finite_u, G_ineq=old.G_ineq,
                               P_inv=P_inv)
        A = self._A
        fin_l, fin_u = np.isfinite(self._l0), np.isfinite(self._u0)
        G_ineq = np.concatenate([A[fin_u], -A[fin_l]], axis=0)
        for a in (P, A, fin_l, fin_u, G_ineq, P_inv):
            a.setflags(write=False)
        return QPStructure(P=_full_triu(P, self._pattern), A=sp.csc_matrix(A), P_dense=P, A_dense=A, n_du=A.shape[1], rows=self.rows,
                           finite_l=fin_l, finite_u=fin_u, G_ineq=G_ineq, P_inv=P_inv)

    # ------------------------------------------------------------------ per step
    def problem(self, f: ArrayLike, w: ArrayLike, u_prev: ArrayLike, W: np.ndarray | None = None) -> QPProblem:
        """The QP of one step.

        Parameters
        ----------
        f, w : array_like, shape (ny·p,)
            Free response and setpoints, output by output (mm).
        u_prev : array_like, shape (nu,) or scalar
            Commands applied at the previous sample (V); a scalar for every input.
        W : numpy.ndarray or None, shape (ny·p, ny·p)
            This step's output weight matrix (symmetric, positive semidefinite); None: the
            fixed ``diag(q)``.
        """
        f, w = np.asarray(f, dtype=float), np.asarray(w, dtype=float)
        nf = self.ny * self.p
        if f.shape != (nf,) or w.shape != (nf,):
            raise MPCValueError(f"f and w must have shape ({nf},), got {f.shape} and {w.shape}")
        self._u_prev[:] = u_prev                 # a scalar for every input
        if W is None:
            st, Gt2W = self.structure, self._Gt2W0
        else:
            st, Gt2W = self._structure(W), np.ascontiguousarray(2.0 * (self.G.T @ W))
        # 2GᵀW(f − w), l0 − B[f; u(t−1)], u0 − B[f; u(t−1)] and eq 21's plan, in one pass
        q, l, u, x, obj, ok = step_vectors(Gt2W, self._B, self._l0, self._u0, st.P_inv, st.A_dense, f, w,
                                           self._u_prev, self._no_margin, self._no_margin, self._no_rows)
        problem = QPProblem(st, q, l, u)
        self._plan = (problem, x, obj, ok)
        return problem

    def probe(self) -> QPProblem:
        """A QP of the structure for setting backends up ahead (zero free response and
        setpoints, the middle of each finite command range)."""
        c = self.constraints
        lo, hi = c.vector("u_min", self.nu), c.vector("u_max", self.nu)
        both = np.isfinite(lo) & np.isfinite(hi)
        mid = 0.5 * (np.where(both, lo, 0.0) + np.where(both, hi, 0.0))
        z = np.zeros(self.ny * self.p)
        return self.problem(z, z, mid)

    def unconstrained_plan(self, problem: QPProblem) -> np.ndarray:
        """``−P⁻¹q``: eq 21's plan in block form for this step.

        Parameters
        ----------
        problem : QPProblem
            The QP of this step.
        """
        return -(problem.structure.P_inv @ problem.q)

    unconstrained_step = DenseQP.unconstrained_step
    """The unconstrained plan, zero multipliers and its objective when the plan breaks no row
    (then it is the QP's exact solution), else None: the same test as one axis's builder."""

    def relaxed(self, problem: QPProblem, s_lower: np.ndarray, s_upper: np.ndarray) -> QPProblem:
        """``problem`` with its stroke rows widened (phase 2 of :mod:`mpc.qp.min_violation`).

        Parameters
        ----------
        problem : QPProblem
            A QP of this builder.
        s_lower, s_upper : numpy.ndarray
            How far each stroke row's bounds move out (mm, ``>= 0``).
        """
        return problem.widened(problem.structure.rows.stroke, s_lower, s_upper)

    def shift(self, x: np.ndarray, y: np.ndarray | None = None) -> WarmStart:
        """The previous plan shifted by one sample, input by input, the last move 0; the
        dual likewise, the multipliers of each limit's rows (an input's voltage or slew rows,
        a joint row, an output's stroke rows) moved one sample earlier, the last repeated
        (as :meth:`DenseQP.shift <mpc.qp.dense_dmc.DenseQP.shift>` for one axis).

        Parameters
        ----------
        x : numpy.ndarray, shape (nu·m,)
            Previous primal solution.
        y : numpy.ndarray or None, shape (n_rows,)
            Previous dual solution (OSQP's sign convention); None: a primal-only start.
        """
        xs = np.asarray(x, dtype=float)[self._shift_x]
        xs[self._last] = 0.0
        ys = None if y is None else np.asarray(y, dtype=float)[self._shift_y]
        return WarmStart(xs, ys)

    def hard_violation(self, du: np.ndarray, u_prev: ArrayLike) -> float:
        """Largest violation (V) of the voltage, slew and joint limits by a plan; ``inf``
        for a non-finite plan.

        Parameters
        ----------
        du : numpy.ndarray, shape (nu·m,)
            Planned moves, input by input.
        u_prev : array_like, shape (nu,) or scalar
            Commands at the previous sample (V).
        """
        d = np.asarray(du, dtype=float).tolist()     # nu·m is small: Python floats beat numpy calls
        if len(d) != self.nu * self.m:
            raise MPCValueError(f"du must have nu·m = {self.nu * self.m} moves, got {len(d)}")
        if not math.isfinite(sum(d)):
            return math.inf                           # NaN or inf in du
        up = np.asarray(u_prev, dtype=float)
        up = up.tolist() if up.ndim else [float(up)] * self.nu
        m, v, commands = self.m, 0.0, []
        for j, (du_lo, du_hi, u_lo, u_hi) in enumerate(self._hard):
            dj = d[j * m : (j + 1) * m]
            u = list(accumulate(dj, initial=up[j]))
            del u[0]
            commands.append(u)
            v = max(v, du_lo - min(dj), max(dj) - du_hi, u_lo - min(u), max(u) - u_hi)
        jl = self.constraints.joint
        if jl is not None:
            v = max(v, jl.violation(np.array(commands).T))
        return v

    def projected(self, plan: np.ndarray, u_prev: ArrayLike) -> np.ndarray:
        """A plan projected sample by sample onto the hard limits
        (:func:`~mpc.constraints.clip_moves`), input by input as ``x``.

        Parameters
        ----------
        plan : numpy.ndarray, shape (nu·m,)
            Moves (V per sample).
        u_prev : array_like, shape (nu,) or scalar
            Commands before the first move (V).
        """
        d = np.asarray(plan, dtype=float).reshape(self.nu, self.m)
        u = np.broadcast_to(np.asarray(u_prev, dtype=float), (self.nu,)).copy()
        out = np.empty_like(d)
        for s in range(self.m):
            out[:, s] = clip_moves(self.constraints, d[:, s], u)
            u += out[:, s]
        return out.reshape(-1)

    def brake_plans(self, u_prev: ArrayLike) -> list[np.ndarray]:
        """Hold every command, slew every input fully down, fully up (each projected)."""
        c, nu = self.constraints, self.nu
        step = np.minimum(np.minimum(np.abs(c.vector("du_min", nu)), np.abs(c.vector("du_max", nu))), 10.0)
        step = np.where(np.isfinite(step), step, 1.0) if c.has_du_limits else np.ones(nu)
        return [self.projected(np.repeat(sign * step, self.m), u_prev) for sign in (0.0, -1.0, 1.0)]
