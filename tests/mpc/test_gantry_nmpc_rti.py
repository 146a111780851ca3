"""The gantry NMPC's condensed real-time iteration (``mpc.nmpc.condensed_rti``) against CasADi's
``sqpmethod`` doing the same Gauss-Newton step on the uncondensed QP (the independent answer),
with the slew, joint and stroke limits active and not."""

import casadi as ca
import numpy as np
import pytest

from plant import CylinderParams, PneumaticGantry, SupplyParams

from mpc import Constraints
from mpc.constraints import supply_limit
from mpc.nmpc.gantry import GantryNMPC
from mpc.nmpc.gantry_model import SmoothGantryModel
from mpc.nmpc.condensed_rti import CondensedRTI

AXES = [CylinderParams(), CylinderParams(M=1.0)]
LIMITS = Constraints(u_min=[1.0, 2.0], u_max=[9.0, 7.5], du_max=[0.3, 0.6], y_min=[20, 20], y_max=[480, 480],
                     joint=supply_limit(3.5))


@pytest.fixture(scope="module")
def ctl():
    model = SmoothGantryModel(AXES, [None, 0], SupplyParams())
    return GantryNMPC(model=model, horizon=6, constraints=LIMITS, lam=1.0, contour_weight=3.0, jit=False)


def _problem(ctl, rng, w_far):
    g = PneumaticGantry(AXES, carried_by=[None, 0], supply=SupplyParams())
    g.reset(rng.uniform(0.02, 0.48, 2))
    for _ in range(5):
        g.step(np.clip(5.0 + rng.uniform(-1.5, 1.5, 2), [2.0, 2.5], [8.0, 7.0]))
    ctl.reset()
    w = np.tile(rng.uniform(-100.0, 600.0, 2) if w_far else 1e3 * g.state[:, 0] + rng.uniform(-5, 5, 2), (6, 1))
    ctl.step_state(g.state, w, g.supply_pressure)       # the cold start: a converged warm start
    z0 = ctl.model.to_scaled(g.state, g.supply_pressure)
    x0, _, _ = ctl._initial_guess(z0)
    W = np.tile(np.eye(2).ravel(), ctl._ocp.iU.shape[0])
    p = np.concatenate([z0, ctl.u_prev, w.ravel(), W])
    o = ctl._ocp
    return x0, p, {"x0": x0, "p": p, "lbx": o.lbx, "ubx": o.ubx, "lbg": o.lbg, "ubg": o.ubg}


@pytest.mark.parametrize("w_far", [False, True], ids=["near", "far: limits active"])
def test_the_condensed_step_is_sqpmethods_gauss_newton_step(ctl, w_far):
    assert isinstance(ctl._nlp_solver, CondensedRTI)
    sqp = ctl._make_solver(ca, ctl._ocp, "rti", "gauss-newton", 1, None, "qpoases", {})
    rng = np.random.default_rng(5 if w_far else 6)
    active = 0
    for _ in range(3):
        _, _, args = _problem(ctl, rng, w_far)
        mine, ref = ctl._nlp_solver(**args), sqp(**args)
        assert ctl._nlp_solver.stats()["success"]
        xr = np.asarray(ref["x"]).ravel()
        assert np.max(np.abs(mine["x"] - xr)) < 1e-6 * max(1.0, np.max(np.abs(xr)))
        lg = np.asarray(ref["lam_g"]).ravel()
        assert np.max(np.abs(mine["lam_g"] - lg)) < 1e-5 * max(1.0, np.max(np.abs(lg)))
        assert np.max(np.abs(mine["lam_x"] - np.asarray(ref["lam_x"]).ravel())) < 1e-5 * max(1.0, np.max(np.abs(lg)))
        o = ctl._ocp                # active rows and bounds: those with a multiplier
        active += int(np.sum(np.abs(lg[o.nZ:]) > 1e-8) + np.sum(np.abs(np.asarray(ref["lam_x"]).ravel()[o.iU]) > 1e-8))
    if w_far:
        assert active > 0          # some inequality rows were at their bounds: the rows were exercised


def test_the_nested_discretisation_is_the_inlined_one():
    model = SmoothGantryModel(AXES, [None, 0], SupplyParams())
    flat, nested = model.discretize(0.01, 4), model.discretize(0.01, 4, nested=True)
    assert nested.is_a("MXFunction") and not flat.is_a("MXFunction")
    rng = np.random.default_rng(2)
    for _ in range(5):
        z = np.concatenate([np.tile([rng.uniform(0.5, 4.5), rng.uniform(-2, 2), 3.0, 2.5], 2), [6.0]])
        u = rng.uniform(2.0, 8.0, 2)
        a, b = np.asarray(flat(z, u)).ravel(), np.asarray(nested(z, u)).ravel()
        assert np.allclose(a, b, rtol=1e-12, atol=1e-12)
        assert not np.allclose(a, z)              # the state moved: the comparison is not idle
    assert np.allclose(np.asarray(nested.expand()(z, u)).ravel(), a, rtol=1e-12, atol=1e-12)


def test_a_budget_of_no_iteration_returns_the_guess(ctl):
    model = ctl.model
    none = GantryNMPC(model=model, horizon=6, constraints=LIMITS, lam=1.0, contour_weight=3.0, jit=False,
                      max_iter=0)
    _, _, args = _problem(ctl, np.random.default_rng(8), False)
    sol = none._nlp_solver(**args)
    assert np.array_equal(sol["x"], args["x0"]) and none._nlp_solver.stats()["iter_count"] == 0
