"""An asyncio event loop in a thread: what the server and the client share to end it cleanly."""

from __future__ import annotations

import asyncio
import logging

__all__ = ["cancel_pending"]

logger = logging.getLogger(__name__)


async def _cancel_others() -> None:
    tasks = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
    for t in tasks:
        t.cancel()
    await asyncio.gather(*tasks, return_exceptions=True)


def cancel_pending(loop: asyncio.AbstractEventLoop, timeout: float = 2.0) -> None:
    """Cancel and await every task still pending in ``loop`` (running in another thread),
    so that closing it destroys none (asyncua leaves session timers behind).

    Parameters
    ----------
    loop : asyncio.AbstractEventLoop
        A loop running ``run_forever`` in another thread.
    timeout : float, optional
        Seconds to wait. Default 2.
    """
    try:
        asyncio.run_coroutine_threadsafe(_cancel_others(), loop).result(timeout)
    except Exception as exc:  # noqa: BLE001 - closing: report, never raise
        logger.debug("cancelling pending tasks: %r", exc)
