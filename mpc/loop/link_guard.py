"""What a controller sees over a link when a measurement is missing or invalid:
:class:`LinkGuard`.

A lost, late or invalid sample never reaches the controller. Invalid is judged by the rule
of the in-process loop, :class:`mpc.plausibility.Plausibility` (NaN, infinite, outside the
range, or a jump no piston can make from the last valid sample; the controller's own rule,
:func:`mpc.plausibility.plausibility_of`). In its place the guard gives an estimate, counts
the substitution and tells the controller (``note_bad_sample()``), as
:class:`mpc.plausibility.MeasurementGuard` does for the in-process loop:

* controllers of the DMC family (anything with ``free_response``, ``du_past`` and a
  step-response ``model``): the model's one-step prediction of ``y(t)``, i.e. the free
  response computed at ``t − 1`` (paper eq 15, or the increment form for an integrating
  model, with the disturbance of ``t − 1`` held, eq 13) plus the effect ``g₁·Δu(t−1)`` of
  the move applied at ``t − 1``. This is the prediction the controller itself made: for an
  integrating model it carries the measured increment ``y(t−1) − y(t−2)`` forward, where
  ``DMC.predict_output`` (used by :class:`mpc.plausibility.MeasurementGuard` in process)
  holds the position disturbance instead; on a link, where several samples in a row may
  be lost, the controller's own free response is the consistent choice;
* any other controller: the last value it was given (hold).

After ``max_losses`` consecutive bad samples the guard *trips*: the caller must stop
calling the controller and command the safe neutral (5 V holds the piston on the bench).
"""

from __future__ import annotations

import math
from collections import Counter
from typing import Any

from .._validation import check_positive_int
from ..errors import MPCValueError
from ..plausibility import note_bad_sample, plausibility_of

__all__ = ["LinkGuard"]


def _has_model_prediction(controller: Any) -> bool:
    return (callable(getattr(controller, "free_response", None)) and hasattr(controller, "du_past")
            and hasattr(getattr(controller, "model", None), "g"))


class LinkGuard:
    """Substitute and count bad measurements; trip after ``max_losses`` in a row.

    Parameters
    ----------
    controller : object or None, optional
        The controller fed; a DMC-family controller enables the model prediction (module
        docstring). None (default): hold the last value.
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
        self._predict = _has_model_prediction(controller)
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
        """The estimate of this sample's measurement from the history (module docstring)."""
        if self._y1 is None:
            raise MPCValueError("no valid measurement seen yet: nothing to estimate from")
        if not self._predict:
            return self._y1
        c = self.controller
        d = c.du_past
        if len(d) == 0:
            return self._y1
        f = c.free_response(self._y1, d[1:], self._y2)
        est = float(f[0]) + float(c.model.g[0]) * float(d[0])
        return est if math.isfinite(est) else self._y1

    def _remember(self, y: float) -> float:
        self._y2, self._y1 = self._y1, y
        return y
