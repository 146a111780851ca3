"""The project's argument checks (:mod:`plant.checks`) bound to the :mod:`identification` errors."""

from __future__ import annotations

from plant.checks import ArgumentChecks

from .errors import IdentificationTypeError, IdentificationValueError

__all__ = [
    "check_real", "check_positive", "check_nonneg", "check_positive_int", "check_nonneg_int",
    "check_fraction", "check_signal", "check_int_at_most", "MAX_SAMPLES", "MAX_HORIZON", "MAX_ORDER",
]

#: Largest number of samples of one experiment or run (5.5 h at 10 ms; about 100 MB of
#: records): the bound that keeps a call finite in memory (issue 31).
MAX_SAMPLES = 2_000_000

#: Largest horizon or step-response length (samples): 10 s at the bench's 10 ms.
MAX_HORIZON = 1000

#: Largest polynomial order of a model (the paper's is 3): the regressor matrix holds
#: ``n × (na + nb)`` numbers.
MAX_ORDER = 50


_CHECKS = ArgumentChecks(IdentificationValueError, IdentificationTypeError)
check_real = _CHECKS.real
check_positive = _CHECKS.positive
check_nonneg = _CHECKS.nonneg
check_positive_int = _CHECKS.positive_int
check_nonneg_int = _CHECKS.nonneg_int
check_fraction = _CHECKS.fraction
check_signal = _CHECKS.signal


def check_int_at_most(name: str, value: object, high: int, low: int = 1) -> int:
    """Return ``value`` as an int in ``[low, high]``, or raise naming ``name`` and the range.

    Parameters
    ----------
    name : str
        Argument name used in the error message.
    value : object
        Value to check: a Python or numpy integer, not a bool.
    high : int
        Largest allowed value.
    low : int, optional
        Smallest allowed value. Default 1.
    """
    return _CHECKS.int_in_range(name, value, low, high)
