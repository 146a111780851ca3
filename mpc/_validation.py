"""The project's argument checks (:mod:`plant.checks`) bound to the :mod:`mpc` errors, the
checks only :mod:`mpc` needs (a command range), and the ranges that keep every call finite
in time and memory (sampling periods, horizons, run lengths; issue 31)."""

from __future__ import annotations

import math

import numpy as np

from identification._checks import MAX_HORIZON, MAX_ORDER, MAX_SAMPLES  # noqa: F401 (MAX_ORDER re-exported)
from plant.checks import ArgumentChecks

from .errors import MPCTypeError, MPCValueError


_CHECKS = ArgumentChecks(MPCValueError, MPCTypeError)
check_int_in_range = _CHECKS.int_in_range
check_real = _CHECKS.real
check_positive = _CHECKS.positive
check_nonneg = _CHECKS.nonneg
check_positive_int = _CHECKS.positive_int
check_nonneg_int = _CHECKS.nonneg_int


def check_command_range(u_min: object, u_max: object, u0: object) -> tuple[float, float, float]:
    """Return ``(u_min, u_max, u0)`` as floats with ``u_min < u_max`` (``u_min < +inf``,
    ``u_max > -inf``) and ``u0`` finite in ``[u_min, u_max]``, or raise naming the argument."""
    lo = check_real("u_min", u_min, allow_inf=True)
    hi = check_real("u_max", u_max, allow_inf=True)
    if not lo < hi or lo == math.inf or hi == -math.inf:
        raise MPCValueError(f"u_min must be < u_max (u_min < +inf, u_max > -inf), got u_min={lo}, u_max={hi}")
    start = check_real("u0", u0)
    if not lo <= start <= hi:
        raise MPCValueError(f"u0 must lie in [u_min, u_max] = [{lo}, {hi}], got {start}")
    return lo, hi, start


def first_setpoint(w: object) -> float:
    """The setpoint of this sample (mm): ``w`` itself, or the first of a non-empty setpoint
    window, finite; else raise naming ``w`` (PD and the friction wrappers, which act on the
    current setpoint only)."""
    if np.isscalar(w):
        return check_real("w", w)
    wv = np.asarray(w, dtype=float).ravel()
    if wv.size == 0:
        raise MPCValueError("w must be a scalar or a non-empty setpoint window")
    return check_real("w", float(wv[0]))


def check_applied(u: object, u_min: float, u_max: float) -> float:
    """Return ``u`` (the command a plant reports as applied, ``set_applied``) as a float,
    finite and in ``[u_min, u_max]``, or raise naming the argument."""
    value = check_real("u", u)
    if not u_min <= value <= u_max:
        raise MPCValueError(f"u (the applied command) must lie in [u_min, u_max] = [{u_min}, {u_max}], got {value}")
    return value


# --------------------------------------------------------------------------- bounded sizes
# Ranges that keep every call finite in time and memory (issue 31), checked before any work.

#: Sampling periods (s) of what models the bench's physics (the NMPC, its EKF, the command
#: line): the chamber pressures answer a command step in 50-70 ms and the piston crosses the
#: 500 mm stroke in under a second, so a longer sample leaves nothing to identify or control
#: (and the NMPC's integration of the valves goes unstable); a much shorter one makes the
#: 100-sample step response and the 20-sample horizons cover only milliseconds.
SAMPLING_PERIOD_RANGE: tuple[float, float] = (0.002, 0.05)

#: Sampling periods (s) of a loop or controller that knows nothing of the bench (the runner,
#: PD, the step-response models): from 10 µs to a minute.
LOOP_PERIOD_RANGE: tuple[float, float] = (1e-5, 60.0)

# MAX_HORIZON (a controller's horizon or model length: G is p × m and the QP grows with m²),
# MAX_ORDER (a model's polynomial order) and MAX_SAMPLES (one run) are identification's
# (identification._checks): one definition for both packages.


#: Largest count of an experiment (benches, seeds per bench, passes, rounds).
MAX_COUNT = 10_000


def check_in_range(name: str, value: object, low: float, high: float, *, unit: str = "") -> float:
    """Return ``value`` as a float in the closed range ``[low, high]``, or raise naming
    ``name`` and the range.

    Parameters
    ----------
    name : str
        Argument name used in the error message.
    value : object
        Value to check: a finite real number.
    low, high : float
        The range.
    unit : str, optional
        Unit shown in the message. Default none.
    """
    v = check_real(name, value)
    if not low <= v <= high:
        raise MPCValueError(f"{name} must lie in [{low:g}, {high:g}]{' ' + unit if unit else ''}, got {value!r}")
    return v


def check_duration(name: str, value: object, high: float) -> float:
    """Return a duration (s) in ``(0, high]``, or raise naming ``name`` and the range.

    Parameters
    ----------
    name : str
        Argument name used in the error message.
    value : object
        The duration (s).
    high : float
        The longest allowed (s).
    """
    v = check_real(name, value)
    if not 0.0 < v <= high:
        raise MPCValueError(f"{name} must be > 0 and at most {high:g} s, got {value!r}")
    return v


def check_period(name: str, value: object, period_range: tuple[float, float] = SAMPLING_PERIOD_RANGE) -> float:
    """Return a sampling period (s) in ``period_range`` (default :data:`SAMPLING_PERIOD_RANGE`).

    Parameters
    ----------
    name : str
        Argument name used in the error message.
    value : object
        The period (s).
    period_range : (float, float), optional
        The allowed range; :data:`LOOP_PERIOD_RANGE` for what does not model the bench.
    """
    check_positive(name, value, unit="s")
    return check_in_range(name, value, *period_range, unit="s")


def check_horizon(name: str, value: object, low: int = 1) -> int:
    """Return a horizon or model length (samples) in ``[low, MAX_HORIZON]``.

    Parameters
    ----------
    name : str
        Argument name used in the error message.
    value : object
        The horizon (an integer).
    low : int, optional
        Smallest allowed value. Default 1.
    """
    return check_int_in_range(name, value, low, MAX_HORIZON)


def check_run_length(duration: object, Ts: float, name: str = "duration") -> int:
    """Return the number of samples ``max(1, round(duration / Ts))`` of a run, at most
    :data:`MAX_SAMPLES`, or raise naming ``name`` and the longest duration at this ``Ts``.

    Parameters
    ----------
    duration : object
        Length of the run (s), ``> 0``.
    Ts : float
        Sampling period (s), ``> 0``, already checked.
    name : str, optional
        Argument name used in the error message. Default ``"duration"``.
    """
    d = check_positive(name, duration, unit="s")
    n = d / Ts
    if n > MAX_SAMPLES + 0.5:
        raise MPCValueError(
            f"{name} must be at most {MAX_SAMPLES * Ts:g} s at Ts = {Ts:g} s ({MAX_SAMPLES} samples), got {duration!r}")
    return max(1, int(round(n)))
