"""`pneumatic-mpc hil serve|run|demo` (loopback only, short runs)."""

from __future__ import annotations

import csv
import threading

import pytest

from mpc.cli import main
from plant import CylinderParams, PneumaticCylinder
from plant.hil_server import BenchServer

FILES = {"latency.png", "metrics.csv", "summary.md", "trajectory.csv", "trajectory.png"}


def test_demo_writes_the_report(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["hil", "demo", "--controller", "pd", "--duration", "0.5", "--out", str(out), "-q"]) == 0
    assert FILES <= {p.name for p in out.iterdir()}
    with (out / "trajectory.csv").open() as fh:
        assert next(csv.reader(fh))[:4] == ["t", "y", "u", "w"]
    with (out / "metrics.csv").open() as fh:
        runs = [row[0] for row in csv.reader(fh)][1:]
    assert runs[0] == "in process" and len(runs) == 3
    assert "NaN commands sent: 0" in capsys.readouterr().out


def test_serve_reports_its_port_and_stops_at_duration(capsys):
    assert main(["hil", "serve", "--port", "0", "--duration", "0.2"]) == 0
    text = capsys.readouterr().out
    assert "bench served on 127.0.0.1:" in text and "ended by duration" in text


def test_run_drives_a_served_bench_through_the_proxy(tmp_path):
    srv = BenchServer(PneumaticCylinder(CylinderParams(), x0=0.1), 0.01)
    t = threading.Thread(target=srv.serve, kwargs={"duration": 10.0}, daemon=True)
    t.start()
    try:
        rc = main(["hil", "run", "--port", str(srv.address[1]), "--controller", "pd", "--duration", "0.5",
                   "--loss", "0.1", "--jitter-ms", "2", "--no-baseline", "--out", str(tmp_path), "-q"])
        t.join(3.0)                                  # the client's BYE ends the server
    finally:
        srv.stop()
    assert rc == 0 and srv.report.ended_by == "bye"
    assert FILES <= {p.name for p in tmp_path.iterdir()}


def test_keys_come_from_a_file_and_a_short_one_is_refused(tmp_path, capsys):
    short = tmp_path / "short.key"
    short.write_bytes(b"abc")
    rc = main(["hil", "demo", "--controller", "pd", "--duration", "0.2", "--key-file", str(short),
               "--out", str(tmp_path / "o"), "-q"])
    assert rc == 2 and "key" in capsys.readouterr().err
    good = tmp_path / "good.key"
    good.write_bytes(b"0123456789abcdef0123456789abcdef\n")
    srv = BenchServer(PneumaticCylinder(CylinderParams(), x0=0.1), 0.01, key=good.read_bytes().strip())
    t = threading.Thread(target=srv.serve, kwargs={"duration": 10.0}, daemon=True)
    t.start()
    try:
        rc = main(["hil", "run", "--port", str(srv.address[1]), "--controller", "pd", "--duration", "0.3",
                   "--key-file", str(good), "--no-baseline", "--out", str(tmp_path / "k"), "-q"])
        t.join(3.0)
    finally:
        srv.stop()
    assert rc == 0 and srv.report.ended_by == "bye" and srv.report.drops.get("auth", 0) == 0


@pytest.mark.parametrize("bad", [["--loss", "1.5"], ["--jitter-ms", "-1"], ["--controller", "lqr"]])
def test_bad_options_exit_2(bad, tmp_path):
    with pytest.raises(SystemExit) as info:
        main(["hil", "demo", *bad, "--out", str(tmp_path)])
    assert info.value.code == 2
