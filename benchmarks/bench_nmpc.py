"""Timing of the nonlinear MPC solve per sample, for each solver option, against Ts.

Closed loop with full-state feedback on the simulated bench (``PneumaticCylinder``), the
paper's reference (``paper_reference``, setpoints previewed), horizon 20, BENCH_CONSTRAINTS.
For each configuration: construction (incl. JIT compile) time, the first call (the cold
start, solved to convergence), median and p99 of the solver call over every step
(``NonlinearMPC.last_record.solve_time``, the first included) and their ratio to Ts, the
CPU time of the controller's thread per step (median, p99, the first left out: what a loaded
machine inflates least), median
iterations, failures (fallback moves), IAE and SSE; as a baseline the per-step time of the
paper's DMC (eq 21) measured in the same run.

A configuration is ``solver[:jit|:nojit]`` (no flag: the NMPC's default, JIT whenever gcc is
found), ``rti-<qpsol>`` the condensed real-time iteration with that dense QP solver,
``rti-sqp-<qpsol>`` ``sqpmethod``'s with that sparse one; ``default`` is
``NonlinearMPC(params, horizon=20, Ts=0.01, constraints=...)`` as a new user writes it. ``--steps`` adds steps across the stroke from rest (several starts and
targets, 1 V per sample), with the failures and the first moves of each configuration.

``--startup`` measures what a new process pays instead: each of ``--runs`` fresh Python
processes constructs the default NMPC (the compiled code from the on-disk cache, compiled by
the first process when the cache is empty, see ``mpc.nmpc.jit_cache``) and makes its first
call (the cold start); it reports the construction and first-call times and whether the
process compiled. ``--cache-dir`` selects the cache folder (default: the user's cache);
``--cold`` empties it first, so the first process compiles.

Usage::

    PYTHONPATH=. /work/venv/bin/python benchmarks/bench_nmpc.py                  # 4 s of reference
    PYTHONPATH=. /work/venv/bin/python benchmarks/bench_nmpc.py --duration 15 --configs default rti:nojit
    PYTHONPATH=. /work/venv/bin/python benchmarks/bench_nmpc.py --configs default ipopt --steps
    PYTHONPATH=. /work/venv/bin/python benchmarks/bench_nmpc.py --startup --runs 5 --cold --cache-dir /tmp/nmpc-cache
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from typing import Any

import numpy as np

from mpc import BENCH_CONSTRAINTS, DMC, Constraints, StepResponse, paper_reference, run_closed_loop
from mpc.nmpc import NonlinearMPC, SmoothCylinderModel, StateFeedback, clear_cache
from plant import CylinderParams, PneumaticCylinder

TS = 0.01
CONFIGS = ("default", "rti:nojit", "rti-sqp:jit", "ipopt:nojit", "ipopt:jit")
STEP_CASES = ((0.15, 300.0), (0.05, 450.0), (0.45, 50.0), (0.30, 480.0), (0.20, 10.0), (0.25, 260.0))
"""(start x0 in m, target in mm) of ``--steps``: across the stroke from rest, both ways."""


def _make(cfg: str, params: CylinderParams, model: SmoothCylinderModel,
          constraints: Constraints = BENCH_CONSTRAINTS) -> NonlinearMPC:
    if cfg == "default":
        return NonlinearMPC(params, horizon=20, Ts=TS, constraints=constraints, model=model)
    name, _, flag = cfg.partition(":")
    kw: dict[str, Any] = {} if not flag else {"jit": flag == "jit"}
    if name == "ipopt-gn":
        name, kw["hessian"] = "ipopt", "gauss-newton"
    elif name.startswith("rti-sqp-"):  # rti-sqp-<qpsol>: sqpmethod's step with that sparse QP solver
        name, kw["qpsol"] = "rti-sqp", name[8:]
    elif name.startswith("rti-") and name != "rti-sqp":  # rti-<qpsol>: the condensed step, that dense QP solver
        name, kw["qpsol"] = "rti", name[4:]
    return NonlinearMPC(params, horizon=20, Ts=TS, constraints=constraints, solver=name,
                        model=model, **kw)


class CPUClock:
    """Records the CPU time of the calling thread in each ``step`` of a controller (an
    instance attribute wraps the method for the ``with`` block; the class is untouched)."""

    def __init__(self, ctl: NonlinearMPC) -> None:
        self.ctl, self.cpu, self.solve, self.iters = ctl, [], [], []
        self._step = ctl.step

    def __enter__(self) -> "CPUClock":
        def step(y: Any, w: Any) -> float:
            c0 = time.thread_time()
            u = self._step(y, w)
            self.cpu.append(time.thread_time() - c0)
            self.solve.append(self.ctl.last_record.solve_time)
            self.iters.append(self.ctl.last_record.iterations)
            return u
        self.ctl.step = step
        return self

    def __exit__(self, *exc: Any) -> None:
        del self.ctl.step


def run(configs: list[str], duration: float, progress: Any = None) -> list[dict]:
    params = CylinderParams()
    model = SmoothCylinderModel(params)
    ref = paper_reference()
    rows = []
    # baseline in the same run: the closed-form DMC step (eq 21) on a rough ramp model
    g = np.cumsum(np.clip(np.arange(1, 101) * 0.4 - 0.2, 0, 2.0))
    dmc = DMC(StepResponse(g, Ts=TS, integrating=True), p=20, m=20, lam=80.0, u_min=0.0, u_max=10.0)
    tr = run_closed_loop(dmc, PneumaticCylinder(params, x0=0.1), ref, Ts=TS, duration=duration)
    base = float(np.median(tr.solve_time))
    m = tr.metrics()
    rows.append({"config": "DMC eq 21 (baseline)", "build_s": 0.0, "first_ms": tr.solve_time[0] * 1e3,
                 "cpu_median_ms": math.nan, "cpu_p99_ms": math.nan,
                 "median_ms": base * 1e3, "p99_ms": float(np.percentile(tr.solve_time, 99)) * 1e3,
                 "iters": 0.0, "failures": 0, "steps": len(tr.t), "iae": m.iae, "sse": m.sse})
    for cfg in configs:
        t0 = time.perf_counter()
        ctl = _make(cfg, params, model)
        build = time.perf_counter() - t0
        cyl = PneumaticCylinder(params, x0=0.1)
        ctl.estimator = StateFeedback(cyl)
        with CPUClock(ctl) as clock:
            tr = run_closed_loop(ctl, cyl, ref, Ts=TS, duration=duration, preview=True)
        st_a, it, cpu = np.array(clock.solve), clock.iters, clock.cpu
        m = tr.metrics()
        rows.append({"config": f"{cfg} ({'jit' if ctl.jit else 'no jit'})", "build_s": build,
                     "first_ms": st_a[0] * 1e3, "median_ms": float(np.median(st_a)) * 1e3,
                     "p99_ms": float(np.percentile(st_a, 99)) * 1e3, "iters": float(np.median(it)),
                     "failures": ctl.counters.failures, "steps": len(st_a), "iae": m.iae, "sse": m.sse,
                     "cpu_median_ms": float(np.median(cpu[1:])) * 1e3,
                     "cpu_p99_ms": float(np.percentile(cpu[1:], 99)) * 1e3})
        if progress is not None:
            progress(rows)
    return rows


def run_steps(configs: list[str], duration: float = 1.5) -> list[dict]:
    """Steps across the stroke from rest (:data:`STEP_CASES`), limits 0-10 V, 1 V per sample,
    0-500 mm: failures, first four moves and final error of each configuration."""
    params = CylinderParams()
    model = SmoothCylinderModel(params)
    c = Constraints(u_min=0.0, u_max=10.0, du_max=1.0, y_min=0.0, y_max=500.0)
    rows = []
    for cfg in configs:
        ctl = _make(cfg, params, model, c)
        for x0, target in STEP_CASES:
            cyl = PneumaticCylinder(params, x0=x0)
            ctl.estimator = StateFeedback(cyl)
            ctl.reset()
            tr = run_closed_loop(ctl, cyl, target, Ts=TS, duration=duration)
            st = np.asarray(tr.solve_time[1:])  # the cold start left out
            rows.append({"config": cfg, "x0_mm": x0 * 1e3, "target_mm": target,
                         "median_ts": float(np.median(st)) / TS, "p99_ts": float(np.percentile(st, 99)) / TS,
                         "first_moves": tuple(np.round(tr.u[:4], 2)), "failures": ctl.counters.failures,
                         "holds": ctl.counters.holds, "steps": len(tr.t),
                         "final_error_mm": float(target - tr.y[-1])})
    return rows


_STARTUP_CHILD = """
import json, sys, time
t0 = time.perf_counter()
from mpc import BENCH_CONSTRAINTS
from mpc.nmpc import NonlinearMPC
from plant import CylinderParams, PneumaticCylinder
t1 = time.perf_counter()
ctl = NonlinearMPC(CylinderParams(), horizon=20, Ts=0.01, constraints=BENCH_CONSTRAINTS,
                   cache_dir=sys.argv[1] or None)
t2 = time.perf_counter()
ctl.step_state(PneumaticCylinder(CylinderParams(), x0=0.1).state, 250.0)
t3 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "build_s": t2 - t1, "first_s": t3 - t2, "jit": ctl.jit,
                  "compiled": any(e.built for e in ctl.cache_entries.values()),
                  "status": ctl.last_record.status}))
"""


def run_startup(runs: int, cache_dir: str | None, cold: bool) -> list[dict]:
    """Construct the default NMPC and make its first call in ``runs`` fresh processes."""
    if cold:
        clear_cache(cache_dir)
    rows = []
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.getcwd(), os.environ.get("PYTHONPATH", "")]))
    for k in range(runs):
        out = subprocess.run([sys.executable, "-c", _STARTUP_CHILD, cache_dir or ""], capture_output=True,
                             text=True, check=True, env=env).stdout
        rows.append(dict(json.loads(out.strip().splitlines()[-1]), run=k + 1))
    return rows


def startup_markdown(rows: list[dict]) -> str:
    lines = ["| process | compiled | import s | construction s | first call s | first call status |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['run']} | {'yes' if r['compiled'] else 'no'} | {r['import_s']:.2f} | "
                     f"{r['build_s']:.2f} | {r['first_s']:.3f} | {r['status']} |")
    return "\n".join(lines)


def steps_markdown(rows: list[dict]) -> str:
    lines = ["| config | start mm | target mm | first moves V | failures/steps | holds | final error mm "
             "| step median/Ts | step p99/Ts |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['config']} | {r['x0_mm']:.0f} | {r['target_mm']:.0f} | "
                     f"{', '.join(f'{u:.2f}' for u in r['first_moves'])} | {r['failures']}/{r['steps']} | "
                     f"{r['holds']} | {r['final_error_mm']:.2f} | {r['median_ts']:.2f} | {r['p99_ts']:.2f} |")
    return "\n".join(lines)


def to_markdown(rows: list[dict]) -> str:
    lines = ["| config | build s | first call ms | median ms | p99 ms | median/Ts | p99/Ts | CPU median ms "
             "| CPU p99 ms | median iters | failures/steps | IAE mm·s | SSE mm |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['config']} | {r['build_s']:.1f} | {r['first_ms']:.1f} | {r['median_ms']:.2f} | "
            f"{r['p99_ms']:.2f} | {r['median_ms'] / (TS * 1e3):.2f} | {r['p99_ms'] / (TS * 1e3):.2f} | "
            f"{r['cpu_median_ms']:.2f} | {r['cpu_p99_ms']:.2f} | "
            f"{r['iters']:.0f} | {r['failures']}/{r['steps']} | {r['iae']:.1f} | {r['sse']:.2f} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--configs", nargs="*", default=list(CONFIGS),
                    help=f"solver[:jit] entries, any of {CONFIGS}")
    ap.add_argument("--duration", type=float, default=4.0, help="seconds of the paper reference")
    ap.add_argument("--steps", action="store_true", help="also the steps across the stroke from rest")
    ap.add_argument("--startup", action="store_true",
                    help="only the construction and first call of the default in fresh processes")
    ap.add_argument("--runs", type=int, default=3, help="processes of --startup")
    ap.add_argument("--cache-dir", default=None, help="cache folder of --startup (default: the user's)")
    ap.add_argument("--cold", action="store_true", help="--startup: empty the cache folder first")
    args = ap.parse_args()
    if args.startup:
        print(startup_markdown(run_startup(args.runs, args.cache_dir, args.cold)))
        return
    print(to_markdown(run(args.configs, args.duration,
                          progress=lambda rows: print(to_markdown(rows[-1:]).splitlines()[-1], flush=True))))
    if args.steps:
        print()
        print(steps_markdown(run_steps(args.configs)))


if __name__ == "__main__":
    main()
