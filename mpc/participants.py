"""The two participants of a loop, checked once: the controller (:class:`mpc.protocol.Controller`),
the plant (:class:`plant.protocol.Plant`) and the one sampling period they share.

Both runners (:func:`mpc.run_closed_loop`, :func:`mpc.run_remote`) start here. The
sampling period has one owner per object: the controller's ``Ts`` (the model's for the DMC
family, the NMPC's own) and the plant's ``Ts``; a runner reads the controller's and refuses
a plant with another, with an error that names both.

Objects written against the older, looser protocols (a controller with ``step`` alone, a
plant with ``step(u, Ts)``) still run for one release through :class:`LegacyController` and
:func:`plant_stepper`, with a ``DeprecationWarning``.
"""

from __future__ import annotations

import warnings
from typing import Any, Callable

import numpy as np

from ._validation import LOOP_PERIOD_RANGE, check_period, check_real
from .constraints import NEUTRAL_COMMAND
from .errors import MPCTypeError, MPCValueError
from .protocol import Controller, CountsFallbacks, MeasuredPlant, Plant, Previews

__all__ = ["LegacyController", "as_controller", "loop_period", "plant_reader", "plant_stepper", "preview_horizon", "same_period",
           "solver_counts"]


class LegacyController:
    """A controller with ``step(y, w)`` but not the whole :class:`~mpc.protocol.Controller`
    protocol, run as one (deprecated, one release).

    Its missing parts: ``Ts`` is None (the loop's is used), ``u_prev`` its ``u_prev``, else its
    ``u0``, else :data:`~mpc.constraints.NEUTRAL_COMMAND`; ``reset`` and ``set_applied`` call
    its own when it has them.

    Parameters
    ----------
    controller : object
        The object with ``step(y, w)``.
    """

    def __init__(self, controller: Any) -> None:
        self.wrapped = controller

    @property
    def Ts(self) -> None:
        """No sampling period of its own."""
        return None

    @property
    def u_prev(self) -> Any:
        """Its command in force, as the older runners read it."""
        c = self.wrapped
        return getattr(c, "u_prev", getattr(c, "u0", NEUTRAL_COMMAND))

    def step(self, y: Any, w: Any) -> Any:
        """Its ``step``."""
        return self.wrapped.step(y, w)

    def reset(self) -> None:
        """Its ``reset()``, if it has one."""
        reset = getattr(self.wrapped, "reset", None)
        if callable(reset):
            reset()

    def set_applied(self, u: Any) -> None:
        """Its ``set_applied(u)``, if it has one."""
        hook = getattr(self.wrapped, "set_applied", None)
        if callable(hook):
            hook(u)

    def __repr__(self) -> str:
        return repr(self.wrapped)


def as_controller(controller: Any) -> Controller:
    """``controller`` itself when it satisfies :class:`~mpc.protocol.Controller`; a
    :class:`LegacyController` (with a ``DeprecationWarning``) when it has ``step`` alone.

    Raises
    ------
    MPCTypeError
        No ``step(y, w)`` method.
    """
    if isinstance(controller, Controller):
        return controller
    if not callable(getattr(controller, "step", None)):
        raise MPCTypeError(f"controller must have a step(y, w) method (mpc.Controller), got "
                           f"{type(controller).__name__}")
    warnings.warn(f"{type(controller).__name__} does not satisfy mpc.Controller (step, reset, set_applied, Ts, "
                  "u_prev): run as a legacy controller, deprecated", DeprecationWarning, stacklevel=3)
    return LegacyController(controller)


def same_period(a: float, b: float) -> bool:
    """Whether two sampling periods are equal to a relative 1e-9 (the runners' tolerance)."""
    return abs(a - b) <= 1e-9 * max(abs(a), abs(b))


def loop_period(controller: Controller, plant: Any, Ts: float | None = None) -> float:
    """The loop's sampling period: the controller's ``Ts`` (its one owner), checked against
    an explicit ``Ts`` and the plant's.

    Parameters
    ----------
    controller : Controller
        Its ``Ts`` (None for a legacy controller: then ``Ts``, else the plant's, else 0.01 s).
    plant : object
        Its ``Ts`` when it satisfies :class:`~plant.protocol.Plant`.
    Ts : float or None, optional
        An explicit period (the runners' older argument): it must equal the controller's.

    Raises
    ------
    MPCValueError
        Two of the periods differ (relative tolerance 1e-9): a model identified at one period
        predicts the wrong samples at another, silently. The message names both.
    """
    own = controller.Ts
    if own is not None:
        own = check_real("controller.Ts", own)
    if Ts is not None:
        Ts = check_period("Ts", Ts, LOOP_PERIOD_RANGE)
        if own is not None and not same_period(own, Ts):
            raise MPCValueError(
                f"Ts = {Ts:g} s of the loop differs from the controller's sampling period controller.Ts = {own:g} s "
                f"({type(controller).__name__}): run the loop at {own:g} s or build the controller on a model "
                "identified at the loop's Ts")
    plant_Ts = check_real("plant.Ts", plant.Ts) if isinstance(plant, Plant) else None
    period = own if own is not None else Ts if Ts is not None else plant_Ts if plant_Ts is not None else 0.01
    period = check_period("Ts", period, LOOP_PERIOD_RANGE)
    if plant_Ts is not None and not same_period(plant_Ts, period):
        raise MPCValueError(
            f"the plant's sampling period plant.Ts = {plant_Ts:g} s ({type(plant).__name__}) differs from the "
            f"controller's controller.Ts = {period:g} s ({type(controller).__name__}): build the plant with "
            f"Ts={period:g} or the controller for {plant_Ts:g} s")
    return period


def plant_stepper(plant: Any, Ts: float) -> Callable[[Any], Any]:
    """``u ↦ y`` for one sample: ``plant.step(u)`` for a :class:`~plant.protocol.Plant`,
    ``plant.step(u, Ts)`` for a plant of the older protocol (``DeprecationWarning``).

    Raises
    ------
    MPCTypeError
        No ``step`` method.
    """
    if isinstance(plant, Plant):
        return plant.step
    step = getattr(plant, "step", None)
    if not callable(step):
        raise MPCTypeError(f"plant must have a step(u) method (plant.protocol.Plant), got {type(plant).__name__}")
    warnings.warn(f"{type(plant).__name__} does not satisfy plant.protocol.Plant (step(u), Ts, reset): stepped "
                  "as step(u, Ts), deprecated", DeprecationWarning, stacklevel=3)
    return lambda u: step(u, Ts)


def _inner(controller: Controller) -> Any:
    return controller.wrapped if isinstance(controller, LegacyController) else controller


def preview_horizon(controller: Controller) -> int | None:
    """The number of future setpoints to hand ``controller`` with ``preview=True``: its
    horizon ``p`` (:class:`~mpc.protocol.Previews`), or None (the setpoint is held) when it
    has no integer horizon."""
    c = _inner(controller)
    if not isinstance(c, Previews):
        return None
    p = c.p
    if isinstance(p, bool) or not isinstance(p, (int, np.integer)) or p < 1:
        return None
    return int(p)


def solver_counts(controller: Controller) -> dict[str, Any]:
    """The controller's solver counts for a trajectory (:class:`~mpc.protocol.CountsFallbacks`;
    zeros for a controller that counts none): ``fallbacks``, ``relaxed_steps``,
    ``relaxed_excursion``."""
    c = _inner(controller)
    if not isinstance(c, CountsFallbacks):
        return {"fallbacks": 0, "relaxed_steps": 0, "relaxed_excursion": 0.0}
    return {"fallbacks": int(c.fallback_count or 0), "relaxed_steps": int(c.relaxed_count or 0),
            "relaxed_excursion": float(c.relaxed_excursion_max or 0.0)}


def plant_reader(plant: Any) -> Callable[[], Any] | None:
    """``plant.measure`` for a :class:`~plant.protocol.MeasuredPlant` (or a plant of the
    older protocol with ``measure()``), else None: the runner then spends one sample to get
    the first measurement."""
    if isinstance(plant, MeasuredPlant):
        return plant.measure
    if isinstance(plant, Plant):
        return None
    measure = getattr(plant, "measure", None)     # the older protocol (deprecated with it)
    return measure if callable(measure) else None
