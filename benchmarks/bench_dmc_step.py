"""Time per step of the unconstrained DMC (``DMC.step``) against re-summing eq 15 each step.

p = m = 20, λ = 80, the linear lagged-integrator model of the solver benchmark (N = 100),
command limits 0-10 V, a staircase setpoint and a noisy measurement. Two controllers in the
same run, interleaved in rounds:

``DMC.step``
    the recursive free response (shift plus one column) and the fused first move.
``eq 15 re-summed``
    the baseline: the same move from :meth:`DMC.free_response` (eqs 15-16 in increment
    form, summed over the N past moves) and ``K[0] @ (w − f)``, clipped, every step.

Prints median, p99 and max in µs and the ratios; the issue's target is a median
``DMC.step`` of at most 10 µs.

Run: ``/work/venv/bin/python benchmarks/bench_dmc_step.py [--steps 20000] [--rounds 3]``.
"""

from __future__ import annotations

import os

# One BLAS thread (unless the environment says otherwise), set before numpy is imported:
# every per-step product here is tiny (at most 81 x 81), where OpenBLAS's threads only add
# synchronisation (measured: a 21 x 21 inverse 12 µs with one thread, 21 µs with two), and
# a real-time controller runs pinned to one core anyway. Applies to every row alike.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from mpc.controllers.dmc import DMC  # noqa: E402
from mpc.experiments.solver_benchmark import LINEAR_MODEL  # noqa: E402


def _baseline_step(ctl: DMC, y: float, w: float, state: dict) -> float:
    """One step by re-summing eq 15 (increment form) from the stored history."""
    f = ctl.free_response(y, state["du"], state["y_prev"])
    du = float(ctl.K[0] @ (w - f))
    u = min(max(state["u"] + du, ctl.u_min), ctl.u_max)
    state["du"] = np.concatenate([[u - state["u"]], state["du"][:-1]])
    state["u"], state["y_prev"] = u, y
    return u


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    model = LINEAR_MODEL.step_response(100, 0.01)
    rng = np.random.default_rng(0)
    n = args.steps
    ys = 100.0 + np.cumsum(rng.normal(0.0, 1.0, n))
    ws = np.where((np.arange(n) // 500) % 2, 400.0, 100.0)
    pc = time.perf_counter
    t_rec: list[np.ndarray] = []
    t_base: list[np.ndarray] = []
    worst = 0.0
    for _ in range(args.rounds):
        ctl = DMC(model, 20, 20, 80.0, u0=5.0, u_min=0.0, u_max=10.0)
        ref = DMC(model, 20, 20, 80.0, u0=5.0, u_min=0.0, u_max=10.0)
        state = {"du": np.zeros(ref.N), "y_prev": None, "u": 5.0}
        a, b = np.empty(n), np.empty(n)
        for k in range(n):
            y, w = float(ys[k]), float(ws[k])
            t0 = pc()
            u1 = ctl.step(y, w)
            t1 = pc()
            u2 = _baseline_step(ref, y, w, state)
            t2 = pc()
            a[k], b[k] = t1 - t0, t2 - t1
            worst = max(worst, abs(u1 - u2))
        t_rec.append(a[100:] * 1e6)
        t_base.append(b[100:] * 1e6)
    rec, base = np.concatenate(t_rec), np.concatenate(t_base)

    def stats(x: np.ndarray) -> tuple[float, float, float]:
        return float(np.median(x)), float(np.percentile(x, 99)), float(np.max(x))

    print("| step | median µs | p99 µs | max µs |")
    print("|---|---|---|---|")
    for name, x in (("DMC.step", rec), ("eq 15 re-summed (baseline)", base)):
        med, p99, mx = stats(x)
        print(f"| {name} | {med:.2f} | {p99:.2f} | {mx:.0f} |")
    mr, pr, _ = stats(rec)
    mb, _, _ = stats(base)
    print(f"\nbaseline median / DMC.step median: {mb / mr:.1f}x; DMC.step p99 / median: {pr / mr:.1f}")
    print(f"target DMC.step median <= 10 µs: {'met' if mr <= 10.0 else 'NOT met'} ({mr:.2f} µs)")
    print(f"largest command difference between the two: {worst:.2e} V")


if __name__ == "__main__":
    main()
