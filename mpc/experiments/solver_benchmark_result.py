"""The result of the solver benchmark (:func:`mpc.experiments.solver_benchmark.run_solver_benchmark`):
its rows, the ratio targets checked in the same run, and their table, report and figure."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, Sequence

import numpy as np

from ..report import Column, Table, figure_or_new

__all__ = ["BenchmarkRow", "SolverBenchmarkResult", "TargetCheck", "iteration_histogram"]


@dataclass(frozen=True)
class BenchmarkRow:
    """One controller in one scenario. Times in µs; NaN where not applicable."""

    scenario: str
    controller: str
    steps: int
    median_us: float
    p99_us: float
    max_us: float
    it_median: float
    it_p99: float
    it_max: float
    fallbacks: int
    cpu_median_us: float
    cpu_p99_us: float
    active_frac: float
    iae: float
    y_max: float
    y_violations: int
    u_violations: int
    times_us: np.ndarray = field(repr=False, compare=False)
    iterations: np.ndarray = field(repr=False, compare=False)
    cpu_max_us: float = math.nan

    def histograms(self) -> str:
        """The histogram of the backend's own iterations per step (:func:`iteration_histogram`:
        OSQP's ADMM iterations, DAQP's active-set changes, ...)."""
        return iteration_histogram(self.iterations)


@dataclass(frozen=True)
class TargetCheck:
    """A ratio target measured in one scenario."""

    scenario: str
    name: str
    value: float
    target: str
    met: bool


def _count(v: float) -> str:
    return "–" if not math.isfinite(v) else f"{v:.0f}"


def _percent(v: float) -> str:
    return "–" if not math.isfinite(v) else f"{100 * v:.0f} %"


_ROW_COLUMNS = tuple(Column(h, f) for h, f in (
    ("scenario", None), ("controller", None), ("median µs", ".1f"), ("p99 µs", ".1f"), ("max µs", ".0f"),
    ("p99/median", ".1f"), ("CPU median µs", _count), ("CPU p99 µs", _count), ("iter median", _count),
    ("iter p99", _count), ("iter max", _count), ("fallbacks", "d"), ("steps w/ active limit", _percent),
    ("IAE mm·s", ".2f"), ("max y mm", ".1f"), ("y viol.", "d"), ("u viol.", "d")))
_TARGET_COLUMNS = (Column("scenario"), Column("target"), Column("measured", ".3g"), Column("required"),
                   Column("met", lambda met: "yes" if met else "NO"))


def iteration_histogram(iterations: np.ndarray, edges: Sequence[int] = (0, 1, 11, 26, 51, 101, 251, 1001)) -> str:
    """Counts of steps per iteration bin, e.g. ``"0: 632, 1-10: 150, 11-25: 18"``.

    Parameters
    ----------
    iterations : numpy.ndarray
        Iterations per step (-1 where unknown; those are left out).
    edges : sequence of int
        Bin edges ``[edges[i], edges[i+1])``; the last bin is open-ended.
    """
    it = np.asarray(iterations)
    it = it[it >= 0]
    parts = []
    for lo, hi in zip(edges, list(edges[1:]) + [None]):
        n = int(np.sum((it >= lo) & (it < hi))) if hi is not None else int(np.sum(it >= lo))
        if n:
            label = f"{lo}" if hi == lo + 1 else (f"{lo}-{hi - 1}" if hi is not None else f">= {lo}")
            parts.append(f"{label}: {n}")
    return ", ".join(parts) if parts else "no iterations reported"


@dataclass(frozen=True)
class SolverBenchmarkResult:
    """Rows, target checks and notes of :func:`run_solver_benchmark`.

    Attributes
    ----------
    rows : tuple of BenchmarkRow
        One row per (scenario, controller): per-step wall-clock and CPU times [µs],
        iterations, fallbacks and closed-loop figures.
    targets : tuple of TargetCheck
        The ratio targets measured in this run (e.g. OSQP p99 / own median <= 5, do-mpc
        median / OSQP median >= 50), each with its measured value and whether it was met;
        the do-mpc ratios are absent when do-mpc is not installed.
    notes : tuple of str
        What the figures need to be read with: how the bench model was obtained, skipped
        peers, how OSQP's polish ended, the reasons of fallbacks.
    settings : dict
        The run's configuration: ``p``, ``m``, ``lam``, ``Ts`` [s], ``constraints``
        (repr), ``reference`` ((level mm, duration s) pairs), ``seed``, ``backends``,
        ``repeats`` and the local ``time`` of the run.
    """

    rows: tuple[BenchmarkRow, ...]
    targets: tuple[TargetCheck, ...]
    notes: tuple[str, ...]
    settings: dict

    def row(self, scenario: str, controller: str) -> BenchmarkRow:
        """The row of a controller in a scenario (KeyError if absent).

        Parameters
        ----------
        scenario : str
            Scenario name, ``"bench"`` or ``"linear"`` (those that were run).
        controller : str
            Row label exactly as in the table, e.g. ``"osqp"``, ``"osqp, QP at every step"``,
            ``"unconstrained (eq 21, clipped)"`` or ``"do-mpc (IPOPT)"``.

        Returns
        -------
        BenchmarkRow

        Raises
        ------
        KeyError
            No row with that scenario and controller.
        """
        for r in self.rows:
            if r.scenario == scenario and r.controller == controller:
                return r
        raise KeyError((scenario, controller))

    def table(self) -> Table:
        """The rows as a :class:`~mpc.report.Table` of the Markdown report (µs, ratios, %)."""
        rows = [(r.scenario, r.controller, r.median_us, r.p99_us, r.max_us, r.p99_us / r.median_us,
                 r.cpu_median_us, r.cpu_p99_us, r.it_median, r.it_p99, r.it_max, r.fallbacks,
                 r.active_frac, r.iae, r.y_max, r.y_violations, r.u_violations) for r in self.rows]
        return Table(_ROW_COLUMNS, rows)

    def targets_table(self) -> Table:
        """The ratio targets, measured value and whether each was met."""
        return Table(_TARGET_COLUMNS, [(t.scenario, t.name, t.value, t.target, t.met) for t in self.targets])

    def data_table(self) -> Table:
        """Every compared field of every row at full precision (the CSV file)."""
        keys = [f.name for f in fields(BenchmarkRow) if f.compare]
        return Table([Column(k) for k in keys], [[getattr(r, k) for k in keys] for r in self.rows])

    def to_markdown(self) -> str:
        """The table of all rows, then the targets (met or not), then the notes."""
        lines = [self.table().to_markdown(), "", self.targets_table().to_markdown()]
        if self.notes:
            lines += [""] + [f"- {n}" for n in self.notes]
        lines += ["", "Iterations per step (histogram):", ""]
        lines += [f"- {r.scenario}, {r.controller}: {r.histograms()}" for r in self.rows
                  if r.controller != "unconstrained (eq 21, clipped)"]
        return "\n".join(lines)

    def plot(self, fig: Any = None) -> Any:
        """Per-step time distributions (log scale) and OSQP iterations over time.

        Parameters
        ----------
        fig : matplotlib.figure.Figure or None, optional
            Empty figure to draw a 2 x (number of scenarios) grid of axes on: time per
            controller step [µs, p1-p99 whiskers] above OSQP iterations per step.
            ``None`` (default) creates one 6 inches wide per scenario and 8 high.

        Returns
        -------
        matplotlib.figure.Figure
        """
        scen = list(dict.fromkeys(r.scenario for r in self.rows))
        fig = figure_or_new(fig, (6 * len(scen), 8))
        axes = fig.subplots(2, len(scen), squeeze=False)
        for j, s in enumerate(scen):
            rows = [r for r in self.rows if r.scenario == s]
            ax = axes[0][j]
            ax.boxplot([r.times_us for r in rows], whis=(1, 99), showfliers=True, flierprops={"markersize": 2})
            ax.set_xticks(range(1, len(rows) + 1), [r.controller for r in rows], rotation=30, ha="right",
                          fontsize="small")
            ax.set_yscale("log")
            ax.set_ylabel("time per controller step [µs]")
            ax.set_title(f"{s}: whiskers p1-p99")
            ax2 = axes[1][j]
            for r in rows:
                if r.controller.startswith("osqp") and r.iterations.size:
                    ax2.plot(np.arange(r.iterations.size) * self.settings.get("Ts", 0.01), r.iterations, lw=0.8,
                             label=f"{r.controller} iterations")
            ax2.set_yscale("symlog")
            ax2.set_xlabel("time [s]")
            ax2.set_ylabel("OSQP iterations per step")
            ax2.legend(fontsize="small")
        fig.tight_layout()
        return fig
