"""`pneumatic-mpc opcua pki|serve|run` on loopback: the setup a user follows in docs/opcua.md.

The server runs as the user runs it, in a process of its own until interrupted (Ctrl-C, here
SIGINT), so the test waits for what it needs (the server's "serving" line, the end of the
run) instead of racing a served duration; the timeouts below are hang guards only."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from mpc.cli import main
from mpc.cli import opcua as opcua_cli

FILES = {"latency.png", "metrics.csv", "summary.md", "trajectory.csv", "trajectory.png"}
ROOT = Path(__file__).resolve().parents[2]
#: Bounds against a hang, not figures (`opcua run --request-timeout/--connect-timeout`): a loaded
#: host may be slow to open the encrypted session and to deliver the first measurement
HANG_GUARD_S = 60.0


def _serve(server_dir: Path, password: Path, log) -> subprocess.Popen:
    """``pneumatic-mpc opcua serve`` in a process of its own; its log to the file ``log`` (a pipe
    nobody reads could fill and block the server)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    return subprocess.Popen([sys.executable, "-m", "mpc", "opcua", "serve", "--port", "0", "--pki", str(server_dir),
                             "--user", "op", "--password-file", str(password)],
                            stdout=subprocess.PIPE, stderr=log, text=True, env=env, cwd=ROOT)


def test_pki_serve_and_run_as_the_docs_say(tmp_path, capsys):
    server_dir, client_dir = tmp_path / "server", tmp_path / "client"
    password = tmp_path / "password"
    password.write_text("s3cret\n", encoding="utf-8")
    assert main(["opcua", "pki", "--pki", str(server_dir), "--role", "server"]) == 0
    assert main(["opcua", "pki", "--pki", str(client_dir), "--role", "client",
                 "--trust", str(server_dir / "own" / "server_cert.der")]) == 0
    assert main(["opcua", "pki", "--pki", str(server_dir), "--role", "server",
                 "--trust", str(client_dir / "own" / "client_cert.der")]) == 0
    log_path = tmp_path / "serve.log"
    with log_path.open("w") as log:
        server = _serve(server_dir, password, log)
    try:
        served: list[str] = []
        for line in server.stdout:       # until it listens; the loop ends early if the server dies
            served.append(line)
            if line.startswith("serving until interrupted"):
                break
        text = "".join(served)
        ready = re.search(r"^bench served at (opc\.tcp://127\.0\.0\.1:(\d+)/)$", text, flags=re.M)
        assert ready and int(ready.group(2)) > 0, text + log_path.read_text()   # --port 0: the OS's port, printed
        out = tmp_path / "report"
        # --max-losses: a loaded host may miss samples; the promise here is the setup, not the stop
        rc = main(["opcua", "run", "--endpoint", ready.group(1), "--controller", "pd", "--pki", str(client_dir),
                   "--user", "op", "--password-file", str(password), "--duration", "0.5", "--max-losses", "100000",
                   "--no-baseline", "--out", str(out), "-q", "--request-timeout", str(HANG_GUARD_S),
                   "--connect-timeout", str(HANG_GUARD_S)])
    finally:
        server.send_signal(signal.SIGINT)
        try:
            rest, _ = server.communicate(timeout=120)
        finally:
            if server.poll() is None:       # a hang: fail without leaving the server behind
                server.kill()
                server.communicate()
    assert rc == 0 and server.returncode == 0, log_path.read_text()
    assert FILES <= {p.name for p in out.iterdir()}
    assert "Basic256Sha256_SignAndEncrypt" in text and "NoSecurity" not in text
    assert "s=Bench.Axis1.Command" in text and "s=Bench.Axis1.Position" in text
    # the interrupted server reports what it served: the run's commands reached the bench
    summary = re.search(r"served (\d+) samples; commands applied (\d+);", rest)
    assert summary and int(summary.group(1)) > 0 and int(summary.group(2)) > 0, rest
    capsys.readouterr()


def test_a_missing_password_file_is_an_argument_error(tmp_path, capsys):
    rc = main(["opcua", "serve", "--port", "0", "--pki", str(tmp_path), "--user", "op", "--password-file",
               str(tmp_path / "missing"), "--duration", "1"])
    assert rc == 2 and "password_file" in capsys.readouterr().err


def _run_args(tmp_path, *extra: str) -> list[str]:
    return ["opcua", "run", "--endpoint", "opc.tcp://127.0.0.1:4840/", "--controller", "pd", "--pki", str(tmp_path),
            "--no-baseline", "--out", str(tmp_path / "report"), "-q", *extra]


@pytest.mark.parametrize("option", ["--request-timeout", "--connect-timeout"])
@pytest.mark.parametrize("value, message", [("0", "> 0 and at most 600 s, got 0.0"), ("-1", "> 0 and at most 600 s"),
                                            ("600.5", "at most 600 s, got 600.5"), ("nan", "finite real number"),
                                            ("soon", "expected a timeout in s, got 'soon'")])
def test_run_refuses_a_timeout_out_of_range_naming_the_option(tmp_path, capsys, monkeypatch, option, value, message):
    called = []
    monkeypatch.setattr(opcua_cli, "run_over_opcua", lambda *a, **k: called.append(k))
    with pytest.raises(SystemExit) as exc:
        main(_run_args(tmp_path, option, value))
    err = capsys.readouterr().err
    assert exc.value.code == 2 and f"argument {option}" in err and message in err, err
    assert called == []


def test_run_passes_its_timeouts_to_the_link(tmp_path, monkeypatch):
    seen = {}

    def fake_run(factory, settings, reference, duration, **kw):
        seen.update(request_timeout=settings.request_timeout, connect_timeout=kw["connect_timeout"])
        raise RuntimeError("stop here")

    monkeypatch.setattr(opcua_cli, "run_over_opcua", fake_run)
    assert main(_run_args(tmp_path, "--request-timeout", "7.5", "--connect-timeout", "12")) == 1
    assert seen == {"request_timeout": 7.5, "connect_timeout": 12.0}
    assert main(_run_args(tmp_path)) == 1
    assert seen == {"request_timeout": 4.0, "connect_timeout": 2.0}       # the documented defaults
