"""Run-time state of the pulse stage for one controller: the phase of the cycle (settle,
preload, pulse, brake), the learnt jump maps (one per direction), the pulse in flight and
the landing precision shown; the policy (:mod:`.policies`) decides each step's rules."""

from __future__ import annotations

import math
from enum import Enum
from typing import TYPE_CHECKING, Callable

from .constants import CROSSING_REACH, PRECISION_MEMORY, PRELOAD_STEP, RELEASE, REST_MM, STROKE_SAFETY
from .jump_map import JumpMap
from .policies import FreePolicy
from .slew_limited import SlewLimitedPolicy
from .records import InFlight

if TYPE_CHECKING:
    from .settings import PulsePositioner

__all__ = ["PulseState", "Phase", "Stop"]


class Phase(str, Enum):
    """The phase of the stage's cycle (docs/pulse.md); equal to its name as a string."""

    SETTLE = "settle"
    PRELOAD = "preload"
    PULSE = "pulse"
    BRAKE = "brake"

    def __str__(self) -> str:
        return self.value


class Stop(str, Enum):
    """Why the stage holds at the current setpoint; equal to its value as a string."""

    TOLERANCE = "tolerance"
    MAX_PULSES = "max_pulses"
    MAX_WORSE = "max_worse"
    STROKE = "stroke"
    NO_CLOSER_LANDING = "no closer landing"

    def __str__(self) -> str:
        return self.value


class PulseState:
    """Run-time state of the pulse stage for one controller.

    ``stopped`` says why the stage holds at the current setpoint (:class:`Stop`, for
    diagnosis, e.g. ``benchmarks/precision.py --plateaus``): within the tolerance, after
    ``max_pulses``, after ``max_worse`` unplanned breakaways (:class:`SlewLimitedPolicy`), a
    pulse would reach a stroke limit, or no pulse is expected to land closer (the stopping
    rule, or a crossing refused by the free policy); None while it pulses or before it took
    over.

    Parameters
    ----------
    settings : PulsePositioner
        The settings, resolved (:meth:`PulsePositioner.new_state`).
    tolerance : float
        Stop pulsing within this error (mm).
    y_min, y_max : float
        Stroke limits (mm).
    du : float, optional
        The smaller magnitude of the controller's slew limits (V per sample). Default none.
    rest_mm : float, optional
        A pulse whose displacement exceeds this broke away (mm). Default
        :data:`~.constants.REST_MM`, the compensation's default.
    """

    def __init__(self, settings: "PulsePositioner", tolerance: float, y_min: float, y_max: float,
                 du: float = math.inf, rest_mm: float = REST_MM) -> None:
        self.settings = settings
        self.tolerance = tolerance
        self.y_min, self.y_max = y_min, y_max
        self.du = du
        self.rest_mm = rest_mm
        kind = settings.policy or (SlewLimitedPolicy if settings.stop_rule else FreePolicy)
        self.policy: FreePolicy = kind(settings, du)
        self.maps = {1.0: JumpMap(settings.slope0, settings.preload),
                     -1.0: JumpMap(settings.slope0, settings.preload)}
        self.engaged = False
        self.setpoint = math.nan
        self.pulses = 0          # pulses fired since engaged
        self.worse = 0           # unplanned breakaways since engaged that ended farther away
        self.total_pulses = 0
        self.misses: list[float] = []   # |jump − expected| of the last breakaways planned from a local map
        self.stopped: Stop | None = None
        self.in_flight: InFlight | None = None
        self._idle()

    def _idle(self) -> None:
        self.phase, self.count, self.rest_count = Phase.SETTLE, 0, 0
        self.in_flight = None

    def _engage(self, y: float, w: float, at_rest: bool) -> bool:
        """Take over, keep or hand back; True while the stage drives the command."""
        e = abs(w - y)
        if self.engaged and (w != self.setpoint or e > RELEASE * self.settings.capture):
            self.engaged = False
        elif not self.engaged and at_rest and e <= self.settings.capture:
            self.engaged, self.setpoint, self.pulses, self.worse, self.stopped = True, w, 0, 0, None
            for jm in self.maps.values():
                jm.fails = 0
            self._idle()
        return self.engaged

    def wanted_jump(self, e: float, y: float) -> tuple[float, float]:
        """The direction and size of the next jump for the error ``e`` at ``y`` (mm).

        Towards the setpoint, by ``|e|``; but when the smallest jump seen on that side exceeds
        ``|e|`` by more than the tolerance, the pulse cannot land there: it is aimed past the
        setpoint by the other side's smallest jump (at most ``capture/4``), from where that
        side's pulse lands (a crossing on purpose, instead of a ping-pong of pulses that cannot
        land). The policy supplies stand-ins for jumps not seen near ``y`` and may refuse the
        crossing (:meth:`FreePolicy.blocks_crossing`); then the jump is ``|e|`` (see
        :meth:`aim`).

        Parameters
        ----------
        e : float
            Error ``w − y`` (mm).
        y : float
            Position (mm).
        """
        s, d, _ = self.aim(e, y)
        return s, d

    def aim(self, e: float, y: float) -> tuple[float, float, bool]:
        """:meth:`wanted_jump`, and whether a crossing was wanted but refused by the policy's
        precision check (the error cannot be closed directly, nor crossed with a landing
        expected closer).

        Parameters
        ----------
        e : float
            Error ``w − y`` (mm).
        y : float
            Position (mm).
        """
        s = 1.0 if e > 0.0 else -1.0
        d, j_min = abs(e), self.maps[s].least_seen(y)
        other = self.maps[-s].least_seen(y)
        j_min, other = self.policy.stand_ins(self.maps[s], self.maps[-s], y, j_min, other)
        if 0.0 < other <= CROSSING_REACH * self.settings.capture and d < j_min - self.tolerance:
            if self.policy.blocks_crossing(d, self.precision):
                return s, d, True
            return s, d + other, False
        return s, d, False

    @property
    def precision(self) -> float:
        """The landing precision the stage has shown (mm): the median miss ``|jump −
        expected|`` of its last :data:`~.constants.PRECISION_MEMORY` breakaways planned from a
        local map, 0 until there are two."""
        last = sorted(self.misses[-PRECISION_MEMORY:])
        return last[len(last) // 2] if len(last) >= 2 else 0.0

    def target(self, y: float, w: float, moving: float, widths: Callable[[float], tuple[float, float]]) -> float | None:
        """The target offset from neutral for this sample (V), or None when the controller
        drives (outside the capture band, or moving before the stage took over).

        Parameters
        ----------
        y : float
            Measured position (mm).
        w : float
            Setpoint (mm).
        moving : float
            Direction of motion since the last sample (``±1``) or 0 at rest.
        widths : callable
            ``y -> (below, above)``: the band's half-widths at a position (V).
        """
        if not self._engage(y, w, not moving):
            return None
        if self.phase is Phase.SETTLE or self.in_flight is None:
            return self._settle(y, w, moving)
        pulse = self.in_flight
        s = pulse.direction
        wb = widths(y)[0 if s < 0 else 1]
        self.count += 1
        jm = self.maps[s]
        if self.phase is Phase.PRELOAD:
            if moving:      # the preload itself broke away: the band is narrower here
                jm.preload = max(jm.preload - PRELOAD_STEP, 0.0)
                self._idle()
                return 0.0
            if self.count >= self.settings.preload_samples:
                self.phase, self.count = Phase.PULSE, 0
            return s * self.policy.preload_level(jm, wb, pulse.excess, pulse.start)
        if self.phase is Phase.PULSE:
            if self.count >= self.settings.width:
                self.phase, self.count = Phase.BRAKE, 0
            return s * self.policy.pulse_level(jm, wb, pulse.excess)
        self.phase, self.count, self.rest_count = Phase.SETTLE, 0, 0   # brake: one sample
        return -s * self.settings.brake * wb

    def _settle(self, y: float, w: float, moving: float) -> float:
        """Settle at neutral until at rest; then observe the pulse in flight, and plan the next."""
        st = self.settings
        self.rest_count = 0 if moving else self.rest_count + 1
        if self.rest_count < st.rest:
            return 0.0
        if self.in_flight is not None:
            self.observe(y, w)
        e = w - y
        self.stopped = self._stop_reason(abs(e))
        if self.stopped:
            return 0.0
        s, d, blocked = self.aim(e, y)
        if blocked and self.policy.holds_when_blocked():
            self.stopped = Stop.NO_CLOSER_LANDING
            return 0.0
        jm = self.maps[s]
        a = self.policy.plan(jm, d, y)
        expected = self.policy.expect(jm, a, y)
        room = (self.y_max - y) if s > 0 else (y - self.y_min)
        if STROKE_SAFETY * expected > room:
            self.stopped = Stop.STROKE
        elif not self.policy.worth_firing(abs(e), d, expected):
            self.stopped = Stop.NO_CLOSER_LANDING
        if self.stopped:
            return 0.0
        self.in_flight = InFlight(direction=s, excess=a, start=y, error=abs(e), expected=expected,
                                  crossing=d > abs(e), warm=jm.is_local(y))
        self.phase, self.count = Phase.PRELOAD, 0
        self.pulses += 1
        self.total_pulses += 1
        return 0.0

    def _stop_reason(self, e: float) -> Stop | None:
        """Why no pulse is planned at the error ``e`` (mm), before planning one."""
        if e <= self.tolerance:
            return Stop.TOLERANCE
        if self.pulses >= self.settings.max_pulses:
            return Stop.MAX_PULSES
        if self.policy.gives_up(self.worse):
            return Stop.MAX_WORSE
        return None

    def observe(self, y: float, w: float) -> None:
        """End the pulse in flight at the position ``y`` (mm, at rest): teach its map its
        jump, record its miss when it was planned from a local map, and count an unplanned
        breakaway that ended farther from the setpoint ``w``.

        Parameters
        ----------
        y : float
            Position at rest after the pulse (mm).
        w : float
            Setpoint (mm).
        """
        pulse = self.in_flight
        if pulse is None:
            return
        moved = abs(y - pulse.start) > self.rest_mm
        jump = pulse.direction * (y - pulse.start)
        self.maps[pulse.direction].learn(pulse.start, pulse.excess, jump, moved)
        self.in_flight = None
        if moved and pulse.warm:
            self.misses.append(abs(jump - pulse.expected))
            del self.misses[:-PRECISION_MEMORY]
        if moved and not pulse.crossing and abs(w - y) > pulse.error:
            self.worse += 1
