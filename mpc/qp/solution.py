"""The result of one QP solve, the same for every backend, and its status."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

from .problem import KKTResiduals, QPProblem

__all__ = ["SOLVED", "Solution", "SolveStatus"]


class SolveStatus(str, Enum):
    """How a solve ended. A ``str`` enum: ``status == "solved"`` works as before.

    ``SOLVED``: an exact (verified) solution. ``INACCURATE``: the solver stopped with a point
    it could not verify. ``INFEASIBLE``: the (hard) problem has no solution.
    ``ITERATION_LIMIT`` / ``TIME_LIMIT``: the budget ran out. ``ERROR``: the solver raised or
    returned something unusable (NaN, wrong shape). ``FALLBACK``: the controller did not use
    the requested backend's answer; :attr:`Solution.cause` says why and :attr:`Solution.path`
    what it used instead.
    """

    SOLVED = "solved"
    INACCURATE = "inaccurate"
    INFEASIBLE = "infeasible"
    ITERATION_LIMIT = "iteration_limit"
    TIME_LIMIT = "time_limit"
    ERROR = "error"
    FALLBACK = "fallback"

    def __str__(self) -> str:
        return self.value


SOLVED = SolveStatus.SOLVED
"""Status of a solution that the controller may apply."""


@dataclass(frozen=True)
class Solution:
    """Outcome of one constrained-DMC QP.

    Attributes
    ----------
    du : numpy.ndarray, shape (m,)
        The planned moves ``Δu(t), …, Δu(t+m−1)`` in V; only ``du[0]`` is applied
        (receding horizon, as after eq 21).
    status : SolveStatus
        How the solve ended (:class:`SolveStatus`).
    iterations : int
        Solver iterations (-1 when the backend does not report them).
    solve_time : float
        Wall-clock time of the backend call, s (measured, never used to decide anything
        unless a time limit was set explicitly).
    slack : float
        The largest widening of a stroke bound, mm: 0 when the hard problem was feasible,
        else the peak predicted violation of the minimum-violation plan.
    objective : float
        ``½xᵀPx + qᵀx`` of the QP at the returned point (NaN if unknown).
    backend : str
        Name of what produced ``du`` (a backend, ``"eq21"`` or a fallback).
    x, y : numpy.ndarray or None
        Primal point (the moves) and dual point in OSQP's row convention, kept for the warm
        start of the next step (``None`` when unavailable).
    cause : str
        Why the status is not ``SOLVED`` (the failed backend's status and message); empty
        otherwise.
    path : str
        Which way through the controller's chain the plan came: ``"unconstrained"`` (eq 21
        breaks no limit), ``"qp"``, ``"relaxed"`` (minimum-violation relaxation),
        ``"exact_fallback"``, ``"min_violation"``, ``"brake"``, ``"eq21_projected"``;
        ``"qp"`` for a bare backend call.
    problem : QPProblem or None
        The QP this solution belongs to (for :meth:`residuals`).
    """

    du: np.ndarray
    status: SolveStatus
    iterations: int = -1
    solve_time: float = 0.0
    slack: float = 0.0
    objective: float = math.nan
    backend: str = ""
    x: np.ndarray | None = None
    y: np.ndarray | None = None
    cause: str = ""
    path: str = "qp"
    problem: QPProblem | None = None

    @property
    def fallback(self) -> bool:
        """Whether ``du`` is not the requested backend's answer (status ``FALLBACK``)."""
        return self.status is SolveStatus.FALLBACK

    @property
    def ok(self) -> bool:
        """Whether the status is ``SOLVED``."""
        return self.status is SolveStatus.SOLVED

    def residuals(self) -> KKTResiduals | None:
        """Primal, dual and complementarity residuals on :attr:`problem` (None without a
        problem or a dual point)."""
        if self.problem is None or self.x is None or self.y is None:
            return None
        return self.problem.residuals(self.x, self.y)

    def primal_residual(self) -> float:
        """Largest violation of the QP's rows at ``x`` (inf when unknown)."""
        if self.problem is None or self.x is None:
            return math.inf
        return self.problem.violation(self.x)

    def dual_residual(self) -> float:
        """Relative stationarity residual ``‖Px + q + Aᵀy‖∞`` (inf when unknown)."""
        r = self.residuals()
        return math.inf if r is None else r.dual

    def is_optimal(self, tol: float = 1e-7) -> bool:
        """Whether ``(x, y)`` satisfies the KKT conditions of :attr:`problem` within ``tol``.

        Parameters
        ----------
        tol : float, default 1e-7
            Relative tolerance (:meth:`QPProblem.is_optimal`).
        """
        if self.problem is None or self.x is None or self.y is None:
            return False
        return self.problem.is_optimal(self.x, self.y, tol)
