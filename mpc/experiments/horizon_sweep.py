"""Cost of the constrained DMC's step as the horizon grows, for every backend.

The solver benchmark's linear scenario (a lagged integrator as model and plant, voltage,
slew and stroke limits active on about a fifth of the steps) run at prediction/control
horizons from (20, 20) to (160, 40): per backend the median, p99 and max step time
(wall clock and CPU), the iteration p99, the fallbacks, and how the median grows with p
(its ratio to the median at the first horizon, measured in the same run). The targets: no
fallback at any horizon and OSQP's p99 within a quarter of the sample up to p = 160.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..report import Column, Table
from ._progress import ProgressCallback, progress_counter
from .solver_benchmark import BenchmarkRow, run_solver_benchmark

__all__ = ["HORIZONS", "HorizonSweepResult", "run_horizon_sweep"]

HORIZONS: tuple[tuple[int, int], ...] = ((20, 20), (40, 20), (80, 40), (160, 40))
"""(p, m) pairs of the sweep."""

_COLUMNS = tuple(Column(h, f) for h, f in (
    ("p", "d"), ("m", "d"), ("controller", None), ("median µs", ".1f"), ("p99 µs", ".1f"), ("max µs", ".0f"),
    ("CPU p99 µs", ".0f"), ("iter p99", ".0f"), ("fallbacks", "d"), ("median / median at first p", ".2f")))


@dataclass(frozen=True)
class HorizonSweepResult:
    """Rows per (p, m, controller) of :func:`run_horizon_sweep`.

    Attributes
    ----------
    rows : tuple of (int, int, BenchmarkRow)
        ``(p, m, row)`` for every horizon and controller.
    Ts : float
        Sampling period, s.
    """

    rows: tuple[tuple[int, int, BenchmarkRow], ...]
    Ts: float

    def growth(self, controller: str) -> dict[int, float]:
        """Median step time at each p relative to the first horizon's, for one controller.

        Parameters
        ----------
        controller : str
            Row label (e.g. ``"osqp"``).
        """
        med = {p: r.median_us for p, _, r in self.rows if r.controller == controller}
        first = med[min(med)]
        return {p: v / first for p, v in sorted(med.items())}

    def table(self) -> Table:
        """The rows as a :class:`~mpc.report.Table`."""
        rows = []
        for p, m, r in self.rows:
            rows.append((p, m, r.controller, r.median_us, r.p99_us, r.max_us, r.cpu_p99_us, r.it_p99, r.fallbacks,
                         self.growth(r.controller)[p]))
        return Table(_COLUMNS, rows)

    def targets(self) -> list[tuple[str, float, str, bool]]:
        """(target, measured, required, met): fallbacks at any horizon, OSQP p99 (wall and CPU) <= Ts/4."""
        out = [("fallbacks at any horizon, any backend", float(sum(r.fallbacks for _, _, r in self.rows)), "0",
                sum(r.fallbacks for _, _, r in self.rows) == 0)]
        quarter = self.Ts / 4 * 1e6
        for kind, attr in (("wall", "p99_us"), ("CPU", "cpu_p99_us")):
            worst = max((getattr(r, attr) for _, _, r in self.rows if r.controller == "osqp"), default=float("nan"))
            out.append((f"OSQP p99 ({kind}) up to p = {max(p for p, _, _ in self.rows)} [µs]", worst,
                        f"<= {quarter:.0f}", worst <= quarter))
        return out

    def to_markdown(self) -> str:
        """Table, targets and the iteration histograms per horizon and backend."""
        lines = [self.table().to_markdown(), ""]
        lines += [f"- {name}: {value:.4g} (required {req}): {'met' if ok else 'NOT met'}"
                  for name, value, req, ok in self.targets()]
        lines += ["", "Iterations per step (histogram):", ""]
        lines += [f"- p={p}, m={m}, {r.controller}: {r.histograms()}"
                  for p, m, r in self.rows if r.controller not in ("unconstrained (eq 21, clipped)",)]
        return "\n".join(lines)


def run_horizon_sweep(backends: Sequence[str] | None = None, horizons: Sequence[tuple[int, int]] = HORIZONS, *,
                      lam: float = 80.0, Ts: float = 0.01, repeats: int = 1,
                      progress: ProgressCallback | None = None) -> HorizonSweepResult:
    """Run the solver benchmark's linear scenario at each horizon (module docstring).

    Parameters
    ----------
    backends : sequence of str or None, optional
        QP backends (default: every installed one).
    horizons : sequence of (int, int), optional
        (p, m) pairs; default :data:`HORIZONS`.
    lam : float, optional
        Move weight λ (default 80, the paper's).
    Ts : float, optional
        Sampling period, s (default 0.01).
    repeats : int, optional
        Interleaved rounds per controller and horizon (default 1).
    progress : callable, optional
        ``progress(done, total)`` after each horizon.
    """
    tick = progress_counter(progress, len(horizons))
    rows = []
    for p, m in horizons:
        res = run_solver_benchmark(backends, scenarios=("linear",), p=p, m=m, lam=lam, Ts=Ts,
                                   include_dompc=False, repeats=repeats)
        rows += [(p, m, r) for r in res.rows]
        tick()
    return HorizonSweepResult(tuple(rows), Ts)
