"""The project's argument checks (:mod:`plant.checks`) bound to the :mod:`mpc` errors, and the
one check only :mod:`mpc` needs (a command range)."""

from __future__ import annotations

import math

from plant.checks import ArgumentChecks

from .errors import MPCTypeError, MPCValueError


_CHECKS = ArgumentChecks(MPCValueError, MPCTypeError)
check_real = _CHECKS.real
check_positive = _CHECKS.positive
check_nonneg = _CHECKS.nonneg
check_positive_int = _CHECKS.positive_int
check_nonneg_int = _CHECKS.nonneg_int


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


def check_applied(u: object, u_min: float, u_max: float) -> float:
    """Return ``u`` (the command a plant reports as applied, ``set_applied``) as a float,
    finite and in ``[u_min, u_max]``, or raise naming the argument."""
    value = check_real("u", u)
    if not u_min <= value <= u_max:
        raise MPCValueError(f"u (the applied command) must lie in [u_min, u_max] = [{u_min}, {u_max}], got {value}")
    return value
