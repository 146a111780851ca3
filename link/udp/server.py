"""The simulated bench behind a UDP socket: hardware in the loop (packets of
:mod:`link.udp.protocol`).

:class:`BenchServer` advances any plant with the protocol ``step(u, Ts) -> mm`` in real time
on a drift-free schedule: sample ``k`` is due at ``start + k·Ts`` on the monotonic clock
(never ``sleep(Ts)`` after the work, which would accumulate the work's time). At each
deadline it measures the position and sends it (``MEASUREMENT``, ``index = k``) to its peer.
One sample holding ``u_neutral`` is spent before the clock starts (it loads the plant's compiled
code, which may take a second, outside the schedule). Between deadlines it waits for
packets. Which command the valve gets is :class:`link.udp.valve.CommandRule`'s decision
(protocol version 2): a ``COMMAND`` is applied only if it answers the latest measurement
and was computed from the command actually in force (its *basis*); every measurement
echoes the command in force, so the controller always knows what the valve has. An
applied command takes effect when it arrives: the plant is advanced to the arrival instant
with the command held so far, then holds the new one (as a valve driven by an analogue
output would). When no command arrives the last one is held; after ``watchdog`` samples
without an applied command the server commands ``u_neutral`` (5 V holds the piston) and
counts a watchdog trip.

What each datagram does and what each sample sends is :class:`link.udp.session.BenchSession`'s
decision (this module is its socket and its clock). Who may drive the bench: the socket binds
127.0.0.1 unless another host is given; the bench is **authenticated by default**: without a
``key`` it generates one (:attr:`BenchServer.key`, to hand to the client), and pairs only
through the challenge of :mod:`link.udp.protocol`, so a local intruder who speaks first
neither pairs nor replays its way in. ``insecure=True`` serves without authentication (the
first valid ``HELLO`` pairs) and logs a warning.
"""

from __future__ import annotations

import logging
import math
import select
import socket
import threading
import time
from typing import Any

from ..errors import LinkTypeError, LinkValueError
from .protocol import (DEFAULT_COPIES, MAX_SAMPLES, PacketCodec, check_actuation_offset, check_copies,
                       check_link_period, check_link_samples, new_key)
from .session import BenchSession, ServerReport
from .valve import DEFAULT_MISSING, CommandRule

__all__ = ["BenchServer", "ServerReport", "WATCHDOG_MAX"]

logger = logging.getLogger(__name__)

#: Largest watchdog accepted [samples].
WATCHDOG_MAX = 100_000


class BenchServer:
    """A plant served over UDP in real time (module docstring).

    Parameters
    ----------
    plant : object
        Anything with ``step(u, Ts) -> y`` (mm), e.g. :class:`plant.PneumaticCylinder`.
    Ts : float, optional
        Sampling period (s), in [1e-3, 1] (:data:`link.udp.protocol.TS_RANGE`). Default 0.01.
    host : str, optional
        Address to bind. Default ``"127.0.0.1"`` (loopback only).
    port : int, optional
        UDP port in [0, 65535]; 0 (default) lets the OS choose (see :attr:`address`).
    key : bytes or None, optional
        Shared key (>= 16 bytes): every packet is authenticated (HMAC-SHA256) and pairing is
        the challenge of :mod:`link.udp.protocol`. Default None: a fresh random key
        (:attr:`key`), unless ``insecure``.
    peer : tuple of (str, int) or None, optional
        The only address allowed to drive the bench; default: whoever pairs first.
    u_neutral : float, optional
        Command before the first one, and where a ``SAFE`` command, a watchdog trip and a
        ``BYE`` send the valve (V), inside ``u_range``. Default 5.0.
    watchdog : int or None, optional
        Samples without a valid command before heading for ``u_neutral``, in [1, 100000];
        None disables it. Default 10.
    du_max : float or None, optional
        Slew limit of the valve driver (V per sample, ``> 0``): every value the valve gets,
        whatever its packet's flags (a safe stop's and the watchdog's return to neutral
        included), lies within ``du_max`` of the value in force over the previous sample.
        An extra safety layer: the application rule alone keeps the valve within the
        controller's own slew limit. Default None (no limit).
    u_range : tuple of float, optional
        The bench's command range (V): a command outside is clipped into it and counted
        (``range_limited``). Default ``(0.0, 10.0)``, the DAQ output.
    insecure : bool, optional
        Serve without authentication (CRC32 only; the first valid ``HELLO`` pairs); logs a
        warning. Default False. Not together with ``key``.
    copies : int, optional
        Copies of every measurement sent, in [1, 8] (redundant sending,
        :mod:`link.udp.protocol`). Default 2.
    actuation_offset : float, optional
        The actuation offset ``D`` (s), in ``(0.1 ms, Ts − 0.1 ms]`` or 0: a command answering measurement
        ``k`` that arrives by ``k·Ts + D`` acts at exactly ``k·Ts + D``
        (:mod:`link.udp.session`); the controller's model must know it. Default 0: a
        command acts at its arrival.
    missing : {"hold", "continue"}, optional
        What the valve does when no command has come by ``k·Ts + D``: hold the command in
        force, or continue the last move once (:class:`~link.udp.valve.CommandRule`; acts
        only with an actuation offset). Default :data:`~link.udp.valve.DEFAULT_MISSING`.
    """

    def __init__(self, plant: Any, Ts: float = 0.01, *, host: str = "127.0.0.1", port: int = 0,
                 key: bytes | None = None, peer: tuple[str, int] | None = None,
                 u_neutral: float = 5.0, watchdog: int | None = 10, du_max: float | None = None,
                 u_range: tuple[float, float] = (0.0, 10.0), insecure: bool = False,
                 copies: int = DEFAULT_COPIES, actuation_offset: float = 0.0,
                 missing: str = DEFAULT_MISSING) -> None:
        if not callable(getattr(plant, "step", None)):
            raise LinkTypeError(f"plant must have a step(u, Ts) method, got {type(plant).__name__}")
        self.Ts = check_link_period(Ts)
        if watchdog is not None and (isinstance(watchdog, bool) or not isinstance(watchdog, int)
                                     or not 1 <= watchdog <= WATCHDOG_MAX):
            raise LinkValueError(f"watchdog must be an integer in [1, {WATCHDOG_MAX}] or None, got {watchdog!r}")
        if du_max is not None and (isinstance(du_max, bool) or not isinstance(du_max, (int, float))
                                   or not (math.isfinite(du_max) and du_max > 0)):
            raise LinkValueError(f"du_max must be a finite number > 0 (V per sample) or None, got {du_max!r}")
        lo, hi = (float(v) for v in u_range)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise LinkValueError(f"u_range must be finite (u_min, u_max) with u_min < u_max, got {u_range!r}")
        if not (isinstance(port, int) and not isinstance(port, bool) and 0 <= port <= 65535):
            raise LinkValueError(f"port must be an integer in [0, 65535], got {port!r}")
        if insecure and key is not None:
            raise LinkValueError("key and insecure=True contradict each other: pass one of them")
        if not insecure:
            key = new_key() if key is None else key
            PacketCodec(key)                     # a bad key fails here
        else:
            logger.warning("bench server without authentication (insecure=True): the first local "
                           "HELLO owns the bench")
        self.copies = check_copies(copies)
        self.actuation_offset = check_actuation_offset(actuation_offset, self.Ts)
        self.du_max = None if du_max is None else float(du_max)
        self.u_range = (lo, hi)
        self.plant = plant
        self.u_neutral, self.watchdog = float(u_neutral), watchdog
        self.missing = missing
        CommandRule(self.u_neutral, self.du_max, self.u_range, missing)   # u_neutral inside u_range, missing known
        self._key = None if insecure else bytes(key)              # type: ignore[arg-type]
        self._configured_peer = None if peer is None else (str(peer[0]), int(peer[1]))
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((host, port))
        except OSError:
            self._sock.close()
            raise
        self._sock.setblocking(False)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._report: ServerReport | None = None
        self._error: BaseException | None = None

    @property
    def key(self) -> bytes | None:
        """The shared key the client needs (None when insecure)."""
        return self._key

    @property
    def address(self) -> tuple[str, int]:
        """The bound ``(host, port)``."""
        host, port = self._sock.getsockname()[:2]
        return str(host), int(port)

    @property
    def report(self) -> ServerReport | None:
        """The report of the last finished :meth:`serve` (None while running)."""
        return self._report

    def session(self) -> BenchSession:
        """A fresh :class:`~link.udp.session.BenchSession` with this server's settings (what
        :meth:`serve` runs; also to drive the protocol one call at a time)."""
        rule = CommandRule(self.u_neutral, self.du_max, self.u_range, self.missing)
        return BenchSession(self.plant, self.Ts, self._key, rule, self.watchdog, peer=self._configured_peer,
                            offset=self.actuation_offset)

    # ------------------------------------------------------------------ running
    def serve(self, duration: float | None = None, max_samples: int | None = None) -> ServerReport:
        """Run until ``duration`` (s) or ``max_samples`` samples, a ``BYE`` or :meth:`stop`.

        Parameters
        ----------
        duration : float or None, optional
            Wall-clock length (s), at most ``MAX_SAMPLES·Ts``; None: no limit from time.
        max_samples : int or None, optional
            Samples to take, in [1, :data:`link.udp.protocol.MAX_SAMPLES`]; None: no limit
            from the count. With both None a ``BYE``, :meth:`stop` or ``MAX_SAMPLES`` end
            the run.
        """
        limit, by_count = MAX_SAMPLES, True
        if max_samples is not None:
            limit = check_link_samples("max_samples", max_samples)
        if duration is not None:
            if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not duration > 0:
                raise LinkValueError(f"duration must be a number of seconds > 0 or None, got {duration!r}")
            n = check_link_samples("duration / Ts", max(1, round(float(duration) / self.Ts)))
            if n < limit or max_samples is None:
                limit, by_count = n, max_samples is not None and int(max_samples) <= n
        run = _Run(self, self.session(), limit, by_count)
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

    def join(self) -> ServerReport | None:
        """Wait until a :meth:`start`-ed run ends by itself (its sample count or duration, or
        the peer's ``BYE``) and return its report; :meth:`stop` then closes the socket. A run
        started without a limit ends only on a ``BYE``: give it one.

        A test waits here for a bounded count of samples rather than for a time.
        """
        if self._thread is not None:
            self._thread.join()
        return self._report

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
    """One :meth:`BenchServer.serve`: the schedule and the socket around a session."""

    def __init__(self, srv: BenchServer, session: BenchSession, limit: int, by_count: bool) -> None:
        self.srv, self.session, self.limit, self.by_count = srv, session, limit, by_count
        self.Ts_ns = int(round(srv.Ts * 1e9))
        self.late = 0
        self.ended_by = ""

    def loop(self) -> ServerReport:
        srv = self.srv
        self.session.warm_up()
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
            self._send(self.session.sample(k))
        return self.session.report(self.ended_by, self.start, self.late)

    def _send(self, data: bytes | None) -> None:
        if data is not None:
            for _ in range(self.srv.copies):         # redundant sending (link.udp.protocol)
                self._sendto(data, self.session.peer)

    def _sendto(self, data: bytes, addr: Any) -> None:
        try:
            self.srv._sock.sendto(data, addr)
        except OSError as exc:
            self.session.drops.add("send_error")
            logger.debug("send to %s failed: %s", addr, exc)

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
            now = (time.monotonic_ns() - self.start) / 1e9
            alive = self.session.handle(data, (str(addr[0]), int(addr[1])), k, now)
            for reply, to in self.session.outbox:
                self._sendto(reply, to)
            self.session.outbox.clear()
            if not alive:
                return False
