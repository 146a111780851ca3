"""The controller protocol: what the runners, the guards, the friction wrappers and the
experiments need of a controller.

Every controller of the project satisfies :class:`Controller` (the DMC family, PD, the NMPC,
the self-tuning DMC, the compiled controller, the friction wrappers), so each of them runs in
process (:func:`mpc.run_closed_loop`) and over a link (:func:`mpc.run_remote`) alike. The
plant side is :class:`plant.protocol.Plant`, re-exported here.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

from plant.protocol import MeasuredPlant, Plant

__all__ = ["Controller", "TwoPhaseController", "PredictsOutput", "CountsFallbacks", "WrapsController",
           "JudgesMeasurements", "NotesBadSamples", "Previews", "HasLimits", "ReportsSolutions", "ForwardsCounts", "HasInputs",
           "HasOutputs", "HasModel", "Plant", "MeasuredPlant"]


@runtime_checkable
class Controller(Protocol):
    """A receding-horizon (or any sampled) controller.

    Attributes
    ----------
    Ts : float
        The sampling period (s) the controller was designed for: the model's ``Ts`` for the
        DMC family, the NMPC's own. A runner reads it from here and refuses a plant with
        another.
    u_prev : float
        The command in force at the plant (V): ``u0`` before the first step, then the last
        one returned by :meth:`step` or told by :meth:`set_applied`.
    """

    @property
    def Ts(self) -> float:
        """Sampling period (s)."""
        ...

    @property
    def u_prev(self) -> Any:
        """The command in force (V)."""
        ...

    def step(self, y: Any, w: Any) -> Any:
        """One sample: the measurement in, the command (V) to apply out.

        Parameters
        ----------
        y : float
            Measured position (mm).
        w : float or array_like
            Setpoint (mm): a scalar, or the previewed setpoints over the horizon.
        """
        ...

    def reset(self) -> None:
        """Forget the history; back to ``u0``."""
        ...

    def set_applied(self, u: Any) -> None:
        """The command the plant really has, when it is not the last one :meth:`step`
        returned (a lost packet over a link, a wrapper that changed it).

        Parameters
        ----------
        u : float
            The command in force at the plant (V).
        """
        ...


@runtime_checkable
class PredictsOutput(Protocol):
    """A controller that can predict the current measurement from its own model, which a
    loop's guard steps it with in place of a bad sample."""

    def predict_output(self) -> Any:
        """The predicted measurement (mm), or None when it has nothing to predict from."""
        ...


@runtime_checkable
class TwoPhaseController(Controller, Protocol):
    """A controller whose step splits into choosing and recording (the DMC family), so a
    wrapper can change the command before the controller records it.

    ``step(y, w)`` equals ``u = propose(y, w); observe(y, u); return u``.
    """

    def propose(self, y: Any, w: Any) -> Any:
        """The command the controller would apply at this sample; nothing is recorded.

        Parameters
        ----------
        y, w
            As :meth:`Controller.step`.
        """
        ...

    def observe(self, y: Any, u: Any) -> None:
        """Record this sample's measurement and the command applied after it.

        Parameters
        ----------
        y : float
            The measurement of this sample (mm).
        u : float
            The command applied after it (V), within the command range; the model history
            takes it.
        """
        ...


@runtime_checkable
class CountsFallbacks(Protocol):
    """A controller that counts the steps its solver could not answer as asked (the
    constrained DMC, the NMPC): the runners copy the counts into the trajectory."""

    @property
    def fallback_count(self) -> int:
        """Steps that used a fallback since construction or reset."""
        ...

    @property
    def relaxed_count(self) -> int:
        """Steps whose plan relaxed a stroke limit."""
        ...

    @property
    def relaxed_excursion_max(self) -> float:
        """The largest predicted excursion beyond a stroke limit of those plans (mm)."""
        ...


@runtime_checkable
class WrapsController(Protocol):
    """Settings of a stage that wraps a controller (the stick-slip compensation)."""

    def wrap(self, controller: Controller) -> Controller:
        """The controller with the stage around it.

        Parameters
        ----------
        controller : Controller
            The controller to wrap.
        """
        ...


@runtime_checkable
class JudgesMeasurements(Protocol):
    """A controller that knows which measurements are plausible (its model's or its bench's
    largest jump per sample): the loop's guards judge its measurements by that rule."""

    @property
    def plausibility(self) -> Any:
        """The rule (a :class:`mpc.plausibility.Plausibility`)."""
        ...


@runtime_checkable
class NotesBadSamples(Protocol):
    """A controller that learns from its measurements (the self-tuning DMC) and must be told
    when the next one is a guard's stand-in for a bad sample."""

    def note_bad_sample(self) -> None:
        """The next measurement passed to ``step`` is a stand-in: do not learn from it."""
        ...


@runtime_checkable
class Previews(Protocol):
    """A controller with a prediction horizon, to which a runner with ``preview=True`` hands
    the future setpoints ``w(t+1..t+p)``."""

    @property
    def p(self) -> int:
        """Prediction horizon (samples)."""
        ...


@runtime_checkable
class HasLimits(Protocol):
    """A controller that carries its limits whole (a :class:`mpc.constraints.Constraints`),
    which a wrapper around it (the friction stages) keeps too."""

    @property
    def constraints(self) -> Any:
        """The limits (a :class:`mpc.constraints.Constraints`)."""
        ...


@runtime_checkable
class ReportsSolutions(Protocol):
    """A controller that keeps the QP and the solution of its last step (the constrained DMC),
    which the solver benchmark checks."""

    @property
    def last_solution(self) -> Any:
        """The last step's :class:`mpc.qp.Solution` (or None)."""
        ...

    @property
    def last_problem(self) -> Any:
        """The last step's :class:`mpc.qp.QPProblem` (or None)."""
        ...


class ForwardsCounts:
    """Mixin of a wrapper around a controller (the self-tuning DMC, the friction wrappers): its
    fallback and relaxed-plan counts (:class:`CountsFallbacks`) are those of the controller it
    wraps, ``self.controller``, or zero when that one counts none."""

    controller: Any

    @property
    def fallback_count(self) -> int:
        """The wrapped controller's fallback steps (0 if it counts none)."""
        ctl = self.controller
        return int(ctl.fallback_count or 0) if isinstance(ctl, CountsFallbacks) else 0

    @property
    def relaxed_count(self) -> int:
        """The wrapped controller's relaxed plans (0 if it counts none)."""
        ctl = self.controller
        return int(ctl.relaxed_count or 0) if isinstance(ctl, CountsFallbacks) else 0

    @property
    def relaxed_excursion_max(self) -> float:
        """The wrapped controller's largest relaxed excursion (mm; 0 if it counts none)."""
        ctl = self.controller
        return float(ctl.relaxed_excursion_max or 0.0) if isinstance(ctl, CountsFallbacks) else 0.0


@runtime_checkable
class HasInputs(Protocol):
    """A controller of several inputs (the multivariable DMC, the independent axes)."""

    @property
    def nu(self) -> int:
        """Number of inputs (axes commanded)."""
        ...


@runtime_checkable
class HasOutputs(Protocol):
    """A controller or a reference of several outputs (a two-axis path)."""

    @property
    def ny(self) -> int:
        """Number of outputs (axes measured)."""
        ...


@runtime_checkable
class HasModel(Protocol):
    """A controller built on a step-response model (the DMC family)."""

    @property
    def model(self) -> Any:
        """Its model (a :class:`mpc.step_response.StepResponse` or a block model)."""
        ...
