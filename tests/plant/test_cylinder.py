"""PneumaticCylinder: physical behaviour of the simulated bench."""

import math

import numpy as np
import pytest

from plant import CylinderParams, PlantTypeError, PlantValueError, PneumaticCylinder
from plant import physics as ph

P = CylinderParams()
p = P.as_array()
TS = 0.01


def _run(cyl, u, seconds):
    return cyl.simulate(np.full(int(round(seconds / TS)), u), TS)


def test_starts_at_rest_with_both_chambers_at_neutral_reference_pressure():
    cyl = PneumaticCylinder(x0=0.3)
    x, v, P1, P2 = cyl.state
    Pn = ph.reference_pressure(5.0, p)
    assert (x, v) == (0.3, 0.0) and P1 == P2 == Pn
    assert Pn == pytest.approx(P.P_atm + P.valve_gain * (5.0 - P.valve_deadzone))


def test_neutral_command_keeps_the_bench_at_rest():
    cyl = PneumaticCylinder(x0=0.25)
    ys = [cyl.step(5.0, TS) for _ in range(50)]
    assert ys == [250.0] * 50
    assert cyl.state == (0.25, 0.0, cyl.neutral_pressure, cyl.neutral_pressure)


@pytest.mark.parametrize("u,stop", [(2.0, 0.0), (8.0, P.L)])
def test_chamber_pressures_converge_to_reference_with_piston_held_at_a_stop(u, stop):
    cyl = PneumaticCylinder(x0=0.25)
    r = _run(cyl, u, 3.0)
    x, v, P1, P2 = cyl.state
    assert x == stop and v == 0.0
    assert P1 == pytest.approx(ph.reference_pressure(u, p), rel=1e-6)
    assert P2 == pytest.approx(ph.reference_pressure(P.u_max - u, p), rel=1e-6)
    # and it got there monotonically once the piston rests (first-order servo, eq 9)
    rest = np.nonzero((r.x == stop) & (r.v == 0.0))[0][0]
    err = np.abs(r.P1[rest:] - ph.reference_pressure(u, p))
    assert np.all(np.diff(err) <= 1e-6)


def test_chamber_pressure_time_constant_is_tens_of_milliseconds():
    # piston held at the stop x = 0 by a 4 V command; then a small step to 4.2 V keeps it
    # there and moves P1's reference by 14 kPa (inside the unsaturated band of eq 9)
    cyl = PneumaticCylinder(x0=0.0)
    _run(cyl, 4.0, 1.0)
    P1_0 = cyl.state[2]
    r = _run(cyl, 4.2, 0.5)
    target = ph.reference_pressure(4.2, p)
    frac = (r.P1 - P1_0) / (target - P1_0)
    tau = r.t[np.argmax(frac >= 1 - math.exp(-1))] - r.t[0] + TS
    assert np.all(r.x == 0.0)
    assert 0.005 < tau < 0.1


def test_steady_motion_satisfies_the_force_balance_away_from_bumps():
    # eq 1 with zero acceleration: B v = A (P1 - P2) - F_c at x where friction_factor = 1
    cyl = PneumaticCylinder(x0=0.2)
    r = _run(cyl, 6.5, 0.2)
    k = np.argmin(np.abs(r.x - 0.25))
    assert ph.friction_factor(r.x[k], p) == pytest.approx(1.0, abs=1e-6)
    assert abs(r.v[k + 1] - r.v[k - 1]) / (2 * TS) < 0.05  # steady: |a| < 0.05 m/s^2
    lhs = P.B * r.v[k]
    rhs = P.A * (r.P1[k] - r.P2[k]) - P.F_c
    assert lhs == pytest.approx(rhs, rel=2e-3)


@pytest.mark.parametrize("u", [4.35, 4.6, 5.3, 5.65])
def test_stiction_holds_the_piston_inside_the_dead_band(u):
    # dead band |u - 5| < F_s / (2 b A) = 0.71 V (plant-parameters.md) away from bumps
    assert P.F_s / (2 * P.valve_gain * P.A) == pytest.approx(0.711, abs=1e-3)
    cyl = PneumaticCylinder(x0=0.25)
    r = _run(cyl, u, 1.0)
    assert np.all(r.x == 0.25) and np.all(r.v == 0.0)
    # the pressures did respond: the force is just below the breakaway force
    assert abs(P.A * (r.P1[-1] - r.P2[-1])) == pytest.approx(2 * P.valve_gain * P.A * abs(u - 5),
                                                             rel=1e-3)


@pytest.mark.parametrize("u", [4.2, 5.75, 5.8])
def test_stiction_breaks_away_outside_the_dead_band(u):
    cyl = PneumaticCylinder(x0=0.25)
    r = _run(cyl, u, 0.5)
    assert abs(r.x[-1] - 0.25) > 0.02
    assert np.sign(r.x[-1] - 0.25) == np.sign(u - 5.0)


def test_friction_bump_widens_the_dead_band_locally():
    # at 0.1 m the bump at 0.12 m raises F_s by 14.7 %: 5.8 V no longer breaks away there
    assert ph.static_friction_limit(0.1, p) > 2 * P.valve_gain * P.A * 0.8
    cyl = PneumaticCylinder(x0=0.1)
    assert np.all(_run(cyl, 5.8, 1.0).x == 0.1)
    cyl.reset(0.25)
    assert _run(cyl, 5.8, 0.3).x[-1] > 0.26


@pytest.mark.parametrize("u,x0,speed_mm_s", [
    (6.0, 0.1, 210.0), (6.5, 0.1, 430.0), (7.0, 0.1, 650.0), (5.8, 0.25, 120.0),
    (4.0, 0.4, -210.0), (3.0, 0.45, -650.0),
])
def test_steady_speeds_match_plant_parameters_md(u, x0, speed_mm_s):
    # "from rest at 0.1 m": the piston crosses the friction bump at 0.12 m first, so the
    # speed is read as the largest one reached within 0.8 s (before any end stop)
    cyl = PneumaticCylinder(x0=x0)
    r = _run(cyl, u, 0.8)
    moving = r.x[(r.x > 0.001) & (r.x < P.L - 0.001)]
    assert moving.size > 5
    v_mm = 1000 * r.v[np.argmax(np.abs(r.v))]
    assert v_mm == pytest.approx(speed_mm_s, rel=0.05)


@pytest.mark.parametrize("u,stop", [(9.0, P.L), (1.0, 0.0)])
def test_end_stops_are_inelastic_and_never_crossed(u, stop):
    cyl = PneumaticCylinder(x0=0.25)
    r = _run(cyl, u, 1.5)
    assert np.all((r.x >= 0.0) & (r.x <= P.L))
    hit = np.nonzero(r.x == stop)[0]
    assert hit.size > 0
    assert np.all(r.x[hit[0]:] == stop) and np.all(r.v[hit[0]:] == 0.0)
    assert r.y[-1] == pytest.approx(1000 * stop)


def test_piston_leaves_a_stop_when_the_command_reverses():
    cyl = PneumaticCylinder(x0=0.25)
    _run(cyl, 9.0, 1.0)
    assert cyl.state[0] == P.L
    r = _run(cyl, 3.0, 0.3)
    assert r.x[-1] < P.L - 0.05 and np.all(r.v <= 0.0)


def test_commands_outside_range_saturate_and_are_counted():
    a, b = PneumaticCylinder(x0=0.25), PneumaticCylinder(x0=0.25)
    for u, u_sat in [(12.0, 10.0), (-3.0, 0.0), (10.0, 10.0), (0.0, 0.0), (5.0, 5.0)]:
        assert a.step(u, TS) == b.step(u_sat, TS)
    assert a.state == b.state
    assert a.saturated_steps == 2 and b.saturated_steps == 0
    a.simulate([11.0, -0.1, 4.0], TS)
    assert a.saturated_steps == 4


@pytest.mark.parametrize("u", [math.nan, math.inf, -math.inf, np.float64("nan")])
def test_non_finite_command_raises_and_leaves_state_untouched(u):
    cyl = PneumaticCylinder(x0=0.25)
    cyl.step(6.5, TS)
    before = (cyl.state, cyl.saturated_steps, cyl.time)
    with pytest.raises(PlantValueError, match="u must be a finite"):
        cyl.step(u, TS)
    assert (cyl.state, cyl.saturated_steps, cyl.time) == before


@pytest.mark.parametrize("Ts", [0.0, -0.01, math.nan, math.inf])
def test_bad_sampling_period_raises_and_leaves_state_untouched(Ts):
    cyl = PneumaticCylinder(x0=0.25)
    cyl.step(6.5, TS)
    before = cyl.state
    with pytest.raises(PlantValueError, match="Ts must be"):
        cyl.step(6.0, Ts)
    with pytest.raises(PlantValueError, match="Ts must be"):
        cyl.simulate([6.0], Ts)
    assert cyl.state == before


def test_non_numeric_arguments_raise_type_errors():
    cyl = PneumaticCylinder()
    with pytest.raises(PlantTypeError, match="u must be"):
        cyl.step(None, TS)
    with pytest.raises(PlantTypeError, match="Ts must be"):
        cyl.step(5.0, "fast")
    with pytest.raises(PlantTypeError, match=r"\bparams\b"):
        PneumaticCylinder(params={"M": 2.0})
    with pytest.raises(PlantValueError, match=r"\bu_sequence\b"):
        cyl.simulate([5.0, math.nan], TS)


@pytest.mark.parametrize("u", ["7.5", b"7", True, np.bool_(False)])
def test_text_and_flags_are_not_accepted_as_voltages(u):
    cyl = PneumaticCylinder()
    before = cyl.state
    with pytest.raises(TypeError, match=r"^u must be a real number"):
        cyl.step(u, TS)
    with pytest.raises(PlantTypeError, match=r"^Ts must be a real number"):
        cyl.step(5.0, "0.01")
    assert cyl.state == before
    assert cyl.step(np.float32(5.0), TS) == pytest.approx(cyl.step(5, TS), abs=1e-3)


def test_a_lower_supply_runs_and_keeps_the_chambers_at_or_below_it():
    P = CylinderParams(P_supply=101325 + 0.6e6)
    cyl = PneumaticCylinder(P, x0=0.25)
    r = cyl.simulate([10.0] * 30, TS)   # full command: valve 1 saturates at the supply
    assert np.all(r.P1 <= P.P_supply) and np.all(r.P2 <= P.P_supply)
    assert r.P1[-1] > 0.9 * P.P_supply      # filled towards the (lower) supply
    assert r.x[-1] > 0.25                   # and the piston moves towards +x


def test_bad_internal_step_is_rejected():
    with pytest.raises(PlantValueError, match=r"\bh_max\b"):
        PneumaticCylinder(h_max=0.0)


@pytest.mark.parametrize("x0", [-0.01, 0.51, math.nan])
def test_initial_position_outside_stroke_is_rejected(x0):
    with pytest.raises(PlantValueError, match=r"\bx0\b"):
        PneumaticCylinder(x0=x0)
    cyl = PneumaticCylinder()
    with pytest.raises(PlantValueError, match=r"\bx0\b"):
        cyl.reset(x0)


def test_reset_returns_to_rest_and_clears_counters():
    cyl = PneumaticCylinder(x0=0.25)
    cyl.step(12.0, TS)
    _run(cyl, 7.0, 0.2)
    cyl.reset(0.1)
    assert cyl.state == (0.1, 0.0, cyl.neutral_pressure, cyl.neutral_pressure)
    assert cyl.saturated_steps == 0 and cyl.time == 0.0
    cyl.reset()
    assert cyl.state[0] == 0.1


def test_measurement_is_quantised_to_the_resolution():
    cyl = PneumaticCylinder(CylinderParams(resolution=0.01), x0=0.25)
    for u in (6.3,) * 20:
        y = cyl.step(u, TS)
        assert abs(y / 0.01 - round(y / 0.01)) < 1e-6
        assert abs(y - 1000 * cyl.state[0]) <= 0.005 + 1e-9


def test_measurement_noise_is_seeded_and_has_the_requested_spread():
    prm = CylinderParams(noise_std=0.05)
    a = PneumaticCylinder(prm, x0=0.25, seed=3)
    b = PneumaticCylinder(prm, x0=0.25, seed=3)
    ya = np.array([a.step(5.0, TS) for _ in range(2000)])
    yb = np.array([b.step(5.0, TS) for _ in range(2000)])
    assert np.array_equal(ya, yb)
    assert np.std(ya - 250.0) == pytest.approx(0.05, rel=0.1)
    a.reset()
    assert a.step(5.0, TS) == ya[0]


def test_simulate_equals_repeated_step():
    rng = np.random.default_rng(5)
    u = np.repeat(rng.uniform(-1.0, 11.0, 12), 8)
    a, b = PneumaticCylinder(x0=0.3), PneumaticCylinder(x0=0.3)
    ys = np.array([a.step(float(uk), TS) for uk in u])
    r = b.simulate(u, TS)
    assert np.array_equal(ys, r.y)
    assert a.state == b.state and a.saturated_steps == b.saturated_steps
    np.testing.assert_allclose(r.t, TS * np.arange(1, u.size + 1))
    assert r.u.min() >= 0.0 and r.u.max() <= 10.0


def test_zero_order_hold_is_independent_of_how_a_sample_is_split():
    # Ts = 0.01 (40 internal steps of 0.25 ms) == 4 x Ts = 0.0025 (10 steps of 0.25 ms)
    a, b = PneumaticCylinder(x0=0.2), PneumaticCylinder(x0=0.2)
    for _ in range(30):
        a.step(6.5, 0.01)
        for _ in range(4):
            b.step(6.5, 0.0025)
    np.testing.assert_allclose(a.state, b.state, rtol=1e-9)
