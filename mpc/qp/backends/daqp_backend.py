"""DAQP (dual active-set, dense) through qpsolvers.

Defaults: DAQP's own (``primal_tol = 1e-6``, ``iter_limit = 1000``): an active-set
solution is exact up to round-off. DAQP ignores ``initvals``, so no warm start.
"""

from __future__ import annotations

from typing import Any, Mapping

from ._qpsolvers import QpsolversBackend, qpsolvers_has

NAME = "daqp"
DEFAULT_SETTINGS: dict[str, Any] = {"iter_limit": 1000}


def is_available() -> bool:
    """Whether qpsolvers can use DAQP."""
    return qpsolvers_has(NAME)


class Backend(QpsolversBackend):
    """DAQP behind the common backend interface."""

    def __init__(self, settings: Mapping[str, Any] | None = None) -> None:
        super().__init__(NAME, DEFAULT_SETTINGS, settings)
