"""``pneumatic-mpc contour``: the multivariable DMC with the contour weight against two
independent DMCs on the gantry's circle, and one axis on a sine, with preview (issue 28)."""

from __future__ import annotations

import argparse
import time
from typing import Any

from ..experiments.contour import ContourSettings, run_contour_comparison
from ..experiments.report_pieces import new_figure, save_figure
from ..report import ReportFolder, heading, image, write_markdown
from .common import out_dir
from .options import count, seed

__all__ = ["add_parser"]


def _run(args: argparse.Namespace) -> int:
    """Run the comparison and write the report folder."""
    out = out_dir(args.out)
    t0 = time.perf_counter()
    settings = ContourSettings(seed=args.seed, cycles=args.cycles)
    res = run_contour_comparison(settings, circle_frequencies=tuple(args.circle), sine_frequencies=tuple(args.sine))
    table = res.table()
    blocks = [heading("Contour tracking: multivariable DMC against independent axes (simulation)"),
              table.to_markdown()]
    with ReportFolder(out, "contour.md") as stage:
        for f in args.circle:
            blocks += [f"Max contour error {100 * res.reduction(f):.0f} % lower than the independent DMCs "
                       f"at {f:g} Hz.", image(f"gantry, {f:g} Hz", f"contour_{f:g}hz.png")]
            save_figure(res.plot(new_figure(figsize=(12, 10)), f), stage / f"contour_{f:g}hz.png")
        table.to_csv(stage / "contour.csv")
        write_markdown(stage / "contour.md", *blocks)
    print(table.to_text())
    print(f"report written to {out.resolve()} (contour.md, contour.csv, contour_*hz.png; "
          f"{time.perf_counter() - t0:.1f} s)")
    return 0


def add_parser(sub: Any) -> None:
    """Add ``contour`` to the subcommands ``sub`` of the main parser."""
    p = sub.add_parser("contour", help="contour tracking on the two-axis gantry and one axis",
                       description="Identify the gantry and one cylinder, then track a 100 mm circle "
                                   "with the multivariable DMC (contour weight) and with two "
                                   "independent DMCs, and a 60 mm sine on one axis, with reference "
                                   "preview; contour and tracking errors after the first period.")
    p.add_argument("--out", default="report/contour", metavar="DIR",
                   help="output folder, created if missing (default: report/contour)")
    p.add_argument("--seed", type=seed, default=1, help="seed of the identification experiments (default: 1)")
    p.add_argument("--cycles", type=count, default=3, help="periods per run, the first left out (default: 3)")
    p.add_argument("--circle", type=float, nargs="+", default=[0.5], metavar="HZ",
                   help="frequencies of the circle (default: 0.5)")
    p.add_argument("--sine", type=float, nargs="+", default=[0.5, 1.0], metavar="HZ",
                   help="frequencies of the one-axis sine (default: 0.5 1)")
    p.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS,
                   help="log progress at INFO level and show tracebacks on failure")
    p.set_defaults(func=_run)
