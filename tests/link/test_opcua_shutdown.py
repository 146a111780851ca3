"""The served bench ends promptly: a schedule that cannot keep up still serves sessions and a
stop, a stop that outlasts its bound aborts the connections, and ``pneumatic-mpc opcua serve``
ends on SIGINT or SIGTERM with a client session open, releasing its port.

Each case makes the awkward condition certain rather than likely: a plant slower than the
sampling period (the schedule is always late), an asyncua stop that never returns, a client
that stops reading. The timeouts below only bound a hang."""

from __future__ import annotations

import asyncio
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from _link_cases import PASSWORD, USER, third_party_client
from link.opcua import NAMESPACE_URI, BenchSettings, Credentials, OpcUaBenchServer, Pki, ServerSettings, node_id
from link.opcua.shutdown import stop_server

ROOT = Path(__file__).resolve().parents[2]
HANG_GUARD_S = 120.0


class _SlowPlant:
    """A plant whose sample takes twice the sampling period: the bench is always late."""

    def __init__(self, Ts: float) -> None:
        self.Ts = Ts

    def step(self, u: float, Ts: float) -> float:
        time.sleep(2 * self.Ts)
        return 100.0


def _trusting(root: Path) -> tuple[Pki, Pki]:
    """A server folder and a client folder that trust each other."""
    server, client = Pki(root / "server", "server"), Pki(root / "client", "client")
    asyncio.run(server.ensure_own())
    asyncio.run(client.ensure_own())
    server.trust(client.certificate, "controller.der")
    client.trust(server.certificate, "bench.der")
    return server, client


def test_a_server_behind_its_schedule_still_answers_a_client_and_stops(tmp_path):
    Ts = 0.002
    _, client_pki = _trusting(tmp_path)
    server = OpcUaBenchServer(_SlowPlant(Ts), ServerSettings(tmp_path / "server", Credentials(USER, PASSWORD)),
                              BenchSettings(Ts=Ts, watchdog=None))
    server.start(timeout=HANG_GUARD_S)
    try:
        async def read_position() -> float:
            client = await third_party_client(server.endpoint, client_pki, USER, PASSWORD)
            async with client:
                return await client.get_node(node_id("Position", server.namespace_index)).read_value()

        assert asyncio.run(read_position()) == 100.0     # answered between late samples
    finally:
        report = server.stop(timeout=HANG_GUARD_S)
    assert report.clean_stop
    assert report.faults["LateWakeups"] > 0               # the schedule was late, as the case says


class _Transport:
    def __init__(self) -> None:
        self.closed = self.aborted = 0

    def close(self) -> None:
        self.closed += 1

    def abort(self) -> None:
        self.aborted += 1


class _StuckServer:
    """What a stuck asyncua ``Server`` looks like to :func:`stop_server`: ``stop()`` never returns."""

    def __init__(self) -> None:
        self.transport = _Transport()
        self.iserver = type("IServer", (), {"asyncio_transports": [self.transport]})()
        self.cancelled = False

    async def stop(self) -> None:
        try:
            await asyncio.Event().wait()
        except asyncio.CancelledError:
            self.cancelled = True
            raise


def test_a_stop_that_outlasts_its_bound_is_cancelled_and_its_connections_aborted():
    stuck = _StuckServer()
    assert asyncio.run(stop_server(stuck, timeout=0.2)) is False
    assert stuck.cancelled and stuck.transport.closed == 1 and stuck.transport.aborted >= 1


class _Stops:
    def __init__(self) -> None:
        self.transport = _Transport()
        self.iserver = type("IServer", (), {"asyncio_transports": [self.transport]})()

    async def stop(self) -> None:
        self.iserver.asyncio_transports.clear()


def test_a_stop_within_its_bound_is_clean():
    assert asyncio.run(stop_server(_Stops(), timeout=HANG_GUARD_S)) is True


class _Ignore:
    def datachange_notification(self, node, value, data) -> None:
        pass


def _port_is_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
            s.listen()
        except OSError:
            return False
    return True


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_serve_ends_on_a_signal_with_a_session_open_and_releases_its_port(tmp_path, sig):
    server_pki, client_pki = _trusting(tmp_path)
    password = tmp_path / "password"
    password.write_text(PASSWORD + "\n", encoding="utf-8")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    log_path = tmp_path / "serve.log"
    # --Ts 0.1 ms: no host takes a sample that fast, so the bench is late at every sample
    with log_path.open("w") as log:
        proc = subprocess.Popen([sys.executable, "-m", "mpc", "opcua", "serve", "--port", "0", "--Ts", "0.0001",
                                 "--pki", str(server_pki.root), "--user", USER, "--password-file", str(password)],
                                stdout=subprocess.PIPE, stderr=log, text=True, env=env, cwd=ROOT)
    try:
        lines = []
        for line in proc.stdout:
            lines.append(line)
            if line.startswith("serving until interrupted"):
                break
        ready = re.search(r"^bench served at (opc\.tcp://127\.0\.0\.1:(\d+)/)$", "".join(lines), flags=re.M)
        assert ready, "".join(lines) + log_path.read_text()
        endpoint, port = ready.group(1), int(ready.group(2))

        async def signal_during_a_session() -> int:
            client = await third_party_client(endpoint, client_pki, USER, PASSWORD)
            await client.connect()
            ns = await client.get_namespace_index(NAMESPACE_URI)
            sub = await client.create_subscription(0, _Ignore())
            await sub.subscribe_data_change(client.get_node(node_id("Position", ns)))
            proc.send_signal(sig)
            # the client's loop is blocked from here on: a peer that stops reading
            code = proc.wait(HANG_GUARD_S)
            client.disconnect_socket()
            return code

        code = asyncio.run(signal_during_a_session())
        rest = proc.stdout.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert code == 0, rest + log_path.read_text()
    summary = re.search(r"served (\d+) samples; .*'LateWakeups': (\d+).*; stopped by (\w+)$", rest, flags=re.M)
    assert summary, rest
    assert int(summary.group(2)) > 0 and summary.group(3) == sig.name
    assert _port_is_free(port)
