"""The project's argument checks (:mod:`plant.checks`) bound to the :mod:`identification` errors."""

from __future__ import annotations

from plant.checks import ArgumentChecks

from .errors import IdentificationTypeError, IdentificationValueError

__all__ = [
    "check_real", "check_positive", "check_nonneg", "check_positive_int", "check_nonneg_int",
    "check_fraction", "check_signal",
]

_CHECKS = ArgumentChecks(IdentificationValueError, IdentificationTypeError)
check_real = _CHECKS.real
check_positive = _CHECKS.positive
check_nonneg = _CHECKS.nonneg
check_positive_int = _CHECKS.positive_int
check_nonneg_int = _CHECKS.nonneg_int
check_fraction = _CHECKS.fraction
check_signal = _CHECKS.signal
