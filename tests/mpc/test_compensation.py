"""StickSlipCompensation: the inverse and its exact forward map, the hold band, the hard limits
of the compensated command, and the controllers' hooks (DMC, ConstrainedDMC, PD)."""

import math

import numpy as np
import pytest

from identification import DeadBand
from mpc import (DMC, PD, Constraints, ConstrainedDMC, MPCTypeError, MPCValueError, StepReference,
                 StickSlipCompensation, StepResponse, run_closed_loop)
from mpc.metrics import compute_metrics
from plant import CylinderParams, PneumaticCylinder

BAND = DeadBand(lower=4.3, upper=5.8, neutral=5.0, positions=(100.0, 300.0), lower_per_position=(4.3, 4.0),
                upper_per_position=(5.8, 6.0))


def integrating_model(gain=0.5, N=60):
    # a first-order lag followed by an integrator: velocity gain `gain` mm per sample per V
    k = np.arange(1, N + 1)
    g = gain * (k - (1 - 0.8 ** k) / 0.2 * 0.8)
    return StepResponse(g, Ts=0.01, integrating=True)


@pytest.mark.parametrize("coulomb", [None, 0.4])
def test_forward_inverts_the_inverse_exactly_and_the_map_is_continuous_and_monotone(coulomb):
    comp = StickSlipCompensation(BAND, coulomb=coulomb, scale=1.0, pulse=None)
    for y in (50.0, 100.0, 200.0, 300.0, 400.0):
        for moving in (0.0, 1.0, -1.0):
            d = np.linspace(-3, 3, 6001)
            a = np.array([comp.inverse(v, y, moving) for v in d])
            back = np.array([comp.forward(v, y, moving) for v in a])
            np.testing.assert_allclose(back, d, atol=1e-12)
            assert np.all(np.diff(a) > 0) and np.max(np.abs(np.diff(a))) < 0.05   # no jump anywhere
    # at rest the inverse adds the band's side at the position, interpolated
    assert comp.inverse(0.5, 200.0, 0.0) == pytest.approx(0.5 + 0.9)
    assert comp.inverse(-0.5, 300.0, 0.0) == pytest.approx(-0.5 - 1.0)
    assert StickSlipCompensation(BAND, position_dependent=False, scale=1.0).inverse(0.5, 300.0, 0.0) == pytest.approx(1.3)


def test_hold_sets_neutral_and_asks_the_controller_nothing_until_release():
    comp = StickSlipCompensation(BAND, hold=0.05, release=0.2, scale=1.0, pulse=None)
    st = comp.new_state(5.0, 0.0, 10.0)
    calls = []

    def propose():
        calls.append(1)
        return 5.3

    st.command(250.02, 250.0, propose)                 # no previous sample: not known at rest
    assert st.command(250.02, 250.0, propose)[0] == 5.0 and st.holding    # at rest within 0.05 mm
    for y in (250.02, 250.1, 250.19):                   # inside the hysteresis: still held
        assert st.command(y, 250.0, propose) == (5.0, 5.0)
    assert len(calls) == 1
    u_a, u_c = st.command(250.25, 250.0, propose)       # beyond release: the controller again
    assert not st.holding and len(calls) == 2 and u_a == pytest.approx(5.0 + comp.inverse(0.3, 250.25, 1.0))
    st.command(250.25, 250.0, propose)
    st.command(250.25, 250.0, lambda: 5.0)
    assert st.holding is False
    st2 = comp.new_state(5.0, 0.0, 10.0)
    st2.command(100.0, 100.0, propose)
    st2.command(100.0, 100.0, propose)
    assert st2.holding
    st2.command(100.0, 120.0, propose)                  # a new setpoint releases at once
    assert not st2.holding


def test_compensated_command_obeys_voltage_and_slew_with_hostile_requests():
    comp = StickSlipCompensation(BAND, du_max=0.3)
    st = comp.new_state(5.0, 2.0, 8.0)
    rng = np.random.default_rng(3)
    u_prev = 5.0
    for k in range(500):
        u_a, u_c = st.command(float(rng.uniform(0, 500)), 250.0, lambda: float(rng.uniform(-50, 50)))
        assert 2.0 <= u_a <= 8.0 and abs(u_a - u_prev) <= 0.3 + 1e-12
        assert abs(u_c - 5.0) <= abs(u_a - 5.0)      # the model command lies nearer neutral
        u_prev = u_a


def test_dmc_history_records_the_model_command_of_the_applied_one():
    comp = StickSlipCompensation(BAND, du_max=0.5, scale=1.0, pulse=None)
    dmc = DMC(integrating_model(), p=20, m=5, lam=1.0, u0=5.0, u_min=0.0, u_max=10.0, compensation=comp)
    y = 100.0
    for k in range(30):
        u = dmc.step(y, 150.0)
        y += 0.2 * max(u - 5.8, 0.0)
        assert u == dmc.u_prev
        # the model command is the exact forward map of what was applied (no wind-up)
        assert 0.0 <= u <= 10.0
    # pushed to u_max = 10 V, the model command is the applied one less the band (<= 1.0 V here)
    assert dmc.u_prev == 10.0 and 10.0 - 1.0 - 1e-9 <= dmc.u_model <= 10.0 - 0.8 + 1e-9
    dmc.reset()
    assert dmc.u_prev == dmc.u_model == 5.0 and not dmc._comp.holding


def test_constrained_dmc_with_compensation_keeps_every_hard_limit_on_the_bench():
    c = Constraints(u_min=1.0, u_max=9.0, du_max=0.2, y_min=0.0, y_max=460.0)
    sr = integrating_model(gain=1.2)
    comp = StickSlipCompensation((4.29, 5.71))
    cdmc = ConstrainedDMC(sr, p=40, m=10, lam=5.0, constraints=c, solver="daqp", u0=5.0, compensation=comp)
    ref = StepReference(levels=(100.0, 450.0, 440.0), durations=(0.2, 1.5, 0.8))
    tr = run_closed_loop(cdmc, PneumaticCylinder(CylinderParams(), x0=0.1), ref, Ts=0.01)
    m = tr.metrics(u_limits=(1.0, 9.0), du_limits=(-0.2, 0.2), y_limits=(0.0, 460.0))
    assert m.u_violations == 0 and m.du_violations == 0
    assert m.y_violations == 0 and float(np.max(tr.y)) <= 460.0


def test_compensated_pd_removes_most_of_the_pd_offset_on_the_bench():
    ref = StepReference(levels=(100.0, 250.0), durations=(0.3, 2.2))
    comp = StickSlipCompensation((4.29, 5.71))
    plain = run_closed_loop(PD(0.1, 0.002), PneumaticCylinder(x0=0.1), ref, Ts=0.01).metrics()
    pd = PD(0.1, 0.002, compensation=comp)
    comped = run_closed_loop(pd, PneumaticCylinder(x0=0.1), ref, Ts=0.01).metrics()
    assert plain.sse > 4.0                       # the PD stalls inside the dead band (~0.71 V = 7 mm at kp 0.1)
    assert comped.sse < 0.25 * plain.sse and comped.u_violations == 0
    pd.reset()
    assert pd.u_prev == 5.0 and not pd._comp.holding


def test_bad_settings_and_types_are_refused():
    with pytest.raises(MPCValueError, match="release"):
        StickSlipCompensation(BAND, hold=0.1, release=0.05)
    with pytest.raises(MPCValueError, match="hold"):
        StickSlipCompensation(BAND, hold=0.0)
    with pytest.raises(MPCValueError, match="scale"):
        StickSlipCompensation(BAND, scale=2.0)
    with pytest.raises(MPCValueError, match="coulomb"):
        StickSlipCompensation(BAND, coulomb=-0.1)
    with pytest.raises(MPCValueError, match="lower < upper"):
        StickSlipCompensation((5.5, 4.5))
    with pytest.raises(MPCTypeError, match="dead_band"):
        StickSlipCompensation("wide")
    with pytest.raises(MPCTypeError, match="compensation"):
        DMC(integrating_model(), p=5, m=2, lam=1.0, compensation=(4.3, 5.7))
    with pytest.raises(MPCTypeError, match="compensation"):
        PD(0.1, compensation=0.7)


def test_hunting_and_reversals_metrics_against_hand_counts():
    t = np.arange(200) * 0.01
    w = np.r_[np.full(100, 10.0), np.full(100, 20.0)]
    y = w.copy()
    y[60:100] += np.tile([0.0, 0.3], 20)          # plateau 1 hunts 0.3 mm in its last 0.4 s
    u = np.full(200, 5.0)
    u[150:160] = np.tile([5.0, 5.5], 5)           # plateau 2: 9 moves of ±0.5 V alternate -> 8 reversals
    u[170:172] = [5.005, 5.0]                     # below 10 mV: not counted
    m = compute_metrics(t, y, u, w, sse_window=0.5)
    assert m.hunting == pytest.approx(0.3) and m.reversals == 9
    short = compute_metrics(t[:60], y[:60], u[:60], w[:60], sse_window=0.5)
    assert math.isnan(short.hunting) and short.reversals == 0
