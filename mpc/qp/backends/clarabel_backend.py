"""Clarabel (interior point, conic) through qpsolvers.

Defaults: ``tol_gap_abs = tol_gap_rel = tol_feas = 1e-10``, ``max_iter = 200``. Clarabel
wants CSC matrices. Interior point: no warm start.
"""

from __future__ import annotations

from typing import Any, Mapping

from ._common import is_int, is_real
from ._qpsolvers import QpsolversBackend, qpsolvers_has

NAME = "clarabel"
DEFAULT_SETTINGS: dict[str, Any] = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10, "max_iter": 200}

RULES = {
    "tol_gap_abs": (is_real(0.0, open_lo=True), "a real > 0"),
    "tol_gap_rel": (is_real(0.0, open_lo=True), "a real > 0"),
    "tol_feas": (is_real(0.0, open_lo=True), "a real > 0"),
    "max_iter": (is_int(1), "an int >= 1"),
}
"""Accepted settings -> (check, what is allowed)."""


def is_available() -> bool:
    """Whether qpsolvers can use Clarabel."""
    return qpsolvers_has(NAME)


class Backend(QpsolversBackend):
    """Clarabel behind the common backend interface."""

    def __init__(self, settings: Mapping[str, Any] | None = None) -> None:
        super().__init__(NAME, DEFAULT_SETTINGS, settings, RULES, sparse=True)
