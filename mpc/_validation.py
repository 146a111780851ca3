"""Small argument checks shared by the :mod:`mpc` modules (no logic of their own)."""

from __future__ import annotations

import math
from numbers import Real

from .errors import MPCTypeError, MPCValueError


def check_real(name: str, value: object, *, allow_inf: bool = False) -> float:
    """Return ``value`` as a float, or raise naming ``name``.

    Parameters
    ----------
    name : str
        Argument name used in the error message.
    value : object
        Value to check.
    allow_inf : bool, optional
        Whether ``±inf`` is acceptable (NaN never is).
    """
    if isinstance(value, bool) or not isinstance(value, Real):
        raise MPCTypeError(f"{name} must be a real number, got {type(value).__name__}")
    v = float(value)
    if math.isnan(v) or (not allow_inf and math.isinf(v)):
        allowed = "a real number or ±inf" if allow_inf else "a finite real number"
        raise MPCValueError(f"{name} must be {allowed}, got {value!r}")
    return v


def check_positive_int(name: str, value: object, *, minimum: int = 1) -> int:
    """Return ``value`` as an int ``>= minimum``, or raise naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int):
        try:
            import numpy as np

            if isinstance(value, np.integer):
                value = int(value)
            else:
                raise TypeError
        except TypeError:
            raise MPCTypeError(f"{name} must be an integer, got {type(value).__name__}") from None
    if value < minimum:
        raise MPCValueError(f"{name} must be an integer >= {minimum}, got {value}")
    return int(value)


def check_command_range(u_min: object, u_max: object, u0: object) -> tuple[float, float, float]:
    """Return ``(u_min, u_max, u0)`` as floats with ``u_min < u_max`` (``u_min < +inf``,
    ``u_max > -inf``) and ``u0`` finite in ``[u_min, u_max]``, or raise naming the argument."""
    lo = check_real("u_min", u_min, allow_inf=True)
    hi = check_real("u_max", u_max, allow_inf=True)
    if not lo < hi or lo == math.inf or hi == -math.inf:
        raise MPCValueError(f"u_min must be < u_max (u_min < +inf, u_max > -inf), got u_min={lo}, u_max={hi}")
    start = check_real("u0", u0)
    if not lo <= start <= hi:
        raise MPCValueError(f"u0 must lie in [u_min, u_max] = [{lo}, {hi}], got {start}")
    return lo, hi, start
