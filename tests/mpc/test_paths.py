"""Paths with preview (issue 28): values, the contour error against a brute-force distance,
the metrics after the first period, the runner handing the preview and vector runs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpc import (DMC, CircleReference, ConstrainedDMC, Constraints, MPCValueError, MultiAxisTrajectory, SineReference,
                 compute_metrics, run_closed_loop, supply_limit)
from mpc.constraints import clip_moves
from mpc.paths import polyline_distance

from _mpc_linear_plant import integrating_plant
from _mpc_multi_plant import two_axis_plant


def test_sine_and_circle_values():
    s = SineReference(center=250, amplitude=60, period=2.0)
    assert s(0.5) == pytest.approx(310.0) and s(1.5) == pytest.approx(190.0)
    assert s.duration == 6.0 and s.transient == 2.0 and s.preview and s.ny == 1
    c = CircleReference(center=(250, 250), diameter=100, period=2.0)
    np.testing.assert_allclose(c(0.5), [250.0, 300.0], atol=1e-12)
    assert c(np.arange(3) * 0.01).shape == (3, 2)
    assert c.feed_rate == pytest.approx(math.pi * 50.0)


@pytest.mark.parametrize("kw", [{"amplitude": 0}, {"period": -1}, {"center": math.nan}, {"cycles": 0}])
def test_bad_sine_arguments_are_refused_by_name(kw):
    args = {"center": 250, "amplitude": 60, "period": 2.0} | kw
    with pytest.raises(MPCValueError, match=next(iter(kw))):
        SineReference(**args)


def test_circle_contour_error_equals_the_brute_force_distance_to_the_sampled_circle():
    c = CircleReference(center=(250, 250), diameter=100, period=2.0)
    pts = np.random.default_rng(3).uniform(150, 350, size=(200, 2))
    n = 4000
    chord = c.radius * (1.0 - math.cos(math.pi / n))            # largest gap between a chord and the arc
    np.testing.assert_allclose(c.contour_error(pts), polyline_distance(pts, c.sampled(n)), atol=chord + 1e-9)


def test_polyline_distance_of_a_point_beyond_a_segment_end_is_to_the_end():
    assert polyline_distance([[3.0, 4.0]], [[0.0, 0.0], [-1.0, 0.0]])[0] == pytest.approx(5.0)


def test_contour_figures_leave_out_the_first_period():
    t = np.arange(600) * 0.01
    contour = np.where(t < 2.0, 50.0, 0.2)
    contour[400] = 0.7
    m = compute_metrics(t, np.zeros(600), np.full(600, 5.0), np.zeros(600), after=2.0, contour=contour)
    assert m.contour_max == pytest.approx(0.7)
    assert m.contour_rms == pytest.approx(math.sqrt((399 * 0.04 + 0.49) / 400))
    assert math.isnan(compute_metrics(t, np.zeros(600), np.full(600, 5.0), np.zeros(600)).contour_rms)


def test_a_sine_run_previews_the_horizon_and_reports_tracking_after_the_first_period():
    seen = []

    class Spy(DMC):
        def _setpoint_vector(self, w):
            seen.append(np.array(w, dtype=float))
            return super()._setpoint_vector(w)

    plant = integrating_plant(u_ref=5.0, y0=250.0)
    ref = SineReference(center=250, amplitude=20, period=1.0, cycles=2)
    traj = run_closed_loop(Spy(plant.model(80), p=15, m=5, lam=1.0, u0=5.0), plant, ref)
    np.testing.assert_allclose(seen[10], ref((10 + np.arange(1, 16)) * 0.01))
    late = traj.t >= 1.0
    assert traj.metrics().tracking_max == (pytest.approx(float(np.max(np.abs(traj.e[late])))),)


def test_a_circle_run_on_two_axes_gives_a_vector_trajectory_with_the_contour():
    plant = two_axis_plant(coupling=0.05, y0=(300.0, 250.0))
    c = Constraints(u_min=[0, 0], u_max=[10, 10], du_max=[0.5, 0.5], y_min=[0, 0], y_max=[500, 500])
    ctl = ConstrainedDMC(plant.model(80), p=20, m=10, lam=80.0, constraints=c, u0=[5, 5])
    ref = CircleReference(center=(250, 250), diameter=100, period=2.0, cycles=2)
    traj = run_closed_loop(ctl, plant, ref)
    assert isinstance(traj, MultiAxisTrajectory) and traj.y.shape == (400, 2) and traj.u.shape == (400, 2)
    m = traj.metrics()
    late = traj.t >= 2.0
    d = np.abs(np.hypot(traj.y[late, 0] - 250, traj.y[late, 1] - 250) - 50)
    assert m.contour_max == pytest.approx(d.max()) and m.contour_rms == pytest.approx(math.sqrt(np.mean(d ** 2)))
    assert len(m.tracking_max) == 2 and m.u_violations == 0 and m.du_violations == 0
    assert m.contour_max < min(m.tracking_max) + 1e-12       # the lag along the path is not a contour error


def test_vector_limits_keep_scalars_unchanged_and_name_the_axis():
    assert Constraints(u_min=0.0, u_max=10.0).u_min == 0.0
    c = Constraints(u_min=[0, 1], u_max=10, du_max=[0.5, 0.2])
    assert c.u_max == (10.0, 10.0) and c.du_min == (-0.5, -0.2) and c.axis(1).du_max == 0.2
    with pytest.raises(MPCValueError, match="axis 1: u_min"):
        Constraints(u_min=[0, 11], u_max=[10, 10])
    with pytest.raises(MPCValueError, match="number of axes"):
        Constraints(u_min=[0, 0], u_max=[10, 10, 10])


def test_supply_limit_is_the_l1_ball_around_neutral():
    jl = supply_limit(3.0)
    pts = np.random.default_rng(0).uniform(0, 10, size=(2000, 2))
    inside = np.abs(pts - 5.0).sum(axis=1) <= 3.0
    assert np.array_equal(np.array([jl.violation(p) == 0.0 for p in pts]), inside)


def test_clip_moves_meets_the_joint_limit_by_shortening_the_move():
    c = Constraints(u_min=[0, 0], u_max=[10, 10], du_max=[1.0, 1.0], joint=supply_limit(2.0))
    du = clip_moves(c, [5.0, 5.0], [6.0, 5.5])           # slew cuts to (1, 1), the supply to 0.25 each
    np.testing.assert_allclose(du, [0.25, 0.25])
    assert c.joint.violation(np.array([6.0, 5.5]) + du) == 0.0
