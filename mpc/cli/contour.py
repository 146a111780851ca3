"""``pneumatic-mpc contour``: the multivariable DMC with the contour weight against two
independent DMCs on the gantry's circle, and one axis on a sine, with preview (issue 28)."""

from __future__ import annotations

import argparse
import math
import time
from typing import Any

import numpy as np

from ..experiments.contour import ContourSettings, run_contour_comparison
from ..experiments.contour_coupling import coupling_study, coupling_table
from ..experiments.contour_nmpc import NMPC_ROW, NMPCSettings
from ..experiments.report_pieces import new_figure, save_figure
from ..report import ReportFolder, heading, image, write_markdown
from .common import out_dir
from .._validation import check_in_range
from .options import count, horizon, nonneg_float, option, positive_float, seed

__all__ = ["add_parser"]


at_least_one = option(lambda n, v: check_in_range(n, v, 1.0, math.inf), float, "a number >= 1")
lead_offset = option(lambda n, v: check_in_range(n, v, -0.01, 0.01, unit="s"), float,
                     "a time in [-0.01, 0.01] s (one sample of the bench either way)")


def _run(args: argparse.Namespace) -> int:
    """Run the comparison and write the report folder."""
    out = out_dir(args.out)
    t0 = time.perf_counter()
    settings = ContourSettings(seed=args.seed, cycles=args.cycles, lam=args.lam, lam_independent=args.lam_independent,
                               lam_axis=args.lam_axis,
                               contour_weight=args.contour_weight, coulomb=args.coulomb,
                               speed_scale=args.speed_scale, lead=args.lead,
                               kick=args.kick, brake=args.brake, brake_axis=args.brake_axis, brake_gain=args.brake_gain,
                               brake_samples=args.brake_samples, stick_hold=args.stick_hold,
                               stick_hold_axis=args.stick_hold_axis, stick_samples=args.stick_samples,
                               lead_offset=args.lead_offset, lead_offset_axis=args.lead_offset_axis,
                               band=args.band, time_scale=args.time_scale or None)
    nmpc = NMPCSettings(lam=args.nmpc_lam, contour_weight=args.nmpc_contour_weight,
                        jit=False if args.nmpc_interpreted else None) if args.nmpc else None
    res = run_contour_comparison(settings, circle_frequencies=tuple(args.circle), sine_frequencies=tuple(args.sine),
                                 nmpc=nmpc)
    table = res.table()
    blocks = [heading("Contour tracking: multivariable DMC against independent axes (simulation)"),
              table.to_markdown()]
    with ReportFolder(out, "contour.md") as stage:
        for f in args.circle:
            r = res.reduction(f)
            blocks += [f"At {f:g} Hz the multivariable DMC's max contour error is {100 * abs(r):.0f} % "
                       f"{'lower' if r >= 0 else 'higher'} than the independent DMCs'.",
                       image(f"gantry, {f:g} Hz", f"contour_{f:g}hz.png")]
            save_figure(res.plot(new_figure(figsize=(12, 10)), f), stage / f"contour_{f:g}hz.png")
        blocks += _nmpc_timing(res)
        if args.coupling:
            coupling = coupling_table(coupling_study(settings))
            blocks += [heading("Where the contour error comes from: the axes or their coupling (0.5 Hz)", 2),
                       coupling.to_markdown()]
            coupling.to_csv(stage / "coupling.csv")
        table.to_csv(stage / "contour.csv")
        write_markdown(stage / "contour.md", *blocks)
    if not args.quiet:
        print(table.to_text())
    print(f"report written to {out.resolve()} (contour.md, contour.csv, contour_*hz.png; "
          f"{time.perf_counter() - t0:.1f} s)")
    return 0


def _nmpc_timing(res: Any) -> list[str]:
    """The NMPC's time per step in this run (median, p99 against Ts), one line per circle."""
    lines = []
    for r in res.gantry():
        if r.controller == NMPC_ROW:
            st, Ts = r.trajectory.solve_time[1:], r.trajectory.Ts   # the first step is the cold start
            lines.append(f"NMPC step at {r.frequency:g} Hz (this run, as loaded as the machine was): median "
                         f"{1e3 * np.median(st):.2f} ms, p99 {1e3 * np.percentile(st, 99):.2f} ms, Ts = {1e3 * Ts:g} ms.")
    return lines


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
    d = ContourSettings()
    p.add_argument("--lam", type=positive_float, default=d.lam,
                   help=f"move weight of the gantry's multivariable DMCs (default: {d.lam:g})")
    p.add_argument("--lam-independent", type=positive_float, default=d.lam_independent,
                   help=f"move weight of the two independent DMCs (default: {d.lam_independent:g})")
    p.add_argument("--lam-axis", type=positive_float, default=d.lam_axis,
                   help=f"move weight of the one-axis DMC (default: {d.lam_axis:g})")
    p.add_argument("--contour-weight", type=at_least_one, default=d.contour_weight,
                   help=f"κ >= 1 of the multivariable DMC (default: {d.contour_weight:g})")
    p.add_argument("--coulomb", type=nonneg_float, default=d.coulomb,
                   help=f"Coulomb feed-forward of every axis, V (default: {d.coulomb:g})")
    p.add_argument("--speed-scale", type=positive_float, default=d.speed_scale,
                   help=f"path speed at which the Coulomb term reaches tanh(1) of it, mm/s (default: {d.speed_scale:g})")
    p.add_argument("--time-scale", type=nonneg_float, default=d.time_scale,
                   help="the Coulomb term's speed scale is at most the path's acceleration times this, s, so "
                        f"it flips over at most this time at any feed rate (default: {d.time_scale:g}; 0: the "
                        "fixed speed scale alone)")
    p.add_argument("--lead", type=horizon, default=d.lead,
                   help=f"samples ahead the feed-forward reads the path (default: {d.lead})")
    p.add_argument("--kick", type=nonneg_float, default=d.kick,
                   help=f"breakaway pulse at each previewed reversal, V (default: {d.kick:g})")
    p.add_argument("--brake", type=nonneg_float, default=d.brake,
                   help=f"largest slip brake after each previewed reversal on the gantry, V (default: {d.brake:g}; "
                        "0: none)")
    p.add_argument("--brake-axis", type=nonneg_float, default=d.brake_axis,
                   help=f"the same for the one-axis DMC on the compensated model, V (default: {d.brake_axis:g})")
    p.add_argument("--brake-gain", type=positive_float, default=d.brake_gain,
                   help=f"slip brake per mm/s of measured speed beyond the path's, V (default: {d.brake_gain:g})")
    p.add_argument("--brake-samples", type=horizon, default=d.brake_samples,
                   help=f"samples after a previewed reversal the slip brake may act (default: {d.brake_samples})")
    p.add_argument("--stick-hold", type=nonneg_float, default=d.stick_hold,
                   help="least feed-forward in the new direction while the piston stands after a previewed "
                        f"reversal, on the gantry, V (default: {d.stick_hold:g}; 0: none)")
    p.add_argument("--stick-hold-axis", type=nonneg_float, default=d.stick_hold_axis,
                   help=f"the same for the one-axis DMC on the compensated model, V (default: {d.stick_hold_axis:g})")
    p.add_argument("--stick-samples", type=horizon, default=d.stick_samples,
                   help=f"samples after a previewed reversal the stick hold may act (default: {d.stick_samples})")
    p.add_argument("--lead-offset", type=lead_offset, default=d.lead_offset,
                   help="where the Coulomb term reads the path, s beyond --lead samples ahead, within one "
                        f"sample either way, on the gantry (default: {d.lead_offset:g})")
    p.add_argument("--lead-offset-axis", type=lead_offset, default=d.lead_offset_axis,
                   help=f"the same for the one-axis DMC on the compensated model (default: {d.lead_offset_axis:g})")
    p.add_argument("--band", type=nonneg_float, default=None,
                   help="dead-zone inverse the models are identified through, V (default: the measured "
                        "dead band's half-width; 0: the plain identification)")
    p.add_argument("--circle", type=positive_float, nargs="+", default=[0.5], metavar="HZ",
                   help="frequencies of the circle (default: 0.5)")
    p.add_argument("--sine", type=positive_float, nargs="+", default=[0.5, 1.0], metavar="HZ",
                   help="frequencies of the one-axis sine (default: 0.5 1)")
    n = NMPCSettings()
    p.add_argument("--nmpc", action="store_true",
                   help="also run the CasADi NMPC of the gantry on every circle (compiles on the first run)")
    p.add_argument("--nmpc-lam", type=positive_float, default=n.lam,
                   help=f"move weight of the NMPC (default: {n.lam:g})")
    p.add_argument("--nmpc-contour-weight", type=at_least_one, default=n.contour_weight,
                   help=f"κ >= 1 of the NMPC (default: {n.contour_weight:g})")
    p.add_argument("--nmpc-interpreted", action="store_true",
                   help="run the NMPC's solver interpreted, without compiling it (the same moves, slower steps)")
    p.add_argument("--coupling", action="store_true",
                   help="also split the 0.5 Hz circle's contour error into the axes' own and the coupling's: "
                        "each controller on the gantry and on its ideal-supply twin, for the nominal and a small "
                        "supply (coupling.csv)")
    p.add_argument("-q", "--quiet", action="store_true", help="print only where the report is, not the table")
    p.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS,
                   help="log progress at INFO level and show tracebacks on failure")
    p.set_defaults(func=_run)
