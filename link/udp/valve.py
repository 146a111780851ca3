"""Which command the valve of the bench server gets: the application rule of protocol
version 2 (:mod:`link.udp.protocol`), apart from sockets and clocks so that it can be
driven sample by sample.

The bench holds one *command in force*: its value, the sequence number of the ``COMMAND``
packet it came from (0 for the bench's own neutral) and whether it is that neutral. Every
measurement echoes it (``aux``, ``ref``, ``status``), so the controller knows what the valve
has, whatever the link lost. A ``COMMAND`` answering measurement ``k`` (``index = k``) is
applied only if its *basis* (``aux``: the command in force the controller computed its
move from) equals the command in force, exactly (float64 equality: the basis is a value
the bench echoed or the controller itself sent, never a recomputed one). Otherwise the
move was computed against a command the valve does not have (a lost command whose echo was
lost too, or a command that overtook it) and is dropped as ``basis``: applying it could
jump by two moves. At most one command takes effect per sample (a slew limit is a limit
per sample): a second one is dropped as ``second_in_sample``. A command that answers an
older measurement than the latest one (it arrived after the bench had sent the next
measurement) but whose basis is still in force is applied and counted (``late_applied``):
nothing has changed at the valve since it was computed, and a controller slower than
``Ts`` still drives the bench. So is a command answering a measurement the bench has not
sent yet (a client that stopped waiting for a lost measurement while the bench woke late):
the index is informative, the basis decides.

So the applied sequence moves from one value to the next by exactly the move a controller
chose relative to it: if the controller keeps its moves within ``du_max``, so does the
valve, whatever is lost, late or reordered. A command flagged ``SAFE`` (the client's safe
stop) is honoured whatever its index and basis, but its value is never used: the bench
heads for its *own* neutral, as on a watchdog trip. Every value the valve gets, whatever
its flags, lies in the bench's command range (a value outside is clipped into it and
counted, ``range_limited``) and within the optional ``du_max`` of the valve driver of the
value in force over the previous sample (``slew_limited``): a return to neutral that is
farther than ``du_max`` ramps there, ``du_max`` per sample.
"""

from __future__ import annotations

import math
from collections import Counter

from ..errors import LinkValueError
from .protocol import Status

__all__ = ["CommandRule"]


class CommandRule:
    """The command in force and the rule that changes it (module docstring).

    Parameters
    ----------
    u_neutral : float
        The bench's neutral command (V), in force before the first command, and where a
        ``SAFE`` command, the watchdog and the end of a run send the valve.
    du_max : float or None, optional
        Slew limit of the valve driver (V per sample): every value the valve gets lies
        within ``du_max`` of the value in force over the previous sample. Default None.
    u_range : tuple of float, optional
        The bench's command range ``(u_min, u_max)`` (V), holding ``u_neutral``. Default
        ``(-inf, inf)``.

    Attributes
    ----------
    value : float
        The command in force (or taking effect at the next sample) (V).
    sequence : int
        Sequence number of the packet it came from; 0 for the bench's own (neutral, or the
        ramp to it).
    target : float or None
        Where a return to neutral is heading while ``du_max`` keeps it from arriving in one
        sample; None otherwise.
    drops : collections.Counter
        Commands refused, by reason (``basis``, ``second_in_sample``).
    late_applied : int
        Commands applied although they answered an older measurement than the latest.
    slew_limited : int
        Values the ``du_max`` limit clipped (commands and steps of a return to neutral).
    range_limited : int
        Command values clipped into ``u_range``.
    """

    def __init__(self, u_neutral: float, du_max: float | None = None,
                 u_range: tuple[float, float] = (-math.inf, math.inf)) -> None:
        self.u_neutral = float(u_neutral)
        self.du_max = du_max
        self.u_min, self.u_max = float(u_range[0]), float(u_range[1])
        if not self.u_min <= self.u_neutral <= self.u_max:
            raise LinkValueError(f"u_neutral must lie in the command range [{self.u_min}, {self.u_max}] V, "
                                  f"got {self.u_neutral}")
        self.value = self.u_neutral
        self.sequence = 0
        self.target: float | None = None
        self.drops: Counter[str] = Counter()
        self.slew_limited = 0
        self.range_limited = 0
        self.late_applied = 0
        self._changed = False               # the value changed during this sample (echo: not HELD)
        self._offered = False               # a peer's command took effect during this sample
        self._at_boundary = False           # to_neutral() took this sample end's step already
        self._previous = self.u_neutral     # in force over the previous sample (the clamp's reference)

    @property
    def neutral(self) -> bool:
        """Whether the command in force is the bench's own (its neutral, or the ramp there)."""
        return self.sequence == 0

    @property
    def homing(self) -> bool:
        """Whether the valve is heading for neutral (``SAFE``, watchdog) or already there
        (the watchdog has nothing to do)."""
        return self.target is not None or self.value == self.u_neutral

    def offer(self, value: float, basis: float, index: int, sequence: int, sample: int,
              safe: bool = False) -> float | None:
        """Apply a command if the rule allows it; return the value now in force, or None
        (dropped and counted).

        Parameters
        ----------
        value : float
            The command (V), finite unless ``safe`` (the server drops other non-finite
            ones before); clipped into the command range.
        basis : float
            The command in force the move was computed from (V).
        index : int
            The measurement it answers (counted as ``late_applied`` when older than
            ``sample``).
        sequence : int
            Its packet's sequence number.
        sample : int
            The latest measurement the bench has sent.
        safe : bool, optional
            The sender's safe stop: skip the index and basis checks and head for the
            bench's neutral; ``value`` is ignored. Default False.
        """
        if safe:
            self._head_home()
        else:
            reason = "basis" if basis != self.value else "second_in_sample" if self._offered else None
            if reason is not None:
                self.drops[reason] += 1
                return None
            self.late_applied += index < sample
            self.target = None
            self.value = self._limit(self._in_range(value))
        self.sequence = int(sequence)
        self._changed = self._offered = True
        return self.value

    def _in_range(self, u: float) -> float:
        if self.u_min <= u <= self.u_max:
            return u
        self.range_limited += 1
        return min(max(u, self.u_min), self.u_max)

    def _limit(self, u: float) -> float:
        du, ref = self.du_max, self._previous
        if du is None or abs(u - ref) <= du:
            return u
        self.slew_limited += 1
        return min(max(u, ref - du), ref + du)

    def _head_home(self) -> None:
        """One step of the return to neutral, ``du_max`` at most; ``target`` until there."""
        self.value = self._limit(self.u_neutral)
        self.target = None if self.value == self.u_neutral else self.u_neutral
        self._changed = True

    def to_neutral(self) -> None:
        """The bench's own neutral (watchdog, ``BYE``, end of run) from the next sample on,
        ramped at ``du_max``; call it at a sample's end, before :meth:`tick`."""
        self.sequence = 0
        self._head_home()
        self._at_boundary = True

    def tick(self) -> tuple[float, int, Status]:
        """End of a sample: the echo for its measurement, ``(value, sequence, status)``;
        ``HELD`` when no command took effect during the sample, ``NEUTRAL`` when the bench's
        own neutral is in force. The echo is the value in force from now on: a return to
        neutral takes its next step first (unless :meth:`to_neutral` took it at this end)."""
        if self.target is not None and not self._at_boundary:
            self._previous = self.value
            self._head_home()
        status = Status.NONE if self._changed else Status.HELD
        if self.neutral and self.value == self.u_neutral:
            status |= Status.NEUTRAL
        self._changed = self._offered = self._at_boundary = False
        self._previous = self.value
        return self.value, self.sequence, status

    def __repr__(self) -> str:
        return f"CommandRule(value={self.value}, sequence={self.sequence}, drops={dict(self.drops)})"
