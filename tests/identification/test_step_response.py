"""StepResponse (the model type of identification, re-exported by mpc): validation,
extension, increments, constructors."""

import math
import re

import numpy as np
import pytest
from scipy.signal import dlti, dstep

import mpc
import mpc.step_response
from identification import IdentificationTypeError, IdentificationValueError, StepResponse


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
    [([], {}, IdentificationValueError), ([0.0, 0.0], {}, IdentificationValueError), ([1.0, math.nan], {}, IdentificationValueError),
     ([1.0], dict(Ts=0.0), IdentificationValueError), ([1.0], dict(Ts="x"), IdentificationTypeError),
     ([1.0], dict(integrating="yes"), IdentificationValueError)],
)
def test_validation(g, kw, exc):
    with pytest.raises(exc):
        StepResponse(g, **kw)


def test_constructor_validation():
    with pytest.raises(IdentificationValueError, match="causal"):
        StepResponse.from_tf([1.0, 0.0, 0.0], [1.0, 0.5])
    with pytest.raises(IdentificationValueError, match="dlti"):
        StepResponse.from_dlti("not a system")
    with pytest.raises(IdentificationValueError, match="n"):
        StepResponse([1.0]).extended(0)


def test_mpc_reexports_the_one_step_response_type():
    assert mpc.StepResponse is StepResponse
    assert mpc.step_response.StepResponse is StepResponse
    assert issubclass(IdentificationValueError, ValueError)
    assert issubclass(IdentificationTypeError, TypeError)


@pytest.mark.parametrize("shape", [(10, 2), (10, 1), (1, 10), (2, 3, 4, 5)])
def test_a_two_dimensional_g_is_refused_naming_g_not_flattened(shape):
    g = np.arange(1.0, 1.0 + np.prod(shape)).reshape(shape)
    with pytest.raises(IdentificationValueError, match=r"g must be 1-D.*" + re.escape(str(shape))):
        StepResponse(g)


def test_g_of_strings_is_a_type_error_naming_g():
    with pytest.raises(IdentificationTypeError, match="g"):
        StepResponse(["a", "b"])


def test_from_dstep_drops_the_sample_zero_and_reads_ts():
    num, den = [0.4], [1.0, -0.8]                  # y(k) = 0.8 y(k-1) + 0.4 u(k-1)
    system = dlti(num, den, dt=0.02)
    t, (y,) = dstep(system, n=31)
    assert y[0, 0] == 0.0                            # dstep starts at sample 0
    sr = StepResponse.from_dstep((t, (y,)))
    ref = StepResponse.from_tf(num, den, Ts=0.02, N=30)
    np.testing.assert_allclose(sr.g, ref.g, rtol=1e-12, atol=1e-15)
    assert sr.N == 30 and sr.Ts == pytest.approx(0.02) and sr.g[0] == pytest.approx(0.4)
    # the plain constructor reads the leading zero as one more sample of delay, as documented
    delayed = StepResponse(y[:, 0])
    np.testing.assert_array_equal(delayed.g[1:], sr.g)
    assert delayed.g[0] == 0.0 and delayed.N == sr.N + 1


def test_from_dstep_accepts_an_integrating_flag_and_a_1d_output():
    t = np.arange(6) * 0.01
    y = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    sr = StepResponse.from_dstep((t, y), integrating=True)
    assert sr.integrating and sr.extended(7)[-1] == pytest.approx(7.0)


@pytest.mark.parametrize(
    "result, match",
    [("nonsense", "dstep"),
     ((np.arange(4) * 0.01, (np.ones((4, 1)),)), r"y\[0\]"),             # direct feed-through
     ((np.arange(1, 5) * 0.01, (np.zeros((4, 1)),)), "start at 0"),
     ((np.array([0.0, 0.01, 0.03]), (np.zeros((3, 1)),)), "constant step"),
     ((np.arange(4) * 0.01, (np.zeros((4, 2)),)), "shape"),             # two outputs
     ((np.arange(4) * 0.01, (np.zeros(4), np.zeros(4))), "SISO"),
     ((np.arange(4) * 0.01, (np.zeros((3, 1)),)), "length")],
)
def test_from_dstep_refuses_what_it_cannot_read(result, match):
    with pytest.raises(IdentificationValueError, match=match):
        StepResponse.from_dstep(result)


def test_coefficients_too_large_for_any_plant_are_a_named_error():
    from identification import IdentificationValueError
    from identification.step_response import G_MAX

    g = np.linspace(0.1, 10.0, 50)
    with pytest.raises(IdentificationValueError,
                       match=r"^g must have coefficients within ±1e\+12 .*max \|g\| = 1e\+201"):
        StepResponse(g * 1e200)
    assert StepResponse(g * (G_MAX / 10.0)).N == 50
