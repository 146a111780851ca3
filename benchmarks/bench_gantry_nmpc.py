"""Time per sample of the gantry NMPC (issue 28) on the 100 mm, 0.5 Hz circle, against Ts.

The comparison's controller (:func:`mpc.experiments.contour_nmpc.gantry_nmpc`, its default
settings: real-time iterations, compiled through the on-disk cache, state feedback) on the
issue's gantry, three revolutions under :func:`mpc.run_closed_loop`. The step time is the loop's
(``solve_time``: the state read, the contour weight and the solve, wall clock); the first step
of each run (the cold start, solved to convergence) is left out. The construction that fills
the cache (about a minute, once) is timed apart. The thread's CPU time of each controller step
(the same steps) is given beside, for runs on a loaded machine, where preemption inflates the
wall clock's tail.

Usage::

    PYTHONPATH=$PWD OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_gantry_nmpc.py --runs 3
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any, Callable

import numpy as np

from mpc import CircleReference, run_closed_loop
from mpc.experiments.contour import GANTRY_CENTER, gantry_bench, gantry_constraints
from mpc.experiments.contour_nmpc import NMPCSettings, gantry_nmpc, gantry_nmpc_model


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="closed-loop runs (default 3)")
    ap.add_argument("--frequency", type=float, default=0.5, help="circle frequency, Hz (default 0.5)")
    args = ap.parse_args()
    s = NMPCSettings()
    bench = gantry_bench()
    model = gantry_nmpc_model(bench)
    t0 = time.perf_counter()
    gantry_nmpc(bench, model, gantry_constraints(), s)
    print(f"first construction (compiles on a cache miss): {time.perf_counter() - t0:.1f} s")
    ref = CircleReference(center=GANTRY_CENTER, diameter=100.0, period=1.0 / args.frequency, cycles=3)
    wall, cpu = [], []
    for _ in range(args.runs):
        bench = gantry_bench()
        bench.reset(np.array([0.30, 0.25]))
        t0 = time.perf_counter()
        ctl = gantry_nmpc(bench, model, gantry_constraints(), s)
        build = time.perf_counter() - t0
        step_cpu: list[float] = []
        ctl.step = _cpu_timed(ctl.step, step_cpu)
        tr = run_closed_loop(ctl, bench, ref)
        cpu.append(np.asarray(step_cpu[1:]))
        wall.append(tr.solve_time[1:])
        m = tr.metrics()
        print(f"run: construction {build:.2f} s, cold start {1e3 * tr.solve_time[0]:.0f} ms, "
              f"contour max {m.contour_max:.3f} mm, fallbacks {m.fallbacks}")
    st, ct, Ts = np.concatenate(wall), np.concatenate(cpu), tr.Ts
    print(f"step time over {st.size} steps: median {1e3 * np.median(st):.2f} ms "
          f"({np.median(st) / Ts:.2f} Ts), p99 {1e3 * np.percentile(st, 99):.2f} ms "
          f"({np.percentile(st, 99) / Ts:.2f} Ts); CPU time per step: median {1e3 * np.median(ct):.2f} ms "
          f"({np.median(ct) / Ts:.2f} Ts), p99 {1e3 * np.percentile(ct, 99):.2f} ms "
          f"({np.percentile(ct, 99) / Ts:.2f} Ts); load average {os.getloadavg()[0]:.1f}")


def _cpu_timed(step: Callable[..., Any], times: list[float]) -> Callable[..., Any]:
    """``step`` recording the thread's CPU time of each call in ``times``."""
    def timed(*args: Any) -> Any:
        c0 = time.thread_time()
        out = step(*args)
        times.append(time.thread_time() - c0)
        return out
    return timed


if __name__ == "__main__":
    main()
