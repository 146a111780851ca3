"""PneumaticGantry: the single cylinder as its N = 1 case, mounting, the shared supply,
the plant protocol and bad input."""

import math

import numpy as np
import pytest

from plant import CylinderParams, PlantTypeError, PlantValueError, PneumaticCylinder, PneumaticGantry, SupplyParams
from plant.protocol import MeasuredPlant, Plant

STICKY = CylinderParams(M=1.3, F_s=110.0, F_c=70.0, B=150.0, L=0.4, resolution=0.01,
                        friction_bumps=((0.2, 0.03, 0.6),))


def _random_commands(seed, n=600, hold=7):
    """Random plateaus over the whole range (end stops and stick-slip both met)."""
    rng = np.random.default_rng(seed)
    return np.repeat(rng.uniform(0.0, 10.0, size=n // hold + 1), hold)[:n]


@pytest.mark.parametrize("params, x0, seed", [(CylinderParams(), 0.25, 3), (STICKY, 0.05, 4),
                                              (CylinderParams(noise_std=0.05), 0.4, 5)])
def test_one_axis_on_a_constant_supply_is_the_single_cylinder(params, x0, seed):
    u = _random_commands(seed)
    cyl = PneumaticCylinder(params, x0=x0, seed=7)
    gantry = PneumaticGantry([params], supply=SupplyParams.constant(params.P_supply), x0=x0, seed=7)
    y_cyl = np.array([cyl.step(v, 0.01) for v in u])
    y_g = np.array([gantry.step([v])[0] for v in u])
    np.testing.assert_allclose(y_g, y_cyl, rtol=0, atol=1e-9)
    np.testing.assert_allclose(gantry.state[0], cyl.state, rtol=1e-12, atol=1e-9)
    assert gantry.supply_pressure == params.P_supply
    assert gantry.saturated_steps[0] == cyl.saturated_steps == 0
    assert np.ptp(y_cyl) > 0.5 * params.L * 1000.0          # the run crossed the stroke


@pytest.mark.parametrize("draw", range(4))
def test_one_axis_matches_the_cylinder_for_random_parameters(draw):
    rng = np.random.default_rng(50 + draw)
    F_s = rng.uniform(20.0, 150.0)
    params = CylinderParams(M=rng.uniform(0.5, 6.0), B=rng.uniform(50.0, 400.0), F_s=F_s,
                            F_c=F_s * rng.uniform(0.5, 1.0), L=rng.uniform(0.2, 0.8),
                            friction_bumps=((rng.uniform(0.05, 0.2), 0.02, rng.uniform(0.0, 1.0)),))
    u = _random_commands(60 + draw, n=300, hold=int(rng.integers(1, 15)))
    cyl = PneumaticCylinder(params, x0=0.1)
    gantry = PneumaticGantry([params], supply=SupplyParams.constant(params.P_supply), x0=0.1)
    np.testing.assert_allclose(gantry.simulate(u[:, None]).y[:, 0], cyl.simulate(u, 0.01).y, rtol=0, atol=1e-9)
    assert gantry.h_max == cyl.h_max


def test_simulate_is_step_row_by_row_and_continues_the_clock():
    U = np.column_stack([_random_commands(1, 300), _random_commands(2, 300)])
    a = PneumaticGantry([CylinderParams(), CylinderParams(M=1.0)], carried_by=[None, 0])
    b = PneumaticGantry([CylinderParams(), CylinderParams(M=1.0)], carried_by=[None, 0])
    rows = np.array([a.step(u) for u in U])
    res = b.simulate(U)
    np.testing.assert_allclose(res.y, rows, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.state, a.state, rtol=1e-14)
    assert b.supply_pressure == a.supply_pressure and res.receiver.shape == (300,)
    assert res.t[-1] == pytest.approx(3.0) and b.time == pytest.approx(a.time)


def test_a_carried_axis_adds_its_moving_mass_to_the_carrier():
    y_params = CylinderParams(M=1.0)
    gantry = PneumaticGantry([CylinderParams(), y_params], carried_by=[None, 0],
                             supply=SupplyParams.constant())
    assert gantry.moving_mass == (3.0, 1.0)
    heavy = PneumaticCylinder(CylinderParams(M=3.0))            # the independent answer
    u = _random_commands(9, 400)
    for v in u:
        yx, yy = gantry.step([v, 5.0])                          # Y held at neutral
        assert yx == pytest.approx(heavy.step(v, 0.01), abs=1e-9)
        assert yy == 250.0
    free = PneumaticGantry([CylinderParams(), y_params], supply=SupplyParams.constant())
    assert free.moving_mass == (2.0, 1.0)
    three = PneumaticGantry([CylinderParams()] * 3, carried_by=[None, 0, 1], supply=SupplyParams.constant())
    assert three.moving_mass == (6.0, 4.0, 2.0)                 # Z on Y on X


def test_the_receiver_sags_when_axes_move_together_and_recovers_at_rest():
    def lowest(u, supply):
        g = PneumaticGantry([CylinderParams(), CylinderParams(M=1.0)], carried_by=[None, 0], supply=supply, x0=0.05)
        r = g.simulate(np.tile(u, (60, 1)))
        return r.receiver.min(), g

    both, _ = lowest([6.5, 6.5], SupplyParams())
    one, _ = lowest([6.5, 5.0], SupplyParams())
    wider, _ = lowest([6.5, 6.5], SupplyParams(S_line=8e-6))
    P_c = SupplyParams().P_compressor
    assert both < one < P_c and both < wider < P_c
    ideal, g = lowest([6.5, 6.5], SupplyParams.constant())
    assert ideal == P_c
    rest = PneumaticGantry([CylinderParams()] * 2)
    r = rest.simulate(np.full((50, 2), 5.0))                    # neutral: nothing fills
    assert np.all(r.receiver == P_c) and np.all(r.y == 250.0)
    _, moved = lowest([6.5, 6.5], SupplyParams())
    after = moved.simulate(np.full((300, 2), 5.0)).receiver
    assert after[-1] > after[0] and after[-1] == pytest.approx(P_c, rel=1e-3)


def test_a_sagging_supply_slows_the_carrier_against_a_constant_one():
    def run(supply):
        g = PneumaticGantry([CylinderParams(), CylinderParams(M=1.0)], carried_by=[None, 0], supply=supply, x0=0.05)
        return g.simulate(np.tile([6.5, 6.5], (40, 1))).y[-1]

    sag, ideal = run(SupplyParams()), run(SupplyParams.constant())
    assert np.all(sag < ideal) and np.all(sag > 0.5 * ideal)


def test_positions_stay_in_the_stroke_and_on_the_scale_grid():
    g = PneumaticGantry([CylinderParams(), STICKY], carried_by=[None, 0])
    ends = np.concatenate([np.full(100, 9.0), np.full(150, 1.0)])
    U = np.column_stack([np.concatenate([ends, _random_commands(11)]), np.concatenate([ends, _random_commands(12)])])
    r = g.simulate(U)
    assert np.all(r.states[:, 0, 0] >= 0.0) and np.all(r.states[:, 0, 0] <= 0.5)
    assert np.all(r.states[:, 1, 0] >= 0.0) and np.all(r.states[:, 1, 0] <= 0.4)
    np.testing.assert_allclose(r.y[:, 1] / 0.01, np.round(r.y[:, 1] / 0.01), atol=1e-6)
    assert r.y[:, 0].min() == 0.0 and r.y[:, 0].max() == 500.0   # both end stops met


def test_saturation_is_counted_per_axis_and_the_plant_protocol_holds():
    g = PneumaticGantry([CylinderParams()] * 2, Ts=0.02)
    g.step([12.0, 5.0])
    g.step([-1.0, 11.0])
    assert g.saturated_steps.tolist() == [2, 1] and g.time == pytest.approx(0.04)
    assert isinstance(g, Plant) and isinstance(g, MeasuredPlant)
    assert g.Ts == 0.02 and g.measure().shape == (2,)
    g.reset(x0=[0.1, 0.3])
    assert g.time == 0.0 and g.saturated_steps.tolist() == [0, 0]
    np.testing.assert_allclose(g.measure(), [100.0, 300.0])
    g.reset()
    np.testing.assert_allclose(g.measure(), [100.0, 300.0])


@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(params=[]), PlantValueError, "1 to 16"),
    (dict(params=[CylinderParams(), "x"]), PlantTypeError, r"params\[1\]"),
    (dict(params=[CylinderParams(valve_tau=0.01)]), PlantValueError, "valve_tau"),
    (dict(params=[CylinderParams(P_supply=6e5)]), PlantValueError, "P_compressor"),
    (dict(params=[CylinderParams(), CylinderParams(T=300.0)]), PlantValueError, r"params\[1\]\.T"),
    (dict(carried_by=[None, 1]), PlantValueError, r"carried_by\[1\]"),
    (dict(carried_by=[1, 0]), PlantValueError, "cycle"),
    (dict(carried_by=[None, 2]), PlantValueError, r"\[0, 1\]"),
    (dict(carried_by=[None]), PlantValueError, "one entry per axis"),
    (dict(supply="air"), PlantTypeError, "SupplyParams"),
    (dict(x0=[0.1, 0.6]), PlantValueError, "x0"),
    (dict(Ts=0.0), PlantValueError, "Ts"),
])
def test_bad_construction_is_a_named_error(kwargs, exc, match):
    args = dict(params=[CylinderParams(), CylinderParams(M=1.0)])
    args.update(kwargs)
    with pytest.raises(exc, match=match):
        PneumaticGantry(**args)


@pytest.mark.parametrize("u, exc", [([5.0], PlantValueError), ([5.0, math.nan], PlantValueError),
                                    (["a", "b"], PlantTypeError), (["5", "5"], PlantTypeError),
                                    ([True, False], PlantTypeError), ([[5.0, 5.0]], PlantValueError)])
def test_bad_commands_are_refused_with_the_state_unchanged(u, exc):
    g = PneumaticGantry([CylinderParams()] * 2)
    g.step([7.0, 3.0])
    before, t = g.state, g.time
    with pytest.raises(exc, match="u"):
        g.step(u)
    np.testing.assert_array_equal(g.state, before)
    assert g.time == t


@pytest.mark.parametrize("kw, match", [(dict(P_compressor=0.0), "P_compressor"), (dict(V_receiver=-1.0), "V_receiver"),
                                       (dict(S_line=math.nan), "S_line")])
def test_bad_supply_parameters_are_named(kw, match):
    with pytest.raises(PlantValueError, match=match):
        SupplyParams(**kw)
    assert SupplyParams.constant(7e5).is_constant and not SupplyParams().is_constant
