"""Speed of the simulated gantry (two axes on one supply) against real time, with the single
cylinder measured in the same run as the baseline.

Runs 1 s of simulated time (100 samples at Ts = 10 ms) repeatedly through ``step`` (one
Python call per sample, the closed-loop path) and ``simulate`` (one compiled loop, the
sweep path), under the moving profile of ``bench_plant.py`` on every axis (the second axis
a quarter period behind), and reports the median, p90 and best run as multiples of real time
(1 s / compute time; higher is faster) and the gantry's cost relative to the cylinder's.

Run: ``PYTHONPATH=$PWD /work/main/.venv/bin/python benchmarks/bench_gantry.py [--repeats 200]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mpc.report import Column, Table
from plant import CylinderParams, PneumaticCylinder, PneumaticGantry, SupplyParams

TS = 0.01
N = 100  # 1 s of simulated time


def command_profile(n: int = N) -> np.ndarray:
    """6.5 V, 5 V, 3.5 V, 5.3 V (dead band) for a quarter each: moves, stops, holds."""
    q = n // 4
    return np.concatenate([np.full(q, 6.5), np.full(q, 5.0), np.full(q, 3.5), np.full(n - 3 * q, 5.3)])


def _times(run, reset, repeats: int) -> np.ndarray:
    times = np.empty(repeats)
    for r in range(repeats):
        reset()
        t0 = time.perf_counter()
        run()
        times[r] = time.perf_counter() - t0
    return times


def measure(repeats: int = 200) -> dict[str, np.ndarray]:
    """Compute times [s] of 1 s of bench time: ``{"cylinder step", "cylinder simulate",
    "gantry step", "gantry simulate"}``, each ``repeats`` runs after three warm-up runs."""
    u = command_profile()
    U = np.column_stack([u, np.roll(u, N // 4)])
    cyl = PneumaticCylinder(CylinderParams(), x0=0.25)
    gantry = PneumaticGantry([CylinderParams(), CylinderParams(M=1.0)], carried_by=[None, 0],
                             supply=SupplyParams(), Ts=TS)
    ul, Ul = [float(v) for v in u], [row for row in U]
    cases = {
        "cylinder step": (lambda: [cyl.step(v, TS) for v in ul], lambda: cyl.reset(0.25)),
        "cylinder simulate": (lambda: cyl.simulate(u, TS), lambda: cyl.reset(0.25)),
        "gantry step": (lambda: [gantry.step(row) for row in Ul], gantry.reset),
        "gantry simulate": (lambda: gantry.simulate(U), gantry.reset),
    }
    out = {}
    for name, (run, reset) in cases.items():
        _times(run, reset, 3)
        out[name] = _times(run, reset, repeats)
    return out


def speed_table(times: dict[str, np.ndarray]) -> Table:
    """Median, p90 and best real-time factors, and the cost against the cylinder's (median
    and best: the best run is the one least disturbed by other load)."""
    rows = []
    for name, t in times.items():
        base = times["cylinder " + name.split()[1]]
        rows.append((name, N * TS / np.median(t), N * TS / np.percentile(t, 90), N * TS / np.min(t),
                     np.median(t) / np.median(base), np.min(t) / np.min(base)))
    return Table([Column("path"), Column("real-time factor (median)", ".0f"), Column("real-time factor (p90)", ".0f"),
                  Column("real-time factor (best)", ".0f"), Column("cost vs. the cylinder (median)", ".2f"),
                  Column("cost vs. the cylinder (best)", ".2f")], rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=200)
    args = ap.parse_args()
    print(speed_table(measure(args.repeats)).to_markdown())


if __name__ == "__main__":
    main()
