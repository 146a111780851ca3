"""PulsePositioner (mpc.friction.pulse): the fine-positioning stage of StickSlipCompensation. It reaches
the tolerance from a stuck start on the bench (friction bumps included), keeps every hard limit,
is deterministic, hands back to the controller on a new setpoint, and rejects bad settings."""

import math
from dataclasses import replace

import numpy as np
import pytest

from identification import estimate_dead_band, identify_plant
from mpc import (BENCH_CONSTRAINTS, DMC, Constraints, ConstrainedDMC, MPCTypeError, MPCValueError, PulsePositioner,
                 StepResponse, StickSlipCompensation, paper_reference, run_closed_loop)
from mpc.loop.metrics import settle_figures
from mpc.friction.pulse import PRELOAD_MAX, SLEW_JUMP0, SLEW_SLOPE0, FreePolicy, InFlight, JumpMap, SlewLimitedPolicy, Stop
from plant import HEAVY_BENCH, CylinderParams, PneumaticCylinder

TS = 0.01


def policy(settings):
    """The policy the resolved settings select (the free one, or the one under a tight slew limit)."""
    return (SlewLimitedPolicy if settings.stop_rule else FreePolicy)(settings)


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
    comp = StickSlipCompensation(band, scale=1.0, pulse=PulsePositioner(**pulse))
    return comp.wrap(DMC(integrating_model(), 20, 20, 80.0, u0=5.0, u_min=0.0, u_max=10.0))


@pytest.mark.parametrize("x0, dw, n", [(250.0, 1.3, 250), (100.0, -2.0, 250), (400.0, 0.12, 250),
                                       (150.0, -0.08, 250), (120.0, -0.7, 250), (380.0, 0.4, 350)])
def test_reaches_the_tolerance_from_a_stuck_start_and_stops_pulsing(band, x0, dw, n):
    ctl = dmc(band)
    w = x0 + dw
    y, u = run(ctl, x0, w, n)
    last = slice(n - 50, n)
    fine = ctl._comp.fine
    if fine.stopped == "tolerance":
        assert np.max(np.abs(w - y[last])) <= 0.04                    # the hold band (default tolerance)
    else:
        # a crossing the landing precision shown cannot beat is refused and the stage holds
        # (from 100 mm to 98 mm: 0.05 mm left, the default bench's target)
        assert fine.stopped == "no closer landing" and (x0, dw) == (100.0, -2.0)
        assert np.max(np.abs(w - y[last])) <= 0.05 + 1e-9
    hunting, reversals = settle_figures(y, np.full(n, w), np.diff(np.r_[5.0, u]), 50)
    assert hunting <= 0.002 and reversals == 0                          # at rest, no more pulses
    assert np.all(u[last] == pytest.approx(5.0))                        # holding at neutral
    assert 1 <= fine.total_pulses <= 20 and fine.engaged


def test_plain_dmc_from_the_same_stuck_start_misses_the_tolerance(band):
    # the independent answer the stage is measured against: the DMC alone does not get there
    ctl = StickSlipCompensation(band, scale=1.0, pulse=None).wrap(
        DMC(integrating_model(), 20, 20, 80.0, u0=5.0, u_min=0.0, u_max=10.0))
    y, _ = run(ctl, 250.0, 251.3, 250)
    assert np.max(np.abs(251.3 - y[-50:])) > 0.04


def test_hands_back_to_the_controller_on_a_new_setpoint_and_takes_over_again(band, bench_model):
    comp = StickSlipCompensation(band, pulse=PulsePositioner())
    ctl = comp.wrap(DMC(bench_model, 20, 20, 80.0, u0=5.0, u_min=0.0, u_max=10.0))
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
        ctl = comp.wrap(ConstrainedDMC(integrating_model(), 20, 5, 80.0, c, solver="daqp", u0=5.0))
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
    ctl = comp.wrap(ConstrainedDMC(integrating_model(), 20, 5, 80.0, c, solver="daqp", u0=5.0))
    y, _ = run(ctl, 250.0, 250.5, 200)
    assert ctl._comp.fine.total_pulses == 0 and np.max(y) <= 250.6


def test_jump_map_rules():
    st = PulsePositioner()
    m = JumpMap(k=3.0, preload=st.preload)
    assert policy(st).plan(m, 0.05, 250.0) == pytest.approx(st.threshold0)          # no data: the prior
    m.learn(250.0, 0.1, 0.0, False)                                           # failed at 0.1 V
    assert policy(st).plan(m, 0.05, 250.0) == pytest.approx(0.1 + st.step_up)        # up by step_up
    m.learn(250.0, 0.12, 0.0, False)
    assert policy(st).plan(m, 0.05, 250.0) == pytest.approx(0.12 + 2 * st.step_up)   # doubled per failure
    m.learn(250.0, 0.2, 0.3, True)
    m.learn(250.0, 0.3, 0.6, True)
    assert policy(st).plan(m, 0.45, 250.0) == pytest.approx(0.25)                   # interpolated
    assert m.k == pytest.approx(3.0)
    assert policy(st).plan(m, 0.1, 250.0) == pytest.approx(0.14)                    # up from lo, below 0.2
    m.learn(250.0, 0.13, 0.0, False)
    m.learn(250.0, 0.14, 0.0, False)          # probe 0.14 + 2 step_up = 0.18, past the midpoint 0.17
    assert policy(st).plan(m, 0.1, 250.0) == pytest.approx(0.17)                    # bisects [0.14, 0.2]
    assert policy(st).plan(m, 0.05, 900.0) == pytest.approx(st.threshold0)          # far away: not local
    m.learn(250.0, 0.25, 0.0, False)          # newest wins: the breakaway at 0.2 V is dropped
    assert [o.excess for o in m.obs if o.moved] == [0.3]
    assert policy(st).plan(m, 50.0, 250.0) == st.max_excess and policy(st).plan(m, -50.0, 250.0) >= -st.max_excess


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
    comp = StickSlipCompensation(band, scale=1.0, pulse=PulsePositioner(**pulse))
    return comp.wrap(ConstrainedDMC(integrating_model(), 20, 5, 80.0, c, solver="daqp", u0=5.0))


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
    assert fine.stopped in ("tolerance", "no closer landing", "max_worse")     # why it holds
    assert (fine.stopped == "tolerance") == (abs(w - y[-1]) <= 0.04)


def test_without_the_stopping_rule_the_same_start_keeps_pulsing(band):
    # the independent answer: from 100 mm to 101.3 mm the old stage (stop_rule off, and the
    # free policy without its precision check of a crossing, cross_precision=0) is still
    # ping-ponging by pulses in the last 2 s (measured: 0.85 mm, 11 reversals); the rule holds
    w = 101.3
    figures = []
    for settings in (dict(stop_rule=None), dict(stop_rule=False, cross_precision=0.0)):
        y, u = run(slew_limited(band, **settings), 100.0, w, 400)
        figures.append(settle_figures(y, np.full(400, w), np.diff(np.r_[5.0, u]), 200))
    assert figures[0] == (0.0, 0)
    assert figures[1][0] > 0.1 and figures[1][1] > 2


def test_a_stroke_limit_near_the_target_is_not_crossed_under_the_slew_limit(band):
    ctl = slew_limited(band, y_max=250.5)
    y, _ = run(ctl, 250.0, 250.3, 300)
    assert np.max(y) <= 250.5


def test_tight_slew_limit_picks_the_rule_and_the_slew_priors():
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
    rule = SlewLimitedPolicy(PulsePositioner(margin=0.01))
    assert rule.worth_firing(0.1, 0.1, 0.2) is False           # lands 0.1 off: not better than 0.1 by 0.01
    assert rule.worth_firing(0.1, 0.1, 0.195) is False         # 0.095: better, but not by the margin
    assert rule.worth_firing(0.1, 0.1, 0.12) is True           # lands 0.02 off
    assert rule.worth_firing(0.3, 0.45, 0.45) is True          # an overshoot on purpose, as planned


@pytest.mark.parametrize("kwargs, match", [(dict(margin=-0.01), "margin"), (dict(max_worse=0), "max_worse"),
                                           (dict(stop_rule="yes"), "stop_rule"),
                                           (dict(cross_precision=-0.1), "cross_precision"),
                                           (dict(cross_precision=math.nan), "cross_precision")])
def test_bad_stopping_rule_settings_are_rejected(kwargs, match):
    with pytest.raises((MPCValueError, MPCTypeError), match=match):
        PulsePositioner(**kwargs)


# --- the map's rules under a tight slew limit (stop_rule) and the preload's -----------------

def tight_settings():
    st = PulsePositioner()
    return st.new_state(0.04, du=0.5, w=0.715).settings      # stop_rule, SLEW_JUMP0, SLEW_SLOPE0


def test_inside_the_threshold_bracket_the_jump_is_interpolated_not_extrapolated():
    # default bench, 400 mm, seed 0 (docs/precision.md): failed at 0.068 V, 0.508 mm at 0.106 V,
    # 0.179 mm left. Extrapolated down with the slope the map expected 0.38 mm at the bracket's
    # midpoint and the stopping rule held; under the rule the jump inside the bracket is
    # interpolated between (lo, jump0) and the smallest breakaway
    tight = tight_settings()
    m = JumpMap(k=tight.slope0, preload=tight.preload)
    m.learn(400.0, 0.068, 0.0, False)
    m.learn(400.0, 0.106, 0.508, True)
    a = policy(tight).plan(m, 0.179, 400.0)
    assert a == pytest.approx(0.068 + 0.005)         # interpolated 0.0711, at least lo + RESOLVED/2
    assert policy(tight).expect(m, a, 400.0) == pytest.approx(tight.jump0 + 0.358 * 0.005 / 0.038)   # 0.197 mm
    loose = replace(tight, stop_rule=False)           # the rule of the paper DMC, unchanged
    assert policy(loose).plan(m, 0.179, 400.0) == pytest.approx(0.087)                  # bisection
    assert policy(loose).expect(m, 0.087, 400.0) == pytest.approx(0.508 + tight.slope0 * (0.087 - 0.106))   # 0.38
    # a wider bracket: the plan lands on the wanted jump by the interpolation
    m = JumpMap(k=tight.slope0, preload=tight.preload)
    m.learn(250.0, 0.05, 0.0, False)
    m.learn(250.0, 0.15, 0.60, True)
    a = policy(tight).plan(m, 0.30, 250.0)
    assert a == pytest.approx(0.05 + 0.1 * (0.30 - tight.jump0) / (0.60 - tight.jump0))
    assert policy(tight).expect(m, a, 250.0) == pytest.approx(0.30)
    # after a failure in a row: at least the doubling probe, never past the bracket's midpoint
    m.learn(250.0, a, 0.0, False)
    interp = a + (0.15 - a) * (0.30 - tight.jump0) / (0.60 - tight.jump0)
    assert policy(tight).plan(m, 0.30, 250.0) == pytest.approx(max(interp, min(a + tight.step_up, 0.5 * (a + 0.15))))
    m.learn(250.0, 0.14, 0.0, False)                  # a second one: the probe (doubled) wins, capped
    assert policy(tight).plan(m, 0.30, 250.0) == pytest.approx(0.145)     # at the midpoint of [0.14, 0.15]


def test_a_cold_map_expects_from_the_threshold_its_failures_reached():
    # heavy bench, 150 mm: two failures (0.133, 0.186 V); the plan assumes the threshold at the
    # doubling probe above them, and under the rule the expectation does the same (before: 1.18 mm
    # expected for a planned 0.365 mm, and the stage held 0.365 mm away)
    tight = tight_settings()
    m = JumpMap(k=tight.slope0, preload=tight.preload)
    m.learn(150.0, 0.133, 0.0, False)
    m.learn(150.0, 0.186, 0.0, False)
    a = policy(tight).plan(m, 0.365, 150.0)
    assert a == pytest.approx(0.186 + 2 * tight.step_up + (0.365 - tight.jump0) / tight.slope0)
    assert policy(tight).expect(m, a, 150.0) == pytest.approx(0.365)
    loose = replace(tight, stop_rule=False)
    assert policy(loose).expect(m, a, 150.0) == pytest.approx(tight.jump0 + tight.slope0 * (a - tight.threshold0))


def drive_one_pulse(state, y, w, wb):
    """Offsets the stage asks for from rest until its pulse has been fired (the piston held)."""
    offsets = []
    for _ in range(40):
        offsets.append(state.target(y, w, 0.0, lambda _y: (wb, wb)))
        if state.phase == "brake":
            offsets.append(state.target(y, w, 0.0, lambda _y: (wb, wb)))
            return offsets
    raise AssertionError("no pulse fired")


def test_a_negative_excess_lowers_the_preload_with_the_pulse():
    # the band is narrower than estimated here: a breakaway at -0.1 V, a failure at -0.2 V.
    # Under the rule the preload moves down with the excess, so the pulse stays above it
    wb = 0.715
    for tight, expect_preload, expect_peak in ((True, None, None), (False, 0.9 * wb, 0.9 * wb)):
        state = (PulsePositioner().new_state(0.04, du=0.5, w=wb) if tight else PulsePositioner().new_state(0.04))
        state.maps[1.0].learn(250.0, -0.2, 0.0, False)
        state.maps[1.0].learn(250.0, -0.1, 0.5, True)
        offsets = drive_one_pulse(state, 250.0, 250.3, wb)
        a = state.in_flight.excess
        assert a < 0.0
        preload, peak, brake = offsets[-3], offsets[-2], offsets[-1]
        if tight:
            assert preload == pytest.approx(0.9 * wb + a) and peak == pytest.approx(wb + a)
            assert preload < peak < wb                          # inside the estimated band, above the preload
        else:                                                   # as before: the pulse no higher than the preload
            assert preload == pytest.approx(expect_preload) and peak == pytest.approx(expect_peak)
        assert brake == pytest.approx(-0.7 * wb)


def held_command_moves(offset, x0_mm, du=0.5, n=100):
    cyl = PneumaticCylinder(x0=x0_mm / 1000.0)
    u = 5.0
    for _ in range(30):
        y0 = cyl.step(u, TS)
    for _ in range(n):
        u += min(max(5.0 + offset - u, -du), du)
        y = cyl.step(u, TS)
    return y - y0


def test_at_the_120_mm_bump_the_raised_preload_lets_a_pulse_break_away_under_the_bench_slew_limit(band):
    wb = band.at(120.0)[1]
    # the independent answer: from the 0.9 preload a one-sample pulse reaches at most
    # preload + 0.5 V, which does not break the piston away at the bump ...
    cyl = PneumaticCylinder(x0=0.12)
    u = 5.0
    for _ in range(30):
        y0 = cyl.step(u, TS)
    for target in [5.0 + 0.9 * wb] * 6 + [5.0 + 0.9 * wb + 0.5] + [5.0] * 40:
        u += min(max(target - u, -0.5), 0.5)
        y = cyl.step(u, TS)
    assert abs(y - y0) <= 2e-3
    # ... and the highest preload the stage raises to is safe: held, it does not move
    for x0 in (100.0, 120.0, 250.0, 400.0):
        for side in (0, 1):
            w = band.at(x0)[side]
            assert abs(held_command_moves((1 if side else -1) * PRELOAD_MAX * w, x0)) <= 2e-3, (x0, side)
    # closed loop, stuck at 120 mm, 0.5 mm below the setpoint: before, 20 pulses that never
    # broke away (0.5 mm left); with the raised preload a pulse breaks away and lands closer
    w = 120.5
    y, u = run(slew_limited(band), 120.0, w, 400)
    du = np.diff(np.r_[5.0, u])
    assert np.max(np.abs(du)) <= 0.5 + 1e-12
    assert abs(w - y[-1]) <= 0.1
    hunting, reversals = settle_figures(y, np.full(400, w), du, 100)
    assert hunting <= 0.002 and reversals == 0
    assert np.max(u) <= 5.0 + wb + 0.5 + 1e-9 and np.max(u) > 5.0 + 0.9 * wb + 0.5


# --- the crossing rules under the stopping rule (docs/precision.md) ----------------------------

def test_a_cold_side_takes_the_other_sides_jump_seen_here_and_crosses():
    # heavy bench, 300 mm, seed 4: a downward pulse overshot to +0.32 mm; upwards nothing known
    # anywhere, so the stage searched upwards from a cold map (two failures, then 0.87 mm: an
    # unplanned slip, max_worse, 0.55 mm left). The downward jump seen here (0.565 mm) stands
    # in for the upward one: 0.32 mm is below it, so the pulse aims past by that jump
    state = PulsePositioner().new_state(0.04, du=0.5, w=1.07)
    state.maps[-1.0].learn(300.0, 0.21, 0.565, True)
    assert state.wanted_jump(0.32, 299.68) == (1.0, pytest.approx(0.32 + 0.565))
    loose = PulsePositioner().new_state(0.04)             # no slew limit: unchanged
    loose.maps[-1.0].learn(300.0, 0.21, 0.565, True)
    assert loose.wanted_jump(0.32, 299.68) == (1.0, pytest.approx(0.32))


def test_jumps_seen_only_elsewhere_along_the_stroke_do_not_start_a_crossing():
    # two rules were dropped (docs/pulse.md: they helped only the tuning seeds): the threshold
    # jump a search found elsewhere and the other side's jump seen anywhere no longer stand in
    # for a jump seen near the position; only a jump seen there starts a crossing
    state = PulsePositioner().new_state(0.04, du=0.5, w=0.715)
    state.maps[-1.0].learn(300.0, 0.10, 0.0, False)
    state.maps[-1.0].learn(300.0, 0.11, 0.17, True)      # downwards: the threshold found at 300 mm
    state.maps[1.0].learn(150.0, 0.42, 2.2, True)         # 150 mm: one big jump upwards, 0.064 mm short
    assert state.wanted_jump(0.064, 149.936) == (1.0, pytest.approx(0.064))
    state.maps[-1.0].learn(155.0, 0.12, 0.17, True)      # a downward jump seen near 150 mm
    assert state.wanted_jump(0.064, 149.936) == (1.0, pytest.approx(0.064 + 0.17))


def crossing_state(**settings):
    # heavy bench, 400 mm, seed 4: upwards 0.72 mm at 0.28 V, downwards 0.99 mm at 0.34 V; the
    # piston 0.059 mm above the setpoint, so a downward pulse cannot land: cross by the 0.72 mm
    state = PulsePositioner(**settings).new_state(0.04, du=0.5, w=1.2)
    state.maps[1.0].learn(400.0, 0.276, 0.724, True)
    state.maps[-1.0].learn(400.0, 0.338, 0.986, True)
    return state


def test_a_crossing_fires_only_when_the_error_exceeds_the_landing_precision_shown():
    # the pulses so far missed their expected jumps by 0.06-0.14 mm; a crossing of 0.059 mm (two
    # legs, each missing by about that) went on as a ping-pong of 0.7-1.3 mm jumps into the
    # settle window (hunting 0.90 mm). Under cross_precision x precision the stage does not cross
    state = crossing_state()
    assert state.precision == 0.0                             # nothing shown yet: cross
    assert state.wanted_jump(-0.059, 400.059) == (-1.0, pytest.approx(0.059 + 0.724))
    state.misses = [0.06]
    assert state.precision == 0.0                             # one miss is not a precision yet
    state.misses = [0.06, 0.14, 0.10]
    assert state.precision == pytest.approx(0.10)             # the median of the last three
    assert state.wanted_jump(-0.059, 400.059) == (-1.0, pytest.approx(0.059))     # 0.059 <= 0.07
    assert state.wanted_jump(-0.075, 400.075) == (-1.0, pytest.approx(0.075 + 0.724))   # above it
    off = crossing_state(cross_precision=0.0)
    off.misses = [0.06, 0.14, 0.10]
    assert off.wanted_jump(-0.059, 400.059) == (-1.0, pytest.approx(0.059 + 0.724))


def test_the_precision_is_learnt_from_breakaways_planned_from_a_local_map():
    state = PulsePositioner().new_state(0.04, du=0.5, w=1.2)
    # a cold plan (nothing near 400 mm): its miss is the prior's error, not the precision
    state.in_flight = InFlight(1.0, 0.2, start=400.0, error=1.0, expected=0.8, crossing=False, warm=False)
    state.observe(401.2, 401.0)
    assert state.misses == []
    for jump, expected in ((0.70, 0.66), (0.0, 0.5), (0.90, 0.78), (0.50, 0.52), (0.61, 0.60)):
        state.in_flight = InFlight(1.0, 0.25, start=400.0, error=1.0, expected=expected, crossing=False, warm=True)
        state.observe(400.0 + jump, 401.0)
    # the failure (no breakaway) is no miss; the last PRECISION_MEMORY are kept
    assert state.misses == pytest.approx([0.12, 0.02, 0.01])
    assert state.precision == pytest.approx(0.02)


HEAVY_CONTROLLERS = {
    "constrained": lambda sr: ConstrainedDMC(sr, 20, 20, 80.0, BENCH_CONSTRAINTS, u0=5.0),
    "paper": lambda sr: DMC(sr, 20, 20, 80.0, u0=5.0, u_min=0.0, u_max=10.0),
}


@pytest.mark.parametrize("controller, seed", [("constrained", 4), ("paper", 48)])
def test_heavy_bench_closed_loop_the_precision_check_ends_the_ping_pong_of_crossings(controller, seed):
    # the independent answer: the same run (heavy bench, paper reference) with the check off
    # (cross_precision=0) ping-pongs by crossings at 400 mm into the settle window; with it the
    # stage holds within the heavy target, 0.2 mm, on every plateau. Under the bench slew limit
    # (constrained DMC, seed 4) the stopping rule then judges the direct pulse; without a slew
    # limit (paper DMC, free policy, development seed 48) the stage holds when it refuses a
    # crossing (measured: docs/pulse.md)
    heavy = HEAVY_BENCH
    sr = identify_plant(PneumaticCylinder(heavy), Ts=TS, seed=seed).step_response
    db = estimate_dead_band(PneumaticCylinder(heavy), Ts=TS, seed=seed)
    figures = {}
    default = PulsePositioner().cross_precision
    for cp in (default, 0.0):
        comp = StickSlipCompensation(db, scale=0.5, pulse=PulsePositioner(cross_precision=cp))
        ctl = comp.wrap(HEAVY_CONTROLLERS[controller](sr))
        figures[cp] = run_closed_loop(ctl, PneumaticCylinder(heavy, x0=0.1), paper_reference(), Ts=TS).metrics()
    on, off = figures[default], figures[0.0]
    assert on.sse <= 0.2 and on.hunting <= 0.05 and on.reversals <= 2
    assert on.du_violations == 0 or controller == "paper"       # the paper DMC has no slew limit
    assert off.hunting > 0.3 and off.sse > on.sse
    assert off.sse > 0.4 or controller == "paper"


def test_without_a_tight_slew_limit_a_refused_crossing_holds_instead_of_searching():
    # the free policy (paper DMC) had no precision check: on the heavy bench a crossing of an
    # error below the smallest jump seen (0.4-0.7 mm jumps, missing their aim by about 0.1 mm)
    # went on as a ping-pong into the settle window. Now a crossing is refused as under the
    # slew limit, and since the free policy has no stopping rule to judge the direct pulse
    # that would replace it (a search below the smallest jump, with failures and slips), it holds
    widths = lambda y: (0.8, 0.8)                   # noqa: E731 (the band's half-widths, V)
    state = crossing_state()                          # under the slew limit: the stopping rule judges
    loose = PulsePositioner().new_state(0.04)        # no slew limit: the free policy
    loose.maps[1.0].learn(400.0, 0.276, 0.724, True)
    loose.maps[-1.0].learn(400.0, 0.338, 0.986, True)
    assert isinstance(loose.policy, FreePolicy) and not isinstance(loose.policy, SlewLimitedPolicy)
    assert loose.aim(-0.059, 400.059) == (-1.0, pytest.approx(0.059 + 0.724), False)   # nothing shown: cross
    for st in (state, loose):
        st.misses = [0.06, 0.14, 0.10]             # precision 0.10 mm: 0.059 <= 0.7 x 0.10
        assert st.aim(-0.059, 400.059) == (-1.0, pytest.approx(0.059), True)
        assert st.aim(-0.075, 400.075) == (-1.0, pytest.approx(0.075 + 0.724), False)
    offsets = [loose.target(400.059, 400.0, 0.0, widths) for _ in range(30)]
    assert offsets == [0.0] * 30 and loose.pulses == 0 and loose.stopped is Stop.NO_CLOSER_LANDING
    # a larger error is crossed by the free policy too
    assert loose.target(400.075, 400.0, 0.0, widths) == 0.0          # planned at rest: preload next
    assert loose.pulses == 1 and loose.in_flight is not None and loose.in_flight.crossing
