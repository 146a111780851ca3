"""Ending a served bench promptly: asyncua's ``Server.stop()`` within a bounded wait, and the
signals (SIGINT, SIGTERM) that ask a blocking serve to end.

asyncua's ``Server.stop()`` closes the client transports and then waits for every connection
to end (``asyncio.Server.wait_closed``). A closed transport ends only once its unsent data is
written, so a peer that stops reading, or a client that reconnects at once, could hold it
forever: :func:`stop_server` closes the connections, aborts (drops the unsent data of) those
still open while the stop runs, and gives up after a bound, aborting whatever is left.
"""

from __future__ import annotations

import asyncio
import logging
import signal
from typing import Any

from asyncua import Server

__all__ = ["STOP_TIMEOUT_S", "stop_server", "StopSignals"]

logger = logging.getLogger(__name__)

#: Seconds asyncua's ``Server.stop()`` may take before the remaining connections are aborted.
STOP_TIMEOUT_S = 10.0
#: Seconds the cancelled ``Server.stop()`` is then given to unwind.
_ABORT_WAIT_S = 1.0
#: Period of the loop that aborts connections still open while the server stops (s).
_ABORT_PERIOD_S = 0.05


def _abort_connections(server: Server) -> None:
    for transport in list(server.iserver.asyncio_transports):
        transport.abort()


async def _end_connections(server: Server, stopped: asyncio.Event) -> None:
    """Until ``stopped``: close the client connections once, then abort those still open."""
    for transport in list(server.iserver.asyncio_transports):
        transport.close()
    while not stopped.is_set():
        try:
            await asyncio.wait_for(stopped.wait(), _ABORT_PERIOD_S)
        except asyncio.TimeoutError:
            _abort_connections(server)


async def stop_server(server: Server, timeout: float = STOP_TIMEOUT_S) -> bool:
    """Run ``server.stop()`` while ending its client connections; bounded by ``timeout``.

    Parameters
    ----------
    server : asyncua.Server
        A started server.
    timeout : float, optional
        Seconds ``server.stop()`` may take; then it is cancelled and every connection left is
        aborted. Default :data:`STOP_TIMEOUT_S`.

    Returns
    -------
    bool
        True if ``server.stop()`` returned within ``timeout``.

    Raises
    ------
    Exception
        What ``server.stop()`` raised, if it ended within ``timeout``.
    """
    stopped = asyncio.Event()
    ender = asyncio.create_task(_end_connections(server, stopped))
    stopping = asyncio.create_task(server.stop())
    try:
        done, _ = await asyncio.wait({stopping}, timeout=timeout)
    finally:
        stopped.set()
        await ender
    if done:
        stopping.result()
        return True
    logger.warning("the OPC UA server did not stop within %g s: its connections are aborted", timeout)
    stopping.cancel()
    _abort_connections(server)
    await asyncio.wait({stopping}, timeout=_ABORT_WAIT_S)
    return False


class StopSignals:
    """SIGINT and SIGTERM as an :class:`asyncio.Event` of the running loop, for as long as the
    ``with`` block lasts (in the main thread; elsewhere, or where the loop cannot handle
    signals, nothing is installed and Ctrl-C stays a ``KeyboardInterrupt``).

    Both are handled also where the process inherited them as ignored (``SIG_IGN``: a
    non-interactive shell starts its background jobs with SIGINT ignored), so that SIGINT
    always ends a served bench, however it was started.

    Attributes
    ----------
    event : asyncio.Event
        Set by the first signal.
    received : str or None
        Name of that signal (``"SIGINT"``, ``"SIGTERM"``), or None.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.event = asyncio.Event()
        self.received: str | None = None
        self._installed: list[signal.Signals] = []
        self._loop: asyncio.AbstractEventLoop | None = None

    def _on_signal(self, sig: signal.Signals) -> None:
        if self.received is None:
            self.received = sig.name
            logger.info("%s: stopping", sig.name)
        self.event.set()

    def __enter__(self) -> "StopSignals":
        self._loop = loop = asyncio.get_running_loop()
        for sig in self.SIGNALS:
            try:
                loop.add_signal_handler(sig, self._on_signal, sig)
            except (NotImplementedError, RuntimeError, ValueError):   # not the main thread, Windows
                continue
            self._installed.append(sig)
        return self

    def __exit__(self, *exc: Any) -> None:
        for sig in self._installed:
            self._loop.remove_signal_handler(sig)
        self._installed.clear()

    async def wait(self, duration: float | None) -> None:
        """Until a signal or ``duration`` seconds (None: until a signal).

        Parameters
        ----------
        duration : float or None
            Seconds.
        """
        try:
            await asyncio.wait_for(self.event.wait(), duration)
        except asyncio.TimeoutError:
            pass
