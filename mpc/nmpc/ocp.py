"""The optimal control problem of :class:`mpc.nmpc.NonlinearMPC` as a CasADi NLP.

Multiple shooting over ``N`` samples in the cost shape of DMC (paper eq 20) with the limits
of :class:`mpc.constraints.Constraints` (the formulas are in :mod:`mpc.nmpc.nmpc`). This
module only builds: the NLP expression, its bounds, the index sets of the commands and the
shift permutations of the warm start, and the constant Gauss-Newton Hessian. It holds no
solver and no state.

Move blocking: the ``N`` samples are ``M = N / block`` shooting intervals of ``block``
samples each, the command held over an interval (``block = 1``: one interval per sample).
The dynamics are integrated sample by sample (RK4, ``substeps`` per sample); the cost and
the stroke limits see the positions at the nodes, every ``block`` samples (the tracking
weight multiplied by ``block``, the setpoints ``w_block, w_2·block, ...``), so the cost stays
quadratic in the decision variables and its Gauss-Newton Hessian constant. The QP has
about ``1/block`` of the variables and rows of one interval per sample.

Decision vector ``x = (vec Z, U, S)``: the scaled states ``z_0..z_M`` at the nodes (4 per
node), the commands ``u_0..u_{M-1}`` of the intervals and, with soft stroke limits, the
slacks ``s_1..s_M`` of the nodes. Parameter vector ``p = (z0, u_prev, w_1..w_N, F_d)``.
Constraint vector ``g = (z_0 − z0, gaps of the dynamics, Δu, [y + s, y − s] or [y])``. Every Δu, between intervals too, is bounded by the
slew limit per sample: the plan brakes more slowly than the bench can, which errs on the
safe side with soft stroke limits (and is why hard ones get ``block = 1`` by default).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..constraints import Constraints
from .model import STATE_SCALE, SmoothCylinderModel

__all__ = ["OCP", "block_function", "build_ocp", "gauss_newton_hessian", "state_box"]

NZ = 4
"""Number of (scaled) model states per shooting node."""


@dataclass(frozen=True)
class OCP:
    """The NLP of one NMPC and what the controller needs to call a solver on it.

    Parameters
    ----------
    nlp : dict
        CasADi NLP ``{"x", "p", "f", "g"}``.
    lbg, ubg : numpy.ndarray
        Bounds of ``g``.
    lbx, ubx : numpy.ndarray
        Bounds of ``x``: the command range, the physical state box (:func:`state_box`),
        slacks >= 0.
    iU : numpy.ndarray
        Indices of the commands in ``x``.
    nZ : int
        Number of shooting-state entries, ``4 (N + 1)``.
    soft : bool
        Whether the stroke limits are soft (slack variables present).
    wshift, gshift : numpy.ndarray
        Permutations of ``x`` and ``g`` (and their multipliers) that shift the stages by one
        interval, the last stage repeated (warm start; with ``block > 1`` the controller
        shifts once every ``block`` samples and keeps the plan as it is in between).
    block : int
        Samples per shooting interval (move blocking).
    """

    nlp: dict
    lbg: np.ndarray
    ubg: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    iU: np.ndarray
    nZ: int
    soft: bool
    wshift: np.ndarray
    gshift: np.ndarray
    block: int = 1

    @property
    def nodes(self) -> int:
        """Shooting intervals M (commands in ``x``)."""
        return int(self.iU.size)


def block_function(ca: Any, F: Any, block: int) -> Any:
    """One shooting interval: ``block`` samples of ``F`` with the command held.

    Parameters
    ----------
    ca : module
        The ``casadi`` module.
    F : casadi.Function
        One sample, ``F(z, u, F_d) -> z+``.
    block : int
        Samples per interval, >= 1.

    Returns
    -------
    casadi.Function
        ``F_block(z, u, F_d) -> z after the interval``.
    """
    z, u, d = ca.SX.sym("z", NZ), ca.SX.sym("u"), ca.SX.sym("F_d")
    zk = z
    for _ in range(block):
        zk = F(zk, u, d)
    return ca.Function("F_block", [z, u, d], [zk], ["z", "u", "F_d"], ["z_next"])


def _expressions(ca: Any, F: Any, model: SmoothCylinderModel, N: int, c: Constraints,
                 q_y: float, lam: float, use_mx: bool, block: int = 1) -> tuple[Any, Any, Any, list, list, list]:
    """Symbols, cost and constraint blocks (with their bounds) of the multiple-shooting OCP."""
    soft = c.has_y_limits and c.soft_output
    M = N // block
    Sym = ca.MX if use_mx else ca.SX
    Z = Sym.sym("Z", NZ, M + 1)
    U = Sym.sym("U", M)
    S = Sym.sym("S", M) if soft else Sym(0, 1)
    z0, u_prev, w, dist = Sym.sym("z0", NZ), Sym.sym("u_prev"), Sym.sym("w", N), Sym.sym("F_d")
    Fb = block_function(ca, F, block)
    F_map = Fb.map(M, "serial") if use_mx else Fb.map(M)
    Znext = F_map(Z[:, :M], U.T, ca.repmat(dist, 1, M))
    du = U - (ca.vertcat(u_prev, U[:-1]) if M > 1 else u_prev)  # (a 1-long U[:-1] is 1x0)
    y = model.output_mm(Z[:, 1:]).T                 # the positions at the nodes (linear in x)
    w_nodes = w[block - 1::block]
    J = block * q_y * ca.sumsqr(y - w_nodes) + lam * ca.sumsqr(du)
    nx_dyn = NZ * (M + 1)
    g = [Z[:, 0] - z0, ca.vec(Znext - Z[:, 1:]), du]
    lbg = [np.zeros(nx_dyn), np.full(M, c.du_min)]
    ubg = [np.zeros(nx_dyn), np.full(M, c.du_max)]
    if c.has_y_limits:
        lo, hi = np.full(M, c.y_min), np.full(M, c.y_max)
        if soft:
            J = J + block * (c.slack_l1 * ca.sum1(S) + c.slack_l2 * ca.sumsqr(S))
            g += [y + S, y - S]
            lbg += [lo, np.full(M, -np.inf)]
            ubg += [np.full(M, np.inf), hi]
        else:
            g += [y]
            lbg += [lo]
            ubg += [hi]
    x = ca.vertcat(ca.vec(Z), U, S)
    p = ca.vertcat(z0, u_prev, w, dist)
    return x, p, J, g, lbg, ubg


def state_box(params: Any, N: int) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of the scaled shooting states: a physical box far outside normal operation.

    It keeps every iterate where the model is defined (positive chamber volumes and
    pressures): position within half a dead length beyond either end, |v| <= 5 m/s,
    pressures within 0.5 P_atm .. 1.2 P_supply.

    Parameters
    ----------
    params : plant.CylinderParams
        Bench parameters (``x01``, ``x02``, ``L``, ``P_atm``, ``P_supply``).
    N : int
        Horizon; the box is repeated for the N + 1 nodes.

    Returns
    -------
    tuple of numpy.ndarray
        Lower and upper bounds, each of length ``4 (N + 1)``.
    """
    lo = np.array([-0.5 * params.x01, -5.0, 0.5 * params.P_atm, 0.5 * params.P_atm])
    hi = np.array([params.L + 0.5 * params.x02, 5.0, 1.2 * params.P_supply, 1.2 * params.P_supply])
    return np.tile(lo / STATE_SCALE, N + 1), np.tile(hi / STATE_SCALE, N + 1)


def _stage_shift(n_stage: int, width: int) -> np.ndarray:
    """Index map stage k+1 -> stage k of ``n_stage`` blocks of ``width``, last repeated."""
    idx = np.arange(n_stage * width).reshape(n_stage, width)
    src = np.minimum(np.arange(n_stage) + 1, n_stage - 1)
    return idx[src].ravel()


def _shifts(N: int, c: Constraints, soft: bool) -> tuple[np.ndarray, np.ndarray]:
    nx_dyn = NZ * (N + 1)
    wshift = [_stage_shift(N + 1, NZ), nx_dyn + _stage_shift(N, 1)]
    if soft:
        wshift.append(nx_dyn + N + _stage_shift(N, 1))
    gshift = [_stage_shift(N + 1, NZ), nx_dyn + _stage_shift(N, 1)]
    off = nx_dyn + N
    if c.has_y_limits:
        gshift.append(off + _stage_shift(N, 1))
        if soft:
            gshift.append(off + N + _stage_shift(N, 1))
    return np.concatenate(wshift), np.concatenate(gshift)


def build_ocp(ca: Any, F: Any, model: SmoothCylinderModel, params: Any, N: int, c: Constraints,
              q_y: float, lam: float, use_mx: bool, block: int = 1) -> OCP:
    """Build the NLP, its bounds and the warm-start shifts.

    Parameters
    ----------
    ca : module
        The ``casadi`` module.
    F : casadi.Function
        One sample of the model, ``F(z, u, F_d) -> z+`` (:meth:`SmoothCylinderModel.discretize`).
    model : SmoothCylinderModel
        For the output map (position in mm).
    params : plant.CylinderParams
        For the physical state box.
    N : int
        Horizon, samples.
    c : Constraints
        Limits.
    q_y, lam : float
        Weights of the tracking error and of the moves (paper eq 20).
    use_mx : bool
        MX graph with the stage function mapped (small, for the JIT) instead of SX.
    block : int, optional
        Samples per shooting interval (move blocking), a divisor of ``N``. Default 1.

    Returns
    -------
    OCP
    """
    soft = c.has_y_limits and c.soft_output
    M = N // block
    x, p, J, g, lbg, ubg = _expressions(ca, F, model, N, c, q_y, lam, use_mx, block)
    nw, nx_dyn = x.shape[0], NZ * (M + 1)
    iU = np.arange(nx_dyn, nx_dyn + M)
    lbx, ubx = np.full(nw, -np.inf), np.full(nw, np.inf)
    lbx[iU], ubx[iU] = c.u_min, c.u_max
    lbx[:nx_dyn], ubx[:nx_dyn] = state_box(params, M)
    if soft:
        lbx[nx_dyn + M:] = 0.0
    g_all = ca.vertcat(*g)
    wshift, gshift = _shifts(M, c, soft)
    return OCP(nlp={"x": x, "p": p, "f": J, "g": g_all}, lbg=np.concatenate(lbg),
               ubg=np.concatenate(ubg), lbx=lbx, ubx=ubx, iU=iU, nZ=nx_dyn, soft=soft,
               wshift=wshift, gshift=gshift, block=block)


def gauss_newton_hessian(ca: Any, ocp: OCP, reg: float, upper: bool) -> Any:
    """The Gauss-Newton Hessian of the Lagrangian as a CasADi ``hess_lag`` function.

    The objective is quadratic in the decision variables (the position is linear in z), so
    dropping the curvature of the dynamics leaves the constant Hessian of J: exact for the
    cost, positive semidefinite, free to evaluate (a function of the parameters alone where
    the weights are parameters). A small Levenberg-Marquardt term ``reg``
    makes it definite (v, P1, P2 carry no cost).

    Parameters
    ----------
    ca : module
        The ``casadi`` module.
    ocp : OCP
        The problem.
    reg : float
        Levenberg-Marquardt term added to the diagonal.
    upper : bool
        Return the upper triangle only (IPOPT's convention; ``sqpmethod`` takes the full matrix).

    Returns
    -------
    casadi.Function
        ``(x, p, lam_f, lam_g) -> hess_gamma_x_x``.
    """
    x, p, g = ocp.nlp["x"], ocp.nlp["p"], ocp.nlp["g"]
    nw, npar = x.shape[0], p.shape[0]
    xs = ca.SX.sym("w", nw)
    Jfun = ca.Function("J", [x, p], [ocp.nlp["f"]])
    ps = ca.SX.sym("p", npar)
    Hs = ca.hessian(Jfun(xs, ps), xs)[0]
    sig, pm = ca.MX.sym("lam_f"), ca.MX.sym("p", npar)
    if ca.depends_on(Hs, ps):
        # weights that are parameters (the gantry's contour weight): H(p), still free of x
        Hs = Hs + reg * ca.SX.eye(nw)
        Hp = ca.Function("H", [ps], [ca.triu(Hs) if upper else Hs])(pm)
    else:
        H = ca.evalf(Hs) + reg * ca.DM.eye(nw)
        Hp = ca.MX(ca.DM(ca.triu(H) if upper else H))
    return ca.Function(
        "nlp_hess_l",
        [ca.MX.sym("x", nw), pm, sig, ca.MX.sym("lam_g", g.shape[0])],
        [sig * Hp], ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])
