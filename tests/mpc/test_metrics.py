"""Metrics on hand-made trajectories."""

import math
import re

import numpy as np
import pytest

from mpc import MPCValueError, compute_metrics


def make(Ts=0.1):
    # two plateaus of 2 s each: w = 10 then 0; y starts at 0
    t = np.arange(40) * Ts
    w = np.where(t < 2.0, 10.0, 0.0)
    y = np.zeros(40)
    y[:20] = [0, 5, 9, 11, 10.5, 10, 10, 10, 10, 10, 10, 10, 10, 10, 10, 10, 9, 9, 9, 9]
    y[20:] = [10, 6, 2, -1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0.5, 0.5, 0.5]
    u = np.linspace(0.0, 12.0, 40)
    return t, y, u, w


def test_error_integrals():
    t, y, u, w = make()
    m = compute_metrics(t, y, u, w)
    e = w - y
    assert m.iae == pytest.approx(np.sum(np.abs(e)) * 0.1)
    assert m.ise == pytest.approx(np.sum(e ** 2) * 0.1)
    assert m.itae == pytest.approx(np.sum(t * np.abs(e)) * 0.1)


def test_sse_is_the_worst_plateau_mean_over_its_last_half_second():
    t, y, u, w = make()
    m = compute_metrics(t, y, u, w)
    # last 5 samples: plateau 1 |e| = 0,1,1,1,1 -> 0.8; plateau 2: 0,0,.5,.5,.5 -> 0.3
    assert m.sse_per_plateau == pytest.approx((0.8, 0.3))
    assert m.sse == pytest.approx(0.8)


def test_overshoot_and_settling():
    t, y, u, w = make()
    m = compute_metrics(t, y, u, w, settle_frac=0.05)
    assert m.overshoot == pytest.approx(1.0)            # 11 over 10, and -1 under 0
    assert m.overshoot_pct == pytest.approx(10.0)
    # both plateaus end outside a 0.5 mm band? plateau 1 ends at |e| = 1 > 0.5: never settles
    assert m.settling_time == math.inf
    m2 = compute_metrics(t, y, u, w, settle_frac=0.0, settle_abs=1.0)
    # plateau 1: last |e| > 1 at index 1 (|e| = 1 is inside) -> 0.2 s;
    # plateau 2: last |e| > 1 at index 2 (|e| = 2) -> 0.3 s; the worst is reported
    assert m2.settling_time == pytest.approx(0.3)


def test_effort_and_violations():
    t, y, u, w = make()
    m = compute_metrics(t, y, u, w, u_init=3.0)
    assert m.effort == pytest.approx(3.0 + 12.0)
    assert m.u_violations == int(np.sum(u > 10.0))
    assert m.y_violations == 1                          # the -1 mm sample
    m2 = compute_metrics(t, y, u, w, u_limits=(-1.0, 20.0), y_limits=(-5.0, 5.0))
    assert m2.u_violations == 0
    assert m2.y_violations == int(np.sum(y > 5.0))


def test_timing_percentiles_and_dict():
    t, y, u, w = make()
    st = np.arange(40) * 1e-4
    m = compute_metrics(t, y, u, w, solve_time=st)
    assert m.solve_time_median == pytest.approx(np.median(st))
    assert m.solve_time_p99 == pytest.approx(np.percentile(st, 99))
    assert math.isnan(m.latency_median) and m.deadline_misses == 0
    assert m.as_dict()["sse"] == m.sse


def test_short_plateaus_give_nan_sse():
    t = np.arange(4) * 0.1
    m = compute_metrics(t, np.zeros(4), np.zeros(4), np.array([1.0, 2.0, 3.0, 4.0]))
    assert math.isnan(m.sse)


def test_a_plateau_shorter_than_two_windows_has_no_steady_state_error():
    # issue 18: 0.5 s plateaus with a 0.5 s window measured the transient as "SSE"
    t, y, u, w = make()                      # two 2 s plateaus
    m = compute_metrics(t, y, u, w, sse_window=1.0)          # exactly two windows: counted
    assert m.sse_per_plateau == pytest.approx((np.mean([0, 0, 0, 0, 0, 0, 1, 1, 1, 1]),
                                               np.mean([0] * 7 + [0.5] * 3)))
    m = compute_metrics(t, y, u, w, sse_window=1.1)          # one sample more: cannot be computed
    assert all(math.isnan(v) for v in m.sse_per_plateau) and math.isnan(m.sse)
    # one long plateau and one short one: only the long one counts
    w2 = np.where(t < 3.5, 10.0, 0.0)       # 3.5 s then 0.5 s
    m = compute_metrics(t, y, u, w2, sse_window=0.5)
    assert math.isnan(m.sse_per_plateau[1]) and m.sse == pytest.approx(m.sse_per_plateau[0])


@pytest.mark.parametrize(
    "kw, match",
    [(dict(sse_window=0.0), "sse_window"), (dict(settle_frac=0.0, settle_abs=0.0), "settle_frac and settle_abs"),
     (dict(u_limits=(1.0, 0.0)), "u_limits"), (dict(Ts=-1.0), "Ts")],
)
def test_metrics_validation(kw, match):
    t, y, u, w = make()
    with pytest.raises(MPCValueError, match=rf"\b{re.escape(match)}\b"):
        compute_metrics(t, y, u, w, **kw)


def test_metrics_reject_mismatched_or_non_finite_arrays():
    t, y, u, w = make()
    with pytest.raises(MPCValueError, match=r"\by\b"):
        compute_metrics(t, y[:-1], u, w)
    y = y.copy()
    y[3] = np.nan
    with pytest.raises(MPCValueError, match=r"\by\b"):
        compute_metrics(t, y, u, w)


def test_slew_violations_are_counted_from_the_initial_command():
    t = np.arange(6) * 0.01
    u = np.array([5.6, 5.6, 6.2, 6.7, 6.0, 6.0])   # moves from 5.0: +0.6, 0, +0.6, +0.5, -0.7, 0
    w = np.zeros(6)
    m = compute_metrics(t, np.zeros(6), u, w, u_init=5.0)
    du = np.diff(np.r_[5.0, u])
    assert m.du_violations == int(np.sum(np.abs(du) > 0.5 + 1e-9)) == 3    # 0.5 itself is allowed
    assert compute_metrics(t, np.zeros(6), u, w, u_init=5.0, du_limits=(-1.0, 0.55)).du_violations == 2
    assert compute_metrics(t, np.zeros(6), u, w, u_init=5.0, du_limits=(-math.inf, math.inf)).du_violations == 0
    assert m.as_dict()["du_violations"] == 3
    with pytest.raises(MPCValueError, match="du_limits"):
        compute_metrics(t, np.zeros(6), u, w, du_limits=(0.5, -0.5))


def test_worst_excursion_beyond_each_bound_and_fallbacks_are_reported():
    t = np.arange(6) * 0.01
    y = np.array([10.0, 12.0, 503.5, 501.0, -2.25, 5.0])
    m = compute_metrics(t, y, np.full(6, 5.0), np.full(6, 5.0), y_limits=(0.0, 500.0), fallbacks=3)
    assert m.y_excess_max == 3.5 and m.y_excess_min == 2.25 and m.fallbacks == 3 and m.y_violations == 3
    inside = compute_metrics(t, np.full(6, 50.0), np.full(6, 5.0), np.full(6, 5.0))
    assert inside.y_excess_max == 0.0 and inside.y_excess_min == 0.0 and inside.fallbacks == 0
