"""Speed-dependent stroke margins in the QP and in closed loop (issue 10): the bounds the
QP gets are the hand-computed ones, and on the solver benchmark's bench scenario (a full-
speed approach to 470 mm under a 480 mm bound, 0.5 V per sample slew) the identified
model with margins from a braking experiment keeps the bench within 1 mm of the bound,
where the PRBS margins let it run to ~488 mm."""

import numpy as np
import pytest

from identification import SpeedMargins, identify_plant
from mpc import ConstrainedDMC, Constraints, run_closed_loop
from mpc.experiments.margins import bench_speed_margins
from mpc.experiments.solver_benchmark import BENCHMARK_CONSTRAINTS, BENCHMARK_REFERENCE
from mpc.qp.dense_dmc import DenseQP
from mpc.loop.reference import StepReference
from plant import CylinderParams, PneumaticCylinder


def margins_table(a_up, a_lo, c_up, c_lo, p):
    one = np.ones((3, p))
    return SpeedMargins(edges=np.array([1.0]), upper=a_up * one, lower=a_lo * one, upper_gain=c_up * one,
                        lower_gain=c_lo * one, quantile=0.99, samples=np.ones(3))


def test_the_stroke_rows_get_the_margins_of_the_measured_speed_and_position():
    rng = np.random.default_rng(0)
    G = np.tril(np.ones((6, 3)))[:, :3] * 2.0
    G[0] = 0.0                                            # dead time: no row at step 1
    c = Constraints(u_min=0.0, u_max=10.0, du_max=1.0, y_min=0.0, y_max=100.0)
    sm = SpeedMargins(edges=np.array([1.0]), upper=np.tile([[1.0], [2.0], [3.0]], (1, 6)),
                      lower=np.full((3, 6), 0.5), upper_gain=np.full((3, 6), 0.25),
                      lower_gain=np.zeros((3, 6)), quantile=0.99, samples=np.ones(3))
    qp = DenseQP(G, 1.0, c, y_margin=sm)
    f = 40.0 + rng.normal(size=6)
    pr = qp.problem(f, np.full(6, 50.0), 5.0, speed=3.0, y=40.0)
    rows = qp.structure.rows.stroke
    steps = qp.stroke_steps
    assert list(steps) == [1, 2, 3, 4, 5]
    # moving up (bin 2): offset 3, overrun 0.25 -> max(3, 0.2·(100 - 40)) = 12 mm off the top
    assert np.allclose(pr.u[rows], 100.0 - 12.0 - f[steps])
    assert np.allclose(pr.l[rows], 0.0 + 0.5 - f[steps])
    near = qp.problem(f, np.full(6, 50.0), 5.0, speed=3.0, y=99.0)
    assert np.allclose(near.u[rows], 100.0 - 3.0 - f[steps])
    plain = DenseQP(G, 1.0, c).problem(f, np.full(6, 50.0), 5.0)
    assert np.array_equal(pr.l[:rows.start], plain.l[:rows.start])   # voltage and slew rows untouched


def test_margins_wider_than_the_band_shrink_together_to_a_single_value():
    G = np.tril(np.ones((4, 2)))[:, :2]
    c = Constraints(u_min=0.0, u_max=10.0, y_min=0.0, y_max=10.0)
    a = np.array([[6.0], [1.0], [6.0]]) * np.ones((3, 4))   # 6 + 6 mm of a 10 mm band when moving
    z = np.zeros((3, 4))
    sm = SpeedMargins(edges=np.array([1.0]), upper=a, lower=a, upper_gain=z, lower_gain=z, quantile=0.99,
                      samples=np.ones(3))
    qp = DenseQP(G, 1.0, c, y_margin=sm)
    f = np.full(4, 5.0)
    rows = qp.structure.rows.stroke
    at_rest = qp.problem(f, f, 5.0, speed=0.0, y=5.0)
    assert np.allclose(at_rest.l[rows], 1.0 - 5.0) and np.allclose(at_rest.u[rows], 9.0 - 5.0)
    moving = qp.problem(f, f, 5.0, speed=-3.0, y=5.0)
    assert np.all(moving.l[rows] <= moving.u[rows])
    assert np.allclose(moving.l[rows], 0.0, atol=1e-6) and np.allclose(moving.u[rows], 0.0, atol=1e-6)


def test_margins_that_leave_no_room_at_rest_are_refused():
    G = np.tril(np.ones((4, 2)))[:, :2]
    c = Constraints(u_min=0.0, u_max=10.0, y_min=0.0, y_max=10.0)
    with pytest.raises(ValueError, match="y_margin leaves no room.*at rest"):
        DenseQP(G, 1.0, c, y_margin=margins_table(6.0, 6.0, 0.0, 0.0, 4))


@pytest.fixture(scope="module")
def identified():
    return identify_plant(PneumaticCylinder(CylinderParams()), Ts=0.01, seed=0)


@pytest.mark.parametrize("p, m", [(20, 20), (40, 10)])
def test_bench_scenario_stays_within_one_mm_of_the_bound_with_speed_margins(identified, p, m):
    c = BENCHMARK_CONSTRAINTS
    sm = bench_speed_margins(identified, p, c.du_max)
    ref = StepReference(tuple(lv for lv, _ in BENCHMARK_REFERENCE), tuple(d for _, d in BENCHMARK_REFERENCE))
    ctl = ConstrainedDMC(identified.step_response, p, m, 80.0, c, solver="daqp", u0=5.0, y_margin=sm)
    tr = run_closed_loop(ctl, PneumaticCylinder(CylinderParams(), x0=0.1), ref, Ts=0.01)
    assert tr.y.max() <= c.y_max + 1.0
    assert tr.y.min() >= c.y_min - 1.0
    # and the setpoints next to the bound stay reachable: 470 mm reached within 1.5 mm
    t_end = sum(d for _, d in BENCHMARK_REFERENCE[:4])
    assert float(np.interp(t_end - 0.02, tr.t, tr.y)) == pytest.approx(470.0, abs=1.5)
    assert np.all(np.isfinite(tr.u)) and np.all(np.abs(np.diff(tr.u)) <= c.du_max + 1e-9)


def _sm(rest, up_moving, lo_moving, gain_up=0.0, gain_lo=0.0):
    """Speed margins for 4 steps: ``rest`` (upper and lower) at rest, the given upper and lower
    offsets per step when moving up (speed > 1 mm per sample), constant relative gains."""
    p = 4
    upper = np.vstack([np.full(p, rest), np.full(p, rest), up_moving])
    lower = np.vstack([np.full(p, rest), np.full(p, rest), lo_moving])
    return SpeedMargins(edges=np.array([1.0]), upper=upper, lower=lower, upper_gain=np.full((3, p), gain_up),
                        lower_gain=np.full((3, p), gain_lo), quantile=0.99, samples=np.ones(3))


@pytest.mark.parametrize("y_min, y_max, up, lo", [
    (100.0, 110.0, [7.0, 2.0, 5.0, 7.0], [5.0, 5.0, 5.0, 5.0]),      # totals 12, 7, 10 (= band), 12
    (100.0, 100.5, [0.3, 0.1, 0.3, 0.3], [0.5, 0.1, 0.2, 0.5]),      # a band below 1 mm
])
def test_only_the_steps_whose_margins_cross_shrink_in_proportion(y_min, y_max, up, lo):
    G = np.tril(np.ones((4, 2)))
    c = Constraints(u_min=0.0, u_max=10.0, y_min=y_min, y_max=y_max)
    qp = DenseQP(G, 1.0, c, y_margin=_sm(0.05, np.array(up), np.array(lo)))
    f = np.full(4, y_min + 0.25 * (y_max - y_min))
    pr = qp.problem(f, f, 5.0, speed=3.0, y=float(f[0]))
    rows = qp.structure.rows.stroke
    band = y_max - y_min
    up, lo = np.array(up), np.array(lo)
    total = up + lo
    scale = np.where(total > band, band * (1.0 - 1e-9) / total, 1.0)
    np.testing.assert_allclose(pr.u[rows], y_max - up * scale - f, rtol=0, atol=1e-12)   # (1e-9 of the band
    np.testing.assert_allclose(pr.l[rows], y_min + lo * scale - f, rtol=0, atol=1e-12)   # tells a step apart)
    assert np.all(pr.l[rows] <= pr.u[rows])


def test_whether_margins_may_cross_counts_offsets_and_relative_overruns_over_the_band():
    from mpc.qp.dense_dmc import _margins_may_cross

    c = Constraints(y_min=1000.0, y_max=1010.0)                       # band 10 mm, far from 0
    small = np.full(4, 1.0)
    assert not _margins_may_cross(_sm(0.5, small, small), c)          # offsets 1 + 1 < 10
    assert _margins_may_cross(_sm(0.5, np.full(4, 6.0), np.full(4, 5.0)), c)   # 6 + 5 > 10
    # relative overruns c/(1+c)·band: 0.5/1.5·10 + 1 = 4.3 (no), 3/4·10 + 1/2·10 = 12.5 (yes)
    assert not _margins_may_cross(_sm(0.5, small, small, gain_up=0.5), c)
    assert _margins_may_cross(_sm(0.5, small, small, gain_up=3.0, gain_lo=1.0), c)
    assert not _margins_may_cross(_sm(0.5, small, small, gain_lo=9.0), c)    # 1 + 9/10·10 = 10: not more
    assert _margins_may_cross(_sm(0.5, small, small, gain_lo=9.5), c)        # 1 + 9.5/10.5·10 > 10
    assert _margins_may_cross(_sm(0.5, small, small, gain_up=9.5), c)        # the same from above
    assert not _margins_may_cross(_sm(0.5, small, small, gain_up=2.0), c)    # 2/3·10 + 1 < 10
    assert not _margins_may_cross(_sm(0.5, small, small), Constraints(y_max=1010.0))  # one limit: no band
