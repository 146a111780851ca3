"""GantryNMPC: its model against the simulator, N = 1 against the one-axis NMPC, hard limits on
fuzzed references and starts, the closed loop on the circle, bad arguments.

Every controller is built with ``jit=False`` (the JIT compiles for minutes) and short horizons."""

import numpy as np
import pytest

from plant import CylinderParams, PneumaticCylinder, PneumaticGantry, SupplyParams

from mpc import CircleReference, Constraints, Controller, run_closed_loop
from mpc.constraints import supply_limit
from mpc.errors import MPCTypeError, MPCValueError
from mpc.nmpc import NonlinearMPC, Smoothing
from mpc.nmpc.gantry import GantryNMPC, GantryStateFeedback
from mpc.nmpc.gantry_model import SmoothGantryModel

AXES = [CylinderParams(), CylinderParams(M=1.0)]
MOUNT = [None, 0]


def _gantry(x0=(0.30, 0.25)):
    g = PneumaticGantry(AXES, carried_by=MOUNT, supply=SupplyParams())
    g.reset(np.asarray(x0))
    return g


@pytest.fixture(scope="module")
def model():
    return SmoothGantryModel(AXES, MOUNT, SupplyParams())


@pytest.mark.parametrize("smoothing, tol_mm", [(Smoothing(), 0.03), (None, 0.15)], ids=["one-axis", "default"])
def test_model_one_sample_prediction_matches_the_simulator(smoothing, tol_mm):
    # the simulator (Karnopp friction, compiled RK4) is the independent answer; the axes move
    # (the smooth Coulomb friction is the model's only difference while sliding: the gantry's
    # default, softer below 0.06 m/s, leaves a larger error after each random command)
    model = SmoothGantryModel(AXES, MOUNT, SupplyParams(), smoothing)
    F = model.discretize(0.01, 4)
    g = _gantry()
    rng = np.random.default_rng(3)
    worst = np.zeros(3)
    for k in range(40):
        u = np.array([6.5, 3.8]) + (rng.uniform(-1.0, 1.0, 2) if k >= 20 else 0.0)
        z = model.to_scaled(g.state, g.supply_pressure)
        zn = np.asarray(F(z, u)).ravel()
        g.step(u)
        if k < 20:
            continue           # let the axes start sliding first
        pred = zn[:8].reshape(2, 4) * np.array([0.1, 0.1, 1e5, 1e5])
        worst = np.maximum(worst, [np.max(np.abs(pred[:, 0] - g.state[:, 0])) * 1e3,
                                   np.max(np.abs(pred[:, 2:] / g.state[:, 2:] - 1.0)),
                                   abs(zn[8] * 1e5 / g.supply_pressure - 1.0)])
    assert worst[0] < tol_mm    # mm after one sample
    assert worst[1] < 0.01      # chamber pressures, relative
    assert worst[2] < 0.005     # receiver pressure, relative
    assert model.moving_mass == (3.0, 1.0)  # the carried axis's mass on its carrier


def test_one_axis_gantry_nmpc_gives_the_one_axis_nmpc_commands():
    p = CylinderParams()
    c = Constraints(u_min=0.0, u_max=10.0, du_max=0.5, y_min=0.0, y_max=500.0)
    one = NonlinearMPC(p, horizon=6, constraints=c, estimator=None, jit=False)
    many = GantryNMPC([p], supply=SupplyParams.constant(p.P_supply), horizon=6, constraints=c, jit=False,
                      smoothing=Smoothing())         # the one-axis model's (the gantry's default is softer)
    cyl = PneumaticCylinder(p, x0=0.2)
    w = 200.0 + 40.0 * np.sin(np.arange(1, 40) * 0.05)
    for k in range(10):
        state = cyl.state
        u1 = one.step_state(state, w[k:k + 6])
        u2 = many.step_state(np.asarray(state).reshape(1, 4), w[k:k + 6, None])
        assert u2.shape == (1,)
        assert abs(u1 - u2[0]) < 1e-5, (k, u1, u2)
        cyl.step(u1, 0.01)
    assert one.counters.failures == many.counters.failures == 0


LIMITS = Constraints(u_min=[1.0, 2.0], u_max=[9.0, 7.5], du_max=[0.3, 0.6], y_min=[20, 20], y_max=[480, 480],
                     joint=supply_limit(3.5))
"""Per-axis command and slew limits and the total valve opening of the supply (joint)."""


@pytest.fixture(scope="module")
def nmpc(model):
    """One controller of the default limits, shared (its construction is the slow part)."""
    return GantryNMPC(model=model, horizon=6, contour_weight=3.0, jit=False)


def test_every_hard_limit_holds_on_fuzzed_references_and_starts(model):
    ctl = GantryNMPC(model=model, horizon=6, constraints=LIMITS, lam=1.0, contour_weight=3.0, jit=False)
    lo, hi = LIMITS.vector("u_min", 2), LIMITS.vector("u_max", 2)
    dlo, dhi = LIMITS.vector("du_min", 2), LIMITS.vector("du_max", 2)
    rng = np.random.default_rng(11)
    hits = 0
    for case in range(4):
        g = _gantry(rng.uniform(0.0, 0.5, 2))
        # setpoints anywhere, beyond the stroke too, moving or not; starts anywhere in the ranges
        w0, vel = rng.uniform(-200.0, 700.0, 2), rng.uniform(-3.0, 3.0, 2)
        u0 = np.clip(5.0 + rng.uniform(-1.7, 1.7, 2), lo, hi)
        ctl.reset(u0 if LIMITS.joint.violation(u0) == 0.0 else None)
        u_prev = ctl.u_prev.copy()
        for k in range(4):
            w = w0 + vel * np.arange(k + 1, k + 7)[:, None]
            u = ctl.step_state(g.state, w, g.supply_pressure)
            assert np.all(np.isfinite(u))
            assert np.all(u >= lo - 1e-9) and np.all(u <= hi + 1e-9)
            assert np.all(u - u_prev >= dlo - 1e-9) and np.all(u - u_prev <= dhi + 1e-9)
            assert LIMITS.joint.violation(u) <= 1e-9
            hits += int(np.any(np.isclose(np.abs(u - u_prev), np.abs(np.where(u > u_prev, dhi, dlo)))))
            g.step(u)
            u_prev = u
    assert hits > 0               # the slew limits were reached: the fuzz was not idle


def test_closed_loop_on_the_circle_with_preview_and_state_feedback(nmpc):
    g = _gantry()
    nmpc.estimator = g
    nmpc.reset()
    assert isinstance(nmpc, Controller) and isinstance(nmpc.estimator, GantryStateFeedback)
    tr = run_closed_loop(nmpc, g, CircleReference(center=(250, 250), diameter=100, period=2.0), duration=0.3)
    m = tr.metrics()
    assert m.u_violations == m.du_violations == m.y_violations == 0
    assert nmpc.counters.failures == 0 and nmpc.counters.steps == 30
    # it follows the path from its start point
    assert np.max(np.abs(tr.y - tr.w)[10:]) < 5.0


def test_bad_arguments_raise_clear_errors(model):
    with pytest.raises(MPCValueError, match="contour_weight"):
        GantryNMPC(model=model, contour_weight=0.5, jit=False)
    with pytest.raises(MPCValueError, match="q must be"):
        GantryNMPC(model=model, q=[1.0, -1.0], jit=False)
    with pytest.raises(MPCValueError, match="for 2 axes"):
        GantryNMPC(model=model, constraints=Constraints(u_min=[0, 0, 0], u_max=[10, 10, 10]), jit=False)
    with pytest.raises(MPCValueError, match="soft_output"):
        GantryNMPC(model=model, constraints=Constraints(u_min=0, u_max=10, y_min=0, y_max=500, soft_output=False))
    with pytest.raises(MPCValueError, match="u0"):
        GantryNMPC(model=model, u0=[5.0, 11.0], jit=False)
    with pytest.raises(MPCTypeError, match="model"):
        GantryNMPC(model=object(), jit=False)
    with pytest.raises(TypeError, match="CylinderParams"):    # the bench's own check (PlantTypeError)
        GantryNMPC(params=[CylinderParams(), "Y"], jit=False)
    with pytest.raises(MPCTypeError, match="supply_pressure"):
        GantryNMPC(model=model, estimator=PneumaticCylinder(CylinderParams()), jit=False)


def test_bad_step_arguments_leave_the_controller_unchanged(nmpc):
    ctl = nmpc
    ctl.estimator = None
    ctl.reset()
    g = _gantry()
    with pytest.raises(MPCValueError, match="shape"):
        ctl.step_state(g.state, np.zeros((9, 2)), g.supply_pressure)
    with pytest.raises(MPCValueError, match="finite"):
        ctl.step_state(g.state, [np.nan, 250.0], g.supply_pressure)
    with pytest.raises(MPCValueError, match="not mm"):
        ctl.step_state(g.state * np.array([1000.0, 1, 1, 1]), [250.0, 250.0], g.supply_pressure)
    with pytest.raises(MPCValueError, match="receiver"):
        ctl.step_state(g.state, [250.0, 250.0])
    with pytest.raises(MPCValueError, match="estimator"):
        ctl.step([300.0, 250.0], [250.0, 250.0])
    with pytest.raises(MPCValueError, match="within"):
        ctl.set_applied([5.0, -1.0])
    assert ctl.counters.steps == 0 and np.array_equal(ctl.u_prev, [5.0, 5.0])
