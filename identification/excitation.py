"""Excitation signals for identification experiments (paper §4: white noise sent to the bench).

Both generators are seeded (``numpy.random.default_rng(seed)``) and reproducible: the same
arguments always give the same sequence.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import butter, max_len_seq, sosfiltfilt

from ._checks import MAX_SAMPLES, check_fraction, check_int_at_most, check_nonneg, check_positive_int, check_real
from .errors import IdentificationValueError

__all__ = ["white_noise", "prbs"]


def _band_filter(x: np.ndarray, band: float | tuple[float, float], order: int = 4) -> np.ndarray:
    """Zero-phase Butterworth filter; ``band`` is a cutoff (low-pass) or a (low, high) pair
    (band-pass), as fractions of the Nyquist frequency."""
    if isinstance(band, tuple) or isinstance(band, list):
        if len(band) != 2:
            raise IdentificationValueError(f"band must be a cutoff or a (low, high) pair, got {band!r}")
        lo = check_fraction("band[0]", band[0])
        hi = check_fraction("band[1]", band[1], closed_high=True)
        if not lo < hi:
            raise IdentificationValueError(f"band must satisfy low < high, got {band!r}")
        if hi == 1.0:
            sos = butter(order, lo, btype="highpass", output="sos")
        else:
            sos = butter(order, [lo, hi], btype="bandpass", output="sos")
    else:
        wc = check_fraction("band", band, closed_high=True)
        if wc == 1.0:
            return x
        sos = butter(order, wc, btype="lowpass", output="sos")
    return sosfiltfilt(sos, x)


def white_noise(
    n: int,
    std: float = 1.0,
    seed: int | None = 0,
    band: float | tuple[float, float] | None = None,
    mean: float = 0.0,
) -> np.ndarray:
    """Gaussian white (or band-limited) noise, the paper's excitation (§4, Fig 3).

    Parameters
    ----------
    n : int
        Number of samples, ``>= 1``.
    std : float, optional
        Standard deviation, ``>= 0``. After band-limiting the signal is rescaled to it.
    seed : int or None, optional
        Seed of :func:`numpy.random.default_rng`.
    band : float or (float, float) or None, optional
        ``None``: white. A float ``wc`` in (0, 1]: zero-phase 4th-order Butterworth
        low-pass with cutoff ``wc`` times the Nyquist frequency. A pair ``(lo, hi)``:
        band-pass.
    mean : float, optional
        Added after scaling.

    Returns
    -------
    numpy.ndarray
        Shape ``(n,)``.
    """
    n = check_int_at_most("n", n, MAX_SAMPLES)
    std = check_nonneg("std", std)
    mean = check_real("mean", mean)
    rng = np.random.default_rng(seed)
    x = rng.standard_normal(n)
    if band is not None:
        if n < 16:
            raise IdentificationValueError(f"n must be >= 16 to band-limit the noise, got {n}")
        x = _band_filter(x, band)
        s = float(np.std(x))
        x = x / s if s > 0 else x
    return mean + std * x


def prbs(
    n: int,
    amplitude: float = 1.0,
    clock_period: int = 1,
    seed: int | None = 0,
    mean: float = 0.0,
    balanced: bool = False,
    register: int | None = None,
) -> np.ndarray:
    """Pseudo-random binary sequence of values ``mean ± amplitude``.

    Bits of a maximum-length shift-register sequence (:func:`scipy.signal.max_len_seq`);
    the seed picks the initial register state, i.e. where in the sequence the window
    starts. Each bit is held
    for ``clock_period`` samples, which concentrates the power below about
    ``1 / clock_period`` of the Nyquist frequency.

    Parameters
    ----------
    n : int
        Number of samples, ``>= 1``.
    amplitude : float, optional
        Half the peak-to-peak value, ``>= 0``.
    clock_period : int, optional
        Samples per bit, ``>= 1``.
    seed : int or None, optional
        Seed of the initial register state.
    mean : float, optional
        Level around which the signal switches.
    balanced : bool, optional
        Follow every bit by its complement (Manchester coding, ``+a, -a`` or ``-a, +a``,
        each held ``clock_period`` samples). The running sum then stays within one bit,
        so an integrating plant (the bench) driven by it does not random-walk into an end
        stop; the spectrum has a zero at DC instead of the flat low-frequency power.
    register : int or None, optional
        Shift-register length, 3..32. ``None``: the smallest giving a period of at least
        the number of bits needed, but at least 16, so that different seeds give
        practically unrelated windows of a long sequence (estimation and validation
        experiments must differ). A register with period exactly the number of bits
        (``2**register - 1``) gives one full period, with the exact balance and the flat
        circular autocorrelation of an m-sequence.

    Returns
    -------
    numpy.ndarray
        Shape ``(n,)``.
    """
    n = check_int_at_most("n", n, MAX_SAMPLES)
    clock_period = check_int_at_most("clock_period", clock_period, MAX_SAMPLES)
    amplitude = check_nonneg("amplitude", amplitude)
    mean = check_real("mean", mean)
    nbits_needed = math.ceil(n / (2 * clock_period if balanced else clock_period))
    if register is None:
        nbits = max(16, math.ceil(math.log2(nbits_needed + 1)))
        if nbits > 32:
            raise IdentificationValueError(f"n / clock_period is too large for a PRBS, got n={n}")
    else:
        nbits = check_positive_int("register", register)
        if not 3 <= nbits <= 32:
            raise IdentificationValueError(f"register must be an integer in [3, 32], got {register}")
    rng = np.random.default_rng(seed)
    state = rng.integers(0, 2, nbits)
    if not state.any():
        state[rng.integers(0, nbits)] = 1
    bits = 2.0 * max_len_seq(nbits, state=state, length=nbits_needed)[0] - 1.0
    if balanced:
        bits = np.column_stack([bits, -bits]).ravel()
    x = np.repeat(bits, clock_period)[:n]
    return mean + amplitude * x

