"""The simulated bench as an OPC UA server (asyncua), signed and encrypted by default.

:class:`OpcUaBenchServer` serves a :class:`link.opcua.bench.Bench` at
``opc.tcp://HOST:PORT/`` with the information model of :mod:`link.opcua.model`:

* security: only ``SignAndEncrypt`` endpoints (Basic256Sha256, Aes128Sha256RsaOaep,
  Aes256Sha256RsaPss) unless :attr:`ServerSettings.insecure` adds the ``None`` endpoint
  (logged as a warning); the server's certificate and key come from ``PKI/own/`` (generated at
  first start), client certificates are checked against ``PKI/trusted/``
  (:mod:`link.opcua.pki`); users and roles as :mod:`link.opcua.access` says;
* the address space is :class:`link.opcua.nodes.AxisNodes`; a write of ``Command`` goes to :meth:`Bench.offer`; a refused one answers with a Bad
  status code (``BadOutOfRange`` for a non-finite or out-of-range value,
  ``BadTooManyOperations`` for a second command in one sample, ``BadInvalidState`` in safe
  stop) and changes nothing but its fault counter;
* the bench advances on a drift-free schedule (sample ``k`` due at ``start + k·Ts`` on the
  monotonic clock) in the server's event loop, and each sample updates the variables, so a
  data-change subscription with a publishing interval of 0 (as fast as possible) or ``Ts``
  gets one notification per sample; a late sample still yields to the event loop, so a
  schedule that cannot keep up still serves the sessions, a stop and a signal;
* stopping is bounded (:mod:`link.opcua.shutdown`); :meth:`OpcUaBenchServer.serve` ends on
  SIGINT or SIGTERM as at the end of its duration.

:meth:`OpcUaBenchServer.start` runs the server in a thread with its own event loop (tests,
experiments); :meth:`OpcUaBenchServer.serve` blocks (the CLI).
"""

from __future__ import annotations

import asyncio
import logging
import socket
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from asyncua import Server, ua

from .access import BenchPermissions, BenchUsers, Credentials
from .bench import Bench, BenchSettings, CommandRefused
from .model import FAULT_COUNTERS, NAMESPACE_URI, VARIABLES, node_id
from .nodes import AxisNodes
from .pki import Pki
from .shutdown import STOP_TIMEOUT_S, StopSignals, stop_server
from .threads import cancel_pending
from ..errors import CHECKS, LinkTypeError, LinkValueError

__all__ = ["ServerSettings", "OpcUaBenchServer", "ServerReport", "SECURE_POLICIES", "STOP_TIMEOUT_S"]

logger = logging.getLogger(__name__)

#: The endpoints offered by default (all SignAndEncrypt).
SECURE_POLICIES = (ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt,
                   ua.SecurityPolicyType.Aes128Sha256RsaOaep_SignAndEncrypt,
                   ua.SecurityPolicyType.Aes256Sha256RsaPss_SignAndEncrypt)

#: Seconds :meth:`OpcUaBenchServer.stop` waits beyond the stop's own bound.
_UNWIND_S = 5.0

_REFUSAL_STATUS = {"NonFinite": ua.uaerrors.BadOutOfRange, "OutOfRange": ua.uaerrors.BadOutOfRange,
                   "SecondInSample": ua.uaerrors.BadTooManyOperations,
                   "RefusedInSafeStop": ua.uaerrors.BadInvalidState}


@dataclass(frozen=True)
class ServerSettings:
    """Where and for whom the bench is served.

    Parameters
    ----------
    pki : str or pathlib.Path
        The PKI folder (``own/``, ``trusted/``; :mod:`link.opcua.pki`).
    credentials : Credentials
        The user allowed to write (and whether anonymous sessions may read).
    port : int, optional
        TCP port, 0-65535; 0 (default) takes a free one (see :attr:`OpcUaBenchServer.endpoint`).
    host : str, optional
        Address to bind and announce. Default ``"127.0.0.1"`` (loopback only).
    insecure : bool, optional
        Also offer the endpoint without security (``None``: plain text, password readable
        on the wire). Default False.
    """

    pki: Path
    credentials: Credentials = field(repr=False)
    port: int = 0
    host: str = "127.0.0.1"
    insecure: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.pki, (str, Path)):
            raise LinkTypeError(f"pki must be a path, got {type(self.pki).__name__}")
        object.__setattr__(self, "pki", Path(self.pki))
        if not isinstance(self.credentials, Credentials):
            raise LinkTypeError(f"credentials must be a Credentials, got {type(self.credentials).__name__}")
        port = CHECKS.nonneg_int("port", self.port)
        if port > 65535:
            raise LinkValueError(f"port must be an integer in [0, 65535], got {port}")
        object.__setattr__(self, "port", port)
        if not isinstance(self.host, str) or not self.host:
            raise LinkValueError(f"host must be a non-empty string, got {self.host!r}")


@dataclass(frozen=True)
class ServerReport:
    """What the served bench did.

    Attributes
    ----------
    samples : int
        Samples taken.
    applied : int
        Commands applied.
    faults : dict
        The fault counters (:data:`link.opcua.model.FAULT_COUNTERS`).
    refused_certificates : int
        Sessions refused for their client certificate.
    refused_users : int
        Session activations refused for their user name or password (or anonymous).
    clean_stop : bool
        False if stopping took longer than its bound and the connections were aborted
        (:meth:`OpcUaBenchServer.stop_async`). True while serving.
    signal : str or None
        The signal that ended :meth:`OpcUaBenchServer.serve` (``"SIGINT"``, ``"SIGTERM"``), or
        None.
    """

    samples: int
    applied: int
    faults: dict[str, int]
    refused_certificates: int
    refused_users: int
    clean_stop: bool = True
    signal: str | None = None


def _free_port(host: str) -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


class OpcUaBenchServer:
    """A plant served over OPC UA in real time (module docstring).

    Parameters
    ----------
    plant : object
        Anything with ``step(u, Ts) -> mm``, e.g. :class:`plant.PneumaticCylinder`.
    settings : ServerSettings
        PKI folder, credentials, address.
    bench : BenchSettings, optional
        Sampling period, watchdog, slew limit. Default ``BenchSettings()``.
    """

    def __init__(self, plant: Any, settings: ServerSettings, bench: BenchSettings | None = None) -> None:
        if not isinstance(settings, ServerSettings):
            raise LinkTypeError(f"settings must be a ServerSettings, got {type(settings).__name__}")
        self.bench = Bench(plant, bench)
        self.settings = settings
        self.pki = Pki(settings.pki, "server")
        self.port = settings.port or _free_port(settings.host)
        self.namespace_index = 0
        self._users = BenchUsers(settings.credentials)
        self._validator = self.pki.validator("client")
        self._server: Server | None = None
        self._axis: AxisNodes | None = None
        self._start_ns = 0
        self._task: asyncio.Task | None = None
        self._limit: int | None = None
        self._thread: threading.Thread | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._error: BaseException | None = None
        self._clean_stop = True
        self._signal: str | None = None

    # ------------------------------------------------------------------ facts
    @property
    def endpoint(self) -> str:
        """The endpoint URL, ``opc.tcp://HOST:PORT/``."""
        return f"opc.tcp://{self.settings.host}:{self.port}/"

    @property
    def security_policies(self) -> list[str]:
        """Names of the endpoints offered (``Basic256Sha256_SignAndEncrypt``, ...)."""
        return [p.name for p in self._policies()]

    def node_ids(self) -> dict[str, str]:
        """Node id strings of every node a client needs (``{"Position": "ns=2;s=..."}``)."""
        names = ["", *VARIABLES, "Status", "Sample", "Faults", *(f"Faults.{c}" for c in FAULT_COUNTERS),
                 "Reset", "SafeStop"]
        return {(n or "Axis1"): node_id(n, self.namespace_index) for n in names}

    def report(self) -> ServerReport:
        """The counters so far."""
        return ServerReport(samples=self.bench.k, applied=self.bench.applied_count, faults=dict(self.bench.faults),
                            refused_certificates=self._validator.refused, refused_users=self._users.refused,
                            clean_stop=self._clean_stop, signal=self._signal)

    def _policies(self) -> list[ua.SecurityPolicyType]:
        extra = [ua.SecurityPolicyType.NoSecurity] if self.settings.insecure else []
        return [*SECURE_POLICIES, *extra]

    # ------------------------------------------------------------------ building
    async def _build(self) -> None:
        cert, key = await self.pki.ensure_own()
        server = Server(user_manager=self._users)
        await server.init()
        server.set_endpoint(self.endpoint)
        server.set_server_name("pneumatic-mpc bench")
        await server.set_application_uri(self.pki.application_uri)
        await server.load_certificate(str(cert))
        await server.load_private_key(str(key))
        if self.settings.insecure:
            logger.warning("offering the endpoint without security (--insecure): anything on the wire is readable")
        server.set_security_policy(self._policies(), permission_ruleset=BenchPermissions(
            self.settings.credentials.allow_anonymous))
        tokens = [ua.UserNameIdentityToken]
        if self.settings.credentials.allow_anonymous:
            tokens.append(ua.AnonymousIdentityToken)
        server.set_identity_tokens(tokens)
        server.set_certificate_validator(self._validator)
        self.namespace_index = idx = await server.register_namespace(NAMESPACE_URI)
        self._axis = await AxisNodes.build(server, idx, self.bench.snapshot(), self._on_command,
                                           {"Reset": self._on_reset, "SafeStop": self._on_safe_stop})
        self._server = server

    # ------------------------------------------------------------------ callbacks (in the loop)
    def _now(self) -> float:
        return (time.monotonic_ns() - self._start_ns) / 1e9

    def _on_command(self, node_data: Any, attr: Any, value: ua.DataValue) -> None:
        """Value setter of ``Command``: the bench decides; a refusal is a Bad status."""
        v = None if value.Value is None else value.Value.Value
        try:
            self.bench.offer(v, self._now())
        except CommandRefused as exc:
            logger.info("command %r refused: %s", v, exc)
            raise _REFUSAL_STATUS[exc.counter]() from None
        node_data.attributes[attr].value = value

    async def _on_reset(self, parent: Any) -> None:
        logger.info("Reset called")
        self.bench.reset(self._now())
        await self._axis.publish_command_state(self.bench.snapshot())

    async def _on_safe_stop(self, parent: Any) -> None:
        logger.info("SafeStop called")
        self.bench.safe_stop(self._now())
        await self._axis.publish_command_state(self.bench.snapshot())

    async def _schedule(self) -> None:
        bench = self.bench
        Ts_ns = int(round(bench.settings.Ts * 1e9))
        bench.warm_up()
        self._start_ns = time.monotonic_ns()
        k = 0
        while self._limit is None or k < self._limit:
            deadline = self._start_ns + (k + 1) * Ts_ns
            delay = deadline - time.monotonic_ns()
            # a late sample still yields once to the event loop: sessions, a stop and a signal
            # are served between samples even when the schedule cannot keep up (a loaded host)
            await asyncio.sleep(max(delay, 0) / 1e9)
            if time.monotonic_ns() - deadline > Ts_ns // 2:
                bench.faults["LateWakeups"] += 1
            k += 1
            await self._axis.publish(bench.sample(), bench.faults)

    async def start_async(self, max_samples: int | None = None) -> None:
        """Build the address space, listen and start the schedule (in the running loop).

        Parameters
        ----------
        max_samples : int or None, optional
            Stop sampling after this many samples (the server keeps answering). Default None.
        """
        self._limit = max_samples
        await self._build()
        for attempt in range(5):
            try:
                await self._server.start()
                break
            except OSError:
                if self.settings.port or attempt == 4:
                    raise
                self.port = _free_port(self.settings.host)   # lost the race for the port
                self._server.set_endpoint(self.endpoint)
        self._task = asyncio.create_task(self._schedule())
        self._task.add_done_callback(self._task_done)
        logger.info("bench served at %s", self.endpoint)

    def _task_done(self, task: asyncio.Task) -> None:
        if not task.cancelled() and task.exception() is not None:
            self._error = task.exception()
            logger.error("bench schedule failed: %r", self._error)

    async def stop_async(self, timeout: float = STOP_TIMEOUT_S) -> bool:
        """Stop sampling and serving (in the running loop) within a bounded wait
        (:func:`link.opcua.shutdown.stop_server`: the client connections are closed, then
        aborted).

        Parameters
        ----------
        timeout : float, optional
            Seconds asyncua's ``Server.stop()`` may take. Default :data:`STOP_TIMEOUT_S`.

        Returns
        -------
        bool
            False if it took longer and the connections were aborted (also
            :attr:`ServerReport.clean_stop`).
        """
        timeout = CHECKS.positive("timeout", timeout, unit="s")
        if self._task is not None:
            self._task.cancel()
            try:
                await self._task
            except (asyncio.CancelledError, Exception):  # noqa: BLE001 - reported by _task_done
                pass
            self._task = None
        self._users.closing = True          # a reconnecting client waits for the next server
        if self._server is not None:
            server, self._server = self._server, None
            self._clean_stop = await stop_server(server, timeout) and self._clean_stop
        return self._clean_stop

    def start(self, max_samples: int | None = None, timeout: float = 30.0) -> "OpcUaBenchServer":
        """Serve in a daemon thread with its own event loop; return once listening.

        Parameters
        ----------
        max_samples : int or None, optional
            As for :meth:`start_async`.
        timeout : float, optional
            Seconds to wait for the server to listen. Default 30.
        """
        loop = asyncio.new_event_loop()
        self._loop = loop
        self._thread = threading.Thread(target=loop.run_forever, name="opcua-bench", daemon=True)
        self._thread.start()
        try:
            asyncio.run_coroutine_threadsafe(self.start_async(max_samples), loop).result(timeout)
        except BaseException:
            self.stop()
            raise
        return self

    def stop(self, timeout: float = STOP_TIMEOUT_S) -> ServerReport:
        """Stop a :meth:`start`-ed server, join its thread; return the report.

        Parameters
        ----------
        timeout : float, optional
            Seconds asyncua's ``Server.stop()`` may take (:meth:`stop_async`). Default
            :data:`STOP_TIMEOUT_S`.
        """
        loop, self._loop = self._loop, None
        if loop is not None:
            try:
                asyncio.run_coroutine_threadsafe(self.stop_async(timeout), loop).result(timeout + _UNWIND_S)
            finally:
                cancel_pending(loop)
                loop.call_soon_threadsafe(loop.stop)
                if self._thread is not None:
                    self._thread.join(timeout)
                loop.close()
        if self._error is not None:
            err, self._error = self._error, None
            raise err
        return self.report()

    def serve(self, duration: float | None = None, on_ready: Callable[["OpcUaBenchServer"], None] | None = None,
              stop_timeout: float = STOP_TIMEOUT_S) -> ServerReport:
        """Serve until ``duration`` (s), SIGINT (Ctrl-C) or SIGTERM (blocking); return the report.

        A signal sets an event the serving coroutine waits for (the loop's own signal handler,
        :class:`link.opcua.shutdown.StopSignals`), so the server stops as it does at the end of
        ``duration``: sampling ends, the sessions are closed and the server stops within
        ``stop_timeout`` (:meth:`stop_async`). ``report().signal`` names the signal,
        ``report().clean_stop`` says whether the stop kept its bound.

        Parameters
        ----------
        duration : float or None, optional
            Seconds to serve; None: until a signal.
        on_ready : callable, optional
            Called with the server once it listens (to print the endpoint and node ids).
        stop_timeout : float, optional
            Seconds asyncua's ``Server.stop()`` may take. Default :data:`STOP_TIMEOUT_S`.
        """
        if duration is not None:
            duration = CHECKS.positive("duration", duration, unit="s")
        stop_timeout = CHECKS.positive("stop_timeout", stop_timeout, unit="s")

        async def main() -> None:
            with StopSignals() as signals:
                try:
                    await self.start_async()
                    if on_ready is not None and not signals.event.is_set():
                        on_ready(self)
                    await signals.wait(duration)
                    if self._error is not None:
                        raise self._error
                finally:
                    await self.stop_async(stop_timeout)
                    self._signal = signals.received

        try:
            asyncio.run(main())
        except KeyboardInterrupt:     # Ctrl-C where the loop has no handler of its own (not the main thread)
            logger.info("interrupted")
        return self.report()

    def __enter__(self) -> "OpcUaBenchServer":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop()

