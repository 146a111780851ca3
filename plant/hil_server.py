"""The simulated bench behind a UDP socket: hardware in the loop (packets of
:mod:`plant.hil_protocol`).

:class:`BenchServer` advances any plant with the protocol ``step(u, Ts) -> mm`` in real time
on a drift-free schedule: sample ``k`` is due at ``start + k·Ts`` on the monotonic clock
(never ``sleep(Ts)`` after the work, which would accumulate the work's time). At each
deadline it measures the position and sends it (``MEASUREMENT``, ``index = k``) to its peer.
One sample holding ``u_neutral`` is spent before the clock starts (it loads the plant's compiled
code, which may take a second, outside the schedule). Between deadlines it waits for
packets. Which command the valve gets is :class:`plant.hil_valve.CommandRule`'s decision
(protocol version 2): a ``COMMAND`` is applied only if it answers the latest measurement
and was computed from the command actually in force (its *basis*); every measurement
echoes the command in force, so the controller always knows what the valve has. An
applied command takes effect when it arrives: the plant is advanced to the arrival instant
with the command held so far, then holds the new one (as a valve driven by an analogue
output would). When no command arrives the last one is held; after ``watchdog`` samples
without an applied command the server commands ``u_neutral`` (5 V holds the piston) and
counts a watchdog trip.

Who may drive the bench: the socket binds 127.0.0.1 unless another host is given; the
peer is the configured ``peer`` address or the sender of the first valid ``HELLO``.
Datagrams from any other address are dropped (``foreign``) before they are decoded; with a
``key`` only HMAC-authenticated packets are accepted, and a sequence number not above the
peer's last one is dropped (``stale``: duplicates and replays). A non-finite command is
dropped (``value``) and never reaches the plant. A ``BYE`` from the peer ends the run
(command back to neutral).
"""

from __future__ import annotations

import logging
import math
import select
import socket
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import PlantTypeError, PlantValueError
from .hil_protocol import DropCounters, Kind, PacketCodec, PacketError, SequenceFilter, Status
from .hil_valve import CommandRule

__all__ = ["BenchServer", "ServerReport"]

logger = logging.getLogger(__name__)

_MIN_SPLIT = 1e-4  # s: the plant is never advanced by less than this (a command arriving later
#                    than edge - _MIN_SPLIT acts over the last _MIN_SPLIT of its sample)


@dataclass(frozen=True)
class ServerReport:
    """What the bench did during :meth:`BenchServer.serve`.

    Attributes
    ----------
    y : numpy.ndarray
        Measured position at samples 1..n (mm), the values sent (or that would have been).
    u : numpy.ndarray
        Command in force at the end of each sample (V).
    applied : tuple of float
        Every command value applied from the peer, in order (after the ``du_max`` limit).
    applied_at : tuple of int
        For each of them, the index into ``u`` of the first sample it acted on.
    drops : dict
        Dropped datagrams by reason (module docstring; :mod:`plant.hil_valve` for
        ``late_command``, ``index`` and ``basis``).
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
        Accepted commands the ``du_max`` limit clipped.
    late_applied : int
        Commands applied although they answered an older measurement than the latest
        (:mod:`plant.hil_valve`).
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

    @property
    def samples(self) -> int:
        """Number of samples taken."""
        return int(self.y.size)


class BenchServer:
    """A plant served over UDP in real time (module docstring).

    Parameters
    ----------
    plant : object
        Anything with ``step(u, Ts) -> y`` (mm), e.g. :class:`plant.PneumaticCylinder`.
    Ts : float, optional
        Sampling period (s), ``> 0``. Default 0.01.
    host : str, optional
        Address to bind. Default ``"127.0.0.1"`` (loopback only).
    port : int, optional
        UDP port; 0 (default) lets the OS choose (see :attr:`address`).
    key : bytes or None, optional
        Shared key: authenticate every packet (HMAC-SHA256). Default None (CRC32).
    peer : tuple of (str, int) or None, optional
        The only address allowed to drive the bench; default: the first sender of a valid
        ``HELLO``.
    u_neutral : float, optional
        Command before the first one and on a watchdog trip or ``BYE`` (V). Default 5.0.
    watchdog : int or None, optional
        Samples without a valid command before commanding ``u_neutral``, ``>= 1``;
        None disables it. Default 10.
    du_max : float or None, optional
        Slew limit of the valve driver (V per sample, ``> 0``): an applied command is
        clipped to within ``du_max`` of the command in force over the previous sample. An
        extra safety layer: the application rule alone keeps the valve within the
        controller's own slew limit. The watchdog's, a ``BYE``'s and a ``SAFE`` command's
        return to neutral are not limited. Default None (no limit).
    """

    def __init__(self, plant: Any, Ts: float = 0.01, *, host: str = "127.0.0.1", port: int = 0,
                 key: bytes | None = None, peer: tuple[str, int] | None = None,
                 u_neutral: float = 5.0, watchdog: int | None = 10, du_max: float | None = None) -> None:
        if not callable(getattr(plant, "step", None)):
            raise PlantTypeError(f"plant must have a step(u, Ts) method, got {type(plant).__name__}")
        if isinstance(Ts, bool) or not isinstance(Ts, (int, float)) or not (math.isfinite(Ts) and Ts > 0):
            raise PlantValueError(f"Ts must be a finite number > 0 s, got {Ts!r}")
        if watchdog is not None and (isinstance(watchdog, bool) or not isinstance(watchdog, int) or watchdog < 1):
            raise PlantValueError(f"watchdog must be an integer >= 1 or None, got {watchdog!r}")
        if not math.isfinite(float(u_neutral)):
            raise PlantValueError(f"u_neutral must be a finite voltage, got {u_neutral!r}")
        if du_max is not None and (isinstance(du_max, bool) or not isinstance(du_max, (int, float))
                                   or not (math.isfinite(du_max) and du_max > 0)):
            raise PlantValueError(f"du_max must be a finite number > 0 (V per sample) or None, got {du_max!r}")
        self.du_max = None if du_max is None else float(du_max)
        self.plant, self.Ts = plant, float(Ts)
        self.u_neutral, self.watchdog = float(u_neutral), watchdog
        self._codec = PacketCodec(key)
        self._configured_peer = None if peer is None else (str(peer[0]), int(peer[1]))
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((host, int(port)))
        except OSError:
            self._sock.close()
            raise
        self._sock.setblocking(False)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._report: ServerReport | None = None
        self._error: BaseException | None = None

    @property
    def address(self) -> tuple[str, int]:
        """The bound ``(host, port)``."""
        host, port = self._sock.getsockname()[:2]
        return str(host), int(port)

    @property
    def report(self) -> ServerReport | None:
        """The report of the last finished :meth:`serve` (None while running)."""
        return self._report

    # ------------------------------------------------------------------ running
    def serve(self, duration: float | None = None, max_samples: int | None = None) -> ServerReport:
        """Run until ``duration`` (s) or ``max_samples`` samples, a ``BYE`` or :meth:`stop`.

        Parameters
        ----------
        duration : float or None, optional
            Wall-clock length (s); None: no limit from time.
        max_samples : int or None, optional
            Samples to take; None: no limit from the count. With both None only ``BYE`` or
            :meth:`stop` ends the run.
        """
        run = _Run(self, duration, max_samples)
        self._report = run.loop()
        return self._report

    def start(self, duration: float | None = None, max_samples: int | None = None) -> "BenchServer":
        """Run :meth:`serve` in a daemon thread; :meth:`stop` ends it.

        Parameters
        ----------
        duration, max_samples : float or int or None, optional
            As for :meth:`serve`.
        """
        def target() -> None:
            try:
                self.serve(duration, max_samples)
            except BaseException as exc:  # noqa: BLE001 - re-raised by stop()
                self._error = exc

        self._stop.clear()
        self._thread = threading.Thread(target=target, name="bench-server", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout: float = 2.0) -> ServerReport | None:
        """End a running :meth:`serve`, join the thread, close the socket; return the report.

        Parameters
        ----------
        timeout : float, optional
            Seconds to wait for the thread. Default 2.
        """
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            if self._thread.is_alive():
                logger.warning("bench server thread did not stop within %s s", timeout)
            self._thread = None
        self._sock.close()
        if self._error is not None:
            err, self._error = self._error, None
            raise err
        return self._report

    def __enter__(self) -> "BenchServer":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop()


class _Run:
    """One :meth:`BenchServer.serve`: the schedule, the held command and the counters."""

    def __init__(self, srv: BenchServer, duration: float | None, max_samples: int | None) -> None:
        self.srv = srv
        self.Ts_ns = int(round(srv.Ts * 1e9))
        limit = math.inf if max_samples is None else int(max_samples)
        if duration is not None:
            limit = min(limit, int(round(float(duration) / srv.Ts)))
        self.limit = limit
        self.by_count = max_samples is not None and (duration is None or
                                                     int(max_samples) <= round(float(duration) / srv.Ts))
        self.peer = srv._configured_peer
        self.seq = SequenceFilter()
        self.drops = DropCounters()
        self.u = srv.u_neutral                  # the command the plant holds now
        self.rule = CommandRule(srv.u_neutral, srv.du_max)
        self.applied: list[float] = []
        self.applied_at: list[int] = []
        self.ys: list[float] = []
        self.us: list[float] = []
        self.sim_t = 0.0           # plant time within the run (s)
        self.since_cmd = 0
        self.trips = 0
        self.late = 0
        self.ended_by = ""

    def loop(self) -> ServerReport:
        srv = self.srv
        srv.plant.step(self.u, srv.Ts)   # sample 0, before the clock: loads compiled code (numba)
        self.start = time.monotonic_ns()
        k = 0
        while True:
            if k >= self.limit:
                self.ended_by = "samples" if self.by_count else "duration"
                break
            if srv._stop.is_set():   # what arrived before the stop is still handled
                self.ended_by = "stop" if self._drain(k) else "bye"
                break
            deadline = self.start + (k + 1) * self.Ts_ns
            if not self._wait(k, deadline):
                break
            if time.monotonic_ns() - deadline > self.Ts_ns // 2:
                self.late += 1
            k += 1
            self._sample(k)
        self.u = srv.u_neutral
        self.rule.to_neutral()
        for reason, n in self.rule.drops.items():
            self.drops.add(reason, n)
        return ServerReport(y=np.array(self.ys), u=np.array(self.us), applied=tuple(self.applied),
                            applied_at=tuple(self.applied_at),
                            drops=self.drops.as_dict(), watchdog_trips=self.trips, late_wakeups=self.late,
                            slew_limited=self.rule.slew_limited, late_applied=self.rule.late_applied,
                            peer=self.peer, ended_by=self.ended_by, start_ns=self.start)

    def _wait(self, k: int, deadline: int) -> bool:
        """Handle packets until ``deadline`` (ns); False when a BYE ended the run."""
        sock = self.srv._sock
        while True:
            remaining = deadline - time.monotonic_ns()
            if remaining <= 0:
                return True
            ready, _, _ = select.select([sock], [], [], min(remaining / 1e9, 0.05))
            if not ready:
                if self.srv._stop.is_set():
                    return True
                continue
            if not self._drain(k):
                self.ended_by = "bye"
                return False

    def _drain(self, k: int) -> bool:
        """Handle every datagram waiting in the socket; False when one was the peer's BYE."""
        sock = self.srv._sock
        while True:
            try:
                data, addr = sock.recvfrom(2048)
            except (BlockingIOError, InterruptedError):
                return True
            except OSError:      # e.g. ICMP port unreachable reported on Linux
                return True
            if not self._handle(data, (str(addr[0]), int(addr[1])), k):
                return False

    def _handle(self, data: bytes, addr: tuple[str, int], k: int) -> bool:
        if self.peer is not None and addr != self.peer:
            self.drops.add("foreign")
            return True
        try:
            pkt = self.srv._codec.decode(data)
        except PacketError as exc:
            self.drops.add(exc.reason)
            return True
        if self.peer is None:
            if pkt.kind is not Kind.HELLO:
                self.drops.add("unpaired")
                return True
            self.peer = addr
            logger.info("bench paired with %s:%d", *addr)
        if not self.seq.accept(pkt.sequence):
            self.drops.add("stale")
            return True
        if pkt.kind is Kind.BYE:
            return False
        if pkt.kind is Kind.COMMAND:
            if not math.isfinite(pkt.value):
                self.drops.add("value")
                return True
            self._command(pkt, k)
        elif pkt.kind is not Kind.HELLO:
            self.drops.add("kind")
        return True

    def _command(self, pkt: Any, k: int) -> None:
        """Offer the command to the rule; an applied one takes effect at its arrival (the
        plant is advanced to now with the old command first)."""
        Ts = self.srv.Ts
        now = (time.monotonic_ns() - self.start) / 1e9
        edge = (k + 1) * Ts
        t_arr = min(max(now, self.sim_t), edge - _MIN_SPLIT)    # the rest of the sample holds it
        u = self.rule.offer(pkt.value, pkt.aux, pkt.index, pkt.sequence, k, safe=bool(pkt.status & Status.SAFE))
        if u is None:
            return
        self.since_cmd = 0
        self.applied.append(u)
        self.applied_at.append(k)
        if t_arr - self.sim_t > _MIN_SPLIT:
            self.srv.plant.step(self.u, t_arr - self.sim_t)
            self.sim_t = t_arr
        self.u = u

    def _sample(self, k: int) -> None:
        srv = self.srv
        y = float(srv.plant.step(self.u, k * srv.Ts - self.sim_t))
        self.sim_t = k * srv.Ts
        self.ys.append(y)
        self.us.append(self.u)
        self.since_cmd += 1
        if srv.watchdog is not None and self.since_cmd >= srv.watchdog and not self.rule.neutral:
            self.u = srv.u_neutral
            self.rule.to_neutral()
            self.trips += 1
        u_echo, seq, status = self.rule.tick()
        if self.peer is not None:
            try:
                srv._sock.sendto(srv._codec.encode(Kind.MEASUREMENT, index=k, value=y, aux=u_echo, ref=seq,
                                                   status=status), self.peer)
            except OSError as exc:
                self.drops.add("send_error")
                logger.debug("send to %s failed: %s", self.peer, exc)
