"""Stick-slip compensation for the DMC family and PD: dead-band inverse, hold band, Coulomb
feed-forward.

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

* **Pulse stage** (optional, ``pulse``, :mod:`mpc.pulse`). The smooth command still ends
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
from dataclasses import dataclass, field
from typing import Any, Callable

from identification.dead_band import DeadBand

from ._validation import check_positive, check_real
from .constraints import Constraints
from .errors import MPCTypeError, MPCValueError
from .pulse import PulsePositioner, PulseState

__all__ = ["StickSlipCompensation", "CompensationState"]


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
        against an over-estimated band. Default 1.0.
    rest_mm : float, optional
        A sample-to-sample change at most this counts as at rest (mm, ``>= 0``; above the
        sensor's resolution and noise). Default 0.002.
    du_max : float or None, optional
        Slew limit of the applied command (V per sample, ``> 0``); None (default) takes the
        controller's (the constrained DMC's constraints; none for DMC and PD).
    pulse : PulsePositioner or None, optional
        Fine positioning by breakaway pulses (:mod:`mpc.pulse`) once the piston rests near
        the setpoint; it replaces the hold band (it holds within its tolerance, ``hold`` by
        default). None (default): the hold band alone.
    """

    dead_band: Any
    hold: float = 0.04
    release: float = 0.1
    blend: float = 0.05
    coulomb: float | None = None
    position_dependent: bool = True
    scale: float = 1.0
    rest_mm: float = 0.002
    du_max: float | None = None
    pulse: PulsePositioner | None = None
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

    def new_state(self, u0: float, u_min: float, u_max: float, du_min: float = -math.inf,
                  du_max: float = math.inf, y_min: float = -math.inf,
                  y_max: float = math.inf) -> "CompensationState":
        """A fresh run-time state for one controller (called from its ``reset``).

        Parameters
        ----------
        u0 : float
            Command applied before the first step (V).
        u_min, u_max : float
            The controller's command range (V).
        du_min, du_max : float, optional
            The controller's slew limits (V per sample); ``du_max`` of these settings, when
            given, overrides both (symmetric).
        y_min, y_max : float, optional
            Stroke limits (mm) the pulse stage must not push across. Default unbounded.
        """
        if self.du_max is not None:
            du_min, du_max = -self.du_max, self.du_max
        limits = Constraints(u_min=u_min, u_max=u_max, du_max=du_max, du_min=du_min)
        fine = None if self.pulse is None else self.pulse.new_state(
            self.hold, y_min, y_max, du=min(-du_min, du_max), w=max(self._band.widths))
        return CompensationState(self, limits, float(u0), fine)


class CompensationState:
    """Run-time state of :class:`StickSlipCompensation` for one controller (hold flag,
    last applied command, last measurement).

    Parameters
    ----------
    settings : StickSlipCompensation
        The compensation.
    limits : Constraints
        The hard command and slew limits of the applied command.
    u0 : float
        The command applied before the first step (V).
    fine : PulseState or None, optional
        The pulse stage's state, when the settings have one.
    """

    def __init__(self, settings: StickSlipCompensation, limits: Constraints, u0: float,
                 fine: PulseState | None = None) -> None:
        self.settings = settings
        self.limits = limits
        self.u_applied = u0
        self.holding = False
        self.hold_setpoint = math.nan
        self.y_prev: float | None = None
        self.holds = 0
        self.fine = fine

    def _motion(self, y: float) -> float:
        """Direction of motion since the last sample (``±1``), 0 at rest or at the first."""
        dy = 0.0 if self.y_prev is None else y - self.y_prev
        return 0.0 if abs(dy) <= self.settings.rest_mm else math.copysign(1.0, dy)

    def _update_hold(self, y: float, w: float, moving: float) -> bool:
        """Hysteresis of the hold band; returns whether the controller is held."""
        s = self.settings
        e = abs(w - y)
        if self.holding and (w != self.hold_setpoint or e > s.release):
            self.holding = False
        elif not self.holding and e <= s.hold and not moving and self.y_prev is not None:
            self.holding, self.hold_setpoint = True, w
            self.holds += 1
        return self.holding

    def _target(self, y: float, w: float, moving: float, propose: Callable[[], float]) -> float:
        """The applied command wanted before the hard limits: the pulse stage's, the hold's
        neutral, or the dead-band inverse of the controller's proposal."""
        s = self.settings
        u_n = s.neutral
        if self.fine is not None:
            offset = self.fine.target(y, w, moving if self.y_prev is not None else 1.0, s.band_widths)
            if offset is not None:
                return u_n + offset
        elif self._update_hold(y, w, moving):
            return u_n
        return u_n + s.inverse(propose() - u_n, y, moving)

    def command(self, y: float, w: float, propose: Callable[[], float]) -> tuple[float, float]:
        """One sample: the applied command and the model command it stands for (V).

        Parameters
        ----------
        y : float
            Measured position (mm).
        w : float
            The setpoint of this sample (mm).
        propose : callable
            ``() -> u_c``: the controller's own command for this sample (called only
            outside the hold, so a held controller chooses no move).

        Returns
        -------
        (float, float)
            ``(u_a, u_c)``: the applied command, inside the hard limits, and the model
            command it corresponds to (:meth:`StickSlipCompensation.forward`).
        """
        s = self.settings
        moving = self._motion(y)
        u_n = s.neutral
        target = self._target(y, w, moving, propose)
        u_a = self.u_applied + self.limits.clip_move(target - self.u_applied, self.u_applied)
        u_c = u_n + s.forward(u_a - u_n, y, moving)
        self.u_applied, self.y_prev = u_a, y
        return u_a, u_c
