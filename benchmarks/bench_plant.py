"""Speed of the simulated bench against real time.

Runs 1 s of simulated time (100 samples at Ts = 10 ms) repeatedly, through
``PneumaticCylinder.step`` (the plant protocol, one Python call per sample) and through
``PneumaticCylinder.simulate`` (one compiled loop), under a moving command profile
(breakaway, 6.5 V / 3.5 V motion, a dead-band hold and end-stop contact), and reports the
median, p90 and worst compute time as multiples of real time (1 s / compute time;
higher is faster). Baselines: real time, and the very same stepping code of
``plant.physics`` run by the Python interpreter (float primitives, a few runs), measured
in the same process.

Run: ``/work/venv/bin/python benchmarks/bench_plant.py [--repeats 200]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from plant import CylinderParams, PneumaticCylinder
from plant.integrator import n_substeps

TS = 0.01
N = 100  # 1 s of simulated time


def command_profile(n: int = N) -> np.ndarray:
    """6.5 V, 5 V, 3.5 V, 5.3 V (dead band) for a quarter each: moves, stops, holds."""
    q = n // 4
    return np.concatenate([np.full(q, 6.5), np.full(q, 5.0), np.full(q, 3.5),
                           np.full(n - 3 * q, 5.3)])


def bench_step(cyl: PneumaticCylinder, u: np.ndarray, repeats: int) -> np.ndarray:
    times = np.empty(repeats)
    ul = [float(v) for v in u]
    for r in range(repeats):
        cyl.reset(0.25)
        t0 = time.perf_counter()
        for uk in ul:
            cyl.step(uk, TS)
        times[r] = time.perf_counter() - t0
    return times


def bench_simulate(cyl: PneumaticCylinder, u: np.ndarray, repeats: int) -> np.ndarray:
    times = np.empty(repeats)
    for r in range(repeats):
        cyl.reset(0.25)
        t0 = time.perf_counter()
        cyl.simulate(u, TS)
        times[r] = time.perf_counter() - t0
    return times


def bench_interpreted(u: np.ndarray, repeats: int) -> np.ndarray:
    """The uncompiled kernel: ``plant.physics.simulate_run`` with float primitives."""
    from plant import physics as ph
    from plant.integrator import initial_state

    p = CylinderParams().as_array()
    n = n_substeps(TS)
    P0 = ph.reference_pressure(5.0, p)
    times = np.empty(repeats)
    for r in range(repeats):
        s = initial_state(0.25, P0)
        states = np.empty((u.size, 4))
        t0 = time.perf_counter()
        ph.simulate_run(s, u, TS / n, n, p, states)
        times[r] = time.perf_counter() - t0
    return times


def report(name: str, times: np.ndarray, sim_seconds: float) -> str:
    med, p90, worst = np.median(times), np.percentile(times, 90), times.max()
    return (f"{name:<11s} 1 s simulated: median {med * 1e3:7.3f} ms "
            f"({sim_seconds / med:6.0f}x real time), "
            f"p90 {p90 * 1e3:7.3f} ms ({sim_seconds / p90:6.0f}x), "
            f"max {worst * 1e3:7.3f} ms ({sim_seconds / worst:6.0f}x)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--interpreted-repeats", type=int, default=3)
    args = ap.parse_args()
    t0 = time.perf_counter()
    cyl = PneumaticCylinder(CylinderParams(), x0=0.25)
    cyl.step(5.0, TS)
    cyl.simulate(np.full(2, 5.0), TS)
    print(f"construction + first call (numba compile or cache load): "
          f"{time.perf_counter() - t0:.2f} s")
    u = command_profile()
    # warm-up
    bench_step(cyl, u, 3)
    bench_simulate(cyl, u, 3)
    ts = bench_step(cyl, u, args.repeats)
    tm = bench_simulate(cyl, u, args.repeats)
    print(f"Ts = {TS} s, {N} samples per run, {args.repeats} runs, internal RK4 steps per "
          f"sample: {n_substeps(TS)}")
    ti = bench_interpreted(u, args.interpreted_repeats)
    print(report("step()", ts, N * TS))
    print(report("simulate()", tm, N * TS))
    print(report("interpreted", ti, N * TS))
    print(f"speed-up over the interpreted kernel (medians): step() "
          f"{np.median(ti) / np.median(ts):.0f}x, simulate() {np.median(ti) / np.median(tm):.0f}x")


if __name__ == "__main__":
    main()
