"""Garbage-collector hygiene for control loops: the objects alive when a loop starts (models,
solvers, CasADi functions, numba dispatchers: tens of thousands) are frozen out of the
collector for the loop's duration (:func:`gc.freeze`), so that a full collection triggered
inside the loop scans only what the loop itself allocates. Without it one sample in a few
hundred pays a full collection of the whole heap, a tail latency the solver benchmark's loops
show (``docs/solver-benchmark.md``)."""

from __future__ import annotations

import gc
from contextlib import contextmanager
from typing import Iterator

__all__ = ["frozen_heap"]


@contextmanager
def frozen_heap() -> Iterator[None]:
    """Freeze the current heap out of the garbage collector for the ``with`` block.

    Nothing is collected on entry (that would cost a full collection per loop in a sweep of
    thousands); on exit :func:`gc.unfreeze` hands the frozen objects back to the oldest
    generation, so garbage that was alive-looking at entry is collected later as usual.
    """
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()
