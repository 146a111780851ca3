"""``pneumatic-mpc trials``: the paper's twelve DMC trials ranked by IAE (Figs 7-8)."""

from __future__ import annotations

import argparse
import time
from typing import Any

from identification import identify_plant
from plant import CylinderParams, PneumaticCylinder

from ..experiments import paper_trials, plot_best_worst, run_paper_trials
from ..experiments.report_pieces import new_figure, save_figure
from ..experiments.trial_benches import TRIAL_BENCHES, trials_verdict
from ..report import ReportFolder, heading, image, write_markdown
from .common import out_dir, reference
from .options import REFERENCE_HELP, add_report_command
from .progress import Progress, identification_steps

__all__ = ["add_parser"]


def _trials_on(label: str, params: CylinderParams, args: argparse.Namespace, ref: Any) -> tuple[Any, list[str]]:
    """Identify ``params`` and run the twelve trials + PD on fresh copies of that bench."""
    steps = int(round(ref.duration / args.Ts)) + 1
    with Progress(identification_steps(), f"identification, {label}", args.quiet) as prog:
        ident = identify_plant(prog.plant(PneumaticCylinder(params, x0=0.25)), Ts=args.Ts, seed=args.seed)
    with Progress((len(paper_trials()) + 1) * steps, f"twelve trials + PD, {label}", args.quiet) as prog:
        res = run_paper_trials(seed=args.seed, model=ident.step_response, reference=ref, Ts=args.Ts,
                               plant_factory=prog.factory(lambda: PneumaticCylinder(params, x0=0.1)))
    return res, trials_verdict(res, ident.fit_percent)


def _run(args: argparse.Namespace) -> int:
    """Run the trials on each bench of :data:`TRIAL_BENCHES` and write the report folder."""
    out = out_dir(args.out)
    ref = reference(args.duration)
    t0 = time.perf_counter()
    blocks = [heading("The paper's twelve DMC trials (ranked by IAE)")]
    with ReportFolder(out, "trials.md") as stage:
        for k, (label, suffix, params) in enumerate(TRIAL_BENCHES):
            res, verdict = _trials_on(label, params, args, ref)
            title = f"{label[0].upper()}{label[1:]}"
            if k:  # README's verdict (docs/make_figures.py) quotes the ideal bench's lines alone
                verdict = [f"{title}: {line}" for line in verdict]
            table = res.to_markdown()
            blocks += [heading(title, 2), table, "\n".join(verdict),
                       image("best and worst", f"trials{suffix}_best_worst.png")]
            res.metrics_table().to_csv(stage / f"trials{suffix}_metrics.csv")
            save_figure(plot_best_worst(res, fig=new_figure(figsize=(11, 4.5))),
                        stage / f"trials{suffix}_best_worst.png")
            print(f"{label}:\n{table}\n\n" + "\n".join(verdict) + "\n")
        write_markdown(stage / "trials.md", *blocks)
    print(f"report written to {out.resolve()} (trials.md, trials[_valve]_metrics.csv, "
          f"trials[_valve]_best_worst.png; {time.perf_counter() - t0:.1f} s)")
    return 0


def add_parser(sub: Any) -> None:
    """Add ``trials`` to the subcommands ``sub`` of the main parser."""
    add_report_command(
        sub, "trials", _run, help="the paper's twelve DMC trials, ranked (Figs 7-8)",
        description="Identify the bench, run the paper's twelve (p, m, λ) DMC trials and a PD baseline on "
                    "the paper's reference, rank them by IAE and plot the best and the worst.",
        out="report/trials", duration_help=REFERENCE_HELP)
