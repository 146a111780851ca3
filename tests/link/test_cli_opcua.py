"""`pneumatic-mpc opcua pki|serve|run` on loopback: the setup a user follows in docs/opcua.md."""

from __future__ import annotations

import socket
import threading
import time

from mpc.cli import main

FILES = {"latency.png", "metrics.csv", "summary.md", "trajectory.csv", "trajectory.png"}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_pki_serve_and_run_as_the_docs_say(tmp_path, capsys):
    server_dir, client_dir = tmp_path / "server", tmp_path / "client"
    password = tmp_path / "password"
    password.write_text("s3cret\n", encoding="utf-8")
    assert main(["opcua", "pki", "--pki", str(server_dir), "--role", "server"]) == 0
    assert main(["opcua", "pki", "--pki", str(client_dir), "--role", "client",
                 "--trust", str(server_dir / "own" / "server_cert.der")]) == 0
    assert main(["opcua", "pki", "--pki", str(server_dir), "--role", "server",
                 "--trust", str(client_dir / "own" / "client_cert.der")]) == 0
    port = _free_port()
    codes: list[int] = []
    serve = threading.Thread(target=lambda: codes.append(main(
        ["opcua", "serve", "--port", str(port), "--pki", str(server_dir), "--user", "op", "--password-file",
         str(password), "--duration", "4"])), daemon=True)
    serve.start()
    deadline = time.monotonic() + 30
    while True:                    # until the server listens (bounded; no timing is asserted)
        time.sleep(0.1)
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                break
        assert time.monotonic() < deadline, "the server did not listen"
    out = tmp_path / "report"
    rc = main(["opcua", "run", "--endpoint", f"opc.tcp://127.0.0.1:{port}/", "--controller", "pd", "--pki",
               str(client_dir), "--user", "op", "--password-file", str(password), "--duration", "0.5",
               "--no-baseline", "--out", str(out), "-q"])
    serve.join(15)
    text = capsys.readouterr().out
    assert rc == 0 and codes == [0]
    assert FILES <= {p.name for p in out.iterdir()}
    assert f"bench served at opc.tcp://127.0.0.1:{port}/" in text
    assert "Basic256Sha256_SignAndEncrypt" in text and "NoSecurity" not in text
    assert "s=Bench.Axis1.Command" in text and "s=Bench.Axis1.Position" in text


def test_a_missing_password_file_is_an_argument_error(tmp_path, capsys):
    rc = main(["opcua", "serve", "--port", "0", "--pki", str(tmp_path), "--user", "op", "--password-file",
               str(tmp_path / "missing"), "--duration", "1"])
    assert rc == 2 and "password_file" in capsys.readouterr().err
