"""``pneumatic-mpc sweep``: the twelve trials over a scatter of benches, on Dask."""

from __future__ import annotations

import argparse
import logging
import time
from typing import Any

from ..experiments import paper_trials
from ..experiments.sweep import run_sweep
from ..experiments.sweep_grid import Scatter
from ..experiments.sweep_report import write_sweep_report
from ..experiments.sweep_stats import robust_tuning
from .common import out_dir, reference
from .options import add_report_command, count, workers
from .progress import Progress

__all__ = ["add_parser"]


def _run(args: argparse.Namespace) -> int:
    """Run the sweep and write its report folder."""
    out = out_dir(args.out)
    if args.scheduler is not None and args.workers is not None:
        raise ValueError("--workers sets up a local cluster; it cannot be combined with --scheduler")
    if not args.verbose:  # distributed logs its cluster's life at INFO on its own loggers
        logging.getLogger("distributed").setLevel(logging.WARNING)
    t0 = time.perf_counter()
    with Progress(0, "closed loops", args.quiet) as prog:
        res = run_sweep(paper_trials(), Scatter(samples=args.samples, seed=args.seed), seeds=args.seeds,
                        client=args.scheduler, workers=args.workers, root_seed=args.seed,
                        reference=reference(args.duration), Ts=args.Ts, progress=prog.callback)
    files = write_sweep_report(res, out, title="The paper's twelve trials as a robustness study")
    print(robust_tuning(res.to_frame()).text())
    print(f"wrote {len(files)} files to {out.resolve()} ({', '.join(f.name for f in files)}; "
          f"{time.perf_counter() - t0:.1f} s)")
    return 0


def add_parser(sub: Any) -> None:
    """Add ``sweep`` to the subcommands ``sub`` of the main parser."""
    sweep = add_report_command(
        sub, "sweep", _run, help="the twelve trials over a scatter of benches, on Dask",
        description="Run the paper's twelve DMC settings on K benches drawn around the default one "
                    "(friction, mass, supply, valve lag, delay, noise) and S seeds each, on a local Dask "
                    "cluster or a running scheduler; write the table, rank statistics, heat maps and the "
                    "robust tuning.",
        out="report/sweep", duration_help="length of the paper's reference in s (default: 15)")
    sweep.add_argument("--workers", type=workers, default=None, metavar="N",
                       help="worker processes of the local cluster (default: one per core; 0: "
                            "serial, in this process)")
    sweep.add_argument("--samples", type=count, default=8, metavar="K",
                       help="benches drawn from the scatter (default: 8)")
    sweep.add_argument("--seeds", type=count, default=1, metavar="S",
                       help="seeds per bench (default: 1)")
    sweep.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="address of a running Dask scheduler, e.g. tcp://127.0.0.1:8786 "
                            "(default: start a local cluster)")
