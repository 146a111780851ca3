"""Argument checks of :mod:`identification` that :mod:`mpc._validation` does not cover."""

from __future__ import annotations

from numbers import Integral

import numpy as np

from mpc._validation import check_positive_int, check_real

from .errors import IdentificationTypeError, IdentificationValueError

__all__ = ["check_real", "check_positive_int", "check_nonneg_int", "check_fraction", "check_signal"]


def check_nonneg_int(name: str, value: object) -> int:
    """Return ``value`` as an int ``>= 0`` (orders and delays), or raise naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise IdentificationTypeError(f"{name} must be an integer >= 0, got {type(value).__name__}")
    if int(value) < 0:
        raise IdentificationValueError(f"{name} must be an integer >= 0, got {value}")
    return int(value)


def check_fraction(name: str, value: object, *, closed_high: bool = False) -> float:
    """Return ``value`` as a float in the open interval (0, 1) (or (0, 1] with
    ``closed_high``), or raise naming ``name``."""
    v = check_real(name, value)
    if not (0.0 < v < 1.0 or (closed_high and v == 1.0)):
        rng = "(0, 1]" if closed_high else "(0, 1)"
        raise IdentificationValueError(f"{name} must lie in {rng}, got {value!r}")
    return v


def check_signal(name: str, value: object, *, min_len: int = 1) -> np.ndarray:
    """Return ``value`` as a finite 1-D float array of length ``>= min_len``."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise IdentificationTypeError(f"{name} must be a 1-D array of real numbers") from None
    if arr.ndim != 1:
        raise IdentificationValueError(f"{name} must be 1-D, got an array of shape {arr.shape}")
    if arr.size < min_len:
        raise IdentificationValueError(f"{name} must have at least {min_len} samples, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise IdentificationValueError(f"{name} must be finite (no NaN or inf); sample {bad} is {arr[bad]}")
    return arr
