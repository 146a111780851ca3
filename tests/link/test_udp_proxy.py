"""The fault proxy: seeded decisions, each fault doing what it says, relaying on loopback."""

from __future__ import annotations

import math
import socket
import time

import numpy as np
import pytest

from link.errors import LinkValueError
from link.udp.protocol import Kind, PacketCodec, PacketError
from link.udp.proxy import FaultProxy, Faults, _Direction

KEY = b"p" * 32


def _direction(faults, seed=0, key=None, rewrite=True):
    return _Direction(faults, np.random.default_rng(seed), PacketCodec(key), rewrite)


def _stream(n, key=None):
    c = PacketCodec(key)
    return [c.encode(Kind.MEASUREMENT, index=i, value=100.0 + i) for i in range(n)]


def test_same_seed_same_faults():
    f = Faults(loss=0.2, jitter_ms=3.0, duplicate=0.1, reorder=0.1, corrupt=0.1, nan=0.1, stuck=0.05)
    pkts = _stream(300)
    da, db, dc = _direction(f, seed=5), _direction(f, seed=5), _direction(f, seed=6)
    a, b, c = ([d.plan(p) for p in pkts] for d in (da, db, dc))
    assert a == b and da.counts == db.counts
    assert a != c


def test_rates_are_kept_within_binomial_bounds():
    n, rate = 4000, 0.1
    d = _direction(Faults(loss=rate))
    kept = sum(len(d.plan(p)) for p in _stream(n))
    sigma = math.sqrt(n * rate * (1 - rate))
    assert abs((n - kept) - n * rate) < 4 * sigma
    assert d.counts["lost"] == n - kept


def test_delay_and_jitter_bound_every_packet():
    d = _direction(Faults(delay_ms=2.0, jitter_ms=3.0))
    delays = [dl for p in _stream(500) for dl, _ in d.plan(p)]
    assert min(delays) >= 0.002 and max(delays) <= 0.005
    assert max(delays) - min(delays) > 0.002            # jitter is actually spread


@pytest.mark.parametrize("key", [None, KEY])
def test_nan_is_a_valid_packet_and_corruption_is_not(key):
    codec = PacketCodec(key)
    nan = _direction(Faults(nan=1.0), key=key)
    out = nan.plan(_stream(1, key)[0])
    assert math.isnan(codec.decode(out[0][1]).value)
    bad = _direction(Faults(corrupt=1.0), key=key)
    with pytest.raises(PacketError):
        codec.decode(bad.plan(_stream(1, key)[0])[0][1])


def test_stuck_sensor_repeats_one_value_for_its_episode():
    d = _direction(Faults(stuck=1.0, stuck_samples=4))
    codec = PacketCodec()
    values = [codec.decode(d.plan(p)[0][1]).value for p in _stream(8)]
    assert values == [100.0] * 4 + [104.0] * 4


def test_commands_are_never_rewritten():
    d = _direction(Faults(nan=1.0, stuck=1.0), rewrite=False)
    p = PacketCodec().encode(Kind.COMMAND, value=6.0)
    assert d.plan(p) == [(0.0, p)]


def test_duplicates_and_reorders_are_counted():
    d = _direction(Faults(duplicate=1.0, reorder=1.0, reorder_ms=12.0))
    out = d.plan(_stream(1)[0])
    assert len(out) == 2 and out[0][0] >= 0.012
    assert d.counts["duplicated"] == 1 and d.counts["reordered"] == 1


def test_bad_rates_are_refused_by_name():
    with pytest.raises(LinkValueError, match="loss"):
        Faults(loss=1.5)
    with pytest.raises(LinkValueError, match="jitter_ms"):
        Faults(jitter_ms=-1.0)
    with pytest.raises(LinkValueError, match="stuck_samples"):
        Faults(stuck_samples=0)


def _recv(sock, n, timeout=30.0):
    """Up to ``n`` datagrams; ``timeout`` only keeps a broken relay from hanging the suite."""
    out, end = [], time.monotonic() + timeout
    while len(out) < n and time.monotonic() < end:
        try:
            out.append(sock.recvfrom(2048)[0])
        except socket.timeout:
            pass
    return out


def test_relays_both_ways_until_cut():
    server, client, other = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(3))
    for s in (server, client, other):
        s.bind(("127.0.0.1", 0))
        s.settimeout(0.1)
    proxy = FaultProxy(server.getsockname()).start()
    try:
        client.sendto(b"up", proxy.address)
        assert _recv(server, 1) == [b"up"]
        # the server answers the proxy's back socket; the proxy relays to the client
        server.sendto(b"down", _last_sender(server, client, proxy))
        assert _recv(client, 1) == [b"down"]
        other.sendto(b"intruder", proxy.address)          # not the client: not relayed
        assert _counted(proxy, "foreign")
        proxy.cut()
        client.sendto(b"after cut", proxy.address)
        assert _counted(proxy, "cut")
        server.setblocking(False)                          # both were judged: nothing was relayed
        with pytest.raises(BlockingIOError):
            server.recvfrom(2048)
    finally:
        proxy.stop()
        for s in (server, client, other):
            s.close()
    assert proxy.counts["to_server"]["foreign"] == 1 and proxy.counts["to_server"]["cut"] == 1


def _counted(proxy, reason, timeout=10.0):
    """Wait (bounded, generously) until the proxy has counted one datagram as ``reason``: the
    decision itself, not the absence of a packet within some milliseconds."""
    end = time.monotonic() + timeout
    while proxy.counts["to_server"].get(reason, 0) < 1 and time.monotonic() < end:
        time.sleep(0.005)
    return proxy.counts["to_server"].get(reason, 0) == 1


def _last_sender(server, client, proxy):
    """The proxy's upstream address, learnt from a second relayed packet."""
    client.sendto(b"probe", proxy.address)
    end = time.monotonic() + 30.0                   # a hang guard, not a figure
    while time.monotonic() < end:
        try:
            data, addr = server.recvfrom(2048)
        except socket.timeout:
            continue
        if data == b"probe":
            return addr
    raise AssertionError("probe never relayed")


def test_cut_after_is_checked():
    with pytest.raises(LinkValueError, match="cut_after"):
        FaultProxy(("127.0.0.1", 9), cut_after=-1.0)


def test_with_the_key_the_client_is_the_first_sender_whose_packet_verifies():
    server, intruder, client = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(3))
    for s in (server, intruder, client):
        s.bind(("127.0.0.1", 0))
        s.settimeout(0.1)
    key = b"p" * 32
    proxy = FaultProxy(server.getsockname(), key=key).start()
    try:
        intruder.sendto(PacketCodec().encode(Kind.HELLO), proxy.address)            # speaks first, unsigned
        assert _counted(proxy, "foreign")
        hello = PacketCodec(key).encode(Kind.HELLO)
        client.sendto(hello, proxy.address)
        assert _recv(server, 1) == [hello]
    finally:
        proxy.stop()
        for s in (server, intruder, client):
            s.close()
