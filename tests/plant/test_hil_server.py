"""The bench server on loopback: schedule, pairing, who may drive it, watchdog, BYE.

Every loop is bounded in count and time; ports come from the OS; servers are always stopped.
"""

from __future__ import annotations

import math
import socket
import time

import pytest

from plant import CylinderParams, PneumaticCylinder
from plant.errors import PlantTypeError, PlantValueError
from plant.hil_protocol import Kind, PacketCodec, PacketError, Status
from plant.hil_server import BenchServer

KEY = b"s" * 32
TS = 0.01


def _socket():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.2)
    return s


def _measurements(sock, codec, n, timeout=3.0):
    """Up to ``n`` decoded measurements, within ``timeout`` seconds."""
    out, end = [], time.monotonic() + timeout
    while len(out) < n and time.monotonic() < end:
        try:
            data, _ = sock.recvfrom(2048)
        except socket.timeout:
            continue
        try:
            pkt = codec.decode(data)
        except PacketError:
            continue
        if pkt.kind is Kind.MEASUREMENT:
            out.append(pkt)
    return out


def _bench():
    return PneumaticCylinder(CylinderParams(), x0=0.1)


def _paired(server, codec, sock):
    sock.sendto(codec.encode(Kind.HELLO), server.address)
    first = _measurements(sock, codec, 1)
    assert first, "the server never answered the HELLO"
    return first[0]


def _drive(server, codec, sock, m, value, basis, tries=8):
    """Send ``value`` (computed from ``basis``) answering the latest measurement until an
    echo shows it in force; return ``(that measurement, the datagram applied)``. A command
    that reaches the bench after its next measurement is refused (late): the next try
    answers the newer one. Bounded in tries, not in time."""
    sent = {}
    for _ in range(tries):
        data = codec.encode(Kind.COMMAND, index=m.index, value=value, aux=basis)
        sent[codec.last_sequence] = data
        sock.sendto(data, server.address)
        nxt = _measurements(sock, codec, 1)
        assert nxt, "the server stopped answering"
        m = nxt[0]
        if m.ref in sent:
            return m, sent[m.ref]
    raise AssertionError(f"no command applied in {tries} tries")


def test_binds_loopback_with_an_os_port_and_refuses_bad_arguments():
    with BenchServer(_bench()) as srv:
        host, port = srv.address
        assert host == "127.0.0.1" and port > 0
    with pytest.raises(PlantValueError, match="Ts"):
        BenchServer(_bench(), Ts=0.0)
    with pytest.raises(PlantValueError, match="watchdog"):
        BenchServer(_bench(), watchdog=0)
    with pytest.raises(PlantTypeError, match="plant"):
        BenchServer(object())


def test_measurements_follow_the_schedule_and_never_leave_early():
    codec, sock = PacketCodec(), _socket()
    srv = BenchServer(_bench(), TS).start(max_samples=30)
    try:
        first = _paired(srv, codec, sock)
        rest = _measurements(sock, codec, 30)
    finally:
        rep = srv.stop()
        sock.close()
    pkts = [first] + rest
    idx = [p.index for p in pkts]
    assert idx == list(range(idx[0], idx[0] + len(idx)))    # one per sample, in order
    assert rep.samples == 30 and rep.ended_by == "samples"
    # drift-free schedule: sample k is sent at or after start + k*Ts, never before
    for p in pkts:
        assert p.timestamp_ns >= rep.start_ns + p.index * int(TS * 1e9)
    assert all(math.isfinite(p.value) for p in pkts)
    assert [p.value for p in pkts] == list(rep.y[idx[0] - 1: idx[-1]])


def test_only_the_paired_peer_drives_the_bench():
    codec, sock, intruder = PacketCodec(), _socket(), _socket()
    srv = BenchServer(_bench(), TS).start(max_samples=60)
    try:
        intruder.sendto(codec.encode(Kind.COMMAND, value=9.0), srv.address)   # before pairing
        m = _paired(srv, codec, sock)
        assert m.aux == 5.0 and m.ref == 0 and m.status == Status.HELD | Status.NEUTRAL
        _drive(srv, codec, sock, m, 6.0, 5.0)
        other = PacketCodec()
        for _ in range(5):                                  # a second sender, valid packets
            intruder.sendto(other.encode(Kind.HELLO), srv.address)
            intruder.sendto(other.encode(Kind.COMMAND, value=9.0), srv.address)
        _measurements(sock, codec, 5)
    finally:
        rep = srv.stop()
        sock.close()
        intruder.close()
    assert rep.applied == (6.0,)
    assert 9.0 not in rep.u
    assert rep.drops["unpaired"] == 1 and rep.drops["foreign"] == 10


def test_wrong_key_replays_and_nan_commands_never_change_the_command():
    good, forger, sock = PacketCodec(KEY), PacketCodec(b"w" * 32), _socket()
    srv = BenchServer(_bench(), TS, key=KEY).start(max_samples=60)
    try:
        sock.sendto(PacketCodec().encode(Kind.HELLO), srv.address)        # unsigned hello: no pairing
        m = _paired(srv, good, sock)
        m, cmd = _drive(srv, good, sock, m, 6.0, 5.0)
        for _ in range(4):
            sock.sendto(forger.encode(Kind.COMMAND, value=9.0, sequence=10**6), srv.address)  # same address, wrong key
            sock.sendto(cmd, srv.address)                                  # replay
        sock.sendto(good.encode(Kind.COMMAND, index=m.index, value=math.nan, aux=6.0), srv.address)
        _measurements(sock, good, 5)
    finally:
        rep = srv.stop()
        sock.close()
    assert rep.applied == (6.0,)
    assert set(rep.u) <= {5.0, 6.0}
    assert rep.drops["auth"] == 5 and rep.drops["stale"] == 4 and rep.drops["value"] == 1


def test_watchdog_commands_neutral_after_the_configured_samples():
    codec, sock = PacketCodec(), _socket()
    srv = BenchServer(_bench(), TS, watchdog=4).start(max_samples=40)
    try:
        m = _paired(srv, codec, sock)
        _drive(srv, codec, sock, m, 7.0, 5.0)
        after = _measurements(sock, codec, 12)
    finally:
        rep = srv.stop()
        sock.close()
    assert [p.status for p in after[-3:]] == [Status.HELD | Status.NEUTRAL] * 3   # the echo says neutral
    held = [u for u in rep.u if u == 7.0]
    assert len(held) == 4                      # exactly `watchdog` samples, then neutral
    a = rep.applied_at[0]
    assert list(rep.u[a:a + 4]) == [7.0] * 4 and rep.u[a + 4] == 5.0
    assert rep.u[-1] == 5.0 and rep.watchdog_trips == 1


def test_bye_from_the_peer_ends_the_run():
    codec, sock = PacketCodec(), _socket()
    srv = BenchServer(_bench(), TS).start(max_samples=10_000)
    try:
        _paired(srv, codec, sock)
        sock.sendto(codec.encode(Kind.BYE), srv.address)
        end = time.monotonic() + 3.0
        while srv.report is None and time.monotonic() < end:
            time.sleep(0.01)
    finally:
        rep = srv.stop()
        sock.close()
    assert rep is not None and rep.ended_by == "bye" and rep.samples < 10_000


def test_slew_limit_clips_each_command_against_the_previous_sample():
    codec, sock = PacketCodec(), _socket()
    srv = BenchServer(_bench(), TS, du_max=0.5).start(max_samples=40)
    try:
        m = _paired(srv, codec, sock)
        m, _ = _drive(srv, codec, sock, m, 7.0, 5.0)
        assert m.aux == 5.5                                    # the echo tells the clipped value
        _drive(srv, codec, sock, m, 5.7, m.aux)
    finally:
        rep = srv.stop()
        sock.close()
    assert rep.applied == (5.5, 5.7) and rep.slew_limited == 1
    assert max(abs(b - a) for a, b in zip(rep.u[:-1], rep.u[1:])) <= 0.5 + 1e-12
    with pytest.raises(PlantValueError, match="du_max"):
        BenchServer(_bench(), du_max=0.0)


def test_a_command_from_another_basis_is_refused_a_late_one_from_the_same_applied():
    codec, sock = PacketCodec(), _socket()
    srv = BenchServer(_bench(), TS).start(max_samples=80)
    try:
        m = _paired(srv, codec, sock)
        m, _ = _drive(srv, codec, sock, m, 6.0, 5.0)
        assert m.aux == 6.0 and m.status == Status.NONE       # applied during the last sample
        sock.sendto(codec.encode(Kind.COMMAND, index=m.index, value=5.6, aux=5.0), srv.address)   # stale basis
        after = _measurements(sock, codec, 3)
        sock.sendto(codec.encode(Kind.COMMAND, index=m.index - 1, value=6.3, aux=6.0), srv.address)  # late
        late = _measurements(sock, codec, 3)
        safe = codec.encode(Kind.COMMAND, index=0, value=5.0, aux=1.0, status=Status.SAFE)
        sock.sendto(safe, srv.address)                         # the safe neutral passes any check
        last = _measurements(sock, codec, 3)
    finally:
        rep = srv.stop()
        sock.close()
    assert rep.applied == (6.0, 6.3, 5.0)
    assert rep.drops["basis"] == 1
    assert all(p.aux == 6.0 and p.status == Status.HELD for p in after[1:])
    assert late[-1].aux == 6.3
    assert last[-1].aux == 5.0 and last[-1].ref == codec.last_sequence
