"""Which command the valve of the bench server gets: the application rule of protocol
version 2 (:mod:`plant.hil_protocol`), apart from sockets and clocks so that it can be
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
sent yet (a client that gave up waiting for a lost measurement while the bench woke late):
the index is informative, the basis decides.

So the applied sequence moves from one value to the next by exactly the move a controller
chose relative to it: if the controller keeps its moves within ``du_max``, so does the
valve, whatever is lost, late or reordered. A command flagged ``SAFE`` (the client's safe
stop) is applied whatever its index and basis, as the watchdog's and a ``BYE``'s neutral
are. The optional ``du_max`` of the valve driver clips what passes on top (an extra safety
layer for a controller that does not keep its limits).
"""

from __future__ import annotations

from collections import Counter

from .hil_protocol import Status

__all__ = ["CommandRule"]


class CommandRule:
    """The command in force and the rule that changes it (module docstring).

    Parameters
    ----------
    u_neutral : float
        The bench's neutral command (V), in force before the first command.
    du_max : float or None, optional
        Slew limit of the valve driver (V per sample): an accepted command is clipped to
        within ``du_max`` of the command in force over the previous sample. Default None.

    Attributes
    ----------
    value : float
        The command in force (or taking effect at the next sample) (V).
    sequence : int
        Sequence number of the packet it came from; 0 for the bench's neutral.
    drops : collections.Counter
        Commands refused, by reason (``basis``, ``second_in_sample``).
    late_applied : int
        Commands applied although they answered an older measurement than the latest.
    slew_limited : int
        Accepted commands the ``du_max`` limit clipped.
    """

    def __init__(self, u_neutral: float, du_max: float | None = None) -> None:
        self.u_neutral = float(u_neutral)
        self.du_max = du_max
        self.value = self.u_neutral
        self.sequence = 0
        self.drops: Counter[str] = Counter()
        self.slew_limited = 0
        self.late_applied = 0
        self._changed = False
        self._previous = self.u_neutral     # in force over the previous sample (the clamp's reference)

    @property
    def neutral(self) -> bool:
        """Whether the command in force is the bench's neutral (no command's)."""
        return self.sequence == 0

    def offer(self, value: float, basis: float, index: int, sequence: int, sample: int,
              safe: bool = False) -> float | None:
        """Apply a finite command if the rule allows it; return the value now in force,
        or None (dropped and counted).

        Parameters
        ----------
        value : float
            The command (V), finite (the server drops non-finite ones before).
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
            The sender's safe neutral: skip the index and basis checks. Default False.
        """
        if not safe:
            reason = "basis" if basis != self.value else "second_in_sample" if self._changed else None
            if reason is not None:
                self.drops[reason] += 1
                return None
            self.late_applied += index < sample
        self.value = value if safe else self._limit(value)
        self.sequence = int(sequence)
        self._changed = True
        return self.value

    def _limit(self, u: float) -> float:
        du, ref = self.du_max, self._previous
        if du is None or abs(u - ref) <= du:
            return u
        self.slew_limited += 1
        return min(max(u, ref - du), ref + du)

    def to_neutral(self) -> None:
        """The bench's own neutral (watchdog, ``BYE``, end of run)."""
        self.value, self.sequence, self._changed = self.u_neutral, 0, True

    def tick(self) -> tuple[float, int, Status]:
        """End of a sample: the echo for its measurement, ``(value, sequence, status)``;
        ``HELD`` when no command took effect during the sample."""
        status = Status.NONE if self._changed else Status.HELD
        if self.neutral:
            status |= Status.NEUTRAL
        self._changed = False
        self._previous = self.value
        return self.value, self.sequence, status

    def __repr__(self) -> str:
        return f"CommandRule(value={self.value}, sequence={self.sequence}, drops={dict(self.drops)})"
