"""Timing of the nonlinear MPC solve per sample, for each solver option, against Ts.

Closed loop with full-state feedback on the simulated bench (``PneumaticCylinder``), the
paper's reference (``paper_reference``, setpoints previewed), horizon 20, BENCH_CONSTRAINTS.
For each configuration: construction (incl. JIT compile) time, the first call (the cold
start, solved to convergence), median and p99 of the solver call over every step
(``NonlinearMPC.last_record.solve_time``, the first included) and their ratio to Ts, median
iterations, failures (fallback moves), IAE and SSE; as a baseline the per-step time of the
paper's DMC (eq 21) measured in the same run.

A configuration is ``solver[:jit|:nojit]`` (no flag: the NMPC's default, JIT whenever gcc is
found); ``default`` is ``NonlinearMPC(params, horizon=20, Ts=0.01, constraints=...)`` as a
new user writes it. ``--steps`` adds steps across the stroke from rest (several starts and
targets, 1 V per sample), with the failures and the first moves of each configuration.

Usage::

    PYTHONPATH=. /work/venv/bin/python benchmarks/bench_nmpc.py                  # 4 s of reference
    PYTHONPATH=. /work/venv/bin/python benchmarks/bench_nmpc.py --duration 15 --configs default rti:nojit
    PYTHONPATH=. /work/venv/bin/python benchmarks/bench_nmpc.py --configs default ipopt --steps
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from mpc import BENCH_CONSTRAINTS, DMC, Constraints, StepResponse, paper_reference, run_closed_loop
from mpc.nmpc import NonlinearMPC, StateFeedbackNMPC, SmoothCylinderModel
from plant import CylinderParams, PneumaticCylinder

TS = 0.01
CONFIGS = ("default", "rti:nojit", "rti-osqp:jit", "ipopt:nojit", "ipopt:jit")
STEP_CASES = ((0.15, 300.0), (0.05, 450.0), (0.45, 50.0), (0.30, 480.0), (0.20, 10.0), (0.25, 260.0))
"""(start x0 in m, target in mm) of ``--steps``: across the stroke from rest, both ways."""


def _make(cfg: str, params: CylinderParams, model: SmoothCylinderModel,
          constraints: Constraints = BENCH_CONSTRAINTS) -> NonlinearMPC:
    if cfg == "default":
        return NonlinearMPC(params, horizon=20, Ts=TS, constraints=constraints, model=model)
    name, _, flag = cfg.partition(":")
    kw: dict[str, Any] = {} if not flag else {"jit": flag == "jit"}
    if name == "ipopt-gn":
        name, kw["hessian"] = "ipopt", "gauss-newton"
    elif name.startswith("rti-"):  # rti-<qpsol>
        name, kw["qpsol"] = "rti", name[4:]
    return NonlinearMPC(params, horizon=20, Ts=TS, constraints=constraints, solver=name,
                        model=model, **kw)


def run(configs: list[str], duration: float, progress: Any = None) -> list[dict]:
    params = CylinderParams()
    model = SmoothCylinderModel(params)
    ref = paper_reference()
    rows = []
    # baseline in the same run: the closed-form DMC step (eq 21) on a rough ramp model
    g = np.cumsum(np.clip(np.arange(1, 101) * 0.4 - 0.2, 0, 2.0))
    dmc = DMC(StepResponse(g, Ts=TS, integrating=True), p=20, m=20, lam=80.0, u_min=0.0, u_max=10.0)
    tr = run_closed_loop(dmc, PneumaticCylinder(params, x0=0.1), ref, Ts=TS, duration=duration)
    base = float(np.median(tr.solve_time))
    m = tr.metrics()
    rows.append({"config": "DMC eq 21 (baseline)", "build_s": 0.0, "first_ms": tr.solve_time[0] * 1e3,
                 "median_ms": base * 1e3, "p99_ms": float(np.percentile(tr.solve_time, 99)) * 1e3,
                 "iters": 0.0, "failures": 0, "steps": len(tr.t), "iae": m.iae, "sse": m.sse})
    for cfg in configs:
        t0 = time.perf_counter()
        ctl = _make(cfg, params, model)
        build = time.perf_counter() - t0
        cyl = PneumaticCylinder(params, x0=0.1)
        st, it = [], []

        class Rec(StateFeedbackNMPC):
            def step(self, y, w):
                u = super().step(y, w)
                st.append(self.nmpc.last_record.solve_time)
                it.append(self.nmpc.last_record.iterations)
                return u

        tr = run_closed_loop(Rec(ctl, cyl), cyl, ref, Ts=TS, duration=duration, preview=True)
        st_a = np.array(st)
        m = tr.metrics()
        rows.append({"config": f"{cfg} ({'jit' if ctl.jit else 'no jit'})", "build_s": build,
                     "first_ms": st_a[0] * 1e3, "median_ms": float(np.median(st_a)) * 1e3,
                     "p99_ms": float(np.percentile(st_a, 99)) * 1e3, "iters": float(np.median(it)),
                     "failures": ctl.counters.failures, "steps": len(st_a), "iae": m.iae, "sse": m.sse})
        if progress is not None:
            progress(rows)
    return rows


def run_steps(configs: list[str], duration: float = 1.5) -> list[dict]:
    """Steps across the stroke from rest (:data:`STEP_CASES`), limits 0-10 V, 1 V per sample,
    0-500 mm: failures, first four moves and final error of each configuration."""
    params = CylinderParams()
    model = SmoothCylinderModel(params)
    c = Constraints(u_min=0.0, u_max=10.0, du_max=1.0, y_min=0.0, y_max=500.0)
    rows = []
    for cfg in configs:
        ctl = _make(cfg, params, model, c)
        for x0, target in STEP_CASES:
            ctl.reset()
            cyl = PneumaticCylinder(params, x0=x0)
            tr = run_closed_loop(StateFeedbackNMPC(ctl, cyl), cyl, target, Ts=TS, duration=duration)
            rows.append({"config": cfg, "x0_mm": x0 * 1e3, "target_mm": target,
                         "first_moves": tuple(np.round(tr.u[:4], 2)), "failures": ctl.counters.failures,
                         "holds": ctl.counters.holds, "steps": len(tr.t),
                         "final_error_mm": float(target - tr.y[-1])})
    return rows


def steps_markdown(rows: list[dict]) -> str:
    lines = ["| config | start mm | target mm | first moves V | failures/steps | holds | final error mm |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['config']} | {r['x0_mm']:.0f} | {r['target_mm']:.0f} | "
                     f"{', '.join(f'{u:.2f}' for u in r['first_moves'])} | {r['failures']}/{r['steps']} | "
                     f"{r['holds']} | {r['final_error_mm']:.2f} |")
    return "\n".join(lines)


def to_markdown(rows: list[dict]) -> str:
    lines = ["| config | build s | first call ms | median ms | p99 ms | median/Ts | p99/Ts | median iters "
             "| failures/steps | IAE mm·s | SSE mm |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['config']} | {r['build_s']:.1f} | {r['first_ms']:.1f} | {r['median_ms']:.2f} | "
            f"{r['p99_ms']:.2f} | {r['median_ms'] / (TS * 1e3):.2f} | {r['p99_ms'] / (TS * 1e3):.2f} | "
            f"{r['iters']:.0f} | {r['failures']}/{r['steps']} | {r['iae']:.1f} | {r['sse']:.2f} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--configs", nargs="*", default=list(CONFIGS),
                    help=f"solver[:jit] entries, any of {CONFIGS}")
    ap.add_argument("--duration", type=float, default=4.0, help="seconds of the paper reference")
    ap.add_argument("--steps", action="store_true", help="also the steps across the stroke from rest")
    args = ap.parse_args()
    print(to_markdown(run(args.configs, args.duration,
                          progress=lambda rows: print(to_markdown(rows[-1:]).splitlines()[-1], flush=True))))
    if args.steps:
        print()
        print(steps_markdown(run_steps(args.configs)))


if __name__ == "__main__":
    main()
