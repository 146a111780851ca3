"""Constraints: validation, defaults and the projection of a move onto the hard limits."""

import math
import re
import warnings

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
        (dict(y_min=5.0, y_max=5.0), "y_min"),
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


NAMES = ["u_min", "u_max", "du_max", "du_min", "y_min", "y_max", "slack_l1", "slack_l2"]


@pytest.mark.parametrize("name", NAMES)
def test_every_limit_that_is_not_a_number_raises_naming_it(name):
    with pytest.raises(MPCTypeError, match=rf"^{name} must be a real number"):
        Constraints(**{name: "1"})
    with pytest.raises(MPCValueError, match=rf"^{name} must be"):
        Constraints(**{name: math.nan})


@pytest.mark.parametrize("kwargs, word", [
    (dict(du_min=0.0), "du_min"), (dict(du_max=1.0, du_min=math.nan), "du_min"),
    (dict(slack_l1=-1.0), "slack_l1"), (dict(slack_l1=math.inf), "slack_l1"),
    (dict(slack_l2=math.inf), "slack_l2"), (dict(u_max=-math.inf), "u_min"), (dict(y_max=-math.inf), "y_min"),
])
def test_limits_at_the_edge_of_their_range_raise_naming_the_argument(kwargs, word):
    with pytest.raises(MPCValueError, match=rf"^{word}\b"):
        Constraints(**kwargs)


def test_edge_values_that_are_allowed():
    with pytest.warns(DeprecationWarning):                                # >= 0 is allowed, not the default
        assert Constraints(slack_l2=0.0).slack_l2 == 0.0
    with pytest.warns(DeprecationWarning):                                # any weight > 0
        assert Constraints(slack_l1=0.5).slack_l1 == 0.5
    c = Constraints(du_max=math.inf, du_min=-0.1)
    assert c.du_min == -0.1 and c.du_max == math.inf


def test_limits_are_stored_as_floats():
    c = Constraints(u_min=0, u_max=10, du_max=1, du_min=-2, y_min=0, y_max=500, slack_l1=10000, slack_l2=1)
    for name in NAMES:
        assert type(getattr(c, name)) is float, name
    assert (c.u_min, c.u_max, c.du_max, c.du_min, c.y_min, c.y_max) == (0.0, 10.0, 1.0, -2.0, 0.0, 500.0)


@pytest.mark.parametrize("kwargs, has", [
    (dict(u_min=0.0), "u"), (dict(u_max=10.0), "u"),
    (dict(du_max=0.5), "du"), (dict(du_min=-0.5), "du"),
    (dict(y_min=0.0), "y"), (dict(y_max=500.0), "y"),
])
def test_one_finite_side_is_a_limit(kwargs, has):
    c = Constraints(**kwargs)
    assert (c.has_u_limits, c.has_du_limits, c.has_y_limits) == (has == "u", has == "du", has == "y")


def test_only_a_non_default_penalty_weight_warns():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Constraints(y_max=100.0, slack_l1=1e4, slack_l2=1.0)
    with pytest.warns(DeprecationWarning, match=r"slack_l1 and slack_l2 have no effect"):
        Constraints(y_max=100.0, slack_l2=2.0)
