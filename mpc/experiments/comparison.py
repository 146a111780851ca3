"""All controllers on the same bench, reference and limits.

:func:`compare_controllers` identifies the simulated bench (``identification.identify_plant``,
imported lazily) and runs, each against a fresh :class:`plant.PneumaticCylinder` from the
same start on :func:`mpc.paper_reference`:

* **PD** — the paper's earlier baseline, ``PD(kp=0.1, kd=0.002)``, clipped to 0-10 V;
* **paper DMC** — eq 21 on the identified step response, p = 20, m = 20, λ = 80, the move
  clipped to 0-10 V (as the DAQ saturates);
* **constrained DMC** — the dense QP with :data:`mpc.BENCH_CONSTRAINTS` (OSQP);
* **NMPC, state feedback** — :class:`mpc.nmpc.NonlinearMPC` on the simulator's true state;
* **NMPC, EKF** — the same NMPC on the :class:`mpc.nmpc.ExtendedKalmanFilter` estimate
  from the measured position only.

Both NMPCs are offset-free by default (``offset_free=True``): an EKF with a random-walk
force-disturbance state (``disturbance_std``) estimates what the smooth model misses (the
stiction above all) and the NMPC holds the estimate over its horizon, as DMC's constant
disturbance (paper eq 13). For state feedback the filter runs on the simulator's full state
and only its disturbance estimate is used (:class:`mpc.nmpc.StateFeedback`).
The integral action removes the nominal NMPC's steady-state bias at a price: against the
stiction it produces a stick-slip hunting (at each level the NMPC sticks, the estimate ramps
until breakaway, the piston slips past), a larger command effort, and on steps where the
nominal NMPC happens to stop close to the setpoint a larger error than the nominal one.

The table reports tracking metrics (:meth:`mpc.Trajectory.metrics`), violations of the
bench limits (command outside 0-10 V, slew above 0.5 V/sample, stroke outside 0-500 mm),
the per-step controller time (median and p99, as timed by :func:`mpc.run_closed_loop`:
for the NMPC it includes reading the state or running the EKF) and the NMPC fallbacks.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from identification import estimate_dead_band, identify_plant
from plant import CylinderParams, PneumaticCylinder

from .._validation import check_period, check_positive, check_positive_int, check_run_length
from ..loop.closed_loop import Trajectory, run_closed_loop
from ..constraints import BENCH_CONSTRAINTS, Constraints
from ..errors import MPCTypeError
from ..friction import StickSlipCompensation
from ..nmpc import ExtendedKalmanFilter, NonlinearMPC, StateFeedback
from ..nmpc.model import SmoothCylinderModel
from ..loop.presets import PAPER_TUNING, PD_BASELINE, make_controller
from ..loop.reference import paper_reference
from ..report import Column, Table, figure_or_new, number, position_command_axes
from ..step_response import StepResponse
from . import estimation
from ._progress import ProgressCallback, progress_counter

__all__ = ["ComparisonRow", "ComparisonResult", "compare_controllers"]

#: Names that moved to :mod:`mpc.experiments.estimation` (issue 27): still importable from
#: here for one release, with a DeprecationWarning.
_MOVED = {"EKFConvergence", "ekf_convergence"}


def __getattr__(name: str) -> Any:
    if name in _MOVED:
        warnings.warn(f"mpc.experiments.comparison.{name} moved to mpc.experiments.estimation.{name}",
                      DeprecationWarning, stacklevel=2)
        return getattr(estimation, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@dataclass(frozen=True)
class ComparisonRow:
    """One controller's figures on the comparison run.

    Attributes
    ----------
    name : str
        Controller label.
    iae, ise : float
        Integrals of ``|e|`` (mm·s) and ``e²`` (mm²·s) over the run.
    sse : float
        Steady-state error in mm: the largest, over the reference's plateaus, of the mean
        ``|e|`` over the last 0.5 s of the plateau.
    overshoot : float
        Largest overshoot past a new setpoint, in mm.
    settling_time : float
        Longest settling time over the setpoint changes, in s.
    effort : float
        ``Σ|Δu|`` in V.
    u_violations, du_violations, y_violations : int
        Samples breaking the command, slew and stroke limits.
    step_median_ms, step_p99_ms : float
        Median and 99th percentile of the controller's time per step, in ms.
    fallbacks : int
        Steps where the controller applied its fallback move.
    hunting : float
        Worst plateau's peak-to-peak position over its settle window, in mm
        (:attr:`mpc.Metrics.hunting`).
    reversals : int
        Worst plateau's sign changes of the command's moves above 10 mV in that window.
    """

    name: str
    iae: float
    ise: float
    sse: float
    overshoot: float
    settling_time: float
    effort: float
    u_violations: int
    du_violations: int
    y_violations: int
    step_median_ms: float
    step_p99_ms: float
    fallbacks: int
    hunting: float = math.nan
    reversals: int = 0


_FIELDS = ("name", "iae", "ise", "sse", "hunting", "reversals", "overshoot", "settling_time", "effort",
           "u_violations", "du_violations", "y_violations", "step_median_ms", "step_p99_ms", "fallbacks")
_COLUMNS = tuple(
    Column(head, fmt, csv_header="controller" if f == "name" else f)
    for f, head, fmt in zip(_FIELDS, (
        "controller", "IAE mm·s", "ISE mm²·s", "SSE mm", "hunting mm", "reversals", "overshoot mm", "settling s",
        "effort V", "u viol.", "Δu viol.", "y viol.", "step median ms", "step p99 ms", "fallbacks"), (
        None, ".1f", ".0f", number(".2f"), number(".3f"), "d", ".1f", ".2f", ".1f", "d", "d", "d", ".3f", ".3f",
        "d")))
_TEXT_COLUMNS = (
    Column("controller"), Column("IAE", number(".1f")), Column("SSE", number(".3f")),
    Column("hunt", number(".3f")), Column("rev.", number("d")),
    Column("overshoot", number(".1f")), Column("settling", number(".2f")), Column("effort", number(".1f")),
    Column("u/Δu/y viol."), Column("med ms", number(".3f")), Column("p99 ms", number(".3f")),
    Column("fallbacks", number("d")))


@dataclass(frozen=True)
class ComparisonResult:
    """Result of :func:`compare_controllers`.

    Attributes
    ----------
    rows : tuple of ComparisonRow
        One per controller, in the order of the module docstring.
    trajectories : tuple of Trajectory
        The closed-loop runs behind the rows.
    constraints : Constraints
        The limits the violations are counted against.
    fit_percent : float
        Validation fit of the identified model used by the DMCs (NaN if given).
    seed, duration : int, float
        Identification seed and run length (s).
    """

    rows: tuple[ComparisonRow, ...]
    trajectories: tuple[Trajectory, ...]
    constraints: Constraints
    fit_percent: float
    seed: int
    duration: float

    def table(self) -> Table:
        """The rows as a :class:`~mpc.report.Table` (Markdown headers with units, CSV headers
        the :class:`ComparisonRow` field names, values at full precision in CSV)."""
        return Table(_COLUMNS, [tuple(getattr(r, f) for f in _FIELDS) for r in self.rows])

    def to_markdown(self) -> str:
        """The table as GitHub Markdown."""
        return self.table().to_markdown()

    def to_text(self) -> str:
        """A compact table for the terminal (violations as u/Δu/y, NaN as n/a, inf as ∞)."""
        rows = [(r.name, r.iae, r.sse, r.hunting, r.reversals, r.overshoot, r.settling_time, r.effort,
                 f"{r.u_violations}/{r.du_violations}/{r.y_violations}", r.step_median_ms,
                 r.step_p99_ms, r.fallbacks) for r in self.rows]
        return Table(_TEXT_COLUMNS, rows).to_text()

    def plot(self, fig: Any = None) -> Any:
        """Positions over the reference and commands of all controllers.

        Parameters
        ----------
        fig : matplotlib.figure.Figure or None, optional
            Empty figure to draw on; ``None`` (default) creates a 10 x 7 inch one.

        Returns
        -------
        matplotlib.figure.Figure
        """
        fig = figure_or_new(fig, (10, 7))
        ax_y, ax_u = position_command_axes(fig)
        t0 = self.trajectories[0]
        ax_y.plot(t0.t, t0.w, "k--", lw=1, label="reference")
        for r, tr in zip(self.rows, self.trajectories):
            ax_y.plot(tr.t, tr.y, lw=1.1, label=r.name)
            ax_u.plot(tr.t, tr.u, lw=0.8, label=r.name)
        c = self.constraints
        for v in (c.u_min, c.u_max):
            if math.isfinite(v):
                ax_u.axhline(v, color="0.5", lw=0.6, ls=":")
        ax_y.legend(loc="best", fontsize="small")
        ax_y.set_title(f"PD, DMC, constrained DMC and NMPC on the simulated bench (seed {self.seed})")
        fig.tight_layout()
        return fig


def _row(name: str, tr: Trajectory, c: Constraints, fallbacks: int) -> ComparisonRow:
    m = tr.metrics(u_limits=(c.u_min, c.u_max), du_limits=(c.du_min, c.du_max), y_limits=(c.y_min, c.y_max))
    st = np.asarray(tr.solve_time)
    return ComparisonRow(
        name=name, iae=m.iae, ise=m.ise, sse=m.sse, overshoot=m.overshoot,
        settling_time=m.settling_time, effort=m.effort, u_violations=m.u_violations,
        du_violations=m.du_violations, y_violations=m.y_violations,
        step_median_ms=float(np.median(st)) * 1e3, step_p99_ms=float(np.percentile(st, 99)) * 1e3,
        fallbacks=int(fallbacks), hunting=m.hunting, reversals=m.reversals)


def compare_controllers(
    seed: int = 0,
    duration: float | None = None,
    *,
    Ts: float = 0.01,
    model: StepResponse | None = None,
    params: Any = None,
    constraints: Constraints = BENCH_CONSTRAINTS,
    x0: float = 0.1,
    horizon: int = 20,
    nmpc_solver: str = "rti",
    jit: bool = False,
    include_ekf: bool = True,
    preview: bool = False,
    reference: Any = None,
    offset_free: bool = True,
    disturbance_std: float = 10.0,
    progress: ProgressCallback | None = None,
    y_margin: Any = None,
    compensation: bool = False,
) -> ComparisonResult:
    """Run PD, paper DMC, constrained DMC and NMPC (state feedback, EKF) on one bench.

    Parameters
    ----------
    seed : int, optional
        Seed of the identification experiment (``identify_plant``). Default 0.
    duration : float, optional
        Run length in s; default the whole reference (15 s for ``paper_reference()``).
    Ts : float, optional
        Sampling period, s, within :data:`mpc._validation.SAMPLING_PERIOD_RANGE`. Default 0.01.
    model : StepResponse, optional
        Step response for the DMCs; default identified from the bench with ``seed``.
    params : plant.CylinderParams, optional
        Bench parameters (default ``CylinderParams()``); the NMPC and EKF use the same.
    constraints : Constraints, optional
        Limits of the constrained DMC and NMPC and of the violation counts.
        Default :data:`mpc.BENCH_CONSTRAINTS`.
    x0 : float, optional
        Initial position of every run, m. Default 0.1 (the reference starts at 100 mm).
    horizon : int, optional
        NMPC horizon (samples). Default 20.
    nmpc_solver : str, optional
        ``NonlinearMPC`` solver. Default ``"rti"`` (the one that meets Ts, see
        benchmarks/bench_nmpc.py).
    jit : bool, optional
        JIT-compile the NMPC (a C build of some seconds per NMPC). Default False.
    include_ekf : bool, optional
        Also run the NMPC on the EKF estimate. Default True.
    preview : bool, optional
        Pass future setpoints to the predictive controllers (``run_closed_loop``). Default
        False: the setpoint is held over the horizon, as in the paper.
    reference : callable, optional
        Default :func:`mpc.paper_reference`.
    offset_free : bool, optional
        Estimate a force disturbance for the NMPCs (module docstring). Default True;
        False runs them on the nominal model.
    disturbance_std : float, optional
        Random-walk std of that disturbance per sample, N, > 0. Default 10.
    progress : callable, optional
        ``progress(done, total)`` after each closed loop (4, or 5 with ``include_ekf``; 4 more
        with ``compensation``; :mod:`mpc.experiments._progress`). Default None.
    y_margin : float, array_like or None, optional
        Stroke margins (mm per prediction step) of the constrained DMC against model
        mismatch, e.g. ``IdentificationResult.prediction_margins(20)``. Default None.
    compensation : bool, optional
        Also run PD, the paper DMC, the constrained DMC and the NMPC (its default EKF) with a
        :class:`mpc.StickSlipCompensation` on the dead band measured on a fresh bench by
        :func:`identification.estimate_dead_band` (seed ``seed``), wrapped around each
        (``band.wrap(controller)``), appended as four more rows. Default False.

    Returns
    -------
    ComparisonResult
    """


    seed = check_positive_int("seed", seed, minimum=0)
    Ts = check_period("Ts", Ts)
    if duration is not None:
        check_run_length(duration, Ts)
        duration = float(duration)
    if not isinstance(constraints, Constraints):
        raise MPCTypeError(f"constraints must be a Constraints, got {type(constraints).__name__}")
    if not isinstance(offset_free, bool):
        raise MPCTypeError(f"offset_free must be a bool, got {type(offset_free).__name__}")
    disturbance_std = check_positive("disturbance_std", disturbance_std, unit="N")
    params = CylinderParams() if params is None else params
    ref = paper_reference() if reference is None else reference
    fit = math.nan
    if model is None:

        ident = identify_plant(PneumaticCylinder(params), Ts=Ts, seed=seed)
        model, fit = ident.step_response, float(getattr(ident, "fit_percent", math.nan))
    if not isinstance(model, StepResponse):
        raise MPCTypeError(f"model must be a StepResponse, got {type(model).__name__}")
    c = constraints
    dur = duration if duration is not None else float(getattr(ref, "duration"))

    def bench() -> Any:
        return PneumaticCylinder(params, x0=x0)

    runs: list[tuple[str, Trajectory, int]] = []
    if not isinstance(compensation, bool):
        raise MPCTypeError(f"compensation must be a bool, got {type(compensation).__name__}")
    tick = progress_counter(progress, (5 if include_ekf else 4) + (4 if compensation else 0))

    def run(name: str, ctl: Any, plant: Any, fallbacks: Any = None) -> None:
        tr = run_closed_loop(ctl, plant, ref, Ts=Ts, duration=dur, preview=preview, label=name)
        runs.append((name, tr, 0 if fallbacks is None else fallbacks()))
        tick()

    volts = f"{c.u_min:g}-{c.u_max:g} V"
    run(f"PD (kp={PD_BASELINE.kp:g}, kd={PD_BASELINE.kd:g})", make_controller("pd", constraints=c, Ts=Ts), bench())
    run(f"paper DMC (p=m={PAPER_TUNING.p}, λ={PAPER_TUNING.lam:g}, clip {volts})",
        make_controller("dmc", model, constraints=c), bench())
    cdmc = make_controller("cdmc", model, constraints=c, y_margin=y_margin)
    run("constrained DMC (OSQP)", cdmc, bench(), lambda: int(cdmc.fallback_count))

    smooth = SmoothCylinderModel(params)
    d_std = disturbance_std if offset_free else None
    plant = bench()
    dist_filter = ExtendedKalmanFilter(params, model=smooth, disturbance_std=d_std) if offset_free else None
    nm = NonlinearMPC(params, horizon=horizon, Ts=Ts, constraints=c, solver=nmpc_solver, jit=jit,
                      model=smooth, estimator=StateFeedback(plant, dist_filter))
    run(f"NMPC {nmpc_solver}, state feedback", nm, plant, lambda: nm.counters.failures)
    if include_ekf:
        ekf = ExtendedKalmanFilter(params, model=smooth, disturbance_std=d_std)
        nm2 = NonlinearMPC(params, horizon=horizon, Ts=Ts, constraints=c, solver=nmpc_solver,
                           jit=jit, model=smooth, estimator=ekf)
        run(f"NMPC {nmpc_solver}, EKF (position only)", nm2, bench(), lambda: nm2.counters.failures)
    if compensation:
        comp = StickSlipCompensation(estimate_dead_band(bench(), Ts=Ts, seed=seed))
        run("PD + stick-slip compensation",
            comp.wrap(make_controller("pd", constraints=c, Ts=Ts, u0=comp.neutral)), bench())
        run("paper DMC + stick-slip compensation", comp.wrap(make_controller("dmc", model, constraints=c)), bench())
        cdmc2 = comp.wrap(make_controller("cdmc", model, constraints=c))
        run("constrained DMC + stick-slip compensation", cdmc2, bench(), lambda: int(cdmc2.fallback_count))
        nm3 = NonlinearMPC(params, horizon=horizon, Ts=Ts, constraints=c, solver=nmpc_solver, jit=jit,
                           model=smooth)
        run(f"NMPC {nmpc_solver}, EKF + stick-slip compensation", comp.wrap(nm3), bench(),
            lambda: nm3.counters.failures)
    return ComparisonResult(
        rows=tuple(_row(n, tr, c, fb) for n, tr, fb in runs),
        trajectories=tuple(tr for _, tr, _ in runs),
        constraints=c, fit_percent=fit, seed=seed, duration=dur)
