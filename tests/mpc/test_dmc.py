"""DMC (paper eqs 15-21): matrices, free response, recursion, tracking, clipping, validation."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from _mpc_linear_plant import integrating_plant, stable_plant

from mpc import DMC, MPCTypeError, MPCValueError, StepResponse
from mpc.controllers.dmc import free_response_increment, free_response_position


# ----------------------------------------------------------------------------- models
def random_stable(rng, N=30):
    a = rng.uniform(0.3, 0.9)
    b = rng.uniform(0.5, 2.0)
    g = b * (1 - a ** np.arange(1, N + 1)) + rng.normal(0, 0.01, N)
    g[-5:] = g[-5]            # settled at N
    return StepResponse(g, Ts=0.01, integrating=False)


def random_integrating(rng, N=30):
    a = rng.uniform(0.3, 0.9)
    h = rng.uniform(0.5, 3.0) * (1 - a ** np.arange(1, N + 1)) + rng.normal(0, 0.01, N)
    h[-5:] = h[-5]            # increments settled at N
    return StepResponse(np.cumsum(h), Ts=0.01, integrating=True)


def gfun(model, n):
    """g_n by the paper's convention: held beyond N (stable), ramp (integrating)."""
    return model.extended(n)[n - 1]


def hfun(model, n):
    return model.extended_increments(n)[n - 1]


# ----------------------------------------------------------------------------- eq 18, 21
@pytest.mark.parametrize("kind", ["stable", "integrating"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_dynamic_matrix_and_gain_match_eqs_18_and_21(kind, seed):
    rng = np.random.default_rng(seed)
    model = random_stable(rng) if kind == "stable" else random_integrating(rng)
    p, m, lam = int(rng.integers(5, 45)), 0, float(rng.uniform(0.1, 100))
    m = int(rng.integers(1, p + 1))
    dmc = DMC(model, p=p, m=m, lam=lam)
    G = np.zeros((p, m))
    for i in range(1, p + 1):
        for j in range(1, m + 1):
            if i >= j:
                G[i - 1, j - 1] = gfun(model, i - j + 1)
    np.testing.assert_allclose(dmc.G, G, rtol=0, atol=1e-12)
    K = np.linalg.inv(G.T @ G + lam * np.eye(m)) @ G.T
    np.testing.assert_allclose(dmc.K, K, rtol=1e-8, atol=1e-10)
    assert dmc.G.shape == (p, m) and dmc.K.shape == (m, p)
    with pytest.raises(ValueError, match="read-only"):
        dmc.G[0, 0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        dmc.K[0, 0] = 1.0


# ----------------------------------------------------------------------------- eq 15-16
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_free_response_of_stable_model_matches_eq_15(seed):
    rng = np.random.default_rng(seed)
    model = random_stable(rng)
    p, N = 25, model.N
    du = rng.normal(0, 1, N + 7)          # longer than N: the extra moves must not matter
    y = float(rng.normal(0, 10))
    want = np.array([y + sum((gfun(model, k + i) - gfun(model, i)) * du[i - 1] for i in range(1, N + 1))
                     for k in range(1, p + 1)])
    dmc = DMC(model, p=p, m=5, lam=1.0)
    np.testing.assert_allclose(dmc.free_response(y, du), want, atol=1e-10)
    np.testing.assert_allclose(free_response_position(model, y, du[:N], p), want, atol=1e-10)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_free_response_of_integrating_model_is_the_summed_increment_form(seed):
    rng = np.random.default_rng(seed)
    model = random_integrating(rng)
    p, N = 25, model.N
    du = rng.normal(0, 1, N)
    y, y_prev = 37.0, 35.5
    dy = y - y_prev
    want = []
    for k in range(1, p + 1):
        s = 0.0
        for j in range(1, k + 1):
            s += dy + sum((hfun(model, j + i) - hfun(model, i)) * du[i - 1] for i in range(1, N + 1))
        want.append(y + s)
    dmc = DMC(model, p=p, m=5, lam=1.0)
    np.testing.assert_allclose(dmc.free_response(y, du, y_prev=y_prev), want, atol=1e-9)
    # y_prev=None: the measured increment is taken equal to the model's own
    dy_model = float(model.increments @ du)
    np.testing.assert_allclose(
        dmc.free_response(y, du), free_response_increment(model, y, du, p, dy=dy_model), atol=1e-12
    )


def exact_fir_plant_history(model, T, rng):
    """Outputs of a plant whose step response is exactly ``model`` (held at g_N)."""
    du = rng.normal(0, 1, T)
    y = np.array([sum(gfun(model, t - s) * du[s] for s in range(t)) for t in range(T + 1)])
    return du, y


def test_position_and_increment_forms_agree_for_a_stable_model():
    rng = np.random.default_rng(4)
    model = random_stable(rng)
    du, y = exact_fir_plant_history(model, 80, rng)
    p = 20
    for t in (5, 31, 60, 80):
        past = du[:t][::-1]           # du(t-1), du(t-2), ...
        fp = free_response_position(model, y[t], past, p)
        fi = free_response_increment(model, y[t], past, p, dy=y[t] - y[t - 1])
        np.testing.assert_allclose(fp, fi, atol=1e-9)


def test_increment_form_predicts_an_integrating_plant_where_eq_15_does_not():
    rng = np.random.default_rng(5)
    model = random_integrating(rng, N=20)
    T, p = 60, 15
    du = np.concatenate([rng.normal(0, 1, T), np.zeros(p)])   # no moves after t = T
    y = np.array([sum(gfun(model, t - s) * du[s] for s in range(t)) for t in range(T + p + 1)])
    past = du[:T][::-1]
    truth = y[T + 1 : T + p + 1]
    dmc = DMC(model, p=p, m=3, lam=1.0)
    np.testing.assert_allclose(dmc.free_response(y[T], past, y_prev=y[T - 1]), truth, atol=1e-8)
    # eq 15 truncated at N drops the ramp of moves older than N
    wrong = free_response_position(model, y[T], past, p)
    assert np.max(np.abs(wrong - truth)) > 1e-3


# ----------------------------------------------------------------------------- recursion
@pytest.mark.parametrize("kind", ["stable", "integrating"])
def test_recursive_free_response_equals_eqs_15_16_over_a_long_random_run(kind):
    rng = np.random.default_rng(7)
    model = random_stable(rng) if kind == "stable" else random_integrating(rng)
    dmc = DMC(model, p=20, m=8, lam=3.0, u0=5.0, u_min=0.0, u_max=10.0, N=40)
    y_prev = None
    worst = 0.0
    for t in range(3000):
        y = float(rng.normal(100, 50))
        f_rec = dmc._predict_free(y)
        f_ref = dmc.free_response(y, dmc.du_past, y_prev=y_prev)
        worst = max(worst, float(np.max(np.abs(f_rec - f_ref))))
        dmc.step(y, float(rng.uniform(0, 300)))
        y_prev = y
    assert worst < 1e-9


class _HooksDMC(DMC):
    """DMC forced through the four hooks of DMC.step (an override disables the fused path)."""

    def _choose_move(self, f, w):
        return super()._choose_move(f, w)


@pytest.mark.parametrize("kind", ["stable", "integrating"])
@pytest.mark.parametrize("preview", [False, True])
def test_fused_step_gives_the_same_commands_as_the_hooks(kind, preview):
    rng = np.random.default_rng(17)
    model = random_stable(rng) if kind == "stable" else random_integrating(rng)
    args = dict(p=12, m=5, lam=0.7, u0=5.0, u_min=0.0, u_max=10.0, N=25)
    fused, hooks = DMC(model, **args), _HooksDMC(model, **args)
    assert fused._fused and not hooks._fused
    saturated = 0
    for _ in range(1500):
        y = float(rng.normal(100, 40))
        w = rng.uniform(0, 300, 12) if preview else float(rng.uniform(0, 300))
        u_f, u_h = fused.step(y, w), hooks.step(y, w)
        assert u_f == pytest.approx(u_h, abs=1e-9)
        saturated += u_f in (0.0, 10.0)
        np.testing.assert_allclose(fused.du_past, hooks.du_past, atol=1e-9)
    np.testing.assert_allclose(fused._predict_free(1.0), hooks._predict_free(1.0), atol=1e-9)
    assert saturated > 50


def test_step_applies_the_first_move_of_eq_21():
    rng = np.random.default_rng(8)
    model = random_stable(rng)
    dmc = DMC(model, p=15, m=4, lam=2.0, u0=1.0)
    for _ in range(5):
        dmc.step(float(rng.normal()), 1.0)
    y, w = 0.3, rng.normal(0, 1, 15)
    f = dmc.free_response(y, dmc.du_past)
    u_before = dmc.u_prev
    u = dmc.step(y, w)
    full = np.linalg.solve(dmc.G.T @ dmc.G + 2.0 * np.eye(4), dmc.G.T @ (w - f))
    assert u == pytest.approx(u_before + full[0], abs=1e-12)
    assert dmc.du_past[0] == pytest.approx(full[0], abs=1e-12)


# ----------------------------------------------------------------------------- tracking
def run(dmc, plant, w, steps, disturb=None):
    y = plant.measure()
    ys, us = [], []
    for k in range(steps):
        if disturb is not None:
            disturb(k, plant)
        u = dmc.step(y, w)
        y = plant.step(u, 0.01)
        ys.append(y)
        us.append(u)
    return np.array(ys), np.array(us)


def test_offset_free_tracking_on_an_exact_stable_plant_with_output_disturbance():
    plant = stable_plant()
    dmc = DMC(plant.model(N=60), p=20, m=5, lam=0.5)

    def disturb(k, pl):
        if k == 150:
            pl.d_out = 0.7

    ys, _ = run(dmc, plant, 1.5, 400, disturb)
    assert abs(ys[149] - 1.5) < 1e-6
    assert abs(ys[-1] - 1.5) < 1e-6


def test_offset_free_tracking_on_an_exact_integrating_plant_with_input_offset():
    plant = integrating_plant(u_ref=5.0, y0=100.0)
    dmc = DMC(plant.model(N=60), p=20, m=20, lam=80.0, u0=5.0, u_min=0.0, u_max=10.0)

    def disturb(k, pl):
        if k == 300:
            pl.d_in = 0.4          # like a valve offset: a constant input disturbance

    ys, us = run(dmc, plant, 250.0, 900, disturb)
    assert abs(ys[299] - 250.0) < 1e-3
    assert abs(ys[-1] - 250.0) < 1e-3
    assert abs(us[-1] - (5.0 - 0.4)) < 1e-3       # the controller found the offset


# ----------------------------------------------------------------------------- clipping
def test_clipping_keeps_the_command_in_range_and_records_the_applied_move():
    plant = integrating_plant(u_ref=5.0, y0=100.0)
    dmc = DMC(plant.model(N=60), p=20, m=5, lam=1.0, u0=5.0, u_min=4.0, u_max=6.0, N=60)
    y = plant.measure()
    saturated = 0
    for k in range(400):
        w = 400.0 if k < 200 else 100.0
        f_expected = dmc.free_response(y, dmc.du_past, dmc.y_prev)
        np.testing.assert_allclose(dmc._predict_free(y), f_expected, atol=1e-9)
        u_before = dmc.u_prev
        u = dmc.step(y, w)
        assert 4.0 <= u <= 6.0
        assert dmc.du_past[0] == u - u_before           # the applied move, not the wanted one
        saturated += u in (4.0, 6.0)
        if k == 200:
            # no wind-up: the setpoint reversal takes the command off the upper limit at once
            assert u < 6.0
        y = plant.step(u, 0.01)
    assert saturated > 50


def test_no_windup_means_saturated_controller_acts_like_one_fed_the_applied_moves():
    rng = np.random.default_rng(9)
    model = random_integrating(rng)
    clipped = DMC(model, p=10, m=3, lam=0.1, u0=0.0, u_min=-0.2, u_max=0.2)
    for _ in range(30):
        clipped.step(float(rng.normal(0, 5)), 50.0)
    # the state is a pure function of the applied moves and measurements
    twin = DMC(model, p=10, m=3, lam=0.1, u0=0.0)
    np.testing.assert_allclose(
        clipped._predict_free(1.0), twin.free_response(1.0, clipped.du_past, clipped.y_prev), atol=1e-9
    )
    assert clipped.u_prev == pytest.approx(float(np.sum(clipped.du_past)), abs=1e-12)


# ----------------------------------------------------------------------------- state, reset
def test_non_finite_measurement_raises_and_leaves_state_unchanged():
    model = random_integrating(np.random.default_rng(1))
    dmc = DMC(model, p=10, m=3, lam=1.0, u0=5.0, u_min=0, u_max=10)
    dmc.step(1.0, 2.0)
    snap = (dmc.u_prev, dmc.du_past, dmc.y_prev, dmc._M.copy())
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(ValueError, match=r"\by\b"):
            dmc.step(bad, 2.0)
    for w in ([1.0, 2.0], math.nan, np.full(10, np.inf)):
        with pytest.raises(ValueError, match=r"\bw\b"):
            dmc.step(1.0, w)
    assert dmc.u_prev == snap[0] and dmc.y_prev == snap[2]
    np.testing.assert_array_equal(dmc.du_past, snap[1])
    np.testing.assert_array_equal(dmc._M, snap[3])


def test_reset_forgets_history_and_du_past_is_a_copy():
    model = random_stable(np.random.default_rng(2))
    dmc = DMC(model, p=10, m=3, lam=1.0, u0=2.0)
    first = dmc.step(0.0, 1.0)
    dmc.du_past[0] = 123.0
    assert dmc.du_past[0] != 123.0
    dmc.step(0.2, 1.0)
    dmc.reset()
    assert dmc.u_prev == 2.0 and dmc.y_prev is None and not np.any(dmc.du_past)
    assert dmc.step(0.0, 1.0) == first
    dmc.reset(u0=3.0)
    assert dmc.u_prev == 3.0


def test_setpoint_vector_accepts_scalar_and_length_p():
    model = random_stable(np.random.default_rng(3))
    dmc = DMC(model, p=6, m=2, lam=1.0)
    np.testing.assert_array_equal(dmc._setpoint_vector(2), np.full(6, 2.0))
    np.testing.assert_array_equal(dmc._setpoint_vector(np.float64(2.5)), np.full(6, 2.5))
    np.testing.assert_array_equal(dmc._setpoint_vector(np.arange(6)), np.arange(6.0))


# ----------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        (dict(p=0), MPCValueError, "p"),
        (dict(p=2.5), MPCTypeError, "p"),
        (dict(m=0), MPCValueError, "m"),
        (dict(m=11), MPCValueError, "m"),
        (dict(lam=-1.0), MPCValueError, "lam"),
        (dict(lam=math.nan), MPCValueError, "lam"),
        (dict(lam=math.inf), MPCValueError, "lam"),
        (dict(lam="80"), MPCTypeError, "lam"),
        (dict(u_min=5.0, u_max=5.0), MPCValueError, "u_min"),
        (dict(u_min=6.0, u_max=5.0), MPCValueError, "u_min"),
        (dict(u_min=math.nan), MPCValueError, "u_min"),
        (dict(u0=math.nan), MPCValueError, "u0"),
        (dict(u0=11.0, u_min=0.0, u_max=10.0), MPCValueError, "u0"),
        (dict(N=0), MPCValueError, "N"),
    ],
)
def test_invalid_arguments_raise_clear_errors(kwargs, exc, match):
    model = random_stable(np.random.default_rng(0))
    args = dict(model=model, p=10, m=3, lam=1.0) | kwargs
    with pytest.raises(exc, match=rf"\b{re.escape(match)}\b"):
        DMC(**args)


def test_model_must_be_a_step_response():
    with pytest.raises(MPCTypeError, match=r"\bmodel\b"):
        DMC([1.0, 2.0], p=3, m=1, lam=1.0)


def test_lam_zero_with_singular_gtg_is_a_clear_error():
    model = StepResponse([0.0, 0.0, 1.0, 2.0, 3.0], integrating=True)   # two samples of dead time
    with pytest.raises(MPCValueError, match=r"\bsingular\b"):
        DMC(model, p=4, m=4, lam=0.0)
    DMC(model, p=4, m=2, lam=0.0)        # full column rank: fine
    DMC(model, p=4, m=4, lam=1.0)        # λ > 0 regularises


def test_free_response_rejects_bad_history():
    dmc = DMC(random_stable(np.random.default_rng(0)), p=5, m=2, lam=1.0)
    with pytest.raises(MPCValueError, match=r"\bdu_past\b"):
        dmc.free_response(0.0, np.zeros((2, 2)))
    with pytest.raises(MPCValueError, match=r"\bdu_past\b"):
        dmc.free_response(0.0, [np.nan])
    with pytest.raises(MPCValueError, match=r"\by\b"):
        dmc.free_response(np.inf, [0.0])
