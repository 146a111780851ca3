"""The OPC UA bench's command rule, sample by sample (no server, no clock)."""

from __future__ import annotations

import math

import pytest

from link import LinkTypeError, LinkValueError
from link.opcua import Bench, BenchSettings, BenchStatus, CommandRefused


class _Integrator:
    """A plant that integrates the command around 5 V (mm)."""

    def __init__(self) -> None:
        self.y, self.inputs = 100.0, []

    def step(self, u: float, Ts: float) -> float:
        self.inputs.append((u, Ts))
        self.y += (u - 5.0) * Ts * 10.0
        return self.y


def _bench(**kw: object) -> Bench:
    b = Bench(_Integrator(), BenchSettings(**kw))
    b.warm_up()
    return b


@pytest.mark.parametrize("value, counter", [(10.5, "OutOfRange"), (-0.1, "OutOfRange"), (math.nan, "NonFinite"),
                                            (math.inf, "NonFinite"), (None, "NonFinite"), (True, "NonFinite")])
def test_an_out_of_range_or_non_finite_command_is_refused_counted_and_never_applied(value, counter):
    b = _bench()
    b.offer(6.0, 0.0)
    b.sample()
    with pytest.raises(CommandRefused) as info:
        b.offer(value, 0.012)
    assert info.value.counter == counter and b.faults[counter] == 1
    assert b.u == 6.0 and b.sample().command_in_force == 6.0
    assert all(u == 5.0 or u == 6.0 for u, _ in b.plant.inputs)


def test_a_second_command_in_one_sample_is_refused():
    b = _bench()
    b.offer(6.0, 0.001)
    with pytest.raises(CommandRefused):
        b.offer(7.0, 0.002)
    assert b.faults["SecondInSample"] == 1 and b.sample().command_in_force == 6.0


def test_the_watchdog_goes_neutral_after_n_samples_without_a_command():
    b = _bench(watchdog=3)
    b.offer(7.0, 0.0)
    statuses = [b.sample().status for _ in range(3)]
    assert statuses == [BenchStatus.RUNNING, BenchStatus.RUNNING, BenchStatus.HOLDING]
    assert b.u == 5.0 and b.faults["WatchdogTrips"] == 1 and b.snapshot().command_number == 0


def test_the_slew_limit_clips_against_the_previous_sample_and_counts():
    b = _bench(du_max=0.5)
    assert b.offer(9.0, 0.0) == 5.5
    assert b.faults["SlewLimited"] == 1


def test_safe_stop_refuses_every_write_until_reset():
    b = _bench()
    b.offer(8.0, 0.0)
    b.sample()
    b.safe_stop(0.011)
    assert b.u == 5.0 and b.status is BenchStatus.SAFE_STOP
    with pytest.raises(CommandRefused):
        b.offer(6.0, 0.012)
    assert b.faults["RefusedInSafeStop"] == 1
    b.reset(0.013)
    b.sample()
    assert b.status is BenchStatus.HOLDING and b.offer(6.0, 0.021) == 6.0


def test_a_command_takes_effect_when_it_arrives_within_the_sample():
    b = _bench()
    b.sample()                      # k = 1 at t = 0.01
    b.offer(6.0, 0.014)
    b.sample()                      # the plant held 5 V for 4 ms, then 6 V for 6 ms
    assert [u for u, _ in b.plant.inputs[-2:]] == [5.0, 6.0]
    assert [round(Ts, 6) for _, Ts in b.plant.inputs[-2:]] == [0.004, 0.006]


def test_settings_are_checked_naming_the_argument():
    with pytest.raises(LinkValueError, match="u_neutral"):
        BenchSettings(u_neutral=11.0)
    with pytest.raises(LinkValueError, match="watchdog"):
        BenchSettings(watchdog=0)
    with pytest.raises(LinkValueError, match="Ts"):
        BenchSettings(Ts=0.0)
    with pytest.raises(LinkTypeError, match="plant"):
        Bench(object())
