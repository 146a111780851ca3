"""The closed loop: any controller with ``step(y, w) -> u`` against any plant with
``step(u, Ts) -> y`` (the plant protocol of ``shared/design.md``).

Sample ``k`` (time ``t_k = k·Ts``) runs in this order:

1. the measurement ``y_k`` is at hand (for ``k = 0`` see *Initial measurement* below);
2. the setpoint ``w_k = reference(t_k)`` is read (with ``preview``: the window
   ``reference(t_{k+1}), ..., reference(t_{k+p})`` is passed to the controller);
3. ``u_k = controller.step(y_k, w_k)`` is timed (``solve_time``);
4. ``y_{k+1} = plant.step(u_k, Ts)`` holds ``u_k`` for one period and returns the next
   measurement.

The trajectory records ``(t_k, y_k, u_k, w_k)`` for ``k = 0 .. n-1``.

Initial measurement: ``y0`` if given; otherwise ``plant.measure()`` if the plant has it,
otherwise its ``position_mm`` attribute; otherwise one sample is spent holding the initial
command, ``y_0 = plant.step(u_init, Ts)`` (that sample happens before ``t = 0``).

Bad samples: every measurement goes through a :class:`~mpc.plausibility.MeasurementGuard`
before step 3, with the controller's rule (:func:`mpc.plausibility.plausibility_of`: its
``plausibility`` from the physics or its model). A NaN, an infinity, a value outside the
range or a jump no piston can make is counted and replaced by the controller's
``predict_output()`` (the DMC family: its model's prediction) or else the last good
measurement, and the run goes on; ``y`` of the trajectory holds the value the controller
was given and ``bad`` marks the samples. ``on_bad_sample="raise"`` raises.

Sampling period: a controller whose model carries a sampling period (``controller.model.Ts``,
the DMC family; ``controller.nmpc.Ts``, the NMPC adapters) must match the loop's ``Ts``:
a step-response model identified at another period predicts the wrong samples.
"""

from __future__ import annotations

import csv
import math
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .._validation import LOOP_PERIOD_RANGE, MAX_SAMPLES, check_period, check_real, check_run_length
from ..errors import MPCTypeError, MPCValueError
from .actuation import check_offset, offset_stepper
from .heap import frozen_heap
from ..plausibility import PLAUSIBLE_RANGE_MM, Plausibility, plausibility_of
from .guards import MeasurementGuard
from .metrics import Metrics, compute_metrics
from .multi_axis import MultiAxisTrajectory, is_multi_axis, run_axes
from .multi_axis import readonly_array as _readonly
from .participants import as_controller, loop_period, plant_reader, plant_stepper, preview_horizon, solver_counts
from ..protocol import Controller, Plant
from ..report import figure_or_new, position_command_axes

__all__ = ["Trajectory", "PathTrajectory", "run_closed_loop", "check_sampling_period", "OverrunWarning"]


class OverrunWarning(UserWarning):
    """A controller's worst step took longer than the sampling period: on a real bench it
    would miss its deadline."""


@dataclass(frozen=True)
class Trajectory:
    """Result of :func:`run_closed_loop` (mm, V, s); arrays are read-only.

    Attributes
    ----------
    t, y, u, w : numpy.ndarray
        Sample times, measurements, commands and setpoints.
    solve_time : numpy.ndarray
        Wall-clock time of each ``controller.step`` call (s).
    Ts : float
        Sampling period (s).
    u_init : float
        Command held before the first sample (V).
    label : str
        Name used in plots and tables.
    realtime : bool
        Whether the loop was paced to wall-clock time.
    latency : numpy.ndarray or None
        Real-time runs: from each sample's scheduled start to its command being ready (s).
    deadline_misses : int
        Real-time runs: samples whose work (controller and plant) ended after the next
        sample's scheduled start.
    bad : numpy.ndarray or None
        Boolean mask of the bad samples (not finite or implausible measurements, replaced
        by an estimate in ``y``); None: no screening recorded (all good).
    fallbacks : int
        Steps on which the controller used a fallback (its ``fallback_count`` at the end of
        the run, 0 for a controller without one).
    relaxed_steps : int
        Steps whose plan relaxed a stroke limit (the controller's ``relaxed_count``: no plan
        within the hard limits kept the prediction inside), 0 for a controller without one.
    relaxed_excursion : float
        The largest predicted excursion beyond a stroke limit of those plans, mm (the
        controller's ``relaxed_excursion_max``).
    """

    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    w: np.ndarray
    solve_time: np.ndarray
    Ts: float
    u_init: float
    label: str = ""
    realtime: bool = False
    latency: np.ndarray | None = None
    deadline_misses: int = 0
    bad: np.ndarray | None = None
    fallbacks: int = 0
    relaxed_steps: int = 0
    relaxed_excursion: float = 0.0

    def __post_init__(self) -> None:
        for name in ("t", "y", "u", "w", "solve_time"):
            object.__setattr__(self, name, _readonly(getattr(self, name)))
        if self.latency is not None:
            object.__setattr__(self, "latency", _readonly(self.latency))
        n = self.t.size
        for name in ("y", "u", "w", "solve_time"):
            if getattr(self, name).size != n:
                raise MPCValueError(f"{name} must have the same length as t ({n})")
        if self.bad is not None:
            mask = np.array(self.bad, dtype=bool)
            if mask.size != n:
                raise MPCValueError(f"bad must have the same length as t ({n})")
            mask.setflags(write=False)
            object.__setattr__(self, "bad", mask)

    @property
    def bad_samples(self) -> int:
        """Number of bad samples (replaced by an estimate) in the run."""
        return 0 if self.bad is None else int(np.count_nonzero(self.bad))

    @property
    def e(self) -> np.ndarray:
        """Tracking error ``w − y`` (mm)."""
        return self.w - self.y

    def metrics(self, **kwargs: Any) -> Metrics:
        """Performance figures; keyword arguments go to :func:`mpc.loop.metrics.compute_metrics`
        (e.g. ``u_limits``, ``y_limits``, ``sse_window``).

        Parameters
        ----------
        **kwargs
            Keyword-only options of :func:`mpc.loop.metrics.compute_metrics` other than the
            ones taken from the trajectory (``Ts``, ``u_init``, ``solve_time``,
            ``latency``, ``deadline_misses``, ``bad_samples``, ``fallbacks``, ``relaxed_steps``,
            ``relaxed_excursion``): ``sse_window`` [s, default 0.5],
            ``settle_frac`` [default 0.02], ``settle_abs`` [mm, default 0],
            ``u_limits`` [V, default (0, 10)] and ``y_limits`` [mm, default (0, 500)].

        Returns
        -------
        Metrics
        """
        return compute_metrics(
            self.t, self.y, self.u, self.w, Ts=self.Ts, u_init=self.u_init,
            solve_time=self.solve_time, latency=self.latency,
            deadline_misses=self.deadline_misses, bad_samples=self.bad_samples, fallbacks=self.fallbacks,
            relaxed_steps=self.relaxed_steps, relaxed_excursion=self.relaxed_excursion, **kwargs,
        )

    def plot(self, fig: Any = None, title: str | None = None) -> Any:
        """Plot ``y`` and ``w`` over ``u`` on a matplotlib Figure (created if None).

        Parameters
        ----------
        fig : matplotlib.figure.Figure or None, optional
            Figure to draw two stacked axes on (position [mm] above command [V]); it should
            be empty. ``None`` (default) creates an 8 x 5 inch figure.
        title : str or None, optional
            Title of the position axes; default ``label`` (no title when both are empty).

        Returns
        -------
        matplotlib.figure.Figure
            The figure drawn on.
        """
        fig = figure_or_new(fig, (8, 5))
        ax_y, ax_u = position_command_axes(fig, command_label="command u [V]")
        ax_y.plot(self.t, self.w, "k--", lw=1, label="reference w")
        ax_y.plot(self.t, self.y, lw=1.2, label=self.label or "position y")
        ax_y.legend(loc="best", fontsize="small")
        ax_u.plot(self.t, self.u, lw=1)
        if title or self.label:
            ax_y.set_title(title or self.label)
        fig.tight_layout()
        return fig

    def to_csv(self, path: str | Path) -> Path:
        """Write columns ``t, y, u, w, solve_time`` (plus ``latency`` if any) to ``path``.

        Parameters
        ----------
        path : str or pathlib.Path
            Destination CSV file, overwritten if it exists. The header row names the
            columns with their units: ``t_s, y_mm, u_V, w_mm, solve_time_s``, then
            ``latency_s`` (real-time runs) and ``bad`` (1 for a bad sample; only when the
            run had any).

        Returns
        -------
        pathlib.Path
            ``path`` as a :class:`~pathlib.Path`.
        """
        path = Path(path)
        cols = [self.t, self.y, self.u, self.w, self.solve_time]
        names = ["t_s", "y_mm", "u_V", "w_mm", "solve_time_s"]
        if self.latency is not None:
            cols.append(self.latency)
            names.append("latency_s")
        if self.bad_samples:
            cols.append(self.bad.astype(float))
            names.append("bad")
        with path.open("w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(names)
            writer.writerows(np.column_stack(cols).tolist())
        return path


@dataclass(frozen=True)
class PathTrajectory(Trajectory):
    """A :class:`Trajectory` of one axis on a path (:mod:`mpc.loop.paths`): its metrics leave the
    path's first period out of ``tracking_max``.

    Attributes
    ----------
    transient : float
        Start-up left out of ``Metrics.tracking_max`` (the path's ``transient``), s.
    """

    transient: float = 0.0

    def metrics(self, **kwargs: Any) -> Metrics:
        """As :meth:`Trajectory.metrics`, with ``after`` the path's transient unless given.

        Parameters
        ----------
        **kwargs
            Options of :func:`mpc.loop.metrics.compute_metrics`.
        """
        return super().metrics(**{"after": self.transient, **kwargs})


def _reference_sampler(reference: Any, Ts: float) -> Callable[[int], float]:
    if callable(reference):
        def at(k: int) -> float:
            return check_real("reference(t)", float(reference(k * Ts)))
        return at
    if np.isscalar(reference):
        w = check_real("reference", reference)
        return lambda k: w
    arr = np.asarray(reference, dtype=float).ravel()
    if arr.size == 0 or not np.all(np.isfinite(arr)):
        raise MPCValueError("reference must be a callable, a finite scalar or a non-empty finite array")
    return lambda k: float(arr[min(k, arr.size - 1)])


def _resolve_duration(reference: Any, duration: float | None, Ts: float) -> int:
    if duration is None:
        if hasattr(reference, "duration"):
            duration = reference.duration
        elif not callable(reference) and not np.isscalar(reference):
            n = int(np.asarray(reference).size)
            if n > MAX_SAMPLES:
                raise MPCValueError(f"reference must hold at most {MAX_SAMPLES} samples, got {n}")
            return n
        else:
            raise MPCValueError("duration must be given when the reference has no .duration and is not an array")
    return check_run_length(duration, Ts)


def _initial_measurement(plant: Any, y0: float | None, u_init: float, advance: Callable[[Any], Any]) -> Any:
    """The measurement of sample 0, unchecked (the guard screens it like any other)."""
    if y0 is not None:
        return check_real("y0", y0)
    measure = plant_reader(plant)
    return advance(u_init) if measure is None else measure()


def check_sampling_period(controller: Any, Ts: float) -> None:
    """Raise if ``controller`` was built for another sampling period than ``Ts``.

    Parameters
    ----------
    controller : Controller
        A controller; its ``Ts`` (the model's for the DMC family, the NMPC's own) is
        compared. A legacy controller without ``Ts`` passes.
    Ts : float
        Sampling period of the loop (s).

    Raises
    ------
    MPCValueError
        The periods differ (relative tolerance 1e-9): a model identified at one period
        predicts the wrong samples at another, silently (:func:`mpc.loop.participants.loop_period`).
    """
    loop_period(as_controller(controller), None, Ts)


def _warn_overrun(controller: Any, solve_time: np.ndarray, Ts: float) -> None:
    """Say once (an :class:`OverrunWarning`) that the worst step of the run
    took longer than the sampling period, with the figure."""
    if solve_time.size == 0:
        return
    k = int(np.argmax(solve_time))
    worst = float(solve_time[k])
    if worst <= Ts:
        return
    over = int(np.count_nonzero(solve_time > Ts))
    msg = (f"{controller!r}: its worst step took {worst * 1e3:.1f} ms (sample {k}), longer than the "
           f"sampling period Ts = {Ts * 1e3:g} ms; {over} of {solve_time.size} steps overran")
    warnings.warn(msg, OverrunWarning, stacklevel=3)


def run_closed_loop(
    controller: Controller,
    plant: Plant,
    reference: Any,
    Ts: float | None = None,
    duration: float | None = None,
    *,
    realtime: bool = False,
    preview: bool | None = None,
    y0: float | None = None,
    u_init: float | None = None,
    label: str | None = None,
    on_bad_sample: str = "hold",
    y_range: tuple[float, float] = PLAUSIBLE_RANGE_MM,
    plausibility: Plausibility | None = None,
    clock: Callable[[], float] | None = None,
    sleep: Callable[[float], None] | None = None,
    actuation_offset: float = 0.0,
) -> Trajectory | MultiAxisTrajectory:
    """Run ``controller`` against ``plant`` on ``reference`` (order in the module docstring).

    Parameters
    ----------
    controller : Controller
        Any :class:`mpc.protocol.Controller` (``DMC``, ``ConstrainedDMC``, ``PD``, the
        NMPC, a friction wrapper...); an object with ``step(y, w)`` alone still runs, with a
        ``DeprecationWarning`` (:class:`mpc.loop.participants.LegacyController`).
    plant : Plant
        Any :class:`plant.protocol.Plant` (``step(u) -> y`` in mm at its own ``Ts``);
        optionally ``measure()``. A plant with ``step(u, Ts)`` alone still runs, with a
        ``DeprecationWarning``.
    reference : callable, float or array_like
        ``t ↦ w`` (mm), a constant, or one setpoint per sample (last one held).
    Ts : float or None, optional
        Sampling period (s). Default None: the controller's ``Ts`` (its one owner); a given
        value must equal it. The plant's ``Ts`` must equal it too
        (:func:`mpc.loop.participants.loop_period`); within
        :data:`mpc._validation.LOOP_PERIOD_RANGE` (10 µs to 60 s).
    duration : float, optional
        Length of the run (s), ``> 0`` and at most :data:`mpc._validation.MAX_SAMPLES`
        samples; default ``reference.duration`` or the array's length.
    realtime : bool, optional
        Pace every sample to wall-clock ``Ts`` (sleeping until its scheduled start) and
        record latency and deadline misses. Default False (as fast as possible).
    preview : bool or None, optional
        If the controller has an integer horizon ``p``, pass it the future setpoints
        ``w(t_{k+1}), ..., w(t_{k+p})`` instead of the scalar ``w(t_k)``. Default None: the
        reference's ``preview`` attribute (True for the paths of :mod:`mpc.loop.paths`), else
        False (the setpoint is held over the horizon, as in the paper).
    y0 : float, optional
        Initial measurement (mm); see the module docstring for the default.
    u_init : float, optional
        Command before the first sample; default ``controller.u_prev``.
    label : str, optional
        Name for plots; default ``repr(controller)``.
    on_bad_sample : {"hold", "raise"}, optional
        What a bad measurement (NaN, inf, outside ``y_range``) does: ``"hold"`` (default)
        counts it and steps the controller with its ``predict_output()`` or the last good
        measurement (module docstring); ``"raise"`` raises
        :class:`~mpc.plausibility.BadMeasurementError`.
    y_range : (float, float), optional
        Plausible measurements (mm); default :data:`mpc.plausibility.PLAUSIBLE_RANGE_MM`
        (±1e5 mm, beyond any stroke). It narrows the range of the rule.
    plausibility : Plausibility or None, optional
        The rule that judges the measurements (:class:`mpc.plausibility.Plausibility`);
        default None: the controller's own (``controller.plausibility``), else the range
        alone.
    clock : callable, optional
        ``() -> seconds``, the time source of ``solve_time``, the pacing and the latency;
        default :func:`time.perf_counter`. A simulated clock makes a real-time run
        deterministic (tests).
    sleep : callable, optional
        ``(seconds) -> None`` used to wait for a sample's start in a real-time run; default
        :func:`time.sleep`. Give it together with a simulated ``clock``.
    actuation_offset : float, optional
        Each command acts this long into its sample (s), 0 or in ``(0.1 ms, Ts − 0.1 ms]``: sample
        ``k`` holds ``u_{k-1}`` for ``D`` and ``u_k`` for ``Ts - D``
        (:mod:`mpc.loop.actuation`), as the UDP bench with the same offset applies it.
        Single axis, a plant whose ``step(u, dt)`` takes the duration. Default 0.

    Several axes (the reference's ``ny`` or the controller's ``nu`` above 1) run in
    :func:`mpc.loop.multi_axis.run_axes` (vectors ``y`` and ``u``) and return a
    :class:`~mpc.loop.multi_axis.MultiAxisTrajectory`; ``realtime``, the measurement guard
    and ``sleep`` are single-axis only there.

    Returns
    -------
    Trajectory or MultiAxisTrajectory

    Raises
    ------
    MPCValueError
        Bad arguments, a plant or an explicit ``Ts`` whose sampling period differs from the
        controller's (:func:`mpc.loop.participants.loop_period`), or a non-finite command.

    Warns
    -----
    OverrunWarning
        Once per run, when the controller's worst step (``solve_time``) took longer than
        ``Ts``, with the figure.
    """
    controller = as_controller(controller)
    Ts = loop_period(controller, plant, Ts)
    n = _resolve_duration(reference, duration, Ts)
    preview = bool(getattr(reference, "preview", False)) if preview is None else bool(preview)
    advance = plant_stepper(plant, Ts)
    offset = check_offset(actuation_offset, Ts)
    multi_axis = is_multi_axis(controller, reference)
    if offset and multi_axis:
        raise MPCValueError("actuation_offset is single-axis only")
    if multi_axis:
        return run_axes(controller, advance, reference, Ts, n, preview=preview, u_init=u_init, y0=y0, label=label,
                        clock=clock, measure=plant_reader(plant))
    guard = MeasurementGuard(y_range, on_bad_sample,
                             rule=plausibility_of(controller) if plausibility is None else plausibility)
    ref = _reference_sampler(reference, Ts)
    u_init = check_real("u_init", controller.u_prev if u_init is None else u_init)
    horizon = preview_horizon(controller) if preview else None
    if offset:
        advance = offset_stepper(plant, Ts, offset, u_init)

    t = np.arange(n) * Ts
    ys, us, ws, st = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    lat = np.empty(n) if realtime else None
    bad = np.zeros(n, dtype=bool)
    misses = 0
    y = _initial_measurement(plant, y0, u_init, advance)
    clock = time.perf_counter if clock is None else clock
    sleep = time.sleep if sleep is None else sleep
    t_start = clock()
    with frozen_heap():    # no full collection of the whole heap inside the loop (mpc.loop.heap)
        for k in range(n):
            if realtime:
                scheduled = t_start + k * Ts
                delay = scheduled - clock()
                if delay > 0:
                    sleep(delay)
            y, bad[k] = guard.screen(y, controller, k)
            wk = ref(k)
            w_arg: Any = wk if horizon is None else np.array([ref(k + j) for j in range(1, horizon + 1)])
            c0 = clock()
            u = controller.step(y, w_arg)
            c1 = clock()
            u = float(u)
            if not math.isfinite(u):
                raise MPCValueError(f"controller returned a non-finite command {u} at sample {k}")
            ys[k], us[k], ws[k], st[k] = y, u, wk, c1 - c0
            if lat is not None:
                lat[k] = c1 - (t_start + k * Ts)
            y = advance(u)
            if realtime and clock() > t_start + (k + 1) * Ts:
                misses += 1
    _warn_overrun(controller, st, Ts)
    transient = getattr(reference, "transient", None)
    extra = {} if transient is None else {"transient": float(transient)}
    return (Trajectory if transient is None else PathTrajectory)(
        t=t, y=ys, u=us, w=ws, solve_time=st, Ts=Ts, u_init=u_init,
        label=repr(controller) if label is None else str(label),
        realtime=bool(realtime), latency=lat, deadline_misses=misses, bad=bad,
        **solver_counts(controller), **extra,
    )
