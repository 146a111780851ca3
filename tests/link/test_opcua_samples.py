"""The client's buffer: only fresh samples count, and a reconnection rebases the schedule."""

from __future__ import annotations

import math

from link.opcua.samples import SampleBuffer
from link.udp.protocol import DropCounters

TS = 10_000_000   # 10 ms in ns


def _sample(index, y=100.0, u=5.0, number=0):
    return [float(index), y, u, float(number), 1.0]


def test_the_first_notification_of_a_monitored_item_is_not_a_sample():
    buf = SampleBuffer(TS, DropCounters())
    buf.receive(_sample(7), now=0)            # the value the item had when it was created
    assert buf.latest is None and not buf.buffer
    buf.receive(_sample(8), now=TS)
    assert buf.k0 == 8 and buf.buffer[0].index == 8 and buf.latest.index == 8


def test_a_non_finite_first_sample_does_not_start_the_run():
    buf = SampleBuffer(TS, DropCounters())
    buf.receive(_sample(0), now=0)
    buf.receive(_sample(1, y=math.nan), now=TS)
    assert buf.k0 is None and not buf.buffer
    buf.receive(_sample(2), now=2 * TS)
    assert buf.k0 == 2


def test_after_a_loss_only_samples_taken_after_the_reconnection_are_used():
    drops = DropCounters()
    buf = SampleBuffer(TS, drops)
    for k in range(5):
        buf.receive(_sample(10 + k), now=k * TS)
    buf.current = 4
    buf.lost()
    assert not buf.buffer and buf.latest is None and drops["link_lost"] == 1
    buf.receive(_sample(14), now=100 * TS)     # the current value reported on re-subscription
    assert buf.latest is None and not buf.buffer
    buf.receive(_sample(1), now=101 * TS)      # a restarted bench counts from 1 again
    assert buf.buffer[4].index == 1 and buf.k0 == -3
    assert buf.anchor == 101 * TS - 4 * TS


def test_a_sample_older_than_the_one_awaited_is_dropped_as_late():
    drops = DropCounters()
    buf = SampleBuffer(TS, drops)
    buf.receive(_sample(0), now=0)             # skipped: the item's initial value
    buf.receive(_sample(1), now=TS)            # trajectory sample 0
    buf.current = 3
    buf.receive(_sample(2), now=2 * TS)        # trajectory sample 1, after the loop moved on
    assert drops["late"] == 1 and 1 not in buf.buffer and buf.buffer[0].index == 1
