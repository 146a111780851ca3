"""Constraints: validation, defaults and the projection of a move onto the hard limits."""

import math
import re

import pytest

from mpc import BENCH_CONSTRAINTS, Constraints
from mpc.errors import MPCTypeError, MPCValueError


def test_defaults_are_unbounded_and_soft():
    c = Constraints()
    assert not (c.has_u_limits or c.has_du_limits or c.has_y_limits)
    assert c.soft_output and c.slack_l1 > 0 and c.slack_l2 >= 0
    assert c.du_min == -math.inf


def test_du_min_defaults_to_minus_du_max():
    assert Constraints(du_max=0.3).du_min == -0.3
    assert Constraints(du_max=0.3, du_min=-0.1).du_min == -0.1


def test_bench_constraints_match_plant_parameters():
    c = BENCH_CONSTRAINTS
    assert (c.u_min, c.u_max, c.du_max, c.y_min, c.y_max) == (0.0, 10.0, 0.5, 0.0, 500.0)


@pytest.mark.parametrize(
    "kwargs, word",
    [
        (dict(u_min=5.0, u_max=5.0), "u_min"),
        (dict(u_min=6.0, u_max=5.0), "u_min"),
        (dict(du_max=0.0), "du_max"),
        (dict(du_max=-1.0), "du_max"),
        (dict(du_max=1.0, du_min=0.5), "du_min"),
        (dict(y_min=10.0, y_max=0.0), "y_min"),
        (dict(u_max=math.nan), "u_max"),
        (dict(y_min=math.inf), "y_min"),
        (dict(slack_l1=0.0), "slack_l1"),
        (dict(slack_l2=-1.0), "slack_l2"),
        (dict(soft_output=1), "soft_output"),
    ],
)
def test_invalid_limits_raise_naming_the_argument(kwargs, word):
    with pytest.raises(MPCValueError, match=rf"\b{re.escape(word)}\b"):
        Constraints(**kwargs)


def test_non_numeric_limit_raises_type_error():
    with pytest.raises(MPCTypeError, match=r"\bu_max\b"):
        Constraints(u_max="10")


def test_clip_move_applies_slew_then_command_range():
    c = Constraints(u_min=0.0, u_max=10.0, du_max=0.5)
    assert c.clip_move(2.0, 5.0) == pytest.approx(0.5)
    assert c.clip_move(-2.0, 5.0) == pytest.approx(-0.5)
    assert c.clip_move(0.4, 9.8) == pytest.approx(0.2)
    assert c.clip_move(-0.4, 0.1) == pytest.approx(-0.1)
    assert c.clip_move(0.1, 5.0) == pytest.approx(0.1)


def test_clip_move_command_range_wins_when_u_prev_is_outside():
    c = Constraints(u_min=0.0, u_max=10.0, du_max=0.5)
    assert 12.0 + c.clip_move(0.0, 12.0) == pytest.approx(10.0)


def test_penalty_weights_have_no_effect_and_say_so():
    with pytest.warns(DeprecationWarning, match=r"slack_l1 and slack_l2 have no effect"):
        Constraints(y_max=100.0, slack_l1=5.0)
