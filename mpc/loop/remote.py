"""The closed loop over a UDP link to a bench server (hardware in the loop):
:func:`run_remote`, the remote counterpart of :func:`mpc.run_closed_loop`.

The server (:class:`link.udp.server.BenchServer`, or real hardware speaking
:mod:`link.udp.protocol`) sets the clock: it sends one measurement per sample. The client
pairs with a ``HELLO`` (on an authenticated link, the default: answering the bench's
challenge under the session key, :mod:`link.udp.protocol`), takes the first finite measurement as sample 0 and from then on
expects sample ``j`` at ``anchor + j·Ts`` (the anchor is the earliest arrival seen,
``arrival − j·Ts``: a drift-free schedule that a late first packet does not shift). For each
sample it waits at most ``wait·Ts`` past the expected arrival; then

1. the command the bench echoes as in force (protocol version 2: every measurement
   carries it, even one whose position is NaN) is fed back to the controller through its
   ``set_applied(u)`` hook before anything else, when it differs from the controller's own
   last command: a lost or refused command then corrupts neither the slew limit (taken
   from what the valve has) nor the model history (DMC's free response records what the
   plant received). An echo in a measurement expected before the last command was sent
   (the client behind its samples) predates that command and is not fed back;
2. the measurement (or its absence) goes through a :class:`~mpc.loop.guards.LinkGuard`:
   a missing or invalid sample is replaced by the model's prediction (DMC family) or the
   last value, and counted;
3. ``u = controller.step(y, w)``; a non-finite ``u`` is never sent: the command in force is
   held and the event counted;
4. the command goes out (``COMMAND``, answering that sample's index, with its *basis*: the
   command in force the move was computed from, the controller's ``u_prev``). The bench
   applies it only if the basis is what it has (:mod:`link.udp.valve`), so the valve
   never jumps by more than one of the controller's moves.

A client slower than ``Ts`` does not fall further and further behind: when a newer sample
has already arrived, the older ones are skipped (the command held over them, each counted
as ``skipped`` and as a deadline miss). A controller with internal state (DMC, EKF) then
sees one step spanning several samples: a slow controller is a mistake this only limits.

After ``max_losses`` bad samples in a row the guard trips: the client sends a ``SAFE``
command (``u_safe``, 5 V, recorded; the bench goes to its *own* neutral, at its slew limit,
whatever the packet's value) and a ``BYE`` and ends the run with a safe stop.
Packets from any other address than the server's, failing their CRC/HMAC, or with a
sequence number not above the last one are dropped and counted; so is a measurement that
arrives after its sample's wait (``late``).

Latency is the time from a sample's expected arrival to its command being sent; a
*deadline miss* is a command sent after the next sample's expected arrival.
"""

from __future__ import annotations

import logging
import math
import select
import socket
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from link.udp.protocol import (DEFAULT_COPIES, DropCounters, Kind, Packet, PacketCodec, PacketError, SequenceFilter,
                               Status, check_copies, check_link_period, check_link_samples)

from .heap import frozen_heap
from .._validation import check_positive_int, check_real
from .closed_loop import Trajectory, _reference_sampler, _resolve_duration
from ..errors import MPCTypeError, MPCValueError
from .guards import LinkGuard
from .participants import as_controller, loop_period, preview_horizon, solver_counts
from ..protocol import Controller

__all__ = ["run_remote", "run_link", "RemoteTrajectory", "LinkReport", "LinkTimeoutError"]

logger = logging.getLogger(__name__)


class LinkTimeoutError(TimeoutError):
    """The bench server did not answer (no measurement within ``connect_timeout``)."""


@dataclass(frozen=True)
class LinkReport:
    """What the link and the guard did during a :func:`run_remote`.

    Attributes
    ----------
    drops : dict
        Datagrams dropped by the client, by reason (``foreign``, ``crc``, ``auth``,
        ``stale``, ``late``, ``kind``, ``length``, ...).
    bad_samples : dict
        Samples the guard replaced, by reason (``missing``, ``invalid``).
    substituted : int
        Samples given to the controller as an estimate.
    nonfinite_commands : int
        Controller outputs that were not finite (the last command was sent instead).
    skipped : int
        Samples skipped because a newer one had already arrived (the controller was
        slower than ``Ts``); the command was held over them.
    safe_stop : bool
        Whether the run ended in a safe stop.
    safe_stop_sample : int or None
        Sample (trajectory index) of the safe stop.
    first_index : int
        Server sample number of trajectory sample 0.
    echo_corrections : int
        Samples where the bench's echo differed from the controller's last command and was
        fed back (``set_applied``).
    commands_not_applied : int
        Echoes showing that the previous command did not reach the valve (lost, late, or
        refused by the bench's rule).
    """

    drops: dict[str, int]
    bad_samples: dict[str, int]
    substituted: int
    nonfinite_commands: int
    skipped: int
    safe_stop: bool
    safe_stop_sample: int | None
    first_index: int
    echo_corrections: int = 0
    commands_not_applied: int = 0


@dataclass(frozen=True)
class RemoteTrajectory(Trajectory):
    """A :class:`~mpc.Trajectory` of a remote run; ``y`` is what the controller was given.

    Attributes
    ----------
    t, y, u, w, solve_time, Ts, u_init, label, realtime, latency, deadline_misses, bad, fallbacks,
    relaxed_steps, relaxed_excursion
        As for :class:`~mpc.Trajectory` (``y``: the measurement, or the guard's estimate
        where ``substituted``; ``latency``: expected arrival to command sent).
    substituted : numpy.ndarray or None
        Per sample: whether ``y`` is the guard's estimate (or held value) rather than a
        measurement.
    skipped : numpy.ndarray or None
        Per sample: skipped because a newer sample had arrived (no controller call, no
        command sent; ``y`` is the measurement that was not used).
    applied : numpy.ndarray or None
        Per sample: the command the bench echoed as in force when it measured (V), NaN
        where no measurement arrived or where it was expected before the last command was
        sent (the echo predates that command: not fed back).
    basis : numpy.ndarray or None
        Per sample: the command in force the move sent departs from (V; the echo when it
        arrived, else the controller's own last command). A controller that keeps its
        limits sends ``|u − basis| <= du_max``; consecutive *sent* commands may differ by
        more when one was not applied.
    link : LinkReport or None
        Counters of the link and the guard.
    """

    substituted: np.ndarray | None = None
    skipped: np.ndarray | None = None
    applied: np.ndarray | None = None
    basis: np.ndarray | None = None
    link: LinkReport | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("applied", "basis"):
            if getattr(self, name) is not None:
                a = np.array(getattr(self, name), dtype=float)
                if a.shape != self.t.shape:
                    raise MPCValueError(f"{name} must have the same length as t ({self.t.size})")
                a.setflags(write=False)
                object.__setattr__(self, name, a)
        for name in ("substituted", "skipped"):
            if getattr(self, name) is not None:
                s = np.array(getattr(self, name), dtype=bool)
                if s.size != self.t.size:
                    raise MPCValueError(f"{name} must have the same length as t ({self.t.size})")
                s.setflags(write=False)
                object.__setattr__(self, name, s)


class UdpLink:
    """The client's end of the UDP link: pairing, the measurement buffer, the anchor and the
    counters; and the bench behind it as a :class:`plant.protocol.Plant` (:meth:`measure`,
    :meth:`step`, :meth:`reset`, :attr:`Ts`), so :func:`mpc.run_closed_loop` runs over it as
    over the simulator (without the link's own guard, safe stop and statistics, which
    :func:`run_remote` adds).

    Parameters
    ----------
    address : tuple of (str, int)
        The bench server's (or fault proxy's) UDP address.
    key : bytes or None
        Shared key of the authenticated link (None: insecure, CRC32 only).
    Ts : float
        The bench's sampling period (s).
    copies : int, optional
        Copies of every packet sent (redundant sending, :mod:`link.udp.protocol`).
    """

    def __init__(self, address: tuple[str, int], key: bytes | None, Ts: float, copies: int = DEFAULT_COPIES) -> None:
        self.server = (str(address[0]), int(address[1]))
        self.copies = copies
        self.master = self.codec = PacketCodec(key)
        self.nonce: int | None = None          # the bench's challenge, once answered
        self.seq = SequenceFilter()
        self.drops = DropCounters()
        self.Ts_ns = int(round(Ts * 1e9))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((self.server[0] if self.server[0].startswith("127.") else "0.0.0.0", 0))
        self.sock.setblocking(False)
        self.k0: int | None = None
        self.anchor = 0
        self.current = 0                       # trajectory index being waited for
        self.buffer: dict[int, Packet] = {}
        self._j, self._u, self._y = 0, math.nan, math.nan   # the plant protocol's sample, command, measurement

    def send(self, kind: Kind, index: int = 0, value: float = 0.0, basis: float = 0.0,
             status: int = 0) -> int:
        ref = self.nonce or 0 if kind is Kind.HELLO else 0
        data = self.codec.encode(kind, index=index, value=value, aux=basis, ref=ref, status=status)
        for _ in range(self.copies):             # redundant sending (link.udp.protocol)
            try:
                self.sock.sendto(data, self.server)
            except OSError:
                self.drops.add("send_error")
        return time.monotonic_ns()

    def connect(self, timeout: float) -> None:
        """HELLO every 20 ms until the first finite measurement arrives (on a keyed link the
        HELLOs answer the bench's challenge once it has arrived)."""
        end = time.monotonic_ns() + int(timeout * 1e9)
        while self.k0 is None:
            now = self.send(Kind.HELLO)
            if now >= end:
                raise LinkTimeoutError(f"no measurement from {self.server[0]}:{self.server[1]} "
                                       f"within connect_timeout = {timeout} s")
            self.poll(min(end, now + 20_000_000), want=0)

    def wait_for(self, j: int, deadline_ns: int) -> Packet | None:
        """The measurement of sample ``j`` if it arrives before ``deadline_ns``, else None."""
        self.current = j
        self.poll(deadline_ns, want=j)
        return self.buffer.pop(j, None)

    def poll(self, until_ns: int, want: int | None = None) -> None:
        while True:
            self._drain()
            if want is not None and want in self.buffer:
                return
            remaining = until_ns - time.monotonic_ns()
            if remaining <= 0:
                return
            select.select([self.sock], [], [], remaining / 1e9)

    def _drain(self) -> None:
        while True:
            try:
                data, addr = self.sock.recvfrom(2048)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:          # ICMP port unreachable while the server is not up
                self.drops.add("socket_error")
                return
            self._accept(data, (str(addr[0]), int(addr[1])), time.monotonic_ns())

    def _accept(self, data: bytes, addr: tuple[str, int], now: int) -> None:
        if addr != self.server:
            self.drops.add("foreign")
            return
        try:
            pkt = self.codec.decode(data)
        except PacketError as exc:
            if not self._challenge(data):
                self.drops.add(exc.reason)
            return
        if pkt.kind is Kind.HELLO and self.codec is self.master and self._challenge(data):
            return
        if pkt.kind is not Kind.MEASUREMENT:
            self.drops.add("kind")
            return
        rejected = self.seq.rejection(pkt.sequence)
        if rejected is not None:
            self.drops.add(rejected)         # "duplicate": a redundant copy
            return
        if self.k0 is None:
            if not math.isfinite(pkt.value):
                return
            self.k0, self.anchor = pkt.index, now
        j = pkt.index - self.k0
        if j < self.current:
            self.drops.add("late")
            return
        self.anchor = min(self.anchor, now - j * self.Ts_ns)
        self.buffer[j] = pkt

    @property
    def last_sequence(self) -> int:
        """Sequence number of the last packet sent (the bench echoes it as ``ref``)."""
        return self.codec.last_sequence

    def _challenge(self, data: bytes) -> bool:
        """Whether ``data`` is the bench's challenge under the shared key (answered: from now
        on this client signs with the session key)."""
        if not self.master.authenticated:
            return False
        try:
            pkt = self.master.decode(data)
        except PacketError:
            return False
        if pkt.kind is not Kind.HELLO or pkt.ref == 0:
            return False
        if self.nonce is None:
            self.nonce, self.codec = pkt.ref, self.master.for_session(pkt.ref)
        return True

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()

    # ------------------------------------------------------------------ plant protocol
    @property
    def Ts(self) -> float:
        """The bench's sampling period (s)."""
        return self.Ts_ns / 1e9

    def measure(self) -> float:
        """The measurement of the current sample (mm): pairs with the bench first (waiting up
        to :data:`PLANT_CONNECT_TIMEOUT` for its first measurement)."""
        if self.k0 is None:
            self.connect(PLANT_CONNECT_TIMEOUT)
            self._j, self._u = 0, math.nan
            return float(self.buffer.pop(0).value)
        return self._y

    def step(self, u: float) -> float:
        """Plant protocol: send ``u`` as the command of the current sample and return the
        measurement of the next one (mm; NaN if it does not arrive within one sample after
        it is due: the loop's guard stands in for it). The command departs from the one the
        bench last echoed as in force (its basis rule).

        Parameters
        ----------
        u : float
            Command (V).
        """
        if self.k0 is None:
            self.measure()
        u = check_real("u", u)
        basis = u if not math.isfinite(self._u) else self._u
        self.send(Kind.COMMAND, self.k0 + self._j, u, basis)
        self._u = u
        self._j += 1
        pkt = self.wait_for(self._j, self.anchor + (self._j + 1) * self.Ts_ns)
        if pkt is None:
            self._y = math.nan
            return self._y
        if math.isfinite(pkt.aux):
            self._u = float(pkt.aux)               # the command the bench has in force
        self._y = float(pkt.value)
        return self._y

    def reset(self) -> None:
        """Plant protocol: end the session (BYE, the bench ends its run); the next
        :meth:`measure` or :meth:`step` pairs again with a bench served anew. A UDP bench
        cannot be put back to its initial state from the client."""
        if self.k0 is not None:
            for _ in range(3):                      # UDP: say it more than once
                self.send(Kind.BYE)
        self.k0, self.anchor, self.current, self.nonce = None, 0, 0, None
        self.codec = self.master
        self.seq = SequenceFilter()
        self.buffer.clear()


#: How long :meth:`UdpLink.measure` waits for the bench's first measurement (s).
PLANT_CONNECT_TIMEOUT = 2.0

#: Largest ``connect_timeout`` [s] and ``max_losses`` [samples] accepted.
CONNECT_TIMEOUT_MAX = 600.0
MAX_LOSSES_MAX = 100_000


def _check_args(controller: Any, Ts: Any, wait: Any, u_safe: Any, max_losses: Any,
                connect_timeout: Any) -> tuple[Controller, float, float, float, int, float]:
    controller = as_controller(controller)
    if Ts is not None:
        Ts = check_link_period(check_real("Ts", Ts), MPCValueError)
    Ts = check_link_period(loop_period(controller, None, Ts), MPCValueError)
    wait = check_real("wait", wait)
    if not 0.0 < wait < 1.0:
        raise MPCValueError(f"wait must be a fraction of Ts in (0, 1), got {wait}")
    connect_timeout = check_real("connect_timeout", connect_timeout)
    if not 0.0 < connect_timeout <= CONNECT_TIMEOUT_MAX:
        raise MPCValueError(f"connect_timeout must be in (0, {CONNECT_TIMEOUT_MAX:g}] s, got {connect_timeout}")
    max_losses = check_positive_int("max_losses", max_losses)
    if max_losses > MAX_LOSSES_MAX:
        raise MPCValueError(f"max_losses must be an integer in [1, {MAX_LOSSES_MAX}], got {max_losses}")
    return controller, Ts, wait, check_real("u_safe", u_safe), max_losses, connect_timeout


def _check_key(key: Any, insecure: Any) -> bytes | None:
    """The key of an authenticated link, or None with an explicit ``insecure=True``."""
    if not isinstance(insecure, bool):
        raise MPCTypeError(f"insecure must be a bool, got {type(insecure).__name__}")
    if insecure and key is not None:
        raise MPCValueError("key and insecure=True contradict each other: pass one of them")
    if key is None and not insecure:
        raise MPCValueError("key is required (the bench's shared key: BenchServer.key, or its key file, "
                            "link.udp.key.read_key_file); insecure=True runs without authentication")
    if insecure:
        logger.warning("run_remote without authentication (insecure=True)")
    return key


def run_remote(
    controller: Any,
    address: tuple[str, int],
    reference: Any,
    duration: float | None = None,
    *,
    Ts: float | None = None,
    key: bytes | None = None,
    max_losses: int = 10,
    wait: float = 0.5,
    u_safe: float = 5.0,
    y_range: tuple[float, float] | None = None,
    preview: bool = False,
    connect_timeout: float = 2.0,
    label: str | None = None,
    insecure: bool = False,
    copies: int = DEFAULT_COPIES,
) -> RemoteTrajectory:
    """Run ``controller`` against the bench server at ``address`` (module docstring).

    Parameters
    ----------
    controller : Controller
        Any :class:`mpc.protocol.Controller` (every controller of the project: ``PD``, the DMC
        family, the NMPC from the measured position, the compiled controller, the friction
        wrappers); its ``set_applied(u)`` learns the command the bench really has. An
        object with ``step(y, w)`` alone still runs, with a ``DeprecationWarning``; a move
        it computes against a command the bench does not have is refused by the bench.
    address : tuple of (str, int)
        The server's (or fault proxy's) UDP address.
    reference : callable, float or array_like
        As for :func:`mpc.run_closed_loop`.
    duration : float, optional
        Length of the run (s); default ``reference.duration`` or the array's length.
    Ts : float or None, optional
        The loop's sampling period (s), in [1e-3, 1]: default None, the controller's ``Ts``
        (its one owner; a given value must equal it). The server's must be the same.
    key : bytes or None, optional
        Shared key of the authenticated link (required unless ``insecure``).
    max_losses : int, optional
        Consecutive bad samples before the safe stop, in [1, 100000]. Default 10.
    wait : float, optional
        How long past its expected arrival a sample is waited for, as a fraction of ``Ts``
        in (0, 1). Default 0.5.
    u_safe : float, optional
        Safe neutral command (V). Default 5.0.
    y_range : (float, float) or None, optional
        Plausible measurements (mm) for the guard; default only non-finite values are bad.
    preview : bool, optional
        Pass the future setpoints to a controller with a horizon ``p``
        (:func:`mpc.run_closed_loop`). Default False.
    connect_timeout : float, optional
        Seconds to wait for the first measurement, in (0, 600]. Default 2.
    label : str, optional
        Name for plots; default ``repr(controller)``.
    insecure : bool, optional
        Run without authentication (CRC32 only, against a bench served with
        ``insecure=True``); logs a warning. Default False: ``key`` is required.
    copies : int, optional
        Copies of every packet sent, in [1, 8] (redundant sending,
        :mod:`link.udp.protocol`). Default 2.

    Returns
    -------
    RemoteTrajectory
        Ends early (at the stop sample) after a safe stop.

    Raises
    ------
    LinkTimeoutError
        No measurement within ``connect_timeout``.
    """
    Ts = _check_args(controller, Ts, wait, u_safe, max_losses, connect_timeout)[1]
    key = _check_key(key, insecure)
    copies = check_copies(copies, MPCValueError)
    check_link_samples("duration / Ts", _resolve_duration(reference, duration, Ts), MPCValueError)   # before the socket
    link = UdpLink(address, key, Ts, copies)
    try:
        return run_link(controller, link, reference, duration, Ts=Ts, max_losses=max_losses, wait=wait,
                        u_safe=u_safe, y_range=y_range, preview=preview, connect_timeout=connect_timeout,
                        label=label)
    finally:
        link.close()


def run_link(
    controller: Any,
    link: Any,
    reference: Any,
    duration: float | None = None,
    *,
    Ts: float | None = None,
    max_losses: int = 10,
    wait: float = 0.5,
    u_safe: float = 5.0,
    y_range: tuple[float, float] | None = None,
    preview: bool = False,
    connect_timeout: float = 2.0,
    label: str | None = None,
) -> RemoteTrajectory:
    """:func:`run_remote`'s loop, guard, safe stop and statistics over any link.

    The link (the UDP one of :func:`run_remote`, or :class:`link.opcua.OpcUaLink`) is an
    object with ``connect(timeout)`` (pair, wait for the first finite measurement and buffer
    it as sample 0), ``wait_for(j, deadline_ns)`` and ``poll(until_ns)``, a ``buffer`` of
    :class:`link.udp.protocol.Packet` measurements keyed by trajectory sample, ``k0`` (the
    bench's sample number of trajectory sample 0), ``anchor`` and ``Ts_ns`` (the schedule),
    ``send(kind, index, value, basis, status) -> ns``, ``last_sequence`` (the number the
    bench will echo for the last command sent, or None if it cannot be known) and ``drops``
    (:class:`link.udp.protocol.DropCounters`). The caller opens and closes it.

    Parameters
    ----------
    controller : Controller
        As for :func:`run_remote`.
    link : object
        The link (above).
    reference, duration, Ts, max_losses, wait, u_safe, y_range, preview, connect_timeout, label
        As for :func:`run_remote`; ``Ts`` must be the link's period.

    Returns
    -------
    RemoteTrajectory
    """
    controller, Ts, wait, u_safe, max_losses, connect_timeout = _check_args(
        controller, Ts, wait, u_safe, max_losses, connect_timeout)
    if link.Ts_ns != int(round(Ts * 1e9)):
        raise MPCValueError(f"the controller's sampling period controller.Ts = {Ts:g} s differs from the link's, "
                            f"{link.Ts_ns / 1e9:g} s")
    n = check_link_samples("duration / Ts", _resolve_duration(reference, duration, Ts), MPCValueError)
    ref = _reference_sampler(reference, Ts)
    horizon = preview_horizon(controller) if preview else None
    guard = LinkGuard(controller, max_losses=max_losses, y_range=y_range)
    u_init = check_real("u_init", controller.u_prev)
    link.connect(connect_timeout)
    with frozen_heap():   # no full collection of the whole heap inside the loop (mpc.loop.heap)
        rec, stop = _loop(controller, link, guard, ref, n, horizon, u_init, u_safe, wait)
    for _ in range(3):                          # UDP: say it more than once
        link.send(Kind.BYE)
    m = len(rec["u"])
    report = LinkReport(drops=link.drops.as_dict(), bad_samples=dict(guard.counts),
                        substituted=guard.substituted, nonfinite_commands=rec["nonfinite"], skipped=rec["skipped"],
                        safe_stop=stop is not None, safe_stop_sample=stop, first_index=int(link.k0 or 0),
                        echo_corrections=rec["feedback"].corrections,
                        commands_not_applied=rec["feedback"].not_applied)
    return RemoteTrajectory(
        t=np.arange(m) * Ts, y=rec["y"], u=rec["u"], w=rec["w"], solve_time=rec["st"], Ts=Ts, u_init=u_init,
        label=repr(controller) if label is None else str(label), realtime=True, latency=rec["lat"],
        deadline_misses=rec["misses"], substituted=rec["sub"], skipped=rec["skip"], applied=rec["app"], basis=rec["basis"], link=report,
        **solver_counts(controller))


class _Feedback:
    """The command in force as the client knows it (the bench's echo, else the last command
    sent) and the feedback of the echo to the controller's ``set_applied`` hook."""

    def __init__(self, controller: Controller, u_init: float) -> None:
        self.controller = controller
        self.belief = u_init
        self.sent_seq: int | None = None          # the last command sent, until an echo answers it
        self.sent_ns: int | None = None           # when it was sent
        self.corrections = self.not_applied = 0

    def receive(self, pkt: Packet | None, expected_ns: int) -> float:
        """Take the echo of a measurement (None: none arrived) expected at ``expected_ns``;
        returns it, or NaN if none arrived or it predates the last command sent.

        A measurement expected before the last command was even sent was taken before that
        command could reach the bench (a client behind its samples): its echo says nothing
        about whether the command was applied, and is not fed back.
        """
        if pkt is None or not math.isfinite(pkt.aux):
            return math.nan
        if self.sent_ns is not None and self.sent_ns >= expected_ns:
            return math.nan
        if self.sent_seq is not None and pkt.ref != self.sent_seq:
            self.not_applied += 1
        self.sent_seq, self.belief = None, float(pkt.aux)
        if self.belief != self.basis():
            try:
                self.controller.set_applied(self.belief)
                self.corrections += 1
            except (MPCValueError, MPCTypeError) as exc:
                logger.warning("controller refused the echoed command %r: %s", self.belief, exc)
        return self.belief

    def basis(self) -> float:
        """The command in force the controller's next move departs from (its ``u_prev``)."""
        u = self.controller.u_prev
        if isinstance(u, (int, float, np.floating)) and not isinstance(u, bool) and math.isfinite(u):
            return float(u)
        return self.belief

    def sent(self, u: float, sequence: int, t_ns: int) -> None:
        """Record the command sent (``u``), its packet's sequence number and when."""
        self.belief, self.sent_seq, self.sent_ns = u, sequence, t_ns


def _loop(controller: Any, link: UdpLink, guard: LinkGuard, ref: Any, n: int, horizon: int | None,
          u_init: float, u_safe: float, wait: float) -> tuple[dict[str, Any], int | None]:
    """The sample loop of :func:`run_remote`; returns the records and the safe-stop sample."""
    rec: dict[str, Any] = {k: [] for k in ("y", "u", "w", "st", "lat", "sub", "skip", "app", "basis")}
    rec["nonfinite"] = rec["misses"] = rec["skipped"] = 0
    Ts_ns = link.Ts_ns
    fb = rec["feedback"] = _Feedback(controller, u_init)
    y_last = link.buffer[0].value                 # connect() left the first (finite) sample
    j = 0
    while j < n:
        j = _catch_up(link, rec, j, n, ref, y_last, fb.belief)
        if j >= n:
            break
        pkt = link.wait_for(j, link.anchor + j * Ts_ns + int(wait * Ts_ns))
        applied = fb.receive(pkt, link.anchor + j * Ts_ns)   # before the guard: its estimate uses the history
        y_raw = None if pkt is None else pkt.value
        y = guard.admit(y_raw)
        wk = ref(j)
        if guard.tripped:
            for _ in range(3):                      # UDP: say it more than once
                t_sent = link.send(Kind.COMMAND, link.k0 + j, u_safe, fb.basis(), Status.SAFE)
            _record(rec, y_last, u_safe, wk, 0.0, t_sent - link.anchor - j * Ts_ns, True, applied=applied,
                    basis=fb.basis())
            return rec, j
        st, basis = 0.0, fb.basis()
        u = basis
        if y is not None:
            w_arg: Any = wk if horizon is None else np.array([ref(j + i) for i in range(1, horizon + 1)])
            c0 = time.perf_counter()
            u = float(controller.step(y, w_arg))
            st = time.perf_counter() - c0
            if not math.isfinite(u):
                rec["nonfinite"] += 1
                u = basis
            y_last = y
        t_sent = link.send(Kind.COMMAND, link.k0 + j, u, basis)
        fb.sent(u, link.last_sequence, t_sent)
        late = t_sent - (link.anchor + (j + 1) * Ts_ns)
        rec["misses"] += int(late > 0)
        _record(rec, y_last, u, wk, st, t_sent - link.anchor - j * Ts_ns, not guard.is_valid(y_raw),
                applied=applied, basis=basis)
        j += 1
    return rec, None


def _catch_up(link: UdpLink, rec: dict[str, Any], j: int, n: int, ref: Any, y_last: float, u_prev: float) -> int:
    """Behind the bench (a newer sample already arrived): skip to the newest, holding the
    command over the skipped samples (recorded as substituted, counted as ``skipped``)."""
    link.poll(0)
    newest = max(link.buffer, default=-1)
    if newest <= j:
        return j
    now = time.monotonic_ns()
    for s in range(j, min(newest, n)):
        pkt = link.buffer.pop(s, None)
        y = y_last if pkt is None else pkt.value
        y_last = y if math.isfinite(y) else y_last
        rec["skipped"] += 1
        rec["misses"] += 1
        _record(rec, y_last, u_prev, ref(s), 0.0, now - link.anchor - s * link.Ts_ns, False, True,
                applied=math.nan if pkt is None else pkt.aux, basis=u_prev)
    return newest


def _record(rec: dict[str, Any], y: float, u: float, w: float, st: float, lat_ns: int, sub: bool,
            skip: bool = False, applied: float = math.nan, basis: float = math.nan) -> None:
    for key, v in (("y", y), ("u", u), ("w", w), ("st", st), ("lat", lat_ns / 1e9), ("sub", sub),
                   ("skip", skip), ("app", applied), ("basis", basis)):
        rec[key].append(v)
