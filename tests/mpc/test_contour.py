"""The path feed-forward, the independent-axes baseline and the ``contour`` command (issue 28)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpc import (BENCH_CONSTRAINTS, CircleReference, ConstrainedDMC, Constraints, MPCTypeError, MPCValueError, PathFeedforward,
                 SineReference, run_closed_loop, supply_limit)
from mpc.cli import main
from mpc.experiments.contour import ContourModels
from mpc.controllers.multivariable import IndependentAxes
from identification import identify_plant
from mpc.friction.dead_zone_inverse import DeadZoneInverse
from plant import CylinderParams, PneumaticCylinder

from _mpc_linear_plant import integrating_plant
from _mpc_multi_plant import two_axis_plant


def _dmc(**kw):
    return ConstrainedDMC(integrating_plant().model(60), p=20, m=5, lam=80.0, constraints=BENCH_CONSTRAINTS,
                          u0=5.0, **kw)


def test_feedforward_follows_the_previewed_direction_of_each_axis():
    ff = PathFeedforward(_dmc(), 0.5, speed_scale=5.0, lead=3)
    ramp = 100.0 + 0.1 * np.arange(1, 21)                    # 10 mm/s
    assert ff.feedforward(ramp)[0] == pytest.approx(0.5 * math.tanh(2.0))
    assert ff.feedforward(ramp[::-1])[0] == pytest.approx(-0.5 * math.tanh(2.0))
    assert ff.feedforward(100.0)[0] == 0.0                    # a held setpoint: no direction


def test_applied_command_keeps_the_hard_limits_and_the_model_records_it_without_the_feedforward():
    ctl = _dmc()
    ff = PathFeedforward(ctl, 0.8, lead=1)
    plant = integrating_plant(u_ref=5.0, y0=250.0)
    ref = SineReference(center=250, amplitude=60, period=0.5, cycles=2)
    traj = run_closed_loop(ff, plant, ref)
    du = np.diff(np.concatenate([[5.0], traj.u]))
    assert np.all(np.abs(du) <= 0.5 + 1e-12) and np.all((traj.u >= 0.0) & (traj.u <= 10.0))
    last_w = ref((traj.t[-1] / 0.01 + np.arange(1, 21)) * 0.01)
    assert ctl.u_prev == pytest.approx(min(max(traj.u[-1] - ff.feedforward(last_w)[0], 0.0), 10.0))


def test_feedforward_cancels_a_coulomb_like_input_offset():
    """A plant whose input loses ``c·sign(v)`` (sliding friction): with the feed-forward the
    sine is tracked closer than without it."""
    class Friction:
        Ts = 0.01

        def __init__(self):
            self.inner, self.y_last = integrating_plant(u_ref=5.0, y0=250.0), 250.0

        def reset(self):
            self.__init__()

        def measure(self):
            return self.inner.measure()

        def step(self, u, Ts=0.01):
            v = self.inner.measure() - self.y_last
            self.y_last = self.inner.measure()
            return self.inner.step(u - 0.4 * math.tanh(v / 0.05), Ts)

    ref = SineReference(center=250, amplitude=40, period=1.0, cycles=3)
    plain = run_closed_loop(_dmc(), Friction(), ref).metrics().tracking_max[0]
    fed = run_closed_loop(PathFeedforward(_dmc(), 0.4, lead=1), Friction(), ref).metrics().tracking_max[0]
    assert fed < 0.7 * plain


def test_kick_starts_at_each_previewed_reversal_in_the_new_direction_and_lasts_kick_samples():
    """Against the reversals counted by hand from the previewed speed ``lead`` samples
    ahead: the pulse is ``kick`` in the new direction on the ``kick_samples`` samples from
    the one whose preview first shows the new sign, zero elsewhere (no Coulomb term here)."""
    ff = PathFeedforward(_dmc(), 0.0, lead=2, kick=0.3, kick_samples=3)
    plant = integrating_plant(u_ref=5.0, y0=250.0)
    ref = SineReference(center=250, amplitude=20, period=0.5, cycles=2)
    y, got, sign = 250.0, [], []
    for k in range(100):
        w = ref((k + np.arange(1, 21)) * 0.01)
        y = plant.step(ff.step(y, w), 0.01)
        got.append(ff.last_feedforward)
        sign.append(np.sign(w[2] - w[1]))
    expected = np.zeros(100)
    for k in range(1, 100):
        if sign[k] != sign[k - 1]:
            expected[k:k + 3] = 0.3 * sign[k]
    assert np.count_nonzero(expected) == 4 * 3          # two reversals per period, two periods
    np.testing.assert_allclose(got, expected)
    ff.reset()
    assert ff.last_feedforward == 0.0


def test_a_refused_measurement_leaves_the_reversal_count_unchanged():
    ref = SineReference(center=250, amplitude=20, period=0.5, cycles=2)
    ff, fresh = (PathFeedforward(_dmc(), 0.2, lead=2, kick=0.3, kick_samples=1) for _ in range(2))
    preview = lambda k: ref((k + np.arange(1, 21)) * 0.01)
    k = 0
    while preview(k + 1)[2] - preview(k + 1)[1] >= 0.0:    # the sine starts upwards
        ff.step(250.0, preview(k)), fresh.step(250.0, preview(k))
        k += 1
    ff.step(250.0, preview(k)), fresh.step(250.0, preview(k))
    with pytest.raises(ValueError):                       # the sample whose preview shows the reversal
        ff.step(math.nan, preview(k + 1))
    assert ff.step(250.0, preview(k + 1)) == fresh.step(250.0, preview(k + 1))
    assert ff.last_feedforward == fresh.last_feedforward and abs(fresh.last_feedforward) > 0.3


def test_the_feedforward_keeps_voltage_slew_and_stroke_limits_on_references_near_the_stroke_ends():
    """Fuzz: the bench's cylinder, tight random stroke limits, sines reaching from 3 mm short
    of a limit to 2 mm past it, random feed-forward and kick. Voltage and slew hold exactly
    (the applied command is clipped last); the stroke limit holds to the controller's model
    error (the feed-forward is friction's, outside the model)."""
    sr = identify_plant(DeadZoneInverse(PneumaticCylinder(CylinderParams()), 0.7), Ts=0.01, seed=0).step_response
    for seed in range(6):
        rng = np.random.default_rng(seed)
        lo, hi = rng.uniform(5, 60), rng.uniform(440, 495)
        c = Constraints(u_min=0.0, u_max=10.0, du_max=0.5, y_min=lo, y_max=hi)
        amp, margin = rng.uniform(20, 60), rng.uniform(-2, 3)
        center = lo + margin + amp if seed % 2 else hi - margin - amp
        ref = SineReference(center=center, amplitude=amp, period=rng.uniform(0.5, 2), cycles=2)
        ctl = PathFeedforward(ConstrainedDMC(sr, p=20, m=10, lam=float(rng.choice([10, 30, 100])), constraints=c,
                                             u0=5.0), rng.uniform(0.4, 0.8), lead=int(rng.integers(1, 4)),
                              kick=rng.uniform(0, 0.6), kick_samples=int(rng.integers(1, 8)))
        traj = run_closed_loop(ctl, PneumaticCylinder(CylinderParams(), x0=center / 1000), ref)
        du = np.diff(np.concatenate([[5.0], traj.u]))
        assert np.all(np.abs(du) <= 0.5 + 1e-12) and np.all((traj.u >= 0.0) & (traj.u <= 10.0))
        assert lo - 0.1 <= traj.y.min() and traj.y.max() <= hi + 0.1


@pytest.mark.parametrize("kw, err", [({"coulomb": -0.1}, MPCValueError), ({"lead": 20}, MPCValueError),
                                     ({"speed_scale": 0.0}, MPCValueError), ({"kick": -0.2}, MPCValueError),
                                     ({"kick": [0.1, 0.2]}, MPCValueError), ({"kick_samples": 0}, MPCValueError)])
def test_bad_feedforward_arguments_are_refused(kw, err):
    with pytest.raises(err):
        PathFeedforward(_dmc(), **({"coulomb": 0.5} | kw))


def test_feedforward_needs_a_controller_with_constraints():
    with pytest.raises(MPCTypeError):
        PathFeedforward(object(), 0.5)


def test_independent_axes_step_each_axis_alone():
    pair = [_dmc(), _dmc()]
    alone = [_dmc(), _dmc()]
    both = IndependentAxes(pair)
    w = np.column_stack([np.linspace(251, 270, 20), np.linspace(249, 230, 20)])
    u = both.step([250.0, 250.0], w)
    np.testing.assert_allclose(u, [alone[0].step(250.0, w[:, 0]), alone[1].step(250.0, w[:, 1])])
    with pytest.raises(MPCValueError):
        both.step([250.0], w)


def test_multivariable_with_feedforward_runs_a_circle_within_the_joint_limit():

    plant = two_axis_plant(coupling=0.05, y0=(300.0, 250.0))
    c = Constraints(u_min=[0, 0], u_max=[10, 10], du_max=[0.5, 0.5], joint=supply_limit(1.5))
    ctl = PathFeedforward(ConstrainedDMC(plant.model(80), p=20, m=10, lam=80.0, constraints=c, u0=[5, 5],
                                         contour_weight=3.0), [0.5, 0.5], lead=3, kick=[0.4, 0.4])
    traj = run_closed_loop(ctl, plant, CircleReference(center=(250, 250), diameter=100, period=2.0, cycles=2))
    assert c.joint.violation(traj.u) <= 1e-9
    assert np.all(np.abs(np.diff(np.vstack([[5.0, 5.0], traj.u]), axis=0)) <= 0.5 + 1e-9)


def test_contour_command_writes_the_table_and_the_figure(tmp_path, capsys):
    assert main(["contour", "--out", str(tmp_path), "--cycles", "2", "--sine", "0.5", "--quiet"]) == 0
    assert "report written to" in capsys.readouterr().out
    text = (tmp_path / "contour.md").read_text()
    assert "two independent DMCs" in text and "multivariable DMC, contour weight" in text
    assert (tmp_path / "contour_0.5hz.png").stat().st_size > 10_000
    rows = (tmp_path / "contour.csv").read_text().splitlines()
    assert len(rows) == 1 + 3 + 3 and "contour_max_mm" in rows[0]


def test_the_pair_of_models_of_the_earlier_api_still_works_with_a_deprecation_warning():
    g, a = two_axis_plant().model(60), integrating_plant().model(60)
    models = ContourModels(g, a, a, 0.0)
    with pytest.warns(DeprecationWarning):
        gantry, axis = models
    assert gantry is g and axis is a
    with pytest.warns(DeprecationWarning):
        old = ContourModels.from_pair((g, a))
    assert (old.gantry, old.axis, old.axis_plain, old.band) == (g, a, a, 0.0)
