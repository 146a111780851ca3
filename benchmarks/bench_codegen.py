"""Time per step of the generated C controllers against the Python ones, in the same run.

The solver-benchmark scenarios (p = m = 20, λ = 80, ``BENCHMARK_CONSTRAINTS``, the
staircase reference; ``linear``: the lagged integrator as model and plant, ``bench``: the
simulated bench with its identified model). For DMC and ConstrainedDMC (OSQP):

``python``
    the Python controller's ``step`` in the recorded closed loop.
``compiled, binding``
    :class:`mpc.codegen.CompiledController.step` replaying the recorded measurements
    (the public call: float arguments go to ``pmpc_step_value`` in one ctypes call).
``compiled, C loop``
    the folder's ``replay`` driver: the same measurements read from a file and stepped in a
    C loop, each step timed with ``CLOCK_MONOTONIC`` (and its thread CPU time); the C loop
    is replayed :data:`C_RUNS` times per recording, and the per-step minimum over those
    replays (a step does the same work in each) is its cost without the machine's
    interruptions.

Prints median, p99 and max in µs, the ratio Python median / compiled median, the largest
command difference, the compiled QP's work (most OSQP iterations in one step: the
deterministic measure behind the maximum), and the targets (compiled constrained step >= 20x
faster than Python's at the median, its max below 5 % of Ts, commands within 1e-3 V of the
Python controller with the same solver). Times are wall clock on a possibly loaded machine:
read the ratios. The constrained C step runs OSQP's own generated code (``OSQP.codegen``).

``--survey N`` instead compares the compiled constrained step (each C backend in turn) with
the Python one (DAQP, exact) on N random settings of the linear scenario (horizons, weight, limits, reference,
a start up to 30 mm outside the stroke window; seeded), side by side: the Python state
follows the compiled commands, so each step compares both answers to the same QP. It
prints the steps by (Python path, C path) and the largest command difference on the steps
where C did not brake.

Run: ``PYTHONPATH=. /work/venv/bin/python benchmarks/bench_codegen.py [--scenario linear] [--repeats 3]``
or ``... bench_codegen.py --survey 24 [--seed 0]``.
"""

from __future__ import annotations

import argparse
import subprocess
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

from mpc import ConstrainedDMC, Constraints, DMC
from mpc.codegen import CompiledController, build, generate
from mpc.codegen.equivalence import compare, record_loop
from mpc.experiments.solver_benchmark import (BENCHMARK_CONSTRAINTS, BENCHMARK_REFERENCE, LINEAR_MODEL,
                                              _LinearPlant)
from mpc.loop.reference import StepReference
from mpc.report import Column, Table

TS = 0.01
C_RUNS = 10
"""Replays of each recording by the C driver; the per-step minimum over them is the step's
own cost with the machine's interruptions filtered out (the same step does the same work
in every replay)."""
REF = StepReference(tuple(l for l, _ in BENCHMARK_REFERENCE), tuple(d for _, d in BENCHMARK_REFERENCE))
Y0 = BENCHMARK_REFERENCE[0][0]


class _Timed:
    def __init__(self, ctl):
        self.ctl, self.u0, self.p, self.t = ctl, ctl.u0, ctl.p, []

    @property
    def u_prev(self):
        return self.ctl.u_prev

    @property
    def last_solution(self):
        return getattr(self.ctl, "last_solution", None)

    def step(self, y, w):
        t0 = time.perf_counter()
        u = self.ctl.step(y, w)
        self.t.append(time.perf_counter() - t0)
        return u


def _scenario(name):
    if name == "linear":
        return LINEAR_MODEL.step_response(100, TS), lambda: _LinearPlant(LINEAR_MODEL, Y0)
    from identification import identify_plant
    from plant import CylinderParams, PneumaticCylinder
    model = identify_plant(PneumaticCylinder(CylinderParams()), Ts=TS, seed=0).step_response
    return model, lambda: PneumaticCylinder(CylinderParams(), x0=Y0 / 1000.0)


def _stats(t_s):
    a = np.asarray(t_s) * 1e6
    return float(np.median(a)), float(np.percentile(a, 99)), float(a.max())


def _one(label, make, plant, folder, repeats, qp_solver="osqp"):
    """Rows (python, binding, C loop) of one controller; the largest command difference."""
    build(generate(make(), folder, qp_solver=qp_solver) if isinstance(make(), ConstrainedDMC)
          else generate(make(), folder))
    cc = CompiledController(folder)
    py_t, bind_t, c_t, c_cpu, diffs, py_only, qp, work = [], [], [], [], [], 0, [], 0
    cpu_runs = []
    for _ in range(repeats):
        timed = _Timed(make())
        rec = record_loop(timed, plant(), REF, TS)
        py_t += timed.t
        qp += [p == "qp" for p in rec.path]
        cc.reset(5.0)
        u = np.empty(rec.y.size)
        for k, (y, w) in enumerate(zip(rec.y.tolist(), rec.w)):
            w = float(w)
            t0 = time.perf_counter()
            u[k] = cc.step(y, w)
            bind_t.append(time.perf_counter() - t0)
            work = max(work, cc.last_iterations)
        cmp = compare(rec, u)
        diffs.append(cmp.max_diff)
        py_only = cmp.python_only
        inp, out = Path(folder) / "in.txt", Path(folder) / "out.txt"
        inp.write_text("".join(f"{y!r} {float(w)!r}\n" for y, w in zip(rec.y.tolist(), rec.w)))
        for run in range(C_RUNS):
            subprocess.run([str(Path(folder) / "replay"), str(inp), str(out), "5.0"], check=True)
            got = np.loadtxt(out)
            cpu_runs.append(got[:, 2] * 1e-9)
            if run == 0:
                c_t += list(got[:, 1] * 1e-9)
                c_cpu += list(got[:, 2] * 1e-9)
    qp_mask = np.array(qp, dtype=bool)
    rows = [(label, "python", *_stats(py_t)), (label, "compiled, binding", *_stats(bind_t)),
            (label, "compiled, C loop", *_stats(c_t)), (label, "compiled, C loop, CPU time", *_stats(c_cpu)),
            (label, f"compiled, C loop, CPU time, per-step min of {C_RUNS * repeats} runs", *_stats(np.min(cpu_runs, axis=0)))]
    if qp_mask.any():
        rows += [(label, "python, QP steps only", *_stats(np.array(py_t)[qp_mask])),
                 (label, "compiled, binding, QP steps only", *_stats(np.array(bind_t)[qp_mask]))]
    return rows, max(diffs), py_only, work


def _random_case(rng, model):
    p = int(rng.integers(5, 50))
    m, lam = int(rng.integers(1, min(p, 30) + 1)), float(10 ** rng.uniform(-1, 2.5))
    y_min = float(rng.uniform(0, 200))
    c = Constraints(u_min=float(rng.uniform(0, 3)), u_max=float(rng.uniform(7, 10)), du_max=float(rng.uniform(0.05, 2)),
                    y_min=y_min, y_max=y_min + float(rng.uniform(30, 400)))
    ref = StepReference(tuple(float(v) for v in rng.uniform(c.y_min - 50, c.y_max + 50, 4)), (0.5,) * 4)
    return (lambda solver="osqp": ConstrainedDMC(model, p, m, lam, c, u0=5.0, solver=solver)), c, ref, \
        float(rng.uniform(c.y_min - 30, c.y_max + 30)), f"p={p} m={m} λ={lam:.3g} du_max={c.du_max:.2f}"


def survey(n: int, folder: Path, seed: int = 0, steps: int = 200, qp_solver: str = "osqp") -> list[tuple]:
    """Rows (case, settings, steps by (Python path, C path), max |Δu| where C did not brake)
    for the C backend ``qp_solver``; the same random settings for every backend."""
    rng, model, rows = np.random.default_rng(seed), LINEAR_MODEL.step_response(100, TS), []
    for case in range(n):
        make, c, ref, y0, text = _random_case(rng, model)
        twin = make("osqp" if qp_solver == "osqp" else "daqp")
        cc = CompiledController(generate(twin, folder / f"s{qp_solver}{case}", qp_solver=qp_solver))
        py, plant, y, pairs, diff = make("daqp"), _LinearPlant(LINEAR_MODEL, y0), y0, Counter(), 0.0
        for k in range(steps):
            w = float(ref(k * TS))
            sol = py.solve(py._predict_free(y), w, py.u_prev)
            u_c = cc.step(y, w)
            pairs[f"{sol.path}/{cc.last_path}"] += 1
            if cc.last_path != "brake":
                diff = max(diff, abs(u_c - (py.u_prev + c.clip_move(float(sol.du[0]), py.u_prev))))
            py._commit(y, u_c - py.u_prev)
            y = plant.step(u_c, TS)
        rows.append((case, text, ", ".join(f"{k} {v}" for k, v in sorted(pairs.items())), diff))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", choices=("linear", "bench"), action="append")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--survey", type=int, default=0)
    ap.add_argument("--seed", type=int, default=0, help="of the survey's random settings")
    args = ap.parse_args()
    if args.survey:
        for qp_solver in ("osqp", "dual_active_set"):
            with tempfile.TemporaryDirectory(prefix="bench_codegen_") as tmp:
                rows = survey(args.survey, Path(tmp), seed=args.seed, qp_solver=qp_solver)
            print(f"C backend {qp_solver} against DAQP on the same state:\n")
            print(Table([Column("case", "d"), Column("settings"), Column("steps (Python path/C path)"),
                         Column("max |Δu| V, C not braking", ".2g")], rows).to_markdown())
            brakes = sum(int(part.split()[-1]) for r in rows for part in r[2].split(", ") if part.split()[0].endswith("/brake"))
            print(f"\n{qp_solver}: braking steps {brakes} of {len(rows) * 200}; worst |Δu| where not braking "
                  f"{max(r[3] for r in rows):.2g} V\n")
        return
    table, targets = [], []
    with tempfile.TemporaryDirectory(prefix="bench_codegen_") as tmp:
        for scen in args.scenario or ["linear", "bench"]:
            model, plant = _scenario(scen)
            for label, make, qp_solver in (
                ("DMC", lambda: DMC(model, 20, 20, 80.0, u0=5.0, u_min=0.0, u_max=10.0), "osqp"),
                ("ConstrainedDMC, C backend osqp (Python: osqp)",
                 lambda: ConstrainedDMC(model, 20, 20, 80.0, BENCHMARK_CONSTRAINTS, u0=5.0), "osqp"),
                ("ConstrainedDMC, C backend dual_active_set (Python: daqp)",
                 lambda: ConstrainedDMC(model, 20, 20, 80.0, BENCHMARK_CONSTRAINTS, u0=5.0, solver="daqp"),
                 "dual_active_set"),
            ):
                rows, diff, py_only, work = _one(label, make, plant, Path(tmp) / f"{scen}_{len(table)}", args.repeats,
                                                 qp_solver)
                py_med = rows[0][2]
                for r in rows:
                    base = rows[5][2] if "QP steps" in r[1] else py_med
                    table.append((scen, *r, base / r[2], diff if not r[1].startswith("python") else float("nan"),
                                  py_only))
                if label.startswith("ConstrainedDMC"):
                    scen_l = f"{scen}, {qp_solver}"
                    targets += [
                        (scen_l, "Python median / compiled (binding) median, all steps", py_med / rows[1][2], ">= 20"),
                        (scen_l, "the same on QP steps only", rows[5][2] / rows[6][2], ">= 20"),
                        (scen_l, "compiled max / Ts, C loop wall clock", rows[2][4] / (TS * 1e6), "< 0.05"),
                        (scen_l, "compiled max / Ts, C loop CPU time", rows[3][4] / (TS * 1e6), "< 0.05"),
                        (scen_l, "the same, per-step min over the replays", rows[4][4] / (TS * 1e6), "< 0.05"),
                        (scen_l, "command difference to the Python twin [V]", diff, "<= 1e-3"),
                        (scen_l, "most QP iterations in one step (OSQP: ADMM; dual: active-set steps)", work,
                         "<= budget")]
    cols = [Column("scenario"), Column("controller"), Column("run"), Column("median µs", ".2f"),
            Column("p99 µs", ".2f"), Column("max µs", ".1f"), Column("Python median / median (same steps)", ".1f"),
            Column("max |Δu| V", ".2g"), Column("steps on Python-only paths", "d")]
    print(Table(cols, table).to_markdown())
    print()
    print(Table([Column("scenario"), Column("target"), Column("measured", ".3g"), Column("required")],
                targets).to_markdown())


if __name__ == "__main__":
    main()
