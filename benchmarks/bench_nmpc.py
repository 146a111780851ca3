"""Timing of the nonlinear MPC solve per sample, for each solver option, against Ts.

Closed loop with full-state feedback on the simulated bench (``PneumaticCylinder``), the
paper's reference (``paper_reference``), horizon 20, BENCH_CONSTRAINTS. For each
configuration: construction (incl. JIT compile) time, median and p99 of the solver call
(``NonlinearMPC.last_record.solve_time``) and their ratio to Ts, median iterations,
failures (fallback moves) and the IAE, as a baseline the per-step time of the paper's DMC
(eq 21) measured in the same run.

Usage::

    /work/venv/bin/python benchmarks/bench_nmpc.py                  # all, 4 s of reference
    /work/venv/bin/python benchmarks/bench_nmpc.py --duration 15 --configs rti:jit ipopt:jit
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from mpc import BENCH_CONSTRAINTS, DMC, StepResponse, paper_reference, run_closed_loop
from mpc.nmpc import NonlinearMPC, StateFeedbackNMPC, SmoothCylinderModel
from plant import CylinderParams, PneumaticCylinder

TS = 0.01
CONFIGS = ("rti", "rti:jit", "rti-proxqp:jit", "ipopt:jit", "ipopt-gn:jit")


def _make(cfg: str, params: CylinderParams, model: SmoothCylinderModel) -> NonlinearMPC:
    name, _, flag = cfg.partition(":")
    jit = flag == "jit"
    kw = {}
    if name == "ipopt-gn":
        name, kw = "ipopt", {"hessian": "gauss-newton"}
    elif name.startswith("rti-"):  # rti-<qpsol>
        name, kw = "rti", {"qpsol": name[4:]}
    return NonlinearMPC(params, horizon=20, Ts=TS, constraints=BENCH_CONSTRAINTS, solver=name,
                        jit=jit, model=model, **kw)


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
    rows.append({"config": "DMC eq 21 (baseline)", "build_s": 0.0, "median_ms": base * 1e3,
                 "p99_ms": float(np.percentile(tr.solve_time, 99)) * 1e3, "iters": 0.0,
                 "failures": 0, "steps": len(tr.t), "iae": tr.metrics().iae})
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
        rows.append({"config": cfg, "build_s": build, "median_ms": float(np.median(st_a)) * 1e3,
                     "p99_ms": float(np.percentile(st_a, 99)) * 1e3, "iters": float(np.median(it)),
                     "failures": ctl.counters.failures, "steps": len(st_a), "iae": tr.metrics().iae})
        if progress is not None:
            progress(rows)
    return rows


def to_markdown(rows: list[dict]) -> str:
    lines = ["| config | build s | median ms | p99 ms | median/Ts | p99/Ts | median iters | failures/steps | IAE mm·s |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['config']} | {r['build_s']:.1f} | {r['median_ms']:.2f} | {r['p99_ms']:.2f} | "
            f"{r['median_ms'] / (TS * 1e3):.2f} | {r['p99_ms'] / (TS * 1e3):.2f} | {r['iters']:.0f} | "
            f"{r['failures']}/{r['steps']} | {r['iae']:.1f} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--configs", nargs="*", default=list(CONFIGS),
                    help=f"solver[:jit] entries, any of {CONFIGS}")
    ap.add_argument("--duration", type=float, default=4.0, help="seconds of the paper reference")
    args = ap.parse_args()
    print(to_markdown(run(args.configs, args.duration,
                          progress=lambda rows: print(to_markdown(rows[-1:]).splitlines()[-1], flush=True))))


if __name__ == "__main__":
    main()
