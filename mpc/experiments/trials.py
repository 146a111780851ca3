"""The paper's experiment (§5): twelve DMC trials on the bench, ranked; PD for comparison.

The paper ran twelve real-time trials with different prediction horizon ``p``, control
horizon ``m`` and ``λ`` on the reference of its Figure 6, and shows the best,
``(p, m, λ) = (20, 20, 80)`` (Figure 7), and the worst, ``(20, 10, 20)`` (Figure 8). It lists
neither the other ten settings nor a score; :func:`paper_trials` is this project's grid around
those two, and the ranking here is by IAE.

:func:`run_paper_trials` identifies the simulated bench (``identification.identify_plant``,
imported lazily, so :mod:`mpc` itself does not depend on :mod:`identification`), runs the
twelve DMC settings and a PD controller (the paper's earlier baseline) against a fresh bench
each, and returns a :class:`TrialsResult`.

Ranks are competition ranks: runs whose IAEs agree within :data:`TIE_RTOL` share a rank (a
tie is a tie, not a win). A run whose shortest plateau is shorter than the longest
prediction horizon of the trials cannot tell the settings apart (each run ends before its
horizon has seen the plateau): :attr:`TrialsResult.too_short` says so, and the verdict
(:func:`mpc.experiments.trial_benches.trials_verdict`) ranks nothing.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

from identification import identify_plant
from plant import CylinderParams, PneumaticCylinder

from .._validation import check_period, check_run_length
from ..closed_loop import Trajectory, run_closed_loop
from ..friction import StickSlipCompensation
from ..controllers.dmc import DMC
from ..errors import MPCTypeError, MPCValueError
from ..metrics import Metrics
from ..controllers.pd import PD
from ..presets import PAPER_TUNING, PD_BASELINE
from ..reference import StepReference, paper_reference
from ..report import Column, Table, figure_or_new
from ..step_response import StepResponse

__all__ = [
    "TrialSetting",
    "TrialRow",
    "TrialsResult",
    "PAPER_BEST",
    "PAPER_WORST",
    "paper_trials",
    "run_paper_trials",
    "plot_best_worst",
]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrialSetting:
    """One DMC tuning: prediction horizon ``p``, control horizon ``m``, weight ``lam``.

    Attributes
    ----------
    p : int
        Prediction horizon in samples, ``>= 1`` (the paper: 10-40; 20 in its best and worst
        trials).
    m : int
        Control horizon in samples, ``1 <= m <= p``.
    lam : float
        Move-suppression weight λ of eq 20, ``>= 0``, for positions in mm and commands in V
        (the paper's best trial: 80). The ranges are checked when :class:`~mpc.dmc.DMC`
        is built from the setting.
    """

    p: int
    m: int
    lam: float

    def __str__(self) -> str:
        return f"p={self.p}, m={self.m}, λ={self.lam:g}"


#: IAEs whose relative difference is at most this tie (the same rank).
TIE_RTOL = 1e-6

PAPER_BEST = TrialSetting(PAPER_TUNING.p, PAPER_TUNING.m, PAPER_TUNING.lam)
"""The paper's optimal response (Figure 7)."""
PAPER_WORST = TrialSetting(20, 10, 20.0)
"""The paper's worst response (Figure 8)."""


def paper_trials() -> tuple[TrialSetting, ...]:
    """Twelve ``(p, m, λ)`` settings, including the paper's best and worst.

    The paper varies ``p``, ``m`` and ``λ`` but gives only the best and the worst; the other
    ten are a grid around them: ``λ ∈ {5, 20, 80, 320}`` at ``(20, 20)`` and ``(20, 10)``,
    and horizons ``p ∈ {10, 40}`` with ``m ∈ {5, 10, 20}`` at ``λ = 80`` or 20.
    """
    return (
        TrialSetting(20, 20, 80.0),
        TrialSetting(20, 10, 20.0),
        TrialSetting(20, 20, 5.0),
        TrialSetting(20, 20, 20.0),
        TrialSetting(20, 20, 320.0),
        TrialSetting(20, 10, 5.0),
        TrialSetting(20, 10, 80.0),
        TrialSetting(20, 5, 80.0),
        TrialSetting(10, 5, 20.0),
        TrialSetting(10, 10, 80.0),
        TrialSetting(40, 20, 80.0),
        TrialSetting(40, 10, 20.0),
    )


@dataclass(frozen=True)
class TrialRow:
    """One closed-loop run: its label, setting (None for the PD baseline), figures and
    trajectory.

    Attributes
    ----------
    label : str
        ``"DMC p=…, m=…, λ=…"`` for a DMC run, the controller's repr for the PD baseline.
    setting : TrialSetting or None
        The DMC tuning of the run; ``None`` for the PD baseline.
    metrics : Metrics
        Figures of the run from :meth:`Trajectory.metrics` (IAE [mm·s], ISE, SSE [mm],
        overshoot [mm], settling time [s], effort [V], limit violations); the ranking uses
        ``metrics.iae``.
    trajectory : Trajectory
        The recorded closed loop (time [s], position [mm], command [V], reference [mm]).
    """

    label: str
    setting: TrialSetting | None
    metrics: Metrics
    trajectory: Trajectory = field(repr=False)


@dataclass(frozen=True)
class TrialsResult:
    """The twelve DMC runs ranked by IAE (best first), the PD baseline and the model used.

    Attributes
    ----------
    rows : tuple of TrialRow
        DMC runs, ascending IAE.
    baseline : TrialRow or None
        The PD run, if requested.
    model : StepResponse
        The step-response model the DMC used.
    fit_percent : float
        Validation fit of the identified model (NaN if a model was given).
    compensated : tuple of TrialRow
        The paper's best DMC and the PD baseline with the stick-slip compensation, when
        asked for (:func:`run_paper_trials`); not ranked.
    too_short : str
        Why the run is too short to rank the settings (module docstring); empty when it
        is long enough.
    """

    rows: tuple[TrialRow, ...]
    baseline: TrialRow | None
    model: StepResponse = field(repr=False)
    fit_percent: float = math.nan
    compensated: tuple[TrialRow, ...] = ()
    too_short: str = ""

    @property
    def ranks(self) -> tuple[int, ...]:
        """Competition rank of each row (1 + the runs with a lower IAE beyond
        :data:`TIE_RTOL`; tied runs share it)."""
        iae = [r.metrics.iae for r in self.rows]
        return tuple(1 + sum(1 for b in iae if b < a and not math.isclose(a, b, rel_tol=TIE_RTOL, abs_tol=0.0))
                     for a in iae)

    def tied_with(self, setting: TrialSetting) -> tuple[TrialSetting, ...]:
        """The other settings whose IAE ties with ``setting``'s.

        Parameters
        ----------
        setting : TrialSetting
            A DMC tuning that was run.

        Returns
        -------
        tuple of TrialSetting
        """
        i = self._index(setting)
        rank = self.ranks
        return tuple(r.setting for j, r in enumerate(self.rows)
                     if r.setting is not None and j != i and rank[j] == rank[i])

    @property
    def best(self) -> TrialRow:
        """The run with the lowest IAE."""
        return self.rows[0]

    @property
    def worst(self) -> TrialRow:
        """The run with the highest IAE."""
        return self.rows[-1]

    def rank_of(self, setting: TrialSetting) -> int:
        """1-based rank of ``setting`` (``ValueError`` if it was not run).

        Parameters
        ----------
        setting : TrialSetting
            A DMC tuning, compared by value (e.g. :data:`PAPER_BEST`).

        Returns
        -------
        int
            1 for the lowest IAE up to ``len(rows)``, tied runs sharing the best rank of
            their tie (:attr:`ranks`); the PD baseline is not ranked.

        Raises
        ------
        MPCValueError
            No DMC run has this setting.
        """
        return self.ranks[self._index(setting)]

    def _index(self, setting: TrialSetting) -> int:
        for i, row in enumerate(self.rows):
            if row.setting == setting:
                return i
        raise MPCValueError(f"setting {setting} was not among the trials")

    def table(self) -> Table:
        """The ranking as a :class:`~mpc.report.Table` (PD baseline last, ranked "-")."""
        ranked = [(str(k), r) for k, r in zip(self.ranks, self.rows)]
        if self.baseline is not None:
            ranked.append(("-", self.baseline))
        ranked += [("-", r) for r in self.compensated]
        return Table(_RANK_COLUMNS, [_rank_cells(rank, row) for rank, row in ranked])

    def metrics_table(self) -> Table:
        """Every run's :class:`~mpc.metrics.Metrics` at full precision (the CSV file), the
        PD baseline last."""
        runs = list(self.rows) + ([self.baseline] if self.baseline is not None else []) + list(self.compensated)
        return Table([Column("controller")] + [Column(k) for k in _METRIC_KEYS],
                     [[r.label] + [getattr(r.metrics, k) for k in _METRIC_KEYS] for r in runs])

    def to_markdown(self) -> str:
        """The ranking as a Markdown table (PD baseline last, unranked)."""
        return (self.table().to_markdown() + f"\n\n{len(self.rows)} DMC trials ranked by IAE; "
                "SSE = worst plateau's mean |e| over its last 0.5 s.")


_RANK_COLUMNS = tuple(Column(h, f) for h, f in (
    ("rank", None), ("p", None), ("m", None), ("λ", None), ("IAE [mm·s]", ".1f"), ("ISE [mm²·s]", ".0f"),
    ("SSE [mm]", ".3f"), ("hunting [mm]", ".3f"), ("reversals", None), ("overshoot [mm]", ".1f"),
    ("settling [s]", ".2f"), ("effort [V]", ".1f"),
    ("u/y viol.", None), ("note", None)))
_METRIC_KEYS = ("iae", "ise", "itae", "sse", "hunting", "reversals", "du_violations", "overshoot", "overshoot_pct",
                "settling_time", "effort",
                "u_violations", "y_violations", "solve_time_median", "solve_time_p99")


def _rank_cells(rank: str, row: TrialRow) -> tuple:
    m, s = row.metrics, row.setting
    note = [text for setting, text in ((PAPER_BEST, "paper's best"), (PAPER_WORST, "paper's worst"))
            if s == setting]
    pml = (str(s.p), str(s.m), f"{s.lam:g}") if s is not None else ("PD", "", "")
    if "compensation" in row.label:
        note = [row.label]
    return (rank, *pml, m.iae, m.ise, m.sse, m.hunting, m.reversals, m.overshoot, m.settling_time, m.effort,
            f"{m.u_violations}/{m.y_violations}", ", ".join(note) or (row.label if s is None else ""))


def _default_model(seed: int, Ts: float) -> tuple[StepResponse, float]:
    ident = identify_plant(PneumaticCylinder(CylinderParams()), Ts=Ts, seed=seed)
    return ident.step_response, float(getattr(ident, "fit_percent", math.nan))


def _default_plant_factory() -> Any:
    return PneumaticCylinder(CylinderParams(), x0=0.1)


def run_paper_trials(
    seed: int = 0,
    *,
    model: StepResponse | None = None,
    plant_factory: Callable[[], Any] | None = None,
    reference: StepReference | None = None,
    settings: Sequence[TrialSetting] | None = None,
    Ts: float = 0.01,
    u0: float = 5.0,
    u_min: float = 0.0,
    u_max: float = 10.0,
    pd: PD | None | bool = True,
    preview: bool = False,
    metrics_kwargs: dict[str, Any] | None = None,
    compensation: StickSlipCompensation | None = None,
) -> TrialsResult:
    """Run the paper's twelve trials and rank them by IAE.

    Parameters
    ----------
    seed : int, optional
        Seed of the identification experiment.
    model : StepResponse, optional
        Use this model instead of identifying the bench.
    plant_factory : callable, optional
        Returns a fresh plant for each run; default the bench
        ``PneumaticCylinder(CylinderParams(), x0=0.1)``.
    reference : StepReference, optional
        Default :func:`paper_reference`.
    settings : sequence of TrialSetting, optional
        Default :func:`paper_trials`.
    Ts : float, optional
        Sampling period (s), within :data:`mpc._validation.SAMPLING_PERIOD_RANGE`.
    u0, u_min, u_max : float, optional
        Initial command and command range of the DMC (bench: 5 V neutral, 0-10 V).
    pd : PD, bool or None, optional
        Baseline: ``True`` runs ``PD(kp=0.1, kd=0.002, u0)``, a PD instance runs that one,
        ``False``/``None`` skips it.
    preview : bool, optional
        Pass future setpoints to the DMC (default False: held setpoint, as in the paper).
    metrics_kwargs : dict, optional
        Passed to :meth:`Trajectory.metrics`.
    compensation : StickSlipCompensation or None, optional
        Also run the paper's best DMC and the PD baseline with this compensation
        (:attr:`TrialsResult.compensated`). Default None.

    Returns
    -------
    TrialsResult
    """
    Ts = check_period("Ts", Ts)
    reference = paper_reference() if reference is None else reference
    if hasattr(reference, "duration"):
        check_run_length(reference.duration, Ts, "reference.duration")
    if model is None:
        model, fit = _default_model(seed, Ts)
    else:
        if not isinstance(model, StepResponse):
            raise MPCTypeError(f"model must be a StepResponse, got {type(model).__name__}")
        fit = math.nan
    plant_factory = _default_plant_factory if plant_factory is None else plant_factory
    if not callable(plant_factory):
        raise MPCTypeError("plant_factory must be a callable returning a fresh plant")
    reference = paper_reference() if reference is None else reference
    settings = paper_trials() if settings is None else tuple(settings)
    if not settings:
        raise MPCValueError("settings must hold at least one TrialSetting")
    mk = metrics_kwargs or {}

    rows = []
    for s in settings:
        if not isinstance(s, TrialSetting):
            raise MPCTypeError(f"settings must hold TrialSetting items, got {type(s).__name__}")
        dmc = DMC(model, p=s.p, m=s.m, lam=s.lam, u0=u0, u_min=u_min, u_max=u_max)
        traj = run_closed_loop(dmc, plant_factory(), reference, Ts=Ts, preview=preview, label=f"DMC {s}")
        rows.append(TrialRow(label=f"DMC {s}", setting=s, metrics=traj.metrics(**mk), trajectory=traj))
        logger.info("trial %s: IAE %.1f, SSE %.3f", s, rows[-1].metrics.iae, rows[-1].metrics.sse)
    rows.sort(key=lambda r: (math.isnan(r.metrics.iae), r.metrics.iae))

    baseline = None
    if pd is True:
        pd = PD(kp=PD_BASELINE.kp, kd=PD_BASELINE.kd, u0=u0, u_min=u_min, u_max=u_max, Ts=Ts)
    if isinstance(pd, PD):
        pd.reset()
        traj = run_closed_loop(pd, plant_factory(), reference, Ts=Ts, label=repr(pd))
        baseline = TrialRow(label=repr(pd), setting=None, metrics=traj.metrics(**mk), trajectory=traj)
    elif pd not in (None, False):
        raise MPCTypeError(f"pd must be a PD, True, False or None, got {type(pd).__name__}")
    comp_rows = _compensated_rows(compensation, model, plant_factory, reference, Ts, u0, u_min, u_max, mk)
    return TrialsResult(rows=tuple(rows), baseline=baseline, model=model, fit_percent=fit, compensated=comp_rows,
                        too_short=_too_short(reference, settings, Ts))


def _too_short(reference: Any, settings: Sequence[TrialSetting], Ts: float) -> str:
    """Why ``reference`` is too short to rank ``settings`` (module docstring), or ``""``."""
    durations = getattr(reference, "durations", None)
    if not durations:
        return ""
    need = max(s.p for s in settings) * Ts
    if min(durations) >= need - 1e-12:
        return ""
    return (f"its plateaus of {min(durations):g} s are shorter than the longest prediction horizon "
            f"({max(s.p for s in settings)} samples, {need:g} s; a run of at least {need * len(durations):g} s "
            "is needed)")


def _compensated_rows(comp: Any, model: StepResponse, plant_factory: Callable[[], Any], reference: Any, Ts: float,
                      u0: float, u_min: float, u_max: float, mk: dict[str, Any]) -> tuple[TrialRow, ...]:
    """The paper's best DMC and the PD baseline with the stick-slip compensation ``comp``."""
    if comp is None:
        return ()
    if not isinstance(comp, StickSlipCompensation):
        raise MPCTypeError(f"compensation must be a StickSlipCompensation or None, got {type(comp).__name__}")
    s = PAPER_BEST
    runs = ((f"DMC {s} + compensation", s,
             comp.wrap(DMC(model, p=s.p, m=s.m, lam=s.lam, u0=u0, u_min=u_min, u_max=u_max))),
            ("PD + compensation", None,
             comp.wrap(PD(kp=PD_BASELINE.kp, kd=PD_BASELINE.kd, u0=comp.neutral, u_min=u_min, u_max=u_max, Ts=Ts))))
    out = []
    for label, setting, ctl in runs:
        traj = run_closed_loop(ctl, plant_factory(), reference, Ts=Ts, label=label)
        out.append(TrialRow(label=label, setting=setting, metrics=traj.metrics(**mk), trajectory=traj))
    return tuple(out)


def plot_best_worst(result: TrialsResult, fig: Any = None) -> Any:
    """Figures 7 and 8 of the paper side by side: position and reference of the best and the
    worst run (ranked by IAE), with the PD baseline in the best panel if present.

    Parameters
    ----------
    result : TrialsResult
        Output of :func:`run_paper_trials`; its ``best`` and ``worst`` rows are drawn
        (the same row twice when only one setting was run).
    fig : matplotlib.figure.Figure or None, optional
        Empty figure to draw two side-by-side axes on (position [mm] over time [s]);
        ``None`` (default) creates an 11 x 4.5 inch figure.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    MPCTypeError
        ``result`` is not a :class:`TrialsResult`.
    """
    if not isinstance(result, TrialsResult):
        raise MPCTypeError(f"result must be a TrialsResult, got {type(result).__name__}")
    fig = figure_or_new(fig, (11, 4.5))
    axes = fig.subplots(1, 2, sharey=True)
    for ax, row, name in ((axes[0], result.best, "Best"), (axes[1], result.worst, "Worst")):
        tr = row.trajectory
        ax.plot(tr.t, tr.w, "k--", lw=1, label="reference")
        ax.plot(tr.t, tr.y, lw=1.2, label="DMC")
        if name == "Best" and result.baseline is not None:
            b = result.baseline.trajectory
            ax.plot(b.t, b.y, lw=0.9, alpha=0.7, label="PD")
        s = row.setting
        ax.set_title(f"{name} response (prediction horizon {s.p}, control horizon {s.m}, λ {s.lam:g})"
                     if s is not None else name, fontsize="medium")
        ax.set_xlabel("time [s]")
        ax.legend(loc="best", fontsize="small")
    axes[0].set_ylabel("position [mm]")
    fig.tight_layout()
    return fig
