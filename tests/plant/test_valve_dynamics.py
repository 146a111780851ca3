"""Bench realism beyond the paper (issue 13): the valve lag as an integrator state and the
transport delay of whole samples; both off by default."""

import math

import numpy as np
import pytest

from plant import CylinderParams, PlantTypeError, PlantValueError, PneumaticCylinder
from plant import physics as ph

TS = 0.01


def _ideal_and_lagged(tau):
    return (PneumaticCylinder(CylinderParams(), x0=0.1),
            PneumaticCylinder(CylinderParams(valve_tau=tau), x0=0.1))


def test_lag_rhs_equals_the_paper_rhs_when_the_references_have_arrived():
    # with R_i = P_ref(u_i) the lagged model is eqs 1-10 exactly and the lag is at rest
    p = CylinderParams(valve_tau=0.02).as_array()
    x, v, P1, P2, u, F = 0.2, 0.05, 3.1e5, 4.7e5, 6.3, 12.0
    R1, R2 = ph.reference_pressure(u, p), ph.reference_pressure(10.0 - u, p)
    lagged = ph.rhs_valve_lag(x, v, P1, P2, R1, R2, u, F, p)
    assert lagged[:4] == pytest.approx(ph.rhs(x, v, P1, P2, u, F, p), rel=1e-14)
    assert lagged[4:] == (0.0, 0.0)
    # away from it, the lag rate is (P_ref - R)/tau
    assert ph.valve_lag_rate(5e5, 3e5, p) == pytest.approx(2e5 / 0.02)


def test_valve_references_follow_the_exact_first_order_step_response():
    tau = 0.02
    cyl = PneumaticCylinder(CylinderParams(valve_tau=tau), x0=0.25)
    p = cyl.params.as_array()
    P0 = cyl.neutral_pressure
    target1, target2 = ph.reference_pressure(8.0, p), ph.reference_pressure(2.0, p)
    for k in range(1, 8):
        cyl.step(8.0, TS)
        decay = math.exp(-k * TS / tau)
        R1, R2 = cyl.valve_references
        assert R1 == pytest.approx(target1 + (P0 - target1) * decay, rel=1e-9)
        assert R2 == pytest.approx(target2 + (P0 - target2) * decay, rel=1e-9)


def test_ideal_bench_references_are_eq10_of_the_last_command():
    cyl = PneumaticCylinder(CylinderParams(), x0=0.25)
    cyl.step(7.0, TS)
    p = cyl.params.as_array()
    assert cyl.valve_references == (ph.reference_pressure(7.0, p), ph.reference_pressure(3.0, p))


def test_lag_slows_the_response_and_vanishes_as_tau_shrinks():
    u = np.repeat([7.5, 3.0, 6.5, 4.0], 40)
    ideal = PneumaticCylinder(CylinderParams(), x0=0.1).simulate(u, TS).y
    dev = {}
    for tau in (0.001, 0.005, 0.05):
        y = PneumaticCylinder(CylinderParams(valve_tau=tau), x0=0.1).simulate(u, TS).y
        dev[tau] = np.max(np.abs(y - ideal))
    assert dev[0.001] < dev[0.005] / 3 < dev[0.05] / 9
    assert dev[0.05] > 5.0  # mm: a 50 ms valve is a visible lag on a step
    # 50 ms after a step from rest, the lagged piston has moved less
    a, b = _ideal_and_lagged(0.05)
    for _ in range(5):
        ya, yb = a.step(8.0, TS), b.step(8.0, TS)
    assert ya - 100.0 > yb - 100.0 + 0.1


def test_pressures_stay_in_bounds_with_the_lag_under_full_range_reversals():
    cyl = PneumaticCylinder(CylinderParams(valve_tau=0.01), x0=0.25)
    res = cyl.simulate(np.tile(np.repeat([0.0, 10.0], 30), 4), TS)
    P = cyl.params
    assert np.all(res.P1 >= 0.9 * P.P_atm) and np.all(res.P1 <= P.P_supply)
    assert np.all(res.P2 >= 0.9 * P.P_atm) and np.all(res.P2 <= P.P_supply)
    assert np.all((res.x >= 0.0) & (res.x <= P.L))


def test_compiled_lag_kernel_is_the_python_kernel():
    from plant.integrator import NB, initial_state

    p = CylinderParams(valve_tau=0.02).as_array()
    u_seq = np.repeat(np.random.default_rng(5).uniform(2.0, 8.0, 5), 8)
    P0 = ph.reference_pressure(5.0, p)
    s_py, s_nb = initial_state(0.1, P0), initial_state(0.1, P0)
    st_py, st_nb = np.empty((u_seq.size, 4)), np.empty((u_seq.size, 4))
    ph.simulate_run(s_py, u_seq, 1e-3, 10, p, st_py)
    NB.simulate_run(s_nb, u_seq, 1e-3, 10, p, st_nb)
    np.testing.assert_allclose(st_nb, st_py, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(s_nb[4:], s_py[4:], rtol=1e-12)
    assert np.ptp(st_py[:, 0]) > 0.01


def test_delay_shifts_the_commands_by_whole_samples_with_neutral_first():
    u = np.random.default_rng(2).uniform(2.0, 8.0, 60)
    delayed = PneumaticCylinder(CylinderParams(delay_samples=3), x0=0.1)
    y_step = np.array([delayed.step(c, TS) for c in u])
    ideal = PneumaticCylinder(CylinderParams(), x0=0.1)
    shifted = np.concatenate([[5.0] * 3, u[:-3]])
    np.testing.assert_array_equal(y_step, ideal.simulate(shifted, TS).y)
    assert delayed.pending_commands == tuple(u[-3:])


def test_delayed_simulate_equals_step_across_calls_and_reset_empties_the_queue():
    u = np.random.default_rng(4).uniform(2.0, 8.0, 40)
    a = PneumaticCylinder(CylinderParams(delay_samples=2), x0=0.2)
    b = PneumaticCylinder(CylinderParams(delay_samples=2), x0=0.2)
    r1, r2 = a.simulate(u[:25], TS), a.simulate(u[25:], TS)
    y_step = [b.step(c, TS) for c in u]
    np.testing.assert_array_equal(np.concatenate([r1.y, r2.y]), y_step)
    np.testing.assert_array_equal(r1.u[:2], [5.0, 5.0])  # what reached the valves
    a.reset()
    assert a.pending_commands == (5.0, 5.0)


@pytest.mark.parametrize("tau", [-0.01, 1e-4, 2.0, math.nan, math.inf])
def test_bad_valve_tau_is_refused(tau):
    with pytest.raises(PlantValueError, match="valve_tau"):
        CylinderParams(valve_tau=tau)


@pytest.mark.parametrize("d, err", [(1.5, PlantTypeError), (True, PlantTypeError),
                                    ("2", PlantTypeError), (-1, PlantValueError)])
def test_bad_delay_is_refused(d, err):
    with pytest.raises(err, match="delay_samples"):
        CylinderParams(delay_samples=d)


def test_internal_step_longer_than_the_valve_lag_is_refused():
    with pytest.raises(PlantValueError, match="h_max"):
        PneumaticCylinder(CylinderParams(valve_tau=0.002), h_max=0.005)
