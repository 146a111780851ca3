"""Time per controller step of the constrained DMC's QP backends in closed loop.

p = m = 20 on the simulated bench (identified model) and on a linear integrating model,
with voltage, slew and stroke limits active part of the time; for each backend the median,
p99 and max time per ``controller.step`` (µs), the backend's own iterations (OSQP's ADMM
iterations, DAQP's working-set changes) and fallback count, with the unconstrained closed form
(eq 21) as the floor and do-mpc (CasADi + IPOPT, the optional ``peers`` extra; skipped with a
message if absent) as the peer. Targets (issues 17 and 25), ratios measured in the same run:
OSQP's median >= 100x faster than do-mpc's, its p99 <= 10 % of do-mpc's median, its max
<= Ts/4 (wall clock and CPU time), no step where the chain refused its answer, DAQP's p99
<= 5 % of do-mpc's median; with
``--horizon-sweep`` no fallback at any horizon and OSQP's p99 <= Ts/4 up to p = 160. Five
interleaved rounds by default: a slow period of the machine (a few seconds on a shared VM)
can hit one controller's loop, and with fewer rounds it moves that controller's median
(docs/solver-benchmark.md has a run with two rounds that missed a target that way).

Run: ``/work/venv/bin/python benchmarks/bench_solvers.py [--out DIR] [--backends osqp daqp]
[--scenarios bench linear] [--no-dompc] [--repeats 5] [--horizon-sweep]``. Writes ``solver_benchmark.md`` and
``solver_benchmark.png`` to ``--out`` (default ``/tmp/bench_out``) and prints the table.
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
from pathlib import Path  # noqa: E402

import matplotlib  # noqa: E402

matplotlib.use("Agg")

from mpc.experiments.horizon_sweep import run_horizon_sweep  # noqa: E402
from mpc.experiments.solver_benchmark import run_solver_benchmark  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="/tmp/bench_out", help="output folder (default /tmp/bench_out)")
    ap.add_argument("--backends", nargs="*", default=None, help="QP backends (default: all installed)")
    ap.add_argument("--scenarios", nargs="*", default=["bench", "linear"])
    ap.add_argument("--no-dompc", action="store_true", help="skip the do-mpc peer")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=5, help="interleaved rounds per controller (default 5)")
    ap.add_argument("--horizon-sweep", action="store_true",
                    help="also run the linear scenario at p = 20, 40, 80, 160 (m = 20, 20, 40, 40)")
    args = ap.parse_args()
    res = run_solver_benchmark(args.backends, scenarios=args.scenarios, include_dompc=not args.no_dompc,
                               seed=args.seed, repeats=args.repeats)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    md = res.to_markdown()
    (out / "solver_benchmark.md").write_text(md + "\n")
    res.plot().savefig(out / "solver_benchmark.png", dpi=120)
    print(md)
    if args.horizon_sweep:
        sweep = run_horizon_sweep(args.backends, repeats=1).to_markdown()
        (out / "horizon_sweep.md").write_text(sweep + "\n")
        print("\n## Cost as the horizon grows\n\n" + sweep)
    print(f"\nBLAS threads: OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}")
    print(f"\nwritten: {out / 'solver_benchmark.md'}, {out / 'solver_benchmark.png'}")


if __name__ == "__main__":
    main()
