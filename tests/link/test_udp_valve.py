"""The bench's application rule, driven sample by sample (no sockets, no clock)."""

from __future__ import annotations

import numpy as np
import pytest

from link.udp.protocol import Status
from link.udp.valve import CommandRule

DU = 0.5


def test_echo_says_neutral_and_held_until_a_command_takes_effect():
    r = CommandRule(5.0)
    assert r.tick() == (5.0, 0, Status.HELD | Status.NEUTRAL)
    assert r.offer(5.4, 5.0, index=1, sequence=7, sample=1) == 5.4
    assert r.tick() == (5.4, 7, Status.NONE)
    assert r.tick() == (5.4, 7, Status.HELD)
    r.to_neutral()
    assert r.tick() == (5.0, 0, Status.NEUTRAL)


@pytest.mark.parametrize("value, basis, index, reason", [
    (5.9, 5.0, 3, "basis"),          # computed against a command the valve does not have
    (5.9, 5.0, 2, "basis"),          # and late: counted once, as basis
])
def test_a_refused_command_changes_nothing_and_is_counted(value, basis, index, reason):
    r = CommandRule(5.0)
    r.offer(5.4, 5.0, index=3, sequence=1, sample=3)
    r.tick()
    assert r.offer(value, basis, index=index, sequence=2, sample=3) is None
    assert r.tick() == (5.4, 1, Status.HELD)
    assert dict(r.drops) == {reason: 1}


def test_a_late_command_whose_basis_is_still_in_force_is_applied_and_counted():
    r = CommandRule(5.0)
    r.offer(5.4, 5.0, index=3, sequence=1, sample=3)
    r.tick()
    assert r.offer(5.8, 5.4, index=3, sequence=2, sample=5) == 5.8
    assert r.late_applied == 1 and not r.drops
    assert r.offer(6.2, 5.4, index=4, sequence=3, sample=5) is None   # moved from the old value: refused


def test_a_safe_command_passes_whatever_its_basis_and_index():
    r = CommandRule(5.0, du_max=DU)
    r.offer(5.4, 5.0, index=1, sequence=1, sample=1)
    r.tick()
    assert r.offer(5.0, 9.0, index=0, sequence=2, sample=8, safe=True) == 5.0
    assert not r.drops


def test_the_optional_driver_clamp_limits_what_passes_against_the_last_sample():
    r = CommandRule(5.0, du_max=DU)
    assert r.offer(7.0, 5.0, index=1, sequence=1, sample=1) == 5.5
    assert r.slew_limited == 1
    r.tick()
    assert r.offer(5.8, 5.5, index=2, sequence=2, sample=2) == 5.8   # basis is the clipped value
    assert r.slew_limited == 1


def _lossy_link(seed, n=4000, loss=0.3, late=0.1):
    """A controller that keeps its moves within DU of what it believes is in force, over a
    link that loses commands and echoes and delivers some commands a sample late. Returns
    the command in force at each tick and the rule."""
    rng = np.random.default_rng(seed)
    r = CommandRule(5.0)
    belief, in_force, held_back = 5.0, [], None
    for k in range(1, n + 1):
        value, seq, _ = r.tick()                  # measurement k leaves with its echo
        in_force.append(value)
        if held_back is not None:                 # the command of k - 1, arriving now
            r.offer(*held_back, sample=k)
            held_back = None
        if rng.random() >= loss:                  # the echo arrives
            belief = value
        u = float(np.clip(belief + rng.uniform(-DU, DU), 0.0, 10.0))
        cmd = (u, belief, k, k)
        fate = rng.random()
        if fate < loss:
            pass                                  # the command is lost
        elif fate < loss + late:
            held_back = cmd
        else:
            r.offer(*cmd, sample=k)
        belief = u                                # the controller assumes it was applied
    return np.array(in_force), r


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_over_a_lossy_link_the_valve_never_moves_more_than_one_move(seed):
    u, r = _lossy_link(seed)
    assert np.max(np.abs(np.diff(u))) <= DU
    assert r.drops["basis"] > 100 and r.late_applied > 100     # refused and late commands were exercised
    assert np.count_nonzero(np.diff(u)) > 1000                          # and commands did pass


def test_without_the_rule_the_same_link_would_jump_by_two_moves():
    """The independent answer: applying every command that arrives (version 1) breaks the
    slew limit on the same seeded link, so the test above tests the rule, not the link."""
    rng = np.random.default_rng(0)
    belief, applied, jumps = 5.0, 5.0, 0
    for _ in range(4000):
        echo = applied
        if rng.random() >= 0.3:
            belief = echo
        u = float(np.clip(belief + rng.uniform(-DU, DU), 0.0, 10.0))
        if rng.random() >= 0.3:
            jumps += abs(u - applied) > DU
            applied = u
        belief = u
    assert jumps > 50


def test_one_command_per_sample_a_second_is_refused():
    r = CommandRule(5.0)
    r.offer(5.4, 5.0, index=1, sequence=1, sample=2)          # a late one takes effect first
    assert r.offer(5.8, 5.4, index=2, sequence=2, sample=2) is None
    assert dict(r.drops) == {"second_in_sample": 1} and r.late_applied == 1
    assert r.tick()[0] == 5.4
    assert r.offer(5.8, 5.4, index=3, sequence=3, sample=3) == 5.8    # the next sample moves on


@pytest.mark.parametrize("seed", [0, 1])
def test_with_continuations_every_change_the_valve_sees_stays_within_the_drivers_limit(seed):
    """A lossy, late link and ``missing="continue"``: values on time, continued at the
    actuation instant, replaced by late commands; every value the valve takes (within a
    sample too) lies within ``du_max`` of the one before it, and continuations happened."""
    rng = np.random.default_rng(seed)
    r = CommandRule(5.0, du_max=DU, u_range=(0.0, 10.0), missing="continue")
    belief, seen = 5.0, [5.0]
    for k in range(1, 3000):
        value, _, _ = r.tick()
        seen.append(value)
        if rng.random() >= 0.2:
            belief = value
        u = float(np.clip(belief + rng.uniform(-1.5 * DU, 1.5 * DU), 0.0, 10.0))   # asks beyond the limit
        fate = rng.random()
        if fate < 0.6:
            got = r.offer(u, belief, index=k, sequence=k, sample=k)          # on time
            seen.append(r.value if got is None else got)
        cont = r.stand_in()                                                   # the actuation instant
        if cont is not None:
            seen.append(cont)
        if 0.6 <= fate < 0.8:
            got = r.offer(u, belief, index=k, sequence=k, sample=k)          # late
            if got is not None:
                seen.append(got)
        belief = u
    assert np.max(np.abs(np.diff(seen))) <= DU + 1e-12
    assert r.continued > 200 and r.slew_limited > 200
