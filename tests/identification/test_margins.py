"""Speed-dependent stroke margins (issue 10): the errors are those of the controller's own
predictor (checked against mpc.DMC's free response plus the dynamic matrix), the tables
follow the direction filter and the monotone fill, and bad input is refused."""

import numpy as np
import pytest

from ident_helpers import A_INT, B_INC, LinearPlant
from identification import IOData, PolynomialModel, SpeedMargins, predictor_errors, speed_margins
from mpc import DMC

Ts = 0.01


def integrating_model():
    return PolynomialModel(a=A_INT, b=B_INC, nk=1, Ts=Ts, integrating_factor=True, u_offset=5.0)


def record(n=900, seed=0, plant=None):
    rng = np.random.default_rng(seed)
    levels = rng.uniform(-2.5, 2.5, n // 30 + 1)
    levels[::2] = 0.0                                   # every other segment at rest
    u = 5.0 + np.repeat(levels, 30)[:n]
    plant = plant or LinearPlant(A_INT, B_INC)
    ys = [250.0]
    for uk in u[:-1]:
        ys.append(plant.step(uk, Ts))
    return IOData(u=u, y=np.asarray(ys), Ts=Ts)


def test_the_errors_are_those_of_the_dmc_predictor_free_response_plus_dynamic_matrix():
    # plant = model with a 0.3 mm/sample slope and a bias: the increment form holds the
    # slope, so its errors come only from the model difference, computed independently
    model = integrating_model()
    d = record()
    y = d.y + 0.3 * np.arange(d.n) + 2.0
    d = IOData(u=d.u, y=y, Ts=Ts)
    H = 12
    e, disp, v = predictor_errors(model, d, H)
    sr = model.step_response(300)
    ctl = DMC(sr, p=H, m=H, lam=1.0, N=300)
    du = np.diff(d.u, prepend=5.0)
    for t in (350, 500, 777):
        past = du[t - 1::-1][:300]                      # du(t-1), du(t-2), ...
        f = ctl.free_response(y[t], past, y_prev=y[t - 1])
        pred = f + ctl.G @ du[t:t + H]                 # the plan = the record's future moves
        assert np.allclose(y[t + 1:t + 1 + H] - pred, e[:, t - 1], atol=1e-6)
        assert np.allclose(pred - y[t], disp[:, t - 1], atol=1e-6)
        assert v[t - 1] == pytest.approx(y[t] - y[t - 1])
    assert np.max(np.abs(e)) < 1e-6                     # slope and bias are held exactly


def test_a_perfect_model_gets_zero_margins_and_a_faster_plant_relative_overruns_both_ways():
    model = integrating_model()
    d = record(seed=1)
    sm = speed_margins(model, d, 15)
    assert sm.largest() < 1e-6 and max(sm.upper_gain.max(), sm.lower_gain.max()) < 1e-6
    # the plant runs 10 % further than the model on every move: the error has the sign of
    # the motion, so moving up fills the upper table, moving down the lower one
    faster = LinearPlant(A_INT, 1.1 * B_INC)
    d2 = record(seed=1, plant=faster)
    sm2 = speed_margins(model, d2, 15, edges=(0.05, 1.0, 3.0))
    nb = sm2.edges.size
    up_fast, lo_fast = sm2.upper_gain[2 * nb, -1], sm2.lower_gain[0, -1]
    assert 0.05 < up_fast and 0.05 < lo_fast             # ~10 % further than predicted


def test_tables_are_monotone_in_k_and_in_the_speed_towards_their_side_and_thin_bins_take_the_slower_value():
    model = integrating_model()
    d = record(seed=2, plant=LinearPlant(A_INT, 1.2 * B_INC))
    sm = speed_margins(model, d, 10, edges=(0.05, 1.0, 3.0, 50.0), min_samples=20)
    nb = sm.edges.size
    for t in (sm.upper, sm.lower):
        assert np.all(np.diff(t, axis=1) >= 0)
    for up, lo in ((sm.upper, sm.lower), (sm.upper_gain, sm.lower_gain)):
        assert np.all(np.diff(up[nb:], axis=0) >= 0)     # rest -> fastest up
        assert np.all(np.diff(lo[nb::-1], axis=0) >= 0)  # rest -> fastest down
    assert sm.samples[-1] == 0                           # nothing faster than 50 mm/sample
    assert np.array_equal(sm.upper[-1], sm.upper[-2])    # takes its slower neighbour
    assert np.array_equal(sm.upper_gain[-1], sm.upper_gain[-2])


def test_lookup_by_signed_speed_with_nan_at_rest_and_horizon_extension():
    up = np.arange(15.0).reshape(5, 3)
    sm = SpeedMargins(edges=np.array([0.1, 2.0]), upper=up, lower=up + 100, upper_gain=up / 10,
                      lower_gain=np.zeros((5, 3)), quantile=0.9, samples=np.ones(5))
    assert [sm.bin(s) for s in (-5.0, -1.0, -0.05, 0.0, float("nan"), 0.05, 0.1, 1.9, 2.0, 9.0)] == \
        [0, 1, 2, 2, 2, 2, 3, 3, 4, 4]
    u, l = sm.at(1.0)
    assert np.array_equal(u, up[3]) and np.array_equal(l, up[3] + 100)
    u5, _ = sm.at(1.0, p=5)
    assert np.array_equal(u5, [9.0, 10.0, 11.0, 11.0, 11.0])
    u2, _ = sm.at(-9.0, p=2)
    assert np.array_equal(u2, [0.0, 1.0])
    cu, cl = sm.gains(1.0)
    assert np.array_equal(cu, up[3] / 10) and np.array_equal(cl, np.zeros(3))


def test_margin_is_the_offset_near_a_limit_and_the_relative_overrun_of_the_distance_far_from_it():
    one = np.ones((3, 2))
    sm = SpeedMargins(edges=np.array([1.0]), upper=2 * one, lower=3 * one, upper_gain=0.25 * one,
                      lower_gain=np.zeros((3, 2)), quantile=0.99, samples=np.ones(3))
    # y + (1 + c)·D <= y_max  <=>  D <= (y_max - y)/(1 + c): the margin is c/(1+c)·(y_max - y) = 0.2·d
    up, lo = sm.margins(0.0, 100.0, 0.0, 200.0)
    assert np.allclose(up, 20.0) and np.allclose(lo, 3.0)
    up, _ = sm.margins(0.0, 195.0, 0.0, 200.0)
    assert np.allclose(up, 2.0)                          # near the limit: the offset
    up, _ = sm.margins(0.0, 250.0, 0.0, 200.0)
    assert np.allclose(up, 2.0)                          # beyond it: distance 0
    up, lo = sm.margins(0.0, 100.0, -np.inf, np.inf)
    assert np.allclose(up, 2.0) and np.allclose(lo, 3.0)


@pytest.mark.parametrize("kwargs, match", [
    (dict(edges=np.array([0.0, 1.0])), "edges"),
    (dict(edges=np.array([2.0, 1.0])), "edges"),
    (dict(upper=np.zeros((4, 3))), "upper must have shape"),
    (dict(lower=-np.ones((5, 3))), "lower must hold finite values"),
    (dict(upper_gain=np.full((5, 3), np.nan)), "upper_gain must hold finite values"),
    (dict(lower=np.zeros((5, 2))), "same shape"),
])
def test_bad_tables_are_refused_naming_the_field(kwargs, match):
    z = np.zeros((5, 3))
    args = dict(edges=np.array([0.1, 2.0]), upper=z, lower=z, upper_gain=z, lower_gain=z, quantile=0.9,
                samples=np.ones(5))
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        SpeedMargins(**args)


def test_bad_fit_arguments_are_refused():
    model = integrating_model()
    d = record(n=300)
    with pytest.raises(ValueError, match="quantile"):
        speed_margins(model, d, 10, quantile=0.0)
    with pytest.raises(ValueError, match="records must hold"):
        speed_margins(model, [], 10)
    with pytest.raises(ValueError, match="horizon must be at most"):
        speed_margins(model, d, 299)
    with pytest.raises(TypeError, match="data must be an IOData"):
        speed_margins(model, [d.u], 10)
    moving = IOData(u=np.full(300, 8.0), y=np.arange(300.0) * 3, Ts=Ts)
    with pytest.raises(ValueError, match="at rest"):
        speed_margins(model, moving, 10)
    with pytest.raises(ValueError, match="small_mm"):
        speed_margins(model, d, 10, small_mm=0.0)


def test_columns_keep_only_the_steps_asked_for_and_hold_the_last_beyond_the_horizon():
    up = np.arange(15.0).reshape(5, 3)
    sm = SpeedMargins(edges=np.array([0.1, 2.0]), upper=up, lower=up + 1, upper_gain=up / 100,
                      lower_gain=up / 50, quantile=0.9, samples=np.ones(5))
    cols = sm.columns([1, 2, 7])
    assert cols.horizon == 3 and np.array_equal(cols.upper[:, 0], up[:, 1])
    assert np.array_equal(cols.upper[:, 2], up[:, 2])                # step 7: the last column
    a, b = cols.margins(1.0, 50.0, 0.0, 100.0)
    c, d = sm.margins(1.0, 50.0, 0.0, 100.0, p=8)
    assert np.allclose(a, c[[1, 2, 7]]) and np.allclose(b, d[[1, 2, 7]])
    with pytest.raises(ValueError, match="steps"):
        sm.columns([])
