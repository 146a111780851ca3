"""Precision positioning figures of docs/precision.md: SSE, hunting, reversals and
overshoot of the paper's DMC and the constrained DMC, plain and with the stick-slip
compensation, over identification seeds, on the default bench and on a heavier, stickier
bench with a lower supply. The dead band is always estimated (estimate_dead_band, same seed).

    PYTHONPATH=$PWD python benchmarks/precision.py [--seeds 10]
"""

from __future__ import annotations

import argparse

import numpy as np

from identification import estimate_dead_band, identify_plant
from mpc import BENCH_CONSTRAINTS, DMC, ConstrainedDMC, StickSlipCompensation, paper_reference, run_closed_loop
from mpc.report import Column, Table, number
from plant import CylinderParams, PneumaticCylinder

HEAVY = CylinderParams(M=4.0, F_s=120.0, F_c=90.0, P_supply=0.5e6 + 1.01325e5)


def controllers(sr, comp):
    yield "paper DMC", DMC(sr, 20, 20, 80.0, u0=5.0, u_min=0.0, u_max=10.0)
    yield "paper DMC + comp.", DMC(sr, 20, 20, 80.0, u0=5.0, u_min=0.0, u_max=10.0, compensation=comp)
    yield "constrained DMC", ConstrainedDMC(sr, 20, 20, 80.0, BENCH_CONSTRAINTS, u0=5.0)
    yield "constrained DMC + comp.", ConstrainedDMC(sr, 20, 20, 80.0, BENCH_CONSTRAINTS, u0=5.0, compensation=comp)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    args = ap.parse_args()
    rows = []
    for bench_name, prm in (("default", CylinderParams()), ("heavy", HEAVY)):
        runs: dict[str, list] = {}
        for seed in range(args.seeds):
            sr = identify_plant(PneumaticCylinder(prm), Ts=0.01, seed=seed).step_response
            db = estimate_dead_band(PneumaticCylinder(prm), Ts=0.01, seed=seed)
            comp = StickSlipCompensation(db)
            for name, ctl in controllers(sr, comp):
                m = run_closed_loop(ctl, PneumaticCylinder(prm, x0=0.1), paper_reference(), Ts=0.01).metrics()
                runs.setdefault(name, []).append((m.sse, m.hunting, m.reversals, m.overshoot, m.du_violations,
                                                  db.lower, db.upper))
        for name, v in runs.items():
            a = np.array(v)
            rows.append((bench_name, name, np.median(a[:, 0]), a[:, 0].max(), np.median(a[:, 1]), a[:, 1].max(),
                         int(a[:, 2].max()), np.median(a[:, 3]), a[:, 3].max(), int(a[:, 4].max()),
                         f"{a[:, 5].min():.3f}-{a[:, 5].max():.3f} / {a[:, 6].min():.3f}-{a[:, 6].max():.3f}"))
    f3 = number(".3f")
    cols = [Column("bench"), Column("controller"), Column("SSE median mm", f3), Column("SSE worst mm", f3),
            Column("hunting median mm", f3), Column("hunting worst mm", f3), Column("reversals worst"),
            Column("overshoot median mm", number(".1f")), Column("overshoot worst mm", number(".1f")),
            Column("Δu viol. worst"), Column("estimated band lower / upper V")]
    print(f"{args.seeds} identification seeds (0-{args.seeds - 1}), paper reference, worst plateau per run")
    print(Table(cols, rows).to_markdown())


if __name__ == "__main__":
    main()
