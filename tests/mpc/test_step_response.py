"""StepResponse: validation, extension, increments, constructors."""

import math

import numpy as np
import pytest
from scipy.signal import dlti

from mpc import MPCTypeError, MPCValueError, StepResponse


def test_extension_holds_a_stable_response_and_continues_an_integrating_ramp():
    s = StepResponse([1.0, 2.0, 2.5])
    np.testing.assert_array_equal(s.extended(5), [1.0, 2.0, 2.5, 2.5, 2.5])
    np.testing.assert_array_equal(s.extended(2), [1.0, 2.0])
    np.testing.assert_array_equal(s.extended_increments(5), [1.0, 1.0, 0.5, 0.0, 0.0])
    r = StepResponse([1.0, 3.0, 6.0], integrating=True)
    np.testing.assert_array_equal(r.extended(5), [1.0, 3.0, 6.0, 9.0, 12.0])
    np.testing.assert_array_equal(r.extended_increments(5), [1.0, 2.0, 3.0, 3.0, 3.0])
    assert s.steady_state_gain == 2.5 and r.steady_state_gain == 3.0
    assert s.N == 3


def test_from_tf_and_from_dlti_agree_and_detect_the_integrator():
    num, den = [0.4, 0.0], np.convolve([1.0, -1.0], [1.0, -0.8])
    a = StepResponse.from_tf(num, den, Ts=0.01, N=50)
    b = StepResponse.from_dlti(dlti(num, den, dt=0.01), N=50)
    assert a.integrating and b.integrating
    np.testing.assert_allclose(a.g, b.g)
    np.testing.assert_allclose(a.increments[-1], 0.4 / 0.2, rtol=1e-4)
    st = StepResponse.from_tf([0.5], [1.0, -0.5], N=40)
    assert not st.integrating and st.g[-1] == pytest.approx(1.0)


def test_g_is_read_only():
    s = StepResponse([1.0, 2.0])
    with pytest.raises(ValueError):
        s.g[0] = 3.0


@pytest.mark.parametrize(
    "g, kw, exc",
    [([], {}, MPCValueError), ([0.0, 0.0], {}, MPCValueError), ([1.0, math.nan], {}, MPCValueError),
     ([1.0], dict(Ts=0.0), MPCValueError), ([1.0], dict(Ts="x"), MPCTypeError),
     ([1.0], dict(integrating="yes"), MPCValueError)],
)
def test_validation(g, kw, exc):
    with pytest.raises(exc):
        StepResponse(g, **kw)


def test_constructor_validation():
    with pytest.raises(MPCValueError, match=r"\bcausal\b"):
        StepResponse.from_tf([1.0, 0.0, 0.0], [1.0, 0.5])
    with pytest.raises(MPCValueError, match=r"\bdlti\b"):
        StepResponse.from_dlti("not a system")
    with pytest.raises(MPCValueError, match=r"\bn\b"):
        StepResponse([1.0]).extended(0)
