"""Contour tracking (issue 28): the multivariable DMC with the contour weight against two
independent single-axis DMCs on the two-axis gantry's circle, and one axis on a sine, with
reference preview.

Every controller is the constrained DMC of the same horizons, move weight and limits, and
every one gets the same friction feed-forward from the previewed path
(:class:`mpc.PathFeedforward`: the Coulomb term and the breakaway kick at each previewed
reversal; on the one-axis DMC of the compensated model also the slip brake after it): what
differs between the gantry's controllers is only the model's cross terms and the contour
weight. The models are identified on the simulated benches
(:func:`identification.identify_plant`, seed :attr:`ContourSettings.seed`) seen through the
inverse of their friction band (:class:`mpc.friction.dead_zone_inverse.DeadZoneInverse`, its
amplitude the half-width of the band :func:`identification.estimate_dead_band` measures), so
that the model is the one of the plant the feed-forward compensates. Two one-axis rows keep
the plain identified model for comparison: the Coulomb feed-forward alone, and no
feed-forward. The settings were chosen on the models of seed 0, the figures in
``docs/contour.md`` come from seed 1.

Figures (simulation, not hardware): ``contour_rms`` / ``contour_max`` (distance to the
path) and ``tracking_max`` per axis, all after the first period; the limits are counted as
violations.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from identification import estimate_dead_band, identify_plant
from plant import CylinderParams, PneumaticCylinder, PneumaticGantry, SupplyParams

from ..controllers.constrained_dmc import ConstrainedDMC
from ..constraints import BENCH_CONSTRAINTS, Constraints
from ..loop.multi_axis import MultiAxisTrajectory
from ..controllers.multivariable import IndependentAxes
from ..friction.dead_zone_inverse import DeadZoneInverse, band_half_width
from .contour_nmpc import NMPCSettings, NMPC_ROW, gantry_nmpc, gantry_nmpc_model
from ..friction.path_feedforward import PathFeedforward
from ..loop.paths import CircleReference, SineReference
from ..report import Column, Table, number
from ..step_response import StepResponse
from ..loop.closed_loop import run_closed_loop

__all__ = ["ContourSettings", "ContourModels", "ContourRun", "ContourComparison", "gantry_bench",
           "gantry_constraints", "gantry_controllers", "measured_band", "identify_models", "run_contour_comparison"]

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
        Move weight λ of the gantry's multivariable DMCs.
    lam_independent : float
        Move weight λ of the two independent DMCs (each kind tuned apart, on seed 0).
    lam_axis : float
        Move weight λ of the one-axis DMC.
    contour_weight : float
        κ of the multivariable DMC (:mod:`mpc.contour_error`).
    coulomb : float
        Coulomb feed-forward (V) of every axis (:class:`mpc.PathFeedforward`).
    speed_scale : float
        Path speed (mm/s) at which the Coulomb term reaches ``tanh(1)`` of its amplitude.
    lead : int
        Samples ahead the feed-forward reads the path's direction.
    kick, kick_samples : float, int
        Breakaway pulse (V) at each previewed reversal and its length (samples).
    brake, brake_axis : float
        Largest slip brake after each previewed reversal (V, :class:`mpc.PathFeedforward`) of
        the gantry's controllers and of the one-axis DMC on the compensated model (each
        chosen apart, on seeds 0 and 2); 0: none.
    brake_gain, brake_samples : float, int
        The slip brake's volts per mm/s of measured speed beyond the path's, and how many
        samples after a previewed reversal it may act.
    stick_hold, stick_hold_axis : float
        Least feed-forward (V) in the new direction while the piston stands after a previewed
        reversal (:class:`mpc.PathFeedforward`), of the gantry's controllers and of the one-axis
        DMC on the compensated model; 0: none.
    stick_samples : int
        How many samples after a previewed reversal the stick hold may act.
    lead_offset, lead_offset_axis : float
        Where the Coulomb term reads the path (s beyond ``lead`` samples ahead,
        :class:`mpc.PathFeedforward`), on the gantry and on one axis.
    time_scale : float or None
        The Coulomb term's speed scale is at most the path's acceleration times this (s), so
        it flips over at most this time at any feed rate (:class:`mpc.PathFeedforward`);
        None: ``speed_scale`` alone.
    band : float or None
        Amplitude (V) of the dead-zone inverse the models are identified through; None: the
        half-width of the dead band measured on the cylinder (:func:`measured_band`); 0: the
        plain identification.
    seed : int
        Seed of the identification experiments.
    cycles : int
        Periods per run (the first is left out of the figures).
    """

    p: int = 20
    m: int = 10
    lam: float = 150.0
    lam_independent: float = 200.0
    lam_axis: float = 100.0
    contour_weight: float = 3.0
    coulomb: float = 0.6
    speed_scale: float = 15.0
    lead: int = 1
    kick: float = 0.4
    kick_samples: int = 4
    brake: float = 0.0
    brake_axis: float = 0.1
    brake_gain: float = 0.003
    brake_samples: int = 15
    stick_hold: float = 0.0
    stick_hold_axis: float = 0.68
    stick_samples: int = 12
    lead_offset: float = 0.0
    lead_offset_axis: float = -0.002
    time_scale: float | None = 0.04
    band: float | None = None
    seed: int = 1
    cycles: int = 3


COULOMB_ONLY = {"lam": 300.0, "coulomb": 0.5, "lead": 3}
"""The one-axis row on the plain model with the Coulomb feed-forward alone (chosen on seed 0
before the compensated model: λ of 1-10000, the amplitude of 0.4-0.7 V, lead of 1, 3, 6)."""


@dataclass(frozen=True)
class ContourModels:
    """The models of one identification seed.

    Attributes
    ----------
    gantry, axis : StepResponse
        The gantry's ``(N, 2, 2)`` and the cylinder's step responses, identified through the
        dead-zone inverse of amplitude ``band``.
    axis_plain : StepResponse
        The cylinder's, identified on the bench as it is.
    band : float
        The inverse's amplitude (V).
    """

    gantry: StepResponse
    axis: StepResponse
    axis_plain: StepResponse
    band: float

    def __iter__(self) -> Any:
        """Deprecated: ``gantry, axis = identify_models(seed)`` as when it returned a pair."""
        warnings.warn("unpacking identify_models(...) as (gantry, axis) is deprecated: use its .gantry and "
                      ".axis", DeprecationWarning, stacklevel=2)
        return iter((self.gantry, self.axis))

    @classmethod
    def from_pair(cls, models: Sequence[StepResponse]) -> "ContourModels":
        """Deprecated: a ``(gantry, axis)`` pair of plain models, as ``models=`` took before;
        every row then uses them (no inverse, ``band = 0``).

        Parameters
        ----------
        models : (StepResponse, StepResponse)
            The gantry's and the cylinder's models.
        """
        warnings.warn("models=(gantry, axis) is deprecated: pass a ContourModels (identify_models)",
                      DeprecationWarning, stacklevel=3)
        gantry, axis = models
        return cls(gantry, axis, axis, 0.0)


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


def measured_band() -> float:
    """Half-width (V) of the dead band :func:`identification.estimate_dead_band` measures on the
    default cylinder (slow ramps at several positions; no seed). Both gantry axes have the
    cylinder's friction, bore and valves, hence its band ``F_s/(2·b·A)``."""
    db = estimate_dead_band(PneumaticCylinder(CylinderParams()))
    return band_half_width(db.lower, db.upper, db.neutral)


def identify_models(seed: int, band: float | None = None) -> ContourModels:
    """The gantry's multivariable step response and the single cylinder's, identified on the
    simulated benches through the dead-zone inverse, and the cylinder's plain one, with
    experiments of seed ``seed``.

    Parameters
    ----------
    seed : int
        Seed of the estimation experiments (validation: ``seed + 1``).
    band : float or None, optional
        The inverse's amplitude (V); default :func:`measured_band`.
    """
    amp = measured_band() if band is None else float(band)
    gantry = identify_plant(DeadZoneInverse(gantry_bench(), amp), Ts=0.01, seed=seed).step_response
    axis = identify_plant(DeadZoneInverse(PneumaticCylinder(CylinderParams()), amp), Ts=0.01, seed=seed).step_response
    plain = identify_plant(PneumaticCylinder(CylinderParams()), Ts=0.01, seed=seed).step_response
    return ContourModels(gantry, axis, plain, amp)


def _feedforward(controller: Any, s: ContourSettings, nu: int = 1, axis: bool = False) -> PathFeedforward:
    """The settings' feed-forward around ``controller``: the gantry's slip brake, stick hold and
    lead offset, or with ``axis`` the one-axis DMC's."""
    brake, hold, offset = ((s.brake_axis, s.stick_hold_axis, s.lead_offset_axis) if axis
                           else (s.brake, s.stick_hold, s.lead_offset))
    return PathFeedforward(controller, [s.coulomb] * nu, speed_scale=s.speed_scale, lead=s.lead, kick=[s.kick] * nu,
                           kick_samples=s.kick_samples, time_scale=s.time_scale, brake=[brake] * nu,
                           brake_gain=s.brake_gain, brake_samples=s.brake_samples, stick_hold=[hold] * nu,
                           stick_samples=s.stick_samples, lead_offset=offset)


def gantry_controllers(sr: StepResponse, s: ContourSettings) -> dict[str, Callable[[], Any]]:
    """The gantry's controllers on the model ``sr``, by name: each a factory of a fresh one.

    Parameters
    ----------
    sr : StepResponse
        The gantry's ``(N, 2, 2)`` model.
    s : ContourSettings
        Horizons, move weights, contour weight and feed-forward.
    """
    c = gantry_constraints()

    def mimo(kappa: float) -> Any:
        return _feedforward(ConstrainedDMC(sr, p=s.p, m=s.m, lam=s.lam, constraints=c, u0=[5.0, 5.0],
                                           contour_weight=kappa), s, nu=2)

    def independent() -> Any:
        return IndependentAxes([_feedforward(ConstrainedDMC(sr.siso(i, i), p=s.p, m=s.m, lam=s.lam_independent,
                                                            constraints=BENCH_CONSTRAINTS, u0=5.0), s)
                                for i in range(2)])

    return {MULTIVARIABLE: lambda: mimo(s.contour_weight), MULTIVARIABLE_PLAIN: lambda: mimo(1.0),
            INDEPENDENT: independent}


AXIS_COMPENSATED = "DMC, compensated model, friction feed-forward"
"""Name of the one-axis DMC on the model identified through the dead-zone inverse, with the
Coulomb feed-forward, the breakaway kick and the slip brake."""
AXIS_COULOMB = "DMC with preview and path feed-forward"
"""Name of the one-axis DMC on the plain model with the Coulomb feed-forward alone."""
AXIS_PLAIN = "DMC with preview"
"""Name of the one-axis DMC on the plain model without feed-forward."""


def _one_axis_controllers(models: ContourModels, s: ContourSettings) -> dict[str, Callable[[], Any]]:
    def dmc(sr: StepResponse, lam: float) -> Any:
        return ConstrainedDMC(sr, p=s.p, m=s.m, lam=lam, constraints=BENCH_CONSTRAINTS, u0=5.0)

    def coulomb_only() -> Any:
        return PathFeedforward(dmc(models.axis_plain, COULOMB_ONLY["lam"]), COULOMB_ONLY["coulomb"],
                               lead=int(COULOMB_ONLY["lead"]))

    return {AXIS_COMPENSATED: lambda: _feedforward(dmc(models.axis, s.lam_axis), s, axis=True),
            AXIS_COULOMB: coulomb_only,
            AXIS_PLAIN: lambda: dmc(models.axis_plain, COULOMB_ONLY["lam"])}


def run_contour_comparison(settings: ContourSettings = ContourSettings(), circle_frequencies: Sequence[float] = (0.5,),
                           sine_frequencies: Sequence[float] = (0.5, 1.0),
                           models: ContourModels | Sequence[StepResponse] | None = None,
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
    models : ContourModels or None, optional
        The models; default :func:`identify_models` of ``settings.seed`` and ``settings.band``.
        A ``(gantry, axis)`` pair (deprecated) is taken as plain models for every row.
    nmpc : NMPCSettings or None, optional
        Also run the CasADi NMPC of the gantry (:mod:`mpc.experiments.contour_nmpc`) on every
        circle; default None (it is slow to build: its solver compiles on the first run).
    """
    if models is None:
        models = identify_models(settings.seed, settings.band)
    elif not isinstance(models, ContourModels):
        models = ContourModels.from_pair(models)
    runs, nmpc_model = [], None
    for f in circle_frequencies:
        ref = CircleReference(center=GANTRY_CENTER, diameter=100.0, period=1.0 / f, cycles=settings.cycles)
        for name, make in gantry_controllers(models.gantry, settings).items():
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
        for name, make in _one_axis_controllers(models, settings).items():
            runs.append(ContourRun("one axis", name, f, run_closed_loop(make(), PneumaticCylinder(CylinderParams(), x0=0.25), ref1)))
    return ContourComparison(tuple(runs), settings)
