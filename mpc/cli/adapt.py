"""``pneumatic-mpc adapt``: self-tuning DMC when payload and supply change."""

from __future__ import annotations

import argparse
from typing import Any

from ..experiments.adaptation import run_adaptation_demo
from ..experiments.report_pieces import new_figure, save_figure
from ..report import ReportFolder, heading, image, write_markdown
from .common import out_dir
from .options import add_report_command

__all__ = ["add_parser"]


def _run(args: argparse.Namespace) -> int:
    """:func:`mpc.experiments.run_adaptation_demo`, a report folder."""
    out = out_dir(args.out)
    res = run_adaptation_demo(seed=args.seed, Ts=args.Ts, include_nmpc=not args.no_nmpc)
    table = res.table()
    with ReportFolder(out, "adaptation.md") as stage:
        write_markdown(stage / "adaptation.md", heading("Self-tuning DMC on a bench that changes"),
                       table.to_markdown(), image("runs", "adaptation.png"))
        table.to_csv(stage / "adaptation.csv")
        save_figure(res.plot(fig=new_figure(figsize=(11, 4.5))), stage / "adaptation.png")
    print(table.to_text())
    return 0


def add_parser(sub: Any) -> None:
    """Add ``adapt`` to the subcommands ``sub`` of the main parser."""
    adapt = add_report_command(
        sub, "adapt", _run, help="self-tuning DMC when payload and supply change",
        description="One pass of the paper's reference on the default bench, then 12 kg and 4 bar gauge, "
                    "then two passes: fixed, self-tuning and oracle DMC and the nominal NMPC.",
        out="report/adapt", duration_help=None)
    adapt.add_argument("--no-nmpc", action="store_true", help="skip the NMPC row")
