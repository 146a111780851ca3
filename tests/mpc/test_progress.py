"""Progress callbacks of the long experiment runners, and the limits figure (issue 18)."""

import dataclasses

import matplotlib
import numpy as np
import pytest

from mpc.errors import MPCTypeError
from mpc.experiments._progress import progress_counter
from mpc.experiments.dompc_peer import LaggedIntegrator
from mpc.experiments.limits import run_limits_demo
from mpc.experiments.solver_benchmark import run_solver_benchmark

matplotlib.use("Agg")

BENCH_LIKE = LaggedIntegrator(a=0.78, k_v=2.7)


def test_progress_counter_reports_zero_then_each_run():
    calls = []
    tick = progress_counter(lambda d, t: calls.append((d, t)), 3)
    tick()
    tick()
    assert calls == [(0, 3), (1, 3), (2, 3)]
    progress_counter(None, 3)()          # no callback: a no-op
    with pytest.raises(MPCTypeError, match=r"^progress must be a callable"):
        progress_counter("bar", 3)


@pytest.fixture(scope="module")
def limits_run():
    calls = []
    res = run_limits_demo(model=BENCH_LIKE.step_response(100), solvers=("daqp", "osqp"), duration=1.0,
                          progress=lambda d, t: calls.append((d, t)))
    return res, calls


def test_limits_demo_reports_each_closed_loop(limits_run):
    res, calls = limits_run
    assert calls == [(k, 4) for k in range(5)] and len(res.trajectories) == 4


def test_limits_figure_keeps_identical_runs_visible_and_says_they_coincide(limits_run):
    res, _ = limits_run
    daqp = res.trajectories[1]
    fig = res.plot()
    lines = fig.axes[0].get_lines()[3:]          # after setpoint, stroke bound and stroke end
    assert len({ln.get_linestyle() for ln in lines}) == len(lines) == 4
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert not any("coincides" in s for s in labels[:4])   # setpoint, bounds, clipped: distinct
    # the same run twice (as daqp and osqp give when both solve exactly): the legend says so
    twin = dataclasses.replace(daqp, label="twin")
    same = dataclasses.replace(res, trajectories=(res.trajectories[0], daqp, twin))
    labels = [t.get_text() for t in same.plot().axes[0].get_legend().get_texts()]
    assert labels[-1] == f"twin (coincides with {daqp.label})"
    assert labels[-2] == daqp.label


def test_solver_benchmark_reports_each_closed_loop():
    calls = []
    run_solver_benchmark(("daqp",), scenarios=("linear",), include_dompc=False,
                         reference=((100.0, 0.1), (150.0, 0.1)), repeats=2,
                         progress=lambda d, t: calls.append((d, t)))
    # two rounds of the closed form and daqp
    assert calls == [(k, 4) for k in range(5)]


def test_solver_benchmark_rejects_an_unknown_backend_before_any_run():
    calls = []
    with pytest.raises(ValueError, match=r"^unknown QP backend 'osqpp'; available backends: .*osqp"):
        run_solver_benchmark(("osqpp",), scenarios=("bench",), include_dompc=False,
                             progress=lambda d, t: calls.append((d, t)))
    assert calls == []
