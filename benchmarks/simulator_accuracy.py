"""Accuracy of the simulator over a grid of parameters, and the default bench's speed.

For every combination of mass, viscous and Coulomb friction (F_s = F_c/0.75), supply and
valve gain below (3^5 = 243 benches), plus the valve coefficient k_valve over four decades:
refused by ``CylinderParams`` (the stiffness would need a step below ``H_MIN``), or run on
7 V / 3 V / 5 V from mid-stroke against the same integrator at a 16 times shorter step
(:func:`plant.convergence.convergence_error`). Prints the worst errors per level as a
Markdown table, then the time of 1000 ``step`` calls of the default bench (best of 7).

Run: ``python benchmarks/simulator_accuracy.py`` (the figures of ``docs/simulator-accuracy.md``).
"""

from __future__ import annotations

import itertools
import time
from collections import defaultdict

import numpy as np

from plant import CylinderParams, PlantValueError, PneumaticCylinder
from plant.convergence import convergence_error

TS = 0.01
PROFILE = np.concatenate([np.full(30, 7.0), np.full(30, 3.0), np.full(20, 5.0)])
GRID = dict(M=(0.02, 2.0, 200.0), B=(0.0, 200.0, 2e4), F_c=(0.0, 60.0, 600.0),
            P_supply=(2e5, 8.013e5, 3e6), valve_gain=(7e3, 7e4, 7e5))
K_VALVE = (1e-12, 1e-11, 1e-10, 1e-9)


def grid_rows() -> list[tuple[str, int, int, float, float, float]]:
    """``(level, accepted, refused, worst position error, worst pressure error, smallest step)``."""
    stats: dict[str, list] = defaultdict(lambda: [0, 0, 0.0, 0.0, np.inf])
    cases = [dict(zip(GRID, c)) for c in itertools.product(*GRID.values())]
    cases += [dict(k_valve=k, S_max=k * 5e4, M=m) for k in K_VALVE for m in (0.02, 2.0)]
    for kw in cases:
        if "F_c" in kw:
            kw["F_s"] = kw["F_c"] / 0.75
        keys = ["all"] + [f"{k} = {v:g}" for k, v in kw.items() if k not in ("F_s", "S_max")]
        try:
            p = CylinderParams(**kw)
        except PlantValueError:
            for k in keys:
                stats[k][1] += 1
            continue
        e = convergence_error(p, PROFILE, TS)
        for k in keys:
            s = stats[k]
            s[0] += 1
            s[2], s[3], s[4] = max(s[2], e.position), max(s[3], e.pressure), min(s[4], e.step)
    return [(k, *v) for k, v in stats.items()]


def step_time(repeats: int = 7) -> float:
    """Best time of 1000 ``step`` calls of the default bench [s]."""
    bench = PneumaticCylinder(CylinderParams(), x0=0.25)
    bench.step(6.0, TS)
    best = np.inf
    for _ in range(repeats):
        bench.reset()
        t0 = time.perf_counter()
        for i in range(1000):
            bench.step(6.0 if (i // 50) % 2 else 4.0, TS)
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    print("| benches | accepted | refused | worst position error (% of travel) | "
          "worst pressure error (% of range) | shortest step s |")
    print("|---|---|---|---|---|---|")
    for name, acc, ref, ep, eP, h in grid_rows():
        print(f"| {name} | {acc} | {ref} | {100 * ep:.3f} | {100 * eP:.3f} | {h:.2g} |")
    print(f"\ndefault bench, 1000 steps of 10 ms: {step_time() * 1e3:.2f} ms (best of 7)")


if __name__ == "__main__":
    main()
