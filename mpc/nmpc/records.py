"""Records of the nonlinear MPC: one per solve, plus running counters.

Plain frozen dataclasses, no CasADi import, so that results can be pickled and compared.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["SolveRecord", "NMPCCounters"]


@dataclass(frozen=True)
class SolveRecord:
    """Outcome of one :meth:`mpc.nmpc.NonlinearMPC.step`.

    Parameters
    ----------
    status : str
        The solver's return status (e.g. ``"Solve_Succeeded"`` for IPOPT), or
        ``"exception: ..."`` when the solver raised.
    success : bool
        Whether the solution was accepted (converged, or for ``solver="rti"`` one finite
        SQP step); when False the move came from the fallback.
    iterations : int
        Solver iterations of this solve (``-1`` when unknown).
    solve_time : float
        Wall-clock time of the solver call in seconds (``time.perf_counter``).
    fallback : bool
        Whether the returned move is the fallback (the next move of the last accepted plan,
        projected onto the hard limits).
    u : float
        The command returned, V.
    cost : float
        Objective value of the accepted solution (NaN on fallback).
    """

    status: str
    success: bool
    iterations: int
    solve_time: float
    fallback: bool
    u: float
    cost: float


@dataclass(frozen=True)
class NMPCCounters:
    """Running totals of a controller since construction or the last ``reset``.

    Parameters
    ----------
    steps : int
        Calls of ``step``.
    failures : int
        Solves not accepted (non-converged, infeasible, exception or non-finite result);
        each one's move is a fallback (see :attr:`fallbacks`).
    total_iterations : int
        Sum of solver iterations.
    holds : int, optional
        Fallbacks with no accepted plan left: the command returned to ``u0`` and held,
        which does not control the piston. Default 0.
    relaxed : int, optional
        Steps with hard stroke limits whose hard problem had no accepted solution (the
        limits cannot be met from this state, e.g. the piston already past one) and whose
        move came from the minimum-violation problem (the stroke limits softened) instead;
        not failures: the move is an optimised plan. Default 0.
    """

    steps: int
    failures: int
    total_iterations: int
    holds: int = 0
    relaxed: int = 0

    @property
    def fallbacks(self) -> int:
        """Moves taken from the fallback: one per failure (an alias of :attr:`failures`)."""
        return self.failures
