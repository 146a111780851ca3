"""Screening of measurements at the controller boundary: what counts as a bad sample, and
what the closed loop does with one.

One rule judges every sample, :class:`Plausibility`: a measurement is *bad* when it is not a
finite number, lies outside a plausible range (mm), or jumps from the last good measurement
by more than the largest distance the piston can travel in the samples between them. The
jump bound comes from the physics of the controller's family:

* the bench's parameters (:meth:`Plausibility.from_bench`, the NMPC and PD): the stroke
  ``[0, L]`` and the terminal speed under the largest pneumatic force (module function
  :func:`bench_max_speed`);
* an identified step-response model and its command range (:meth:`Plausibility.from_model`,
  the DMC family): the largest output change per sample the linear model can produce with
  commands inside the range.

Both bounds are widened by :data:`SPEED_SAFETY` (the bench is nonlinear, a model is fitted
around mid speeds) and by a tolerance for the scale's noise. A sample beyond them is a sensor
glitch or a unit mistake, never a position. The absolute range :data:`PLAUSIBLE_RANGE_MM` =
±100 m, far outside any stroke, is what every controller's ``step`` refuses on its own (no
history needed).

:class:`MeasurementGuard` is the one mechanism :func:`mpc.run_closed_loop` uses, and
:class:`mpc.measurement_guard.LinkGuard` judges by the same rule on a link: a bad sample is
counted and replaced by the controller's own estimate of the output
(``controller.predict_output()``, which the DMC family has: its model's prediction of
``y(t)`` from the last good measurement and the moves applied since), or, for a controller
without one, by the last good measurement (hold). ``on_bad_sample="raise"`` raises instead.
Before the controller is stepped with a stand-in, its ``note_bad_sample()`` (if it has one)
is called: an on-line estimator (:class:`mpc.SelfTuningDMC`) then does not learn from it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from plant.params import CylinderParams

from ._validation import check_positive, check_real
from .errors import MPCTypeError, MPCValueError
from .protocol import JudgesMeasurements, NotesBadSamples, PredictsOutput
from .step_response import StepResponse

__all__ = ["PLAUSIBLE_RANGE_MM", "SPEED_SAFETY", "BadMeasurementError", "MeasurementGuard", "Plausibility",
           "bench_max_speed", "check_measurement", "note_bad_sample", "plausibility_of"]

#: Measurements outside this range (mm) are refused by the controllers and counted as bad
#: samples by the closed loop: ±100 m, far beyond any physical stroke.
PLAUSIBLE_RANGE_MM: tuple[float, float] = (-1.0e5, 1.0e5)

#: Factor on the largest speed of the physics or the model in the jump bound of
#: :class:`Plausibility` (a sample that needs more is a glitch).
SPEED_SAFETY = 2.0

#: Allowance (mm) added to the jump bound and to the stroke for the scale's resolution
#: and small glitches of no consequence.
TOLERANCE_MM = 1.0

_POLICIES = ("hold", "raise")


class BadMeasurementError(MPCValueError):
    """A measurement is not finite, outside the plausible range or an impossible jump."""


def bench_max_speed(params: CylinderParams) -> float:
    """An upper bound of the piston's speed on a bench (mm/s), from the physics (eqs 1-4).

    No chamber pressure exceeds the supply nor falls below vacuum, so no net pneumatic force
    exceeds ``F = P_supply·A``; friction only slows the piston. From rest the speed then stays
    below the terminal speed ``F/B`` of the viscous friction, and below
    ``sqrt(2·F·L/M)``, the speed ``F`` gives the mass over the whole stroke.

    Parameters
    ----------
    params : plant.CylinderParams
        The bench.

    Returns
    -------
    float
        The bound in mm/s.
    """
    if not isinstance(params, CylinderParams):
        raise MPCTypeError(f"params must be a CylinderParams, got {type(params).__name__}")
    force = params.P_supply * params.A
    v = math.sqrt(2.0 * force * params.L / params.M)
    if params.B > 0.0:
        v = min(v, force / params.B)
    return 1000.0 * v


def _model_step_bound(model: StepResponse, u_min: float, u_max: float) -> float:
    """The largest output change per sample (mm) of ``model`` with commands in the range.

    The output change is ``Δy(t) = Σ_i h_i·Δu(t−i)`` with the increments ``h`` of the step
    response (:meth:`StepResponse.extended_increments`: held at ``h_N`` by an integrating
    model, 0 by a stable one); summed by parts against the middle of the range,
    ``Δy(t) = Σ_i (h_i − h_{i−1})·(u(t−i) − ū)``, so ``|Δy| <= (u_max − u_min)/2 ·
    Σ_i |h_i − h_{i−1}|``, the velocity gain times half the range for a monotone response.
    """
    h = np.concatenate([[0.0], model.extended_increments(model.N + 1)])
    return 0.5 * (u_max - u_min) * float(np.sum(np.abs(np.diff(h))))


@dataclass(frozen=True)
class Plausibility:
    """The one rule for a bad sample: range and the largest jump between samples.

    Parameters
    ----------
    y_min, y_max : float, optional
        Plausible measurements (mm), ``y_min < y_max`` (±inf allowed); default
        :data:`PLAUSIBLE_RANGE_MM`.
    max_step : float, optional
        The largest change of the measurement per sample (mm), ``> 0``; ``inf`` (default):
        no jump bound. ``n`` samples after the last good measurement the bound is
        ``n·max_step``, so that a long outage does not lock the measurement out.

    Examples
    --------
    >>> rule = Plausibility(0.0, 500.0, max_step=30.0)
    >>> rule.reason(250.0, last_good=240.0) is None
    True
    >>> rule.reason(290.0, last_good=240.0)
    'jumps 50 mm from the last good measurement 240 mm in 1 sample(s), more than the 30 mm the piston can travel'
    """

    y_min: float = PLAUSIBLE_RANGE_MM[0]
    y_max: float = PLAUSIBLE_RANGE_MM[1]
    max_step: float = math.inf

    def __post_init__(self) -> None:
        lo = check_real("y_min", self.y_min, allow_inf=True)
        hi = check_real("y_max", self.y_max, allow_inf=True)
        if not lo < hi:
            raise MPCValueError(f"y_min must be < y_max (mm), got y_min={lo}, y_max={hi}")
        object.__setattr__(self, "y_min", lo)
        object.__setattr__(self, "y_max", hi)
        object.__setattr__(self, "max_step", check_positive("max_step", self.max_step, unit="mm", allow_inf=True))

    @classmethod
    def from_speed(cls, max_speed: float, Ts: float,
                   y_range: tuple[float, float] = PLAUSIBLE_RANGE_MM) -> "Plausibility":
        """The rule for a piston no faster than ``max_speed``.

        Parameters
        ----------
        max_speed : float
            Largest speed (mm/s), ``> 0``.
        Ts : float
            Sampling period (s), ``> 0``.
        y_range : (float, float), optional
            Plausible measurements (mm); default :data:`PLAUSIBLE_RANGE_MM`.

        Returns
        -------
        Plausibility
            ``max_step = SPEED_SAFETY·max_speed·Ts + TOLERANCE_MM``.
        """
        v = check_positive("max_speed", max_speed, unit="mm/s")
        Ts = check_positive("Ts", Ts, unit="s")
        return cls(*_pair(y_range), max_step=SPEED_SAFETY * v * Ts + TOLERANCE_MM)

    @classmethod
    def from_bench(cls, params: CylinderParams, Ts: float) -> "Plausibility":
        """The rule of a bench: its stroke ``[0, 1000·L]`` mm widened by the tolerance
        (:data:`TOLERANCE_MM` plus six noise deviations) and :func:`bench_max_speed`.

        Parameters
        ----------
        params : plant.CylinderParams
            The bench.
        Ts : float
            Sampling period (s), ``> 0``.

        Returns
        -------
        Plausibility
        """
        v = bench_max_speed(params)
        tol = TOLERANCE_MM + 6.0 * params.noise_std
        rule = cls.from_speed(v, Ts, (-tol, 1000.0 * params.L + tol))
        return cls(rule.y_min, rule.y_max, rule.max_step + 6.0 * params.noise_std)

    @classmethod
    def from_model(cls, model: StepResponse, u_min: float, u_max: float,
                   y_range: tuple[float, float] = PLAUSIBLE_RANGE_MM) -> "Plausibility":
        """The rule of a step-response model driven within ``[u_min, u_max]``.

        Parameters
        ----------
        model : StepResponse
            The model (eq 11); the largest output change per sample it can produce with
            commands in the range (module docstring), times :data:`SPEED_SAFETY`, plus
            :data:`TOLERANCE_MM`, is the jump bound.
        u_min, u_max : float
            Command range (V); an unbounded one gives no jump bound.
        y_range : (float, float), optional
            Plausible measurements (mm); default :data:`PLAUSIBLE_RANGE_MM`.

        Returns
        -------
        Plausibility
        """
        if not isinstance(model, StepResponse):
            raise MPCTypeError(f"model must be a StepResponse, got {type(model).__name__}")
        lo = check_real("u_min", u_min, allow_inf=True)
        hi = check_real("u_max", u_max, allow_inf=True)
        step = _model_step_bound(model, lo, hi) if math.isfinite(hi - lo) else math.inf
        if not math.isfinite(step) or step <= 0.0:
            return cls(*_pair(y_range))
        return cls(*_pair(y_range), max_step=SPEED_SAFETY * step + TOLERANCE_MM)

    def within(self, y_range: tuple[float, float]) -> "Plausibility":
        """This rule with its range narrowed to ``y_range`` (mm).

        Parameters
        ----------
        y_range : (float, float)
            Plausible measurements (mm), overlapping this rule's range.

        Returns
        -------
        Plausibility
        """
        lo, hi = _pair(y_range)
        return Plausibility(max(lo, self.y_min), min(hi, self.y_max), self.max_step)

    def reason(self, y: Any, last_good: float | None = None, gap: int = 1) -> str | None:
        """Why ``y`` is a bad sample, or None for a good one.

        Parameters
        ----------
        y : object
            The measurement (mm).
        last_good : float or None, optional
            The last good measurement (mm); None: no jump test.
        gap : int, optional
            Samples since it, ``>= 1``. Default 1.

        Returns
        -------
        str or None
        """
        if isinstance(y, (bool, str, bytes)):
            return "not a real number"
        try:
            v = float(y)
        except (TypeError, ValueError):
            return "not a real number"
        if not math.isfinite(v):
            return "not finite"
        if not self.y_min <= v <= self.y_max:
            return f"outside the plausible range [{self.y_min:g}, {self.y_max:g}] mm"
        if last_good is not None and abs(v - last_good) > gap * self.max_step:
            return (f"jumps {abs(v - last_good):g} mm from the last good measurement {last_good:g} mm "
                    f"in {gap} sample(s), more than the {gap * self.max_step:g} mm the piston can travel")
        return None


def _pair(y_range: Any) -> tuple[float, float]:
    try:
        lo, hi = (check_real("y_range", v, allow_inf=True) for v in y_range)
    except (TypeError, ValueError):
        raise MPCValueError(f"y_range must be a pair (low, high) in mm with low < high, got {y_range!r}") from None
    if not lo < hi:
        raise MPCValueError(f"y_range must be a pair (low, high) in mm with low < high, got {y_range!r}")
    return lo, hi


def plausibility_of(controller: Any, y_range: tuple[float, float] | None = None) -> Plausibility:
    """The rule a guard applies in front of ``controller``: its own ``plausibility``
    (the DMC family, PD, the NMPC adapters, the self-tuning DMC), else the range alone;
    narrowed to ``y_range`` when given.

    Parameters
    ----------
    controller : object
        The controller fed.
    y_range : (float, float) or None, optional
        Plausible measurements (mm) to narrow the rule to.

    Returns
    -------
    Plausibility
    """
    rule = controller.plausibility if isinstance(controller, JudgesMeasurements) else None
    if not isinstance(rule, Plausibility):
        rule = Plausibility()
    return rule if y_range is None else rule.within(y_range)


def note_bad_sample(controller: Any) -> None:
    """Tell ``controller`` (its ``note_bad_sample()``, if any) that its next measurement is a
    stand-in for a bad sample.

    Parameters
    ----------
    controller : object
        The controller about to be stepped with an estimate.
    """
    if isinstance(controller, NotesBadSamples):
        controller.note_bad_sample()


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
