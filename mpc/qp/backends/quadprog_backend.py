"""quadprog (Goldfarb-Idnani dual active set, dense) through qpsolvers.

No settings (quadprog has none worth changing); exact up to round-off. It needs a positive
definite Hessian, so ``slack_l2 > 0`` (the default) when the stroke limits are soft.
"""

from __future__ import annotations

from typing import Any, Mapping

from ._qpsolvers import QpsolversBackend, qpsolvers_has

NAME = "quadprog"
DEFAULT_SETTINGS: dict[str, Any] = {}


def is_available() -> bool:
    """Whether qpsolvers can use quadprog."""
    return qpsolvers_has(NAME)


def _iterations(sol: Any) -> int:
    it = getattr(sol, "extras", {}).get("iterations")
    return int(it[0]) if it is not None else -1


class Backend(QpsolversBackend):
    """quadprog behind the common backend interface."""

    def __init__(self, settings: Mapping[str, Any] | None = None) -> None:
        super().__init__(NAME, DEFAULT_SETTINGS, settings, iterations=_iterations)
