"""The report of ``pneumatic-mpc demo``.

:func:`write_demo_report` turns the results of the demo's stages (the identification, the
controller comparison on the paper's reference, the limits jump) into a report folder:
figures, CSV data and ``summary.md``. The command line runs the stages (with progress bars)
and prints; everything written to disk is assembled here, from :class:`~mpc.report.Table`
and the results' own ``plot`` methods.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from matplotlib.figure import Figure  # no pyplot: no backend or global state

from plant.demo import run_bench_demo

from ..metrics import SSE_PLATEAU_FACTOR, plateau_segments
from ..report import ReportFolder, heading, image, markdown
from .comparison import ComparisonResult
from .limits import LimitsDemoResult
from .report_pieces import (  # noqa: F401 (re-exported: they were defined here)
    identification_summary, model_name, new_figure, save_figure, slug, step_response_table,
    write_identification_figures,
)

__all__ = [
    "DemoReport", "write_demo_report", "new_figure", "save_figure", "slug", "step_response_table",
    "model_name", "identification_summary", "write_identification_figures", "plot_errors", "paper_claim",
    "plot_steady_state",
]

_SSE_NOTE = (
    "SSE: the worst plateau's mean |w − y| over its last 0.5 s. Step times are the wall-clock "
    "time of one controller step on this machine (for the NMPC including the EKF or the state "
    "read). Violations count samples outside 0-10 V, above 0.5 V per sample, outside 0-500 mm "
    "(`mpc.experiments.compare_controllers`).")


def plot_steady_state(labels: Sequence[str], trajectories: Sequence[Any], window: float = 0.5) -> Figure:
    """The settle window of every plateau, zoomed to ±2 mm: hunting and residual error of
    plain against compensated controllers (:mod:`mpc.compensation`), one panel per plateau.

    Parameters
    ----------
    labels : sequence of str
        One legend entry per trajectory.
    trajectories : sequence of Trajectory
        Closed-loop runs on the same reference.
    window : float, optional
        Length of the zoom before each plateau's end (s). Default 0.5 (the SSE window).
    """

    w = np.asarray(trajectories[0].w)
    segs = [(a, b) for a, b in plateau_segments(w) if b - a >= SSE_PLATEAU_FACTOR * int(round(window / trajectories[0].Ts))]
    fig = new_figure(figsize=(11, 3.2))
    axes = fig.subplots(1, max(1, len(segs)), sharey=True, squeeze=False)[0]
    for ax, (a, b) in zip(axes, segs):
        lo = b - int(round(window / trajectories[0].Ts))
        for label, tr in zip(labels, trajectories):
            ax.plot(tr.t[lo:b], tr.e[lo:b], lw=1.0, label=label)
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_title(f"w = {w[a]:.0f} mm", fontsize="small")
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("time [s]")
    axes[0].set_ylim(-2, 2)
    axes[0].set_ylabel("error w − y [mm]")
    if segs:    # a run shorter than two settle windows has no plateau to show
        axes[-1].legend(loc="lower right", fontsize="x-small")
    fig.suptitle("Settle windows (last 0.5 s of each plateau), zoom ±2 mm", fontsize="medium")
    fig.tight_layout()
    return fig


def plot_errors(labels: Sequence[str], trajectories: Sequence[Any]) -> Figure:
    """Tracking error near zero: the steady-state error of PD against DMC (the paper's claim).

    Parameters
    ----------
    labels : sequence of str
        One legend entry per trajectory.
    trajectories : sequence of Trajectory
        Closed-loop runs (their ``t`` and ``e``).
    """
    fig = new_figure(figsize=(10, 3.5))
    ax = fig.subplots()
    for label, tr in zip(labels, trajectories):
        ax.plot(tr.t, tr.e, lw=0.9, label=label)
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_ylim(-10, 10)
    ax.set_ylabel("error w − y [mm]")
    ax.set_xlabel("time [s]")
    ax.set_title("Tracking error (zoom to ±10 mm: steady-state error)", fontsize="medium")
    ax.legend(loc="upper right", fontsize="small", ncol=2)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


@dataclass(frozen=True)
class DemoReport:
    """What :func:`write_demo_report` wrote.

    Attributes
    ----------
    files : tuple of pathlib.Path
        Every file written, ``summary.md`` last.
    summary : pathlib.Path
        The Markdown summary.
    claim : tuple of str
        The paper's claim checked on this run (PD against DMC steady-state error), empty if
        either controller is missing.
    """

    files: tuple[Path, ...]
    summary: Path
    claim: tuple[str, ...]


def paper_claim(comparison: ComparisonResult, reference: Any = None) -> tuple[str, ...]:
    """The paper's claim (DMC removes the PD steady-state error) measured on ``comparison``.

    Parameters
    ----------
    comparison : ComparisonResult
        Rows whose names start with ``"PD"`` and contain ``"DMC"`` (not ``"constrained"``).
    reference : StepReference or None, optional
        The reference of the run, to say why the claim cannot be checked when its plateaus
        are too short for a steady-state window.
    """
    pd_row = next((r for r in comparison.rows if r.name.startswith("PD")), None)
    dmc_row = next((r for r in comparison.rows if "DMC" in r.name and "constrained" not in r.name), None)
    if pd_row is None or dmc_row is None:
        return ()
    if not (math.isfinite(pd_row.sse) and math.isfinite(dmc_row.sse)):
        need = SSE_PLATEAU_FACTOR * 0.5
        durations = getattr(reference, "durations", None)
        plateaus = f"its plateaus of {min(durations):g} s" if durations else "its plateaus"
        n = len(durations) if durations else 6
        return (f"The paper's claim (DMC removes the PD steady-state error) cannot be checked on this "
                f"run: {plateaus} are shorter than {need:g} s (two 0.5 s steady-state windows), so no "
                f"steady-state error can be computed; use --duration >= {need * n:g}.",)
    ratio = dmc_row.sse / pd_row.sse if pd_row.sse > 0 else math.nan
    return (f"The paper's claim (DMC removes the PD steady-state error): SSE {pd_row.sse:.2f} mm "
            f"(PD) against {dmc_row.sse:.2f} mm (DMC), ratio {ratio:.2f}.",)


def _limits_section(limits: LimitsDemoResult | None) -> list[str]:
    if limits is None:
        return []
    return [heading("Where limits matter", 2),
            "`mpc.experiments.run_limits_demo`: clipped against constrained DMC.", limits.to_markdown(),
            image("where limits matter", "limits.png")]


_CAPTIONS = {
    "comparison.png": "comparison", "tracking_error.png": "tracking error",
    "identification_validation.png": "validation", "step_response.png": "step response",
    "identification_io.png": "identification experiment (Fig 3)",
    "identification_residuals.png": "identification residuals",
}


def _figure_links(figures: Sequence[str]) -> list[str]:
    """A Markdown image per figure file."""
    return [image(_CAPTIONS.get(name, Path(name).stem.replace("_", " ")), name) for name in figures]


def _summary(ident: Any, comparison: ComparisonResult, limits: LimitsDemoResult | None,
             claim: Sequence[str], seed: int, Ts: float, reference: Any, elapsed: float,
             figures: Sequence[str] = ()) -> str:
    claim_block = ["\n".join(claim)] if claim else []
    return markdown(
        heading("pneumatic-mpc demo report"),
        f"Seed {seed}, Ts = {Ts:g} s, reference {len(reference.levels)} plateaus of "
        f"{reference.durations[0]:g} s ({reference.duration:g} s), levels "
        f"{', '.join(f'{v:g}' for v in reference.levels)} mm. Wall time {elapsed:.1f} s.",
        heading("Identification (paper §4, Figs 3-5)", 2),
        "\n".join(identification_summary(ident)),
        heading("Closed loop on the paper's reference", 2),
        comparison.to_markdown(),
        _SSE_NOTE,
        *claim_block,
        *_limits_section(limits),
        heading("Figures", 2),
        *_figure_links(figures),
    )


def write_demo_report(out: Path, ident: Any, comparison: ComparisonResult, limits: LimitsDemoResult | None,
                      *, seed: int, Ts: float, reference: Any, elapsed: float,
                      bench_plot: bool = True) -> DemoReport:
    """Write the demo's report folder: figures, trajectories and metrics as CSV, ``summary.md``.

    The files are staged and published together, ``summary.md`` last, and the files of the
    previous report that this one does not write are removed
    (:class:`mpc.report.ReportFolder`).

    Parameters
    ----------
    out : pathlib.Path
        Output folder, created if missing; the files of a previous report in it are replaced.
    ident : identification.IdentificationResult
        The identification the DMCs' model came from.
    comparison : ComparisonResult
        The controllers on the paper's reference.
    limits : LimitsDemoResult or None
        The limits jump, if it was run.
    seed : int
        Identification seed (for the summary).
    Ts : float
        Sampling period [s].
    reference : StepReference
        The reference of the comparison (levels, plateau durations).
    elapsed : float
        Wall time of the stages [s], reported in the summary.
    bench_plot : bool, optional
        Also write the open-loop bench figure (:func:`plant.demo.run_bench_demo`). Default True.

    Returns
    -------
    DemoReport
    """
    folder = ReportFolder(out, "summary.md")
    with folder as stage:
        files, claim = _write_demo_files(stage, ident, comparison, limits, seed=seed, Ts=Ts, reference=reference,
                                         elapsed=elapsed, bench_plot=bench_plot)
    return DemoReport(files=tuple(folder.final(f) for f in files), summary=folder.final("summary.md"), claim=claim)


def _write_demo_files(out: Path, ident: Any, comparison: ComparisonResult, limits: LimitsDemoResult | None,
                      *, seed: int, Ts: float, reference: Any, elapsed: float,
                      bench_plot: bool) -> tuple[list[Path], tuple[str, ...]]:
    """The files of :func:`write_demo_report`, written into ``out`` (its staging folder)."""
    labels = [r.name for r in comparison.rows]
    files = write_identification_figures(ident, out)
    files.append(step_response_table(ident.step_response).to_csv(out / "step_response.csv"))
    files.append(save_figure(comparison.plot(fig=new_figure(figsize=(10, 7))), out / "comparison.png"))
    files.append(save_figure(plot_errors(labels, comparison.trajectories), out / "tracking_error.png"))
    precise = [i for i, r in enumerate(comparison.rows) if "compensation" in r.name or r.name.startswith("PD")
               or ("DMC" in r.name)]
    files.append(save_figure(plot_steady_state([labels[i] for i in precise],
                                               [comparison.trajectories[i] for i in precise]),
                             out / "steady_state.png"))
    files += [tr.to_csv(out / f"trajectory_{slug(label)}.csv")
              for label, tr in zip(labels, comparison.trajectories)]
    files.append(comparison.table().to_csv(out / "metrics.csv"))
    if limits is not None:
        files.append(save_figure(limits.plot(fig=new_figure(figsize=(9, 6))), out / "limits.png"))
    if bench_plot:
        files.append(run_bench_demo(out))
    claim = paper_claim(comparison, reference)
    summary = out / "summary.md"
    order = ["comparison.png", "tracking_error.png"]
    pngs = [f.name for f in files if f.suffix == ".png" and f.name != "limits.png"]   # limits: its own section
    figures = sorted(pngs, key=lambda n: (order.index(n) if n in order else len(order), pngs.index(n)))
    summary.write_text(_summary(ident, comparison, limits, claim, seed, Ts, reference, elapsed, figures),
                       encoding="utf-8")
    files.append(summary)
    return files, claim
