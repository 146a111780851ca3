"""A seeded, fault-injecting UDP relay between a controller and the bench server.

:class:`FaultProxy` listens on one socket for the controller (the *client*: the last
address that sent to it) and talks to the server from a second socket, so the server pairs
with the proxy. Each direction draws its faults from its own generator, seeded from
``seed``, with a fixed number of draws per packet: given the seed, the fault applied to
the n-th packet of a direction is fixed (only the OS timing of the packets is not).

Faults (:class:`Faults`, each with a rate in [0, 1] per packet):

* ``loss`` — the packet is dropped;
* ``delay_ms`` + ``jitter_ms`` — every packet waits ``delay_ms`` plus a uniform
  ``[0, jitter_ms]``;
* ``duplicate`` — sent twice;
* ``reorder`` — held back ``reorder_ms`` more, so later packets overtake it;
* ``corrupt`` — one random bit flipped (the receiver's CRC or HMAC rejects it);
* ``nan`` (measurements only) — the position replaced by NaN, re-encoded validly (a sensor
  fault, not a link fault: it passes the CRC; the echo of the command in force is kept);
* ``stuck`` (measurements only) — the sensor freezes: this and the next
  ``stuck_samples − 1`` measurements carry the value of this one.

Rewriting a measurement (``nan``, ``stuck``) needs the link's ``key`` when it is
authenticated (the proxy follows the bench's pairing challenge to sign with the session
key, :mod:`link.udp.protocol`). The client is the first address that sends to the proxy; datagrams from
other addresses are not relayed (counted as ``foreign``); with the key, so are datagrams
before the client's first verified one. :meth:`FaultProxy.cut` drops
everything from then on (a cut cable).
"""

from __future__ import annotations

import heapq
import itertools
import logging
import math
import select
import socket
import threading
import time
from collections import Counter
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ..errors import LinkValueError
from .protocol import Kind, PacketCodec, PacketError

__all__ = ["Faults", "FaultProxy", "DELAY_MS_MAX", "STUCK_SAMPLES_MAX"]

logger = logging.getLogger(__name__)


#: Longest delay, jitter bound or hold-back a fault may add [ms]: the packets in flight are
#: queued meanwhile (a day-long delay would hold a day of packets).
DELAY_MS_MAX = 10_000.0
#: Longest stuck-sensor episode [measurements].
STUCK_SAMPLES_MAX = 100_000


@dataclass(frozen=True)
class Faults:
    """Fault rates of one direction (module docstring); the defaults inject nothing.

    Attributes
    ----------
    loss, duplicate, reorder, corrupt, nan, stuck : float
        Per-packet probabilities in [0, 1].
    delay_ms, jitter_ms, reorder_ms : float
        Fixed delay, uniform extra delay bound and hold-back of a reordered packet (ms, in
        [0, 10000]).
    stuck_samples : int
        Length of a stuck-sensor episode (measurements, in [1, 100000]).
    """

    loss: float = 0.0
    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    reorder_ms: float = 12.0
    corrupt: float = 0.0
    nan: float = 0.0
    stuck: float = 0.0
    stuck_samples: int = 5

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise LinkValueError(f"{f.name} must be a finite number >= 0, got {v!r}")
            if f.name in ("loss", "duplicate", "reorder", "corrupt", "nan", "stuck") and v > 1:
                raise LinkValueError(f"{f.name} must be a rate in [0, 1], got {v!r}")
            if f.name.endswith("_ms") and v > DELAY_MS_MAX:
                raise LinkValueError(f"{f.name} must be in [0, {DELAY_MS_MAX:g}] ms, got {v!r}")
        if not isinstance(self.stuck_samples, int) or not 1 <= self.stuck_samples <= STUCK_SAMPLES_MAX:
            raise LinkValueError(f"stuck_samples must be an integer in [1, {STUCK_SAMPLES_MAX}], "
                                  f"got {self.stuck_samples!r}")


_NDRAWS = 8


class _Direction:
    """Fault decisions for one direction; ``rewrite`` is True for server -> client."""

    def __init__(self, faults: Faults, rng: np.random.Generator, codec: PacketCodec, rewrite: bool) -> None:
        self.f, self.rng, self.codec, self.rewrite = faults, rng, codec, rewrite
        self.counts: Counter[str] = Counter()
        self.stuck_left = 0
        self.stuck_value = 0.0
        self.session: PacketCodec | None = None

    def plan(self, data: bytes) -> list[tuple[float, bytes]]:
        """The copies to send and their delays (s) for one packet."""
        f = self.f
        r = self.rng.random(_NDRAWS)        # fixed draws per packet: decisions depend on order only
        self.counts["packets"] += 1
        if r[0] < f.loss:
            self.counts["lost"] += 1
            return []
        if self.rewrite:
            data = self._sensor(data, r[5])
        if r[1] < f.corrupt:
            self.counts["corrupted"] += 1
            bit = int(r[6] * len(data) * 8) % (len(data) * 8)
            b = bytearray(data)
            b[bit // 8] ^= 1 << (bit % 8)
            data = bytes(b)
        delay = (f.delay_ms + r[2] * f.jitter_ms) / 1e3
        if r[3] < f.reorder:
            self.counts["reordered"] += 1
            delay += f.reorder_ms / 1e3
        out = [(delay, data)]
        if r[4] < f.duplicate:
            self.counts["duplicated"] += 1
            out.append((delay + r[7] * f.jitter_ms / 1e3, data))
        return out

    def _decode(self, data: bytes) -> Any:
        """The packet under the session codec, or the master's (a pairing challenge, which
        opens the session); None if neither verifies it."""
        for codec in (self.session, self.codec):
            if codec is None:
                continue
            try:
                pkt = codec.decode(data)
            except PacketError:
                continue
            if codec is self.codec and self.codec.authenticated and pkt.kind is Kind.HELLO and pkt.ref:
                self.session = self.codec.for_session(pkt.ref)
            return pkt
        return None

    def _sensor(self, data: bytes, draw: float) -> bytes:
        """NaN and stuck-sensor faults: decode a measurement, replace its value, re-encode."""
        f = self.f
        if f.nan == 0.0 and f.stuck == 0.0:
            return data
        pkt = self._decode(data)
        if pkt is None or pkt.kind is not Kind.MEASUREMENT:
            return data
        value, changed = pkt.value, True
        if self.stuck_left > 0:
            self.stuck_left -= 1
            value = self.stuck_value
            self.counts["stuck"] += 1
        elif draw < f.stuck:
            self.stuck_left, self.stuck_value = f.stuck_samples - 1, value
            self.counts["stuck"] += 1
        elif draw < f.stuck + f.nan:
            value = math.nan
            self.counts["nan"] += 1
        else:
            changed = False
        if not changed:
            return data
        return (self.session or self.codec).encode(Kind.MEASUREMENT, index=pkt.index, value=value, aux=pkt.aux, ref=pkt.ref,
                                 status=pkt.status, sequence=pkt.sequence, timestamp_ns=pkt.timestamp_ns)


class FaultProxy:
    """Seeded fault-injecting relay (module docstring).

    Parameters
    ----------
    upstream : tuple of (str, int)
        The server's address.
    to_server, to_client : Faults, optional
        Faults on commands (client -> server) and on measurements (server -> client).
        Default: none.
    seed : int, optional
        Seed of the fault generators. Default 0.
    key : bytes or None, optional
        The link's shared key, needed to rewrite authenticated measurements. Default None.
    host : str, optional
        Address to listen on for the client. Default ``"127.0.0.1"``.
    port : int, optional
        Listening port; 0 (default) lets the OS choose (see :attr:`address`).
    cut_after : float or None, optional
        Cut the link this many seconds after the first packet from the server is relayed
        (None: never). Default None.
    """

    def __init__(self, upstream: tuple[str, int], to_server: Faults | None = None,
                 to_client: Faults | None = None, *, seed: int = 0, key: bytes | None = None,
                 host: str = "127.0.0.1", port: int = 0, cut_after: float | None = None) -> None:
        if cut_after is not None and (isinstance(cut_after, bool) or not isinstance(cut_after, (int, float))
                                      or not (math.isfinite(cut_after) and cut_after >= 0)):
            raise LinkValueError(f"cut_after must be a finite number of seconds >= 0 or None, got {cut_after!r}")
        if not (isinstance(port, int) and not isinstance(port, bool) and 0 <= port <= 65535):
            raise LinkValueError(f"port must be an integer in [0, 65535], got {port!r}")
        self._cut_after = cut_after
        self._cut_at = math.inf
        ss = np.random.SeedSequence(int(seed))
        rs, rc = (np.random.default_rng(s) for s in ss.spawn(2))
        codec = PacketCodec(key)
        self.upstream = (str(upstream[0]), int(upstream[1]))
        self._up = _Direction(to_server or Faults(), rs, codec, rewrite=False)
        self._down = _Direction(to_client or Faults(), rc, codec, rewrite=True)
        self._front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._front.bind((host, int(port)))
            self._back.bind((host, 0))
        except OSError:
            self._front.close()
            self._back.close()
            raise
        for s in (self._front, self._back):
            s.setblocking(False)
        self._client: tuple[str, int] | None = None
        self._queue: list[tuple[float, int, socket.socket, bytes, str]] = []
        self._tie = itertools.count()
        self._cut = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def address(self) -> tuple[str, int]:
        """Where the client should send: the bound ``(host, port)``."""
        host, port = self._front.getsockname()[:2]
        return str(host), int(port)

    @property
    def counts(self) -> dict[str, dict[str, int]]:
        """Faults applied per direction (``to_server``, ``to_client``)."""
        return {"to_server": dict(self._up.counts), "to_client": dict(self._down.counts)}

    def cut(self) -> None:
        """Drop every packet from now on (a cut link)."""
        self._cut.set()

    def start(self) -> "FaultProxy":
        """Relay in a daemon thread until :meth:`stop`."""
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name="fault-proxy", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        """Deliver the packets in flight (for at most 0.1 s), stop the relay thread and close
        both sockets.

        Parameters
        ----------
        timeout : float, optional
            Seconds to wait for the thread. Default 2.
        """
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
        self._front.close()
        self._back.close()

    def __enter__(self) -> "FaultProxy":
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.stop()

    def _loop(self) -> None:
        flush_until = math.inf
        while True:
            if self._stop.is_set():        # deliver what is in flight (a BYE), for at most 0.1 s
                flush_until = min(flush_until, time.monotonic() + 0.1)
                if not self._queue or time.monotonic() > flush_until:
                    return
            now = time.monotonic()
            if now >= self._cut_at:
                self._cut.set()
            while self._queue and self._queue[0][0] <= now:
                _, _, sock, data, dest = heapq.heappop(self._queue)
                target = self.upstream if dest == "server" else self._client
                if target is not None and not self._cut.is_set():
                    try:
                        sock.sendto(data, target)
                    except OSError:
                        pass
            wait = 0.02 if not self._queue else max(0.0, min(0.02, self._queue[0][0] - now))
            ready, _, _ = select.select([self._front, self._back], [], [], wait)
            for sock in ready:
                self._receive(sock)

    def _receive(self, sock: socket.socket) -> None:
        while True:
            try:
                data, addr = sock.recvfrom(2048)
            except (BlockingIOError, InterruptedError, OSError):
                return
            if self._cut.is_set():
                (self._up if sock is self._front else self._down).counts["cut"] += 1
                continue
            if sock is self._front:
                sender = (str(addr[0]), int(addr[1]))
                if self._client is None and self._up.codec.authenticated and self._up._decode(data) is None:
                    self._up.counts["foreign"] += 1          # with the key: the client is who signs
                    continue
                if self._client is None:
                    self._client = sender
                elif sender != self._client:
                    self._up.counts["foreign"] += 1
                    continue
                direction, out, dest = self._up, self._back, "server"
            else:
                if (str(addr[0]), int(addr[1])) != self.upstream:
                    continue
                direction, out, dest = self._down, self._front, "client"
            now = time.monotonic()
            if dest == "client" and self._cut_after is not None and self._cut_at == math.inf:
                self._cut_at = now + float(self._cut_after)
            for delay, payload in direction.plan(data):
                heapq.heappush(self._queue, (now + delay, next(self._tie), out, payload, dest))
