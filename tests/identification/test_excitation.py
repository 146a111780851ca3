import re

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from identification import prbs, white_noise


def test_white_noise_is_reproducible_per_seed_and_has_requested_std():
    a = white_noise(5000, std=1.3, seed=4)
    assert np.array_equal(a, white_noise(5000, std=1.3, seed=4))
    assert not np.array_equal(a, white_noise(5000, std=1.3, seed=5))
    assert abs(np.std(a) - 1.3) < 0.05
    assert abs(np.mean(a)) < 0.1


def test_band_limited_noise_has_little_power_above_cutoff():
    x = white_noise(8192, std=1.0, seed=1, band=0.2)
    P = np.abs(np.fft.rfft(x)) ** 2
    f = np.linspace(0, 1, P.size)  # fraction of Nyquist
    assert P[f > 0.4].sum() / P.sum() < 1e-3
    assert abs(np.std(x) - 1.0) < 1e-12


def test_band_pass_noise_removes_low_frequencies():
    x = white_noise(8192, std=1.0, seed=1, band=(0.3, 0.6))
    P = np.abs(np.fft.rfft(x)) ** 2
    f = np.linspace(0, 1, P.size)
    assert P[f < 0.1].sum() / P.sum() < 1e-3


@settings(max_examples=25, deadline=None, derandomize=True)
@given(n=st.integers(1, 400), clock=st.integers(1, 12), amp=st.floats(0.1, 5.0), seed=st.integers(0, 10**6))
def test_prbs_switches_between_two_levels_held_for_the_clock_period(n, clock, amp, seed):
    x = prbs(n, amplitude=amp, clock_period=clock, seed=seed, mean=5.0)
    assert x.shape == (n,)
    assert np.all(np.isclose(np.abs(x - 5.0), amp))
    changes = np.flatnonzero(np.diff(x) != 0) + 1
    assert np.all(changes % clock == 0)
    assert np.array_equal(x, prbs(n, amplitude=amp, clock_period=clock, seed=seed, mean=5.0))


def test_prbs_is_balanced_maximum_length_sequence():
    x = prbs(1023, amplitude=1.0, clock_period=1, seed=3, register=10)
    assert abs(x.sum()) == 1.0  # m-sequence of length 2^10-1: one more +1 than -1
    # circular autocorrelation of an m-sequence is -1/N off the origin
    r = np.array([x @ np.roll(x, k) for k in range(1, 20)]) / x.size
    assert np.allclose(r, -1 / 1023)


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda: white_noise(0), "n"),
        (lambda: white_noise(10, std=-1.0), "std"),
        (lambda: white_noise(100, band=1.5), "band"),
        (lambda: white_noise(100, band=(0.5, 0.2)), "band"),
        (lambda: prbs(10, amplitude=-1.0), "amplitude"),
        (lambda: prbs(10, clock_period=0), "clock_period"),
        (lambda: prbs(10, register=40), "register"),
    ],
)
def test_bad_excitation_arguments_raise_value_error_naming_them(call, name):
    with pytest.raises(ValueError, match=rf"\b{re.escape(name)}\b"):
        call()


def test_prbs_seeds_give_unrelated_sequences():
    a, b = prbs(400, 1.0, 1, seed=0), prbs(400, 1.0, 1, seed=1)
    # not a cyclic shift of each other within the window: no lag matches them
    matches = [np.mean(a[k:] == b[: 400 - k]) for k in range(200)] + [np.mean(b[k:] == a[: 400 - k]) for k in range(200)]
    assert max(matches) < 0.7


def test_balanced_prbs_keeps_its_running_sum_within_one_bit():
    x = prbs(2000, amplitude=1.5, clock_period=20, seed=2, balanced=True)
    s = np.cumsum(x)
    assert np.max(np.abs(s)) <= 1.5 * 20 + 1e-9
    assert np.all(np.isclose(np.abs(x), 1.5))
    plain = prbs(2000, amplitude=1.5, clock_period=20, seed=2)
    assert np.max(np.abs(np.cumsum(plain))) > 3 * 1.5 * 20
