"""run_remote against the bench server on loopback, with and without the fault proxy.

Assertions are on counts and values, never on wall-clock latencies or on the order in which
threads happen to run; every server, proxy and thread is stopped in a ``finally``; every loop
is bounded. The links are authenticated (the default); the client gets the bench's key.
"""

from __future__ import annotations

import contextlib
import math
import socket
import threading
import time

import numpy as np
import pytest

from mpc import PD, ConstrainedDMC, StepResponse, BENCH_CONSTRAINTS
from mpc.errors import MPCTypeError, MPCValueError
from mpc.loop.remote import LinkTimeoutError, RemoteTrajectory, run_remote
from plant import CylinderParams, PneumaticCylinder
from link.udp.protocol import Kind, PacketCodec
from link.udp.proxy import FaultProxy, Faults
from link.udp.server import BenchServer

TS = 0.01
KEY = b"r" * 32


def _ref(t):
    return 100.0 if t < 0.2 else 160.0


def _bench_model():
    """A rough increment model of the bench near neutral (~2 mm/sample/V, 50 ms lag)."""
    i = np.arange(1, 61)
    return StepResponse(np.cumsum(2.0 * (1.0 - 0.8 ** i)), Ts=TS, integrating=True)


def _cdmc():
    return ConstrainedDMC(_bench_model(), p=20, m=5, lam=80.0, constraints=BENCH_CONSTRAINTS, u0=5.0)


class Recorder:
    """Wraps a controller and records every measurement it is given."""

    def __init__(self, inner, on_step=None):
        self.inner, self.seen, self.on_step = inner, [], on_step

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def step(self, y, w):
        self.seen.append(y)
        if self.on_step is not None:
            self.on_step(len(self.seen))
        return self.inner.step(y, w)


@contextlib.contextmanager
def _server(key=KEY, watchdog=10, max_samples=600):
    srv = BenchServer(PneumaticCylinder(CylinderParams(), x0=0.1), TS, key=key, watchdog=watchdog)
    srv.start(max_samples=max_samples)
    try:
        yield srv
    finally:
        srv.join()           # the run's own end (the client's BYE, or max_samples): no time limit
        srv.stop()


@contextlib.contextmanager
def _proxy(srv, up=None, down=None, key=KEY, seed=3):
    p = FaultProxy(srv.address, up, down, seed=seed, key=key).start()
    try:
        yield p
    finally:
        p.stop()


def _assert_valve_keeps_the_slew_limit(rep, du_max):
    """Between consecutive samples the valve moves by at most ``du_max``, except where the
    bench went to neutral on its own watchdog or on the client's safe stop (a host too loaded
    to keep up: the link's safety, not the rule's promise; a bench with its own slew limit
    ramps even those)."""
    jumps = np.flatnonzero(np.abs(np.diff(rep.u)) > du_max + 1e-9) + 1
    assert set(jumps.tolist()) <= set(rep.watchdog_at) | set(rep.safe_at), (jumps, rep.watchdog_at, rep.safe_at)


def _in_order(sub, seq):
    """Whether ``sub`` is a subsequence of ``seq``."""
    it = iter(seq)
    return all(any(x == y for y in it) for x in sub)


def test_every_command_sent_is_applied_in_order_without_faults():
    with _server() as srv:
        tr = run_remote(PD(kp=0.1, kd=0.002), srv.address, _ref, duration=1.0, Ts=TS, key=KEY)
    rep = srv.report
    complete = tr.t.size == 100            # else the host fell 10 samples behind: a safe stop
    assert isinstance(tr, RemoteTrajectory) and tr.realtime and (complete or tr.link.safe_stop)
    assert rep.ended_by == "bye"
    sent = tuple(tr.u[~tr.skipped])                         # loopback: nothing lost, but a late
    refused = sum(rep.drops.get(r, 0) for r in ("basis", "second_in_sample"))   # command may be refused
    assert len(rep.applied) == len(sent) - refused and _in_order(rep.applied, sent)
    assert tr.link.skipped == int(np.sum(tr.skipped))      # (a loaded host may skip samples)
    assert tr.link.nonfinite_commands == 0
    assert tr.latency.size == tr.t.size and np.all(tr.latency > 0)
    assert tr.y[-1] > 130.0 or not complete                  # it moved towards 160 mm
    m = tr.metrics()
    assert m.deadline_misses == tr.deadline_misses >= 0 and math.isfinite(m.latency_p99)


def test_faults_never_reach_the_controller_or_the_valve_as_nan():
    ctl = Recorder(_cdmc())
    down = Faults(loss=0.1, jitter_ms=3.0, nan=0.05, corrupt=0.03, duplicate=0.05, reorder=0.05, stuck=0.02)
    up = Faults(loss=0.1, jitter_ms=3.0, corrupt=0.03, duplicate=0.05)
    with _server() as srv, _proxy(srv, up, down) as prx:
        tr = run_remote(ctl, prx.address, _ref, duration=1.5, Ts=TS, key=KEY, max_losses=10)
    rep = srv.report
    assert np.all(np.isfinite(ctl.seen)) and np.all(np.isfinite(tr.u))
    assert all(math.isfinite(u) for u in rep.applied)
    c = BENCH_CONSTRAINTS
    echoed = np.isfinite(tr.applied)                        # each move departs from its basis: the
    assert np.all((tr.u >= c.u_min) & (tr.u <= c.u_max))   # echoed command where one arrived
    moves = slice(0, tr.t.size - 1 if tr.link.safe_stop else tr.t.size)    # (the safe stop is no move)
    assert np.all(np.abs(tr.u - tr.basis)[moves] <= c.du_max + 1e-9)
    assert np.array_equal(tr.basis[echoed & ~tr.skipped], tr.applied[echoed & ~tr.skipped]) and echoed.sum() >= 1
    _assert_valve_keeps_the_slew_limit(rep, c.du_max)                 # and so does the valve
    assert tr.link.safe_stop or tr.t.size == 150           # a host 10 samples behind is a safe stop
    assert tr.link.substituted == int(np.sum(tr.substituted[moves]))
    counts = prx.counts["to_client"]
    if counts["packets"] >= 60:          # the seeded faults (fixed per packet) have bitten by then
        assert counts["nan"] >= 1 and counts["lost"] >= 1 and tr.link.bad_samples["missing"] >= 1
        assert tr.link.drops.get("auth", 0) + rep.drops.get("auth", 0) >= 1     # corrupted: HMAC fails


def test_a_cut_link_ends_in_a_safe_stop_within_max_losses_on_both_sides():
    holder = {}

    def cut_at(k):
        if k == 30:
            holder["proxy"].cut()

    ctl = Recorder(PD(kp=0.1, u0=5.0), on_step=cut_at)
    with _server(watchdog=5, max_samples=300) as srv, _proxy(srv) as prx:
        holder["proxy"] = prx
        tr = run_remote(ctl, prx.address, lambda t: 200.0, duration=3.0, Ts=TS, key=KEY, max_losses=5)
        rep = srv.join()                 # the bench runs its 300 samples out on its own (no BYE reaches
    # it through the cut link), so that its watchdog has acted
    assert tr.link.safe_stop and tr.link.safe_stop_sample == tr.t.size - 1
    last_valid = int(np.flatnonzero(~tr.substituted & ~tr.skipped)[-1])
    assert tr.link.safe_stop_sample - last_valid == 5
    assert np.all(tr.substituted[-5:])
    assert tr.u[-1] == 5.0 and len(ctl.seen) == int(np.sum(~tr.skipped)) - 1  # no call at the stop
    # the bench, which hears nothing more, goes neutral on its own after `watchdog` samples
    assert rep.watchdog_trips == 1
    a = rep.applied_at[-1]
    assert np.all(rep.u[a + 5:] == 5.0) and rep.u[a + 4] == rep.applied[-1]


class _Judged:
    """Counts the datagrams the bench has judged from one address (wraps its session's
    packet handler): a test waits for a count of packets, never for a time."""

    def __init__(self, address):
        self.address, self.n, self.cond = address, 0, threading.Condition()

    def server(self, **kw):
        judged = self

        class Counting(BenchServer):
            def session(self):
                sess = super().session()
                handle = sess.handle

                def counted(data, addr, k, now=None):
                    alive = handle(data, addr, k, now)
                    if addr == judged.address:
                        with judged.cond:
                            judged.n += 1
                            judged.cond.notify_all()
                    return alive

                sess.handle = counted
                return sess

        return Counting(PneumaticCylinder(CylinderParams(), x0=0.1), TS, **kw)

    def wait(self, n):
        with self.cond:                  # (the bound only keeps a broken bench from hanging the suite)
            assert self.cond.wait_for(lambda: self.n >= n, timeout=120.0), f"{self.n} of {n} judged"


def test_a_second_sender_and_a_wrong_key_never_change_the_command():
    """During a real run an intruder speaks first (unsigned and wrongly signed HELLOs, and a
    correctly signed HELLO replayed from an earlier run) and then sends 9.9 V commands at
    every controller step. The test waits until the bench has judged each of the
    intruder's datagrams (a count, not a time) before the client goes on, so every one is
    judged during the run however the threads are scheduled; the promise is asserted on
    the server's log and counters."""
    intruder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    intruder.bind(("127.0.0.1", 0))
    judged = _Judged(intruder.getsockname())
    old_hello = PacketCodec(KEY).encode(Kind.HELLO, sequence=1)      # captured in an earlier run
    plain, forged = PacketCodec(), PacketCodec(b"x" * 32)
    sent = []

    def intrude(step):
        codec = forged if step % 2 else plain
        intruder.sendto(codec.encode(Kind.COMMAND, value=9.9, aux=5.0), srv.address)
        intruder.sendto(PacketCodec(KEY).encode(Kind.COMMAND, value=9.9, aux=5.0), srv.address)
        sent.append(step)
        judged.wait(3 + 2 * len(sent))

    srv = judged.server(key=KEY)
    srv.start(max_samples=600)
    try:
        for data in (plain.encode(Kind.HELLO), forged.encode(Kind.HELLO), old_hello):
            intruder.sendto(data, srv.address)                        # it speaks first
        judged.wait(3)
        tr = run_remote(Recorder(PD(kp=0.1), on_step=intrude), srv.address, _ref, duration=0.6, Ts=TS, key=KEY)
    finally:
        rep = srv.join()
        srv.stop()
        intruder.close()
    assert rep.ended_by == "bye" and rep.peer != judged.address
    assert 9.9 not in rep.applied and 9.9 not in rep.u
    assert _in_order(rep.applied, tuple(tr.u[~tr.skipped]))        # only the client's commands, in order
    assert len(sent) == int(np.sum(~tr.skipped)) >= 1
    # before pairing: the unsigned and forged HELLOs fail authentication, the replayed one
    # only earns a challenge; after it: every intruder datagram is foreign
    assert rep.drops["foreign"] == 2 * len(sent) and rep.drops["auth"] == 2 and rep.challenges >= 2


def test_a_non_finite_command_is_never_sent():
    class Flaky(PD):
        def step(self, y, w):
            u = super().step(y, w)
            self.n = getattr(self, "n", 0) + 1
            return math.nan if self.n % 10 == 0 else u

    flaky = Flaky(kp=0.1)
    with _server() as srv:
        tr = run_remote(flaky, srv.address, _ref, duration=0.5, Ts=TS, key=KEY)
    assert flaky.n == int(np.sum(~tr.skipped)) and tr.link.nonfinite_commands == flaky.n // 10 >= 4
    assert np.all(np.isfinite(tr.u)) and all(math.isfinite(u) for u in srv.report.applied)


def test_no_server_is_a_timeout_not_a_hang():
    silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    silent.bind(("127.0.0.1", 0))
    try:
        with pytest.raises(LinkTimeoutError, match="connect_timeout"):
            run_remote(PD(kp=0.1), silent.getsockname(), 100.0, duration=0.1, connect_timeout=0.2, key=KEY)
    finally:
        silent.close()


def test_bad_arguments_are_refused_by_name():
    with pytest.raises(MPCValueError, match="key is required"):
        run_remote(PD(kp=0.1), ("127.0.0.1", 9), 100.0, duration=0.1)
    with pytest.raises(MPCValueError, match=r"Ts must be a sampling period in \[0.001, 1\] s"):
        run_remote(PD(kp=0.1), ("127.0.0.1", 9), 100.0, duration=0.1, Ts=1e-9, key=KEY)
    with pytest.raises(MPCValueError, match="duration"):
        run_remote(PD(kp=0.1), ("127.0.0.1", 9), 100.0, duration=1e12, key=KEY)
    with pytest.raises(MPCValueError, match="connect_timeout"):
        run_remote(PD(kp=0.1), ("127.0.0.1", 9), 100.0, duration=0.1, key=KEY, connect_timeout=1e9)
    with pytest.raises(MPCValueError, match="wait"):
        run_remote(PD(kp=0.1), ("127.0.0.1", 9), 100.0, duration=0.1, wait=1.5)
    with pytest.raises(MPCValueError, match="max_losses"):
        run_remote(PD(kp=0.1), ("127.0.0.1", 9), 100.0, duration=0.1, max_losses=0)
    with pytest.raises(MPCTypeError, match="controller"):
        run_remote(object(), ("127.0.0.1", 9), 100.0, duration=0.1)


def test_a_controller_slower_than_ts_skips_to_the_newest_sample_instead_of_lagging():
    class Slow(PD):
        def step(self, y, w):
            threading.Event().wait(0.025)                   # 2.5 samples per step
            return super().step(y, w)

    with _server() as srv:
        tr = run_remote(Slow(kp=0.1), srv.address, _ref, duration=0.4, Ts=TS, key=KEY)
    rep = srv.report
    assert tr.t.size == 40 and tr.link.skipped == int(np.sum(tr.skipped)) > 0
    sent = tuple(tr.u[~tr.skipped])                 # late commands from an unchanged basis are applied
    assert _in_order(rep.applied, sent) and len(rep.applied) >= len(sent) // 2
    assert tr.deadline_misses >= tr.link.skipped
    # (that the commands answer recent samples, the bench ending a few samples past the
    # client's last one, depends on the host's load here: tests/link/test_udp_virtual.py)


def test_with_commands_lost_the_valve_keeps_the_slew_limit_and_the_history_is_what_it_got():
    """30 % of the commands and 10 % of the measurements lost (seeded proxy): the bench's
    applied sequence never moves by more than du_max, the echo is the bench's own log, and
    the controller's move history is the echoed (applied) commands."""
    ctl = _cdmc()
    with _server() as srv, _proxy(srv, Faults(loss=0.3), Faults(loss=0.1), seed=11) as prx:
        tr = run_remote(ctl, prx.address, _ref, duration=1.5, Ts=TS, key=KEY)
    rep, k0 = srv.report, tr.link.first_index
    c = BENCH_CONSTRAINTS
    _assert_valve_keeps_the_slew_limit(rep, c.du_max)
    complete = tr.t.size == 150                             # (else a host too loaded: a safe stop)
    assert complete or tr.link.safe_stop
    assert not complete or (tr.link.commands_not_applied > 10 and tr.link.echo_corrections > 10)
    j = np.flatnonzero(np.isfinite(tr.applied))
    j = j[~np.isin(k0 + j, rep.watchdog_at)]     # (the echo of a watchdog trip is the neutral to come)
    assert np.array_equal(tr.applied[j], rep.u[k0 + j - 1])             # the echo is the bench's log
    steps = np.flatnonzero(~tr.skipped)
    u_hist = ctl.u_prev - np.concatenate([[0.0], np.cumsum(ctl.du_past)])   # u of the last N + 1 steps
    checked = 0
    for i in range(1, min(ctl.N, steps.size - 1)):
        s = steps[-1 - i]                                   # the step i before the last one
        if steps[-i] == s + 1 and np.isfinite(tr.applied[s + 1]):
            # the echo after the step, or (a command the bench applied late, or whose echo was
            # lost: the correction comes one sample late, docs/hil.md) the one after that
            later = tr.applied[s + 2] if s + 2 < tr.t.size else np.nan
            assert min(abs(u_hist[i] - tr.applied[s + 1]), abs(u_hist[i] - later)) <= 1e-12
            checked += 1
    assert checked >= 10 or not complete                    # (a loaded host skips samples: fewer to check)


def test_the_udp_link_is_a_plant_that_run_closed_loop_drives():
    from mpc import Plant, run_closed_loop
    from mpc.loop.remote import UdpLink

    with _server(max_samples=400) as srv:
        link = UdpLink(srv.address, KEY, TS)
        try:
            assert isinstance(link, Plant) and link.Ts == TS
            traj = run_closed_loop(_cdmc(), link, _ref, duration=1.0)
        finally:
            link.reset()                       # BYE: the bench ends its run
            link.close()
    rep = srv.report
    assert rep.ended_by == "bye" and traj.t.size == 100
    # every command the loop sent was in force at the bench in order (lost ones are the guard's)
    ok = np.isfinite(traj.y)
    assert ok.sum() >= 90 and traj.y[-1] > 130.0     # it moved towards 160 mm
    assert np.all((traj.u >= 0.0) & (traj.u <= 10.0))
    assert np.max(np.abs(np.diff(np.r_[5.0, traj.u]))) <= 0.5 + 1e-9
    applied = np.asarray(rep.applied)
    assert applied.size >= 90 and np.all(np.isin(applied, traj.u))


def test_the_link_runner_takes_the_period_from_the_controller_and_refuses_another():
    slow = ConstrainedDMC(StepResponse(np.cumsum(np.ones(30)), Ts=0.02, integrating=True), p=10, m=3, lam=1.0,
                          constraints=BENCH_CONSTRAINTS)
    with pytest.raises(MPCValueError, match=r"controller\.Ts = 0\.02 s"):
        run_remote(slow, ("127.0.0.1", 9), 100.0, duration=0.1, Ts=0.01, key=KEY)
