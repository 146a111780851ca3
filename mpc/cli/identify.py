"""``pneumatic-mpc identify``: the paper's identification alone (Figs 3-5)."""

from __future__ import annotations

import argparse
import time
from typing import Any

from ..experiments.report_pieces import identification_summary, step_response_table, write_identification_figures
from ..report import ReportFolder, heading, write_markdown
from .common import identify_bench, out_dir
from .options import add_report_command, order
from .progress import Progress, identification_steps

__all__ = ["add_parser"]


def _run(args: argparse.Namespace) -> int:
    """Identify the default bench and write the report folder."""
    out = out_dir(args.out)
    n = None if args.duration is None else max(1, int(round(args.duration / args.Ts)))
    t0 = time.perf_counter()
    with Progress(identification_steps(n), "identification experiments", args.quiet) as prog:
        ident = identify_bench(args.seed, args.Ts, order=args.order, n=n, method=args.method, progress=prog)
    lines = identification_summary(ident)
    folder = ReportFolder(out, "identification.md")
    with folder as stage:
        write_identification_figures(ident, stage)
        step_response_table(ident.step_response).to_csv(stage / "step_response.csv")
        write_markdown(stage / "identification.md", heading("Identification of the simulated bench"),
                       "\n".join(lines))
    print("Identification of the default bench (paper §4)")
    print("\n".join(lines))
    print(f"wrote {len(folder.published)} files to {out.resolve()} ({time.perf_counter() - t0:.1f} s)")
    return 0


def add_parser(sub: Any) -> None:
    """Add ``identify`` to the subcommands ``sub`` of the main parser."""
    ident = add_report_command(
        sub, "identify", _run, help="identify the bench (paper Figs 3-5)",
        description="Run the paper's identification on the default bench: two PRBS experiments, an "
                    "ARX/OE fit in increment form, validation, and the step response for DMC.",
        out="report/identify", duration_help="length of each experiment in s (default: 60)")
    ident.add_argument("--order", type=order, default=None,
                       help="model order (default: identify_plant's, 3 as in the paper)")
    ident.add_argument("--method", choices=("arx", "oe"), default=None,
                       help="estimator (default: identify_plant's)")
