"""The HIL experiment: server, proxy and client in one process; the bench's log aligned
with what the controller saw; the report files."""

from __future__ import annotations

import csv
from dataclasses import astuple

import numpy as np
import pytest

from mpc import StepResponse
from mpc.errors import MPCValueError
from mpc.experiments.hil import make_controller, run_hil, write_report
from mpc.experiments.hil_cost import link_cost, runs_table, summary_table
from link.udp.proxy import Faults


def _ref(t):
    return 100.0 if t < 0.2 else 150.0


def _model():
    i = np.arange(1, 61)
    return StepResponse(np.cumsum(2.0 * (1.0 - 0.8 ** i)), Ts=0.01, integrating=True)


def test_bench_log_is_aligned_with_what_the_controller_saw():
    # the bench in a child process (the default)
    res = run_hil(lambda: make_controller("pd"), _ref, 0.6, to_client=Faults(loss=0.1, nan=0.05), seed=2)
    r, b = res.remote, res.bench
    assert b.t.size == r.t.size and (r.t.size == 60 or r.link.safe_stop) and res.baseline.t.size == 60
    used = ~r.substituted & ~r.skipped
    # the bench measured every sample the controller used (a late bench may not have sent the
    # last one before the client's BYE: it was then substituted)
    assert res.server.ended_by in ("bye", "stop")
    assert res.server.samples >= r.link.first_index + int(np.flatnonzero(used)[-1])
    np.testing.assert_array_equal(r.y[used], b.y[used])     # same sample, same value
    assert np.sum(~used) >= 1                              # and the faults did bite
    names = [row.name for row in res.rows()]
    assert names == ["in process", "remote (controller's view)", "remote (bench: measured y, applied u)"]
    assert any("degradation" in line for line in res.summary_lines())


def test_report_files_and_csv_columns(tmp_path):
    res = run_hil(lambda: make_controller("pd"), _ref, 0.3, baseline=False, isolate=False)
    files = write_report(res, tmp_path / "r")
    assert sorted(f.name for f in files) == ["latency.png", "metrics.csv", "summary.md", "trajectory.csv",
                                             "trajectory.png"]
    with (tmp_path / "r" / "trajectory.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0][:4] == ["t", "y", "u", "w"] and len(rows) == 31
    assert all(np.isfinite(float(x)) for row in rows[1:] for x in row[:4])


def test_a_hil_report_is_published_whole_and_clears_what_the_last_one_listed(tmp_path, monkeypatch):
    # issue 31: a half-written report never looks complete; a second run leaves no stale files
    import mpc.experiments.hil as hil

    res = run_hil(lambda: make_controller("pd"), _ref, 0.3, baseline=False, isolate=False)
    out = tmp_path / "r"
    write_report(res, out)
    (out / "trajectory.png").rename(out / "old_figure.png")          # as if an earlier layout wrote it
    manifest = (out / ".report-files").read_text()
    (out / ".report-files").write_text(manifest + "old_figure.png\n")
    write_report(res, out)
    assert not (out / "old_figure.png").exists() and (out / "trajectory.png").exists()
    before = (out / "summary.md").read_text()

    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(hil, "_save", broken)                      # the figures fail half-way
    with pytest.raises(RuntimeError, match="disk full"):
        write_report(res, out)
    assert (out / "summary.md").read_text() == before and (out / "trajectory.csv").exists()   # the old report


def test_nmpc_plugs_in_over_the_link():
    res = run_hil(lambda: make_controller("nmpc"), 120.0, 0.3, baseline=False, isolate=False)
    assert res.remote.t.size == 30 and np.all(np.isfinite(res.remote.u))
    assert not res.remote.link.safe_stop


def test_controller_names_and_models_are_checked():
    with pytest.raises(MPCValueError, match="controller must be one of"):
        make_controller("lqr")
    with pytest.raises(MPCValueError, match="model"):
        make_controller("cdmc")


def test_the_link_cost_of_a_clean_virtual_link_is_nothing_and_faults_are_figures_per_seed():
    rows = link_cost({"pd": lambda D: make_controller("pd")}, _ref, 1.5, seeds=(0, 1), links=("virtual",),
                     copies=(1, 2))
    assert [(r.faults, r.copies, r.seed) for r in rows] == [("standard", 1, 0), ("standard", 1, 1), ("none", 1, 0),
                                                            ("standard", 2, 0), ("standard", 2, 1), ("none", 2, 0)]
    clean = [r for r in rows if r.faults == "none"]
    assert all(r.iae_ratio == 1.0 and r.max_distance == 0.0 and r.sse_delta == 0.0 for r in clean)
    faulty = [r for r in rows if r.faults == "standard"]
    assert all(np.isnan(r.deadline_miss_pct) for r in rows) and any(r.max_distance > 0 for r in faulty)
    again = link_cost({"pd": lambda D: make_controller("pd")}, _ref, 1.5, seeds=(0, 1), links=("virtual",),
                      copies=(1, 2))
    np.testing.assert_equal([astuple(r) for r in again], [astuple(r) for r in rows])     # deterministic
    md = summary_table(rows).to_markdown()
    assert md.count("\n") == 1 + 4 and "| pd | virtual | standard | 2 | 0.00 | 2 |" in md
    assert runs_table(rows).to_markdown().count("\n") == 1 + 6


def test_with_an_actuation_offset_a_clean_virtual_link_costs_nothing_against_the_same_offset_in_process():
    """The DMC's model knows the offset (delayed step response); the clean link with D = 4 ms
    equals the in-process loop with D exactly, and is judged against the zero-offset one too."""
    model = _model()
    rows = link_cost({"cdmc": lambda D: make_controller("cdmc", model, actuation_offset=D)}, _ref, 1.5, seeds=(0,),
                     links=("virtual",), faults=("none",), offsets=(0.0, 0.004))
    zero, four = rows
    assert (zero.offset, four.offset) == (0.0, 0.004) and np.isnan(zero.iae_ratio_same) and np.isnan(zero.late_pct)
    assert four.iae_ratio_same == 1.0 and four.max_distance_same == 0.0 and four.late_pct == 0.0
    assert four.max_distance > 0.1                  # the offset itself moves the trajectory
    assert "| cdmc | virtual | none | 2 | 4.00 | 1 |" in summary_table(rows).to_markdown()
    with pytest.raises(MPCValueError, match="actuation_offset"):
        link_cost({"cdmc": lambda D: None}, _ref, 1.5, links=("virtual",), offsets=(0.02,))


def test_a_controller_factory_without_the_offset_still_serves_zero_offsets_with_a_deprecation_warning():
    with pytest.warns(DeprecationWarning, match="actuation offset"):
        rows = link_cost({"pd": lambda: make_controller("pd")}, _ref, 1.5, seeds=(0,), links=("virtual",),
                         faults=("none",))
    assert rows[0].iae_ratio == 1.0
    with pytest.raises(MPCValueError, match="takes no offset"):
        link_cost({"pd": lambda: make_controller("pd")}, _ref, 1.5, links=("virtual",), offsets=(0.0, 0.004))
