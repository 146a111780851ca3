"""Constrained multivariable DMC: the block cost of :mod:`mpc.qp.block_dmc` with per-axis
voltage, slew and stroke limits and joint limits on the inputs, down the same chain as one
axis (:mod:`mpc.qp.chain`): eq 21 in block form when it breaks no limit (then it is the QP's
solution), else the chosen backend warm-started, the lexicographic softening of the stroke
limits (:mod:`mpc.qp.min_violation`), an exact second solver, the minimum-violation or a
braking plan. The applied moves pass through :func:`mpc.constraints.clip_moves`, so no step
returns a command outside the hard limits.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from typing import Any, Mapping

import numpy as np
from numpy.typing import ArrayLike

from ...constraints import Constraints, clip_moves
from ...errors import MPCTypeError, MPCValueError
from ...qp.backends import QPBackend, make_backend
from ...qp.block_dmc import BlockQP
from ...qp.chain import SolveChain
from ...qp.problem import QPProblem, WarmStart
from ...qp.solution import Solution
from .dmc import MultivariableDMC

__all__ = ["ConstrainedMultivariableDMC"]

logger = logging.getLogger(__name__)


def _decade(n: int) -> bool:
    """Whether ``n`` is 1, 10, 100, ... (the deterministic rate limit of the warnings)."""
    return n == 10 ** int(round(math.log10(n)))


class ConstrainedMultivariableDMC(MultivariableDMC):
    """Multivariable DMC with limits, one block QP per step when a limit is active.

    Parameters
    ----------
    model : StepResponse or grid of StepResponse
        Multivariable step response (:class:`MultivariableDMC`).
    p, m : int
        Prediction and control horizons (m per input), ``1 <= m <= p``.
    lam : float
        Move weight λ, ``>= 0``.
    constraints : Constraints
        Per-axis (or scalar) voltage, slew and stroke limits and joint limits
        (:class:`~mpc.constraints.JointLimits`); the voltage and joint limits also bound
        ``u0``. Stroke limits are softened lexicographically as for one axis.
    solver : str, optional
        QP backend (:func:`mpc.qp.available_backends`), default ``"osqp"``.
    u0 : float, array_like or None, optional
        Commands before the first step (V). Default None: neutral (5 V) where the range
        holds it, else the range's middle.
    solver_settings : mapping, optional
        Settings merged over the backend's defaults.
    N : int or None, optional
        Model horizon, as for :class:`MultivariableDMC`.
    unconstrained_first : bool, optional
        Use eq 21's plan without the backend when it breaks no limit (default True).
    output_weights, move_weights : float, array_like or None, optional
        Per-output and per-input weights (:class:`MultivariableDMC`).
    contour_weight : float, optional
        κ ``>= 1``: how much more the error normal to the previewed path weighs than the lag
        along it (:mod:`mpc.contour_error`). Default 1 (none).

    Attributes
    ----------
    qp : BlockQP
        The QP builder.
    backend : QPBackend
        The backend object.
    chain : SolveChain
        The chain from QP to applicable plan.
    fallback_count, relaxed_count : int
        Steps since construction or :meth:`reset` that used a fallback / relaxed a stroke limit.
    fallback_causes, path_counts : collections.Counter
        Fallback steps by cause; steps by the way their plan came (:attr:`Solution.path`).
    relaxed_excursion_max : float
        The largest predicted excursion beyond a stroke limit of the relaxed plans (mm).
    last_solution : Solution or None
        The solution of the last step.
    """

    def __init__(self, model: Any, p: int, m: int, lam: float, constraints: Constraints, solver: str = "osqp",
                 u0: ArrayLike | None = None, solver_settings: Mapping[str, Any] | None = None, N: int | None = None,
                 unconstrained_first: bool = True, output_weights: ArrayLike | None = None,
                 move_weights: ArrayLike | None = None, contour_weight: float = 1.0) -> None:
        if not isinstance(constraints, Constraints):
            raise MPCTypeError(f"constraints must be a Constraints, got {type(constraints).__name__}")
        if not isinstance(unconstrained_first, bool):
            raise MPCTypeError(f"unconstrained_first must be a bool, got {type(unconstrained_first).__name__}")
        self.constraints = constraints
        super().__init__(model, p, m, lam, u0=u0, N=N, output_weights=output_weights, move_weights=move_weights,
                         contour_weight=contour_weight, constraints=constraints)
        self.solver = solver
        self.backend: QPBackend = make_backend(solver, solver_settings)
        self.qp = BlockQP(self.G, self.ny, self.nu, self.lam, constraints, self.q, self.r)
        self.chain = SolveChain(self.qp, self.backend, unconstrained_first=unconstrained_first)
        self._in_place = callable(getattr(self.backend, "update_structure", None))

    def _check_u(self, u: ArrayLike, name: str) -> np.ndarray:
        """Commands within the voltage and the joint limits."""
        v = super()._check_u(u, name)
        jl = self.constraints.joint
        if jl is not None and jl.violation(v) > 0.0:
            raise MPCValueError(f"{name} = {v} breaks the joint limits of constraints by {jl.violation(v):.3g} V")
        return v

    def reset(self, u0: ArrayLike | None = None) -> None:
        """Forget the history and the warm start; zero the counters.

        Parameters
        ----------
        u0 : float, array_like or None, optional
            Commands before the next step (V), within the voltage and joint limits.
        """
        super().reset(u0)
        self.fallback_count = 0
        self.fallback_causes: Counter[str] = Counter()
        self.path_counts: Counter[str] = Counter()
        self.relaxed_count = 0
        self.relaxed_excursion_max = 0.0
        self.last_solution: Solution | None = None
        self._warm: WarmStart | None = None

    def solve(self, f: ArrayLike, w: float | ArrayLike, u_prev: ArrayLike) -> Solution:
        """Solve one step's QP for a free response, setpoints and previous commands.

        Parameters
        ----------
        f : array_like, shape (ny·p,)
            Free response, output by output (mm).
        w : float or array_like
            Setpoints (:meth:`setpoints`).
        u_prev : array_like, shape (nu,)
            Commands at the previous sample (V).

        Returns
        -------
        Solution
            ``du`` of length ``nu·m``, input by input.
        """
        fv = np.asarray(f, dtype=float)
        if fv.shape != (self.ny * self.p,) or not np.all(np.isfinite(fv)):
            raise MPCValueError(f"f must be a finite array of length ny·p = {self.ny * self.p}, got shape {fv.shape}")
        up = np.asarray(u_prev, dtype=float)
        if up.shape != (self.nu,) or not np.all(np.isfinite(up)):
            raise MPCValueError(f"u_prev must be {self.nu} finite commands, got {u_prev!r}")
        return self._solve(fv, self.setpoints(w), up)

    def _solve(self, f: np.ndarray, w: np.ndarray, u_prev: np.ndarray) -> Solution:
        problem: QPProblem = self.qp.problem(f, w.T.reshape(-1), u_prev, self._weights(w))
        if (self._in_place and problem.structure is not self.qp.structure
                and self.qp.unconstrained_step(problem) is None):
            self.backend.update_structure(problem.structure)   # a contour-weighted P: OSQP's update(Px=)
        warm = self._warm if (self._warm is not None and self._warm.x.shape == (problem.structure.n,)) else None
        sol = self.chain.solve(problem, u_prev, warm)
        self._warm = self.qp.shift(sol.x, sol.y) if sol.x is not None else None
        self.last_solution = sol
        return sol

    def _choose_move(self, f: np.ndarray, w: np.ndarray) -> np.ndarray:
        """The first move of every input of the chain's plan, through ``clip_moves``."""
        sol = self._solve(f, w, self._u)
        self._count(sol)
        return clip_moves(self.constraints, sol.du[self._first], self._u)

    def _count(self, sol: Solution) -> None:
        """Count the step's path, a relaxed stroke limit and a fallback (logged at the 1st,
        10th, 100th, ... of each cause)."""
        self.path_counts[sol.path] += 1
        if sol.slack > 0.0:
            self.relaxed_count += 1
            self.relaxed_excursion_max = max(self.relaxed_excursion_max, float(sol.slack))
        if sol.fallback:
            self.fallback_count += 1
            cause = sol.cause.split(":", 1)[0] or "unknown"
            self.fallback_causes[cause] += 1
            if _decade(self.fallback_causes[cause]):
                logger.warning("multivariable DMC: fallback #%d for cause %r (%s), plan from %r",
                               self.fallback_causes[cause], cause, sol.cause, sol.path)

    def __repr__(self) -> str:
        return (f"ConstrainedMultivariableDMC(ny={self.ny}, nu={self.nu}, p={self.p}, m={self.m}, lam={self.lam}, "
                f"contour_weight={self.contour_weight}, solver={self.solver!r})")
