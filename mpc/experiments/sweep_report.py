"""Figures and the summary of a sweep: rank distributions, IAE heat maps, the robust tuning.

Used by ``pneumatic-mpc sweep`` and the robustness notebook; figures are drawn on
:class:`matplotlib.figure.Figure` objects (no pyplot state).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..errors import MPCTypeError
from ..report import Column, ReportFolder, Table, heading, image, markdown, number
from .sweep import SweepResult
from .sweep_stats import iae_heatmaps, rank_distribution, ranked, robust_tuning, setting_label

__all__ = ["plot_heatmaps", "plot_rank_distribution", "rank_table", "summary_markdown",
           "write_sweep_report"]


def _figure(**kw: Any) -> Any:
    from matplotlib.figure import Figure

    return Figure(**kw)


def plot_heatmaps(frame: Any, fig: Any = None) -> Any:
    """Median IAE over (m, λ), one panel per prediction horizon p.

    Parameters
    ----------
    frame : pandas.DataFrame
        A sweep frame (:meth:`SweepResult.to_frame`).
    fig : matplotlib.figure.Figure, optional
        Empty figure to draw on; default a new one sized to the panels.

    Returns
    -------
    matplotlib.figure.Figure
    """
    maps = iae_heatmaps(frame)
    fig = _figure(figsize=(4.2 * len(maps), 3.6)) if fig is None else fig
    axes = np.atleast_1d(fig.subplots(1, len(maps)))
    for ax, (p, table) in zip(axes, maps.items()):
        im = ax.imshow(table.to_numpy(dtype=float), cmap="viridis_r", aspect="auto")
        ax.set_xticks(range(table.shape[1]), [f"{v:g}" for v in table.columns])
        ax.set_yticks(range(table.shape[0]), [str(v) for v in table.index])
        for (i, j), v in np.ndenumerate(table.to_numpy(dtype=float)):
            if np.isfinite(v):
                ax.text(j, i, f"{v:.0f}", ha="center", va="center", color="w", fontsize="small")
        ax.set_xlabel("λ")
        ax.set_ylabel("control horizon m")
        ax.set_title(f"median IAE [mm·s], p = {p}", fontsize="medium")
        fig.colorbar(im, ax=ax)
    fig.tight_layout()
    return fig


def plot_rank_distribution(frame: Any, fig: Any = None) -> Any:
    """Stacked bars: for each setting, the share of scenarios in which it took each rank.

    Parameters
    ----------
    frame : pandas.DataFrame
        A sweep frame.
    fig : matplotlib.figure.Figure, optional
        Empty figure to draw on; default a new 9 x 4.5 inch one.

    Returns
    -------
    matplotlib.figure.Figure
    """
    dist = rank_distribution(frame)
    shares = dist.drop(columns="mean rank")
    fig = _figure(figsize=(9, 4.5)) if fig is None else fig
    ax = fig.subplots()
    bottom = np.zeros(len(shares))
    colours = _colours(shares.shape[1])
    for k, col in enumerate(shares.columns):
        ax.bar(range(len(shares)), shares[col], bottom=bottom, color=colours[k], label=f"rank {col}")
        bottom += shares[col].to_numpy()
    ax.set_xticks(range(len(shares)), list(shares.index), rotation=45, ha="right",
                  fontsize="small")
    ax.set_ylabel("share of scenarios")
    ax.set_title("rank distribution (sorted by mean rank; rank 1 = lowest IAE)", fontsize="medium")
    ax.legend(fontsize="x-small", ncol=2, loc="upper right")
    fig.tight_layout()
    return fig


def _colours(n: int) -> list:
    from matplotlib import colormaps

    cmap = colormaps["RdYlGn_r"]
    return [cmap(k / max(n - 1, 1)) for k in range(n)]


def rank_table(frame: Any) -> Table:
    """Per setting: mean rank, share of wins (rank 1) and of last places, and the median and
    worst excess of its IAE over each scenario's best (the regret − 1), as a :class:`Table`.

    Parameters
    ----------
    frame : pandas.DataFrame
        A sweep frame.
    """
    dist = rank_distribution(frame)
    r = ranked(frame)
    r["setting"] = [setting_label(p, m, lam) for p, m, lam in zip(r["p"], r["m"], r["lam"])]
    regret = r.groupby("setting")["regret"]
    med, worst = regret.median(), regret.max()
    n = dist.shape[1] - 1
    pct = number(".0f")
    cols = [Column("setting (p, m, λ)"), Column("mean rank", ".2f"), Column("rank 1 [%]", pct),
            Column(f"rank {n} [%]", pct), Column("IAE over best, median [%]", number(".1f")),
            Column("IAE over best, worst [%]", number(".1f"))]
    return Table(cols, [(s, d["mean rank"], 100 * d[1], 100 * d[n], 100 * (med[s] - 1),
                         100 * (worst[s] - 1)) for s, d in dist.iterrows()])


def summary_markdown(result: SweepResult, title: str = "Sweep") -> str:
    """The sweep's summary: grid size, the robust tuning, the rank table, figure links.

    Parameters
    ----------
    result : SweepResult
        The sweep.
    title : str, optional
        Heading of the document.
    """
    if not isinstance(result, SweepResult):
        raise MPCTypeError(f"result must be a SweepResult, got {type(result).__name__}")
    frame = result.to_frame()
    failed = int((frame["error"] != "").sum())
    return markdown(
        heading(title),
        f"{len(result.settings)} settings × {len(result.benches)} benches × {len(result.seeds)} "
        f"seeds = {len(frame)} closed loops ({failed} without a model).",
        robust_tuning(frame).text(),
        rank_table(frame).to_markdown(),
        image("rank distribution", "rank_distribution.png"),
        image("IAE heat maps", "iae_heatmaps.png"))


def write_sweep_report(result: SweepResult, out: str | Path, title: str = "Sweep") -> list[Path]:
    """Write ``sweep.csv``, ``summary.md``, ``rank_distribution.png`` and ``iae_heatmaps.png``.

    Parameters
    ----------
    result : SweepResult
        The sweep.
    out : str or Path
        Folder to write into, created if missing; the files are staged and published
        together, ``summary.md`` last, and a previous report's files this one does not
        write are removed (:class:`mpc.report.ReportFolder`).
    title : str, optional
        Heading of ``summary.md``.

    Returns
    -------
    list of Path
        The files written.
    """
    frame = result.to_frame()
    folder = ReportFolder(out, "summary.md")
    with folder as stage:
        files = [result.to_csv(stage / "sweep.csv")]
        summary = stage / "summary.md"
        summary.write_text(summary_markdown(result, title), encoding="utf-8")
        files.append(summary)
        for name, plot in (("rank_distribution.png", plot_rank_distribution),
                           ("iae_heatmaps.png", plot_heatmaps)):
            plot(frame).savefig(stage / name, dpi=100)
            files.append(stage / name)
    return [folder.final(f) for f in files]
