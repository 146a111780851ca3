"""The result of one QP solve, the same for every backend."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Solution", "SOLVED"]

SOLVED = "solved"
"""Status of a solution that the controller may apply."""


@dataclass(frozen=True)
class Solution:
    """Outcome of one constrained-DMC QP.

    Attributes
    ----------
    du : numpy.ndarray, shape (m,)
        The planned moves ``Δu(t), …, Δu(t+m−1)`` in V; only ``du[0]`` is applied
        (receding horizon, as after eq 21).
    status : str
        ``"solved"``, or why the solution was not usable (``"max_iter"``, ``"time_limit"``,
        ``"infeasible"``, ``"error: …"``, ``"hard limits violated by …"``, …). With
        ``fallback=True`` the status says why the fallback was taken.
    iterations : int
        Solver iterations (-1 when the backend does not report them).
    solve_time : float
        Wall-clock time of the backend call, s.
    slack : float
        The stroke slack ε (mm), 0 without soft stroke limits.
    objective : float
        ``½xᵀPx + qᵀx`` of the QP at the returned point (NaN if unknown).
    fallback : bool
        Whether ``du`` is the closed-form fallback (eq 21 projected on the hard limits)
        instead of the QP's solution.
    backend : str
        Name of the backend that produced it.
    x, y : numpy.ndarray or None
        Full primal point (moves and slack) and dual point in OSQP's row convention,
        kept for the warm start of the next step (``None`` when unavailable).
    """

    du: np.ndarray
    status: str
    iterations: int = -1
    solve_time: float = 0.0
    slack: float = 0.0
    objective: float = math.nan
    fallback: bool = False
    backend: str = ""
    x: np.ndarray | None = None
    y: np.ndarray | None = None

    @property
    def ok(self) -> bool:
        """Whether the backend reported success (before any hard-limit check)."""
        return self.status == SOLVED and not self.fallback
