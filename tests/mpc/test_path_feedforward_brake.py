"""The slip brake of :class:`mpc.PathFeedforward` (``brake``, ``brake_gain``, ``brake_samples``):
after each previewed reversal, a measured speed beyond the path's in the new direction is
braked, within the window, per axis, and never past the hard limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpc import (BENCH_CONSTRAINTS, CircleReference, ConstrainedDMC, Constraints, MPCTypeError, MPCValueError, PathFeedforward,
                 SineReference, run_closed_loop)
from identification import identify_plant
from mpc.friction.dead_zone_inverse import DeadZoneInverse
from plant import CylinderParams, PneumaticCylinder

from _mpc_linear_plant import integrating_plant
from _mpc_multi_plant import two_axis_plant

TS = 0.01


def _dmc(**kw):
    return ConstrainedDMC(integrating_plant().model(60), p=20, m=5, lam=80.0, constraints=BENCH_CONSTRAINTS,
                          u0=5.0, **kw)


def _expected_brakes(previews, extra, brake, gain, window):
    """The brake counted by hand, per sample and axis: the direction is the sign of the path's
    speed one sample ahead (``lead = 1``), a reversal restarts the window, and inside it the
    measured speed's excess over the path's (``extra``, mm/s, along the new direction) is
    braked by ``min(brake, gain·excess)`` against that direction."""
    n, nu = extra.shape
    out, direction, since = np.zeros((n, nu)), np.zeros(nu), np.full(nu, window)
    for k in range(n):
        d = np.sign(previews[k][1] - previews[k][0])
        since = np.where((d != direction) & (direction != 0), 0, np.minimum(since + 1, window))
        direction = d
        if k > 0:
            amount = np.minimum(brake, gain * np.maximum(extra[k], 0.0))
            out[k] = np.where(since < window, -amount * direction, 0.0)
    return out


def _drive(ff, previews, extra):
    """Feed ``ff`` measurements that move at the path's previewed speed plus ``extra`` (mm/s,
    along the previewed direction); the feed-forward of every sample."""
    y = np.atleast_1d(np.asarray(previews[0][0], dtype=float)).copy()
    got = []
    for k, w in enumerate(previews):
        if k > 0:
            v = (w[1] - w[0]) / TS
            y = y + TS * (v + extra[k] * np.sign(w[1] - w[0]))
        ff.step(float(y[0]) if y.size == 1 else y.copy(), w)
        got.append(np.atleast_1d(ff.last_feedforward))
    return np.array(got)


def test_the_brake_acts_only_inside_the_window_after_each_reversal_and_only_on_an_excess():
    """One axis, a 20 mm sine (two reversals per 0.47 s): a slip of 30 mm/s beyond the path
    (braked at the cap), one of 10 mm/s (``gain·10`` V), one slower than the path (no brake),
    each placed inside and outside the window after each reversal."""
    ref = SineReference(center=250, amplitude=20, period=0.47, cycles=2)   # no top halfway between samples
    n = 100
    previews = [ref((k + np.arange(1, 21)) * TS) for k in range(n)]
    signs = np.array([np.sign(w[1] - w[0]) for w in previews])
    reversals = [k for k in range(1, n) if signs[k] != signs[k - 1]]
    assert len(reversals) == 4
    extra = np.zeros((n, 1))
    for r in reversals:
        extra[r + 1], extra[r + 2], extra[r + 3], extra[r + 4], extra[r + 8] = 30.0, 10.0, -20.0, 30.0, 30.0
    ff = PathFeedforward(_dmc(), 0.0, lead=1, brake=0.2, brake_gain=0.01, brake_samples=5)
    got = _drive(ff, previews, extra)
    want = _expected_brakes(previews, extra, 0.2, 0.01, 5)
    np.testing.assert_allclose(got, want, atol=1e-9)
    for r in reversals:                                    # the hand count, sample by sample
        d = signs[r]
        assert got[r + 1, 0] == pytest.approx(-0.2 * d) and got[r + 2, 0] == pytest.approx(-0.1 * d)
        assert got[r + 3, 0] == 0.0 and got[r + 4, 0] == pytest.approx(-0.2 * d) and got[r + 8, 0] == 0.0
    ff.reset()
    assert ff.last_feedforward == 0.0


def test_the_default_has_no_brake():
    ref = SineReference(center=250, amplitude=20, period=0.5, cycles=2)
    previews = [ref((k + np.arange(1, 21)) * TS) for k in range(60)]
    extra = np.full((60, 1), 50.0)
    assert not np.any(_drive(PathFeedforward(_dmc(), 0.0, lead=1), previews, extra))


def test_each_axis_has_its_own_brake_and_window():
    """Two axes on a circle: each reverses at its own samples; a brake of 0 on the second axis
    leaves it alone while the first is braked after its own reversals."""
    plant = two_axis_plant()
    c = Constraints(u_min=[0, 0], u_max=[10, 10], du_max=[0.5, 0.5], y_min=[0, 0], y_max=[500, 500])
    ref = CircleReference(center=(250, 250), diameter=40, period=0.6, cycles=2)
    n = 120
    previews = [np.array([ref((k + j) * TS) for j in range(1, 21)]) for k in range(n)]
    extra = np.full((n, 2), 25.0)
    for brakes in ([0.15, 0.15], [0.15, 0.0]):
        ctl = ConstrainedDMC(plant.model(80), p=20, m=10, lam=80.0, constraints=c, u0=[5, 5])
        ff = PathFeedforward(ctl, [0.0, 0.0], lead=1, brake=brakes, brake_gain=0.004, brake_samples=6)
        got = _drive(ff, previews, extra)
        want = _expected_brakes(previews, extra, np.array(brakes), 0.004, 6)
        np.testing.assert_allclose(got, want, atol=1e-9)
        assert np.count_nonzero(got[:, 0]) > 0
    assert not np.any(got[:, 1])


def test_a_refused_measurement_leaves_the_brake_state_unchanged():
    ref = SineReference(center=250, amplitude=20, period=0.5, cycles=2)
    previews = [ref((k + np.arange(1, 21)) * TS) for k in range(40)]
    ff, fresh = (PathFeedforward(_dmc(), 0.2, lead=1, brake=0.2, brake_gain=0.01, brake_samples=10) for _ in range(2))
    y, braked = 250.0, 0
    for k in range(30):
        y += 1.5 * (previews[k][1] - previews[k][0])          # faster than the path: braked after the top
        if k == 20:
            with pytest.raises(ValueError):
                ff.step(math.nan, previews[k])
        assert ff.step(y, previews[k]) == fresh.step(y, previews[k])
        assert ff.last_feedforward == fresh.last_feedforward
        braked += k >= 20 and ff.last_feedforward != ff.feedforward(previews[k])[0]
    assert braked > 0


@pytest.fixture(scope="module")
def compensated_model():
    return identify_plant(DeadZoneInverse(PneumaticCylinder(CylinderParams()), 0.715), Ts=0.01, seed=2).step_response


def _post_reversal_max(sr, brake):
    """The largest error from 0.04 to 0.3 s after each top of a 0.5 Hz, 60 mm sine after its
    first period (the slip after the breakaway), and the run's violations."""
    ctl = PathFeedforward(ConstrainedDMC(sr, p=20, m=10, lam=100.0, constraints=BENCH_CONSTRAINTS, u0=5.0), 0.6,
                          speed_scale=15.0, lead=1, kick=0.4, time_scale=0.04, brake=brake)
    ref = SineReference(center=250, amplitude=60, period=2.0, cycles=3)
    traj = run_closed_loop(ctl, PneumaticCylinder(CylinderParams(), x0=0.25), ref)
    e, t = np.abs(traj.y - traj.w), traj.t
    tops = [tt for tt in np.arange(0.5, t[-1], 1.0) if tt >= 2.0]
    m = traj.metrics()
    return max(float(np.max(e[(t >= tt + 0.04) & (t <= tt + 0.3)])) for tt in tops), \
        m.u_violations + m.du_violations + m.y_violations


def test_the_brake_takes_away_part_of_the_slip_after_the_breakaway_on_the_bench(compensated_model):
    """The bench's cylinder on a compensated model of the tuning set (seed 2): the slip after
    each breakaway overshoots the path; braked, the largest error after the tops is smaller."""
    plain, v0 = _post_reversal_max(compensated_model, 0.0)
    braked, v1 = _post_reversal_max(compensated_model, 0.1)
    assert braked < 0.85 * plain and v0 == v1 == 0


def test_voltage_slew_and_stroke_hold_with_the_brake_near_the_stroke_ends(compensated_model):
    """Fuzz: tight random stroke limits, sines from 3 mm short of a limit to 2 mm past it,
    random Coulomb term, kick and brake. Voltage and slew hold exactly (the applied command is
    clipped last); the stroke to the model's error, as without the brake."""
    for seed in range(6):
        rng = np.random.default_rng(200 + seed)
        lo, hi = rng.uniform(5, 60), rng.uniform(440, 495)
        c = Constraints(u_min=0.0, u_max=10.0, du_max=0.5, y_min=lo, y_max=hi)
        amp, margin = rng.uniform(20, 60), rng.uniform(-2, 3)
        center = lo + margin + amp if seed % 2 else hi - margin - amp
        ref = SineReference(center=center, amplitude=amp, period=rng.uniform(0.5, 3), cycles=2)
        ctl = PathFeedforward(ConstrainedDMC(compensated_model, p=20, m=10, lam=float(rng.choice([30, 100])),
                                             constraints=c, u0=5.0), rng.uniform(0.4, 0.8), lead=int(rng.integers(1, 4)),
                              kick=rng.uniform(0, 0.6), brake=rng.uniform(0.05, 0.5), brake_gain=rng.uniform(0.001, 0.02),
                              brake_samples=int(rng.integers(1, 30)))
        traj = run_closed_loop(ctl, PneumaticCylinder(CylinderParams(), x0=center / 1000), ref)
        du = np.diff(np.concatenate([[5.0], traj.u]))
        assert np.all(np.abs(du) <= 0.5 + 1e-12) and np.all((traj.u >= 0.0) & (traj.u <= 10.0))
        assert lo - 0.1 <= traj.y.min() and traj.y.max() <= hi + 0.1


@pytest.mark.parametrize("kw, err", [({"brake": -0.1}, MPCValueError), ({"brake": [0.1, 0.2]}, MPCValueError),
                                     ({"brake": math.nan}, MPCValueError), ({"brake_gain": 0.0}, MPCValueError),
                                     ({"brake_gain": -1e-3}, MPCValueError), ({"brake_gain": math.inf}, MPCValueError),
                                     ({"brake_samples": 0}, MPCValueError), ({"brake_samples": 2.5}, MPCTypeError)])
def test_bad_brake_arguments_are_refused_naming_them(kw, err):
    with pytest.raises(err, match=next(iter(kw))):
        PathFeedforward(_dmc(), 0.5, **kw)
