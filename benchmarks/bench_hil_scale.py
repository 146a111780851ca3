"""How many 100 Hz loops one machine holds: N bench servers and N controllers at once.

Each loop is a bench server in its own process (:class:`mpc.experiments.hil_process.BenchProcess`:
the simulated bench on a UDP socket, authenticated, paced by its clock) and its controller in
another process (:func:`mpc.run_remote` on 127.0.0.1, no faults), as N benches and N
controller processes would share one computer. The controllers are built first (identification
once, in this process; the NMPC compiles in each worker), then every loop starts at once and
runs ``--duration`` seconds. A loop holds if its deadline misses (a command sent after the next
sample's expected arrival, or a sample skipped) are below 1 % of its samples and it ended
without a safe stop; N holds if every loop does. For each controller N rises through ``--n``
and the table gives the largest N that held, with the worst loop's figures at each N.

Controllers: ``cdmc`` (the constrained DMC in Python, OSQP), ``compiled`` (its generated C;
needs gcc), ``nmpc`` (the NMPC on its EKF, CasADi's JIT when gcc is found).

Figures depend on the machine and on everything else it runs: take them on a quiet machine.
``--write-docs`` puts the table between the markers of ``docs/hil.md``.

Run (quiet machine, about 10 min): ``PYTHONPATH=. python benchmarks/bench_hil_scale.py --write-docs``
Smoke test: ``PYTHONPATH=. python benchmarks/bench_hil_scale.py --controllers cdmc --n 1 2 --duration 2``
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from identification import identify_plant
from mpc import BENCH_CONSTRAINTS, ConstrainedDMC, StepResponse, paper_reference, run_remote
from mpc.codegen import CompiledController, generate
from mpc.codegen.build import compiler_missing
from mpc.experiments.hil import make_controller
from mpc.experiments.hil_process import BenchProcess
from mpc.report import Column, Table, number
from link.udp.protocol import new_key
from plant import CylinderParams, PneumaticCylinder

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs" / "hil.md"
BEGIN, END = "<!-- loop-scale: begin (benchmarks/bench_hil_scale.py --write-docs) -->", "<!-- loop-scale: end -->"
TS = 0.01
MISS_LIMIT = 0.01


# ------------------------------------------------------------------ the controller's process
def _controller(cfg: dict):
    if cfg["kind"] == "cdmc":
        g = np.load(cfg["model"])
        return ConstrainedDMC(StepResponse(g, Ts=TS, integrating=cfg["integrating"]), p=20, m=20, lam=80.0,
                              constraints=BENCH_CONSTRAINTS, u0=5.0)
    if cfg["kind"] == "compiled":
        return CompiledController(cfg["folder"])
    return make_controller("nmpc", Ts=TS, jit=cfg["jit"])


def worker(cfg: dict) -> None:
    """Build the controller, warm it up, say ``ready``, wait for the go (the bench's address),
    run, report. The warm-up is one step at the bench's start (at rest at 100 mm, setpoint
    100 mm: no move), so that a first call's one-off cost (the NMPC's) is not in the run."""
    ctl = _controller(cfg)
    ctl.step(100.0, 100.0)
    print("ready", flush=True)
    host, port = json.loads(sys.stdin.readline())
    tr = run_remote(ctl, (host, int(port)), paper_reference(plateau=cfg["duration"] / 6), cfg["duration"], Ts=TS,
                    key=bytes.fromhex(cfg["key"]), connect_timeout=30.0)
    misses = tr.deadline_misses
    print(json.dumps({"samples": int(tr.t.size), "misses": int(misses), "skipped": int(tr.link.skipped),
                      "safe_stop": bool(tr.link.safe_stop), "latency_p99": float(np.percentile(tr.latency, 99)),
                      "step_p99": float(np.percentile(tr.solve_time, 99))}), flush=True)


# ------------------------------------------------------------------ the parent
def _spawn_worker(cfg: dict) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
    return subprocess.Popen([sys.executable, __file__, "--worker", json.dumps(cfg)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True, env=env)


def run_loops(cfg: dict, n: int, duration: float) -> list[dict]:
    """``n`` loops at once; one result per loop (``holds``: < 1 % misses, no safe stop)."""
    workers = [_spawn_worker(dict(cfg, duration=duration)) for _ in range(n)]
    benches: list[BenchProcess] = []
    results = []
    try:
        for w in workers:                       # every controller built before any bench starts
            if w.stdout.readline().strip() != "ready":
                raise RuntimeError("a controller process failed to start")
        key = bytes.fromhex(cfg["key"])
        benches = [BenchProcess(dict(x0=0.1, Ts=TS, key=key, watchdog=10), {}, int(duration / TS) + 1000)
                   for _ in range(n)]
        for b in benches:
            b.wait_ready()
        for w, b in zip(workers, benches):
            w.stdin.write(json.dumps(list(b.server_address)) + "\n")
            w.stdin.flush()
        for w in workers:
            line = w.stdout.readline()
            results.append(json.loads(line) if line else {"samples": 0, "misses": 0, "skipped": 0,
                                                          "safe_stop": True, "latency_p99": np.nan,
                                                          "step_p99": np.nan})
    finally:
        for b in benches:
            b.stop()
        for w in workers:
            try:
                w.wait(timeout=30)
            except subprocess.TimeoutExpired:
                w.kill()
                w.wait()
    for r in results:
        r["miss_pct"] = 100.0 * r["misses"] / max(r["samples"], 1)
        r["holds"] = r["samples"] > 0 and not r["safe_stop"] and r["misses"] < MISS_LIMIT * r["samples"]
    return results


def _configs(names: list[str], folder: Path) -> dict[str, dict]:
    key = new_key().hex()
    sr = identify_plant(PneumaticCylinder(CylinderParams(), x0=0.25), Ts=TS, seed=0).step_response
    np.save(folder / "g.npy", np.asarray(sr.g))
    out: dict[str, dict] = {}
    for name in names:
        if name == "cdmc":
            out["constrained DMC (Python)"] = dict(kind="cdmc", model=str(folder / "g.npy"),
                                                   integrating=bool(sr.integrating), key=key)
        elif name == "compiled":
            if compiler_missing() is not None:
                print(f"compiled: skipped ({compiler_missing()})", file=sys.stderr)
                continue
            ctl = ConstrainedDMC(sr, p=20, m=20, lam=80.0, constraints=BENCH_CONSTRAINTS, u0=5.0)
            out["compiled constrained DMC (C)"] = dict(kind="compiled", folder=str(generate(ctl, folder / "c")),
                                                       key=key)
            CompiledController(out["compiled constrained DMC (C)"]["folder"])      # built once, here
        elif name == "nmpc":
            out["NMPC (EKF)"] = dict(kind="nmpc", jit=compiler_missing() is None, key=key)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--controllers", nargs="+", default=["cdmc", "compiled", "nmpc"],
                    choices=["cdmc", "compiled", "nmpc"])
    ap.add_argument("--n", nargs="+", type=int, default=[1, 2, 3, 4, 6, 8, 12, 16, 24, 32])
    ap.add_argument("--duration", type=float, default=20.0, help="seconds per run (default 20)")
    ap.add_argument("--write-docs", action="store_true")
    args = ap.parse_args(argv)
    if args.worker is not None:
        worker(json.loads(args.worker))
        return 0
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_scale_") as tmp:
        for label, cfg in _configs(args.controllers, Path(tmp)).items():
            held = 0
            for n in sorted(args.n):
                res = run_loops(cfg, n, args.duration)
                worst = max(res, key=lambda r: r["miss_pct"])
                ok = all(r["holds"] for r in res)
                print(f"  {label}: N = {n}: {'holds' if ok else 'fails'}; worst loop {worst['miss_pct']:.2f} % "
                      f"misses, step p99 {1e3 * worst['step_p99']:.2f} ms", file=sys.stderr)
                rows.append((label, n, ok, worst["miss_pct"], sum(r["safe_stop"] for r in res),
                             1e3 * max(r["latency_p99"] for r in res), 1e3 * max(r["step_p99"] for r in res)))
                if not ok:
                    break
                held = n
            rows.append((label, f"**holds {held}**", "", np.nan, 0, np.nan, np.nan))
    f2 = number(".2f")
    table = Table([Column("controller"), Column("N loops"), Column("all < 1 % misses"),
                   Column("worst loop misses %", f2), Column("safe stops"), Column("latency p99 ms (worst)", f2),
                   Column("step p99 ms (worst)", f2)], rows)
    md = table.to_markdown()
    print(md)
    if args.write_docs:
        cores = os.cpu_count()
        cmd = " ".join(["PYTHONPATH=. python benchmarks/bench_hil_scale.py", *(argv or sys.argv[1:])])
        block = (f"{BEGIN}\n`{cmd}` on {cores} cores, load average {os.getloadavg()[0]:.1f} at the end, "
                 f"{args.duration:g} s per run:\n\n{md}\n{END}")
        text = DOCS.read_text(encoding="utf-8")
        pattern = re.compile(re.escape(BEGIN) + ".*?" + re.escape(END), re.S)
        if not pattern.search(text):
            raise SystemExit(f"{DOCS} has no {BEGIN} ... {END} block")
        DOCS.write_text(pattern.sub(lambda _: block, text), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
