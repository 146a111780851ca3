"""The bench's actuation offset (:mod:`link.udp.session`): a command answering measurement
``k`` acts at exactly ``k·Ts + D`` when it arrives by then, else at its arrival (late,
counted), decided on a :class:`~link.udp.session.BenchSession` driven one call at a time
with a plant that records every interval it is advanced by."""

from __future__ import annotations

import pytest

from link.errors import LinkValueError
from link.udp.protocol import Kind, PacketCodec, Status
from link.udp.server import BenchServer
from link.udp.session import BenchSession
from link.udp.valve import CommandRule

TS, D = 0.01, 0.004
PEER = ("client", 1)


class Recorder:
    """A plant that records ``(u, dt)`` of every step."""

    def __init__(self):
        self.calls = []

    def step(self, u, Ts):
        self.calls.append((u, Ts))
        return 100.0


def _session(offset=D):
    plant = Recorder()
    s = BenchSession(plant, TS, None, CommandRule(5.0, None, (0.0, 10.0)), None, peer=PEER, offset=offset)
    s.sample(1)
    plant.calls.clear()
    return s, plant, PacketCodec(None)


def _command(codec, index, value, basis=5.0, status=0):
    return codec.encode(Kind.COMMAND, index=index, value=value, aux=basis, status=status)


def test_a_command_on_time_acts_at_exactly_the_offset_and_the_sample_holds_it_for_the_rest():
    s, plant, codec = _session()
    s.handle(_command(codec, 1, 6.0), PEER, 1, now=TS + 0.0013)        # arrived 1.3 ms into sample 1
    s.sample(2)
    assert plant.calls == [(5.0, D), (6.0, TS - D)]
    assert s.late_actuations == 0


def test_a_command_after_the_offset_is_late_counted_and_acts_at_its_arrival():
    s, plant, codec = _session()
    s.handle(_command(codec, 1, 6.0), PEER, 1, now=TS + 0.007)
    s.sample(2)
    assert [u for u, _ in plant.calls] == [5.0, 6.0]
    assert plant.calls[0][1] == pytest.approx(0.007) and plant.calls[1][1] == pytest.approx(0.003)
    assert s.late_actuations == 1


def test_a_command_answering_an_older_measurement_is_late_and_a_safe_stop_is_never_counted():
    s, plant, codec = _session()
    s.sample(2)
    plant.calls.clear()
    s.handle(_command(codec, 1, 6.0), PEER, 2, now=2 * TS + 0.001)     # answers sample 1, arrives in 2
    assert s.late_actuations == 1 and plant.calls[0][1] == pytest.approx(0.001)
    s.sample(3)
    s.handle(_command(codec, 3, 0.0, basis=6.0, status=Status.SAFE), PEER, 3, now=3 * TS + 0.002)
    assert s.late_actuations == 1 and s.rule.value == 5.0


def test_without_an_offset_a_command_acts_at_its_arrival_and_nothing_is_late():
    s, plant, codec = _session(offset=0.0)
    s.handle(_command(codec, 1, 6.0), PEER, 1, now=TS + 0.0013)
    s.sample(2)
    assert plant.calls[0] == (5.0, pytest.approx(0.0013)) and s.late_actuations == 0
    assert s.report("stop").actuation_offset == 0.0


@pytest.mark.parametrize("bad", [-1e-3, 0.0100, 0.00001, float("inf"), None])
def test_the_server_refuses_a_bad_actuation_offset_by_name(bad):
    with pytest.raises(LinkValueError, match="actuation_offset"):
        BenchServer(Recorder(), TS, insecure=True, actuation_offset=bad)


def _ramp(missing="continue", du_max=None, first=6.0):
    """Sample 1's command (``first``, from 5 V) on time, then sample 2 without one."""
    plant = Recorder()
    s = BenchSession(plant, TS, None, CommandRule(5.0, du_max, (0.0, 10.0), missing), None, peer=PEER, offset=D)
    codec = PacketCodec(None)
    s.sample(1)
    s.handle(_command(codec, 1, first), PEER, 1, now=TS + 0.001)
    s.sample(2)
    plant.calls.clear()
    return s, plant, codec


def test_a_sample_without_a_command_continues_the_last_move_once_at_the_offset():
    s, plant, codec = _ramp()
    echo = s.sample(3)                                        # no command for sample 2
    assert plant.calls == [(6.0, D), (7.0, TS - D)]           # 6 V + the last move (+1 V) from k·Ts + D
    assert codec.decode(echo).aux == 7.0 and s.rule.continued == 1
    plant.calls.clear()
    s.sample(4)                                               # a second sample without one: held
    assert plant.calls == [(7.0, TS)] and s.rule.continued == 1


def test_holding_is_the_other_rule_and_no_offset_means_no_instant_to_decide_at():
    s, plant, _ = _ramp(missing="hold")
    s.sample(3)
    assert plant.calls == [(6.0, TS)] and s.rule.continued == 0
    plant = Recorder()
    s = BenchSession(plant, TS, None, CommandRule(5.0, None, (0.0, 10.0), "continue"), None, peer=PEER, offset=0.0)
    codec = PacketCodec(None)
    s.sample(1)
    s.handle(_command(codec, 1, 6.0), PEER, 1, now=TS + 0.001)
    s.sample(2)
    s.sample(3)
    assert s.rule.continued == 0 and s.rule.value == 6.0


def test_a_late_command_from_the_value_before_the_continuation_replaces_it_at_its_arrival():
    s, plant, codec = _ramp()
    s.handle(_command(codec, 2, 6.4, basis=6.0), PEER, 2, now=2 * TS + 0.007)
    echo = s.sample(3)
    assert [u for u, _ in plant.calls] == [6.0, 7.0, 6.4]
    assert [dt for _, dt in plant.calls] == pytest.approx([D, 0.007 - D, TS - 0.007])
    assert codec.decode(echo).aux == 6.4 and s.late_actuations == 1 and not s.rule.drops


def test_a_continuation_keeps_the_command_range_and_the_drivers_slew_limit():
    s, plant, _ = _ramp(first=9.8)                            # +4.8 V: continued to 14.6, clipped to 10
    s.sample(3)
    assert plant.calls[-1][0] == 10.0 and s.rule.range_limited == 1
    s, plant, codec = _ramp(du_max=0.5, first=5.5)
    s.sample(3)
    assert plant.calls == [(5.5, D), (6.0, TS - D)]
    s.sample(4)
    s.handle(_command(codec, 4, 7.0, basis=6.0), PEER, 4, now=4 * TS + 0.001)   # on time: +1 V asked
    s.sample(5)
    assert s.rule.value == 6.5                                 # within du_max of what was in force


def test_the_benchs_own_neutral_is_never_continued():
    plant = Recorder()
    s = BenchSession(plant, TS, None, CommandRule(5.0, 0.5, (0.0, 10.0), "continue"), 2, peer=PEER, offset=D)
    codec = PacketCodec(None)
    s.sample(1)
    s.handle(_command(codec, 1, 6.0), PEER, 1, now=TS + 0.001)   # clipped to 5.5 by the driver
    for k in range(2, 8):
        s.sample(k)                                            # no command: watchdog after 2 samples
    assert s.rule.continued == 1 and s.rule.value == 5.0 and s.rule.neutral


@pytest.mark.parametrize("bad", ["Hold", "extrapolate", None, 1])
def test_an_unknown_missing_rule_is_refused_by_name(bad):
    with pytest.raises(LinkValueError, match="missing"):
        CommandRule(5.0, missing=bad)
    with pytest.raises(LinkValueError, match="missing"):
        BenchServer(Recorder(), missing=bad)
