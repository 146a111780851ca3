"""One run of the bench server without its socket and its clock: who may drive the bench,
what each datagram does, and what each sample measures and sends (:class:`BenchSession`).

:class:`link.udp.server.BenchServer` feeds it the datagrams it receives and calls
:meth:`BenchSession.sample` at every deadline; a test can drive it the same way, one call at
a time, and assert on what it decided without depending on threads or timing.

Who may drive the bench: the configured ``peer`` address, or the sender that pairs first.
With a key (the default of the server) pairing is the challenge of :mod:`link.udp.protocol`:
the first authenticated ``HELLO`` from an address is answered with a ``HELLO`` carrying the
run's nonce, and the sender of a ``HELLO`` that carries it under the session key becomes the
peer; every later packet must be signed with the session key. Without a key (``insecure``)
the sender of the first valid ``HELLO`` pairs. Datagrams from any other address than the
peer's are dropped (``foreign``) before they are decoded; a sequence number not above the
peer's last one is dropped (``duplicate``: the last one again, a redundant copy; ``stale``:
older, replays); a non-finite command that is
not a safe stop is dropped (``value``) and never reaches the plant; which command the valve
gets is :class:`link.udp.valve.CommandRule`'s decision. A ``BYE`` from the peer ends the run.

When an applied command acts (:meth:`BenchSession.actuation_instant`): with no actuation
offset (``offset = 0``), at its arrival (the plant is advanced to the arrival instant with the
old command first). With an offset ``D > 0`` (logical execution time, as in time-triggered
control): the command answering measurement ``k`` acts at exactly ``k·Ts + D`` when it
arrives by then, whatever the link's latency, so the loop is deterministic and
:func:`mpc.run_closed_loop` with ``actuation_offset = D`` reproduces it; a command that
arrives after ``k·Ts + D`` (or answers an older measurement) is *late*: it acts at its
arrival, as without an offset, and is counted (``late_actuations``). Holding it to the next
sample instead would cost a whole sample; at its arrival it acts for most of the sample.
With an offset the bench also knows, at ``k·Ts + D``, that no command has come in time: the
rule's ``missing`` policy decides what the valve does from then on (hold, or continue the
last move once: :meth:`link.udp.valve.CommandRule.stand_in`), until a late command arrives.
"""

from __future__ import annotations

import logging
import math
import secrets
from dataclasses import dataclass
from typing import Any

import numpy as np

from .protocol import (MIN_SPLIT, DropCounters, Kind, Packet, PacketCodec, PacketError, SequenceFilter, Status,
                       check_actuation_offset)
from .valve import CommandRule

__all__ = ["BenchSession", "ServerReport"]

logger = logging.getLogger(__name__)




@dataclass(frozen=True)
class ServerReport:
    """What the bench did during one run.

    Attributes
    ----------
    y : numpy.ndarray
        Measured position at samples 1..n (mm), the values sent (or that would have been).
    u : numpy.ndarray
        Command in force at the end of each sample (V).
    applied : tuple of float
        Every command value applied from the peer, in order (after the range and the
        ``du_max`` limit; a safe stop's first step towards neutral).
    applied_at : tuple of int
        For each of them, the index into ``u`` of the first sample it acted on.
    drops : dict
        Dropped datagrams by reason (module docstring; :mod:`link.udp.valve` for
        ``basis`` and ``second_in_sample``).
    watchdog_trips : int
        Times the watchdog commanded neutral.
    late_wakeups : int
        Samples taken more than ``Ts/2`` after their deadline (the host was busy).
    peer : tuple or None
        The peer's address, if one paired.
    ended_by : str
        ``"samples"``, ``"duration"``, ``"bye"`` or ``"stop"``.
    start_ns : int
        The schedule's origin on the monotonic clock: sample ``k`` is due at
        ``start_ns + k·Ts``.
    slew_limited : int
        Values the ``du_max`` limit clipped.
    late_applied : int
        Commands applied although they answered an older measurement than the latest
        (:mod:`link.udp.valve`).
    range_limited : int
        Command values clipped into the bench's command range.
    challenges : int
        Pairing challenges sent (authenticated runs).
    authenticated : bool
        Whether the run required the key.
    watchdog_at : tuple of int
        For each watchdog trip, the index into ``u`` of the first sample it acted on.
    safe_at : tuple of int
        For each ``SAFE`` command applied, the index into ``u`` of the first sample it acted on.
    actuation_offset : float
        The actuation offset ``D`` of the run (s; 0: a command acts at its arrival).
    late_actuations : int
        With ``D > 0``: applied commands that arrived after their instant ``k·Ts + D`` (or
        answered an older measurement) and acted at their arrival.
    """

    y: np.ndarray
    u: np.ndarray
    applied: tuple[float, ...]
    applied_at: tuple[int, ...]
    drops: dict[str, int]
    watchdog_trips: int
    late_wakeups: int
    peer: tuple[str, int] | None
    ended_by: str
    start_ns: int = 0
    slew_limited: int = 0
    late_applied: int = 0
    range_limited: int = 0
    challenges: int = 0
    authenticated: bool = False
    watchdog_at: tuple[int, ...] = ()
    safe_at: tuple[int, ...] = ()
    actuation_offset: float = 0.0
    late_actuations: int = 0

    @property
    def samples(self) -> int:
        """Number of samples taken."""
        return int(self.y.size)


class BenchSession:
    """The protocol state of one run of the bench (module docstring).

    Parameters
    ----------
    plant : object
        Anything with ``step(u, Ts) -> y`` (mm).
    Ts : float
        Sampling period (s), already checked by the server.
    key : bytes or None
        The shared key; None for an unauthenticated (insecure) run.
    rule : CommandRule
        The application rule (neutral, slew limit, command range).
    watchdog : int or None
        Samples without an applied command before the rule heads for neutral.
    peer : tuple of (str, int) or None, optional
        The only address allowed to drive the bench; default: whoever pairs first.
    nonce : int or None, optional
        The run's pairing challenge; default a fresh random 64-bit number.
    offset : float, optional
        The actuation offset ``D`` (s), in ``(0.1 ms, Ts − 0.1 ms]`` or 0 (module docstring). Default 0: a
        command acts at its arrival.

    Attributes
    ----------
    outbox : list of (bytes, (str, int))
        Datagrams to send (pairing challenges), in order; the driver empties it.
    peer : tuple or None
        The peer once paired.
    """

    def __init__(self, plant: Any, Ts: float, key: bytes | None, rule: CommandRule, watchdog: int | None,
                 peer: tuple[str, int] | None = None, nonce: int | None = None, offset: float = 0.0) -> None:
        self.plant, self.Ts, self.rule, self.watchdog = plant, float(Ts), rule, watchdog
        self.offset = check_actuation_offset(offset, self.Ts)
        self.late_actuations = 0
        self.master = PacketCodec(key)
        self.nonce = (secrets.randbits(64) | 1) if nonce is None else int(nonce)
        self.codec = self.master.for_session(self.nonce) if key is not None else self.master
        self.peer = peer
        self.outbox: list[tuple[bytes, tuple[str, int]]] = []
        self.seq = SequenceFilter()
        self.drops = DropCounters()
        self.u = rule.value                 # the command the plant holds now
        self.applied: list[float] = []
        self.applied_at: list[int] = []
        self.ys: list[float] = []
        self.us: list[float] = []
        self.k_start = 0                    # the sample the plant's time is in (the latest taken)
        self.within = 0.0                   # plant time since that sample (s)
        self._instant_passed = False        # this sample's actuation instant k·Ts + D is behind
        self.since_cmd = 0
        self.trips: list[int] = []
        self.challenges = 0
        self.safe_at: list[int] = []

    @property
    def authenticated(self) -> bool:
        """Whether this run requires the key."""
        return self.master.authenticated

    def warm_up(self) -> None:
        """Sample 0, before the clock: one step holding neutral (loads compiled code)."""
        self.plant.step(self.u, self.Ts)

    # ------------------------------------------------------------------ datagrams
    def handle(self, data: bytes, addr: tuple[str, int], k: int, now: float | None = None) -> bool:
        """Decide what one datagram does; False when it was the peer's ``BYE``.

        Parameters
        ----------
        data : bytes
            The datagram.
        addr : tuple of (str, int)
            Its sender.
        k : int
            The latest sample taken (measurement ``k`` was sent).
        now : float or None, optional
            Arrival time within the run (s); a command takes effect at it, or at its
            actuation instant with an offset (:meth:`actuation_instant`). Default: the
            plant's time.
        """
        if self.peer is not None and addr != self.peer:
            self.drops.add("foreign")
            return True
        pkt = self._decode(data, addr)
        if pkt is None:
            return True
        rejected = self.seq.rejection(pkt.sequence)
        if rejected is not None:
            self.drops.add(rejected)
            return True
        if pkt.kind is Kind.BYE:
            return False
        if pkt.kind is Kind.COMMAND:
            safe = bool(pkt.status & Status.SAFE)
            if not safe and not math.isfinite(pkt.value):
                self.drops.add("value")
                return True
            self._command(pkt, k, now, safe)
        elif pkt.kind is not Kind.HELLO:
            self.drops.add("kind")
        return True

    def _decode(self, data: bytes, addr: tuple[str, int]) -> Packet | None:
        """The packet, or None when the datagram is dropped or answered (pairing)."""
        try:
            pkt = self.codec.decode(data)
        except PacketError as exc:
            if not self.authenticated:
                self.drops.add(exc.reason)
                return None
            if self.peer is None:
                return self._challenge(data, addr)
            self.drops.add("pairing" if self._is_hello(data) else exc.reason)
            return None
        if self.peer is None:
            if pkt.kind is not Kind.HELLO or (self.authenticated and pkt.ref != self.nonce):
                self.drops.add("unpaired")
                return None
            self.peer = addr
            logger.info("bench paired with %s:%d", *addr)
        return pkt

    def _is_hello(self, data: bytes) -> bool:
        """Whether ``data`` is a ``HELLO`` under the shared key (the peer's first, resent)."""
        try:
            return self.master.decode(data).kind is Kind.HELLO
        except PacketError:
            return False

    def _challenge(self, data: bytes, addr: tuple[str, int]) -> None:
        """An unpaired keyed bench answers a ``HELLO`` under the shared key with its nonce."""
        try:
            pkt = self.master.decode(data)
        except PacketError as exc:
            self.drops.add(exc.reason)
            return None
        if pkt.kind is not Kind.HELLO:
            self.drops.add("unpaired")
            return None
        self.outbox.append((self.master.encode(Kind.HELLO, ref=self.nonce), addr))
        self.challenges += 1
        return None

    @property
    def sim_t(self) -> float:
        """Plant time within the run (s)."""
        return self.k_start * self.Ts + self.within

    def actuation_instant(self, index: int, k: int, now: float | None, safe: bool = False) -> float:
        """When, since the start of sample ``k``, a command applied now acts (s; module
        docstring): ``D`` for one answering measurement ``k`` that arrived by ``k·Ts + D``,
        else its arrival (late, counted when ``D > 0``). Never before the plant's time, never
        later than ``MIN_SPLIT`` before the sample's end.

        Parameters
        ----------
        index : int
            The measurement the command answers.
        k : int
            The latest sample taken.
        now : float or None
            Arrival time within the run (s); None: the plant's time.
        safe : bool, optional
            A safe stop (acts at its arrival; never counted late). Default False.
        """
        arrival = self.within if now is None else now - self.k_start * self.Ts
        at = arrival
        if self.offset > 0.0 and not safe:
            if index == k and arrival <= self.offset:
                at = self.offset
            else:
                self.late_actuations += 1
        return min(max(at, self.within), self.Ts - MIN_SPLIT)

    def _pass_actuation_instant(self, until: float) -> None:
        """With an offset, once plant time ``until`` (s since the start of the sample) is past
        ``D``: if no command took effect by then, the rule's stand-in acts at ``D`` exactly
        (the plant is advanced to ``D`` with the old command first)."""
        if self.offset <= 0.0 or self._instant_passed or until <= self.offset:
            return
        self._instant_passed = True
        u = self.rule.stand_in()
        if u is None:
            return
        if self.offset - self.within > MIN_SPLIT:
            self.plant.step(self.u, self.offset - self.within)
            self.within = self.offset
        self.u = u

    def _command(self, pkt: Packet, k: int, now: float | None, safe: bool) -> None:
        """Offer the command to the rule; an applied one takes effect at its actuation
        instant (the plant is advanced to then with the old command first)."""
        if now is not None:
            self._pass_actuation_instant(now - self.k_start * self.Ts)
        u = self.rule.offer(pkt.value, pkt.aux, pkt.index, pkt.sequence, k, safe=safe)
        if u is None:
            return
        self.since_cmd = 0
        self.applied.append(u)
        self.applied_at.append(k)
        if safe:
            self.safe_at.append(k)
        at = self.actuation_instant(pkt.index, k, now, safe)
        if at - self.within > MIN_SPLIT:
            self.plant.step(self.u, at - self.within)
            self.within = at
        self.u = u

    # ------------------------------------------------------------------ samples
    def sample(self, k: int) -> bytes | None:
        """Take measurement ``k`` (the plant advanced to ``k·Ts``); return the datagram for
        the peer (None before pairing).

        Parameters
        ----------
        k : int
            Sample number, one more than the previous.
        """
        self._pass_actuation_instant(self.Ts)
        y = float(self.plant.step(self.u, (k - self.k_start) * self.Ts - self.within))
        self.k_start, self.within, self._instant_passed = k, 0.0, False
        self.ys.append(y)
        self.us.append(self.u)
        self.since_cmd += 1
        if self.watchdog is not None and self.since_cmd >= self.watchdog and not self.rule.homing:
            self.rule.to_neutral()
            self.trips.append(len(self.us))
        u_echo, seq, status = self.rule.tick()
        self.u = self.rule.value
        if self.peer is None:
            return None
        return self.codec.encode(Kind.MEASUREMENT, index=k, value=y, aux=u_echo, ref=seq, status=status)

    def report(self, ended_by: str, start_ns: int = 0, late_wakeups: int = 0) -> ServerReport:
        """End the run (the command back to neutral) and return its report.

        Parameters
        ----------
        ended_by : str
            What ended it.
        start_ns : int, optional
            The schedule's origin. Default 0.
        late_wakeups : int, optional
            Samples taken late. Default 0.
        """
        r = self.rule
        slew_limited = r.slew_limited
        r.to_neutral()
        self.u = r.u_neutral
        drops = DropCounters()
        for reason, n in self.drops.as_dict().items():
            drops.add(reason, n)
        for reason, n in self.rule.drops.items():
            drops.add(reason, n)
        return ServerReport(y=np.array(self.ys), u=np.array(self.us), applied=tuple(self.applied),
                            applied_at=tuple(self.applied_at), drops=drops.as_dict(), watchdog_trips=len(self.trips),
                            late_wakeups=late_wakeups, peer=self.peer, ended_by=ended_by, start_ns=start_ns,
                            slew_limited=slew_limited, late_applied=r.late_applied,
                            range_limited=r.range_limited, challenges=self.challenges,
                            authenticated=self.authenticated, watchdog_at=tuple(self.trips),
                            safe_at=tuple(self.safe_at), actuation_offset=self.offset,
                            late_actuations=self.late_actuations)
