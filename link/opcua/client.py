"""The controller's end of the OPC UA link: :class:`OpcUaLink`.

One asyncua :class:`~asyncua.Client` runs in a thread with its own event loop; the control
loop runs in the caller's thread and never waits on the event loop except for data:

* measurements: a data-change subscription on ``Sample`` with a publishing interval of 0
  (the server publishes each sample as soon as it is taken) into a
  :class:`link.opcua.samples.SampleBuffer` (packets keyed by sample, with their arrival
  times);
* commands: a write of ``Command`` handed to the event loop without waiting for the answer
  (the latency is the hand-off); a refused write is counted by its status code
  (``drops``), and the bench's echo in the next sample shows what the valve has;
* a connection lost (the link cut, the server restarted) is re-established by asyncua's
  ``auto_reconnect``; the buffer is emptied when the loss is seen and keeps only samples
  taken after the reconnection (:mod:`link.opcua.samples`): the loop resumes only on a
  fresh measurement.

:class:`OpcUaLink` has the link interface of :func:`mpc.loop.remote.run_link` (``connect``,
``wait_for``, ``poll``, ``send``, ...), so the UDP runner's loop, guard, safe stop and
statistics run over it, and the plant protocol (``step(u, Ts) -> mm``, ``measure()``,
``reset()``), so any code written for a plant runs against the served bench.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import logging
import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from asyncua import Client, ua
from asyncua.crypto import security_policies

from link.udp.protocol import DropCounters, Kind, Packet, Status

from .model import NAMESPACE_URI, node_id
from .pki import Pki
from .samples import SampleBuffer
from .threads import cancel_pending
from ..errors import CHECKS, LinkTimeoutError, LinkTypeError, LinkValueError

__all__ = ["ClientSettings", "OpcUaLink", "POLICIES"]

logger = logging.getLogger(__name__)

#: Security policies a client may ask for, by name; "None" only against an ``--insecure`` server.
POLICIES = {"Basic256Sha256": security_policies.SecurityPolicyBasic256Sha256,
            "Aes128Sha256RsaOaep": security_policies.SecurityPolicyAes128Sha256RsaOaep,
            "Aes256Sha256RsaPss": security_policies.SecurityPolicyAes256Sha256RsaPss,
            "None": None}

_SESSION_TIMEOUT_MS = 600_000   # asyncua's server maximum: asking for more only logs a warning
_KEEPALIVE = 5000               # what asyncua's server revises a keep-alive count of 0 to
_RECONNECT_DELAY_S = 1.0        # retry every second (asyncua's default backs off to 30 s)


@dataclass(frozen=True)
class ClientSettings:
    """How the controller connects.

    Parameters
    ----------
    endpoint : str
        ``opc.tcp://HOST:PORT/``.
    pki : str or pathlib.Path
        The client's PKI folder (``own/client_*`` generated at first use; ``trusted/`` holds
        the server certificates it accepts).
    user : str or None, optional
        User name (None: anonymous, read-only). Default None.
    password : str or None, optional
        Password of ``user`` (hidden from ``repr``). Default None.
    policy : str, optional
        A key of :data:`POLICIES`. Default ``"Basic256Sha256"`` (SignAndEncrypt).
    Ts : float, optional
        The server's sampling period (s). Default 0.01.
    request_timeout : float, optional
        Seconds an OPC UA request may take. Default 4.
    reconnect : bool, optional
        Re-establish a lost connection (asyncua ``auto_reconnect``). Default True.
    """

    endpoint: str
    pki: Path
    user: str | None = None
    password: str | None = field(default=None, repr=False)
    policy: str = "Basic256Sha256"
    Ts: float = 0.01
    request_timeout: float = 4.0
    reconnect: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.endpoint, str) or not self.endpoint.startswith("opc.tcp://"):
            raise LinkValueError(f"endpoint must be an opc.tcp:// URL, got {self.endpoint!r}")
        if not isinstance(self.pki, (str, Path)):
            raise LinkTypeError(f"pki must be a path, got {type(self.pki).__name__}")
        object.__setattr__(self, "pki", Path(self.pki))
        if self.policy not in POLICIES:
            raise LinkValueError(f"policy must be one of {', '.join(POLICIES)}, got {self.policy!r}")
        if (self.user is None) != (self.password is None):
            raise LinkValueError("user and password must be given together (or neither, for anonymous)")
        object.__setattr__(self, "Ts", CHECKS.positive("Ts", self.Ts, unit="s"))
        object.__setattr__(self, "request_timeout", CHECKS.positive("request_timeout", self.request_timeout,
                                                                      unit="s"))


class _Handler:
    """asyncua subscription handler: notifications into the link's buffer."""

    def __init__(self, link: "OpcUaLink") -> None:
        self.link = link

    def datachange_notification(self, node: Any, val: Any, data: Any) -> None:
        self.link.samples.receive(val, time.monotonic_ns())

    def status_change_notification(self, status: Any) -> None:
        logger.info("subscription status change: %s", status)


class OpcUaLink:
    """A served bench reached over OPC UA (module docstring).

    Parameters
    ----------
    settings : ClientSettings
        Endpoint, PKI folder, credentials, policy.
    """

    def __init__(self, settings: ClientSettings) -> None:
        if not isinstance(settings, ClientSettings):
            raise LinkTypeError(f"settings must be a ClientSettings, got {type(settings).__name__}")
        self.settings = settings
        self.pki = Pki(settings.pki, "client")
        self.Ts_ns = int(round(settings.Ts * 1e9))
        self.drops = DropCounters()
        self.samples = SampleBuffer(self.Ts_ns, self.drops)
        self.namespace_index = 0
        self.last_sequence = None   # writes carry no sequence: the bench numbers what it applies
        self._safe_sent = False
        self._client: Client | None = None
        self._nodes: dict[str, Any] = {}
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None

    @property
    def buffer(self) -> dict[int, Packet]:
        """Measurements received and not yet used, by trajectory sample."""
        return self.samples.buffer

    @property
    def k0(self) -> int | None:
        """Bench sample number of trajectory sample 0."""
        return self.samples.k0

    @property
    def anchor(self) -> int:
        """Expected arrival of trajectory sample 0 (monotonic ns)."""
        return self.samples.anchor

    @property
    def latest(self) -> Packet | None:
        """The last fresh measurement (None after a loss, until the next)."""
        return self.samples.latest

    @property
    def reconnections(self) -> int:
        """Connection losses seen (each followed by asyncua's reconnection)."""
        return self.samples.reconnections

    # ------------------------------------------------------------------ event loop
    def _run(self, coro: Any, timeout: float | None = None) -> Any:
        if self._loop is None:
            raise LinkValueError("the link is closed: call open() or connect() first")
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(timeout)

    def open(self) -> "OpcUaLink":
        """Start the event loop, connect securely and subscribe (blocking)."""
        if self._loop is not None:
            return self
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="opcua-link", daemon=True)
        self._thread.start()
        try:
            self._run(self._open(), timeout=self.settings.request_timeout * 4)
        except BaseException:
            self.close()
            raise
        return self

    async def _open(self) -> None:
        s = self.settings
        client = Client(s.endpoint, timeout=s.request_timeout, auto_reconnect=s.reconnect,
                        reconnect_max_delay=_RECONNECT_DELAY_S)
        client.application_uri = self.pki.application_uri
        client.name = client.description = "pneumatic-mpc controller"
        policy = POLICIES[s.policy]
        if policy is not None:
            cert, key = await self.pki.ensure_own()
            await client.set_security(policy, certificate=str(cert), private_key=str(key),
                                      mode=ua.MessageSecurityMode.SignAndEncrypt)
            client.certificate_validator = self.pki.validator("server")
        if s.user is not None:
            client.set_user(s.user)
            client.set_password(s.password)
        client.session_timeout = _SESSION_TIMEOUT_MS
        client.connection_lost_callback = self._lost
        await client.connect()
        self._client = client
        self.namespace_index = ns = await client.get_namespace_index(NAMESPACE_URI)
        for name in ("Sample", "Command", "Reset", "SafeStop", ""):
            self._nodes[name] = client.get_node(node_id(name, ns))
        params = ua.CreateSubscriptionParameters(RequestedPublishingInterval=0.0, RequestedLifetimeCount=10000,
                                                 RequestedMaxKeepAliveCount=_KEEPALIVE, MaxNotificationsPerPublish=100,
                                                 PublishingEnabled=True, Priority=0)
        sub = await client.create_subscription(params, _Handler(self))
        await sub.subscribe_data_change(self._nodes["Sample"], sampling_interval=0)

    async def _lost(self, exc: Exception) -> None:
        logger.warning("OPC UA link lost (%r); reconnecting", exc)
        self._safe_sent = False
        self.samples.lost()

    def close(self) -> None:
        """Disconnect and stop the event loop."""
        loop, self._loop = self._loop, None
        if loop is None:
            return
        client, self._client = self._client, None
        try:
            if client is not None:
                asyncio.run_coroutine_threadsafe(client.disconnect(), loop).result(self.settings.request_timeout * 2)
        except Exception as exc:  # noqa: BLE001 - closing: report, never raise
            logger.info("disconnect: %r", exc)
            # a disconnect cut short leaves the socket open (until garbage collection): close it
            loop.call_soon_threadsafe(client.disconnect_socket)
        finally:
            cancel_pending(loop)
            loop.call_soon_threadsafe(loop.stop)
            if self._thread is not None:
                self._thread.join(5.0)
            loop.close()

    def __enter__(self) -> "OpcUaLink":
        return self.open()

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # ------------------------------------------------------------------ the runner's link interface
    def connect(self, timeout: float) -> None:
        """Open the session if needed and wait for the first finite, fresh measurement
        (trajectory sample 0).

        Parameters
        ----------
        timeout : float
            Seconds, ``> 0``.

        Raises
        ------
        LinkTimeoutError
            No measurement within ``timeout``.
        """
        timeout = CHECKS.positive("timeout", timeout, unit="s")
        self.open()
        self.samples.restart()
        if not self.samples.wait(time.monotonic_ns() + int(timeout * 1e9), want=0):
            raise LinkTimeoutError(f"no measurement from {self.settings.endpoint} within {timeout} s")

    def poll(self, until_ns: int, want: int | None = None) -> None:
        """Wait until sample ``want`` is buffered or ``until_ns`` (monotonic ns).

        Parameters
        ----------
        until_ns : int
            Deadline.
        want : int or None, optional
            Trajectory sample waited for; None: just the deadline.
        """
        self.samples.wait(until_ns, want)

    def wait_for(self, j: int, deadline_ns: int) -> Packet | None:
        """The measurement of trajectory sample ``j`` if it arrives before ``deadline_ns``.

        Parameters
        ----------
        j : int
            Trajectory sample.
        deadline_ns : int
            Monotonic deadline (ns).
        """
        self.samples.current = j
        self.samples.wait(deadline_ns, want=j)
        return self.samples.pop(j)

    def send(self, kind: Kind, index: int = 0, value: float = 0.0, basis: float = 0.0, status: int = 0) -> int:
        """Hand a command to the event loop; return the monotonic time (ns) of the hand-off.

        A ``COMMAND`` writes ``Command``; one flagged ``SAFE`` calls ``SafeStop`` instead
        (once per connection); ``HELLO`` and ``BYE`` have no OPC UA counterpart (the session
        is the pairing; the bench's watchdog goes neutral when the commands stop).

        Parameters
        ----------
        kind : link.udp.protocol.Kind
            What to send.
        index : int, optional
            The measurement answered (informative).
        value : float, optional
            The command (V).
        basis : float, optional
            The command it departs from (informative: TCP loses nothing).
        status : int, optional
            ``Status.SAFE`` for the safe stop.
        """
        if kind is Kind.COMMAND and self._loop is not None and self._client is not None:
            if status & Status.SAFE:
                if not self._safe_sent:
                    self._safe_sent = True
                    self._submit(self._call("SafeStop"), "safe_stop")
            else:
                self._submit(self._write(float(value)), "command")
        return time.monotonic_ns()

    def _submit(self, coro: Any, what: str) -> None:
        fut = asyncio.run_coroutine_threadsafe(coro, self._loop)
        fut.add_done_callback(lambda f, what=what: self._done(f, what))

    def _done(self, fut: concurrent.futures.Future, what: str) -> None:
        if fut.cancelled():
            return
        exc = fut.exception()
        if exc is not None:
            reason = type(exc).__name__ if isinstance(exc, ua.UaStatusCodeError) else "send_error"
            self.drops.add(f"{what}_{reason}")
            logger.debug("%s failed: %r", what, exc)

    async def _write(self, u: float) -> None:
        await self._nodes["Command"].write_value(ua.DataValue(ua.Variant(u, ua.VariantType.Double)))

    async def _call(self, method: str) -> None:
        await self._nodes[""].call_method(self._nodes[method])

    # ------------------------------------------------------------------ direct use
    def write_command(self, u: float) -> None:
        """Write ``Command`` and wait for the answer.

        Parameters
        ----------
        u : float
            Command (V).

        Raises
        ------
        asyncua.ua.UaStatusCodeError
            The bench refused it (``BadOutOfRange``, ``BadUserAccessDenied``, ...).
        """
        self._run(self._write(float(u)), self.settings.request_timeout)

    def call(self, method: str) -> None:
        """Call ``Reset`` or ``SafeStop`` and wait for the answer.

        Parameters
        ----------
        method : {"Reset", "SafeStop"}
            Which.
        """
        if method not in ("Reset", "SafeStop"):
            raise LinkValueError(f"method must be Reset or SafeStop, got {method!r}")
        self._run(self._call(method), self.settings.request_timeout)

    def read(self, name: str) -> Any:
        """Read a variable of the axis (``"Position"``, ``"Status"``, ``"Faults.OutOfRange"`` ...).

        Parameters
        ----------
        name : str
            Its name under ``Bench/Axis1``.
        """
        node = self._client.get_node(node_id(name, self.namespace_index)) if self._client is not None else None
        if node is None:
            raise LinkValueError("the link is closed: call open() first")
        return self._run(node.read_value(), self.settings.request_timeout)

    # ------------------------------------------------------------------ plant protocol
    def measure(self) -> float:
        """The latest position received (mm; NaN before the first), waiting up to one
        request timeout for the first."""
        self.open()
        pkt = self.samples.newer_than(-1, time.monotonic_ns() + int(self.settings.request_timeout * 1e9))
        return math.nan if pkt is None else float(pkt.value)

    @property
    def Ts(self) -> float:
        """The bench's sampling period (s; :class:`plant.protocol.Plant`)."""
        return self.settings.Ts

    def step(self, u: float, Ts: float | None = None) -> float:
        """Plant protocol: command ``u`` now and return the position of the next sample
        the bench takes (mm; NaN if none arrives within ``2·Ts``).

        Parameters
        ----------
        u : float
            Command (V).
        Ts : float or None, optional
            None (default): the bench's own period, :attr:`Ts`; a given value must equal it
            (the bench sets the clock).
        """
        Ts = self.settings.Ts if Ts is None else CHECKS.positive("Ts", Ts, unit="s")
        if abs(Ts - self.settings.Ts) > 1e-9 * Ts:
            raise LinkValueError(f"Ts must be the bench's sampling period {self.settings.Ts:g} s, got {Ts:g}")
        self.open()
        last = self.samples.latest_index
        self.send(Kind.COMMAND, 0, u)
        pkt = self.samples.newer_than(last, time.monotonic_ns() + 2 * self.Ts_ns)
        return math.nan if pkt is None else float(pkt.value)

    def reset(self) -> None:
        """Plant protocol: call the bench's ``Reset`` (leave safe stop, neutral, initial state)."""
        self.open()
        self.call("Reset")
