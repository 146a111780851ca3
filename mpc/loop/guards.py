"""The loop's guard of the measurements: every sample is judged by the controller's
plausibility rule (:mod:`mpc.plausibility`) before the controller is stepped, and a bad one
is counted and replaced by the controller's own prediction of the output (its
``predict_output()``, :class:`mpc.protocol.PredictsOutput`) or, for a controller without one,
by the last good measurement; ``on_bad_sample="raise"`` raises instead."""

from __future__ import annotations

import math
from typing import Any

from ..errors import MPCTypeError, MPCValueError
from ..plausibility import PLAUSIBLE_RANGE_MM, BadMeasurementError, Plausibility, note_bad_sample
from ..protocol import PredictsOutput

__all__ = ["MeasurementGuard"]

_POLICIES = ("hold", "raise")


class MeasurementGuard:
    """Screens the measurements of one closed-loop run and stands in for the bad ones.

    Parameters
    ----------
    y_range : (float, float), optional
        Plausible measurements (mm), ``low < high``; default :data:`PLAUSIBLE_RANGE_MM`.
        Narrows ``rule``'s range.
    on_bad_sample : {"hold", "raise"}, optional
        ``"hold"`` (default): a bad sample is counted and replaced by
        ``controller.predict_output()`` when the controller has it (and it returns a finite
        number), otherwise by the last good measurement. ``"raise"``: raise
        :class:`BadMeasurementError` naming the sample.
    rule : Plausibility or None, optional
        The rule (module docstring); default None: the range alone.

    Attributes
    ----------
    bad_samples : int
        Number of bad samples screened so far.
    rule : Plausibility
        The rule applied, range narrowed to ``y_range``.
    """

    def __init__(self, y_range: tuple[float, float] = PLAUSIBLE_RANGE_MM,
                 on_bad_sample: str = "hold", rule: Plausibility | None = None) -> None:
        if rule is not None and not isinstance(rule, Plausibility):
            raise MPCTypeError(f"rule must be a Plausibility or None, got {type(rule).__name__}")
        self.rule = (Plausibility() if rule is None else rule).within(y_range)
        if on_bad_sample not in _POLICIES:
            raise MPCValueError(f"on_bad_sample must be one of {_POLICIES}, got {on_bad_sample!r}")
        self.y_range = (self.rule.y_min, self.rule.y_max)
        self.on_bad_sample = on_bad_sample
        self.bad_samples = 0
        self._last_good: float | None = None
        self._gap = 1

    def is_good(self, y: Any) -> bool:
        """Whether ``y`` passes the rule (a finite real number inside the range, within the
        jump bound of the last good measurement).

        Parameters
        ----------
        y : object
            The measurement (mm).
        """
        return self.rule.reason(y, self._last_good, self._gap) is None

    def screen(self, y: Any, controller: Any, k: int) -> tuple[float, bool]:
        """Return ``(value for the controller, whether the sample was bad)``.

        Parameters
        ----------
        y : object
            The measurement of sample ``k`` (mm).
        controller : object
            The controller about to be stepped; its ``predict_output()``, if any, gives the
            estimate for a bad sample, and its ``note_bad_sample()``, if any, is called.
        k : int
            Sample index, for the error message.

        Raises
        ------
        BadMeasurementError
            A bad sample with ``on_bad_sample="raise"``, or one with no estimate at all
            (no prediction and no good measurement before it).
        """
        why = self.rule.reason(y, self._last_good, self._gap)
        if why is None:
            v = float(y)
            self._last_good, self._gap = v, 1
            return v, False
        if self.on_bad_sample == "raise":
            raise BadMeasurementError(f"measurement at sample {k} is {y!r}: {why} (on_bad_sample='raise')")
        self.bad_samples += 1
        self._gap += 1
        est = self._estimate(controller)
        if est is None:
            raise BadMeasurementError(
                f"measurement at sample {k} is {y!r} ({why}) and there is no estimate to hold "
                "(no good measurement before it and the controller has no predict_output())")
        note_bad_sample(controller)
        return est, True

    def _estimate(self, controller: Any) -> float | None:
        if isinstance(controller, PredictsOutput):
            v = controller.predict_output()
            if v is not None and math.isfinite(v):
                return float(v)
        return self._last_good
