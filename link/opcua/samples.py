"""The client's buffer of measurements: notifications in (event-loop thread), samples out
(control thread), and what a *fresh* sample is.

Each ``Sample`` notification (:data:`link.opcua.model.SAMPLE_FIELDS`) becomes a
:class:`link.udp.protocol.Packet` (``value``: position, ``aux``: command in force, ``ref``:
its number, ``NEUTRAL`` when the bench's own neutral is in force) stored under its trajectory
sample ``j = index − k0``, where ``k0`` is the bench's sample number of trajectory sample 0.
As :mod:`mpc.loop.remote`'s UDP link does, the schedule's ``anchor`` is the earliest arrival seen,
``arrival − j·Ts``, and a sample older than the one awaited is dropped as ``late``.

Freshness: the first notification of a (re)created monitored item is the value the item had,
not a sample taken since; it is discarded. :meth:`SampleBuffer.lost` (the connection dropped)
empties the buffer and arms a *rebase*: the first fresh sample after the reconnection is mapped
to the trajectory sample being awaited (a restarted bench numbers its samples from 1 again).
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any

from link.udp.protocol import DropCounters, Kind, Packet, Status

__all__ = ["SampleBuffer"]


class SampleBuffer:
    """Thread-safe buffer of the measurements received (module docstring).

    Parameters
    ----------
    Ts_ns : int
        The bench's sampling period (ns).
    drops : link.udp.protocol.DropCounters
        Where ``late``, ``length`` and ``link_lost`` are counted.

    Attributes
    ----------
    buffer : dict
        Trajectory sample -> :class:`link.udp.protocol.Packet`.
    k0 : int or None
        Bench sample number of trajectory sample 0 (None before the first finite sample).
    anchor : int
        Expected arrival of trajectory sample 0 (monotonic ns).
    current : int
        The trajectory sample awaited.
    latest : Packet or None
        The last fresh sample received (None after a loss, until the next).
    reconnections : int
        Connection losses seen.
    """

    def __init__(self, Ts_ns: int, drops: DropCounters) -> None:
        self.Ts_ns, self.drops = int(Ts_ns), drops
        self.buffer: dict[int, Packet] = {}
        self.k0: int | None = None
        self.anchor = 0
        self.current = 0
        self.latest: Packet | None = None
        self.reconnections = 0
        self._cond = threading.Condition()
        self._skip_next = True
        self._rebase = False
        self._seq = 0

    # ------------------------------------------------------------------ event-loop side
    def receive(self, val: Any, now: int) -> None:
        """Take one ``Sample`` notification that arrived at ``now`` (monotonic ns).

        Parameters
        ----------
        val : sequence of float
            The notification's value (:data:`link.opcua.model.SAMPLE_FIELDS`).
        now : int
            Arrival time (monotonic ns).
        """
        try:
            index, y, u_force, number, _ = (float(v) for v in val)
        except (TypeError, ValueError):
            self.drops.add("length")
            return
        with self._cond:
            if self._skip_next:            # the value a new monitored item reports: not a fresh sample
                self._skip_next = False
                return
            self._seq += 1
            pkt = Packet(kind=Kind.MEASUREMENT, sequence=self._seq, timestamp_ns=now, index=int(index), value=y,
                         authenticated=True, aux=u_force, ref=int(number),
                         status=Status.NEUTRAL if number == 0 else Status.NONE)
            self.latest = pkt
            self._store(pkt, now)
            self._cond.notify_all()

    def _store(self, pkt: Packet, now: int) -> None:
        if self.k0 is None:
            if not math.isfinite(pkt.value):
                return
            self.k0, self.anchor = pkt.index, now
        elif self._rebase:                 # first sample after a reconnection: the one awaited
            self._rebase = False
            self.k0 = pkt.index - self.current
            self.anchor = now - self.current * self.Ts_ns
        j = pkt.index - self.k0
        if j < self.current:
            self.drops.add("late")
            return
        self.anchor = min(self.anchor, now - j * self.Ts_ns)
        self.buffer[j] = pkt

    def lost(self) -> None:
        """The connection dropped: forget what was received; the next fresh sample rebases."""
        with self._cond:
            self.buffer.clear()
            self.latest = None
            self._skip_next = True
            self._rebase = self.k0 is not None
            self.drops.add("link_lost")
            self.reconnections += 1

    # ------------------------------------------------------------------ control side
    def restart(self) -> None:
        """Start a run: the next finite sample is trajectory sample 0."""
        with self._cond:
            self.buffer.clear()
            self.k0, self.current, self._rebase = None, 0, False

    def wait(self, until_ns: int, want: int | None = None) -> bool:
        """Wait until sample ``want`` is buffered or ``until_ns``; whether it is.

        Parameters
        ----------
        until_ns : int
            Deadline (monotonic ns).
        want : int or None, optional
            Trajectory sample; None: just the deadline.
        """
        with self._cond:
            while want is None or want not in self.buffer:
                remaining = until_ns - time.monotonic_ns()
                if remaining <= 0:
                    return False
                self._cond.wait(remaining / 1e9)
            return True

    def pop(self, j: int) -> Packet | None:
        """Remove and return sample ``j`` (None if absent).

        Parameters
        ----------
        j : int
            Trajectory sample.
        """
        with self._cond:
            return self.buffer.pop(j, None)

    def newer_than(self, index: int, until_ns: int) -> Packet | None:
        """The first fresh sample with a bench index above ``index``, waiting until ``until_ns``.

        Parameters
        ----------
        index : int
            Bench sample number (-1: any).
        until_ns : int
            Deadline (monotonic ns).
        """
        with self._cond:
            while self.latest is None or self.latest.index <= index:
                remaining = until_ns - time.monotonic_ns()
                if remaining <= 0:
                    return None
                self._cond.wait(remaining / 1e9)
            return self.latest

    @property
    def latest_index(self) -> int:
        """Bench index of the latest fresh sample (-1: none)."""
        with self._cond:
            return -1 if self.latest is None else self.latest.index
