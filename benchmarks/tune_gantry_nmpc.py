"""Tuning of the gantry NMPC of the contour comparison (issue 28): λ and κ on a tuning circle.

The grid runs on the nominal gantry (the NMPC's model is its physics: there is no
identification seed to hold out), on a 100 mm, 0.5 Hz circle centred at (200, 300) mm, not the
comparison's (250, 250); the choice (best max contour error) goes into
:class:`mpc.experiments.contour_nmpc.NMPCSettings`, and ``pneumatic-mpc contour --nmpc`` reports
on the comparison's circle. Interpreted (``jit=False``): λ is compiled into the solver.

Usage::

    PYTHONPATH=$PWD OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/tune_gantry_nmpc.py --lam 1 3 10 --kappa 1 3
"""

from __future__ import annotations

import argparse

import numpy as np

from mpc import CircleReference, run_closed_loop
from mpc.experiments.contour import gantry_bench, gantry_constraints
from mpc.experiments.contour_nmpc import NMPCSettings, gantry_nmpc, gantry_nmpc_model

TUNING_CENTER = (200.0, 300.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lam", type=float, nargs="+", default=[1.0, 3.0, 10.0])
    ap.add_argument("--kappa", type=float, nargs="+", default=[1.0, 3.0])
    ap.add_argument("--frequency", type=float, default=0.5)
    args = ap.parse_args()
    ref = CircleReference(center=TUNING_CENTER, diameter=100.0, period=1.0 / args.frequency, cycles=3)
    model = gantry_nmpc_model(gantry_bench())
    print("| λ | κ | contour RMS [mm] | contour max [mm] | fallbacks |\n|---|---|---|---|---|")
    for lam in args.lam:
        for kappa in args.kappa:
            bench = gantry_bench()
            bench.reset(np.array([(TUNING_CENTER[0] + 50.0) / 1000.0, TUNING_CENTER[1] / 1000.0]))
            ctl = gantry_nmpc(bench, model, gantry_constraints(), NMPCSettings(lam=lam, contour_weight=kappa, jit=False))
            m = run_closed_loop(ctl, bench, ref).metrics()
            print(f"| {lam:g} | {kappa:g} | {m.contour_rms:.3f} | {m.contour_max:.3f} | {m.fallbacks} |", flush=True)


if __name__ == "__main__":
    main()
