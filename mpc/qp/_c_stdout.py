"""Silence compiled libraries that print to the standard output whatever their own settings
say: HiGHS' constructor banner (ERGO-Code/HiGHS#1932, C-level ``stdout``) and OSQP's polish
message "Polishing not needed" (osqp/osqp#785; osqp's Python extension prints through
Python's ``sys.stdout``). Library code prints nothing, so such a call runs with file
descriptor 1 sent to ``os.devnull`` and ``sys.stdout`` replaced by a sink.

The C runtime's buffered ``stdout`` is flushed before file descriptor 1 is put back, so a
message written during the call cannot reach the real output later. Output that another
thread writes to standard output during those microseconds is lost too; the lock keeps
two such calls from interleaving their redirections.
"""

from __future__ import annotations

import ctypes
import io
import os
import sys
import threading
from contextlib import contextmanager
from typing import Iterator

__all__ = ["c_stdout_silenced"]

_LOCK = threading.RLock()
_LIBC = ctypes.CDLL(None)
_DEVNULL = os.open(os.devnull, os.O_WRONLY)


@contextmanager
def c_stdout_silenced() -> Iterator[None]:
    """Run the body with file descriptor 1 on ``os.devnull`` and ``sys.stdout`` on a sink
    (module docstring)."""
    with _LOCK:
        sys.stdout.flush()
        _LIBC.fflush(None)
        saved, saved_py = os.dup(1), sys.stdout
        try:
            os.dup2(_DEVNULL, 1)
            sys.stdout = _SINK
            yield
        finally:
            sys.stdout = saved_py
            _LIBC.fflush(None)
            os.dup2(saved, 1)
            os.close(saved)


class _Sink(io.TextIOBase):
    """A text stream that keeps nothing."""

    def write(self, s: str) -> int:
        return len(s)


_SINK = _Sink()
