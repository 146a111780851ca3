"""The project's argument checks (:mod:`plant.checks`) bound to the :mod:`plant` errors."""

from __future__ import annotations

from .checks import ArgumentChecks
from .errors import PlantTypeError, PlantValueError

_CHECKS = ArgumentChecks(PlantValueError, PlantTypeError)
check_real = _CHECKS.real
check_positive = _CHECKS.positive
check_nonneg = _CHECKS.nonneg
check_positive_int = _CHECKS.positive_int
check_nonneg_int = _CHECKS.nonneg_int
