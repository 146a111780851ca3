"""PIQP (proximal interior point) through qpsolvers.

Defaults: ``eps_abs = 1e-9``, ``eps_rel = 1e-10``, ``max_iter = 250``, dense backend.
Interior-point methods do not warm start, so none is passed.
"""

from __future__ import annotations

from typing import Any, Mapping

from ._common import is_int, is_real
from ._qpsolvers import QpsolversBackend, info_iter, qpsolvers_has

NAME = "piqp"
DEFAULT_SETTINGS: dict[str, Any] = {"eps_abs": 1e-9, "eps_rel": 1e-10, "max_iter": 250, "backend": "dense"}

RULES = {
    "eps_abs": (is_real(0.0, open_lo=True), "a real > 0"),
    "eps_rel": (is_real(0.0), "a real >= 0"),
    "max_iter": (is_int(1), "an int >= 1"),
    "backend": (lambda v: v in ("dense", "sparse"), "'dense' or 'sparse'"),
}
"""Accepted settings -> (check, what is allowed)."""


def is_available() -> bool:
    """Whether qpsolvers can use PIQP."""
    return qpsolvers_has(NAME)


class Backend(QpsolversBackend):
    """PIQP behind the common backend interface."""

    def __init__(self, settings: Mapping[str, Any] | None = None) -> None:
        super().__init__(NAME, DEFAULT_SETTINGS, settings, RULES, iterations=info_iter)
