"""PulsePositioner (mpc.pulse): the fine-positioning stage of StickSlipCompensation. It reaches
the tolerance from a stuck start on the bench (friction bumps included), keeps every hard limit,
is deterministic, hands back to the controller on a new setpoint, and rejects bad settings."""

import math

import numpy as np
import pytest

from identification import estimate_dead_band, identify_plant
from mpc import (DMC, Constraints, ConstrainedDMC, MPCTypeError, MPCValueError, PulsePositioner,
                 StepResponse, StickSlipCompensation)
from mpc.metrics import settle_figures
from mpc.pulse import JumpMap
from plant import CylinderParams, PneumaticCylinder

TS = 0.01


def integrating_model(gain=0.5, N=60):
    k = np.arange(1, N + 1)
    g = gain * (k - (1 - 0.8 ** k) / 0.2 * 0.8)
    return StepResponse(g, Ts=TS, integrating=True)


@pytest.fixture(scope="module")
def band():
    # estimated, never typed in: at the bumps (120, 380 mm) it is 20 % low (measured 50 mm apart)
    return estimate_dead_band(PneumaticCylinder(), Ts=TS, seed=0)


@pytest.fixture(scope="module")
def bench_model():
    return identify_plant(PneumaticCylinder(), Ts=TS, seed=0).step_response


def run(ctl, x0_mm, w, n, params=None):
    cyl = PneumaticCylinder(params or CylinderParams(), x0=x0_mm / 1000.0)
    y, ys, us = x0_mm, [], []
    for _ in range(n):
        u = ctl.step(y, w)
        y = cyl.step(u, TS)
        ys.append(y)
        us.append(u)
    return np.array(ys), np.array(us)


def dmc(band, **pulse):
    comp = StickSlipCompensation(band, pulse=PulsePositioner(**pulse))
    return DMC(integrating_model(), 20, 20, 80.0, u0=5.0, u_min=0.0, u_max=10.0, compensation=comp)


@pytest.mark.parametrize("x0, dw, n", [(250.0, 1.3, 250), (100.0, -2.0, 250), (400.0, 0.12, 250),
                                       (150.0, -0.08, 250), (120.0, -0.7, 250), (380.0, 0.4, 350)])
def test_reaches_the_tolerance_from_a_stuck_start_and_stops_pulsing(band, x0, dw, n):
    ctl = dmc(band)
    w = x0 + dw
    y, u = run(ctl, x0, w, n)
    last = slice(n - 50, n)
    assert np.max(np.abs(w - y[last])) <= 0.04                        # the hold band (default tolerance)
    hunting, reversals = settle_figures(y, np.full(n, w), np.diff(np.r_[5.0, u]), 50)
    assert hunting <= 0.002 and reversals == 0                          # at rest, no more pulses
    assert np.all(u[last] == pytest.approx(5.0))                        # holding at neutral
    fine = ctl._comp.fine
    assert 1 <= fine.total_pulses <= 20 and fine.engaged


def test_plain_dmc_from_the_same_stuck_start_misses_the_tolerance(band):
    # the independent answer the stage is measured against: the DMC alone does not get there
    ctl = DMC(integrating_model(), 20, 20, 80.0, u0=5.0, u_min=0.0, u_max=10.0,
              compensation=StickSlipCompensation(band))
    y, _ = run(ctl, 250.0, 251.3, 250)
    assert np.max(np.abs(251.3 - y[-50:])) > 0.04


def test_hands_back_to_the_controller_on_a_new_setpoint_and_takes_over_again(band, bench_model):
    comp = StickSlipCompensation(band, pulse=PulsePositioner())
    ctl = DMC(bench_model, 20, 20, 80.0, u0=5.0, u_min=0.0, u_max=10.0, compensation=comp)
    cyl = PneumaticCylinder(x0=0.25)
    y, trace = 250.0, []
    for k in range(700):
        w = 250.5 if k < 250 else 280.0
        u = ctl.step(y, w)
        y = cyl.step(u, TS)
        trace.append((k, w, y, u, ctl._comp.fine.engaged))
    engaged = np.array([t[4] for t in trace])
    assert engaged[200:250].all()
    assert not engaged[250:260].any()                  # the new setpoint is 29.5 mm away: the DMC drives
    assert max(t[3] for t in trace[250:300]) > 6.5     # a DMC move, far beyond any pulse of the stage
    assert engaged[-50:].all() and abs(280.0 - y) <= 0.04


def test_deterministic_and_reset_restarts_the_learning(band):
    a = run(dmc(band), 120.0, 119.3, 250)
    b = run(dmc(band), 120.0, 119.3, 250)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    ctl = dmc(band)
    run(ctl, 250.0, 251.0, 250)
    ctl.reset()
    assert ctl._comp.fine.total_pulses == 0 and not ctl._comp.fine.maps[1.0].obs
    c = run(ctl, 120.0, 119.3, 250)
    np.testing.assert_array_equal(a[1], c[1])


def test_every_hard_limit_is_kept_under_random_targets_slew_limits_and_stroke_limits(band):
    rng = np.random.default_rng(7)
    for case in range(8):
        du_max = float(rng.uniform(0.15, 1.5))
        u_lo, u_hi = float(rng.uniform(0.0, 3.5)), float(rng.uniform(6.5, 10.0))
        x0 = float(rng.uniform(30.0, 470.0))
        w = x0 + float(rng.uniform(-3.0, 3.0))
        c = Constraints(u_min=u_lo, u_max=u_hi, du_max=du_max, y_min=0.0, y_max=max(w, x0) + 0.3)
        comp = StickSlipCompensation(band, pulse=PulsePositioner(max_excess=float(rng.uniform(0.2, 1.0))))
        ctl = ConstrainedDMC(integrating_model(), 20, 5, 80.0, c, solver="daqp", u0=5.0, compensation=comp)
        y, u = run(ctl, x0, w, 300)
        du = np.diff(np.r_[5.0, u])
        assert np.all(np.isfinite(u)) and np.all(np.isfinite(y))
        assert np.all(u >= u_lo - 1e-12) and np.all(u <= u_hi + 1e-12), case
        assert np.max(np.abs(du)) <= du_max + 1e-12, case
        assert np.max(y) <= c.y_max + 1e-9, case


def test_no_pulse_towards_a_stroke_limit_it_could_cross(band):
    # setpoint 0.1 mm below the stroke limit, piston 0.5 mm below: every pulse's expected
    # jump (>= jump0, doubled) would reach past it, so the stage holds instead
    c = Constraints(u_min=0.0, u_max=10.0, du_max=10.0, y_min=0.0, y_max=250.6)
    comp = StickSlipCompensation(band, pulse=PulsePositioner(jump0=0.3))
    ctl = ConstrainedDMC(integrating_model(), 20, 5, 80.0, c, solver="daqp", u0=5.0, compensation=comp)
    y, _ = run(ctl, 250.0, 250.5, 200)
    assert ctl._comp.fine.total_pulses == 0 and np.max(y) <= 250.6


def test_jump_map_rules():
    st = PulsePositioner()
    m = JumpMap(k=3.0, preload=st.preload)
    assert m.plan(0.05, 250.0, st) == pytest.approx(st.threshold0)          # no data: the prior
    m.learn(250.0, 0.1, 0.0, False)                                           # failed at 0.1 V
    assert m.plan(0.05, 250.0, st) == pytest.approx(0.1 + st.step_up)        # up by step_up
    m.learn(250.0, 0.12, 0.0, False)
    assert m.plan(0.05, 250.0, st) == pytest.approx(0.12 + 2 * st.step_up)   # doubled per failure
    m.learn(250.0, 0.2, 0.3, True)
    m.learn(250.0, 0.3, 0.6, True)
    assert m.plan(0.45, 250.0, st) == pytest.approx(0.25)                   # interpolated
    assert m.k == pytest.approx(3.0)
    assert m.plan(0.1, 250.0, st) == pytest.approx(0.14)                    # up from lo, below 0.2
    m.learn(250.0, 0.13, 0.0, False)
    m.learn(250.0, 0.14, 0.0, False)          # probe 0.14 + 2 step_up = 0.18, past the midpoint 0.17
    assert m.plan(0.1, 250.0, st) == pytest.approx(0.17)                    # bisects [0.14, 0.2]
    assert m.plan(0.05, 900.0, st) == pytest.approx(st.threshold0)          # far away: not local
    m.learn(250.0, 0.25, 0.0, False)          # newest wins: the breakaway at 0.2 V is dropped
    assert [o[1] for o in m.obs if o[3]] == [0.3]
    assert m.plan(50.0, 250.0, st) == st.max_excess and m.plan(-50.0, 250.0, st) >= -st.max_excess


@pytest.mark.parametrize("kwargs, match", [
    (dict(capture=0.0), "capture"), (dict(preload=1.0), "preload"), (dict(brake=-0.1), "brake"),
    (dict(width=0), "width"), (dict(rest=1.5), "rest"), (dict(tolerance=-0.01), "tolerance"),
    (dict(k_min=5.0, k_max=2.0, slope0=3.0), "k_min"), (dict(slope0=100.0), "slope0"),
    (dict(threshold0=2.0), "threshold0"), (dict(jump0=-1.0), "jump0"), (dict(max_pulses=0), "max_pulses"),
    (dict(step_up=math.nan), "step_up")])
def test_bad_settings_are_rejected_naming_the_argument(kwargs, match):
    with pytest.raises((MPCValueError, MPCTypeError), match=match):
        PulsePositioner(**kwargs)


def test_pulse_must_be_a_pulse_positioner():
    with pytest.raises(MPCTypeError, match="pulse must be a PulsePositioner"):
        StickSlipCompensation((4.3, 5.7), pulse=dict(capture=3.0))


def slew_limited(band, y_max=500.0, **pulse):
    c = Constraints(u_min=0.0, u_max=10.0, du_max=0.5, y_min=0.0, y_max=y_max)   # the bench's slew limit
    comp = StickSlipCompensation(band, pulse=PulsePositioner(**pulse))
    return ConstrainedDMC(integrating_model(), 20, 5, 80.0, c, solver="daqp", u0=5.0, compensation=comp)


@pytest.mark.parametrize("x0, dw", [(250.0, 0.1), (250.0, 1.3), (100.0, -0.6), (380.0, 0.4), (150.0, -0.08)])
def test_under_the_bench_slew_limit_the_stage_stops_instead_of_ping_ponging(band, x0, dw):
    # 0.5 V per sample: the smallest jump is 0.12-0.19 mm (0.48 at the 380 mm bump), so an
    # error below it cannot be closed by a direct pulse; from a cold map the stopping rule
    # must end in a hold (no slip, no reversal) within a bounded error, not a ping-pong
    ctl = slew_limited(band)
    w = x0 + dw
    y, u = run(ctl, x0, w, 400)
    du = np.diff(np.r_[5.0, u])
    assert np.max(np.abs(du)) <= 0.5 + 1e-12
    hunting, reversals = settle_figures(y, np.full(400, w), du, 100)
    assert hunting <= 0.002 and reversals == 0                     # the last second: at rest, no pulse
    assert abs(w - y[-1]) <= max(abs(dw), 0.5)                      # never left farther than it started
    fine = ctl._comp.fine
    assert fine.settings.stop_rule and fine.total_pulses <= 20


def test_without_the_stopping_rule_the_same_start_keeps_pulsing(band):
    # the independent answer: from 100 mm to 101.3 mm the old stage (stop_rule off) is still
    # ping-ponging by pulses in the last 2 s (measured: 0.85 mm, 11 reversals); the rule holds
    w = 101.3
    figures = []
    for rule in (None, False):
        y, u = run(slew_limited(band, stop_rule=rule), 100.0, w, 400)
        figures.append(settle_figures(y, np.full(400, w), np.diff(np.r_[5.0, u]), 200))
    assert figures[0] == (0.0, 0)
    assert figures[1][0] > 0.1 and figures[1][1] > 2


def test_a_stroke_limit_near_the_target_is_not_crossed_under_the_slew_limit(band):
    ctl = slew_limited(band, y_max=250.5)
    y, _ = run(ctl, 250.0, 250.3, 300)
    assert np.max(y) <= 250.5


def test_tight_slew_limit_picks_the_rule_and_the_slew_priors():
    from mpc.pulse import SLEW_JUMP0, SLEW_SLOPE0
    st = PulsePositioner()
    assert st.tight(0.5, 0.715) and not st.tight(1.0, 0.715) and not st.tight(math.inf, 0.715)
    tight = st.new_state(0.04, du=0.5, w=0.715).settings
    assert tight.stop_rule and tight.jump0 == SLEW_JUMP0 and tight.slope0 == SLEW_SLOPE0
    loose = st.new_state(0.04, du=1.0, w=0.715).settings
    assert loose.stop_rule is False and loose.jump0 == st.jump0 and loose.slope0 == st.slope0
    mine = PulsePositioner(jump0=0.3).new_state(0.04, du=0.5, w=0.715).settings
    assert mine.jump0 == 0.3 and mine.slope0 == SLEW_SLOPE0            # a prior the user set is kept
    forced = PulsePositioner(stop_rule=True).new_state(0.04).settings
    assert forced.stop_rule and forced.jump0 == st.jump0


def test_stopping_rule_fires_only_when_the_landing_beats_the_error():
    state = PulsePositioner(margin=0.01).new_state(0.04)
    assert state.worth_firing(0.1, 0.1, 0.2) is False           # lands 0.1 off: not better than 0.1 by 0.01
    assert state.worth_firing(0.1, 0.1, 0.195) is False         # 0.095: better, but not by the margin
    assert state.worth_firing(0.1, 0.1, 0.12) is True           # lands 0.02 off
    assert state.worth_firing(0.3, 0.45, 0.45) is True          # an overshoot on purpose, as planned


@pytest.mark.parametrize("kwargs, match", [(dict(margin=-0.01), "margin"), (dict(max_worse=0), "max_worse"),
                                           (dict(stop_rule="yes"), "stop_rule")])
def test_bad_stopping_rule_settings_are_rejected(kwargs, match):
    with pytest.raises((MPCValueError, MPCTypeError), match=match):
        PulsePositioner(**kwargs)
