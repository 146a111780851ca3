r"""The real-time iteration with the shooting states condensed out: :class:`CondensedRTI`,
the per-sample step of both NMPCs (:class:`~mpc.nmpc.NonlinearMPC`, :class:`~mpc.nmpc.GantryNMPC`).

One Gauss-Newton SQP step of a multiple-shooting NLP (:mod:`.ocp`, :mod:`.gantry_ocp`: the
step of ``sqpmethod`` with a full step, no line search, the Hessian of
:func:`.ocp.gauss_newton_hessian`), computed as:

1. one evaluation of ``lin(x, p) -> (f, ∇f, g, ∂g/∂x)`` at the guess (``sqpmethod`` evaluates
   it a second time at the new iterate, for a convergence test a single iteration never uses);
2. the condensing of the QP: the first ``nZ`` rows of ``g`` (the initial-state row
   ``z_0 − ẑ`` and the continuity gaps ``F(z_k, r_k) − z_{k+1}``, equalities) are linear in the
   step of the states, ``J_Z ΔZ + J_r Δr = −g_e``, with ``J_Z`` lower block bidiagonal (``I``,
   then ``−I`` on its diagonal, ``A_k = ∂F/∂z_k`` below), so ``ΔZ = T_Z Δr + t_Z`` by block
   forward substitution (``ΔZ_0 = −g_0``, ``ΔZ_{k+1} = A_k ΔZ_k + B_k Δr_k + g_{k+1}``).
   Substituted, the QP has only the commands and slacks ``r``:
   ``min ½ Δrᵀ H_c Δr + g_cᵀ Δr`` with ``H_c = T_Zᵀ H_ZZ T_Z + T_Zᵀ H_Zr + H_rZ T_Z + H_rr``,
   over the remaining rows of ``g`` and the states' box (rows in ``r``), a dense QP solved by a
   CasADi conic plugin;
3. the multipliers of the full QP recovered (those of the equality rows from the stationarity
   of the states' part, by block backward substitution with ``J_Zᵀ``).

The states' box (:func:`.ocp.state_box`) lies far outside normal operation: the QP is first
solved without its rows, and again with them only when that step leaves the box. Both give
the same step (a QP's minimiser that satisfies the rows left out minimises the QP with them;
their multipliers are then zero). A Hessian that depends on neither the iterate nor the
parameters (the one-axis NMPC's; the gantry's contour weight is a parameter) is evaluated
once, at construction.

Condensing multiplies the linearised dynamics along the horizon. Where they are locally
explosive (the piston at rest: the steep smooth friction at v ≈ 0 makes ``A_k`` of RK4 grow
by orders of magnitude), ``T_Z`` and so ``H_c`` take entries many orders of magnitude apart
and a dense solver loses the step's digits, while the uncondensed QP, whose blocks are the
local ones, is well posed. So when the ratio of ``H_c``'s largest to smallest diagonal entry
(a lower bound of its condition number) passes :data:`_CONDITION_LIMIT`, the step is the
uncondensed QP's, solved by a sparse conic plugin from the same linearisation: the same QP,
``sqpmethod``'s, only slower. So is a QP the dense solver fails on; one with no solution
(hard stroke limits the linearisation cannot meet) fails the step, and the NMPC's
minimum-violation rescue answers (``sqpmethod`` took its QP solver's unsolved answer instead,
which from a piston stuck beyond a hard limit can walk it further out).

The step equals the uncondensed QP's (the same QP, its states eliminated exactly); the test
suite compares it with ``sqpmethod``'s, for both NMPCs.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .ocp import OCP

__all__ = ["CondensedRTI", "DenseCall", "linearisation", "RTI_STATUS"]

RTI_STATUS = "Maximum_Iterations_Exceeded"
"""Status of a step taken (``sqpmethod``'s after its one iteration, which the NMPC accepts)."""

_BOX_TOL = 1e-9
"""Violation of the states' box (scaled units) above which the step is solved again with the
box's rows in the QP."""
_CONDITION_LIMIT = 1e10
"""Ratio of the largest to the smallest diagonal entry of the condensed Hessian (a lower
bound of its condition number) above which the uncondensed QP is solved instead."""


def linearisation(ca: Any, ocp: OCP) -> Any:
    """``nlp_jac_fg(x, p) -> (f, grad_f_x, g, jac_g_x)`` of the OCP (what ``sqpmethod`` names so).

    Parameters
    ----------
    ca : module
        The ``casadi`` module.
    ocp : OCP
        The problem.

    Returns
    -------
    casadi.Function
    """
    x, p, f, g = ocp.nlp["x"], ocp.nlp["p"], ocp.nlp["f"], ocp.nlp["g"]
    return ca.Function("nlp_jac_fg", [x, p], [f, ca.gradient(f, x), g, ca.jacobian(g, x)],
                       ["x", "p"], ["f", "grad_f_x", "g", "jac_g_x"])


def _triplet(sp: Any) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns of a CasADi sparsity's nonzeros, in CasADi's order."""
    r, c = sp.get_triplet()
    return np.asarray(r, dtype=int), np.asarray(c, dtype=int)


def _pattern(sp: Any) -> np.ndarray:
    """A CasADi sparsity's structural nonzeros as a boolean matrix."""
    pattern = np.zeros(sp.shape, dtype=bool)
    pattern[_triplet(sp)] = True
    return pattern


class DenseCall:
    """``f`` evaluated through CasADi's zero-copy buffers into dense NumPy outputs (a
    ``Function`` call with NumPy arguments converts every output to a ``DM``, and ``DM.full()``
    of a sparse Jacobian costs as much as a quarter of its evaluation).

    Parameters
    ----------
    f : casadi.Function
        The function (compiled or not). An input with a sparse pattern is given as the dense
        matrix: its structural nonzeros are taken from it.
    """

    def __init__(self, f: Any) -> None:
        self._f = f                                   # kept alive: the buffer refers to it
        self._buf, self._run = f.buffer()
        self._args = [np.zeros(f.sparsity_in(i).nnz()) for i in range(f.n_in())]
        for i, a in enumerate(self._args):
            self._buf.set_arg(i, memoryview(a))
        self._nz = [np.zeros(f.sparsity_out(i).nnz()) for i in range(f.n_out())]
        for i, v in enumerate(self._nz):
            self._buf.set_res(i, memoryview(v))
        self._index = {f.name_in(i): i for i in range(f.n_in())}
        self._in_where = [None if f.sparsity_in(i).is_dense() else _triplet(f.sparsity_in(i))
                          for i in range(f.n_in())]
        self._where = [_triplet(f.sparsity_out(i)) for i in range(f.n_out())]
        self._shape = [f.sparsity_out(i).shape for i in range(f.n_out())]

    def stats(self) -> dict[str, Any]:
        """``f``'s statistics of the last evaluation (a solver's ``success``, ``return_status``)."""
        return dict(self._buf.stats())

    def _set(self, i: int, value: Any) -> None:
        where = self._in_where[i]
        if where is None:
            self._args[i][:] = np.ravel(value, order="F")   # CasADi's nonzeros: column by column
        else:
            self._args[i][:] = np.asarray(value)[where[0], where[1]]

    def __call__(self, *args: Any, **named: Any) -> list[np.ndarray]:
        """The dense outputs for dense inputs, given in order or by name (an input not given
        keeps its last value, zero at first)."""
        for i, v in enumerate(args):
            self._set(i, v)
        for name, v in named.items():
            self._set(self._index[name], v)
        self._run()
        out = []
        for v, (r, c), shape in zip(self._nz, self._where, self._shape):
            d = np.zeros(shape)
            d[r, c] = v
            out.append(d)
        return out


def _check_shooting_structure(lin: DenseCall, ocp: OCP, nz: int, M: int, nonzero: np.ndarray) -> None:
    """Raise ``ValueError`` unless ``J_Z`` (the equality rows' state columns, evaluated by ``lin``
    at a point within the bounds; ``nonzero``: the Jacobian's structural pattern) is the lower
    block bidiagonal matrix of multiple shooting: ``I`` then ``−I`` on the diagonal, ``A_k``
    below, structurally zero elsewhere."""
    nZ = nz * (M + 1)
    lo, hi = ocp.lbx, ocp.ubx
    x = np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi), np.where(np.isfinite(lo), lo, 0.0))
    J = lin(np.where(np.isfinite(x), x, 0.0), np.zeros(ocp.nlp["p"].shape[0]))[3]
    blocks = np.zeros((M + 1, M + 1), dtype=bool)
    rows, cols = np.nonzero(nonzero[:nZ, :nZ])
    blocks[rows // nz, cols // nz] = True
    allowed = np.eye(M + 1, dtype=bool) | np.eye(M + 1, k=-1, dtype=bool)
    eye = np.eye(nz)
    diagonal_ok = nZ == ocp.nZ and np.array_equal(J[:nz, :nz], eye) and all(
        np.array_equal(J[k * nz:(k + 1) * nz, k * nz:(k + 1) * nz], -eye) for k in range(1, M + 1))
    if np.any(blocks & ~allowed) or not diagonal_ok:
        raise ValueError("ocp: the first nZ rows of g must be z_0 - z0 and the gaps F(z_k, r_k) - z_{k+1} of "
                         "multiple shooting, the states first in x (the layout of mpc.nmpc.ocp)")


class CondensedRTI:
    """Gauss-Newton SQP steps with the states condensed (module docstring), called as a
    CasADi ``nlpsol`` is by :class:`~mpc.nmpc.NonlinearMPC` (keyword arguments, ``stats()``).

    Parameters
    ----------
    ca : module
        The ``casadi`` module.
    ocp : OCP
        The problem (:func:`.ocp.build_ocp`, :func:`.gantry_ocp.build_gantry_ocp`): states
        first in ``x``, node by node, the equality rows of multiple shooting first in ``g``.
    lin : casadi.Function
        :func:`linearisation` of ``ocp`` (compiled or not).
    hess : casadi.Function
        ``(x, p, lam_f, lam_g) -> H``, the full Gauss-Newton Hessian (:func:`.ocp.gauss_newton_hessian`);
        evaluated once when it depends on neither ``x`` nor ``p``.
    qpsol : str
        CasADi conic plugin of the condensed (dense) QP.
    qp_options : dict
        Its options.
    reg : float
        The Levenberg-Marquardt term in ``hess`` (the cost at the new iterate is the model's
        without it: the cost is quadratic in ``x``).
    iterations : int, optional
        SQP steps per call. Default 1 (the real-time iteration).
    sparse_qpsol : str, optional
        CasADi conic plugin of the uncondensed (sparse) QP, solved instead when the condensed
        one is too ill-conditioned for a dense solver (module docstring). Default ``"proxqp"``.
    sparse_qp_options : dict or None, optional
        Its options. Default: ``{"error_on_fail": False}``.
    accept_unsolved : bool, optional
        When the dense solver fails (an infeasible QP), take the uncondensed solver's finite
        answer even if that solver did not solve it either (``sqpmethod``'s rule), instead of
        failing the step. Default False; True suits a problem whose QPs are always feasible
        (soft limits only: the NMPC's minimum-violation rescue).

    Raises
    ------
    ValueError
        ``ocp``'s equality rows are not those of multiple shooting (the condensing relies on it).
    """

    def __init__(self, ca: Any, ocp: OCP, lin: Any, hess: Any, qpsol: str, qp_options: dict, reg: float,
                 iterations: int = 1, sparse_qpsol: str = "proxqp", sparse_qp_options: dict | None = None,
                 accept_unsolved: bool = False) -> None:
        self._lin, self._reg, self._iterations = DenseCall(lin), reg, iterations
        self._accept_unsolved = accept_unsolved
        nZ, nw = ocp.nZ, ocp.lbx.size
        M = int(np.shape(ocp.iU)[0])
        self._nz, self._M = nZ // (M + 1), M
        self._nZ, self._nv, self._ng = nZ, nw - nZ, ocp.lbg.size
        finite = np.isfinite(ocp.lbx[:nZ]) | np.isfinite(ocp.ubx[:nZ])
        finite[:self._nz] = False                     # z_0 is fixed by its row: checked apart
        self._box = np.flatnonzero(finite)
        self._hess_fixed = self._constant_hessian(hess)
        self._hess = None if self._hess_fixed is not None else DenseCall(hess)
        self._cross = bool(np.any(_pattern(hess.sparsity_out(0))[:nZ, nZ:]))
        _check_shooting_structure(self._lin, ocp, self._nz, M, _pattern(lin.sparsity_out(3)))
        n_rows = self._ng - nZ
        self._qps = [DenseCall(ca.conic(f"condensed_rti_qp{rows}", qpsol, {
            "h": ca.Sparsity.dense(self._nv, self._nv), "a": ca.Sparsity.dense(rows, self._nv)}, qp_options))
            for rows in (n_rows, n_rows + self._box.size)]
        self._sparse_qp = DenseCall(ca.conic("uncondensed_rti_qp", sparse_qpsol, {
            "h": hess.sparsity_out(0), "a": lin.sparsity_out(3)},
            {"error_on_fail": False} if sparse_qp_options is None else sparse_qp_options))
        self._out = {name: self._qps[0]._f.index_out(name) for name in ("x", "lam_a", "lam_x")}
        self._stats: dict[str, Any] = {}

    @staticmethod
    def _constant_hessian(hess: Any) -> np.ndarray | None:
        """``hess`` as a matrix when its pattern shows no dependence on ``x`` or ``p`` (else None)."""
        if not all(hess.sparsity_jac(i, 0).nnz() == 0 for i in (0, 1)):
            return None
        args = [np.zeros(hess.sparsity_in(i).shape) for i in range(hess.n_in())]
        args[2] = np.ones(hess.sparsity_in(2).shape)         # lam_f = 1
        return np.asarray(hess(*args).full())

    # ------------------------------------------------------------------ calls
    def stats(self) -> dict[str, Any]:
        """Of the last call: ``return_status``, ``success``, ``iter_count``; ``box_rows``,
        ``uncondensed`` and ``qp_unsolved``, whether a step needed the states' box in its QP,
        the uncondensed QP, or took the answer of a QP its solver did not solve."""
        return dict(self._stats)

    def __call__(self, *, x0: Any, p: Any, lbx: Any, ubx: Any, lbg: Any, ubg: Any, lam_g0: Any = None,
                 lam_x0: Any = None) -> dict[str, Any]:
        """SQP steps from ``x0`` (the multipliers' guesses are not needed: the Hessian does
        not depend on them); ``{"x", "f", "lam_g", "lam_x"}`` as ``nlpsol`` returns them."""
        x = np.asarray(x0, dtype=float).ravel().copy()
        p = np.asarray(p, dtype=float).ravel()
        bounds = tuple(np.asarray(b, dtype=float).ravel() for b in (lbx, ubx, lbg, ubg))
        self._stats = {"return_status": RTI_STATUS, "success": False, "iter_count": 0, "box_rows": False,
                       "uncondensed": False, "qp_unsolved": False}
        lam_g, lam_x, f = np.zeros(self._ng), np.zeros(x.size), np.nan
        for _ in range(self._iterations):
            step = self._step(x, p, *bounds)
            if step is None:
                return {"x": x, "f": f, "lam_g": lam_g, "lam_x": lam_x}
            dx, f, lam_g, lam_x = step
            x = x + dx
            self._stats["iter_count"] += 1
        self._stats["success"] = True
        return {"x": x, "f": f, "lam_g": lam_g, "lam_x": lam_x}

    def _forward(self, J: np.ndarray, R: np.ndarray) -> np.ndarray:
        """``J_Z⁻¹ R`` by block forward substitution (``J_Z``: module docstring)."""
        nz = self._nz
        X = np.empty_like(R)
        X[:nz] = R[:nz]
        for k in range(self._M):
            a, b = k * nz, (k + 1) * nz
            X[b:b + nz] = J[b:b + nz, a:b] @ X[a:b] - R[b:b + nz]
        return X

    def _backward(self, J: np.ndarray, r: np.ndarray) -> np.ndarray:
        """``J_Z⁻ᵀ r`` by block backward substitution."""
        nz, M = self._nz, self._M
        lam = np.empty_like(r)
        lam[M * nz:] = -r[M * nz:]
        for k in range(M - 1, -1, -1):
            a, b = k * nz, (k + 1) * nz
            ak = J[b:b + nz, a:b].T @ lam[b:b + nz]
            lam[a:b] = ak - r[a:b] if k else r[a:b] - ak
        return lam

    def _step(self, x: np.ndarray, p: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, lbg: np.ndarray,
              ubg: np.ndarray) -> tuple[np.ndarray, float, np.ndarray, np.ndarray] | None:
        """One Gauss-Newton step: (Δx, the cost at x + Δx, λ_g, λ_x), or None (the status says
        why) when the QP fails."""
        nZ, nz, box = self._nZ, self._nz, self._box
        f0, gf, g, J = self._lin(x, p)
        gf, g = gf.ravel(), g.ravel()
        z_new = x[:nz] - g[:nz]                                   # the fixed initial state
        if np.any(z_new < lbx[:nz]) or np.any(z_new > ubx[:nz]):
            self._stats["return_status"] = "QP failed: the initial state is outside the states' box"
            return None
        H = self._hess_fixed if self._hess is None else self._hess(x, p, 1.0, np.zeros(self._ng))[0]
        TZt = self._forward(J, np.column_stack([J[:nZ, nZ:], g[:nZ]]))
        TZ, tZ = -TZt[:, :-1], -TZt[:, -1]
        HZZ = H[:nZ, :nZ]
        Hc = TZ.T @ (HZZ @ TZ) + H[nZ:, nZ:]
        gc = TZ.T @ (HZZ @ tZ + gf[:nZ]) + gf[nZ:]
        if self._cross:
            HZv = H[:nZ, nZ:]
            Hc = Hc + TZ.T @ HZv + HZv.T @ TZ
            gc = gc + HZv.T @ tZ
        d = np.diag(Hc)
        if not d.min() > 0.0 or d.max() > _CONDITION_LIMIT * d.min():
            self._stats["uncondensed"] = True
            return self._uncondensed(x, f0, gf, g, J, H, lbx, ubx, lbg, ubg)
        JiZ = J[nZ:, :nZ]
        Ai = JiZ @ TZ + J[nZ:, nZ:]
        gi = g[nZ:] + JiZ @ tZ
        qv = dict(h=Hc, g=gc, lbx=lbx[nZ:] - x[nZ:], ubx=ubx[nZ:] - x[nZ:])
        out = self._solve(self._qps[0], dict(qv, a=Ai, lba=lbg[nZ:] - gi, uba=ubg[nZ:] - gi))
        if out is None:
            return self._infeasible(x, f0, gf, g, J, H, lbx, ubx, lbg, ubg)
        dZ = TZ @ out[0] + tZ
        xb = x[box] + dZ[box]
        if np.any(xb < lbx[box] - _BOX_TOL) or np.any(xb > ubx[box] + _BOX_TOL):
            self._stats["box_rows"] = True
            shift = x[box] + tZ[box]
            out = self._solve(self._qps[1], dict(qv, a=np.vstack([Ai, TZ[box]]),
                                                 lba=np.concatenate([lbg[nZ:] - gi, lbx[box] - shift]),
                                                 uba=np.concatenate([ubg[nZ:] - gi, ubx[box] - shift])))
            if out is None:
                return self._infeasible(x, f0, gf, g, J, H, lbx, ubx, lbg, ubg)
            dZ = TZ @ out[0] + tZ
        return self._expand(x, f0, gf, J, H, dZ, *out)

    def _solve(self, qp: DenseCall, args: dict,
               unsuccessful: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """A QP: (its step, λ_a, λ_x), or None with the status set; ``unsuccessful``: also
        the answer of a QP the solver did not solve, when finite (``sqpmethod``'s rule)."""
        try:
            out = qp(**args)
            qstats = qp.stats()
        except RuntimeError as exc:
            self._stats["return_status"] = f"QP error: {exc}"
            return None
        step, la, lv = (out[self._out[k]].ravel() for k in ("x", "lam_a", "lam_x"))
        if not qstats.get("success", False):
            self._stats["return_status"] = f"QP failed: {qstats.get('return_status', 'unknown')}"
            if not (unsuccessful and all(np.all(np.isfinite(a)) for a in (step, la, lv))):
                return None
            self._stats["qp_unsolved"] = True
        return step, la, lv

    def _infeasible(self, x: np.ndarray, f0: np.ndarray, gf: np.ndarray, g: np.ndarray, J: np.ndarray,
                    H: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, lbg: np.ndarray,
                    ubg: np.ndarray) -> tuple[np.ndarray, float, np.ndarray, np.ndarray] | None:
        """After the dense solver failed: the uncondensed QP's answer if its solver solved it
        (or, with ``accept_unsolved``, any finite answer, as ``sqpmethod`` takes it), else None:
        a QP with no solution (hard stroke limits the linearisation cannot meet) fails the step."""
        status = self._stats["return_status"]
        self._stats["uncondensed"] = True
        step = self._uncondensed(x, f0, gf, g, J, H, lbx, ubx, lbg, ubg, unsuccessful=self._accept_unsolved)
        if step is not None:
            self._stats["return_status"] = RTI_STATUS
        elif self._stats["return_status"] == RTI_STATUS:
            self._stats["return_status"] = status
        return step

    def _uncondensed(self, x: np.ndarray, f0: np.ndarray, gf: np.ndarray, g: np.ndarray, J: np.ndarray,
                     H: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, lbg: np.ndarray, ubg: np.ndarray,
                     unsuccessful: bool = False) -> tuple[np.ndarray, float, np.ndarray, np.ndarray] | None:
        """The step from the uncondensed QP (``sqpmethod``'s), for an ill-conditioned condensed
        one or one the dense solver could not solve (``unsuccessful``: :meth:`_solve`)."""
        out = self._solve(self._sparse_qp, dict(h=H, g=gf, a=J, lba=lbg - g, uba=ubg - g, lbx=lbx - x,
                                                ubx=ubx - x), unsuccessful)
        if out is None:
            return None
        dx, lam_g, lam_x = out
        return dx, self._cost(f0, gf, H, dx), lam_g, lam_x

    def _cost(self, f0: np.ndarray, gf: np.ndarray, H: np.ndarray, dx: np.ndarray) -> float:
        """The cost at ``x + dx`` (quadratic in ``x``: exact, the Levenberg-Marquardt term removed)."""
        return float(f0[0, 0] + gf @ dx + 0.5 * dx @ (H @ dx) - 0.5 * self._reg * dx @ dx)

    def _expand(self, x: np.ndarray, f0: np.ndarray, gf: np.ndarray, J: np.ndarray, H: np.ndarray,
                dZ: np.ndarray, dv: np.ndarray, la: np.ndarray,
                lv: np.ndarray) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
        """The full step and multipliers from the condensed QP's solution (module docstring, 3)."""
        nZ, box = self._nZ, self._box
        n_rows = self._ng - nZ
        dx = np.concatenate([dZ, dv])
        lam_g, lam_x = np.zeros(self._ng), np.zeros(x.size)
        lam_g[nZ:], lam_x[nZ:] = la[:n_rows], lv
        if la.size > n_rows:
            lam_x[box] = la[n_rows:]
        resid = H[:nZ] @ dx + gf[:nZ] + J[nZ:, :nZ].T @ lam_g[nZ:] + lam_x[:nZ]   # the states' stationarity
        lam_g[:nZ] = self._backward(J, -resid)
        return dx, self._cost(f0, gf, H, dx), lam_g, lam_x
