"""``pneumatic-mpc demo``, the main job: identify the default bench (paper §4), run PD, the
paper's DMC (p = m = 20, λ = 80, eq 21), constrained DMC and NMPC on
:func:`mpc.paper_reference`, print a metrics table and write a report folder."""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from ..constraints import BENCH_CONSTRAINTS
from ..experiments import compare_controllers, run_limits_demo
from ..experiments.demo import write_demo_report
from ..experiments.report_pieces import model_name
from ..experiments.margins import bench_speed_margins
from .common import identify_bench, out_dir, reference, use_jit
from .options import REFERENCE_HELP, add_report_command
from .progress import Progress, identification_steps

__all__ = ["add_parser"]


def _run(args: argparse.Namespace) -> int:
    """Identify, run the controllers, write the report folder and print the table."""
    out = out_dir(args.out)
    ref = reference(args.duration)
    t0 = time.perf_counter()
    with Progress(identification_steps(), "identification", args.quiet) as prog:
        ident = identify_bench(args.seed, args.Ts, progress=prog)
    if not args.quiet:
        print("running PD, paper DMC, constrained DMC and NMPC (state feedback, EKF) on the bench ...",
              file=sys.stderr)
    with Progress(9, "closed loops (PD, DMCs, NMPCs, compensated)", args.quiet) as prog:
        comparison = compare_controllers(seed=args.seed, Ts=args.Ts, model=ident.step_response, reference=ref,
                                         y_margin=bench_speed_margins(ident, 20, BENCH_CONSTRAINTS.du_max,
                                                                      seed=args.seed),
                                         compensation=True,
                                         jit=use_jit(args.jit), progress=prog.callback)
    limits = None
    if not args.no_limits:
        with Progress(4, "limits demo", args.quiet) as prog:
            limits = run_limits_demo(ident=ident, Ts=args.Ts, seed=args.seed, progress=prog.callback)
    report = write_demo_report(out, ident, comparison, limits, seed=args.seed, Ts=args.Ts, reference=ref,
                               elapsed=time.perf_counter() - t0, bench_plot=not args.no_bench_plot)
    print(f"Identified the bench: {model_name(ident.model)}, validation fit {ident.fit_percent:.1f} %")
    print()
    print(comparison.to_text())
    print()
    for line in report.claim:
        print(line)
    print(f"report written to {out.resolve()}/ ({len(report.files)} files, summary in "
          f"{report.summary.resolve()}; {time.perf_counter() - t0:.1f} s)")
    return 0


def add_parser(sub: Any) -> None:
    """Add ``demo`` to the subcommands ``sub`` of the main parser."""
    demo = add_report_command(
        sub, "demo", _run, help="the main job: identify, control, write a report folder",
        description="Identify the default bench, run PD, the paper's DMC (p=20, m=20, λ=80), constrained "
                    "DMC and NMPC on the paper's reference, print a metrics table and write a report "
                    "folder (PNG figures, CSV data, summary.md).",
        out="report", duration_help=REFERENCE_HELP)
    demo.add_argument("--no-bench-plot", action="store_true", help="skip the open-loop bench figure")
    demo.add_argument("--no-limits", action="store_true",
                      help="skip the where-limits-matter jump (clipped against constrained DMC)")
    demo.add_argument("--jit", action=argparse.BooleanOptionalAction, default=None,
                      help="compile the NMPC with CasADi's JIT so that its step fits well within the "
                           "10 ms sample (default: on when gcc is found; the build takes seconds per NMPC)")
