"""The one-axis NMPC (CasADi, RTI, state feedback) with reference preview on the 60 mm sine of
issue 28: max tracking error after the first period and the time per step.

No identification is involved (the model is the cylinder's own smooth physics), so the held-out
part is the path: λ is chosen on a sine centred at 200 mm (``--center 200``) and reported on the
comparison's sine around 250 mm (``docs/contour.md``). The time per step is a figure of the
machine's load at the time; the controller runs interpreted (``jit=False``) unless ``--jit``.

    PYTHONPATH=$PWD OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/one_axis_nmpc_sine.py --center 200 --lam 0.1 0.3 1 3 10
    PYTHONPATH=$PWD OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/one_axis_nmpc_sine.py --center 250 --lam 0.1
"""

from __future__ import annotations

import argparse

import numpy as np

from mpc import BENCH_CONSTRAINTS, SineReference, run_closed_loop
from mpc.nmpc import NonlinearMPC, StateFeedback
from mpc.nmpc.model import SmoothCylinderModel
from plant import CylinderParams, PneumaticCylinder


def run(center: float, lam: float, frequency: float, jit: bool) -> str:
    """One run; its figures as a line."""
    params = CylinderParams()
    plant = PneumaticCylinder(params, x0=center / 1000)
    ctl = NonlinearMPC(params, horizon=20, Ts=0.01, constraints=BENCH_CONSTRAINTS, solver="rti", jit=jit,
                       model=SmoothCylinderModel(params), estimator=StateFeedback(plant), u0=5.0, lam=lam)
    tr = run_closed_loop(ctl, plant, SineReference(center=center, amplitude=60, period=1 / frequency, cycles=3))
    m, st = tr.metrics(), tr.solve_time[1:]          # the first step is the cold start
    return (f"center {center:g} mm, {frequency:g} Hz, lam {lam:g}: max {m.tracking_max[0]:.3f} mm, violations "
            f"{m.u_violations + m.du_violations + m.y_violations}, failures {ctl.counters.failures}, step median "
            f"{1e3 * np.median(st):.2f} ms, p99 {1e3 * np.percentile(st, 99):.2f} ms (Ts 10 ms)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--center", type=float, default=250.0)
    ap.add_argument("--lam", type=float, nargs="+", default=[0.1])
    ap.add_argument("--frequency", type=float, nargs="+", default=[0.5, 1.0])
    ap.add_argument("--jit", action="store_true", help="compile the solver (minutes, once)")
    args = ap.parse_args()
    for lam in args.lam:
        for f in args.frequency:
            print(run(args.center, lam, f, args.jit), flush=True)


if __name__ == "__main__":
    main()
