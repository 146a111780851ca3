"""The UDP link in virtual time (:class:`link.udp.virtual.VirtualLink`) behind the real client
loop (:func:`mpc.loop.remote.run_link`): deterministic, and without faults or latency the same
closed loop as in process, sample for sample."""

from __future__ import annotations

import numpy as np
import pytest

from link.errors import LinkValueError
from link.udp.proxy import Faults
from link.udp.virtual import VirtualLink
from mpc import BENCH_CONSTRAINTS, PD, ConstrainedDMC, StepResponse, run_closed_loop
from mpc.loop.remote import run_link
from plant import CylinderParams, PneumaticCylinder

TS = 0.01
STANDARD = (Faults(loss=0.1, jitter_ms=3.0), Faults(loss=0.1, jitter_ms=3.0, nan=0.01))


def _ref(t):
    return 100.0 if t < 0.3 else 180.0


def _model():
    i = np.arange(1, 61)
    return StepResponse(np.cumsum(2.0 * (1.0 - 0.8 ** i)), Ts=TS, integrating=True)


def _cdmc():
    return ConstrainedDMC(_model(), p=20, m=5, lam=80.0, constraints=BENCH_CONSTRAINTS, u0=5.0)


def _bench():
    return PneumaticCylinder(CylinderParams(), x0=0.1)


def _run(make, duration=1.2, **kw):
    link = VirtualLink(_bench(), TS, **kw)
    tr = run_link(make(), link, _ref, duration, Ts=TS)
    return tr, link.report()


@pytest.mark.parametrize("make", [_cdmc, lambda: PD(kp=0.1, kd=0.002, u0=5.0, u_min=0.0, u_max=10.0, Ts=TS)])
def test_without_faults_or_latency_the_link_is_the_in_process_loop_exactly(make):
    tr, rep = _run(make)
    base = run_closed_loop(make(), _bench(), _ref, Ts=TS, duration=1.2)
    assert tr.t.size == base.t.size == 120
    assert np.array_equal(tr.y, base.y) and np.array_equal(tr.u, base.u)
    k0 = tr.link.first_index                                    # what the valve had, sample by sample
    assert np.array_equal(rep.u[k0:], base.u[:119])             # (the BYE ends the bench's run first)
    assert tr.link.substituted == 0 and tr.link.commands_not_applied == 0 and tr.deadline_misses == 0


def test_a_latency_is_what_separates_the_link_from_the_loop_in_process():
    base = run_closed_loop(_cdmc(), _bench(), _ref, Ts=TS, duration=1.2)
    tr, rep = _run(_cdmc, transport=0.002)              # each command acts 4 ms into its sample
    assert np.array_equal(tr.y[:31], base.y[:31])       # the same until the step (the command holds)
    assert np.max(np.abs(tr.y - base.y)) > 0.5
    assert np.all(tr.latency == 0.0)                    # a constant delay is in the client's schedule
    assert tr.link.substituted == 0 and rep.drops == {"duplicate": tr.t.size}   # every command twice, one applied


def test_the_same_seed_gives_the_same_run_and_another_seed_another():
    a, ra = _run(_cdmc, to_server=STANDARD[0], to_client=STANDARD[1], seed=4)
    b, rb = _run(_cdmc, to_server=STANDARD[0], to_client=STANDARD[1], seed=4)
    c, _ = _run(_cdmc, to_server=STANDARD[0], to_client=STANDARD[1], seed=5)
    assert np.array_equal(a.y, b.y) and np.array_equal(a.u, b.u) and np.array_equal(ra.u, rb.u)
    assert ra.drops == rb.drops and a.link.drops == b.link.drops
    assert not np.array_equal(a.u, c.u)


def test_copies_make_a_lost_command_rare_and_are_dropped_as_duplicates():
    """30 % of the packets lost: with one copy the bench holds the previous command on
    about 30 % of the samples; with two, on about 9 % (0.3²); the second copies are
    counted as ``duplicate`` by both ends, never applied twice."""
    lossy = dict(to_server=Faults(loss=0.3), to_client=Faults(loss=0.3), seed=2, duration=3.0)
    one, r1 = _run(_cdmc, copies=1, **lossy)
    two, r2 = _run(_cdmc, copies=2, **lossy)
    assert one.link.commands_not_applied > 2 * two.link.commands_not_applied
    assert one.link.substituted > 2 * two.link.substituted
    assert "duplicate" not in r1.drops and r2.drops["duplicate"] > 100 and two.link.drops["duplicate"] > 100
    for rep in (r1, r2):
        moves = np.abs(np.diff(rep.u))
        assert np.all(moves <= BENCH_CONSTRAINTS.du_max + 1e-9)          # the valve keeps the slew limit


@pytest.mark.parametrize("bad", [dict(compute=1.0), dict(transport=0.01), dict(transport=-1e-3), dict(copies=0), dict(copies=9),
                                 dict(Ts=0.0)])
def test_bad_settings_are_refused_by_name(bad):
    name = next(iter(bad))
    with pytest.raises(LinkValueError, match=name):
        VirtualLink(_bench(), **{"Ts": TS, **bad})


def test_a_controller_slower_than_ts_skips_to_the_newest_sample_and_the_bench_does_not_run_ahead():
    """2.5 samples of computing per command: the client skips to the newest measurement each
    time, and its commands answer recent samples (the bench ends a few samples past the
    client's last one; on the real link this depends on the host's load)."""
    tr, rep = _run(lambda: PD(kp=0.1, u0=5.0, u_min=0.0, u_max=10.0, Ts=TS), duration=0.4, compute=0.025)
    assert tr.t.size == 40
    steps = np.flatnonzero(~tr.skipped)
    assert set(np.diff(steps).tolist()) == {2, 3}      # a step every 2.5 samples, the others skipped
    assert tr.link.skipped == int(np.sum(tr.skipped)) == 40 - steps.size
    assert tr.deadline_misses >= tr.link.skipped
    assert len(rep.applied) == steps.size and rep.drops.get("basis", 0) == 0     # late, from an unchanged basis
    assert rep.samples <= tr.link.first_index + 40 + 3


OFFSET = 0.004


def test_with_an_actuation_offset_the_link_is_the_in_process_loop_with_that_offset_exactly():
    """Commands arrive 1-3 ms into their sample (transport and jitter both ways, nothing
    lost): with the bench's offset D = 4 ms each acts at exactly k·Ts + D, so the run equals
    ``run_closed_loop(actuation_offset=D)`` bit for bit, and the zero-offset run differs."""
    jitter = Faults(jitter_ms=1.0)
    tr, rep = _run(_cdmc, transport=0.0005, to_server=jitter, to_client=jitter, seed=3, actuation_offset=OFFSET)
    same = run_closed_loop(_cdmc(), _bench(), _ref, Ts=TS, duration=1.2, actuation_offset=OFFSET)
    plain = run_closed_loop(_cdmc(), _bench(), _ref, Ts=TS, duration=1.2)
    assert np.array_equal(tr.y, same.y) and np.array_equal(tr.u, same.u)
    k0 = tr.link.first_index
    assert np.array_equal(rep.u[k0:], same.u[:119])
    assert rep.late_actuations == 0 and rep.actuation_offset == OFFSET
    assert np.max(np.abs(tr.y - plain.y)) > 0.5
    jittered, _ = _run(_cdmc, transport=0.0005, to_server=jitter, to_client=jitter, seed=3)   # acting at arrival
    assert not np.array_equal(jittered.y, same.y)


def test_a_command_after_its_actuation_instant_is_late_counted_and_acts_at_arrival():
    """Round trips of 0-6 ms against D = 4 ms: some commands are late (counted), the others
    act at D; the valve still keeps the slew limit."""
    jitter = Faults(jitter_ms=3.0)
    tr, rep = _run(_cdmc, to_server=jitter, to_client=jitter, seed=1, copies=1, actuation_offset=OFFSET)
    assert 0 < rep.late_actuations < len(rep.applied) / 2
    assert np.all(np.abs(np.diff(rep.u)) <= BENCH_CONSTRAINTS.du_max + 1e-9)


@pytest.mark.parametrize("bad", [-0.001, 0.01, 0.00005, float("nan"), True, "4 ms"])
def test_a_bad_actuation_offset_is_refused_by_name(bad):
    with pytest.raises(LinkValueError, match="actuation_offset"):
        VirtualLink(_bench(), TS, actuation_offset=bad)
