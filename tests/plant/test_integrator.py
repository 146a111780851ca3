"""Integrator: convergence of the fixed-step RK4 against a much finer step, and
robustness over random command sequences (hypothesis)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plant import CylinderParams, PneumaticCylinder
from plant.integrator import H_MAX, n_substeps

P = CylinderParams()
TS = 0.01


def _commands(seed=1, n=300):
    # piecewise-constant random commands, 0.1-0.4 s holds: breakaways, stops, stop hits
    rng = np.random.default_rng(seed)
    u = []
    while len(u) < n:
        u += [rng.uniform(2.0, 8.0)] * int(rng.integers(10, 40))
    return np.array(u[:n])


def _run(u, h, x0=0.25):
    cyl = PneumaticCylinder(x0=x0, h_max=h)
    return cyl.simulate(u, TS)


def _errors(r, ref):
    return (1000 * np.max(np.abs(r.x - ref.x)),
            max(np.max(np.abs(r.P1 - ref.P1)), np.max(np.abs(r.P2 - ref.P2))))


@pytest.fixture(scope="module")
def reference():
    u = _commands()
    return u, _run(u, 5e-6)


def test_default_step_converges_to_a_fifty_times_finer_step(reference):
    u, ref = reference
    assert np.ptp(ref.x) > 0.2 and np.any(ref.x == 0.0)  # moves a lot and hits a stop
    dx_mm, dP = _errors(_run(u, H_MAX), ref)
    assert dx_mm < 0.05          # 50 µm over 3 s of motion, < 0.1 % of the stroke
    assert dP < 1e3              # < 1 kPa, i.e. < 0.2 % of the working pressures


def test_error_shrinks_with_the_internal_step(reference):
    u, ref = reference
    coarse = _errors(_run(u, 2e-3), ref)
    default = _errors(_run(u, H_MAX), ref)
    fine = _errors(_run(u, 5e-5), ref)
    assert coarse[0] > 3 * default[0] > 3 * fine[0]
    assert coarse[1] > 3 * default[1]


def test_stiff_pressure_transient_at_the_stop_is_resolved():
    # piston at x = 0: chamber 1 is only the dead volume (rate ~1.4e3 1/s)
    u = np.concatenate([np.full(20, 4.0), np.full(30, 4.4), np.full(30, 3.0)])
    ref = _run(u, 5e-6, x0=0.0)
    r = _run(u, H_MAX, x0=0.0)
    assert np.all(r.x == 0.0)
    np.testing.assert_allclose(r.P1, ref.P1, rtol=1e-5)


def test_substep_count_keeps_the_step_below_h_max():
    assert n_substeps(0.01) == 40
    assert n_substeps(0.0001) == 1
    assert n_substeps(0.0105) * H_MAX >= 0.0105


def _segments(lo, hi):
    return st.lists(st.tuples(st.floats(lo, hi, allow_nan=False), st.integers(1, 40)),
                    min_size=1, max_size=8)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(segs=_segments(-2.0, 12.0), x0=st.floats(0.0, P.L),
       Ts=st.sampled_from([0.001, 0.005, 0.01, 0.02]))
def test_random_command_sequences_stay_finite_in_stroke_and_in_pressure_bounds(segs, x0, Ts):
    u = np.concatenate([np.full(n, c) for c, n in segs])
    cyl = PneumaticCylinder(x0=x0)
    r = cyl.simulate(u, Ts)
    states = np.column_stack([r.x, r.v, r.P1, r.P2])
    assert np.all(np.isfinite(states)) and np.all(np.isfinite(r.y))
    assert np.all((r.x >= 0.0) & (r.x <= P.L))
    for Pc in (r.P1, r.P2):
        assert np.all((Pc >= 0.9 * P.P_atm) & (Pc <= P.P_supply))
    # at a stop the velocity never points into it
    assert np.all(r.v[r.x == 0.0] >= 0.0) and np.all(r.v[r.x == P.L] <= 0.0)
    assert cyl.saturated_steps == int(np.sum((u < 0.0) | (u > P.u_max)))


@settings(max_examples=30, deadline=None, derandomize=True)
@given(segs=_segments(1.0, 9.0), x0=st.floats(0.0, P.L),
       Ts=st.sampled_from([0.001, 0.01, 0.02]))
def test_pressure_bounds_hold_without_the_safety_clip_for_commands_within_1_to_9_volts(
        segs, x0, Ts):
    # the valves alone keep P in [0.9 P_atm, P_supply]; the relief clip is needed only for
    # full-range (0 <-> 10 V) reversals at ~0.6 m/s next to a stop (adiabatic compression)
    u = np.concatenate([np.full(n, c) for c, n in segs])
    cyl = PneumaticCylinder(x0=x0)
    cyl.simulate(u, Ts)
    assert cyl.pressure_clip_events == 0


def test_relief_clip_is_counted_when_a_full_reversal_overcompresses_a_chamber():
    # 0 V drives the piston towards x = 0; 10 V then makes the valve of chamber 1 fill while
    # the piston, still moving, compresses it: P1 would pass the supply without the clip
    u = np.concatenate([np.full(10, 0.0), np.full(5, 10.0)] * 4)
    cyl = PneumaticCylinder(x0=0.2)
    r = cyl.simulate(u, 0.01)
    assert cyl.pressure_clip_events > 0
    assert np.all(r.P1 <= P.P_supply) and np.all(r.P2 <= P.P_supply)
    assert np.all(r.P1 >= 0.9 * P.P_atm) and np.all(r.P2 >= 0.9 * P.P_atm)
