"""``pneumatic-mpc bench``: the QP solver timing benchmark in closed loop."""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from ..experiments.report_pieces import new_figure, save_figure
from ..experiments.solver_benchmark import BENCHMARK_REFERENCE, run_solver_benchmark
from ..qp import make_backend
from ..report import ReportFolder, heading, write_markdown
from .common import out_dir
from .options import add_report_command, count
from .progress import Progress

__all__ = ["add_parser"]


def _run(args: argparse.Namespace) -> int:
    """Time the backends and write the report folder."""
    out = out_dir(args.out)

    for name in args.backends or ():   # an unknown backend fails before any work or output
        make_backend(name)
    reference = BENCHMARK_REFERENCE
    if args.duration is not None:
        total = sum(d for _, d in reference)
        reference = tuple((level, d * args.duration / total) for level, d in reference)
    if not args.quiet:
        print(f"timing {', '.join(args.backends) if args.backends else 'every installed backend'} "
              f"on {', '.join(args.scenarios)} ({sum(d for _, d in reference):g} s each)"
              f"{'' if args.no_dompc else ' and the do-mpc peer'} ...", file=sys.stderr)
    t0 = time.perf_counter()
    kw: dict[str, Any] = {} if args.repeats is None else {"repeats": args.repeats}
    with Progress(1, "closed loops", args.quiet) as prog:
        res = run_solver_benchmark(args.backends, scenarios=tuple(args.scenarios), include_dompc=not args.no_dompc,
                                   reference=reference, seed=args.seed, Ts=args.Ts, progress=prog.callback, **kw)
    table = res.to_markdown()
    with ReportFolder(out, "solver_benchmark.md") as stage:
        write_markdown(stage / "solver_benchmark.md", heading("QP solver timing in closed loop (p = m = 20)"), table)
        res.data_table().to_csv(stage / "solver_benchmark.csv")
        n_scen = len(set(r.scenario for r in res.rows))
        save_figure(res.plot(fig=new_figure(figsize=(6 * n_scen, 8))), stage / "solver_benchmark.png")
    print(table)
    print(f"report written to {out.resolve()} (solver_benchmark.md, .csv, .png; "
          f"{time.perf_counter() - t0:.1f} s)")
    return 0


def add_parser(sub: Any) -> None:
    """Add ``bench`` to the subcommands ``sub`` of the main parser."""
    bench = add_report_command(
        sub, "bench", _run, help="time the QP backends in closed loop",
        description="Closed loops with p = m = 20 and limits active part of the time: per controller "
                    "step median, p99 and max (µs), iterations and fallbacks for every QP backend, the "
                    "unconstrained closed form (the floor) and do-mpc (the peer).",
        out="report/bench",
        duration_help="length of each closed loop in s; the benchmark's staircase is scaled to fit (default: 8)")
    bench.add_argument("--backends", nargs="+", default=None, metavar="NAME",
                       help="QP backends to time (default: every installed one)")
    bench.add_argument("--scenarios", nargs="+", choices=("bench", "linear"), default=["bench", "linear"],
                       help="loops to run (default: bench linear)")
    bench.add_argument("--no-dompc", action="store_true", help="skip the do-mpc peer")
    bench.add_argument("--repeats", type=count, default=None,
                       help="interleaved rounds per controller (default: the benchmark's, 3)")
