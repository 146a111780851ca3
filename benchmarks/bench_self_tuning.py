"""Step cost of the self-tuning DMC as a ratio to the fixed DMC in the same run.

The adaptation scenario of :mod:`mpc.experiments.adaptation` (default bench, then 12 kg and
4 bar gauge) is run for each controller in interleaved rounds with the controller's step
timed by :func:`mpc.run_closed_loop` (``solve_time``): fixed DMC and self-tuning DMC
(unconstrained, eq 21), fixed and self-tuning constrained DMC (OSQP, bench limits). The
models are identified once. Prints median, p99 and max per step in µs and the ratios of
median and p99 to the matching fixed controller. Timings depend on the machine's load:
read the ratios.

Run: ``PYTHONPATH=$PWD /work/venv/bin/python benchmarks/bench_self_tuning.py [--rounds 3]``.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402

import numpy as np  # noqa: E402

from identification import identify_plant  # noqa: E402
from mpc import BENCH_CONSTRAINTS, DMC, ConstrainedDMC, SelfTuningDMC  # noqa: E402
from mpc.experiments.adaptation import DMC_TUNING, _repeated, _run, changed_params  # noqa: E402
from mpc.loop.reference import paper_reference  # noqa: E402
from plant import CylinderParams, PneumaticCylinder  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    before, after = CylinderParams(), changed_params()
    sr = identify_plant(PneumaticCylinder(before), Ts=0.01, seed=0).step_response
    ref1 = paper_reference()
    ref, n_per = _repeated(ref1, 3), int(round(ref1.duration / 0.01))
    kw_c = {k: v for k, v in DMC_TUNING.items() if k not in ("u_min", "u_max")}
    makers = {
        "fixed DMC": lambda cyl: DMC(sr, **DMC_TUNING),
        "self-tuning DMC": lambda cyl: SelfTuningDMC(sr, **DMC_TUNING),
        "fixed constrained DMC (OSQP)": lambda cyl: ConstrainedDMC(sr, constraints=BENCH_CONSTRAINTS, **kw_c),
        "self-tuning constrained DMC (OSQP)": lambda cyl: SelfTuningDMC(sr, constraints=BENCH_CONSTRAINTS, **kw_c),
    }
    times: dict[str, list[np.ndarray]] = {k: [] for k in makers}
    swaps: dict[str, int] = {}
    for _ in range(args.rounds):
        for name, make in makers.items():
            ctl, tr = _run(make, before, after, ref, n_per, 0.01, 0.1)
            times[name].append(np.asarray(tr.solve_time))
            swaps[name] = int(getattr(ctl, "swaps", 0))
    stats = {k: np.concatenate(v) * 1e6 for k, v in times.items()}
    base = {"self-tuning DMC": "fixed DMC", "self-tuning constrained DMC (OSQP)": "fixed constrained DMC (OSQP)"}
    print(f"{'controller':38s} {'median µs':>10s} {'p99 µs':>9s} {'max µs':>9s} {'ratio med':>10s} {'ratio p99':>10s} swaps")
    for name, t in stats.items():
        b = stats.get(base.get(name, name))
        r_med = np.median(t) / np.median(b)
        r_p99 = np.percentile(t, 99) / np.percentile(b, 99)
        print(f"{name:38s} {np.median(t):10.1f} {np.percentile(t, 99):9.1f} {t.max():9.1f} {r_med:10.2f} "
              f"{r_p99:10.2f} {swaps[name]}")


if __name__ == "__main__":
    main()
