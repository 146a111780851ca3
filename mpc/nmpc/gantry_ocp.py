r"""The optimal control problem of :class:`mpc.nmpc.gantry.GantryNMPC` as a CasADi NLP.

The one-axis OCP of :mod:`.ocp` (multiple shooting, RK4, move blocking, the cost shape of
DMC, paper eq 20) with vectors: the gantry's state z (:mod:`.gantry_model`), one command per
axis, the per-axis voltage, slew and (soft) stroke limits of :class:`mpc.constraints.Constraints`
and its joint limits ``lower <= A u_k <= upper`` at every interval. The tracking term of node k
is ``block · e_kᵀ W_k e_k`` with ``e_k = y_k − w_k`` (mm) and ``W_k`` the node's block of the
contour weight of :func:`mpc.contour_error.contour_weights` (the error normal
to the path weighted apart from the lag along it), a parameter of the NLP: the cost stays
quadratic in the decision variables, its Gauss-Newton Hessian a function of the parameters only
(:func:`.ocp.gauss_newton_hessian`).

Decision vector ``x = (vec Z, vec U, vec S)``: states ``z_0..z_M`` (nz per node), commands
``u_0..u_{M-1}`` (one per axis per interval, interval by interval), slacks of the soft stroke
limits (one per axis per node). Parameters ``p = (z0, u_prev, w_1..w_N, W_1..W_M)`` (setpoints
sample by sample, ny per sample; each ``W_k`` its ny² entries). Constraints ``g = (z_0 − z0,
gaps, Δu, [A u], [y + s, y − s])``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..constraints import Constraints
from .gantry_model import SmoothGantryModel
from .ocp import OCP, _stage_shift

__all__ = ["build_gantry_ocp"]


def _interval(ca: Any, F: Any, nz: int, nu: int, block: int, use_mx: bool | None = None) -> Any:
    """``block`` samples of ``F`` with the commands held: an MX function calling ``F`` when
    ``F`` is one (:meth:`SmoothGantryModel.discretize` with ``nested``) unless ``use_mx`` is
    False, else SX with ``F`` inlined (``F.expand()``)."""
    mx = F.is_a("MXFunction") if use_mx is None else use_mx and F.is_a("MXFunction")
    Sym = ca.MX if mx else ca.SX
    F = F if mx or not F.is_a("MXFunction") else F.expand()
    z, u = Sym.sym("z", nz), Sym.sym("u", nu)
    zk = z
    for _ in range(block):
        zk = F(zk, u)
    return ca.Function("F_block", [z, u], [zk], ["z", "u"], ["z_next"])


def interval_simulation(ca: Any, F: Any, model: SmoothGantryModel, block: int, nodes: int) -> Any:
    """The warm start's forward simulation: ``sim(z0, U) -> Z`` over ``nodes`` intervals,
    ``U`` of shape ``(nu, nodes)``, ``Z`` ``(nz, nodes)``."""
    return _interval(ca, F, model.nz, model.n_axes, block).mapaccum("sim", nodes)


def _stacked(c: Constraints, name: str, n: int, M: int) -> np.ndarray:
    """A per-axis limit repeated interval by interval (the layout of ``vec``)."""
    return np.tile(c.vector(name, n), M)


def build_gantry_ocp(ca: Any, F: Any, model: SmoothGantryModel, N: int, c: Constraints, lam: np.ndarray,
                     use_mx: bool, block: int = 1) -> OCP:
    """Build the NLP, its bounds and the warm-start shifts (module docstring).

    Parameters
    ----------
    ca : module
        The ``casadi`` module.
    F : casadi.Function
        One sample, ``F(z, u) -> z+`` (:meth:`SmoothGantryModel.discretize`).
    model : SmoothGantryModel
        The gantry's model.
    N : int
        Horizon, samples.
    c : Constraints
        Limits (per axis or scalar; soft stroke limits; optional joint limits).
    lam : numpy.ndarray, shape (nu,)
        Move weight of each axis (V⁻²).
    use_mx : bool
        MX graph with the interval function mapped (for the JIT) instead of SX.
    block : int, optional
        Samples per shooting interval, a divisor of ``N``. Default 1.

    Returns
    -------
    OCP
        With ``iU`` of shape ``(M, nu)``: the commands of interval k at ``x[iU[k]]``.
    """
    n, nz, M = model.n_axes, model.nz, N // block
    soft = c.has_y_limits
    Sym = ca.MX if use_mx else ca.SX
    Z, U = Sym.sym("Z", nz, M + 1), Sym.sym("U", n, M)
    S = Sym.sym("S", n, M) if soft else Sym(0, 1)
    z0, u_prev, w, Wp = Sym.sym("z0", nz), Sym.sym("u_prev", n), Sym.sym("w", n, N), Sym.sym("W", n * n, M)
    Fb = _interval(ca, F, nz, n, block, use_mx)
    Znext = (Fb.map(M, "serial") if use_mx else Fb.map(M))(Z[:, :M], U)
    du = U - ca.horzcat(u_prev, U[:, :M - 1])
    y = model.output_mm(Z[:, 1:])                    # (n, M): the positions at the nodes, mm
    E = y - w[:, block - 1::block]
    J = 0
    for k in range(M):
        J = J + block * ca.bilin(ca.reshape(Wp[:, k], n, n), E[:, k], E[:, k])
    J = J + ca.sumsqr(ca.diag(np.sqrt(lam)) @ du)
    g = [Z[:, 0] - z0, ca.vec(Znext - Z[:, 1:]), ca.vec(du)]
    nx_dyn = nz * (M + 1)
    lbg = [np.zeros(nx_dyn), _stacked(c, "du_min", n, M)]
    ubg = [np.zeros(nx_dyn), _stacked(c, "du_max", n, M)]
    gshift = [_stage_shift(M + 1, nz), nx_dyn + _stage_shift(M, n)]
    off = nx_dyn + n * M
    if c.joint is not None:
        A = c.joint.A
        g.append(ca.vec(ca.DM(A) @ U))
        lbg.append(np.tile(c.joint.lower, M))
        ubg.append(np.tile(c.joint.upper, M))
        gshift.append(off + _stage_shift(M, A.shape[0]))
        off += A.shape[0] * M
    if soft:
        J = J + block * (c.slack_l1 * ca.sum1(ca.vec(S)) + c.slack_l2 * ca.sumsqr(S))
        g += [ca.vec(y + S), ca.vec(y - S)]
        lbg += [_stacked(c, "y_min", n, M), np.full(n * M, -np.inf)]
        ubg += [np.full(n * M, np.inf), _stacked(c, "y_max", n, M)]
        gshift += [off + _stage_shift(M, n), off + n * M + _stage_shift(M, n)]
    x = ca.vertcat(ca.vec(Z), ca.vec(U), ca.vec(S))
    p = ca.vertcat(z0, u_prev, ca.vec(w), ca.vec(Wp))
    nw = x.shape[0]
    iU = nx_dyn + np.arange(n * M).reshape(M, n)
    lbx, ubx = np.full(nw, -np.inf), np.full(nw, np.inf)
    lbx[iU], ubx[iU] = c.vector("u_min", n), c.vector("u_max", n)
    lbx[:nx_dyn], ubx[:nx_dyn] = model.state_box(M + 1)
    wshift = [_stage_shift(M + 1, nz), nx_dyn + _stage_shift(M, n)]
    if soft:
        lbx[nx_dyn + n * M:] = 0.0
        wshift.append(nx_dyn + n * M + _stage_shift(M, n))
    return OCP(nlp={"x": x, "p": p, "f": J, "g": ca.vertcat(*g)}, lbg=np.concatenate(lbg), ubg=np.concatenate(ubg),
               lbx=lbx, ubx=ubx, iU=iU, nZ=nx_dyn, soft=soft, wshift=np.concatenate(wshift),
               gshift=np.concatenate(gshift), block=block)
