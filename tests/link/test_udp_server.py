"""The bench server: schedule, pairing, who may drive it, watchdog, BYE, what the valve gets.

The security promises (an intruder that speaks first, wrong keys, replays, SAFE with any
value) are asserted on a :class:`link.udp.session.BenchSession` driven one call at a time:
no thread, socket or clock decides them. The socket tests are bounded in tries and time, and
assert on what arrived (never on nothing arriving); ports come from the OS; servers are
always stopped.
"""

from __future__ import annotations

import math
import socket
import time
import weakref

import numpy as np
import pytest

from plant import CylinderParams, PneumaticCylinder
from link.errors import LinkTypeError, LinkValueError
from link.udp.protocol import Kind, PacketCodec, PacketError, SequenceFilter, Status
from link.udp.server import BenchServer

KEY = b"s" * 32
TS = 0.01
CLIENT = ("127.0.0.1", 40001)
INTRUDER = ("127.0.0.1", 40002)


def _socket():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.2)
    return s


_FRESH: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()   # per codec: the server sends each datagram twice


def _packets(sock, codec, n, kind=Kind.MEASUREMENT, timeout=5.0):
    """Up to ``n`` decoded packets of ``kind`` (each once: the redundant copies dropped, as
    the client drops them), within ``timeout`` seconds (a guard against a hang only)."""
    out, end = [], time.monotonic() + timeout
    fresh = _FRESH.setdefault(codec, SequenceFilter())
    while len(out) < n and time.monotonic() < end:
        try:
            data, _ = sock.recvfrom(2048)
        except socket.timeout:
            continue
        try:
            pkt = codec.decode(data)
        except PacketError:
            continue
        if pkt.kind is kind and fresh.accept(pkt.sequence):
            out.append(pkt)
    return out


def _bench():
    return PneumaticCylinder(CylinderParams(), x0=0.1)


def _paired(server, sock, tries=20):
    """Pair with ``server`` as its client would; return ``(session codec, first measurement)``."""
    master = PacketCodec(server.key)
    for _ in range(tries):
        sock.sendto(master.encode(Kind.HELLO), server.address)
        challenge = _packets(sock, master, 1, Kind.HELLO, timeout=5.0)   # (returns on arrival; a hang guard)
        if challenge:
            break
    else:
        raise AssertionError("the server never answered the HELLO")
    codec = master.for_session(challenge[0].ref)
    for _ in range(tries):
        sock.sendto(codec.encode(Kind.HELLO, ref=challenge[0].ref), server.address)
        first = _packets(sock, codec, 1, timeout=5.0)
        if first:
            return codec, first[0]
    raise AssertionError("the server never paired")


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
        nxt = _packets(sock, codec, 1)
        assert nxt, "the server stopped answering"
        m = nxt[0]
        if m.ref in sent:
            return m, sent[m.ref]
    raise AssertionError(f"no command applied in {tries} tries")


# ------------------------------------------------------------------ arguments
def test_binds_loopback_with_an_os_port_authenticated_by_default_and_refuses_bad_arguments():
    with BenchServer(_bench()) as srv:
        host, port = srv.address
        assert host == "127.0.0.1" and port > 0
        assert srv.key is not None and len(srv.key) == 64          # generated: secure by default
    with BenchServer(_bench(), insecure=True) as srv:
        assert srv.key is None
    for bad in (dict(Ts=0.0), dict(Ts=1e-9), dict(Ts=5.0), dict(watchdog=0), dict(watchdog=10**9),
                dict(port=70000), dict(u_range=(0.0, math.inf)), dict(u_neutral=11.0),
                dict(key=KEY, insecure=True), dict(key=b"short")):
        with pytest.raises(LinkValueError):
            BenchServer(_bench(), **bad)
    with pytest.raises(LinkTypeError, match="plant"):
        BenchServer(object())


def test_run_lengths_are_bounded_before_any_work():
    # `hil serve --Ts 1e-9` used to run for ever; a run is at most MAX_SAMPLES samples
    with BenchServer(_bench()) as srv:
        with pytest.raises(LinkValueError, match="max_samples"):
            srv.serve(max_samples=10**12)
        with pytest.raises(LinkValueError, match="duration"):
            srv.serve(duration=1e12)
        with pytest.raises(LinkValueError, match="duration"):
            srv.serve(duration=-1.0)


# ------------------------------------------------------------------ the protocol, one call at a time
def _session(**kw):
    return BenchServer(_bench(), TS, key=KEY, **kw).session()


def _pair(sess, addr=CLIENT, key=KEY):
    """Pair ``addr`` with a session as the client does; return its session codec."""
    master = PacketCodec(key)
    sess.outbox.clear()
    assert sess.handle(master.encode(Kind.HELLO), addr, 0)
    (challenge, to), = sess.outbox
    sess.outbox.clear()
    nonce = master.decode(challenge).ref
    assert to == addr and nonce != 0
    codec = master.for_session(nonce)
    assert sess.handle(codec.encode(Kind.HELLO, ref=nonce), addr, 0)
    assert sess.peer == addr
    return codec


def _command(codec, k, value, basis, status=0):
    return codec.encode(Kind.COMMAND, index=k, value=value, aux=basis, status=status)


def test_an_intruder_that_speaks_first_does_not_pair_and_never_drives_the_bench():
    """Unsigned, wrongly signed, and correctly signed but unanswered HELLOs pair no one; the
    client that answers the challenge does, and the intruder's commands are then foreign."""
    sess = _session()
    plain, forger = PacketCodec(), PacketCodec(b"w" * 32)
    for codec in (plain, forger):
        assert sess.handle(codec.encode(Kind.HELLO), INTRUDER, 0)
        assert sess.handle(_command(codec, 0, 10.0, 5.0), INTRUDER, 0)
    assert sess.peer is None and not sess.outbox
    assert sess.sample(1) is None                        # nothing is measured for anyone
    codec = _pair(sess)
    assert sess.handle(_command(plain, 1, 10.0, 5.0), INTRUDER, 1)
    assert sess.handle(_command(codec, 1, 6.0, 5.0), CLIENT, 1)
    sess.sample(2)
    rep = sess.report("stop")
    assert rep.peer == CLIENT and rep.applied == (6.0,) and 10.0 not in rep.u
    assert rep.drops == {"auth": 4, "foreign": 1} and rep.challenges == 1 and rep.authenticated


def test_the_old_insecure_default_let_the_first_hello_own_the_bench():
    # what the key now prevents: without one, the intruder speaking first pairs
    sess = BenchServer(_bench(), TS, insecure=True).session()
    plain = PacketCodec()
    sess.handle(plain.encode(Kind.HELLO), INTRUDER, 0)
    assert sess.peer == INTRUDER


@pytest.mark.parametrize("value", [10.0, 1e300, -1e300, math.nan, math.inf])
def test_a_safe_command_goes_to_the_benchs_neutral_whatever_its_value_within_the_slew_limit(value):
    """SAFE used to be applied at its own value: 5.1 -> 10 V in one sample under a 0.1 V slew
    limit, and 1e300 V into the server's report."""
    sess = _session(du_max=0.125)
    codec = _pair(sess)
    k = 0
    for u in (5.125, 5.25, 5.375):                       # walk away from neutral, 0.125 V a sample
        assert sess.handle(_command(codec, k, u, sess.rule.value), CLIENT, k)
        k += 1
        sess.sample(k)
    assert sess.handle(_command(codec, k, value, 9.0, Status.SAFE), CLIENT, k)   # any basis, any value
    for _ in range(5):
        k += 1
        sess.sample(k)
    rep = sess.report("stop")
    assert rep.applied == (5.125, 5.25, 5.375, 5.25)               # SAFE: one slew step towards neutral
    assert np.max(np.abs(np.diff(np.concatenate([[5.0], rep.u])))) <= 0.125
    assert list(rep.u[-5:]) == [5.25, 5.125, 5.0, 5.0, 5.0]         # then the ramp, and neutral
    assert all(0.0 <= u <= 10.0 for u in rep.applied)


def test_every_command_the_valve_gets_lies_in_the_range_and_the_slew_limit():
    sess = _session(du_max=0.5)
    codec = _pair(sess)
    assert sess.handle(_command(codec, 0, 1e300, 5.0), CLIENT, 0)
    sess.sample(1)
    assert sess.handle(_command(codec, 1, -1e300, 5.5), CLIENT, 1)
    sess.sample(2)
    no_slew = _session()
    c2 = _pair(no_slew)
    no_slew.handle(_command(c2, 0, 1e300, 5.0), CLIENT, 0)
    no_slew.sample(1)
    rep, rep2 = sess.report("stop"), no_slew.report("stop")
    assert rep.applied == (5.5, 5.0) and rep.range_limited == 2 and rep.slew_limited == 2
    assert rep2.applied == (10.0,) and rep2.range_limited == 1 and list(rep2.u) == [10.0]


def test_replays_within_a_run_and_of_an_earlier_run_never_change_the_command():
    """A replayed command is dropped (a copy of the last one: ``duplicate``); a whole earlier run replayed (its HELLOs and commands,
    correctly signed under that run's session key) pairs no one and applies nothing."""
    old = _session()
    old_codec, master = _pair(old), PacketCodec(KEY)
    captured = [master.encode(Kind.HELLO, sequence=1)]
    captured.append(old_codec.encode(Kind.HELLO, ref=old.nonce))
    captured += [_command(old_codec, k, 5.0 + 0.4 * (k + 1), 5.0 + 0.4 * k) for k in range(5)]
    new = _session()
    for data in captured:                                 # the intruder replays it first, from its address
        new.handle(data, INTRUDER, 0)
    assert new.peer is None
    codec = _pair(new)
    cmd = _command(codec, 0, 6.0, 5.0)
    assert new.handle(cmd, CLIENT, 0)
    new.sample(1)
    for data in [cmd] + captured[2:]:                     # and from the client's own address
        new.handle(data, CLIENT, 1)
    new.sample(2)
    rep = new.report("stop")
    assert rep.applied == (6.0,) and set(rep.u) == {6.0}
    assert rep.drops == {"auth": 11, "duplicate": 1}      # the old run's packets fail this run's key
    assert rep.challenges == 2                            # the replayed HELLO got a challenge, nothing more


def test_a_wrong_key_from_the_peers_address_and_nan_commands_never_change_the_command():
    sess = _session()
    codec = _pair(sess)
    forger = PacketCodec(b"w" * 32)
    assert sess.handle(_command(codec, 0, 6.0, 5.0), CLIENT, 0)
    sess.sample(1)
    for _ in range(4):
        sess.handle(forger.encode(Kind.COMMAND, index=1, value=9.0, aux=6.0, sequence=10**6), CLIENT, 1)
    sess.handle(_command(codec, 1, math.nan, 6.0), CLIENT, 1)
    sess.handle(_command(codec, 1, math.inf, 6.0), CLIENT, 1)
    sess.sample(2)
    rep = sess.report("stop")
    assert rep.applied == (6.0,) and set(rep.u) == {6.0}
    assert rep.drops == {"auth": 4, "value": 2}


def test_a_bye_ends_the_run_only_from_the_peer():
    sess = _session()
    codec = _pair(sess)
    assert sess.handle(PacketCodec(KEY).encode(Kind.BYE), CLIENT, 0)      # master key, not the session's
    assert sess.handle(PacketCodec().encode(Kind.BYE), INTRUDER, 0)
    assert not sess.handle(codec.encode(Kind.BYE), CLIENT, 0)


# ------------------------------------------------------------------ on loopback, with the clock
def test_measurements_follow_the_schedule_and_never_leave_early():
    sock = _socket()
    srv = BenchServer(_bench(), TS).start(max_samples=30)
    try:
        codec, first = _paired(srv, sock)
        rest = _packets(sock, codec, 30)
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


def test_watchdog_commands_neutral_after_the_configured_samples():
    sock = _socket()
    srv = BenchServer(_bench(), TS, watchdog=4).start(max_samples=60)
    try:
        codec, m = _paired(srv, sock)
        _drive(srv, codec, sock, m, 7.0, 5.0)
        after = _packets(sock, codec, 12)
    finally:
        rep = srv.stop()
        sock.close()
    assert [p.status for p in after[-3:]] == [Status.HELD | Status.NEUTRAL] * 3   # the echo says neutral
    held = [u for u in rep.u if u == 7.0]
    assert len(held) == 4                      # exactly `watchdog` samples, then neutral
    a = rep.applied_at[0]
    assert list(rep.u[a:a + 4]) == [7.0] * 4 and rep.u[a + 4] == 5.0
    assert rep.u[-1] == 5.0 and rep.watchdog_trips == 1


def test_the_watchdogs_return_to_neutral_keeps_the_slew_limit():
    sess = _session(du_max=0.5, watchdog=2)
    codec = _pair(sess)
    for k in range(4):
        sess.handle(_command(codec, k, sess.rule.value + 0.5, sess.rule.value), CLIENT, k)
        sess.sample(k + 1)
    for k in range(5, 12):
        sess.sample(k)
    rep = sess.report("stop")
    assert rep.applied == (5.5, 6.0, 6.5, 7.0) and rep.watchdog_trips == 1
    assert np.max(np.abs(np.diff(rep.u))) <= 0.5 + 1e-12 and rep.u[-1] == 5.0


def test_bye_from_the_peer_ends_the_run():
    sock = _socket()
    srv = BenchServer(_bench(), TS).start(max_samples=10_000)
    try:
        codec, _ = _paired(srv, sock)
        sock.sendto(codec.encode(Kind.BYE), srv.address)
        srv.join()                       # bounded by max_samples, not by a time
    finally:
        rep = srv.stop()
        sock.close()
    assert rep is not None and rep.ended_by == "bye" and rep.samples < 10_000


def test_slew_limit_clips_each_command_against_the_previous_sample():
    sock = _socket()
    srv = BenchServer(_bench(), TS, du_max=0.5).start(max_samples=60)
    try:
        codec, m = _paired(srv, sock)
        m, _ = _drive(srv, codec, sock, m, 7.0, 5.0)
        assert m.aux == 5.5                                    # the echo tells the clipped value
        _drive(srv, codec, sock, m, 5.7, m.aux)
    finally:
        rep = srv.stop()
        sock.close()
    assert rep.applied == (5.5, 5.7) and rep.slew_limited == 1
    assert max(abs(b - a) for a, b in zip(rep.u[:-1], rep.u[1:])) <= 0.5 + 1e-12
    with pytest.raises(LinkValueError, match="du_max"):
        BenchServer(_bench(), du_max=0.0)


def test_a_command_from_another_basis_is_refused_a_late_one_from_the_same_applied():
    sess = _session()
    codec = _pair(sess)
    sess.handle(_command(codec, 0, 6.0, 5.0), CLIENT, 0)
    sess.sample(1)
    sess.handle(_command(codec, 1, 5.6, 5.0), CLIENT, 1)          # stale basis: refused
    sess.sample(2)
    sess.sample(3)
    sess.handle(_command(codec, 2, 6.3, 6.0), CLIENT, 3)          # late, from the basis in force
    sess.sample(4)
    sess.handle(_command(codec, 0, 5.0, 1.0, Status.SAFE), CLIENT, 4)   # the safe stop passes any check
    last = codec.last_sequence
    echo = PacketCodec(KEY).for_session(sess.nonce).decode(sess.sample(5))
    rep = sess.report("stop")
    assert rep.applied == (6.0, 6.3, 5.0) and rep.drops == {"basis": 1} and rep.late_applied == 1
    assert list(rep.u) == [6.0, 6.0, 6.0, 6.3, 5.0]
    assert echo.aux == 5.0 and echo.ref == last
