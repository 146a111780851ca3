"""The OPC UA link against the UDP link, in one run, on loopback, encryption on.

Each link's bench runs in a child process, as a real bench would (the UDP bench through
:func:`mpc.experiments.run_hil`'s child, no faults injected; the OPC UA bench as
``python -m mpc opcua serve``, SignAndEncrypt with the policy named). The controller runs
here, in :func:`mpc.loop.remote.run_link`: the same loop, guard and statistics over both links.

Part 1, at 100 Hz on the paper's reference for ``--duration`` seconds: for PD and the
constrained DMC (identified at Ts = 10 ms, seed 0), per link: samples, deadline misses (a
command sent after the next sample's expected arrival), latency (a sample's expected arrival
to its command handed to the link: median, p99, max) and the bench's late wake-ups (OPC UA
bench: samples taken more than Ts/2 after their deadline).

Part 2, PD on the same reference for ``--sweep-duration`` seconds at rising rates
(``--rates``): the highest rate each link holds with < 1 % deadline misses, and what failed
above it.

Prints Markdown tables (``docs/opcua.md`` holds one run's). Times are wall clock on a
possibly shared machine.

Run: ``PYTHONPATH=. python benchmarks/bench_opcua.py [--duration 10] [--policy Basic256Sha256]``
"""

from __future__ import annotations

import argparse
import asyncio
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from identification import identify_plant
from link.opcua import ClientSettings, Pki
from mpc.experiments.hil import make_controller, run_hil
from mpc.experiments.opcua import run_over_opcua
from mpc.loop.reference import PAPER_LEVELS_MM, paper_reference
from mpc.report import Column, Table
from plant import CylinderParams, PneumaticCylinder

USER, PASSWORD = "bench", "benchmark-password"
ROOT = Path(__file__).resolve().parents[1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class OpcUaServerProcess:
    """``python -m mpc opcua serve`` in a child process, with a trusted client folder."""

    def __init__(self, root: Path, Ts: float, duration: float) -> None:
        self.root, self.port = root, _free_port()
        server, client = Pki(root / "server", "server"), Pki(root / "client", "client")
        asyncio.run(server.ensure_own())
        asyncio.run(client.ensure_own())
        server.trust(client.certificate)
        client.trust(server.certificate)
        (root / "password").write_text(PASSWORD + "\n", encoding="utf-8")
        cmd = [sys.executable, "-m", "mpc", "opcua", "serve", "--port", str(self.port), "--pki", str(root / "server"),
               "--user", USER, "--password-file", str(root / "password"), "--Ts", repr(Ts),
               "--duration", repr(duration)]
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        # SIGINT ends the server as Ctrl-C does (reset to the default: a shell's background job ignores it)
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env,
                                     preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        for line in self.proc.stdout:                 # until it listens
            if line.startswith("serving until"):
                break
        else:
            raise RuntimeError("the OPC UA server did not start")

    @property
    def endpoint(self) -> str:
        return f"opc.tcp://127.0.0.1:{self.port}/"

    def finish(self) -> int:
        """Stop the server (SIGINT, as Ctrl-C); return its late wake-ups."""
        self.proc.send_signal(signal.SIGINT)
        out, _ = self.proc.communicate(timeout=60)
        m = re.search(r"'LateWakeups': (\d+)", out or "")
        return int(m.group(1)) if m else -1


def _row(link: str, controller: str, Ts: float, traj, late: int | None) -> list:
    m = traj.metrics()
    lat = np.asarray(traj.latency) * 1e3
    n = traj.t.size
    return [link, controller, round(1.0 / Ts), n, traj.deadline_misses, 100.0 * traj.deadline_misses / n,
            m.latency_median * 1e3, m.latency_p99 * 1e3, float(np.max(lat)), late if late is not None else "n/a",
            "yes" if traj.link.safe_stop else "no"]


def run_udp(factory, Ts: float, duration: float):
    res = run_hil(factory, _reference(duration), duration, Ts=Ts, baseline=False, isolate=True)
    return res.remote, int(res.server.late_wakeups)


def run_opcua(factory, Ts: float, duration: float, policy: str):
    with tempfile.TemporaryDirectory() as tmp:
        srv = OpcUaServerProcess(Path(tmp), Ts, duration + 60.0)
        try:
            settings = ClientSettings(srv.endpoint, Path(tmp) / "client", USER, PASSWORD, policy=policy, Ts=Ts)
            res = run_over_opcua(factory, settings, _reference(duration), duration, baseline=False)
        finally:
            late = srv.finish()
    return res.remote, late


def _reference(duration: float):
    return paper_reference(plateau=duration / len(PAPER_LEVELS_MM))


COLUMNS = [Column("link"), Column("controller"), Column("rate Hz", "d"), Column("samples", "d"),
           Column("deadline misses", "d"), Column("misses %", ".2f"), Column("latency median ms", ".2f"),
           Column("latency p99 ms", ".2f"), Column("latency max ms", ".2f"), Column("bench late wake-ups"),
           Column("safe stop")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="seconds per run at 100 Hz (default 10)")
    ap.add_argument("--sweep-duration", type=float, default=5.0, help="seconds per run of the rate sweep")
    ap.add_argument("--rates", type=float, nargs="*", default=[100.0, 200.0, 333.0, 500.0],
                    help="rates of the sweep (Hz), rising")
    ap.add_argument("--policy", default="Basic256Sha256", help="OPC UA security policy (SignAndEncrypt)")
    args = ap.parse_args()
    model = identify_plant(PneumaticCylinder(CylinderParams()), Ts=0.01, seed=0).step_response
    t0 = time.perf_counter()
    rows = []
    for name in ("pd", "cdmc"):
        def factory(name=name):
            return make_controller(name, model, Ts=0.01)
        traj, late = run_udp(factory, 0.01, args.duration)
        rows.append(_row("UDP", name, 0.01, traj, late))
        traj, late = run_opcua(factory, 0.01, args.duration, args.policy)
        rows.append(_row(f"OPC UA {args.policy} SignAndEncrypt", name, 0.01, traj, late))
    print("## At 100 Hz\n")
    print(Table(COLUMNS, rows).to_markdown())
    sweep = []
    held = {}
    for link in ("UDP", "OPC UA"):
        for rate in args.rates:
            Ts = 1.0 / rate
            def factory(Ts=Ts):
                return make_controller("pd", None, Ts=Ts)
            traj, late = (run_udp(factory, Ts, args.sweep_duration) if link == "UDP"
                          else run_opcua(factory, Ts, args.sweep_duration, args.policy))
            row = _row(link, "pd", Ts, traj, late)
            sweep.append(row)
            if row[5] < 1.0 and not traj.link.safe_stop:
                held[link] = rate
            else:
                break
    print("\n## Rate sweep (PD)\n")
    print(Table(COLUMNS, sweep).to_markdown())
    print("\nhighest rate with < 1 % deadline misses: "
          + ", ".join(f"{k} {v:g} Hz" for k, v in held.items()))
    print(f"\n(total {time.perf_counter() - t0:.0f} s; {os.cpu_count()} CPUs, load average "
          f"{', '.join(f'{x:.2f}' for x in os.getloadavg())})")


if __name__ == "__main__":
    main()
