"""The loop's guards of the measurements, in process (:class:`MeasurementGuard`) and on a link
(:class:`LinkGuard`): every sample is judged by the controller's plausibility rule
(:mod:`mpc.plausibility`) before the controller is stepped, and a bad one is counted and
replaced by one rule, :func:`stand_in`: the controller's own prediction of the output, or the
last good measurement for a controller without one. In process ``on_bad_sample="raise"``
raises instead; on a link, where samples go missing as well, the guard *trips* after
``max_losses`` bad samples in a row and the caller commands the safe neutral (5 V holds the
piston on the bench)."""

from __future__ import annotations

import math
from collections import Counter
from typing import Any

from .._validation import check_positive_int
from ..errors import MPCTypeError, MPCValueError
from ..plausibility import PLAUSIBLE_RANGE_MM, BadMeasurementError, Plausibility, note_bad_sample, plausibility_of
from ..protocol import PredictsOutput

__all__ = ["MeasurementGuard", "LinkGuard", "stand_in"]


def stand_in(controller: Any, last: float | None,
             y_range: tuple[float, float] = PLAUSIBLE_RANGE_MM) -> float | None:
    """The value a bad sample is replaced by, in process and on a link alike: the controller's
    own prediction of the output (``predict_output()``, :class:`mpc.protocol.PredictsOutput`:
    the DMC family's model prediction from the last measurement and the moves applied since,
    paper eqs 13-15), when it gives a finite one, within ``y_range``; else ``last``, the last
    good value (hold).

    Parameters
    ----------
    controller : Controller or None
        The controller fed.
    last : float or None
        The last good value (None: none yet).
    y_range : (float, float), optional
        The guard's plausible range (mm): a prediction is clipped into it, so a run of
        stand-ins that carries a slope (:meth:`mpc.DMC.predict_output`) never leaves what the
        guard would accept as a measurement. Default :data:`mpc.plausibility.PLAUSIBLE_RANGE_MM`.
    """
    if isinstance(controller, PredictsOutput):
        v = controller.predict_output()
        if v is not None and math.isfinite(v):
            return min(max(float(v), y_range[0]), y_range[1])
    return last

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
        return stand_in(controller, self._last_good, self.y_range)


class LinkGuard:
    """Substitute and count bad measurements; trip after ``max_losses`` in a row.

    Parameters
    ----------
    controller : Controller or None, optional
        The controller fed; one that predicts its output (:class:`mpc.protocol.PredictsOutput`)
        gives the estimate of a bad sample, as in process. None (default): hold the last value.
    max_losses : int, optional
        Consecutive bad samples that trip the guard, ``>= 1``. Default 10.
    y_range : (float, float) or None, optional
        Plausible measurements (mm); a value outside is invalid. Default None: the range of
        the controller's rule (:func:`mpc.plausibility.plausibility_of`).

    Attributes
    ----------
    counts : collections.Counter
        Bad samples by reason: ``missing`` (none arrived in time) and ``invalid``.
    substituted : int
        Samples where an estimate was given in place of the measurement.
    consecutive : int
        Current run of bad samples.
    tripped : bool
        Whether the guard tripped (stays tripped until :meth:`reset`).
    """

    def __init__(self, controller: Any = None, max_losses: int = 10,
                 y_range: tuple[float, float] | None = None) -> None:
        self.max_losses = check_positive_int("max_losses", max_losses)
        self.rule = plausibility_of(controller, y_range)
        self.y_range = (self.rule.y_min, self.rule.y_max)
        self.controller = controller
        self.reset()

    def reset(self) -> None:
        """Zero the counters, forget the history and clear a trip."""
        self.counts: Counter[str] = Counter()
        self.substituted = 0
        self.consecutive = 0
        self.tripped = False
        self._y1: float | None = None   # value given at t-1
        self._y2: float | None = None   # value given at t-2
        self._last_valid: float | None = None
        self._verdict: tuple[float | None, bool] | None = None   # (sample, verdict) of the last admit
        self._gap = 1                   # samples since the last valid one

    def is_valid(self, y: float | None) -> bool:
        """Whether ``y`` may be passed to the controller as it is (the rule, judged from the
        last valid sample; for the sample :meth:`admit` has just taken, the verdict it gave).

        Parameters
        ----------
        y : float or None
            The measurement (None: nothing arrived).
        """
        last = self._verdict
        if last is not None and (y is last[0] or y == last[0]):
            return last[1]          # the sample just admitted: the verdict admit gave it
        return y is not None and self.rule.reason(y, self._last_valid, self._gap) is None

    def admit(self, y: float | None) -> float | None:
        """The value to give the controller for this sample.

        Parameters
        ----------
        y : float or None
            What arrived for this sample (None: nothing in time).

        Returns
        -------
        float or None
            ``y`` itself if valid, else an estimate. None when there is nothing to give:
            the guard has tripped (command the safe neutral) or no valid sample has been
            seen yet (hold the command).
        """
        self._verdict = None
        valid = self.is_valid(y)
        self._verdict = (y, valid)
        if valid and y is not None:
            self.consecutive = 0
            self._last_valid, self._gap = float(y), 1
            return self._remember(float(y))
        self.counts["missing" if y is None else "invalid"] += 1
        self.consecutive += 1
        self._gap += 1
        if self.consecutive >= self.max_losses:
            self.tripped = True
        if self.tripped or self._y1 is None:
            return None
        self.substituted += 1
        note_bad_sample(self.controller)
        return self._remember(self.estimate())

    def estimate(self) -> float:
        """The estimate of this sample's measurement: the controller's own prediction, else the
        last value given (:func:`stand_in`, the rule of the in-process guard too)."""
        if self._y1 is None:
            raise MPCValueError("no valid measurement seen yet: nothing to estimate from")
        est = stand_in(self.controller, self._y1, self.y_range)
        return self._y1 if est is None else est

    def _remember(self, y: float) -> float:
        self._y2, self._y1 = self._y1, y
        return y
