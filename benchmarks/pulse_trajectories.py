"""Record, or compare with a recording, the closed-loop trajectories the pulse stage produces:
the paper reference, identification seeds, default and heavy bench, the paper DMC, the
constrained DMC (BENCH_CONSTRAINTS: the stage's policy under a tight slew limit) and the
constrained DMC at 1 V per sample (its free policy), each with
``StickSlipCompensation(band, scale=0.5, pulse=PulsePositioner())``.

A refactoring of the pulse stage must reproduce them bit for bit: record before, compare after.

    PYTHONPATH=$PWD python benchmarks/pulse_trajectories.py --record /tmp/pulse_before.npz --seeds 10
    PYTHONPATH=$PWD python benchmarks/pulse_trajectories.py --compare /tmp/pulse_before.npz --seeds 10
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from identification import estimate_dead_band, identify_plant
from mpc import (BENCH_CONSTRAINTS, DMC, ConstrainedDMC, Constraints, PulsePositioner, StickSlipCompensation,
                 paper_reference, run_closed_loop)
from plant import HEAVY_BENCH, CylinderParams, PneumaticCylinder

TS = 0.01
BENCHES = (("default", CylinderParams()), ("heavy", HEAVY_BENCH))
FAST_SLEW = Constraints(u_min=0.0, u_max=10.0, du_max=1.0, y_min=0.0, y_max=500.0)


def trajectories(seeds: int, first: int = 0):
    """``(key, u, y)`` for every bench, seed and controller."""
    for bench, prm in BENCHES:
        for seed in range(first, first + seeds):
            sr = identify_plant(PneumaticCylinder(prm), Ts=TS, seed=seed).step_response
            db = estimate_dead_band(PneumaticCylinder(prm), Ts=TS, seed=seed)
            comp = StickSlipCompensation(db, scale=0.5, pulse=PulsePositioner())
            ctls = (("paper", comp.wrap(DMC(sr, 20, 20, 80.0, u0=5.0, u_min=0.0, u_max=10.0))),
                    ("constrained", comp.wrap(ConstrainedDMC(sr, 20, 20, 80.0, BENCH_CONSTRAINTS, u0=5.0))),
                    ("fast", comp.wrap(ConstrainedDMC(sr, 20, 20, 80.0, FAST_SLEW, u0=5.0))))
            for name, ctl in ctls:
                tr = run_closed_loop(ctl, PneumaticCylinder(prm, x0=0.1), paper_reference(), Ts=TS)
                yield f"{bench}/{seed}/{name}", np.asarray(tr.u), np.asarray(tr.y)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=0)
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--record", metavar="NPZ")
    g.add_argument("--compare", metavar="NPZ")
    args = ap.parse_args()
    runs = trajectories(args.seeds, args.first_seed)
    if args.record:
        arrays = {}
        for key, u, y in runs:
            arrays[key + "/u"], arrays[key + "/y"] = u, y
        np.savez_compressed(args.record, **arrays)
        print(f"recorded {len(arrays) // 2} trajectories in {args.record}")
        return 0
    ref = np.load(args.compare)
    worst, n = 0.0, 0
    for key, u, y in runs:
        d = max(float(np.max(np.abs(u - ref[key + "/u"]))), float(np.max(np.abs(y - ref[key + "/y"]))))
        worst, n = max(worst, d), n + 1
        if d:
            print(f"{key}: differs by {d:.3g}")
    print(f"{n} trajectories compared, largest difference {worst:.3g}")
    return 0 if worst <= 1e-12 else 1


if __name__ == "__main__":
    sys.exit(main())
