import re

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.signal import dlsim, lfilter

from ident_helpers import A_INT, A_STABLE, A_STAR, B_INC, B_STABLE
from identification import IOData, PolynomialModel, arx, fit_percent, oe, stabilize, white_noise
from mpc import StepResponse

Ts = 0.01


def sim(b, a, u, nk=1):
    return lfilter(np.concatenate([np.zeros(nk), b]), a, u)


def record(a, b, n=2000, seed=1, nk=1, out_noise=0.0, eq_noise=0.0):
    u = white_noise(n, 1.0, seed)
    rng = np.random.default_rng(seed + 100)
    y = sim(b, a, u, nk)
    if eq_noise:
        y = y + lfilter([1.0], a, eq_noise * rng.standard_normal(n))
    if out_noise:
        y = y + out_noise * rng.standard_normal(n)
    return IOData(u, y, Ts)


@pytest.mark.parametrize("nk", [0, 1, 3])
def test_arx_recovers_noise_free_system_to_round_off(nk):
    est, val = record(A_STABLE, B_STABLE, nk=nk), record(A_STABLE, B_STABLE, nk=nk, seed=7)
    m = arx(est, na=2, nb=2, nk=nk)
    assert np.allclose(m.a, A_STABLE, atol=1e-10) and np.allclose(m.b, B_STABLE, atol=1e-10)
    assert m.nk == nk
    assert fit_percent(m, val) >= 99.9
    assert fit_percent(m, val) > 100 - 1e-6


def test_oe_recovers_noise_free_system_to_round_off():
    est, val = record(A_STABLE, B_STABLE), record(A_STABLE, B_STABLE, seed=7)
    m = oe(est, nb=2, nf=2, nk=1)
    assert np.allclose(m.f, A_STABLE, atol=1e-9) and np.allclose(m.b, B_STABLE, atol=1e-9)
    assert np.array_equal(m.a, [1.0])
    assert fit_percent(m, val) > 100 - 1e-6


def test_with_output_noise_oe_is_unbiased_where_arx_is_biased():
    est = record(A_STABLE, B_STABLE, n=4000, out_noise=1.0)
    val = record(A_STABLE, B_STABLE, n=4000, seed=9)  # noise-free validation: true output
    m_arx = arx(est, 2, 2, 1)
    m_oe = oe(est, 2, 2, 1)
    err_arx = np.linalg.norm(m_arx.a - A_STABLE) + np.linalg.norm(m_arx.b - B_STABLE)
    err_oe = np.linalg.norm(m_oe.f - A_STABLE) + np.linalg.norm(m_oe.b - B_STABLE)
    assert err_arx > 0.2  # ARX's equation error A·e is coloured: biased poles
    assert err_oe < 0.05
    assert err_oe < err_arx / 5
    assert fit_percent(m_oe, val) > 98.0
    assert fit_percent(m_oe, val) > fit_percent(m_arx, val) + 5.0


def test_arx_covariance_matches_its_errors_under_equation_noise():
    est = record(A_STABLE, B_STABLE, n=3000, eq_noise=0.5)
    m = arx(est, 2, 2, 1)
    theta = np.concatenate([m.a[1:], m.b])
    true = np.concatenate([A_STABLE[1:], B_STABLE])
    z = (theta - true) / m.parameter_std
    assert np.all(np.abs(z) < 4.0)
    assert abs(m.noise_variance - 0.25) < 0.03
    assert np.all(np.linalg.eigvalsh(m.covariance) > 0)


def test_increment_form_has_an_exact_pole_at_one_and_recovers_the_plant():
    u = white_noise(2000, 1.0, 2)
    y = 250.0 + sim(B_INC, A_INT, u)
    m = arx(IOData(u, y, Ts), na=2, nb=2, nk=1, integrating=True)
    assert m.integrating_factor and m.integrating
    assert np.allclose(m.a, A_INT, atol=1e-10) and np.allclose(m.b, B_INC, atol=1e-10)
    assert np.isclose(np.sum(m.a), 0.0, atol=1e-15)  # A(1) = 0 exactly
    mo = oe(IOData(u, y, Ts), nb=2, nf=2, nk=1, integrating=True)
    assert np.array_equal(mo.a, [1.0, -1.0]) and np.allclose(mo.f, A_STAR, atol=1e-9)
    sr = m.step_response(100)
    assert isinstance(sr, StepResponse) and sr.integrating
    # increments settle at the velocity gain B(1)/A*(1)
    assert np.isclose(sr.increments[-1], B_INC.sum() / A_STAR.sum(), rtol=1e-6)


def test_integrating_detection_by_pole_location():
    u = white_noise(2000, 1.0, 2)
    stable = arx(record(A_STABLE, B_STABLE), 2, 2, 1)
    assert not stable.integrating and not stable.step_response(50).integrating
    # a direct (not increment-form) fit of noise-free integrating data finds the pole at 1
    direct = arx(IOData(u, sim(B_INC, A_INT, u), Ts), na=3, nb=2, nk=1)
    assert not direct.integrating_factor
    assert direct.integrating and direct.step_response(50).integrating
    # a pole at 0.999 is not integrating at the default tolerance, is at a loose one
    near = PolynomialModel(a=[1.0, -0.999], b=[1.0], nk=1, Ts=Ts)
    assert not near.integrating
    assert near.is_integrating(tol=1e-2)


def test_step_response_follows_the_design_convention_and_matches_dlti():
    m = PolynomialModel(a=A_STABLE, b=B_STABLE, nk=2, Ts=Ts)
    sr = m.step_response(30)
    # unit step at sample 0, g = outputs at samples 1..N: nk = 2 gives g1 = 0, g2 = b1
    assert sr.g[0] == 0.0 and sr.g[1] == B_STABLE[0]
    _, yd = dlsim(m.to_dlti(), np.ones(31))
    assert np.allclose(sr.g, yd[1:, 0], atol=1e-12)
    ref = StepResponse.from_dlti(m.to_dlti(), N=30)
    assert np.allclose(sr.g, ref.g, atol=1e-12)
    assert np.isclose(sr.g[-1], B_STABLE.sum() / A_STABLE.sum(), rtol=1e-2)


def test_predict_one_step_is_the_arx_regression_and_long_horizon_is_the_simulation():
    est = record(A_STABLE, B_STABLE, eq_noise=0.3)
    m = arx(est, 2, 2, 1)
    y, u = est.y, est.u
    t = np.arange(3, est.n)
    manual = -m.a[1] * y[t - 1] - m.a[2] * y[t - 2] + m.b[0] * u[t - 1] + m.b[1] * u[t - 2]
    assert np.allclose(m.predict(est, 1)[t], manual, atol=1e-12)
    assert np.allclose(m.predict(est, np.inf), m.simulate(est.u))
    # the error grows with the horizon and approaches the simulation error
    errs = [np.linalg.norm(est.y - m.predict(est, k)) for k in (1, 2, 5, 50)]
    assert errs == sorted(errs)
    assert np.isclose(errs[-1], np.linalg.norm(est.y - m.simulate(est.u)), rtol=0.05)


def test_k_step_prediction_of_noise_free_data_is_exact():
    d = record(A_STABLE, B_STABLE)
    m = PolynomialModel(a=A_STABLE, b=B_STABLE, nk=1, Ts=Ts)
    for k in (1, 3, 10):
        assert np.allclose(m.predict(d, k)[5:], d.y[5:], atol=1e-9)


def test_simulate_uses_offsets_and_starts_integrating_models_at_rest():
    m = PolynomialModel(a=A_INT, b=B_INC, nk=1, Ts=Ts, u_offset=5.0, integrating_factor=True)
    y = m.simulate(np.full(50, 5.0), y0=123.0)
    assert np.allclose(y, 123.0)
    y = m.simulate(np.full(200, 6.0), y0=100.0)
    assert y[0] == 100.0 and np.isclose(y[-1] - y[-2], B_INC.sum() / A_STAR.sum(), rtol=1e-3)


def test_oe_keeps_f_stable_and_stabilize_reflects_roots():
    p = np.poly([2.0, 0.5])
    s = stabilize(p)
    assert np.allclose(np.sort(np.roots(s)), [0.5, 0.5])
    est = record(A_STABLE, B_STABLE, n=600, out_noise=3.0, seed=3)
    m = oe(est, nb=3, nf=3, nk=1)
    assert np.all(np.abs(np.roots(m.f)) <= 1.0)


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda d: arx(d, -1, 2, 1), "na"),
        (lambda d: arx(d, 2, 0, 1), "nb"),
        (lambda d: arx(d, 2, 2, -1), "nk"),
        (lambda d: oe(d, 2, -2, 1), "nf"),
        (lambda d: oe(d, 2, 2, -3), "nk"),
        (lambda d: arx(d[:8], 3, 3, 1), "too few samples"),
        (lambda d: oe(d[:6], 2, 2, 1), "too few samples"),
    ],
)
def test_bad_orders_and_short_data_raise_value_error_naming_the_argument(call, name):
    with pytest.raises(ValueError, match=rf"\b{re.escape(name)}\b"):
        call(record(A_STABLE, B_STABLE, n=200))


def test_non_exciting_input_is_reported():
    d = IOData(np.zeros(100), np.zeros(100), Ts)
    with pytest.raises(ValueError, match=r"\bexcite\b"):
        arx(d, 2, 2, 1)


def test_wrong_types_raise_type_error():
    with pytest.raises(TypeError, match=r"\bdata\b"):
        arx([1, 2, 3], 1, 1, 1)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"\bna\b"):
        arx(record(A_STABLE, B_STABLE), 2.5, 2, 1)  # type: ignore[arg-type]


def test_model_rejects_non_monic_polynomials():
    with pytest.raises(ValueError, match="a must be monic"):
        PolynomialModel(a=[2.0, 1.0], b=[1.0], nk=1, Ts=Ts)


def test_offset_option_recovers_the_operating_point():
    u = 5.0 + white_noise(1500, 1.0, 4)
    # integrating plant at rest for u = 5.3 V (not the nominal 5 V)
    y_int = 100.0 + sim(B_INC, A_INT, u - 5.3)
    d = IOData(u - 5.0, y_int, Ts)
    for fit in (arx, oe):
        kw = dict(na=2, nb=2) if fit is arx else dict(nb=2, nf=2)
        m = fit(d, nk=1, integrating=True, offset=True, **kw)
        assert m.u_offset == pytest.approx(0.3, abs=1e-6) and m.y_offset == 0.0
        assert m.n_params == 5
    # stable plant around y = 40
    y_st = 40.0 + sim(B_STABLE, A_STABLE, u - 5.0)
    m = arx(IOData(u - 5.0, y_st, Ts), 2, 2, 1, offset=True)
    assert m.y_offset == pytest.approx(40.0, abs=1e-8)
    assert fit_percent(m, IOData(u - 5.0, y_st, Ts)) > 99.99
    mo = oe(IOData(u - 5.0, y_st - 40.0, Ts), 2, 2, 1, offset=True)
    assert abs(mo.y_offset) < 1e-6



@settings(max_examples=20, deadline=None, derandomize=True)
@given(
    poles=st.lists(st.floats(-0.9, 0.95), min_size=1, max_size=3),
    b=st.lists(st.floats(0.2, 2.0), min_size=1, max_size=3),
    nk=st.integers(0, 3),
    integrating=st.booleans(),
)
def test_noise_free_random_systems_are_recovered_to_round_off(poles, b, nk, integrating):
    a_star = np.real(np.poly(poles))
    a_true = np.convolve(a_star, [1.0, -1.0]) if integrating else a_star
    u = white_noise(600, 1.0, 11)
    y = sim(np.asarray(b), a_true, u, nk)
    d = IOData(u, y, Ts)
    m = arx(d, na=len(poles), nb=len(b), nk=nk, integrating=integrating)
    assert np.allclose(m.a, a_true, atol=1e-6) and np.allclose(m.b, b, atol=1e-6)
    assert m.integrating == integrating or (not integrating and np.min(np.abs(np.array(poles) - 1)) < 1e-6)
    u_val = white_noise(600, 1.0, 12)
    d_val = IOData(u_val, sim(np.asarray(b), a_true, u_val, nk), Ts)
    assert fit_percent(m, d_val) >= 99.9
