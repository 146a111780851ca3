import numpy as np
import pytest
from scipy.signal import lfilter

from ident_helpers import A_STABLE, B_STABLE
from identification import IOData, PolynomialModel, arx, fit_percent, residual_test, select_order, white_noise

Ts = 0.01
A3 = np.poly([0.9, 0.6, -0.5])
B3 = np.array([0.5, 0.3, 0.2])


def arx_record(a, b, n, seed, noise=0.2):
    u = white_noise(n, 1.0, seed)
    e = noise * np.random.default_rng(seed + 50).standard_normal(n)
    y = lfilter(np.concatenate([[0.0], b]), a, u) + lfilter([1.0], a, e)
    return IOData(u, y, Ts)


def test_fit_percent_is_nrmse_fit_in_each_named_mode():
    d = arx_record(A_STABLE, B_STABLE, 1000, 1)
    m = arx(d, 2, 2, 1)
    yhat = m.simulate(d.u)
    expected = 100 * (1 - np.linalg.norm(d.y - yhat) / np.linalg.norm(d.y - d.y.mean()))
    assert np.isclose(fit_percent(m, d, mode="simulation"), expected)
    p1 = m.predict(d, 1)
    assert np.isclose(
        fit_percent(m, d, mode="prediction", k=1),
        100 * (1 - np.linalg.norm(d.y - p1) / np.linalg.norm(d.y - d.y.mean())),
    )
    assert fit_percent(m, d, mode="prediction", k=1) > fit_percent(m, d, mode="simulation")
    # a zero model scores 0 against the mean
    zero = PolynomialModel(a=[1.0], b=[0.0], nk=1, Ts=Ts, y_offset=float(d.y.mean()))
    assert np.isclose(fit_percent(zero, d), 0.0)


def test_unknown_fit_mode_lists_the_allowed_modes():
    d = arx_record(A_STABLE, B_STABLE, 300, 1)
    with pytest.raises(ValueError, match="simulation.*prediction"):
        fit_percent(arx(d, 2, 2, 1), d, mode="sim")


def test_residual_test_passes_for_the_true_order_and_fails_underfitted():
    est = arx_record(A3, B3, 3000, 2)
    val = arx_record(A3, B3, 3000, 3)
    good = residual_test(arx(est, 3, 3, 1), val)
    assert good.whiteness_pass and good.independence_pass and good.passed
    assert good.whiteness_stat < good.whiteness_threshold
    assert good.autocorr[0] == pytest.approx(1.0)
    assert good.lags.size == 26 and good.cross_lags.size == 51
    assert np.isclose(good.band, 2.5758 / np.sqrt(good.residuals.size), rtol=1e-4)
    bad = residual_test(arx(est, 1, 1, 1), val)
    assert not bad.whiteness_pass and not bad.passed
    assert bad.n_outside_auto > 3
    # a model missing input dynamics leaves residuals correlated with past inputs
    assert not bad.independence_pass


def test_residual_test_arguments_are_checked():
    d = arx_record(A_STABLE, B_STABLE, 100, 1)
    m = arx(d, 2, 2, 1)
    with pytest.raises(ValueError, match=r"\bmax_lag\b"):
        residual_test(m, d, max_lag=60)
    with pytest.raises(ValueError, match=r"\bmin_cross_lag\b"):
        residual_test(m, d, max_lag=5, min_cross_lag=6)


def test_select_order_tabulates_criteria_and_chooses_the_true_order():
    est = arx_record(A3, B3, 3000, 4)
    val = arx_record(A3, B3, 3000, 5)
    sel = select_order(est, val, orders=[1, 2, 3, 4, 5])
    assert [r.orders for r in sel.rows] == [(n, n, 1) for n in range(1, 6)]
    assert sel.order == (3, 3, 1)
    losses = [r.loss for r in sel.rows]
    assert losses == sorted(losses, reverse=True)
    aic = select_order(est, val, orders=[1, 2, 3, 4, 5], criterion="aic")
    assert aic.order == (3, 3, 1)
    assert select_order(est, val, orders=[1, 2, 3, 4, 5], criterion="fpe").order == (3, 3, 1)
    text = sel.table()
    assert "AIC" in text and "*" in text and len(text.splitlines()) == 6


def test_select_order_with_triples_and_oe():
    est = arx_record(A_STABLE, B_STABLE, 1500, 6, noise=0.0)
    val = arx_record(A_STABLE, B_STABLE, 1500, 7, noise=0.0)
    sel = select_order(est, val, orders=[(1, 1, 1), (2, 2, 1), (2, 2, 2)], method="oe")
    assert sel.order == (2, 2, 1)
    assert sel.chosen.fit > 99.9
    with pytest.raises(ValueError, match=r"\bcriterion\b"):
        select_order(est, val, [1], criterion="bic")
    with pytest.raises(ValueError, match=r"\borders\b"):
        select_order(est, val, [])
