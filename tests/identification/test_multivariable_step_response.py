"""The ny x nu StepResponse against an independent answer: the SISO models of its pairs."""

import numpy as np
import pytest

from identification import IdentificationValueError, StepResponse


def _pairs():
    """A 2 x 2 model: integrating diagonal (ramps of different slopes and dead times), a
    stable cross term, and one pair with no coupling."""
    x = StepResponse.from_tf([0.4, 0.0], np.convolve([1.0, -1.0], [1.0, -0.8]), N=30)
    yy = StepResponse([0.0, 0.1, 0.3, 0.6, 1.0, 1.4], integrating=True)
    cross = StepResponse.from_tf([0.05], [1.0, -0.9], N=20)
    return [[x, None], [cross, yy]]


def test_pairs_come_back_equal_to_the_siso_models_they_were_built_from():
    pairs = _pairs()
    sr = StepResponse.from_pairs(pairs)
    assert sr.multivariable and sr.g.shape == (30, 2, 2) and (sr.ny, sr.nu, sr.N) == (2, 2, 30)
    np.testing.assert_array_equal(sr.integrating, [[True, False], [False, True]])
    for i, j in [(0, 0), (1, 0), (1, 1)]:
        ref = pairs[i][j]
        pair = sr.siso(i, j)
        assert pair.integrating == ref.integrating and pair.Ts == ref.Ts
        np.testing.assert_array_equal(pair.g, ref.extended(30))      # shorter pairs extended
    assert not np.any(sr.g[:, 0, 1])
    with pytest.raises(IdentificationValueError, match=r"pair \(i=0, j=1\) is all zero"):
        sr.siso(0, 1)


@pytest.mark.parametrize("n", [1, 17, 30, 31, 75])
def test_extension_of_every_pair_is_the_siso_extension_of_that_pair(n):
    pairs = _pairs()
    sr = StepResponse.from_pairs(pairs)
    ext, inc = sr.extended(n), sr.extended_increments(n)
    assert ext.shape == inc.shape == (n, 2, 2)
    for i, j in [(0, 0), (1, 0), (1, 1)]:
        ref = StepResponse(pairs[i][j].extended(30), integrating=pairs[i][j].integrating)
        np.testing.assert_allclose(ext[:, i, j], ref.extended(n), rtol=0, atol=1e-12)
        np.testing.assert_allclose(inc[:, i, j], ref.extended_increments(n), rtol=0, atol=1e-12)
    assert not np.any(ext[:, 0, 1]) and not np.any(inc[:, 0, 1])
    np.testing.assert_allclose(np.cumsum(inc, axis=0), ext, atol=1e-12)
    np.testing.assert_allclose(sr.increments, np.diff(sr.g, axis=0, prepend=0.0), atol=0)


def test_steady_state_gain_is_the_slope_on_integrating_pairs_and_the_level_elsewhere():
    sr = StepResponse.from_pairs(_pairs())
    gain = sr.steady_state_gain
    assert gain.shape == (2, 2)
    assert gain[0, 0] == pytest.approx(0.4 / 0.2 * (1 - 0.8 ** 30))   # the slope h_N
    assert gain[1, 0] == pytest.approx(0.05 / 0.1 * (1 - 0.9 ** 20))  # held from its N = 20
    assert gain[1, 1] == pytest.approx(0.4) and gain[0, 1] == 0.0


def test_one_flag_for_all_pairs_and_the_siso_case_as_one_by_one():
    g = np.arange(1.0, 13.0).reshape(4, 3, 1)
    sr = StepResponse(g, Ts=0.02, integrating=True)
    assert sr.integrating.shape == (3, 1) and sr.integrating.all()
    with pytest.raises(ValueError):
        sr.integrating[0, 0] = False                            # read-only, as g
    siso = StepResponse([1.0, 2.0, 2.5], integrating=True)
    assert (siso.ny, siso.nu, siso.multivariable) == (1, 1, False)
    assert siso.integrating is True and siso.siso(0, 0) is siso
    np.testing.assert_array_equal(siso.integrating_pairs, [[True]])
    one = siso.as_multivariable()
    assert one.g.shape == (3, 1, 1) and one.integrating_pairs.tolist() == [[True]]
    np.testing.assert_array_equal(one.extended(6)[:, 0, 0], siso.extended(6))
    np.testing.assert_array_equal(one.siso(0, 0).g, siso.g)


@pytest.mark.parametrize(
    "g, kw, match",
    [(np.ones((5, 2, 2)), dict(integrating=[True, False]), r"integrating must be a bool or a \(2, 2\) array"),
     (np.ones((5, 2, 2)), dict(integrating=np.ones((2, 2))), "integrating must be a bool or"),
     (np.zeros((5, 2, 2)), {}, "all zero"),
     (np.full((5, 2, 2), np.nan), {}, "finite"),
     (np.zeros((0, 2, 2)), {}, "non-empty"),
     (np.ones((5, 2)), {}, r"1-D .* or 3-D \(N, ny, nu\).*\(5, 2\)")],
)
def test_bad_multivariable_models_are_named_errors(g, kw, match):
    with pytest.raises(IdentificationValueError, match=match):
        StepResponse(g, **kw)


def test_pair_indices_and_grids_are_checked():
    sr = StepResponse.from_pairs(_pairs())
    with pytest.raises(IdentificationValueError, match=r"i must be an integer in \[0, 1\]"):
        sr.siso(2, 0)
    with pytest.raises(IdentificationValueError, match="share one Ts"):
        StepResponse.from_pairs([[StepResponse([1.0]), StepResponse([1.0], Ts=0.02)]])
    with pytest.raises(IdentificationValueError, match="rectangular"):
        StepResponse.from_pairs([[StepResponse([1.0])], [None, None]])
    with pytest.raises(IdentificationValueError, match="not all None"):
        StepResponse.from_pairs([[None]])
    with pytest.raises(IdentificationValueError, match="SISO"):
        StepResponse.from_pairs([[sr]])
    assert StepResponse.from_pairs(_pairs(), N=10).N == 10
