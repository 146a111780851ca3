"""The Coulomb term's speed scale capped by the path's acceleration (``time_scale`` of
:class:`mpc.PathFeedforward`): the same flip in time at every feed rate, and the slow sine no
longer stuck before its reversals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpc import BENCH_CONSTRAINTS, ConstrainedDMC, Constraints, MPCValueError, PathFeedforward, SineReference, run_closed_loop
from identification import identify_plant
from mpc.friction.dead_zone_inverse import DeadZoneInverse
from plant import CylinderParams, PneumaticCylinder

from _mpc_linear_plant import integrating_plant


def _dmc(**kw):
    return ConstrainedDMC(integrating_plant().model(60), p=20, m=5, lam=80.0, constraints=BENCH_CONSTRAINTS,
                          u0=5.0, **kw)


def _preview(ref, k):
    return ref((k + np.arange(1, 21)) * 0.01)


def _after_reversal(period, k):
    """The preview ``k`` samples after the sine's first top, and its first top's sample."""
    ref = SineReference(center=250, amplitude=60, period=period, cycles=2)
    top = int(round(period / 4 / 0.01))
    return _preview(ref, top + k - 2)      # lead = 1: the preview's w[1] - w[0] is the speed at top + k


def test_the_flip_takes_the_same_time_at_every_feed_rate():
    """With the cap out of reach (a huge ``speed_scale``), the term a few samples after a
    reversal is ``tanh(dt/time_scale)``-like whatever the sine's period: the same at 2 s and
    8 s to the finite differences' error, and against the independent answer from the sine's
    derivatives (v ≈ a·dt near the top)."""
    ff = PathFeedforward(_dmc(), 0.6, speed_scale=1e9, lead=1, time_scale=0.04)
    for k in (1, 2, 4):
        fast, slow = (float(ff.feedforward(_after_reversal(T, k))[0]) for T in (2.0, 8.0))
        assert fast == pytest.approx(slow, rel=0.03)
        assert abs(fast) == pytest.approx(0.6 * math.tanh((k - 0.5) * 0.01 / 0.04), rel=0.05)
    fixed = PathFeedforward(_dmc(), 0.6, speed_scale=15.0, lead=1)   # the speed scale alone: slower at 8 s
    assert abs(fixed.feedforward(_after_reversal(8.0, 2))[0]) < 0.6 * abs(fixed.feedforward(_after_reversal(2.0, 2))[0])


def test_a_fast_path_keeps_the_fixed_speed_scale_and_a_path_without_acceleration_gets_the_full_term():
    ref = SineReference(center=250, amplitude=60, period=1.0, cycles=2)   # |a|·0.04 >= 15 mm/s near the tops
    capped = PathFeedforward(_dmc(), 0.6, speed_scale=15.0, lead=1, time_scale=0.04)
    fixed = PathFeedforward(_dmc(), 0.6, speed_scale=15.0, lead=1)
    for k in range(20, 31):
        assert capped.feedforward(_preview(ref, k))[0] == fixed.feedforward(_preview(ref, k))[0]
    ramp = 100.0 + 0.1 * np.arange(1, 21)                                 # 10 mm/s, no acceleration
    assert capped.feedforward(ramp)[0] == pytest.approx(0.6)
    assert capped.feedforward(ramp[::-1])[0] == pytest.approx(-0.6)
    assert capped.feedforward(100.0)[0] == 0.0 and capped.feedforward(np.full(20, 100.0))[0] == 0.0


@pytest.mark.parametrize("kw", [{"time_scale": 0.0}, {"time_scale": -0.01}, {"time_scale": math.nan},
                                {"time_scale": 0.04, "lead": 19}])
def test_bad_time_scale_is_refused(kw):
    with pytest.raises(MPCValueError):
        PathFeedforward(_dmc(), 0.5, **kw)


@pytest.fixture(scope="module")
def compensated_model():
    return identify_plant(DeadZoneInverse(PneumaticCylinder(CylinderParams()), 0.715), Ts=0.01, seed=0).step_response


def _sine_max(sr, period, **kw):
    ctl = PathFeedforward(ConstrainedDMC(sr, p=20, m=10, lam=100.0, constraints=BENCH_CONSTRAINTS, u0=5.0), 0.6,
                          speed_scale=15.0, lead=1, kick=0.4, **kw)
    ref = SineReference(center=250, amplitude=60, period=period, cycles=2)
    return run_closed_loop(ctl, PneumaticCylinder(CylinderParams(), x0=0.25), ref).metrics().tracking_max[0]


def test_the_slow_sine_no_longer_sticks_before_its_reversals(compensated_model):
    """The bench's cylinder on the compensated model of seed 0 (the tuning set): at 0.25 Hz the
    fixed 15 mm/s scale lets the piston stop short of each top and stay there through the
    reversal; the cap takes most of that away, and leaves the 0.5 Hz sine as it was."""
    assert _sine_max(compensated_model, 4.0, time_scale=0.04) < 0.6 * _sine_max(compensated_model, 4.0)
    assert _sine_max(compensated_model, 2.0, time_scale=0.04) == pytest.approx(_sine_max(compensated_model, 2.0),
                                                                               abs=0.02)


def test_voltage_and_slew_hold_with_the_cap_near_the_stroke_ends(compensated_model):
    """Fuzz, slow sines (where the cap is active) from 3 mm short of a stroke limit to 2 mm past it."""
    for seed in range(4):
        rng = np.random.default_rng(100 + seed)
        lo, hi = rng.uniform(5, 60), rng.uniform(440, 495)
        c = Constraints(u_min=0.0, u_max=10.0, du_max=0.5, y_min=lo, y_max=hi)
        amp, margin = rng.uniform(20, 60), rng.uniform(-2, 3)
        center = lo + margin + amp if seed % 2 else hi - margin - amp
        ref = SineReference(center=center, amplitude=amp, period=rng.uniform(3, 6), cycles=1)
        ctl = PathFeedforward(ConstrainedDMC(compensated_model, p=20, m=10, lam=float(rng.choice([30, 100])),
                                             constraints=c, u0=5.0), rng.uniform(0.4, 0.8), lead=int(rng.integers(1, 4)),
                              kick=rng.uniform(0, 0.6), time_scale=rng.uniform(0.01, 0.08))
        traj = run_closed_loop(ctl, PneumaticCylinder(CylinderParams(), x0=center / 1000), ref)
        du = np.diff(np.concatenate([[5.0], traj.u]))
        assert np.all(np.abs(du) <= 0.5 + 1e-12) and np.all((traj.u >= 0.0) & (traj.u <= 10.0))
        assert lo - 0.1 <= traj.y.min() and traj.y.max() <= hi + 0.1
