"""RecursiveARX: recovers known linear systems (integrating and stable, with and without
noise), tracks a parameter change, keeps its safeguards (dead zones, covariance bound,
projection) and does not drift on long constant stretches."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from identification import (IdentificationTypeError, IdentificationValueError, RecursiveARX, RLSSettings,
                            StepResponse, arx_from_step_response)

from ident_helpers import A_STABLE, A_STAR, B_INC, B_STABLE

FREE = RLSSettings(p0=1e6, p_max=1e8, stick_tol=0.0, e_dead=0.0, du_dead=0.0)   # plain RLS


def _record(a_star, b, n=4000, seed=0, eq_noise=0.0, integrating=True, u_rest=0.0):
    """u (around 5 V, PRBS), y of ``A* z = q^-1 B (u - 5 + u_rest)`` with ARX noise."""
    rng = np.random.default_rng(seed)
    u = 5.0 + np.repeat(rng.choice([-1.0, 1.0], n // 8 + 1), 8)[:n]
    e = eq_noise * rng.standard_normal(n)
    z = lfilter(np.r_[0.0, b], a_star, u - 5.0 + u_rest) + lfilter([1.0], a_star, e)
    return u, (100.0 + np.cumsum(z) if integrating else 20.0 + z)


def _bench_like(sign, N=80):
    return StepResponse.from_tf(np.r_[sign * B_INC, 0.0], np.convolve(A_STAR, [1, -1]), N=N)


def _fit(u, y, est):
    for uk, yk in zip(u, y):
        est.update(uk, yk)
    return est


@pytest.mark.parametrize("noise", [0.0, 0.01])
def test_recovers_an_integrating_system(noise):
    u, y = _record(A_STAR, B_INC, eq_noise=noise, u_rest=0.1)
    est = _fit(u, y, RecursiveARX(2, 2, 1, forgetting=1.0, settings=FREE, u_offset=5.0))
    tol = 1e-6 if noise == 0.0 else 0.02
    np.testing.assert_allclose(est.a_star, A_STAR, atol=tol)
    np.testing.assert_allclose(est.b, B_INC, atol=tol)
    assert est.model.integrating and est.model.a.size == 4          # exact factor (1 - q^-1)
    assert est.model.u_offset == pytest.approx(5.0 - 0.1, abs=10 * tol)   # where the plant rests
    g_true = StepResponse.from_tf(np.r_[B_INC, 0.0], np.convolve(A_STAR, [1, -1]), N=60).g
    np.testing.assert_allclose(est.step_response(60).g, g_true, rtol=0.0, atol=max(50 * tol, 1e-5) * 60)


@pytest.mark.parametrize("noise", [0.0, 0.05])
def test_recovers_a_stable_system(noise):
    u, y = _record(A_STABLE, B_STABLE, eq_noise=noise, integrating=False)
    est = _fit(u, y, RecursiveARX(2, 2, 1, forgetting=1.0, settings=FREE, integrating=False,
                                  u_offset=5.0, y_offset=20.0))
    tol = 1e-6 if noise == 0.0 else 0.03
    np.testing.assert_allclose(est.a_star, A_STABLE, atol=tol)
    np.testing.assert_allclose(est.b, B_STABLE, atol=tol)
    assert est.gain == pytest.approx(B_STABLE.sum() / A_STABLE.sum(), rel=20 * tol)
    assert not est.model.integrating


def test_tracks_a_change_of_parameters():
    b2 = 0.4 * B_INC
    u1, y1 = _record(A_STAR, B_INC, n=3000, seed=1)
    u2, y2 = _record(A_STAR, b2, n=3000, seed=2)
    est = RecursiveARX(2, 2, 1, forgetting=0.99, settings=RLSSettings(p0=10.0, p_max=1e3, stick_tol=0.0),
                       u_offset=5.0)
    _fit(u1, y1, est)
    assert est.gain == pytest.approx(2.0, rel=0.02)
    _fit(u2, y2 - y2[0] + y1[-1], est)
    assert est.gain == pytest.approx(0.8, rel=0.05)


def test_no_drift_on_a_long_constant_stretch():
    """Setpoint held: the command dithers by less than the dead zone, the scale quantises;
    nothing is learnt, nothing winds up."""
    u, y = _record(A_STAR, B_INC, n=1000, seed=3)
    est = _fit(u, y, RecursiveARX(2, 2, 1, forgetting=0.98, u_offset=5.0))
    rng = np.random.default_rng(4)
    level = round(float(y[-1]), 3)

    def hold(n):
        for k in range(n):
            est.update(5.0 + 0.01 * np.sin(0.1 * k), round(level + 0.001 * rng.standard_normal(), 3))

    hold(100)      # the excitation window forgets the PRBS
    theta, P = est.theta.copy(), est.P.copy()
    hold(20000)
    np.testing.assert_array_equal(est.theta, theta)
    np.testing.assert_array_equal(est.P, P)
    assert est.skipped["excitation"] >= 20000


def test_no_update_while_the_piston_sticks():
    est = RecursiveARX(1, 2, 1, u_offset=5.0)
    theta = est.theta.copy()
    for k in range(500):   # the command moves a lot, the output does not
        est.update(5.0 + 0.6 * np.sign(np.sin(0.2 * k)), 120.0)
    np.testing.assert_array_equal(est.theta, theta)
    assert est.skipped["stick"] > 400 and est.n_updates == 0


def test_covariance_is_bounded_under_forgetting():
    s = RLSSettings(forgetting=0.9, p0=1.0, p_max=50.0, stick_tol=0.0, e_dead=0.0)
    u, y = _record(A_STAR, B_INC, n=2000, seed=5, eq_noise=0.01)
    est = RecursiveARX(2, 2, 1, settings=s, u_offset=5.0)
    for uk, yk in zip(u, y):
        est.update(uk, yk)
        assert np.trace(est.P) <= 50.0 * (1 + 1e-12)
    assert np.all(np.linalg.eigvalsh(est.P) > 0.0)


def test_projection_keeps_a_positive_gain_and_stable_poles():
    """Data of a plant with a negative gain: the estimate may not follow it there."""
    u, y = _record(A_STAR, -B_INC, n=2000, seed=6)
    est = _fit(u, y, RecursiveARX(2, 2, 1, settings=RLSSettings(p0=10.0, stick_tol=0.0), u_offset=5.0,
                                  initial=arx_from_step_response(_bench_like(1.0), 2, 2, 1)))
    assert est.gain >= est.settings.min_gain
    assert np.max(np.abs(np.roots(est.a_star))) <= est.settings.max_pole + 1e-12
    assert est.shortened + est.skipped["projection"] > 0


def test_arx_from_step_response_reproduces_it():
    sr = _bench_like(1.0)
    model = arx_from_step_response(sr, 2, 2, 1)
    np.testing.assert_allclose(model.step_response(80).g, sr.g, rtol=1e-6)
    est = RecursiveARX(2, 2, 1, initial=model)
    np.testing.assert_allclose(est.step_response(80).g, sr.g, rtol=1e-6)


@pytest.mark.parametrize("kwargs, match", [
    (dict(na=-1, nb=2), "na"), (dict(na=1, nb=0), "nb"), (dict(na=1, nb=2, nk=0), "nk"),
    (dict(na=1, nb=2, forgetting=1.5), "forgetting"), (dict(na=1, nb=2, Ts=0.0), "Ts"),
])
def test_bad_arguments_are_refused(kwargs, match):
    with pytest.raises(IdentificationValueError, match=match):
        RecursiveARX(**kwargs)


def test_bad_settings_and_samples_are_refused_without_change():
    with pytest.raises(IdentificationValueError, match="max_pole"):
        RLSSettings(max_pole=1.0)
    with pytest.raises(IdentificationTypeError, match="settings"):
        RecursiveARX(1, 2, settings={"p0": 1.0})
    with pytest.raises(IdentificationValueError, match="initial"):
        RecursiveARX(2, 2, 1, initial=arx_from_step_response(_bench_like(-1.0), 2, 2, 1))
    est = RecursiveARX(1, 2, u_offset=5.0)
    est.update(5.0, 100.0)
    with pytest.raises(IdentificationValueError, match="y"):
        est.update(5.0, float("nan"))
    assert est._n_seen == 1
