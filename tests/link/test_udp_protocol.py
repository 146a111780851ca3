"""The HIL packet codec: layout as documented, every corruption rejected with its reason."""

from __future__ import annotations

import hashlib
import hmac
import math
import struct
import zlib

import pytest

from link.errors import LinkTypeError, LinkValueError
from link.udp.protocol import (MAGIC, VERSION, DropCounters, check_copies, Kind, PacketCodec, PacketError,
                                SequenceFilter, Status)

KEY = b"k" * 32


def _reason(codec, data):
    with pytest.raises(PacketError) as info:
        codec.decode(data)
    return info.value.reason


@pytest.mark.parametrize("key", [None, KEY])
@pytest.mark.parametrize("kind", list(Kind))
def test_round_trip_keeps_every_field(kind, key):
    c = PacketCodec(key)
    pkt = c.decode(c.encode(kind, index=12345678901, value=-3.25, sequence=7, timestamp_ns=99))
    assert (pkt.kind, pkt.sequence, pkt.timestamp_ns, pkt.index, pkt.value) == (kind, 7, 99, 12345678901, -3.25)
    assert pkt.authenticated is (key is not None)


def test_layout_matches_the_documented_offsets():
    data = PacketCodec().encode(Kind.MEASUREMENT, index=5, value=6.5, aux=4.25, ref=77,
                                status=Status.HELD | Status.NEUTRAL, sequence=3, timestamp_ns=42)
    assert len(data) == 72
    assert data[0:4] == MAGIC and data[4] == VERSION == 2 and data[5] == 3 and data[6] == 0
    assert struct.unpack("!QQQI", data[8:36]) == (3, 42, 5, 32)
    assert struct.unpack("!ddQII", data[36:68]) == (6.5, 4.25, 77, 3, 0)
    assert struct.unpack("!I", data[68:72])[0] == zlib.crc32(data[:68])
    signed = PacketCodec(KEY).encode(Kind.COMMAND, index=5, value=6.5, sequence=3, timestamp_ns=42)
    assert len(signed) == 100 and signed[6] == 1
    assert signed[68:] == hmac.new(KEY, signed[:68], hashlib.sha256).digest()


@pytest.mark.parametrize("key", [None, KEY])
def test_the_echo_of_the_applied_command_round_trips(key):
    c = PacketCodec(key)
    for status in (Status.NONE, Status.HELD, Status.HELD | Status.NEUTRAL, Status.SAFE):
        pkt = c.decode(c.encode(Kind.MEASUREMENT, index=9, value=math.nan, aux=5.123456789012345,
                                ref=2**63 + 5, status=status))
        assert (pkt.aux, pkt.ref, pkt.status) == (5.123456789012345, 2**63 + 5, status)
        assert math.isnan(pkt.value)            # a NaN position still carries its echo
    cmd = c.decode(c.encode(Kind.COMMAND, index=3, value=5.4, aux=5.0))
    assert (cmd.value, cmd.aux, cmd.ref, cmd.status) == (5.4, 5.0, 0, Status.NONE)


def test_a_version_1_datagram_is_dropped_as_version():
    body = (struct.pack("!4sBBBBQQQI", MAGIC, 1, int(Kind.COMMAND), 0, 0, 1, 0, 0, 16)
            + struct.pack("!dd", 6.0, 0.0))
    v1 = body + struct.pack("!I", zlib.crc32(body))
    assert _reason(PacketCodec(), v1) == "version"


def test_the_codec_tells_its_last_sequence_number():
    c = PacketCodec()
    assert c.last_sequence == 0
    c.encode(Kind.HELLO)
    c.encode(Kind.COMMAND, sequence=1000)          # an override does not move the numbering
    assert c.last_sequence == 1


def test_nan_is_carried_as_data_the_receiver_decides():
    c = PacketCodec()
    assert math.isnan(c.decode(c.encode(Kind.MEASUREMENT, value=math.nan)).value)


def test_sequence_numbers_increase_from_one():
    c = PacketCodec()
    seqs = [c.decode(c.encode(Kind.HELLO)).sequence for _ in range(3)]
    assert seqs == [1, 2, 3]


@pytest.mark.parametrize("key", [None, KEY])
def test_every_single_bit_flip_is_rejected(key):
    c = PacketCodec(key)
    data = c.encode(Kind.COMMAND, index=1, value=7.0)
    for bit in range(len(data) * 8):
        b = bytearray(data)
        b[bit // 8] ^= 1 << (bit % 8)
        with pytest.raises(PacketError):
            c.decode(bytes(b))


def test_each_defect_has_its_reason():
    c = PacketCodec()
    good = c.encode(Kind.COMMAND, value=1.0)
    assert _reason(c, good[:20]) == "length"
    assert _reason(c, good + b"x") == "length"
    assert _reason(c, b"XXXX" + good[4:]) == "magic"
    assert _reason(c, good[:4] + bytes([3]) + good[5:]) == "version"
    body = bytearray(good[:68])
    body[5] = 9                                       # unknown kind with a valid CRC
    assert _reason(c, bytes(body) + struct.pack("!I", zlib.crc32(bytes(body)))) == "kind"
    assert _reason(c, good[:68] + b"\0\0\0\0") == "crc"


def test_wrong_key_missing_key_and_unexpected_key_are_auth_failures():
    keyed, other, plain = PacketCodec(KEY), PacketCodec(b"x" * 32), PacketCodec()
    assert _reason(keyed, other.encode(Kind.COMMAND, value=9.0)) == "auth"
    assert _reason(keyed, plain.encode(Kind.COMMAND, value=9.0)) == "auth"
    assert _reason(plain, keyed.encode(Kind.COMMAND, value=9.0)) == "auth"


def test_bad_keys_are_refused_by_name():
    with pytest.raises(LinkValueError, match="key"):
        PacketCodec(b"short")
    with pytest.raises(LinkTypeError, match="key"):
        PacketCodec("a string key of some length")   # type: ignore[arg-type]


def test_sequence_filter_rejects_duplicates_and_replays():
    f = SequenceFilter()
    assert [f.accept(s) for s in (1, 2, 2, 5, 3, 6)] == [True, True, False, True, False, True]
    g = SequenceFilter()
    assert [g.rejection(s) for s in (1, 2, 2, 5, 3, 5, 6)] == [None, None, "duplicate", None, "stale", "duplicate",
                                                               None]


@pytest.mark.parametrize("bad", [0, 9, 1.5, True, "2", None])
def test_copies_outside_1_to_8_are_refused_by_name(bad):
    with pytest.raises(LinkValueError, match="copies must be an integer in \\[1, 8\\]"):
        check_copies(bad)


def test_drop_counters_count_by_reason():
    d = DropCounters()
    d.add("crc")
    d.add("crc")
    d.add("stale", 3)
    assert d["crc"] == 2 and d["foreign"] == 0 and d.total == 5
    assert d.as_dict() == {"crc": 2, "stale": 3}


def test_the_session_key_is_bound_to_the_challenge_and_numbering_goes_on():
    from link.udp.protocol import session_key

    master = PacketCodec(KEY)
    master.encode(Kind.HELLO)
    s1, s2 = master.for_session(7), master.for_session(8)
    assert session_key(KEY, 7) != session_key(KEY, 8) != KEY
    data = s1.encode(Kind.COMMAND, value=6.0)
    assert s1.last_sequence == 2                          # continues the master's numbering
    assert s1.decode(data).value == 6.0
    for other in (s2, master):
        with pytest.raises(PacketError) as info:
            other.decode(data)
        assert info.value.reason == "auth"
    with pytest.raises(LinkValueError, match="unkeyed"):
        PacketCodec().for_session(7)


@pytest.mark.parametrize("Ts", [0.0, 1e-9, 5e-4, 2.0, float("nan"), True, "0.01"])
def test_link_sampling_periods_and_run_lengths_are_bounded(Ts):
    from link.udp.protocol import check_link_period, check_link_samples

    with pytest.raises(LinkValueError, match=r"Ts must be a sampling period in \[0.001, 1\] s"):
        check_link_period(Ts)
    assert check_link_period(0.01) == 0.01
    with pytest.raises(LinkValueError, match=r"n must be a number of samples in \[1, 10000000\]"):
        check_link_samples("n", 10**8)
