"""Closed-loop performance figures of a sampled trajectory (tracking, effort, limits, timing).

All integrals are Riemann sums over the samples, ``Σ · Ts``. A *plateau* is a maximal run of
samples with the same setpoint; the *step* into a plateau is its level minus the previous
level (for the first plateau: minus the first measurement).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike

from ._validation import check_positive, check_real
from .errors import MPCValueError

__all__ = ["Metrics", "compute_metrics", "combine_axes", "plateau_segments", "settle_figures", "SSE_PLATEAU_FACTOR",
           "REVERSAL_MOVE"]

#: Moves of the command smaller than this (V) do not count as reversals in ``Metrics.reversals``.
REVERSAL_MOVE = 0.01

#: A plateau enters the steady-state error only if it is at least this many ``sse_window``
#: long: the window is then its last half at most, the first half left to the transient.
SSE_PLATEAU_FACTOR = 2


@dataclass(frozen=True)
class Metrics:
    """Performance figures of one closed-loop run (mm, V, s).

    Attributes
    ----------
    iae, ise, itae : float
        ``Σ|e|·Ts`` (mm·s), ``Σe²·Ts`` (mm²·s), ``Σ t|e|·Ts`` (mm·s²), with ``e = w − y``.
    sse : float
        Steady-state error: for each plateau the mean ``|e|`` over its last ``sse_window``
        seconds, the maximum over plateaus (mm). Only plateaus at least
        :data:`SSE_PLATEAU_FACTOR` (2) windows long count: on a shorter one the window would
        reach into the transient and the figure would not be a steady-state error. NaN
        (cannot be computed) if no plateau is that long.
    sse_per_plateau : tuple of float
        The per-plateau values behind ``sse`` (NaN for plateaus shorter than two windows).
    overshoot : float
        Largest excursion past the new level in the direction of the step, over all steps (mm).
    overshoot_pct : float
        The same relative to each step's size, maximum over steps (%).
    settling_time : float
        Largest time, over steps, from the step until ``|e|`` stays within the band
        ``max(settle_frac·|step|, settle_abs)`` up to the end of the plateau; ``inf`` if some
        plateau ends outside the band (s).
    effort : float
        ``Σ|Δu|`` including the first move from the initial command (V).
    u_violations, y_violations : int
        Samples with ``u`` outside ``u_limits`` / ``y`` outside ``y_limits``.
    solve_time_median, solve_time_p99 : float
        Per-step controller time, median and 99th percentile (s).
    latency_median, latency_p99 : float
        Real-time runs only: time from the scheduled start of a sample to the command being
        ready (s); NaN otherwise.
    deadline_misses : int
        Real-time runs only: samples whose work ended after the next sample's start.
    du_violations : int
        Samples whose move ``Δu`` (from the initial command for the first) lies outside
        ``du_limits`` (the slew limit).
    bad_samples : int
        Samples whose measurement was bad (not finite or implausible) and replaced by an
        estimate (see :mod:`mpc.measurement`); the figures above use the estimates there.
    y_excess_max, y_excess_min : float
        Worst excursion beyond each stroke bound of ``y_limits``: ``max(y − y_max)`` and
        ``max(y_min − y)`` over the run, 0 when the bound was never passed (mm).
    fallbacks : int
        Steps on which the controller used a fallback (reported by the run).
    relaxed_steps : int
        Steps whose plan relaxed a stroke limit (reported by the run): the hard limits could
        not keep the prediction inside; ``y_excess_max`` / ``y_excess_min`` give the actual
        excursion.
    relaxed_excursion : float
        The worst predicted excursion of those plans beyond a stroke limit (mm).
    hunting : float
        Peak-to-peak position over each plateau's settle window (the ``sse`` window), the
        worst plateau (mm): a friction limit cycle shows here even when the mean error is
        small. NaN where ``sse`` is.
    reversals : int
        Sign changes of the command's moves larger than :data:`REVERSAL_MOVE` (10 mV) in
        each plateau's settle window, the worst plateau: a controller hunting against
        stiction reverses its push again and again.
    tracking_max : tuple of float
        Per axis, the largest ``|w − y|`` from ``after`` on (mm): after the first period
        of a path (:mod:`mpc.paths`), from the start otherwise.
    contour_rms, contour_max : float
        Multi-axis path runs: RMS and largest distance to the path (the contour error) from
        ``after`` on (mm); NaN for a run without a path of two or more axes.
    """

    iae: float
    ise: float
    itae: float
    sse: float
    sse_per_plateau: tuple[float, ...]
    overshoot: float
    overshoot_pct: float
    settling_time: float
    effort: float
    u_violations: int
    y_violations: int
    solve_time_median: float
    solve_time_p99: float
    latency_median: float = math.nan
    latency_p99: float = math.nan
    deadline_misses: int = 0
    du_violations: int = 0
    bad_samples: int = 0
    y_excess_max: float = 0.0
    y_excess_min: float = 0.0
    fallbacks: int = 0
    hunting: float = math.nan
    reversals: int = 0
    relaxed_steps: int = 0
    relaxed_excursion: float = 0.0
    tracking_max: tuple[float, ...] = ()
    contour_rms: float = math.nan
    contour_max: float = math.nan

    def as_dict(self) -> dict[str, Any]:
        """The figures as a plain dict."""
        return asdict(self)


def plateau_segments(w: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges ``[start, stop)`` of the maximal runs of equal values in ``w``."""
    w = np.asarray(w, dtype=float)
    if w.size == 0:
        return []
    cuts = np.flatnonzero(np.diff(w) != 0.0) + 1
    bounds = np.concatenate([[0], cuts, [w.size]])
    return [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]


def _as_1d(name: str, a: ArrayLike, n: int | None) -> np.ndarray:
    arr = np.asarray(a, dtype=float).ravel()
    if n is not None and arr.size != n:
        raise MPCValueError(f"{name} must have the same length as t ({n}), got {arr.size}")
    return arr


def settle_figures(y: np.ndarray, w: np.ndarray, du: np.ndarray, win: int) -> tuple[float, int]:
    """Hunting and reversals: over the settle windows (the last ``win`` samples) of the
    plateaus at least :data:`SSE_PLATEAU_FACTOR` windows long, the worst peak-to-peak
    position (mm; NaN if no plateau counts) and the most sign changes of the moves ``du``
    larger than :data:`REVERSAL_MOVE`.

    Parameters
    ----------
    y, w, du : numpy.ndarray
        Positions (mm), setpoints (mm) and the command's moves (V), equal lengths.
    win : int
        Samples of the settle window, ``>= 1``.
    """
    hunt, rev = math.nan, 0
    for a, b in plateau_segments(w):
        if b - a < SSE_PLATEAU_FACTOR * win:
            continue
        p2p = float(np.ptp(y[b - win : b]))
        hunt = p2p if math.isnan(hunt) else max(hunt, p2p)
        moves = du[b - win : b]
        signs = np.sign(moves[np.abs(moves) > REVERSAL_MOVE])
        rev = max(rev, int(np.count_nonzero(np.diff(signs) != 0)))
    return hunt, rev


def _plateau_figures(y: np.ndarray, w: np.ndarray, ae: np.ndarray, win: int, Ts: float, settle_frac: float,
                     settle_abs: float) -> tuple[list[float], float, float, float]:
    """Per plateau of ``w``: the mean ``|e|`` over its last ``win`` samples; over the steps:
    the largest overshoot (mm and %) and settling time (s)."""
    sse_list: list[float] = []
    over, over_pct, settle = 0.0, 0.0, 0.0
    prev_level = y[0]
    for a, b in plateau_segments(w):
        sse_list.append(float(np.mean(ae[b - win : b])) if b - a >= SSE_PLATEAU_FACTOR * win else math.nan)
        level = w[a]
        step = level - prev_level
        prev_level = level
        if step == 0.0:
            continue
        s = math.copysign(1.0, step)
        exc = max(0.0, float(np.max(s * (y[a:b] - level))))
        over = max(over, exc)
        over_pct = max(over_pct, 100.0 * exc / abs(step))
        band = max(settle_frac * abs(step), settle_abs)
        outside = np.flatnonzero(ae[a:b] > band)
        if outside.size == 0:
            ts = 0.0
        elif outside[-1] == b - a - 1:
            ts = math.inf
        else:
            ts = float(outside[-1] + 1) * Ts
        settle = max(settle, ts)
    return sse_list, over, over_pct, settle


def compute_metrics(
    t: ArrayLike,
    y: ArrayLike,
    u: ArrayLike,
    w: ArrayLike,
    *,
    Ts: float | None = None,
    u_init: float | None = None,
    solve_time: ArrayLike | None = None,
    latency: ArrayLike | None = None,
    deadline_misses: int = 0,
    bad_samples: int = 0,
    fallbacks: int = 0,
    relaxed_steps: int = 0,
    relaxed_excursion: float = 0.0,
    sse_window: float = 0.5,
    settle_frac: float = 0.02,
    settle_abs: float = 0.0,
    u_limits: tuple[float, float] = (0.0, 10.0),
    y_limits: tuple[float, float] = (0.0, 500.0),
    du_limits: tuple[float, float] = (-0.5, 0.5),
    after: float = 0.0,
    contour: ArrayLike | None = None,
) -> Metrics:
    """Compute :class:`Metrics` from sampled arrays.

    Parameters
    ----------
    t, y, u, w : array_like
        Sample times (s), measurements (mm), commands (V) and setpoints (mm), equal lengths.
    Ts : float, optional
        Sampling period; default ``t[1] - t[0]`` (1.0 for a single sample).
    u_init : float, optional
        Command before the first sample, for the effort; default ``u[0]`` (no first move).
    solve_time, latency : array_like, optional
        Per-step controller time and real-time latency (s).
    deadline_misses : int, optional
        Count reported by a real-time run.
    bad_samples : int, optional
        Count of bad measurements reported by the run (:attr:`Trajectory.bad_samples`).
    fallbacks : int, optional
        Count of fallback steps reported by the run (:attr:`Trajectory.fallbacks`).
    relaxed_steps, relaxed_excursion : int, float, optional
        Steps whose plan relaxed a stroke limit and their worst predicted excursion (mm),
        reported by the run (:attr:`Trajectory.relaxed_steps`).
    sse_window : float, optional
        Length of the end window of each plateau for ``sse`` (s), ``> 0``. Default 0.5.
    settle_frac, settle_abs : float, optional
        Settling band ``max(settle_frac·|step|, settle_abs)``; defaults 2 % and 0 mm.
    u_limits, y_limits : (float, float), optional
        Limits counted as violations; defaults the bench's 0-10 V and 0-500 mm.
    du_limits : (float, float), optional
        Slew limits of the move ``Δu`` per sample counted as violations (V); default the
        bench's ±0.5 V. ``(-inf, inf)`` counts none.
    after : float, optional
        Time (s) from which ``tracking_max`` and the contour figures are taken (a path's
        first period, its transient). Default 0: the whole run.
    contour : array_like or None, optional
        Per-sample distance to the path (mm) of a multi-axis path run, same length as ``t``;
        gives ``contour_rms`` and ``contour_max``. Default None (NaN figures).
    """
    t = _as_1d("t", t, None)
    n = t.size
    if n == 0:
        raise MPCValueError("t must hold at least one sample")
    y, u, w = _as_1d("y", y, n), _as_1d("u", u, n), _as_1d("w", w, n)
    for name, arr in (("t", t), ("y", y), ("u", u), ("w", w)):
        if not np.all(np.isfinite(arr)):
            raise MPCValueError(f"{name} must contain only finite values")
    if Ts is None:
        Ts = float(t[1] - t[0]) if n > 1 else 1.0
    Ts = check_positive("Ts", Ts, unit="s")
    sse_window = check_positive("sse_window", sse_window, unit="s")
    settle_frac = check_real("settle_frac", settle_frac)
    settle_abs = check_real("settle_abs", settle_abs)
    if settle_frac < 0.0 or settle_abs < 0.0 or settle_frac == settle_abs == 0.0:
        raise MPCValueError("settle_frac and settle_abs must be >= 0 and not both 0")
    for name, lim in (("u_limits", u_limits), ("y_limits", y_limits), ("du_limits", du_limits)):
        if len(lim) != 2 or not lim[0] < lim[1]:
            raise MPCValueError(f"{name} must be a pair (low, high) with low < high, got {lim!r}")

    e = w - y
    ae = np.abs(e)
    iae = float(np.sum(ae) * Ts)
    ise = float(np.sum(e * e) * Ts)
    itae = float(np.sum((t - t[0]) * ae) * Ts)

    win = max(1, int(round(sse_window / Ts)))
    sse_list, over, over_pct, settle = _plateau_figures(y, w, ae, win, Ts, settle_frac, settle_abs)
    finite = [v for v in sse_list if not math.isnan(v)]
    sse = max(finite) if finite else math.nan

    u0 = u[0] if u_init is None else check_real("u_init", u_init)
    du = np.diff(np.concatenate([[u0], u]))
    effort = float(np.sum(np.abs(du)))
    hunting, reversals = settle_figures(y, w, du, win)
    tol = 1e-9
    du_viol = int(np.sum((du < du_limits[0] - tol) | (du > du_limits[1] + tol)))
    u_viol = int(np.sum((u < u_limits[0] - tol) | (u > u_limits[1] + tol)))
    y_viol = int(np.sum((y < y_limits[0] - tol) | (y > y_limits[1] + tol)))

    def pct(a: ArrayLike | None, q: float) -> float:
        if a is None:
            return math.nan
        arr = np.asarray(a, dtype=float)
        return float(np.percentile(arr, q)) if arr.size else math.nan

    late = t >= t[0] + check_real("after", after) - 1e-9 * Ts
    tracking_max = (float(np.max(ae[late])) if late.any() else math.nan,)
    c_rms, c_max = _contour_figures(contour, late)
    return Metrics(
        iae=iae, ise=ise, itae=itae, sse=sse, sse_per_plateau=tuple(sse_list),
        overshoot=over, overshoot_pct=over_pct, settling_time=settle, effort=effort,
        u_violations=u_viol, y_violations=y_viol,
        solve_time_median=pct(solve_time, 50), solve_time_p99=pct(solve_time, 99),
        latency_median=pct(latency, 50), latency_p99=pct(latency, 99),
        deadline_misses=int(deadline_misses), du_violations=du_viol, bad_samples=int(bad_samples),
        y_excess_max=max(0.0, float(np.max(y)) - y_limits[1]), y_excess_min=max(0.0, y_limits[0] - float(np.min(y))),
        fallbacks=int(fallbacks), hunting=hunting, reversals=reversals,
        relaxed_steps=int(relaxed_steps), relaxed_excursion=float(relaxed_excursion),
        tracking_max=tracking_max, contour_rms=c_rms, contour_max=c_max,
    )


def _contour_figures(contour: ArrayLike | None, late: np.ndarray) -> tuple[float, float]:
    """RMS and max of the contour error over the samples ``late`` (NaN without one)."""
    if contour is None:
        return math.nan, math.nan
    c = _as_1d("contour", contour, late.size)
    if not np.all(np.isfinite(c)) or np.any(c < 0.0):
        raise MPCValueError("contour must hold finite distances >= 0 mm")
    if not late.any():
        return math.nan, math.nan
    return float(np.sqrt(np.mean(c[late] ** 2))), float(np.max(c[late]))


_SUMMED = ("iae", "ise", "itae", "effort", "u_violations", "y_violations", "du_violations", "bad_samples")
_WORST = ("sse", "overshoot", "overshoot_pct", "settling_time", "y_excess_max", "y_excess_min", "hunting",
          "reversals")


def combine_axes(per_axis: Sequence[Metrics]) -> Metrics:
    """One :class:`Metrics` of a multi-axis run from the figures of its axes.

    Integrals, effort and counts of violations are summed over the axes; the steady-state
    error, overshoot, settling time, excursions and hunting are the worst axis's;
    ``tracking_max`` lists every axis; the run-wide figures (solve time, latency, misses,
    fallbacks, relaxed steps, the contour) are the first axis's (each axis carries the
    same). ``sse_per_plateau`` is the first axis's.

    Parameters
    ----------
    per_axis : sequence of Metrics
        The figures of each axis, at least one.
    """
    if not per_axis:
        raise MPCValueError("per_axis must hold the figures of at least one axis")
    first = per_axis[0]
    out = {f: sum(getattr(m, f) for m in per_axis) for f in _SUMMED}
    out.update({f: _nanmax([getattr(m, f) for m in per_axis]) for f in _WORST})
    out["tracking_max"] = tuple(v for m in per_axis for v in m.tracking_max)
    return replace(first, **out)


def _nanmax(values: Sequence[float]) -> float:
    finite = [v for v in values if not math.isnan(v)]
    return max(finite) if finite else math.nan
