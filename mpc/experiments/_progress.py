"""Progress reporting of the long experiment runners (one callback convention for all).

A runner given ``progress`` calls ``progress(done, total)`` once with ``done = 0`` before
its first closed loop and then after each one, ``total`` being the number of closed loops
it will run. The library never draws a bar itself; the CLI turns the calls into a tqdm bar.
"""

from __future__ import annotations

from typing import Callable, Optional

from ..errors import MPCTypeError

__all__ = ["ProgressCallback", "progress_counter"]

#: ``progress(done, total)``: ``done`` of ``total`` closed-loop runs finished.
ProgressCallback = Callable[[int, int], None]


def progress_counter(progress: Optional[ProgressCallback], total: int) -> Callable[[], None]:
    """Report ``(0, total)`` now and return a ``tick()`` that reports one more run done.

    Parameters
    ----------
    progress : callable or None
        ``progress(done, total)``; None: no reporting (``tick`` does nothing).
    total : int
        Number of runs the caller will tick.

    Raises
    ------
    MPCTypeError
        ``progress`` neither callable nor None.
    """
    if progress is None:
        return lambda: None
    if not callable(progress):
        raise MPCTypeError(f"progress must be a callable progress(done, total) or None, "
                           f"got {type(progress).__name__}")
    state = {"done": 0}
    progress(0, total)

    def tick() -> None:
        state["done"] += 1
        progress(state["done"], total)

    return tick
