"""Time per controller step of the two-axis constrained DMC against the one-axis one (issue 28).

Both on exact linear integrating plants (``tests/mpc/_mpc_multi_plant.py``: each axis like the
bench near neutral, a small cross term), p = 20 and m = 10 per axis, the bench's limits per
axis (0-10 V, 0.5 V per sample, 0-500 mm) and a staircase that drives the slew and the
stroke limits active part of the time; the two-axis controller also on the 100 mm circle
with the contour weight (its Hessian changes with the preview every step). Per controller
the median and p99 of ``controller.step`` (wall clock, µs), over interleaved rounds.
Targets (issue 28): the two-axis median <= 3x the one-axis median, its p99 <= Ts/4.

A second table splits the steps by the way their plan came (``Solution.path``): the share and
median of the steps eq 21 answered without a solver (``unconstrained``) and of those the
backend solved (``qp``), and the backend's own time on those (``Solution.solve_time``: its
update, warm start and solve) and its iterations (deterministic: the same on a loaded
machine), each against the one-axis figure of the same rounds: the solver-only ratio says how
much of the step's ratio the QP's size itself costs.

Run (from the repository root): ``python benchmarks/bench_multivariable.py [--repeats 5]
[--backends osqp daqp] [--clock cpu]``; prints two Markdown tables. ``--accuracy``: each
backend's first moves on the two-axis QP steps against DAQP's exact ones instead. ``--clock cpu`` times the
steps in this thread's CPU time (``time.thread_time``, run_closed_loop's ``clock``) instead of
the wall clock: on a shared machine it leaves out the time the process waits preempted, not
the slowdown of sharing a core; the backend's own time stays wall clock.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any, Callable  # noqa: E402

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


Run = tuple[np.ndarray, list[str], np.ndarray, np.ndarray]
"""Per step: the time of ``controller.step`` (s), the path of its plan, the backend's time (s)
and iterations (NaN where the backend did not give the plan)."""


def _recorded(ctl: Any) -> tuple[list[str], list[float], list[float]]:
    """Record every step's path, backend time and iterations through the controller's
    counting hook (``_count``, called once per step with the step's
    :class:`~mpc.qp.solution.Solution`)."""
    paths: list[str] = []
    solver: list[float] = []
    iters: list[float] = []
    count = ctl._count

    def record(sol: Any) -> None:
        paths.append(sol.path)
        qp = sol.path == "qp"
        solver.append(sol.solve_time if qp else math.nan)
        iters.append(float(sol.iterations) if qp else math.nan)
        count(sol)

    ctl._count = record
    return paths, solver, iters


CLOCKS = {"wall": time.perf_counter, "cpu": time.thread_time}


def _one_axis(backend: str, clock: Callable[[], float]) -> Run:
    single = integrating_plant(u_ref=5.0, y0=250.0)
    ctl = ConstrainedDMC(single.model(100), p=20, m=10, lam=80.0, constraints=BENCH_CONSTRAINTS, u0=5.0, solver=backend)
    paths, solver, iters = _recorded(ctl)
    st = run_closed_loop(ctl, single, lambda t: _staircase(t, 0), Ts=TS, duration=6.0, clock=clock).solve_time
    return st, paths, np.array(solver), np.array(iters)


def _two_axis(backend: str, circle: bool, clock: Callable[[], float]) -> Run:
    plant = two_axis_plant(coupling=0.05, y0=(250.0, 250.0))
    c = Constraints(u_min=[0, 0], u_max=[10, 10], du_max=[0.5, 0.5], y_min=[0, 0], y_max=[500, 500])
    ctl = ConstrainedDMC(plant.model(100), p=20, m=10, lam=80.0, constraints=c, u0=[5.0, 5.0], solver=backend,
                         contour_weight=3.0 if circle else 1.0)
    paths, solver, iters = _recorded(ctl)
    if circle:
        plant.reset()
        plant.y0 = np.array([300.0, 250.0])
        plant.y = plant.y0.copy()
        ref = CircleReference(center=(250, 250), diameter=100, period=2.0)
        return run_closed_loop(ctl, plant, ref, duration=6.0, clock=clock).solve_time, paths, np.array(solver), \
            np.array(iters)
    st = run_closed_loop(ctl, plant, lambda t: np.array([_staircase(t, 0), _staircase(t, 1)]), Ts=TS,
                         duration=6.0, clock=clock).solve_time
    return st, paths, np.array(solver), np.array(iters)


def _by_path(runs: list[Run]) -> dict[str, float]:
    """Share and median step time of the unconstrained and the QP steps, the backend's median
    and p99 time and iterations on the QP steps."""
    st = np.concatenate([r[0] for r in runs])
    paths = np.concatenate([np.array(r[1]) for r in runs])
    solver = np.concatenate([r[2] for r in runs])
    out = {}
    for path in ("unconstrained", "qp"):
        sel = paths == path
        out[f"{path} share"] = float(sel.mean())
        out[f"{path} median"] = float(np.median(st[sel])) if sel.any() else math.nan
    qp = solver[np.isfinite(solver)]
    out["solver median"] = float(np.median(qp)) if qp.size else math.nan
    out["solver p99"] = float(np.percentile(qp, 99)) if qp.size else math.nan
    it = np.concatenate([r[3] for r in runs])
    it = it[np.isfinite(it)]
    out["iterations median"] = float(np.median(it)) if it.size else math.nan
    out["iterations p99"] = float(np.percentile(it, 99)) if it.size else math.nan
    return out


def accuracy(backend: str) -> None:
    """Print how far ``backend``'s first moves on the two-axis staircase's QP steps are from
    DAQP's exact ones on the same problems (V): the backend's own accuracy, against which a
    change of its iterates (a warm start) is judged."""
    from mpc.qp.backends import make_backend

    exact = make_backend("daqp")
    plant = two_axis_plant(coupling=0.05, y0=(250.0, 250.0))
    c = Constraints(u_min=[0, 0], u_max=[10, 10], du_max=[0.5, 0.5], y_min=[0, 0], y_max=[500, 500])
    ctl = ConstrainedDMC(plant.model(100), p=20, m=10, lam=80.0, constraints=c, u0=[5.0, 5.0], solver=backend)
    errors: list[float] = []
    count = ctl._count

    def record(sol: Any) -> None:
        if sol.path == "qp":
            ref = exact.solve(sol.problem, None)
            errors.append(float(np.max(np.abs(ref.du[ctl._first] - sol.du[ctl._first]))))
        count(sol)

    ctl._count = record
    run_closed_loop(ctl, plant, lambda t: np.array([_staircase(t, 0), _staircase(t, 1)]), Ts=TS, duration=6.0)
    e = np.array(errors)
    print(f"{backend} against DAQP, first moves of the {e.size} QP steps of the two-axis staircase: median "
          f"{np.median(e):.2g} V, p99 {np.percentile(e, 99):.2g} V, max {e.max():.2g} V, {int(np.sum(e > 1e-3))} "
          "steps over 1 mV")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="interleaved rounds (default 5)")
    ap.add_argument("--backends", nargs="*", default=["osqp", "daqp"])
    ap.add_argument("--clock", choices=sorted(CLOCKS), default="wall",
                    help="time source of the step times: wall clock (default) or this thread's CPU time")
    ap.add_argument("--accuracy", action="store_true",
                    help="instead of the timing, each backend's first moves on the QP steps against DAQP's")
    args = ap.parse_args()
    if args.accuracy:
        for b in args.backends:
            accuracy(b)
        return
    clock = CLOCKS[args.clock]
    cases = {}
    for b in args.backends:
        cases[f"one axis, staircase ({b})"] = lambda b=b: _one_axis(b, clock)
        cases[f"two axes, staircase ({b})"] = lambda b=b: _two_axis(b, False, clock)
        cases[f"two axes, circle, contour weight 3 ({b})"] = lambda b=b: _two_axis(b, True, clock)
    runs: dict[str, list[Run]] = {k: [] for k in cases}
    for _ in range(args.repeats):
        for name, run in cases.items():
            runs[name].append(run())
    print("| controller | median [µs] | p99 [µs] | p99 / (Ts/4) | median / one axis |")
    print("|---|---|---|---|---|")
    for b in args.backends:
        base = float(np.median(np.concatenate([r[0] for r in runs[f"one axis, staircase ({b})"]])))
        for name in [k for k in cases if k.endswith(f"({b})")]:
            st = np.concatenate([r[0] for r in runs[name]])
            med, p99 = float(np.median(st)), float(np.percentile(st, 99))
            print(f"| {name} | {med * 1e6:.0f} | {p99 * 1e6:.0f} | {p99 / (TS / 4):.2f} | {med / base:.2f} |")
    print()
    print("| controller | unconstrained steps | their median [µs] (/ one axis) | QP steps | their median [µs] "
          "(/ one axis) | solver median [µs] (/ one axis) | solver p99 [µs] (/ one axis) | solver iterations "
          "median, p99 (/ one axis) |")
    print("|---|---|---|---|---|---|---|---|")
    for b in args.backends:
        one = _by_path(runs[f"one axis, staircase ({b})"])
        for name in [k for k in cases if k.endswith(f"({b})")]:
            d = _by_path(runs[name])

            def us(key: str, d: dict[str, float] = d, scale: float = 1e6) -> str:
                return f"{d[key] * scale:.0f} ({d[key] / one[key]:.2f})" if math.isfinite(d[key]) else "-"

            print(f"| {name} | {d['unconstrained share']:.1%} | {us('unconstrained median')} | {d['qp share']:.1%} | "
                  f"{us('qp median')} | {us('solver median')} | {us('solver p99')} | "
                  f"{us('iterations median', scale=1.0)}, {us('iterations p99', scale=1.0)} |")


if __name__ == "__main__":
    main()
