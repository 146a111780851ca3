"""Screening of measurements at the controller boundary: what counts as a bad sample, and
what the closed loop does with one.

A measurement is *bad* when it is not a finite number or lies outside a plausible range
(mm). The default range, :data:`PLAUSIBLE_RANGE_MM` = ±100 m, is far outside any
cylinder's stroke: a value beyond it is a unit mistake (m for mm is caught by the stroke
checks of the NMPC; µm or a raw count here) or a sensor glitch, never a position. A tighter
range (e.g. the stroke with a margin) can be given to :class:`MeasurementGuard`.

:class:`MeasurementGuard` is the one mechanism :func:`mpc.run_closed_loop` uses: a bad
sample is counted and replaced by the controller's own estimate of the output
(``controller.predict_output()``, which the DMC family has: its model's prediction of
``y(t)`` from the last good measurement and the moves applied since), or, for a controller
without one, by the last good measurement (hold). ``on_bad_sample="raise"`` raises instead.
"""

from __future__ import annotations

import math
from typing import Any

from ._validation import check_real
from .errors import MPCValueError

__all__ = ["PLAUSIBLE_RANGE_MM", "BadMeasurementError", "MeasurementGuard", "check_measurement"]

#: Measurements outside this range (mm) are refused by the controllers and counted as bad
#: samples by the closed loop: ±100 m, far beyond any physical stroke.
PLAUSIBLE_RANGE_MM: tuple[float, float] = (-1.0e5, 1.0e5)

_POLICIES = ("hold", "raise")


class BadMeasurementError(MPCValueError):
    """A measurement is not finite or outside the plausible range."""


def check_measurement(name: str, y: object, y_range: tuple[float, float] = PLAUSIBLE_RANGE_MM) -> float:
    """Return ``y`` as a float if it is finite and inside ``y_range``, else raise naming ``name``.

    Parameters
    ----------
    name : str
        Argument name for the error message.
    y : object
        The measurement (mm).
    y_range : (float, float), optional
        Allowed closed range (mm); default :data:`PLAUSIBLE_RANGE_MM`.

    Raises
    ------
    MPCTypeError
        ``y`` not a real number.
    BadMeasurementError
        ``y`` NaN, infinite or outside ``y_range``.
    """
    try:
        v = check_real(name, y)
    except MPCValueError as exc:
        raise BadMeasurementError(str(exc)) from None
    lo, hi = y_range
    if not lo <= v <= hi:
        raise BadMeasurementError(
            f"{name} = {v!r} mm is outside the plausible range [{lo:g}, {hi:g}] mm "
            "(a unit mistake or a sensor glitch?)")
    return v


class MeasurementGuard:
    """Screens the measurements of one closed-loop run and stands in for the bad ones.

    Parameters
    ----------
    y_range : (float, float), optional
        Plausible measurements (mm), ``low < high``; default :data:`PLAUSIBLE_RANGE_MM`.
    on_bad_sample : {"hold", "raise"}, optional
        ``"hold"`` (default): a bad sample is counted and replaced by
        ``controller.predict_output()`` when the controller has it (and it returns a finite
        number), otherwise by the last good measurement. ``"raise"``: raise
        :class:`BadMeasurementError` naming the sample.

    Attributes
    ----------
    bad_samples : int
        Number of bad samples screened so far.
    """

    def __init__(self, y_range: tuple[float, float] = PLAUSIBLE_RANGE_MM,
                 on_bad_sample: str = "hold") -> None:
        try:
            lo, hi = (check_real("y_range", v, allow_inf=True) for v in y_range)
        except (TypeError, ValueError):
            raise MPCValueError(f"y_range must be a pair (low, high) in mm with low < high, got {y_range!r}") from None
        if not lo < hi:
            raise MPCValueError(f"y_range must be a pair (low, high) in mm with low < high, got {y_range!r}")
        if on_bad_sample not in _POLICIES:
            raise MPCValueError(f"on_bad_sample must be one of {_POLICIES}, got {on_bad_sample!r}")
        self.y_range = (lo, hi)
        self.on_bad_sample = on_bad_sample
        self.bad_samples = 0
        self._last_good: float | None = None

    def is_good(self, y: Any) -> bool:
        """Whether ``y`` is a finite real number inside ``y_range``.

        Parameters
        ----------
        y : object
            The measurement (mm).
        """
        if isinstance(y, (bool, str, bytes)):
            return False
        try:
            v = float(y)
        except (TypeError, ValueError):
            return False
        return self.y_range[0] <= v <= self.y_range[1]     # False for NaN

    def screen(self, y: Any, controller: Any, k: int) -> tuple[float, bool]:
        """Return ``(value for the controller, whether the sample was bad)``.

        Parameters
        ----------
        y : object
            The measurement of sample ``k`` (mm).
        controller : object
            The controller about to be stepped; its ``predict_output()``, if any, gives the
            estimate for a bad sample.
        k : int
            Sample index, for the error message.

        Raises
        ------
        BadMeasurementError
            A bad sample with ``on_bad_sample="raise"``, or one with no estimate at all
            (no prediction and no good measurement before it).
        """
        if self.is_good(y):
            v = float(y)
            self._last_good = v
            return v, False
        if self.on_bad_sample == "raise":
            raise BadMeasurementError(
                f"measurement at sample {k} is {y!r}: not finite or outside the plausible range "
                f"[{self.y_range[0]:g}, {self.y_range[1]:g}] mm (on_bad_sample='raise')")
        self.bad_samples += 1
        est = self._estimate(controller)
        if est is None:
            raise BadMeasurementError(
                f"measurement at sample {k} is {y!r} and there is no estimate to hold "
                "(no good measurement before it and the controller has no predict_output())")
        return est, True

    def _estimate(self, controller: Any) -> float | None:
        predict = getattr(controller, "predict_output", None)
        if callable(predict):
            v = predict()
            if v is not None and math.isfinite(v):
                return float(v)
        return self._last_good
