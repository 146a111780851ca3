"""Time per controller step of the two-axis constrained DMC against the one-axis one (issue 28).

Both on exact linear integrating plants (``tests/mpc/_mpc_multi_plant.py``: each axis like the
bench near neutral, a small cross term), p = 20 and m = 10 per axis, the bench's limits per
axis (0-10 V, 0.5 V per sample, 0-500 mm) and a staircase that drives the slew and the
stroke limits active part of the time; the two-axis controller also on the 100 mm circle
with the contour weight (its Hessian changes with the preview every step). Per controller
the median and p99 of ``controller.step`` (wall clock, µs), over interleaved rounds.
Targets (issue 28): the two-axis median <= 3x the one-axis median, its p99 <= Ts/4.

Run (from the repository root): ``python benchmarks/bench_multivariable.py [--repeats 5]
[--backends osqp daqp]``; prints a Markdown table.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests" / "mpc")]    # this checkout's packages and test plants

from _mpc_multi_plant import two_axis_plant  # noqa: E402
from _mpc_linear_plant import integrating_plant  # noqa: E402

from mpc import BENCH_CONSTRAINTS, CircleReference, ConstrainedDMC, Constraints, run_closed_loop  # noqa: E402

TS = 0.01
LEVELS = (250.0, 480.0, 120.0, 495.0, 30.0, 250.0)


def _staircase(t: float, axis: int) -> float:
    k = int(t // 1.0) % len(LEVELS)
    return LEVELS[(k + 2 * axis) % len(LEVELS)]


def _one_axis(backend: str) -> np.ndarray:
    single = integrating_plant(u_ref=5.0, y0=250.0)
    ctl = ConstrainedDMC(single.model(100), p=20, m=10, lam=80.0, constraints=BENCH_CONSTRAINTS, u0=5.0, solver=backend)
    return run_closed_loop(ctl, single, lambda t: _staircase(t, 0), Ts=TS, duration=6.0).solve_time


def _two_axis(backend: str, circle: bool) -> np.ndarray:
    plant = two_axis_plant(coupling=0.05, y0=(250.0, 250.0))
    c = Constraints(u_min=[0, 0], u_max=[10, 10], du_max=[0.5, 0.5], y_min=[0, 0], y_max=[500, 500])
    ctl = ConstrainedDMC(plant.model(100), p=20, m=10, lam=80.0, constraints=c, u0=[5.0, 5.0], solver=backend,
                         contour_weight=3.0 if circle else 1.0)
    if circle:
        plant.reset()
        plant.y0 = np.array([300.0, 250.0])
        plant.y = plant.y0.copy()
        ref = CircleReference(center=(250, 250), diameter=100, period=2.0)
        return run_closed_loop(ctl, plant, ref, duration=6.0).solve_time
    return run_closed_loop(ctl, plant, lambda t: np.array([_staircase(t, 0), _staircase(t, 1)]), Ts=TS,
                           duration=6.0).solve_time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="interleaved rounds (default 5)")
    ap.add_argument("--backends", nargs="*", default=["osqp", "daqp"])
    args = ap.parse_args()
    cases = {}
    for b in args.backends:
        cases[f"one axis, staircase ({b})"] = lambda b=b: _one_axis(b)
        cases[f"two axes, staircase ({b})"] = lambda b=b: _two_axis(b, False)
        cases[f"two axes, circle, contour weight 3 ({b})"] = lambda b=b: _two_axis(b, True)
    times: dict[str, list[np.ndarray]] = {k: [] for k in cases}
    for _ in range(args.repeats):
        for name, run in cases.items():
            times[name].append(run())
    print("| controller | median [µs] | p99 [µs] | p99 / (Ts/4) | median / one axis |")
    print("|---|---|---|---|---|")
    for b in args.backends:
        base = float(np.median(np.concatenate(times[f"one axis, staircase ({b})"])))
        for name in [k for k in cases if k.endswith(f"({b})")]:
            st = np.concatenate(times[name])
            med, p99 = float(np.median(st)), float(np.percentile(st, 99))
            print(f"| {name} | {med * 1e6:.0f} | {p99 * 1e6:.0f} | {p99 / (TS / 4):.2f} | {med / base:.2f} |")


if __name__ == "__main__":
    main()
