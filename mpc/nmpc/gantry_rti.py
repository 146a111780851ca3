r"""The gantry NMPC's real-time iteration with the shooting states condensed out:
:class:`CondensedRTI`.

One Gauss-Newton SQP step of the NLP of :mod:`.gantry_ocp` (the step of ``sqpmethod`` with a
full step, no line search, the Hessian of :func:`.ocp.gauss_newton_hessian`), computed as:

1. one evaluation of ``lin(x, p) -> (f, ∇f, g, ∂g/∂x)`` at the guess (``sqpmethod`` evaluates
   it a second time at the new iterate, for a convergence test a single iteration never uses);
2. the condensing of the QP: the first ``nZ`` rows of ``g`` (the initial-state row and the
   continuity gaps, equalities) are linear in the step of the states,
   ``J_Z ΔZ + J_r Δr = −g_e``, with ``J_Z`` block lower triangular (identity blocks on its
   diagonal, ``∂F/∂z`` below), so ``ΔZ = T_Z Δr + t_Z`` by forward substitution. Substituted,
   the QP has only the commands and slacks ``r`` (``n·M`` of each against the ``nz·(M+1)``
   states): ``min ½ Δrᵀ TᵀHT Δr + (Tᵀ(H t + ∇f))ᵀ Δr`` over the remaining rows of ``g`` and
   the states' box (rows in ``r``), a dense QP solved by a CasADi conic plugin;
3. the multipliers of the full QP recovered (those of the equality rows from the stationarity
   of the states' part, by backward substitution with ``J_Zᵀ``).

The step equals the uncondensed QP's (the same QP, its states eliminated exactly); the test
suite compares it with ``sqpmethod``'s.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.linalg import solve_triangular

from .ocp import OCP

__all__ = ["CondensedRTI", "DenseCall", "linearisation"]

RTI_STATUS = "Maximum_Iterations_Exceeded"
"""Status of a step taken (``sqpmethod``'s after its one iteration, which the NMPC accepts)."""


def linearisation(ca: Any, ocp: OCP) -> Any:
    """``nlp_jac_fg(x, p) -> (f, grad_f_x, g, jac_g_x)`` of the OCP (what ``sqpmethod`` names so).

    Parameters
    ----------
    ca : module
        The ``casadi`` module.
    ocp : OCP
        The problem.
    """
    x, p, f, g = ocp.nlp["x"], ocp.nlp["p"], ocp.nlp["f"], ocp.nlp["g"]
    return ca.Function("nlp_jac_fg", [x, p], [f, ca.gradient(f, x), g, ca.jacobian(g, x)],
                       ["x", "p"], ["f", "grad_f_x", "g", "jac_g_x"])


class DenseCall:
    """``f`` evaluated through CasADi's zero-copy buffers into dense NumPy outputs (a
    ``Function`` call with NumPy arguments converts every output to a ``DM``, and ``DM.full()``
    of a sparse Jacobian costs as much as a quarter of its evaluation)."""

    def __init__(self, f: Any) -> None:
        self._f = f                                   # kept alive: the buffer refers to it
        self._buf, self._run = f.buffer()
        self._args = [np.zeros(f.sparsity_in(i).nnz()) for i in range(f.n_in())]
        for i, a in enumerate(self._args):
            self._buf.set_arg(i, memoryview(a))
        self._nz = [np.zeros(f.sparsity_out(i).nnz()) for i in range(f.n_out())]
        for i, v in enumerate(self._nz):
            self._buf.set_res(i, memoryview(v))
        self._where = [f.sparsity_out(i).get_triplet() for i in range(f.n_out())]
        self._shape = [f.sparsity_out(i).shape for i in range(f.n_out())]

    def stats(self) -> dict[str, Any]:
        """``f``'s statistics of the last evaluation (a solver's ``success``, ``return_status``)."""
        return dict(self._buf.stats())

    def __call__(self, *args: Any, **named: Any) -> list[np.ndarray]:
        """The dense outputs for dense inputs, given in order or by name (an input not given
        keeps its last value, zero at first)."""
        for a, v in zip(self._args, args):
            a[:] = np.ravel(v, order="F")             # CasADi's nonzeros: column by column
        for name, v in named.items():
            self._args[self._f.index_in(name)][:] = np.ravel(v, order="F")
        self._run()
        out = []
        for v, (r, c), shape in zip(self._nz, self._where, self._shape):
            d = np.zeros(shape)
            d[r, c] = v
            out.append(d)
        return out


class CondensedRTI:
    """Gauss-Newton SQP steps with the states condensed (module docstring), called as a
    CasADi ``nlpsol`` is by :class:`~mpc.nmpc.NonlinearMPC` (keyword arguments, ``stats()``).

    Parameters
    ----------
    ca : module
        The ``casadi`` module.
    ocp : OCP
        The problem (:func:`.gantry_ocp.build_gantry_ocp`): states first in ``x``, the
        equality rows first in ``g``.
    lin : casadi.Function
        :func:`linearisation` of ``ocp`` (compiled or not).
    hess : casadi.Function
        ``(x, p, lam_f, lam_g) -> H``, the full Gauss-Newton Hessian (:func:`.ocp.gauss_newton_hessian`).
    qpsol : str
        CasADi conic plugin of the condensed (dense) QP.
    qp_options : dict
        Its options.
    reg : float
        The Levenberg-Marquardt term in ``hess`` (the cost at the new iterate is the model's
        without it: the cost is quadratic in ``x``).
    iterations : int, optional
        SQP steps per call. Default 1 (the real-time iteration).
    """

    def __init__(self, ca: Any, ocp: OCP, lin: Any, hess: Any, qpsol: str, qp_options: dict, reg: float,
                 iterations: int = 1) -> None:
        self._lin, self._hess, self._reg, self._iterations = DenseCall(lin), DenseCall(hess), reg, iterations
        nZ, nw = ocp.nZ, ocp.lbx.size
        self._nZ, self._nv, self._ng = nZ, nw - nZ, ocp.lbg.size
        self._box = np.flatnonzero(np.isfinite(ocp.lbx[:nZ]) | np.isfinite(ocp.ubx[:nZ]))
        rows = self._ng - nZ + self._box.size
        self._qp_function = ca.conic("gantry_rti_qp", qpsol, {"h": ca.Sparsity.dense(self._nv, self._nv),
                                                               "a": ca.Sparsity.dense(rows, self._nv)}, qp_options)
        self._qp = DenseCall(self._qp_function)
        self._qp_out = {name: self._qp_function.index_out(name) for name in ("x", "lam_a", "lam_x")}
        self._stats: dict[str, Any] = {}

    def stats(self) -> dict[str, Any]:
        """Of the last call: ``return_status``, ``success``, ``iter_count``."""
        return dict(self._stats)

    def __call__(self, *, x0: Any, p: Any, lbx: Any, ubx: Any, lbg: Any, ubg: Any, lam_g0: Any = None,
                 lam_x0: Any = None) -> dict[str, Any]:
        """SQP steps from ``x0`` (the multipliers' guesses are not needed: the Hessian does
        not depend on them); ``{"x", "f", "lam_g", "lam_x"}`` as ``nlpsol`` returns them."""
        x = np.asarray(x0, dtype=float).ravel().copy()
        p = np.asarray(p, dtype=float).ravel()
        self._stats = {"return_status": RTI_STATUS, "success": False, "iter_count": 0}
        lam_g, lam_x, f = np.zeros(self._ng), np.zeros(x.size), np.nan
        for _ in range(self._iterations):
            step = self._step(x, p, np.asarray(lbx, float), np.asarray(ubx, float), np.asarray(lbg, float),
                              np.asarray(ubg, float))
            if step is None:
                return {"x": x, "f": f, "lam_g": lam_g, "lam_x": lam_x}
            dx, f, lam_g, lam_x = step
            x = x + dx
            self._stats["iter_count"] += 1
        self._stats["success"] = True
        return {"x": x, "f": f, "lam_g": lam_g, "lam_x": lam_x}

    def _step(self, x: np.ndarray, p: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, lbg: np.ndarray,
              ubg: np.ndarray) -> tuple[np.ndarray, float, np.ndarray, np.ndarray] | None:
        """One condensed Gauss-Newton step: (Δx, the cost at x + Δx, λ_g, λ_x), or None
        (the status says why) when the QP fails."""
        nZ, box = self._nZ, self._box
        f0, gf, g, J = self._lin(x, p)
        gf, g = gf.ravel(), g.ravel()
        H = self._hess(x, p, 1.0, np.zeros(self._ng))[0]
        Jz = J[:nZ, :nZ]
        TZ = -solve_triangular(Jz, np.column_stack([J[:nZ, nZ:], g[:nZ]]), lower=True, check_finite=False)
        T = np.vstack([TZ[:, :-1], np.eye(self._nv)])
        t = np.concatenate([TZ[:, -1], np.zeros(self._nv)])
        Ji = J[nZ:]
        A = np.vstack([Ji @ T, T[box]])
        shift = np.concatenate([g[nZ:] + Ji @ t, x[box] + t[box]])
        lo = np.concatenate([lbg[nZ:], lbx[box]]) - shift
        hi = np.concatenate([ubg[nZ:], ubx[box]]) - shift
        Ht = H @ t + gf
        try:
            out = self._qp(h=T.T @ H @ T, g=T.T @ Ht, a=A, lba=lo, uba=hi, lbx=lbx[nZ:] - x[nZ:],
                           ubx=ubx[nZ:] - x[nZ:])
            qstats = self._qp.stats()
        except RuntimeError as exc:
            self._stats["return_status"] = f"QP error: {exc}"
            return None
        if not qstats.get("success", False):
            self._stats["return_status"] = f"QP failed: {qstats.get('return_status', 'unknown')}"
            return None
        dv, la, lv = (out[self._qp_out[k]].ravel() for k in ("x", "lam_a", "lam_x"))
        dx = T @ dv + t
        lam_g, lam_x = np.zeros(self._ng), np.zeros(x.size)
        lam_g[nZ:], lam_x[nZ:] = la[:Ji.shape[0]], lv
        lam_x[box] = la[Ji.shape[0]:]
        resid = H @ dx + gf + Ji.T @ lam_g[nZ:] + lam_x        # stationarity without the equality rows
        lam_g[:nZ] = -solve_triangular(Jz, resid[:nZ], trans="T", lower=True, check_finite=False)
        cost = float(f0[0, 0] + gf @ dx + 0.5 * dx @ (H @ dx) - 0.5 * self._reg * dx @ dx)
        return dx, cost, lam_g, lam_x
