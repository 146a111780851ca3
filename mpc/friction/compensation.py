"""Stick-slip compensation: dead-band inverse, hold band, Coulomb feed-forward, the settings
and their run-time state (the wrapper that applies them to any controller is
:class:`mpc.friction.CompensatedController`).

Why: with the piston at rest the pneumatic force ``2·b·A·(u − u_n)`` must exceed the static
friction before anything moves (the dead band of :mod:`identification.dead_band`), and
once it moves the friction drops to the Coulomb level. A controller with integral action
(DMC's constant-disturbance update, paper eq 13, is one) then ramps its command through the
band, breaks away, slips past the target and repeats: a friction limit cycle
(Armstrong-Hélouvry & Amin, Automatica 1996). The compensation removes its two causes:

* **Dead-band inverse.** The controller's command ``u_c`` (its *model* command) is mapped
  to the applied one so that a move it asks for is not swallowed by the band:
  ``δ_a = δ_c + w·sign(δ_c)`` with ``δ = u − u_n`` and ``w`` the band's half-width on
  that side (at the measured position when the band was measured at several positions),
  blended linearly to zero inside ``|δ_c| < blend`` so the map is continuous.
* **Coulomb feed-forward** (optional, ``coulomb``). While the piston slides in direction
  ``s``, the friction to beat is the Coulomb force, so ``δ_a = δ_c + s·coulomb``: the
  plant then answers ``δ_c`` with a velocity about proportional to it in both directions
  (braking included), as the linear step-response model assumes.
* **Hold band with hysteresis.** Once the piston rests within ``hold`` mm of the setpoint,
  the command goes to neutral (inside the band: the piston stays stuck) and the
  controller stops choosing moves, so its disturbance estimate is not integrated; it
  resumes when the setpoint changes or the error exceeds ``release``.

* **Pulse stage** (optional, ``pulse``, :mod:`mpc.friction.pulse`). The smooth command still ends
  every breakaway in a slip longer than the hold band; once the piston rests near the
  setpoint, short breakaway pulses sized from a jump map learnt online replace the
  controller's moves and stop within the tolerance. It takes the hold band's place.

What the model history records
------------------------------
The DMC's history holds the *model* command ``u_c`` (the controller's own moves), not the
applied one: with the inverse in front, the bench seen from ``u_c`` is the linear
integrating plant the step response describes, whereas the applied command jumps by the
band's width ``2·w`` at each reversal without any corresponding motion; recording those
jumps would make the free response (eqs 15-16) predict motion that friction eats. During the
hold and the pulse stage the controller chooses no move and the history records the model
command of the applied one, as for a cut command: a pulse returns to neutral, so its moves
sum to zero and enter the prediction only through a transient that fades within the model
horizon ``N``. When a
hard limit cuts the applied command (range, slew), the history records the model command
that the *applied* one corresponds to (the exact inverse of the map), so the prediction
stays consistent with what reached the bench and nothing winds up.

Hard limits
-----------
The applied command passes last through :meth:`mpc.Constraints.clip_move` with the
controller's voltage range and slew limits (the constrained DMC's, or ``du_max`` given
here): the band's jump is spread over several samples when the slew limit is tight. For
:class:`mpc.ConstrainedDMC` the stroke limits are met because the QP plans the model
command ``u_c`` against the model (whose input the inverse linearises) with the stroke
constraints, and the compensation only adds the force the friction takes (``w`` at
breakaway, ``coulomb`` while sliding) in the direction the plan asks for or the piston
moves, and holds neutral inside the band.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable

from identification.dead_band import DeadBand

from .._validation import check_positive, check_real, first_setpoint
from ..constraints import Constraints
from ..errors import MPCTypeError, MPCValueError
from ..plausibility import PLAUSIBLE_RANGE_MM, Plausibility, check_measurement
from ..protocol import Controller, ForwardsCounts, HasLimits, JudgesMeasurements, PredictsOutput, TwoPhaseController
from .pulse import PulsePositioner
from .state import CompensationState

__all__ = ["StickSlipCompensation", "CompensatedController", "CompensationState", "DEFAULT_PULSE"]

#: The pulse stage of the default compensation (its default settings).
DEFAULT_PULSE = PulsePositioner()


@dataclass(frozen=True)
class StickSlipCompensation:
    """Settings of the stick-slip compensation (module docstring); shared by controllers.

    Parameters
    ----------
    dead_band : identification.DeadBand or (float, float)
        The band (from :func:`identification.estimate_dead_band`), or its absolute sides
        ``(lower, upper)`` in V (neutral then their midpoint).
    hold : float, optional
        Enter the hold when the piston rests within this distance of the setpoint (mm,
        ``> 0``). Default 0.04.
    release : float, optional
        Leave it when the error exceeds this (mm, ``> hold``). Default 0.1.
    blend : float, optional
        Half-width of the linear blend of the inverse around neutral (V, ``> 0``). Default 0.05.
    coulomb : float or None, optional
        Coulomb feed-forward while sliding (V, ``>= 0``): the command offset that balances
        the sliding friction (``F_c/(2·b·A)``, about 0.75 of the band on the bench). None
        (default) uses the dead-band inverse while sliding too.
    position_dependent : bool, optional
        Use the band at the measured position (:meth:`DeadBand.at`) rather than its
        medians. Default True.
    scale : float, optional
        Fraction of the band the inverse adds (``0 < scale <= 1.5``); below 1 leaves margin
        against an over-estimated band. Default 0.5: with the pulse stage the configuration
        that reaches the precision targets (``docs/pulse.md``); 1.0 adds the whole band.
    rest_mm : float, optional
        A sample-to-sample change at most this counts as at rest (mm, ``>= 0``; above the
        sensor's resolution and noise). Default 0.002.
    du_max : float or None, optional
        Slew limit of the applied command (V per sample, ``> 0``); None (default) takes the
        controller's (the constrained DMC's constraints; none for DMC and PD).
    pulse : PulsePositioner or None, optional
        Fine positioning by breakaway pulses (:mod:`mpc.friction.pulse`) once the piston rests near
        the setpoint; it replaces the hold band (it holds within its tolerance, ``hold`` by
        default). Default ``PulsePositioner()``, the configuration that reaches the precision
        targets (``docs/pulse.md``); None: the hold band alone.
    """

    dead_band: Any
    hold: float = 0.04
    release: float = 0.1
    blend: float = 0.05
    coulomb: float | None = None
    position_dependent: bool = True
    scale: float = 0.5
    rest_mm: float = 0.002
    du_max: float | None = None
    pulse: PulsePositioner | None = DEFAULT_PULSE
    _band: DeadBand = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        db = self.dead_band
        if not isinstance(db, DeadBand):
            try:
                lo, hi = (check_real("dead_band[0]", db[0]), check_real("dead_band[1]", db[1]))
            except (TypeError, IndexError, KeyError):
                raise MPCTypeError("dead_band must be an identification.DeadBand or a pair (lower, upper) "
                                   f"in V, got {db!r}") from None
            if not lo < hi:
                raise MPCValueError(f"dead_band must have lower < upper, got ({lo}, {hi})")
            db = DeadBand(lower=lo, upper=hi, neutral=0.5 * (lo + hi))
        object.__setattr__(self, "_band", db)
        hold = check_positive("hold", self.hold, unit="mm")
        release = check_real("release", self.release)
        if not release > hold:
            raise MPCValueError(f"release must be > hold = {hold} mm, got {release}")
        blend = check_positive("blend", self.blend, unit="V")
        if self.coulomb is not None and check_real("coulomb", self.coulomb) < 0.0:
            raise MPCValueError(f"coulomb must be >= 0 V or None, got {self.coulomb}")
        if not isinstance(self.position_dependent, bool):
            raise MPCTypeError(f"position_dependent must be a bool, got {type(self.position_dependent).__name__}")
        scale = check_real("scale", self.scale)
        if not 0.0 < scale <= 1.5:
            raise MPCValueError(f"scale must be in (0, 1.5], got {scale}")
        rest = check_real("rest_mm", self.rest_mm)
        if rest < 0.0:
            raise MPCValueError(f"rest_mm must be >= 0 mm, got {rest}")
        if self.du_max is not None:
            check_positive("du_max", self.du_max, unit="V")
        if self.pulse is not None and not isinstance(self.pulse, PulsePositioner):
            raise MPCTypeError(f"pulse must be a PulsePositioner or None, got {type(self.pulse).__name__}")
        for name, v in (("hold", hold), ("release", release), ("blend", blend), ("scale", scale), ("rest_mm", rest)):
            object.__setattr__(self, name, v)

    @property
    def band(self) -> DeadBand:
        """The dead band used (a pair given as ``dead_band`` becomes a :class:`DeadBand`)."""
        return self._band

    @property
    def neutral(self) -> float:
        """The neutral command (V), the band's centre."""
        return self._band.neutral

    def widths(self, y: float) -> tuple[float, float]:
        """Half-widths ``(below, above)`` the inverse adds at position ``y`` (V, scaled).

        Parameters
        ----------
        y : float
            Measured position (mm).
        """
        lo, hi = self.band_widths(y)
        return self.scale * lo, self.scale * hi

    def band_widths(self, y: float) -> tuple[float, float]:
        """Half-widths ``(below, above)`` of the band at position ``y`` (V, not scaled: the
        pulse stage's breakaway levels).

        Parameters
        ----------
        y : float
            Measured position (mm).
        """
        lo, hi = self._band.at(y) if self.position_dependent else self._band.widths
        return max(lo, 0.0), max(hi, 0.0)

    def inverse(self, delta: float, y: float, moving: float) -> float:
        """The applied offset from neutral for the model offset ``delta`` (V).

        Parameters
        ----------
        delta : float
            ``u_c − u_n``, the controller's command relative to neutral (V).
        y : float
            Measured position (mm), for a position-dependent band.
        moving : float
            Direction the piston slides in (``+1``, ``−1``) or 0 at rest.
        """
        if moving and self.coulomb is not None:
            return delta + moving * self.coulomb
        lo, hi = self.widths(y)
        w = hi if delta >= 0.0 else lo
        if abs(delta) < self.blend:
            return delta * (1.0 + w / self.blend)
        return delta + math.copysign(w, delta)

    def forward(self, delta_a: float, y: float, moving: float) -> float:
        """The exact inverse of :meth:`inverse`: the model offset an applied offset stands for (V).

        Parameters
        ----------
        delta_a : float
            ``u_a − u_n``, the applied command relative to neutral (V).
        y : float
            Measured position (mm).
        moving : float
            As for :meth:`inverse`.
        """
        if moving and self.coulomb is not None:
            return delta_a - moving * self.coulomb
        lo, hi = self.widths(y)
        w = hi if delta_a >= 0.0 else lo
        if abs(delta_a) < self.blend + w:
            return delta_a * self.blend / (self.blend + w)
        return delta_a - math.copysign(w, delta_a)

    def new_state(self, u0: float, constraints: Constraints | float, *legacy: float) -> "CompensationState":
        """A fresh run-time state for one controller (called when the wrapper resets).

        Parameters
        ----------
        u0 : float
            Command applied before the first step (V).
        constraints : Constraints
            The wrapped controller's limits, whole: its voltage range and slew limits bound
            the applied command (``du_max`` of these settings, when given, overrides the
            slew limits, symmetric), its stroke limits bound the pulse stage. Deprecated
            (``DeprecationWarning``): the scalar ``u_min``, with the rest in ``legacy``.
        *legacy : float
            Deprecated: ``u_max[, du_min, du_max, y_min, y_max]`` after a scalar ``u_min``.
        """
        if isinstance(constraints, Constraints):
            if legacy:
                raise MPCTypeError("new_state takes (u0, constraints): the limits travel whole")
            limits = constraints
        else:
            warnings.warn("new_state(u0, u_min, u_max, ...) is deprecated: pass the controller's Constraints",
                          DeprecationWarning, stacklevel=2)
            lo, hi, du_min, du_max, y_min, y_max = (constraints, *legacy, *(-math.inf, math.inf, -math.inf,
                                                                              math.inf)[len(legacy) - 1:])
            limits = Constraints(u_min=lo, u_max=hi, du_min=du_min, du_max=du_max, y_min=y_min, y_max=y_max)
        if self.du_max is not None:
            limits = Constraints(u_min=limits.u_min, u_max=limits.u_max, du_max=self.du_max,
                                 y_min=limits.y_min, y_max=limits.y_max)
        fine = None if self.pulse is None else self.pulse.new_state(
            self.hold, limits.y_min, limits.y_max, du=min(-limits.du_min, limits.du_max), w=max(self._band.widths),
            rest_mm=self.rest_mm)
        return CompensationState(self, limits, float(u0), fine)

    def wrap(self, controller: Controller) -> "Controller":
        """The controller with this compensation around it
        (:class:`mpc.friction.CompensatedController`).

        Parameters
        ----------
        controller : Controller
            Any controller with its limits as ``.constraints``.
        """
        return CompensatedController(controller, self)


class CompensatedController(ForwardsCounts):
    """Any controller with the stick-slip compensation around it (module docstring); itself a
    :class:`~mpc.protocol.Controller`.

    Each sample the compensation decides first: inside the hold band or while the pulse
    stage positions, the applied command is its own and the controller chooses no move;
    otherwise the controller's command (its *model* command) is mapped through the dead-band
    inverse. The applied command is then clipped to the controller's hard limits, and the
    controller records the model command that the applied one stands for
    (:meth:`StickSlipCompensation.forward`). A controller that splits its step
    (:class:`~mpc.protocol.TwoPhaseController`: the DMC family) is asked for its command
    only outside the hold and records once; any other is stepped every sample and told the
    model command with ``set_applied``.

    Parameters
    ----------
    controller : Controller
        The controller to wrap; its ``constraints`` (a :class:`~mpc.constraints.Constraints`)
        bound the applied command and the pulses.
    compensation : StickSlipCompensation
        The settings.

    Attributes
    ----------
    controller : Controller
        The wrapped controller (its ``u_prev`` is the model command, :attr:`u_model`).
    compensation : StickSlipCompensation
    """

    def __init__(self, controller: Controller, compensation: StickSlipCompensation) -> None:
        if not isinstance(compensation, StickSlipCompensation):
            raise MPCTypeError(f"compensation must be a StickSlipCompensation, got {type(compensation).__name__}")
        if not isinstance(controller, Controller):
            raise MPCTypeError("controller must satisfy mpc.Controller (step, reset, set_applied, Ts, u_prev), "
                               f"got {type(controller).__name__}")
        limits = controller.constraints if isinstance(controller, HasLimits) else None
        if not isinstance(limits, Constraints):
            raise MPCTypeError(f"controller must carry its limits as .constraints (a Constraints), "
                               f"{type(controller).__name__} has {type(limits).__name__}")
        self.controller = controller
        self.compensation = compensation
        self._two_phase = isinstance(controller, TwoPhaseController)
        self._comp = compensation.new_state(controller.u_prev, limits)

    # ------------------------------------------------------------------ the protocol
    @property
    def Ts(self) -> float:
        """The wrapped controller's sampling period (s)."""
        return self.controller.Ts

    @property
    def constraints(self) -> Constraints:
        """The wrapped controller's limits."""
        return self.controller.constraints   # type: ignore[attr-defined]

    @property
    def u_prev(self) -> float:
        """The last applied (compensated) command (V)."""
        return self._comp.u_applied

    @property
    def u_model(self) -> float:
        """The last model command: what the wrapped controller's history holds (V)."""
        return float(self.controller.u_prev)

    @property
    def u0(self) -> float:
        """The wrapped controller's initial command (V)."""
        return float(self.controller.u0)     # type: ignore[attr-defined]

    def reset(self, u0: float | None = None) -> None:
        """Reset the wrapped controller and the compensation's state.

        Parameters
        ----------
        u0 : float or None, optional
            Command before the next step (V), passed to the wrapped controller's ``reset``;
            None (default) keeps its own.
        """
        if u0 is None:
            self.controller.reset()
        else:
            self.controller.reset(u0)        # type: ignore[call-arg]
        self._comp = self.compensation.new_state(self.controller.u_prev, self.constraints)

    def step(self, y: float, w: Any) -> float:
        """One sample through the compensation (class docstring); returns the applied command.

        Parameters
        ----------
        y : float
            Measured position (mm), as the wrapped controller's ``step``.
        w : float or array_like
            Setpoint or setpoint window (mm); the compensation's hold and pulses use the
            first.
        """
        y = check_measurement("y", y, PLAUSIBLE_RANGE_MM)
        w0 = first_setpoint(w)
        ctl = self.controller
        if self._two_phase:
            u_a, u_c = self._comp.command(y, w0, lambda: float(ctl.propose(y, w)))   # type: ignore[attr-defined]
            ctl.observe(y, u_c)              # type: ignore[attr-defined]
            return u_a
        proposed: list[float] = []

        def propose() -> float:
            proposed.append(float(ctl.step(y, w)))
            return proposed[-1]

        u_a, u_c = self._comp.command(y, w0, propose)
        if not proposed:                     # held: the controller still records this sample
            ctl.step(y, w)
        ctl.set_applied(self._model_command(u_c))
        return u_a

    def set_applied(self, u: float) -> None:
        """The command the plant really has (a lost packet): the compensation takes it as
        applied and the controller the model command it stands for, at the last
        measurement with the piston at rest (before the first step: ``u`` itself).

        Parameters
        ----------
        u : float
            The command in force at the plant (V).

        Raises
        ------
        MPCValueError, MPCTypeError
            ``u`` not a finite real within the voltage limits; the state is unchanged.
        """
        c = self.constraints
        u = check_real("u", u)
        if not c.u_min <= u <= c.u_max:
            raise MPCValueError(f"u must lie within the command range [{c.u_min}, {c.u_max}] V, got {u}")
        comp, s = self._comp, self.compensation
        if u == comp.u_applied:
            return
        u_model = u if comp.y_prev is None else self._model_command(s.neutral + s.forward(u - s.neutral, comp.y_prev, 0.0))
        self.controller.set_applied(u_model)
        comp.u_applied = u

    def _model_command(self, u: float) -> float:
        c = self.constraints
        return min(max(u, c.u_min), c.u_max)

    # ------------------------------------------------------------------ passed through
    def predict_output(self) -> float | None:
        """The wrapped controller's prediction of the current measurement, if it makes one."""
        ctl = self.controller
        return ctl.predict_output() if isinstance(ctl, PredictsOutput) else None

    @property
    def plausibility(self) -> Plausibility | None:
        """The wrapped controller's rule for its measurements (None if it has none)."""
        ctl = self.controller
        rule = ctl.plausibility if isinstance(ctl, JudgesMeasurements) else None
        return rule if isinstance(rule, Plausibility) else None

    def __getattr__(self, name: str) -> Any:
        # the wrapped controller's own attributes (its model, G, K, horizons, solver state)
        if name.startswith("__") or name in ("controller", "compensation", "_comp", "_two_phase"):
            raise AttributeError(name)
        return getattr(self.controller, name)

    def __repr__(self) -> str:
        return f"CompensatedController({self.controller!r}, {self.compensation!r})"
