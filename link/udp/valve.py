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

A sample whose command is lost or late: by default the valve *holds* the command in force.
With ``missing="continue"`` (and an actuation offset, which gives the bench an instant to
decide at, :mod:`link.udp.session`) it continues the last move instead, once: the value in
force plus the last move a controller chose, in the command range and within ``du_max``
(:meth:`CommandRule.stand_in`). Under a slew limit a controller's moves come in ramps (a
braking move is followed by another), so a lost braking move held is braking lost for the
rest of the stop, while the move continued is what the controller would most likely have
sent. Only one sample in a row is continued (a second lost sample holds), never the bench's
own neutral or its ramp there. The echo reports the value, so the controller is told
(``set_applied``) as for a held one, and a late command computed from the value before the
continuation (its basis) still takes effect at its arrival, replacing it.
"""

from __future__ import annotations

import math
from collections import Counter

from ..errors import LinkValueError
from .protocol import Status

__all__ = ["CommandRule", "DEFAULT_MISSING", "MISSING_POLICIES"]

#: What the valve does in a sample whose command is lost or late (module docstring).
MISSING_POLICIES = ("hold", "continue")
#: The bench server's and the virtual link's default (docs/hil.md has both measured).
DEFAULT_MISSING = "continue"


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
    missing : {"hold", "continue"}, optional
        A sample without a command in time: hold the command in force, or continue the last
        move once (module docstring; needs the session's actuation offset to act). Default
        :data:`DEFAULT_MISSING`.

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
    continued : int
        Samples whose last move the valve continued (``missing="continue"``).
    slew_limited : int
        Values the ``du_max`` limit clipped (commands and steps of a return to neutral).
    range_limited : int
        Command values clipped into ``u_range``.
    """

    def __init__(self, u_neutral: float, du_max: float | None = None,
                 u_range: tuple[float, float] = (-math.inf, math.inf), missing: str = DEFAULT_MISSING) -> None:
        if missing not in MISSING_POLICIES:
            raise LinkValueError(f"missing must be one of {MISSING_POLICIES}, got {missing!r}")
        self.missing = missing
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
        self.continued = 0
        self._last_move = 0.0               # the last move a command made, relative to its basis
        self._moved = False                 # a command took effect during the previous sample
        self._continued_from: float | None = None   # this sample's value before a continuation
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
            self._last_move, self._continued_from = 0.0, None
        else:
            known = basis == self.value or basis == self._continued_from
            reason = "basis" if not known else "second_in_sample" if self._offered else None
            if reason is not None:
                self.drops[reason] += 1
                return None
            self.late_applied += index < sample
            self.target = None
            self.value = self._limit(self._in_range(value))
            self._last_move = self.value - basis
            self._continued_from = None
        self.sequence = int(sequence)
        self._changed = self._offered = True
        return self.value

    def stand_in(self) -> float | None:
        """At the actuation instant of a sample no command has reached in time: with
        ``missing="continue"``, continue the last move (module docstring) and return the
        value now in force; None when the valve holds (``"hold"``, no command took effect
        in the previous sample, the bench's own neutral or its ramp in force, or a command
        already took effect in this one)."""
        if (self.missing != "continue" or not self._moved or self._offered or self.neutral
                or self.target is not None or self._continued_from is not None):
            return None
        value = self._limit(self._in_range(self.value + self._last_move))
        self._continued_from, self.value = self.value, value
        self.continued += 1
        return self.value

    def _in_range(self, u: float) -> float:
        if self.u_min <= u <= self.u_max:
            return u
        self.range_limited += 1
        return min(max(u, self.u_min), self.u_max)

    def _limit(self, u: float) -> float:
        """``u`` within ``du_max`` of the value in force over the previous sample and, after a
        continuation in this sample, of the continued value too (every change the valve
        sees stays within the driver's limit; the two ranges overlap, the continuation
        having been limited itself)."""
        du, ref = self.du_max, self._previous
        if du is None:
            return u
        lo, hi = ref - du, ref + du
        if self._continued_from is not None:
            lo, hi = max(lo, self.value - du), min(hi, self.value + du)
        if lo <= u <= hi:
            return u
        self.slew_limited += 1
        return min(max(u, lo), hi)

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
        self._moved = self._offered and not self.neutral
        self._continued_from = None
        self._changed = self._offered = self._at_boundary = False
        self._previous = self.value
        return self.value, self.sequence, status

    def __repr__(self) -> str:
        return f"CommandRule(value={self.value}, sequence={self.sequence}, drops={dict(self.drops)})"
