"""The bench behind the OPC UA server, sample by sample and without sockets or clocks.

:class:`Bench` holds a plant with the protocol ``step(u, Ts) -> mm`` and decides which
command its valve gets, with the semantics of the UDP bench (:mod:`link.udp.server`) and
the same rule (:class:`link.udp.valve.CommandRule`):

* a written command is checked first: a non-finite value or one outside the command range
  (0-10 V) is refused (:class:`CommandRefused`, counted as ``NonFinite`` / ``OutOfRange``)
  and never reaches the plant; in safe stop every write is refused (``RefusedInSafeStop``);
* an accepted command takes effect when it arrives: the plant is advanced to the arrival
  instant with the command held so far, then holds the new one; at most one command takes
  effect per sample (a second one is refused, ``SecondInSample``), and the optional slew
  limit ``du_max`` clips it to within ``du_max`` of the command in force over the previous
  sample (``SlewLimited``). A TCP session loses and reorders nothing, so a write is taken as
  computed from the command in force (the UDP rule's basis check always passes);
* after ``watchdog`` samples without an applied command the bench commands ``u_neutral``
  (5 V holds the piston) and counts a watchdog trip (``WatchdogTrips``);
* ``safe_stop()`` commands neutral at once and refuses writes until ``reset()``.

The caller (:class:`link.opcua.server.OpcUaBenchServer`) calls :meth:`Bench.sample` at each
deadline of its drift-free schedule and publishes the :class:`Snapshot`.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import Any

from link.udp.valve import CommandRule

from .model import FAULT_COUNTERS, RANGES, BenchStatus
from ..errors import CHECKS, LinkTypeError, LinkValueError

__all__ = ["BenchSettings", "Bench", "Snapshot", "CommandRefused"]

_MIN_SPLIT = 1e-4  # s: the plant is never advanced by less than this (as link.udp.server)


@dataclass(frozen=True)
class BenchSettings:
    """How the served bench runs.

    Parameters
    ----------
    Ts : float, optional
        Sampling period (s), ``> 0``. Default 0.01.
    u_neutral : float, optional
        The bench's neutral command (V), within the command range. Default 5.0.
    watchdog : int or None, optional
        Samples without an applied command before commanding ``u_neutral``, ``>= 1``; None
        disables it. Default 10.
    du_max : float or None, optional
        Slew limit of the valve driver (V per sample, ``> 0``), as ``--bench-slew`` of the
        UDP bench. Default None (no limit).
    """

    Ts: float = 0.01
    u_neutral: float = 5.0
    watchdog: int | None = 10
    du_max: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "Ts", CHECKS.positive("Ts", self.Ts, unit="s"))
        u = CHECKS.real("u_neutral", self.u_neutral)
        lo, hi = RANGES["Command"]
        if not lo <= u <= hi:
            raise LinkValueError(f"u_neutral must lie in [{lo:g}, {hi:g}] V, got {self.u_neutral!r}")
        object.__setattr__(self, "u_neutral", u)
        if self.watchdog is not None:
            object.__setattr__(self, "watchdog", CHECKS.positive_int("watchdog", self.watchdog))
        if self.du_max is not None:
            object.__setattr__(self, "du_max", CHECKS.positive("du_max", self.du_max, unit="V per sample"))


class CommandRefused(Exception):
    """A written command the bench did not apply.

    Parameters
    ----------
    counter : str
        The fault counter it was counted in (:data:`link.opcua.model.FAULT_COUNTERS`).
    message : str
        Why.
    """

    def __init__(self, counter: str, message: str) -> None:
        super().__init__(message)
        self.counter = counter


@dataclass(frozen=True)
class Snapshot:
    """What the bench publishes at a sample.

    Attributes
    ----------
    index : int
        Sample number (1, 2, ... since the server started; 0 before the first sample).
    position_mm : float
        Measured position (mm).
    velocity_mm_s : float
        Piston velocity (mm/s; NaN for a plant without ``state``).
    pressure_a_pa, pressure_b_pa : float
        Chamber pressures (Pa; NaN for a plant without ``state``).
    command_in_force : float
        The command the valve holds (V).
    command_number : int
        Number of the command in force (count of applied commands; 0: the bench's neutral).
    status : BenchStatus
        Running, holding or safe stop.
    """

    index: int
    position_mm: float
    velocity_mm_s: float
    pressure_a_pa: float
    pressure_b_pa: float
    command_in_force: float
    command_number: int
    status: BenchStatus

    def sample_array(self) -> list[float]:
        """The ``Sample`` variable's value (:data:`link.opcua.model.SAMPLE_FIELDS`)."""
        return [float(self.index), self.position_mm, self.command_in_force, float(self.command_number),
                float(self.status.code)]


class Bench:
    """A plant and the rule that commands its valve (module docstring).

    Parameters
    ----------
    plant : object
        Anything with ``step(u, Ts) -> mm`` (e.g. :class:`plant.PneumaticCylinder`);
        ``state`` (x, v, P1, P2 in SI) and ``reset()`` are used when present.
    settings : BenchSettings, optional
        Sampling period, neutral, watchdog and slew limit. Default ``BenchSettings()``.

    Attributes
    ----------
    faults : collections.Counter
        The fault counters (:data:`link.opcua.model.FAULT_COUNTERS`).
    """

    def __init__(self, plant: Any, settings: BenchSettings | None = None) -> None:
        if not callable(getattr(plant, "step", None)):
            raise LinkTypeError(f"plant must have a step(u, Ts) method, got {type(plant).__name__}")
        settings = BenchSettings() if settings is None else settings
        if not isinstance(settings, BenchSettings):
            raise LinkTypeError(f"settings must be a BenchSettings, got {type(settings).__name__}")
        self.plant, self.settings = plant, settings
        self.rule = CommandRule(settings.u_neutral, settings.du_max)
        self.faults: Counter[str] = Counter({name: 0 for name in FAULT_COUNTERS})
        self.k = 0
        self.sim_t = 0.0
        self.u = settings.u_neutral
        self.y = math.nan
        self.applied_count = 0
        self.since_cmd = 0
        self.safe = False

    # ----------------------------------------------------------------- commands
    def offer(self, value: Any, now: float) -> float:
        """Apply a written command if the bench allows it (module docstring).

        Parameters
        ----------
        value : object
            The value written (V).
        now : float
            Arrival time (s since the schedule's origin).

        Returns
        -------
        float
            The command now in force (after the slew limit).

        Raises
        ------
        CommandRefused
            Not applied (counted in ``faults``).
        """
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self._refuse("NonFinite", f"command must be a finite number of volts, got {value!r}")
        lo, hi = RANGES["Command"]
        if not lo <= float(value) <= hi:
            raise self._refuse("OutOfRange", f"command must lie in [{lo:g}, {hi:g}] V, got {value!r}")
        if self.safe:
            raise self._refuse("RefusedInSafeStop", "the bench is in safe stop: call Reset first")
        slew_before = self.rule.slew_limited
        u = self.rule.offer(float(value), self.rule.value, self.k, self.applied_count + 1, self.k)
        if u is None:
            raise self._refuse("SecondInSample", f"a command already took effect in sample {self.k}")
        self.faults["SlewLimited"] += self.rule.slew_limited - slew_before
        self.applied_count += 1
        self.since_cmd = 0
        self._switch(u, now)
        return u

    def _refuse(self, counter: str, message: str) -> CommandRefused:
        self.faults[counter] += 1
        return CommandRefused(counter, message)

    def _switch(self, u: float, now: float) -> None:
        """Advance the plant to ``now`` (within the current sample) with the old command,
        then hold ``u``."""
        Ts = self.settings.Ts
        t_arr = min(max(now, self.sim_t), (self.k + 1) * Ts - _MIN_SPLIT)
        if t_arr - self.sim_t > _MIN_SPLIT:
            self.y = float(self.plant.step(self.u, t_arr - self.sim_t))
            self.sim_t = t_arr
        self.u = u

    def safe_stop(self, now: float) -> None:
        """Neutral at once; writes refused until :meth:`reset`.

        Parameters
        ----------
        now : float
            Time of the call (s since the schedule's origin).
        """
        self.rule.to_neutral()
        self.safe = True
        self._switch(self.settings.u_neutral, now)

    def reset(self, now: float) -> None:
        """Leave safe stop; neutral (holding); the plant back at its initial state
        (``plant.reset()`` when it has one).

        Parameters
        ----------
        now : float
            Time of the call (s since the schedule's origin).
        """
        self.rule.to_neutral()
        self.safe = False
        self._switch(self.settings.u_neutral, now)
        if callable(getattr(self.plant, "reset", None)):
            self.plant.reset()

    # ----------------------------------------------------------------- samples
    def warm_up(self) -> None:
        """One sample holding neutral before the clock starts (loads compiled code)."""
        self.y = float(self.plant.step(self.u, self.settings.Ts))

    @property
    def status(self) -> BenchStatus:
        """Running, holding or safe stop."""
        if self.safe:
            return BenchStatus.SAFE_STOP
        return BenchStatus.HOLDING if self.rule.neutral else BenchStatus.RUNNING

    def sample(self) -> Snapshot:
        """Take the next sample: advance the plant to its instant, apply the watchdog and
        return what to publish."""
        s = self.settings
        self.k += 1
        self.y = float(self.plant.step(self.u, self.k * s.Ts - self.sim_t))
        self.sim_t = self.k * s.Ts
        self.since_cmd += 1
        if s.watchdog is not None and self.since_cmd >= s.watchdog and not self.rule.neutral:
            self.rule.to_neutral()
            self.u = s.u_neutral
            self.faults["WatchdogTrips"] += 1
        u_echo, number, _ = self.rule.tick()
        return self.snapshot(u_echo, number)

    def snapshot(self, u_echo: float | None = None, number: int | None = None) -> Snapshot:
        """The current values (without taking a sample).

        Parameters
        ----------
        u_echo : float, optional
            Command in force to report; default the rule's.
        number : int, optional
            Its number; default the rule's.
        """
        state = getattr(self.plant, "state", None)
        v, p1, p2 = (math.nan,) * 3 if state is None else (float(state[1]) * 1e3, float(state[2]),
                                                           float(state[3]))
        return Snapshot(index=self.k, position_mm=self.y, velocity_mm_s=v, pressure_a_pa=p1, pressure_b_pa=p2,
                        command_in_force=self.rule.value if u_echo is None else u_echo,
                        command_number=self.rule.sequence if number is None else int(number),
                        status=self.status)
