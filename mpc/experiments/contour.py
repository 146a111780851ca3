"""Contour tracking (issue 28): the multivariable DMC with the contour weight against two
independent single-axis DMCs on the two-axis gantry's circle, and one axis on a sine, with
reference preview.

Every controller is the constrained DMC of the same horizons, move weight and limits, and
every one gets the same Coulomb feed-forward from the previewed path
(:class:`mpc.PathFeedforward`): what differs between the gantry's controllers is only the
model's cross terms and the contour weight. The models are identified on the simulated
benches (:func:`identification.identify_plant`, seed :attr:`ContourSettings.seed`); the
settings were chosen on the models of seed 0, the figures in ``docs/contour.md`` come from
seed 1.

Figures (simulation, not hardware): ``contour_rms`` / ``contour_max`` (distance to the
path) and ``tracking_max`` per axis, all after the first period; the limits are counted as
violations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from identification import identify_plant
from plant import CylinderParams, PneumaticCylinder, PneumaticGantry, SupplyParams

from ..controllers.constrained_dmc import ConstrainedDMC
from ..constraints import BENCH_CONSTRAINTS, Constraints
from ..loop.multi_axis import MultiAxisTrajectory
from ..controllers.multivariable import IndependentAxes
from .contour_nmpc import NMPCSettings, NMPC_ROW, gantry_nmpc, gantry_nmpc_model
from ..friction.path_feedforward import PathFeedforward
from ..loop.paths import CircleReference, SineReference
from ..report import Column, Table, number
from ..step_response import StepResponse
from ..loop.closed_loop import run_closed_loop

__all__ = ["ContourSettings", "ContourRun", "ContourComparison", "gantry_bench", "gantry_constraints",
           "identify_models", "run_contour_comparison"]

GANTRY_CENTER = (250.0, 250.0)
"""Centre of the circle and of the sine (mm): the middle of both strokes."""


def gantry_bench() -> PneumaticGantry:
    """The issue's gantry: X (the default cylinder) carries Y (a 1 kg carriage), one supply."""
    return PneumaticGantry([CylinderParams(), CylinderParams(M=1.0)], carried_by=[None, 0], supply=SupplyParams())


def gantry_constraints() -> Constraints:
    """The bench's limits on both axes: 0-10 V, 0.5 V per sample, 0-500 mm."""
    return Constraints(u_min=[0, 0], u_max=[10, 10], du_max=[0.5, 0.5], y_min=[0, 0], y_max=[500, 500])


@dataclass(frozen=True)
class ContourSettings:
    """The controllers' settings (chosen on the models of seed 0).

    Attributes
    ----------
    p, m : int
        Prediction and control horizons (m per input).
    lam : float
        Move weight λ of the gantry's controllers (every one: chosen as the best of
        150-3000 for both the independent DMCs and the multivariable DMC on seed 0).
    lam_axis : float
        Move weight λ of the one-axis DMC.
    contour_weight : float
        κ of the multivariable DMC (:mod:`mpc.controllers.multivariable.contour`).
    coulomb : float
        Coulomb feed-forward (V) of every axis (:class:`mpc.PathFeedforward`).
    lead : int
        Samples ahead the feed-forward reads the path's direction.
    seed : int
        Seed of the identification experiments.
    cycles : int
        Periods per run (the first is left out of the figures).
    """

    p: int = 20
    m: int = 10
    lam: float = 600.0
    lam_axis: float = 300.0
    contour_weight: float = 3.0
    coulomb: float = 0.5
    lead: int = 3
    seed: int = 1
    cycles: int = 3


@dataclass(frozen=True)
class ContourRun:
    """One closed-loop run of the comparison.

    Attributes
    ----------
    bench : str
        ``"gantry"`` or ``"one axis"``.
    controller : str
        Which controller.
    frequency : float
        The path's frequency (Hz).
    trajectory : object
        The run (:class:`~mpc.loop.multi_axis.MultiAxisTrajectory` or a one-axis trajectory).
    """

    bench: str
    controller: str
    frequency: float
    trajectory: Any = field(repr=False)

    @property
    def metrics(self) -> Any:
        """The run's figures (the limits of the bench)."""
        return self.trajectory.metrics()


@dataclass(frozen=True)
class ContourComparison:
    """The runs of :func:`run_contour_comparison` and their table and figures.

    Attributes
    ----------
    runs : tuple of ContourRun
        Gantry runs first, then the one-axis runs.
    settings : ContourSettings
        The settings used.
    """

    runs: tuple[ContourRun, ...]
    settings: ContourSettings

    def table(self) -> Table:
        """Figures per run (mm, after the first period; violations counted)."""
        cols = [Column("bench"), Column("controller"), Column("f [Hz]", number(".2f"), "frequency_hz"),
                Column("contour RMS [mm]", number(".3f"), "contour_rms_mm"),
                Column("contour max [mm]", number(".3f"), "contour_max_mm"),
                Column("tracking max per axis [mm]", lambda v: " / ".join(f"{x:.3f}" for x in v), "tracking_max_mm",
                       lambda v: ";".join(repr(float(x)) for x in v)),
                Column("limit violations", csv_header="violations"), Column("fallbacks")]
        rows = []
        for r in self.runs:
            m = r.metrics
            rows.append([r.bench, r.controller, r.frequency, m.contour_rms, m.contour_max, m.tracking_max,
                         m.u_violations + m.du_violations + m.y_violations, m.fallbacks])
        return Table(cols, rows)

    def gantry(self) -> list[ContourRun]:
        """The gantry's runs."""
        return [r for r in self.runs if r.bench == "gantry"]

    def reduction(self, frequency: float) -> float:
        """How much lower the multivariable DMC's max contour error is than the independent
        DMCs' at ``frequency`` (fraction; NaN if either run is missing).

        Parameters
        ----------
        frequency : float
            The circle's frequency (Hz).
        """
        by = {r.controller: r.metrics.contour_max for r in self.gantry() if r.frequency == frequency}
        mv, ind = by.get(MULTIVARIABLE), by.get(INDEPENDENT)
        return math.nan if mv is None or ind is None else 1.0 - mv / ind

    def plot(self, fig: Any, frequency: float) -> Any:
        """The gantry at ``frequency``: the path and the positions, the contour error along
        time and the commands, one column per controller.

        Parameters
        ----------
        fig : matplotlib.figure.Figure
            An empty figure.
        frequency : float
            The circle's frequency (Hz).
        """
        runs = [r for r in self.gantry() if r.frequency == frequency]
        axes = fig.subplots(3, len(runs), squeeze=False)
        for col, r in enumerate(runs):
            tr: MultiAxisTrajectory = r.trajectory
            late = tr.t >= tr.transient
            ax = axes[0, col]
            ax.plot(tr.w[:, 0], tr.w[:, 1], "k--", lw=0.8, label="path")
            ax.plot(tr.y[late, 0], tr.y[late, 1], lw=1.0, label="position")
            ax.set_aspect("equal")
            ax.set_title(f"{r.controller} ({frequency:g} Hz)", fontsize="small")
            ax.set_xlabel("x [mm]")
            ax.set_ylabel("y [mm]")
            axes[1, col].plot(tr.t, tr.contour, lw=0.8)
            axes[1, col].axvline(tr.transient, color="0.6", lw=0.6)
            axes[1, col].set_ylabel("contour error [mm]")
            axes[1, col].set_ylim(0.0, max(1e-3, 1.2 * float(np.max(tr.contour[late]))))
            axes[2, col].plot(tr.t, tr.u[:, 0], lw=0.8, label="u_x")
            axes[2, col].plot(tr.t, tr.u[:, 1], lw=0.8, label="u_y")
            axes[2, col].set_ylabel("command [V]")
            axes[2, col].set_xlabel("time [s]")
            axes[2, col].legend(fontsize="x-small")
        fig.tight_layout()
        return fig


MULTIVARIABLE = "multivariable DMC, contour weight"
"""Name of the multivariable DMC with the contour weight in the table."""
INDEPENDENT = "two independent DMCs"
"""Name of the two single-axis DMCs."""
MULTIVARIABLE_PLAIN = "multivariable DMC, no contour weight"
"""Name of the multivariable DMC with κ = 1 (the cross terms alone)."""


def identify_models(seed: int) -> tuple[StepResponse, StepResponse]:
    """The gantry's multivariable step response and the single cylinder's, identified on the
    simulated benches with experiments of seed ``seed``.

    Parameters
    ----------
    seed : int
        Seed of the estimation experiments (validation: ``seed + 1``).
    """
    gantry = identify_plant(gantry_bench(), Ts=0.01, seed=seed).step_response
    axis = identify_plant(PneumaticCylinder(CylinderParams()), Ts=0.01, seed=seed).step_response
    return gantry, axis


def _gantry_controllers(sr: StepResponse, s: ContourSettings) -> dict[str, Callable[[], Any]]:
    c = gantry_constraints()

    def mimo(kappa: float) -> Any:
        return PathFeedforward(ConstrainedDMC(sr, p=s.p, m=s.m, lam=s.lam, constraints=c, u0=[5.0, 5.0],
                                              contour_weight=kappa), [s.coulomb] * 2, lead=s.lead)

    def independent() -> Any:
        return IndependentAxes([PathFeedforward(ConstrainedDMC(sr.siso(i, i), p=s.p, m=s.m, lam=s.lam,
                                                               constraints=BENCH_CONSTRAINTS, u0=5.0),
                                                s.coulomb, lead=s.lead) for i in range(2)])

    return {MULTIVARIABLE: lambda: mimo(s.contour_weight), MULTIVARIABLE_PLAIN: lambda: mimo(1.0),
            INDEPENDENT: independent}


def _one_axis_controllers(sr: StepResponse, s: ContourSettings) -> dict[str, Callable[[], Any]]:
    def dmc() -> Any:
        return ConstrainedDMC(sr, p=s.p, m=s.m, lam=s.lam_axis, constraints=BENCH_CONSTRAINTS, u0=5.0)

    return {"DMC with preview and path feed-forward": lambda: PathFeedforward(dmc(), s.coulomb, lead=s.lead),
            "DMC with preview": dmc}


def run_contour_comparison(settings: ContourSettings = ContourSettings(), circle_frequencies: Sequence[float] = (0.5,),
                           sine_frequencies: Sequence[float] = (0.5, 1.0),
                           models: tuple[StepResponse, StepResponse] | None = None,
                           nmpc: NMPCSettings | None = None) -> ContourComparison:
    """The comparison of the module docstring.

    Parameters
    ----------
    settings : ContourSettings, optional
        Controllers, identification seed and run length.
    circle_frequencies : sequence of float, optional
        Frequencies of the 100 mm circle on the gantry (Hz); default 0.5 (about 157 mm/s).
    sine_frequencies : sequence of float, optional
        Frequencies of the 60 mm sine on one axis (Hz); default 0.5 and 1.
    models : (StepResponse, StepResponse) or None, optional
        The gantry's and the cylinder's models; default :func:`identify_models` of
        ``settings.seed``.
    nmpc : NMPCSettings or None, optional
        Also run the CasADi NMPC of the gantry (:mod:`mpc.experiments.contour_nmpc`) on every
        circle; default None (it is slow to build: its solver compiles on the first run).
    """
    sr_gantry, sr_axis = identify_models(settings.seed) if models is None else models
    runs, nmpc_model = [], None
    for f in circle_frequencies:
        ref = CircleReference(center=GANTRY_CENTER, diameter=100.0, period=1.0 / f, cycles=settings.cycles)
        for name, make in _gantry_controllers(sr_gantry, settings).items():
            bench = gantry_bench()
            bench.reset(np.array([0.30, 0.25]))          # on the circle, at the path's start point
            runs.append(ContourRun("gantry", name, f, run_closed_loop(make(), bench, ref)))
        if nmpc is not None:
            bench = gantry_bench()
            bench.reset(np.array([0.30, 0.25]))
            nmpc_model = gantry_nmpc_model(bench) if nmpc_model is None else nmpc_model   # one model, every circle
            ctl = gantry_nmpc(bench, nmpc_model, gantry_constraints(), nmpc)
            runs.append(ContourRun("gantry", NMPC_ROW, f, run_closed_loop(ctl, bench, ref)))
    for f in sine_frequencies:
        ref1 = SineReference(center=GANTRY_CENTER[0], amplitude=60.0, period=1.0 / f, cycles=settings.cycles)
        for name, make in _one_axis_controllers(sr_axis, settings).items():
            runs.append(ContourRun("one axis", name, f, run_closed_loop(make(), PneumaticCylinder(CylinderParams(), x0=0.25), ref1)))
    return ContourComparison(tuple(runs), settings)
