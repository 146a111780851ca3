"""The UDP link in virtual time: the bench's session and the fault proxy's decisions without
sockets or clocks (:class:`VirtualLink`).

:func:`mpc.loop.remote.run_link` drives any object with the link interface; this one runs the
bench's own :class:`~link.udp.session.BenchSession` (the application rule, the watchdog, a
command taking effect at its arrival within the sample) behind the fault proxy's own
per-packet decisions (:class:`~link.udp.proxy.FaultProxy`: the same draws per packet, so
the same loss, jitter, NaN, corruption, duplication and reordering) on a simulated clock.
Nothing depends on the host's load or on thread order: a run is a function of the plant,
the controller, the faults and the seed, and takes the controller's computing time only.

Time advances by events in order: the bench's samples at ``k·Ts`` and the datagrams'
arrivals (sent + the fault's delay + ``transport``). The controller computes in zero
virtual time plus ``compute`` seconds per command (a fixed figure, not a measurement), so a
command sent for sample ``k`` reaches the bench at ``k·Ts`` + (measurement delay) +
``compute`` + ``transport`` + (command delay), and acts then, or at ``k·Ts + D`` with the
bench's actuation offset ``D`` if it arrived by then. With no faults and ``compute =
transport = 0`` each command acts from its sample's start, as in :func:`mpc.run_closed_loop`;
with an offset ``D`` and every command on time, as in :func:`mpc.run_closed_loop` with
``actuation_offset = D``.

The session is insecure and paired from the start (the client's address is configured):
authentication and pairing are the real link's, tested there; here the subject is what the
faults and the timing cost the control.
"""

from __future__ import annotations

import heapq
import itertools
import math
from typing import Any

import numpy as np

from ..errors import LinkTimeoutError, LinkValueError
from .protocol import (DEFAULT_COPIES, DropCounters, Kind, Packet, PacketCodec, PacketError, SequenceFilter,
                       check_copies, check_link_period)
from .proxy import Faults, _Direction
from .session import BenchSession, ServerReport
from .valve import DEFAULT_MISSING, CommandRule

__all__ = ["VirtualLink", "CLIENT"]

#: The client's address as the virtual bench knows it.
CLIENT = ("virtual-client", 1)

_SERVER, _CLIENT = 0, 1          # where a datagram in flight goes


class VirtualLink:
    """A bench behind a fault proxy on a simulated clock, with the link interface of
    :func:`mpc.loop.remote.run_link` (module docstring).

    Parameters
    ----------
    plant : object
        Anything with ``step(u, Ts) -> y`` (mm), e.g. :class:`plant.PneumaticCylinder`.
    Ts : float, optional
        Sampling period (s), in [1e-3, 1]. Default 0.01.
    to_server, to_client : Faults or None, optional
        Faults on commands and on measurements, as for :class:`~link.udp.proxy.FaultProxy`.
        Default none.
    seed : int, optional
        Seed of the fault decisions (the proxy's). Default 0.
    watchdog : int or None, optional
        The bench's watchdog (samples). Default 10.
    du_max : float or None, optional
        The bench's slew limit (V per sample). Default None.
    u_neutral : float, optional
        The bench's neutral (V). Default 5.0.
    u_range : tuple of float, optional
        The bench's command range (V). Default ``(0.0, 10.0)``.
    compute : float, optional
        The controller's computing time per command in virtual time (s), in [0, 1): more
        than ``Ts`` makes the client fall behind (it skips to the newest sample). Default 0.
    transport : float, optional
        Delay of every datagram on top of the faults' (s), in [0, Ts). Default 0.
    copies : int, optional
        Copies of every datagram either end sends, in [1, :data:`~link.udp.protocol.MAX_COPIES`]
        (:mod:`link.udp.protocol`: redundant sending). Default
        :data:`~link.udp.protocol.DEFAULT_COPIES`.
    actuation_offset : float, optional
        The bench's actuation offset ``D`` (s), in ``(0.1 ms, Ts − 0.1 ms]`` or 0 (:mod:`link.udp.session`).
        Default 0.
    missing : {"hold", "continue"}, optional
        What the valve does when no command has come by ``k·Ts + D``
        (:class:`~link.udp.valve.CommandRule`). Default :data:`~link.udp.valve.DEFAULT_MISSING`.

    Attributes
    ----------
    session : BenchSession
        The bench's protocol state (its report after the run: :meth:`report`).
    now_ns : int
        The virtual clock (ns since the bench's sample 0).
    """

    def __init__(self, plant: Any, Ts: float = 0.01, *, to_server: Faults | None = None,
                 to_client: Faults | None = None, seed: int = 0, watchdog: int | None = 10,
                 du_max: float | None = None, u_neutral: float = 5.0,
                 u_range: tuple[float, float] = (0.0, 10.0), compute: float = 0.0, transport: float = 0.0,
                 copies: int = DEFAULT_COPIES, actuation_offset: float = 0.0, missing: str = DEFAULT_MISSING) -> None:
        Ts = check_link_period(Ts)
        self.copies = check_copies(copies)
        for name, v, top in (("compute", compute, 1.0), ("transport", transport, Ts)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= v < top:
                raise LinkValueError(f"{name} must be a number of seconds in [0, {top:g}), got {v!r}")
        self.Ts_ns = int(round(Ts * 1e9))
        self.compute_ns, self.transport_ns = int(round(compute * 1e9)), int(round(transport * 1e9))
        rule = CommandRule(u_neutral, du_max, u_range, missing)
        self.session = BenchSession(plant, Ts, None, rule, watchdog, peer=CLIENT, offset=actuation_offset)
        codec = PacketCodec(None)
        rs, rc = (np.random.default_rng(s) for s in np.random.SeedSequence(int(seed)).spawn(2))
        self._faults = {_SERVER: _Direction(to_server or Faults(), rs, codec, rewrite=False),
                        _CLIENT: _Direction(to_client or Faults(), rc, codec, rewrite=True)}
        self.codec = PacketCodec(None)
        self.seq = SequenceFilter()
        self.drops = DropCounters()
        self.now_ns = 0
        self.k = 0                               # the bench's latest sample
        self.k0: int | None = None
        self.anchor = 0
        self.current = 0
        self.buffer: dict[int, Packet] = {}
        self._flight: list[tuple[int, int, int, bytes]] = []   # (arrival ns, tie, destination, datagram)
        self._tie = itertools.count()
        self._ended = False
        self.session.warm_up()

    # ------------------------------------------------------------------ the link interface
    def connect(self, timeout: float) -> None:
        """Advance to the first finite measurement (buffered as trajectory sample 0).

        Parameters
        ----------
        timeout : float
            Virtual seconds to wait before :class:`~link.errors.LinkTimeoutError`.
        """
        end = self.now_ns + int(timeout * 1e9)
        while self.k0 is None:
            if self.now_ns >= end:
                raise LinkTimeoutError(f"no finite measurement within connect_timeout = {timeout} s")
            self._advance(min(end, self._next_event()))

    def wait_for(self, j: int, deadline_ns: int) -> Packet | None:
        """The measurement of sample ``j`` if it arrives before ``deadline_ns``, else None.

        Parameters
        ----------
        j : int
            Trajectory sample awaited.
        deadline_ns : int
            Virtual time (ns) to wait until.
        """
        self.current = j
        self.poll(deadline_ns, want=j)
        return self.buffer.pop(j, None)

    def poll(self, until_ns: int, want: int | None = None) -> None:
        """Advance the clock event by event to ``until_ns`` (never back: what is due by now
        is delivered whatever ``until_ns``), or until sample ``want`` has arrived.

        Parameters
        ----------
        until_ns : int
            Virtual time (ns).
        want : int or None, optional
            Trajectory sample to stop at once it has arrived. Default None.
        """
        until_ns = max(until_ns, self.now_ns)
        while not (want is not None and want in self.buffer):
            nxt = self._next_event()
            if nxt > until_ns:
                self.now_ns = max(self.now_ns, until_ns)
                return
            self._advance(nxt)

    def send(self, kind: Kind, index: int = 0, value: float = 0.0, basis: float = 0.0, status: int = 0) -> int:
        """Send a packet to the bench after the controller's computing time; returns when (ns).

        Parameters
        ----------
        kind : Kind
            Packet kind.
        index : int, optional
            The measurement answered. Default 0.
        value : float, optional
            The command (V). Default 0.
        basis : float, optional
            The command in force the move departs from (V). Default 0.
        status : int, optional
            :class:`~link.udp.protocol.Status` bits. Default 0.
        """
        self.now_ns += self.compute_ns
        self._post(_SERVER, self.codec.encode(kind, index=index, value=value, aux=basis, status=status))
        return self.now_ns

    @property
    def last_sequence(self) -> int:
        """Sequence number of the last packet sent (the bench echoes it as ``ref``)."""
        return self.codec.last_sequence

    def report(self) -> ServerReport:
        """The bench's report (deliver what is in flight first: a ``BYE`` ends the run)."""
        self.poll(self.now_ns + self.Ts_ns - 1)
        return self.session.report("bye" if self._ended else "stop")

    # ------------------------------------------------------------------ events
    def _next_event(self) -> int:
        sample = (self.k + 1) * self.Ts_ns
        return min(sample, self._flight[0][0]) if self._flight else sample

    def _advance(self, t_ns: int) -> None:
        """Run the one event at ``t_ns`` (a datagram's arrival before a sample due then)."""
        self.now_ns = max(self.now_ns, t_ns)
        if self._flight and self._flight[0][0] <= t_ns:
            _, _, dest, data = heapq.heappop(self._flight)
            if dest == _SERVER:
                self._to_bench(data, self.now_ns / 1e9)
            else:
                self._to_client(data)
            return
        self.k += 1
        if not self._ended:
            data = self.session.sample(self.k)
            if data is not None:
                self._post(_CLIENT, data, at=self.k * self.Ts_ns)

    def _post(self, dest: int, data: bytes, at: int | None = None) -> None:
        sent = self.now_ns if at is None else at
        for _ in range(self.copies):
            for delay, payload in self._faults[dest].plan(data):
                t = sent + self.transport_ns + int(round(delay * 1e9))
                heapq.heappush(self._flight, (t, next(self._tie), dest, payload))

    def _to_bench(self, data: bytes, now_s: float) -> None:
        if self._ended:
            return
        if not self.session.handle(data, CLIENT, self.k, now_s):
            self._ended = True               # the peer's BYE: the report sends the valve neutral

    def _to_client(self, data: bytes) -> None:
        try:
            pkt = self.codec.decode(data)
        except PacketError as exc:
            self.drops.add(exc.reason)
            return
        if pkt.kind is not Kind.MEASUREMENT:
            self.drops.add("kind")
            return
        rejected = self.seq.rejection(pkt.sequence)
        if rejected is not None:
            self.drops.add(rejected)
            return
        if self.k0 is None:
            if not math.isfinite(pkt.value):
                return
            self.k0, self.anchor = pkt.index, self.now_ns
        j = pkt.index - self.k0
        if j < self.current:
            self.drops.add("late")
            return
        self.anchor = min(self.anchor, self.now_ns - j * self.Ts_ns)
        self.buffer[j] = pkt
