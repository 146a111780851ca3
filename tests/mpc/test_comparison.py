"""compare_controllers: all controllers on the same bench, short run."""

import math

import numpy as np
import pytest

from mpc.errors import MPCTypeError, MPCValueError
from mpc.experiments.comparison import ComparisonResult, compare_controllers
from mpc.reference import StepReference


@pytest.fixture(scope="module")
def result():
    # 100 mm -> 250 mm at 0.5 s, 2.5 s in all; horizon 10 keeps it cheap without JIT
    ref = StepReference(levels=(100.0, 250.0), durations=(0.5, 2.0))
    calls = []
    res = compare_controllers(seed=0, duration=2.5, horizon=10, reference=ref,
                              progress=lambda d, t: calls.append((d, t)))
    assert calls == [(k, 5) for k in range(6)]      # one report per closed loop
    return res


def test_comparison_runs_every_controller_on_the_same_reference(result):
    assert isinstance(result, ComparisonResult)
    names = [r.name for r in result.rows]
    assert len(names) == 5 and names[0].startswith("PD") and "EKF" in names[-1]
    w0 = np.asarray(result.trajectories[0].w)
    for tr in result.trajectories:
        np.testing.assert_array_equal(np.asarray(tr.w), w0)
        assert len(tr.t) == 250 and np.all(np.isfinite(tr.u))
    assert 50.0 < result.fit_percent <= 100.0


def test_limit_respecting_controllers_have_no_hard_violations(result):
    for r in result.rows[2:]:  # constrained DMC and both NMPCs
        assert r.u_violations == 0 and r.du_violations == 0, r
    for r, tr in zip(result.rows, result.trajectories):
        # the row's figures are the trajectory's, recomputed here independently
        st_ms = np.asarray(tr.solve_time) * 1e3
        assert r.step_median_ms == pytest.approx(np.median(st_ms))
        assert r.step_p99_ms == pytest.approx(np.percentile(st_ms, 99))
        assert r.iae == pytest.approx(np.sum(np.abs(np.asarray(tr.w) - np.asarray(tr.y))) * 0.01)
        assert r.du_violations == int(np.sum(np.abs(np.diff(np.r_[tr.u_init, tr.u])) > 0.5 + 1e-9))


def test_nmpc_reaches_the_new_level(result):
    for r, tr in zip(result.rows[3:], result.trajectories[3:]):
        e = np.abs(np.asarray(tr.w) - np.asarray(tr.y))
        assert np.mean(e[-50:]) < 5.0, r.name  # mm, last 0.5 s
        assert r.fallbacks < 10


def test_table_and_figure(result):
    md = result.to_markdown()
    assert md.count("\n") == 1 + len(result.rows) and "NMPC" in md and "Δu viol." in md
    fig = result.plot()
    assert len(fig.axes) == 2 and len(fig.axes[0].lines) == 1 + len(result.rows)


def test_bad_arguments():
    with pytest.raises(MPCValueError, match=r"\bduration\b"):
        compare_controllers(duration=-1.0)
    with pytest.raises(MPCValueError, match=r"\bseed\b"):
        compare_controllers(seed=-1)
    with pytest.raises(MPCValueError, match=r"\bdisturbance_std\b"):
        compare_controllers(disturbance_std=0.0)
    with pytest.raises(MPCTypeError, match=r"\boffset_free\b"):
        compare_controllers(offset_free="yes")


def test_ekf_convergence_run_and_figure():
    from mpc.experiments.estimation import ekf_convergence

    run = ekf_convergence(duration=0.6)
    err = np.abs(run.estimate - run.true)
    assert err[0, 2] > 1.5e5 and np.max(err[30:, 2:]) < 0.15e5
    fig = run.plot()
    assert len(fig.axes) == 3
