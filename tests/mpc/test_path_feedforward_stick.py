"""The stick hold and the lead offset of :class:`mpc.PathFeedforward` (``stick_hold``,
``stick_samples``, ``stick_speed``, ``lead_offset``): after each previewed reversal the
feed-forward is held at least at ``stick_hold`` in the new direction until the measured
breakaway, within the window, per axis; the Coulomb term read a fraction of a sample later
or earlier; never past the hard limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpc import (BENCH_CONSTRAINTS, ConstrainedDMC, Constraints, MPCTypeError, MPCValueError, PathFeedforward,
                 SineReference, run_closed_loop)
from identification import identify_plant
from mpc.friction.dead_zone_inverse import DeadZoneInverse
from plant import CylinderParams, PneumaticCylinder

from _mpc_linear_plant import integrating_plant

TS = 0.01


def _dmc(**kw):
    return ConstrainedDMC(integrating_plant().model(60), p=20, m=5, lam=80.0, constraints=BENCH_CONSTRAINTS,
                          u0=5.0, **kw)


def _sine_previews(n, period=0.47, amplitude=20.0):
    ref = SineReference(center=250, amplitude=amplitude, period=period, cycles=3)   # no top halfway between samples
    previews = [ref((k + np.arange(1, 21)) * TS) for k in range(n)]
    signs = np.array([np.sign(w[1] - w[0]) for w in previews])
    reversals = [k for k in range(1, n) if signs[k] != signs[k - 1]]
    return previews, signs, reversals


def _stuck_measurements(previews, reversals, stuck):
    """The piston follows the path's previewed speed, except that it stands for ``stuck``
    samples from each reversal (the sample of the reversal included)."""
    y, out, since = 250.0, [], 10 ** 6
    for k, w in enumerate(previews):
        since = 0 if k in reversals else since + 1
        if k > 0 and since >= stuck:
            y += w[1] - w[0]
        out.append(y)
    return np.array(out)


def test_the_hold_lasts_from_each_reversal_to_the_measured_breakaway_within_the_window():
    """No Coulomb term or kick: the feed-forward is ``stick_hold`` in the new direction from
    each previewed reversal while the measured piston stands (3 samples here), and zero from
    the sample whose measured speed shows the breakaway; a window shorter than the stall
    ends it first."""
    n = 100
    previews, signs, reversals = _sine_previews(n)
    assert len(reversals) == 4
    y = _stuck_measurements(previews, reversals, stuck=3)
    for window, held in ((12, 3), (2, 2)):
        ff = PathFeedforward(_dmc(), 0.0, lead=1, stick_hold=0.3, stick_samples=window)
        got = []
        for k, w in enumerate(previews):
            ff.step(float(y[k]), w)
            got.append(ff.last_feedforward)
        want = np.zeros(n)
        for r in reversals:
            want[r:r + held] = 0.3 * signs[r]
        np.testing.assert_allclose(got, want, atol=1e-12)


def test_the_hold_raises_the_coulomb_term_and_kick_to_its_level_and_no_further():
    """With a Coulomb term and a kick the hold adds only their shortfall: while held, the
    feed-forward along the new direction is ``max(Coulomb + kick, stick_hold)``; outside the
    hold it is the feed-forward without it, sample for sample."""
    n = 100
    previews, signs, reversals = _sine_previews(n)
    y = _stuck_measurements(previews, reversals, stuck=6)
    with_hold = PathFeedforward(_dmc(), 0.5, speed_scale=10.0, lead=1, kick=0.15, kick_samples=2, stick_hold=0.6)
    without = PathFeedforward(_dmc(), 0.5, speed_scale=10.0, lead=1, kick=0.15, kick_samples=2)
    held = np.zeros(n, dtype=bool)
    for r in reversals:
        held[r:r + 6] = True
    for k, w in enumerate(previews):
        with_hold.step(float(y[k]), w)
        without.step(float(y[k]), w)
        a, b = with_hold.last_feedforward, without.last_feedforward
        if held[k]:
            assert a * signs[k] == pytest.approx(max(b * signs[k], 0.6))
        else:
            assert a == pytest.approx(b)
    assert np.any(held)


def test_the_default_has_no_hold_and_a_moving_piston_is_not_held():
    n = 80
    previews, _, reversals = _sine_previews(n)
    stuck = _stuck_measurements(previews, reversals, stuck=4)
    moving = _stuck_measurements(previews, reversals, stuck=0)
    for ff, y in ((PathFeedforward(_dmc(), 0.0, lead=1), stuck),
                  (PathFeedforward(_dmc(), 0.0, lead=1, stick_hold=0.4), moving)):
        for k, w in enumerate(previews):
            ff.step(float(y[k]), w)
            assert ff.last_feedforward == 0.0


def test_each_axis_has_its_own_hold():
    """Two axes reversing at different samples, a hold on the first only; the second axis's
    feed-forward stays zero, the first's is held after its own reversals."""
    from _mpc_multi_plant import two_axis_plant
    c = Constraints(u_min=[0, 0], u_max=[10, 10], du_max=[0.5, 0.5], y_min=[0, 0], y_max=[500, 500])
    ctl = ConstrainedDMC(two_axis_plant().model(80), p=20, m=10, lam=80.0, constraints=c, u0=[5, 5])
    ff = PathFeedforward(ctl, [0.0, 0.0], lead=1, stick_hold=[0.3, 0.0])
    n = 100
    px, sx, rx = _sine_previews(n, period=0.47)
    py, sy, ry = _sine_previews(n, period=0.62)
    yx, yy = _stuck_measurements(px, rx, 3), _stuck_measurements(py, ry, 3)
    got = []
    for k in range(n):
        ff.step(np.array([yx[k], yy[k]]), np.column_stack([px[k], py[k]]))
        got.append(ff.last_feedforward)
    got = np.array(got)
    want = np.zeros(n)
    for r in rx:
        want[r:r + 3] = 0.3 * sx[r]
    np.testing.assert_allclose(got[:, 0], want, atol=1e-12)
    assert not np.any(got[:, 1])


def test_a_refused_measurement_leaves_the_hold_state_unchanged():
    n = 60
    previews, _, reversals = _sine_previews(n)
    y = _stuck_measurements(previews, reversals, stuck=4)
    ff, fresh = (PathFeedforward(_dmc(), 0.2, lead=1, stick_hold=0.5) for _ in range(2))
    held = 0
    for k in range(n):
        if k == reversals[0] + 1:
            with pytest.raises(ValueError):
                ff.step(math.nan, previews[k])
        assert ff.step(float(y[k]), previews[k]) == fresh.step(float(y[k]), previews[k])
        assert ff.last_feedforward == fresh.last_feedforward
        held += ff.last_feedforward != ff.feedforward(previews[k])[0]
    assert held > 0


def test_the_lead_offset_reads_the_coulomb_term_between_samples():
    """On a parabola the speed extrapolated with the acceleration is exact: an offset of one
    sample gives the Coulomb term read one sample further ahead; half a sample, the
    hand-computed ``coulomb·tanh((v + a·δ)/speed_scale)``; the kick keeps its own reversal."""
    t = (np.arange(1, 21) - 6.5) * TS
    w = 250.0 - 800.0 * t ** 2                      # top between the 6th and 7th setpoints
    one = PathFeedforward(_dmc(), 0.5, speed_scale=4.0, lead=2, lead_offset=TS).feedforward(w)
    two = PathFeedforward(_dmc(), 0.5, speed_scale=4.0, lead=3).feedforward(w)
    np.testing.assert_allclose(one, two, atol=1e-12)
    v = (w[2] - w[1]) / TS
    a = (w[3] - 2 * w[2] + w[1]) / TS ** 2
    half = PathFeedforward(_dmc(), 0.5, speed_scale=4.0, lead=2, lead_offset=-0.5 * TS).feedforward(w)
    assert half[0] == pytest.approx(0.5 * math.tanh((v - 0.5 * TS * a) / 4.0))
    assert PathFeedforward(_dmc(), 0.5, speed_scale=4.0, lead=2).feedforward(w)[0] == pytest.approx(0.5 * math.tanh(v / 4.0))


@pytest.fixture(scope="module")
def compensated_model():
    return identify_plant(DeadZoneInverse(PneumaticCylinder(CylinderParams()), 0.715), Ts=0.01, seed=2).step_response


def _stall_after_tops(sr, hold):
    """The samples the piston stands within 0.12 s after each top of a 0.5 Hz, 60 mm sine
    after its first period (the stall before the breakaway), and the run's violations."""
    ctl = PathFeedforward(ConstrainedDMC(sr, p=20, m=10, lam=100.0, constraints=BENCH_CONSTRAINTS, u0=5.0), 0.6,
                          speed_scale=15.0, lead=1, kick=0.4, time_scale=0.04, brake=0.1, stick_hold=hold)
    ref = SineReference(center=250, amplitude=60, period=2.0, cycles=3)
    traj = run_closed_loop(ctl, PneumaticCylinder(CylinderParams(), x0=0.25), ref)
    y, t = traj.y.ravel(), traj.t
    standing = np.concatenate([[False], np.abs(np.diff(y)) < 1e-3])
    tops = [tt for tt in np.arange(0.5, t[-1], 1.0) if tt >= 2.0]
    m = traj.metrics()
    return sum(int(np.count_nonzero(standing[(t > tt + 1e-9) & (t <= tt + 0.12)])) for tt in tops), \
        m.u_violations + m.du_violations + m.y_violations


def test_the_hold_shortens_the_stall_after_each_top_on_the_bench(compensated_model):
    """The bench's cylinder on a compensated model of the tuning set (seed 2): after each top
    the piston stands until the force reaches the static friction; held at the band's level
    past the kick, it breaks away sooner."""
    plain, v0 = _stall_after_tops(compensated_model, 0.0)
    held, v1 = _stall_after_tops(compensated_model, 0.68)
    assert held < plain and v0 == v1 == 0


def test_voltage_slew_and_stroke_hold_with_the_stick_hold_near_the_stroke_ends(compensated_model):
    """Fuzz: tight random stroke limits, sines from 3 mm short of a limit to 2 mm past it,
    random Coulomb term, kick, brake, stick hold and lead offset. Voltage and slew hold exactly
    (the applied command is clipped last); the stroke to the model's error."""
    for seed in range(6):
        rng = np.random.default_rng(300 + seed)
        lo, hi = rng.uniform(5, 60), rng.uniform(440, 495)
        c = Constraints(u_min=0.0, u_max=10.0, du_max=0.5, y_min=lo, y_max=hi)
        amp, margin = rng.uniform(20, 60), rng.uniform(-2, 3)
        center = lo + margin + amp if seed % 2 else hi - margin - amp
        ref = SineReference(center=center, amplitude=amp, period=rng.uniform(0.5, 3), cycles=2)
        ctl = PathFeedforward(ConstrainedDMC(compensated_model, p=20, m=10, lam=float(rng.choice([30, 100])),
                                             constraints=c, u0=5.0), rng.uniform(0.4, 0.8), lead=int(rng.integers(1, 4)),
                              kick=rng.uniform(0, 0.6), brake=rng.uniform(0, 0.3), stick_hold=rng.uniform(0.3, 1.5),
                              stick_samples=int(rng.integers(1, 30)), stick_speed=rng.uniform(0.5, 10),
                              lead_offset=rng.uniform(-TS, TS), time_scale=0.04)
        traj = run_closed_loop(ctl, PneumaticCylinder(CylinderParams(), x0=center / 1000), ref)
        du = np.diff(np.concatenate([[5.0], traj.u]))
        assert np.all(np.abs(du) <= 0.5 + 1e-12) and np.all((traj.u >= 0.0) & (traj.u <= 10.0))
        assert lo - 0.1 <= traj.y.min() and traj.y.max() <= hi + 0.1


@pytest.mark.parametrize("kw, err, name", [
    ({"stick_hold": -0.1}, MPCValueError, "stick_hold"), ({"stick_hold": [0.1, 0.2]}, MPCValueError, "stick_hold"),
    ({"stick_hold": math.nan}, MPCValueError, "stick_hold"), ({"stick_samples": 0}, MPCValueError, "stick_samples"),
    ({"stick_samples": 2.5}, MPCTypeError, "stick_samples"), ({"stick_speed": 0.0}, MPCValueError, "stick_speed"),
    ({"stick_speed": -1.0}, MPCValueError, "stick_speed"), ({"stick_speed": math.inf}, MPCValueError, "stick_speed"),
    ({"lead_offset": 0.011}, MPCValueError, "lead_offset"), ({"lead_offset": -0.02}, MPCValueError, "lead_offset"),
    ({"lead_offset": math.nan}, MPCValueError, "lead_offset"), ({"lead_offset": "0"}, MPCTypeError, "lead_offset"),
    ({"lead_offset": 0.005, "lead": 19}, MPCValueError, "lead")])
def test_bad_stick_and_offset_arguments_are_refused_naming_them(kw, err, name):
    with pytest.raises(err, match=name):
        PathFeedforward(_dmc(), 0.5, **kw)


@pytest.mark.parametrize("argv, name", [(["--lead-offset-axis", "0.02"], "--lead-offset-axis"),
                                        (["--lead-offset", "-0.011"], "--lead-offset"),
                                        (["--stick-hold-axis", "-0.1"], "--stick-hold-axis"),
                                        (["--stick-hold", "nan"], "--stick-hold"),
                                        (["--stick-samples", "0"], "--stick-samples")])
def test_the_contour_command_refuses_bad_stick_and_offset_options_naming_them(argv, name, capsys):
    from mpc.cli import main
    with pytest.raises(SystemExit):
        main(["contour", *argv])
    assert name in capsys.readouterr().err


def test_the_one_axis_row_gets_the_settings_stick_hold_and_offset_and_the_gantry_its_own():
    from mpc.experiments.contour import ContourSettings, _feedforward
    s = ContourSettings(stick_hold=0.2, stick_hold_axis=0.5, lead_offset=0.001, lead_offset_axis=-0.003)
    axis, gantry = _feedforward(_dmc(), s, axis=True), _feedforward(_dmc(), s)
    assert axis.stick_hold.tolist() == [0.5] and axis.lead_offset == -0.003
    assert gantry.stick_hold.tolist() == [0.2] and gantry.lead_offset == 0.001
