"""`pneumatic-mpc sweep` and the two benches of `pneumatic-mpc trials` (issue 13)."""

import csv

from mpc.cli import main


def test_trials_reports_the_ideal_bench_and_the_bench_with_valve_dynamics(tmp_path, capsys):
    out = tmp_path / "trials"
    assert main(["trials", "--duration", "3", "--out", str(out), "-q"]) == 0
    text = capsys.readouterr().out
    assert "ideal bench" in text and "valve dynamics (τ = 20 ms)" in text
    report = (out / "trials.md").read_text(encoding="utf-8")
    assert report.count("| rank |") == 2 and "## Bench with valve dynamics" in report
    ideal = list(csv.DictReader((out / "trials_metrics.csv").open()))
    valve = list(csv.DictReader((out / "trials_valve_metrics.csv").open()))
    assert len(ideal) == len(valve) == 13
    assert [r["iae"] for r in ideal] != [r["iae"] for r in valve]  # a different bench
    assert (out / "trials_valve_best_worst.png").read_bytes()[:4] == b"\x89PNG"


def test_sweep_writes_table_figures_and_the_robust_tuning(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["sweep", "--workers", "0", "--samples", "2", "--duration", "3", "--out", str(out),
                 "-q"]) == 0
    text = capsys.readouterr().out
    assert "Most robust tuning over 2 scenarios" in text
    rows = list(csv.DictReader((out / "sweep.csv").open()))
    assert len(rows) == 12 * 2 and {r["bench"] for r in rows} == {"0", "1"}
    summary = (out / "summary.md").read_text(encoding="utf-8")
    assert "12 settings × 2 benches × 1 seeds = 24 closed loops" in summary
    for name in ("rank_distribution.png", "iae_heatmaps.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"


def test_sweep_refuses_workers_with_a_scheduler(tmp_path, capsys):
    code = main(["sweep", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1", "--out",
                 str(tmp_path), "-q"])
    assert code == 2 and "--workers" in capsys.readouterr().err
