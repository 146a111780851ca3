"""`pneumatic-mpc hil serve|run|demo` (loopback only, short runs)."""

from __future__ import annotations

import csv
import threading

import pytest

from mpc.cli import main
from plant import CylinderParams, PneumaticCylinder
from link.udp.server import BenchServer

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


def test_demo_with_an_actuation_offset_compares_with_the_same_offset_in_process(tmp_path, capsys):
    out = tmp_path / "offset"
    assert main(["hil", "demo", "--controller", "pd", "--duration", "0.5", "--actuation-offset-ms", "5",
                 "--out", str(out), "-q"]) == 0
    with (out / "metrics.csv").open() as fh:
        runs = [row[0] for row in csv.reader(fh)][1:]
    assert runs[:2] == ["in process", "in process, same actuation offset"] and len(runs) == 4
    text = capsys.readouterr().out
    assert "actuation offset 5 ms:" in text and "degradation against in process, same offset" in text


def test_an_actuation_offset_beyond_the_sample_is_refused_before_any_work(tmp_path, capsys):
    out = tmp_path / "bad"
    assert main(["hil", "demo", "--controller", "pd", "--duration", "0.5", "--actuation-offset-ms", "10",
                 "--out", str(out), "-q"]) == 2
    assert "actuation_offset must be 0 or" in capsys.readouterr().err and not out.exists()


@pytest.fixture
def config_home(tmp_path, monkeypatch):
    """The user's config folder (where the default key file lives), in a temporary folder."""
    home = tmp_path / "config"
    monkeypatch.setenv("XDG_CONFIG_HOME", str(home))
    return home


def _key_file(path, key):
    path.write_bytes(key + b"\n")
    path.chmod(0o600)
    return path


def test_serve_generates_a_private_key_file_reports_its_port_and_stops_at_duration(capsys, config_home):
    assert main(["hil", "serve", "--port", "0", "--duration", "0.2"]) == 0
    text = capsys.readouterr().out
    assert "bench served on 127.0.0.1:" in text and "ended by duration" in text
    key_file = config_home / "pneumatic-mpc" / "hil.key"
    assert f"generated a new key into {key_file}" in text
    assert key_file.stat().st_mode & 0o777 == 0o600 and len(key_file.read_bytes().strip()) == 64
    assert main(["hil", "serve", "--port", "0", "--duration", "0.1"]) == 0      # the second start reuses it
    assert f"key from {key_file}" in capsys.readouterr().out


def test_serve_without_authentication_needs_the_flag_and_says_so(capsys, config_home):
    assert main(["hil", "serve", "--port", "0", "--duration", "0.1", "--insecure"]) == 0
    assert "--insecure: the link is not authenticated" in capsys.readouterr().err
    assert not (config_home / "pneumatic-mpc").exists()


@pytest.mark.parametrize("bad", [["--Ts", "1e-9"], ["--Ts", "10"], ["--port", "70000"], ["--watchdog", "1e9"]])
def test_serve_refuses_unbounded_arguments_before_serving(bad, config_home):
    # `hil serve --Ts 1e-9` used to never end
    with pytest.raises(SystemExit) as info:
        main(["hil", "serve", "--port", "0", *bad])
    assert info.value.code == 2


def test_a_run_too_short_to_compare_is_refused_before_any_work(tmp_path, capsys):
    # `hil demo --duration 0.01` used to crash with ZeroDivisionError after the run
    out = tmp_path / "short"
    assert main(["hil", "demo", "--controller", "pd", "--duration", "0.01", "--out", str(out), "-q"]) == 2
    err = capsys.readouterr().err
    assert "duration must be in [0.1, " in err and "10 samples" in err
    assert not out.exists()


def test_run_drives_a_served_bench_through_the_proxy(tmp_path, config_home):
    srv = BenchServer(PneumaticCylinder(CylinderParams(), x0=0.1), 0.01)
    (config_home / "pneumatic-mpc").mkdir(parents=True)
    _key_file(config_home / "pneumatic-mpc" / "hil.key", srv.key)       # where `hil serve` keeps it
    t = threading.Thread(target=srv.serve, kwargs={"duration": 10.0}, daemon=True)
    t.start()
    try:
        rc = main(["hil", "run", "--port", str(srv.address[1]), "--controller", "pd", "--duration", "0.5",
                   "--loss", "0.1", "--jitter-ms", "2", "--no-baseline", "--out", str(tmp_path), "-q"])
        t.join()               # the client's BYE ends the server (at the latest its 1000 samples)
    finally:
        srv.stop()
    assert rc == 0 and srv.report.ended_by == "bye"
    assert FILES <= {p.name for p in tmp_path.iterdir()}


def test_keys_come_from_a_private_file_and_a_short_or_readable_one_is_refused(tmp_path, capsys):
    short = _key_file(tmp_path / "short.key", b"abc")
    rc = main(["hil", "demo", "--controller", "pd", "--duration", "0.2", "--key-file", str(short),
               "--out", str(tmp_path / "o"), "-q"])
    assert rc == 2 and "key" in capsys.readouterr().err
    good = _key_file(tmp_path / "good.key", b"0123456789abcdef0123456789abcdef")
    readable = _key_file(tmp_path / "readable.key", b"0123456789abcdef0123456789abcdef")
    readable.chmod(0o644)
    rc = main(["hil", "run", "--port", "9", "--controller", "pd", "--duration", "0.3", "--key-file", str(readable),
               "--out", str(tmp_path / "r"), "-q"])
    assert rc == 2 and "chmod 600" in capsys.readouterr().err
    srv = BenchServer(PneumaticCylinder(CylinderParams(), x0=0.1), 0.01, key=good.read_bytes().strip())
    t = threading.Thread(target=srv.serve, kwargs={"duration": 10.0}, daemon=True)
    t.start()
    try:
        rc = main(["hil", "run", "--port", str(srv.address[1]), "--controller", "pd", "--duration", "0.3",
                   "--key-file", str(good), "--no-baseline", "--out", str(tmp_path / "k"), "-q"])
        t.join()               # the client's BYE ends the server (at the latest its 1000 samples)
    finally:
        srv.stop()
    assert rc == 0 and srv.report.ended_by == "bye" and srv.report.drops.get("auth", 0) == 0


@pytest.mark.parametrize("bad", [["--loss", "1.5"], ["--jitter-ms", "-1"], ["--controller", "lqr"]])
def test_bad_options_exit_2(bad, tmp_path):
    with pytest.raises(SystemExit) as info:
        main(["hil", "demo", *bad, "--out", str(tmp_path)])
    assert info.value.code == 2
