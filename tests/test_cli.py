"""The command line ``pneumatic-mpc``: help, option errors, exit codes and the files each
subcommand writes (short runs)."""

from __future__ import annotations

import csv
import re
import subprocess
import sys

import pytest

from mpc.cli import build_parser, main

SUBCOMMANDS = tuple(build_parser()._subparsers._group_actions[0].choices)  # noqa: SLF001


def _exit_code(argv):
    try:
        return main(argv)
    except SystemExit as exc:  # argparse: --help and usage errors
        return exc.code


def test_the_parser_offers_the_documented_subcommands():
    assert {"demo", "identify", "trials", "bench"} <= set(SUBCOMMANDS)


@pytest.mark.parametrize("argv", [["--help"]] + [[c, "--help"] if c not in ("hil", "opcua") else [c, "run", "--help"]
                                                  for c in SUBCOMMANDS])
def test_help_exits_zero_and_describes_the_options(argv, capsys):
    assert _exit_code(argv) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: pneumatic-mpc")
    if len(argv) >= 2:
        assert "--out" in out and "--quiet" in out


@pytest.mark.parametrize(
    "argv, word",
    [
        (["demo", "--duration", "-1"], "--duration"),
        (["demo", "--duration", "nan"], "--duration"),
        (["trials", "--seed", "x"], "--seed"),
        (["identify", "--order", "0"], "argument --order: the value must be an integer >= 1, got 0"),
        (["identify", "--order", "-3"], "argument --order: the value must be an integer >= 1, got -3"),
        (["identify", "--order", "51"], "argument --order: the value must be an integer in [1, 50], got 51"),
        (["demo", "--Ts", "5"], "argument --Ts: the value must lie in [0.002, 0.05] s, got 5.0"),
        (["identify", "--Ts", "0.0001"], "argument --Ts: the value must lie in [0.002, 0.05] s"),
        (["demo", "--duration", "1e12"], "argument --duration: the value must be > 0 and at most 3600 s"),
        (["codegen", "--out", "x", "--Ts", "1e6"], "argument --Ts: the value must lie in [0.002, 0.05] s"),
        (["codegen", "--out", "x", "--seed", "-1"], "argument --seed: the value must be an integer >= 0, got -1"),
        (["codegen", "--out", "x", "--p", "5000"], "argument --p: the value must be an integer in [1, 1000]"),
        (["codegen", "--out", "x", "--lam", "nan"], "argument --lam: the value must be a finite real number"),
        (["sweep", "--samples", "100000"], "argument --samples: the value must be an integer in [1, 10000]"),
        (["sweep", "--workers", "-1"], "argument --workers: the value must be an integer >= 0"),
        (["bench", "--repeats", "1000000"], "argument --repeats: the value must be an integer in [1, 10000]"),
        (["identify", "--method", "nls"], "--method"),
        (["nosuch"], "invalid choice"),
        ([], "required"),
    ],
)
def test_bad_options_exit_2_with_a_message(argv, word, capsys):
    assert _exit_code(argv) == 2
    err = capsys.readouterr().err
    assert "usage:" in err and word in err


def test_verbose_is_accepted_before_and_after_the_subcommand():
    parser = build_parser()
    for argv in (["-v", "identify"], ["identify", "-v"], ["identify", "--verbose"]):
        assert parser.parse_args(argv).verbose is True, argv
    assert parser.parse_args(["identify"]).verbose is False


def test_an_argument_the_library_rejects_exits_2_with_its_message(tmp_path, capsys):
    # 5 samples per experiment cannot fit a third-order model: identification raises ValueError
    assert main(["identify", "--duration", "0.05", "--out", str(tmp_path), "-q"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pneumatic-mpc identify: error:") and "samples" in err


def test_an_unwritable_output_folder_fails_non_zero(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    assert main(["trials", "--out", str(blocker / "sub"), "-q"]) == 1
    assert "cannot create output folder" in capsys.readouterr().err


def test_identify_writes_figures_and_the_step_response(tmp_path, capsys):
    out = tmp_path / "ident"
    assert main(["identify", "--duration", "20", "--out", str(out), "-q"]) == 0
    text = capsys.readouterr().out
    assert "validation fit" in text and str(out.resolve()) in text
    for name in ("identification_io.png", "identification_validation.png", "step_response.png",
                 "identification_residuals.png", "identification.md"):
        assert (out / name).stat().st_size > 0, name
    rows = list(csv.reader((out / "step_response.csv").open()))
    assert rows[0] == ["k", "t_s", "g_mm_per_V", "h_mm_per_V"]
    assert len(rows) == 101
    g = [float(r[2]) for r in rows[1:]]
    assert g[-1] > g[50] > 0.0  # integrating bench: the step response keeps rising


def test_trials_ranks_twelve_settings_and_plots_best_and_worst(tmp_path, capsys):
    out = tmp_path / "trials"
    assert main(["trials", "--duration", "3", "--out", str(out), "-q"]) == 0
    text = capsys.readouterr().out
    assert "paper's best" in text and "ranks" in text
    assert (out / "trials_best_worst.png").read_bytes()[:4] == b"\x89PNG"
    rows = list(csv.DictReader((out / "trials_metrics.csv").open()))
    assert len(rows) == 13  # twelve DMC trials and the PD baseline
    iae = [float(r["iae"]) for r in rows[:12]]
    assert iae == sorted(iae)
    assert "| rank |" in (out / "trials.md").read_text(encoding="utf-8")


def test_demo_runs_end_to_end_and_says_where_the_report_is(tmp_path, capsys):
    out = tmp_path / "report"
    assert main(["demo", "--duration", "2", "--out", str(out), "-q", "--no-bench-plot", "--no-jit"]) == 0
    text = capsys.readouterr().out
    assert f"report written to {out.resolve()}" in text
    summary = (out / "summary.md").read_text(encoding="utf-8")
    assert "| controller |" in summary and "PD" in summary and "DMC" in summary
    # 2 s: plateaus of 1/3 s are shorter than two 0.5 s windows, so no "paper's claim" figures
    assert not re.search(r"\bratio\b", text) and not re.search(r"\bratio\b", summary)
    assert "cannot be checked on this run: its plateaus of 0.333333 s are shorter than 1 s" in text
    assert "use --duration >= 6" in summary
    # every figure the demo writes is linked from the summary, and no sentence is repeated
    for png in out.glob("*.png"):
        assert f"]({png.name})" in summary, png.name
    sentences = [x.strip() for x in summary.replace("\n", " ").split(". ") if len(x.strip()) > 30]
    assert len(sentences) == len(set(sentences))
    assert summary.lower().count("jump to") == 1        # the limits run is described once
    for name in ("comparison.png", "tracking_error.png", "identification_validation.png",
                 "step_response.png", "metrics.csv", "step_response.csv"):
        assert (out / name).stat().st_size > 0, name
    metrics = list(csv.DictReader((out / "metrics.csv").open()))
    assert len(metrics) >= 2
    traj_files = sorted(out.glob("trajectory_*.csv"))
    assert len(traj_files) == len(metrics)
    rows = list(csv.DictReader(traj_files[0].open()))
    assert len(rows) == 200 and {"t_s", "y_mm", "u_V", "w_mm"} <= set(rows[0])
    for r in metrics:  # every controller stays within the DAQ range and the stroke
        assert r["u_violations"] == "0" and r["y_violations"] == "0", r["controller"]


def test_python_dash_m_mpc_is_the_same_command_line():
    res = subprocess.run([sys.executable, "-m", "mpc", "demo", "--help"], capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 0 and res.stdout.startswith("usage: pneumatic-mpc demo")


def test_bench_times_the_requested_backends_and_writes_its_table(tmp_path, capsys):
    out = tmp_path / "bench"
    argv = ["bench", "--scenarios", "linear", "--backends", "osqp", "daqp", "--no-dompc",
            "--duration", "1", "--repeats", "1", "--out", str(out), "-q"]
    assert main(argv) == 0
    assert "| linear | osqp |" in capsys.readouterr().out
    rows = list(csv.DictReader((out / "solver_benchmark.csv").open()))
    names = [r["controller"] for r in rows]
    assert names[0].startswith("unconstrained") and {"osqp", "daqp"} <= set(names)
    assert not {"quadprog", "proxqp", "piqp", "clarabel"} & set(names)  # only those asked for
    assert all(float(r["median_us"]) > 0 for r in rows)
    assert (out / "solver_benchmark.png").stat().st_size > 0
    assert "| scenario |" in (out / "solver_benchmark.md").read_text(encoding="utf-8")


def test_bench_with_an_unknown_backend_exits_2_naming_the_available_ones(tmp_path, capsys):
    argv = ["bench", "--scenarios", "linear", "--backends", "nosuch", "--no-dompc", "--out", str(tmp_path)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    # the error comes before any work: no "timing nosuch ..." line first
    assert err.startswith("pneumatic-mpc bench: error: unknown QP backend 'nosuch'; available backends:")
    assert "osqp" in err and "timing" not in err


def test_demo_jit_follows_the_flag_else_the_presence_of_gcc(monkeypatch):
    import shutil

    from mpc.cli import build_parser
    from mpc.cli.common import use_jit as _use_jit

    assert build_parser().parse_args(["demo", "--jit"]).jit is True
    assert build_parser().parse_args(["demo", "--no-jit"]).jit is False
    assert build_parser().parse_args(["demo"]).jit is None
    monkeypatch.setattr(shutil, "which", lambda name: None)
    assert _use_jit(None) is False
    assert _use_jit(True) is True
    monkeypatch.setattr(shutil, "which", lambda name: "/usr/bin/" + name)
    assert _use_jit(None) is True
    assert _use_jit(False) is False


# --------------------------------------------------------------------------- issue 31: honest answers


def test_a_demo_into_an_unwritable_folder_fails_before_any_work(tmp_path, monkeypatch, capsys):
    import tempfile

    import mpc.cli.demo as cli

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    def no_work(*args, **kwargs):
        raise AssertionError("the identification ran before the folder was checked")

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    monkeypatch.setattr(cli, "identify_bench", no_work)
    assert main(["demo", "--out", str(tmp_path / "ro"), "-q"]) == 1
    assert "cannot write to output folder" in capsys.readouterr().err


def test_identify_replaces_the_previous_report_whole(tmp_path, monkeypatch, capsys):
    import mpc.cli.identify as cli

    out = tmp_path / "ident"
    assert main(["identify", "--duration", "6", "--out", str(out), "-q"]) == 0
    (out / "old_figure.png").write_bytes(b"stale")        # a file the previous report listed ...
    with (out / ".report-files").open("a") as fh:
        fh.write("old_figure.png\n")
    (out / "mine.txt").write_text("kept")                  # ... and one it did not
    before = (out / "identification.md").read_text(encoding="utf-8")

    def fail(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(cli, "step_response_table", fail)   # half-way through the writing
    assert main(["identify", "--duration", "6", "--seed", "1", "--out", str(out), "-q"]) == 1
    assert (out / "identification.md").read_text(encoding="utf-8") == before
    assert not [p for p in out.iterdir() if p.name.startswith(".staging")]
    monkeypatch.undo()
    assert main(["identify", "--duration", "6", "--seed", "1", "--out", str(out), "-q"]) == 0
    assert not (out / "old_figure.png").exists() and (out / "mine.txt").read_text() == "kept"
    assert "wrote 6 files" in capsys.readouterr().out


def test_trials_too_short_to_rank_say_so_and_claim_nothing(tmp_path, capsys):
    assert main(["trials", "--duration", "0.06", "--out", str(tmp_path / "t"), "-q"]) == 0
    text = capsys.readouterr().out
    assert "too short to rank the 12 settings" in text
    assert "reproduced" not in text and "ranks 1 of 12" not in text


def test_ctrl_c_while_the_cli_is_still_being_imported_exits_130_with_interrupted(monkeypatch, capsys):
    # issue 31: Ctrl-C during the import of mpc.cli showed a traceback
    import builtins

    import pneumatic_mpc_entry

    real_import = builtins.__import__

    def interrupted(name, *args, **kwargs):
        if name == "mpc.cli":
            raise KeyboardInterrupt
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", interrupted)
    assert pneumatic_mpc_entry.main(["demo"]) == 130
    assert capsys.readouterr().err.strip() == "pneumatic-mpc: interrupted"


# --------------------------------------------------------------------------- issue 27: the CLI as a package


def test_the_old_opcua_module_still_works_and_warns():
    import importlib
    import sys

    import mpc.cli.opcua as new

    sys.modules.pop("mpc.cli_opcua", None)
    with pytest.warns(DeprecationWarning, match="mpc.cli.opcua"):
        old = importlib.import_module("mpc.cli_opcua")
    assert old.add_opcua_parser is new.add_opcua_parser and old.CliHelpers is new.CliHelpers


def test_every_subcommand_group_adds_its_parser_in_the_help_order():
    from mpc.cli.app import SUBCOMMANDS

    names = [a for a in build_parser()._subparsers._group_actions[0].choices]
    assert names == ["demo", "identify", "trials", "bench", "codegen", "adapt", "hil", "opcua", "sweep", "contour"]
    assert all(callable(group.add_parser) for group in SUBCOMMANDS)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["hil", "serve", "--port", "65536"], "argument --port: the value must be an integer in [0, 65535], got 65536"),
        (["hil", "run", "--port", "0"], "argument --port: the value must be an integer >= 1, got 0"),
        (["hil", "demo", "--delay-ms", "1e9"], "argument --delay-ms: the value must lie in [0, 10000] ms"),
        (["hil", "serve", "--port", "1", "--watchdog", "0"], "argument --watchdog: the value must be an integer >= 1"),
    ],
)
def test_bounded_options_answer_with_the_shared_checks_message(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_the_progress_proxy_steps_a_plant_of_either_protocol_and_ticks_once_per_sample():
    from plant import CylinderParams, PneumaticCylinder
    from plant.protocol import Plant

    from mpc.cli.progress import Progress

    class Old:                    # the older protocol: step(u, Ts), no Ts of its own
        def __init__(self):
            self.calls = []

        def step(self, u, Ts):
            self.calls.append((u, Ts))
            return 1.0

    with Progress(3, "test", quiet=False) as prog:
        new = prog.plant(PneumaticCylinder(CylinderParams(), x0=0.1))
        assert isinstance(new, Plant) and new.Ts == 0.01
        new.step(5.0)
        old = Old()
        wrapped = prog.plant(old)
        assert not isinstance(wrapped, Plant)
        assert wrapped.step(6.0, 0.02) == 1.0 and old.calls == [(6.0, 0.02)]
        assert prog.bar.n == 2
