"""Constrained DMC: the paper's DMC (eqs 11-21) with voltage, slew and stroke limits, one
dense QP per sample (formulation in :mod:`mpc.qp.formulation`).

:class:`ConstrainedDMC` inherits the dynamic matrix, the free response and the history of
:class:`mpc.dmc.DMC` and replaces only the choice of the move: instead of eq 21 it solves
the QP with the chosen backend, warm-started from the previous solution shifted by one step.

Safety: when the backend fails (an exception, a status other than ``"solved"``, a budget
exceeded, NaN) or returns a plan that breaks the hard limits by more than
``HARD_TOL`` (1e-4 V), the move is the closed form of eq 21 projected onto the voltage and
slew limits (:meth:`Constraints.clip_move`), the :class:`~mpc.qp.solution.Solution` is
marked ``fallback=True`` with a status that says why, and :attr:`ConstrainedDMC.fallback_count`
is incremented. The applied move always passes through ``clip_move`` as the final guard, so
:meth:`step` never raises for solver trouble and never returns NaN or a command outside the
hard limits.
"""

from __future__ import annotations

import logging
import math
from typing import Any, Mapping

import numpy as np
from numpy.typing import ArrayLike

from ._validation import check_real
from .constraints import Constraints
from .dmc import DMC
from .errors import MPCTypeError, MPCValueError
from .qp.backends import QPBackend, make_backend
from .qp.formulation import DenseQP, QPProblem, WarmStart
from .qp.solution import SOLVED, Solution
from .step_response import StepResponse

__all__ = ["ClippedDMC", "ConstrainedDMC", "HARD_TOL", "projected_plan"]

logger = logging.getLogger(__name__)

HARD_TOL = 1e-4
"""Tolerance (V) of the hard-limit check on a backend's plan before it is accepted.

0.1 mV, a twenty-fifth of the 2.4 mV step of a 12-bit DAQ on 0-10 V: an iterative solver's
plan that misses a limit by a few µV (seen with OSQP at its tightest stage) is accepted, and
the applied move is projected exactly by :meth:`Constraints.clip_move` anyway; a plan
that breaks a limit by more is rejected and the fallback is used."""


def projected_plan(plan: np.ndarray, u_prev: float, constraints: Constraints) -> np.ndarray:
    """Project a plan of moves (e.g. eq 21's) move by move onto the hard limits.

    Each move goes through :meth:`Constraints.clip_move` from the command the previous
    projected moves reach, so the result keeps ``u`` and ``Δu`` within their limits over
    the whole horizon (non-finite moves become 0).
    """
    du = np.empty(len(plan))
    u = u_prev
    for j, d in enumerate(plan):
        dj = constraints.clip_move(float(d) if math.isfinite(d) else 0.0, u)
        du[j] = dj
        u += dj
    return du


class ClippedDMC(DMC):
    """Unconstrained DMC (eq 21) whose move is projected onto the hard limits afterwards.

    What a practitioner gets by clipping the paper's controller to the DAQ range and a slew
    limit: the same move as :class:`ConstrainedDMC`'s fallback. The stroke limits of
    ``constraints`` are not used (eq 21 does not know them). Parameters as for
    :class:`ConstrainedDMC`, without the solver.

    Parameters
    ----------
    model : StepResponse
        Step-response model (eq 11); an integrating one uses the increment form of the
        free response, as in :class:`~mpc.dmc.DMC`.
    p : int
        Prediction horizon, ``>= 1`` (the paper's best trial: 20).
    m : int
        Control horizon, ``1 <= m <= p``.
    lam : float
        Move-suppression weight λ of eq 20, finite and ``>= 0`` (the paper's λ = 80 is for
        mm and V).
    constraints : Constraints
        Hard limits applied to the eq 21 move by :meth:`Constraints.clip_move`: the
        voltage range ``[u_min, u_max]`` [V] (it also bounds ``u0``) and the slew limits
        ``du_min`` / ``du_max`` [V per sample]. Its stroke limits ``y_min`` / ``y_max`` are
        ignored.
    u0 : float, optional
        Command [V] before the first step, within ``[u_min, u_max]``. Default 0.0 (the
        bench's neutral is 5.0 V).
    N : int or None, optional
        Model horizon (number of past moves kept), ``>= 1``; default ``model.N``, as for
        :class:`~mpc.dmc.DMC`.

    Raises
    ------
    MPCTypeError
        ``constraints`` is not a :class:`Constraints` (or ``model`` not a StepResponse).
    MPCValueError
        A horizon, ``lam`` or ``u0`` outside its range.
    """

    def __init__(self, model: StepResponse, p: int, m: int, lam: float, constraints: Constraints,
                 u0: float = 0.0, N: int | None = None) -> None:
        if not isinstance(constraints, Constraints):
            raise MPCTypeError(f"constraints must be a Constraints, got {type(constraints).__name__}")
        super().__init__(model, p, m, lam, u0=u0, u_min=constraints.u_min, u_max=constraints.u_max, N=N)
        self.constraints = constraints

    def _choose_move(self, f: np.ndarray, w: np.ndarray) -> float:
        """``K[0] @ (w − f)`` through :meth:`Constraints.clip_move`."""
        return self.constraints.clip_move(float(self._k0 @ (w - f)), self._u)

    def __repr__(self) -> str:
        return f"ClippedDMC(p={self.p}, m={self.m}, lam={self.lam}, constraints={self.constraints!r})"


class ConstrainedDMC(DMC):
    """DMC with limits, solving the dense QP of :mod:`mpc.qp.formulation` at every sample.

    Parameters
    ----------
    model : StepResponse
        Step-response model (eq 11).
    p, m : int
        Prediction and control horizons, ``1 <= m <= p``.
    lam : float
        Move weight λ of eq 20, ``>= 0``.
    constraints : Constraints
        Voltage, slew and stroke limits; the voltage limits also bound ``u0``.
    solver : str, optional
        QP backend (:func:`mpc.qp.available_backends`), default ``"osqp"``. An unknown or
        uninstalled one raises :class:`~mpc.errors.SolverNotAvailableError` naming the
        available ones.
    u0 : float, optional
        Command before the first step, within ``[u_min, u_max]``. Default 0.0.
    solver_settings : mapping, optional
        Settings merged over the backend's defaults (see its module).
    N : int or None, optional
        Model horizon, as for :class:`~mpc.dmc.DMC`.
    unconstrained_first : bool, optional
        Before calling the backend, check whether the eq 21 plan ``K (w − f)`` (with slack
        0) satisfies every limit; if so it **is** the QP's solution (all multipliers zero
        but the slack sign's) and the backend is skipped (``backend="eq21"``, 0 iterations).
        Exact, and cheap when the limits are inactive most of the time; off by default so
        that every step exercises the chosen backend.

    Attributes
    ----------
    constraints : Constraints
    qp : DenseQP
        The QP builder (fixed matrices).
    backend : QPBackend
        The backend object (keeps OSQP's setup between steps).
    fallback_count : int
        Number of steps since construction or :meth:`reset` that used the fallback.
    last_solution : Solution or None
        The solution of the last :meth:`solve` (and so of the last :meth:`step`).
    last_problem : QPProblem or None
        The QP of the last :meth:`solve` (for analysis, e.g. its active set).
    """

    def __init__(
        self,
        model: StepResponse,
        p: int,
        m: int,
        lam: float,
        constraints: Constraints,
        solver: str = "osqp",
        u0: float = 0.0,
        solver_settings: Mapping[str, Any] | None = None,
        N: int | None = None,
        unconstrained_first: bool = False,
    ) -> None:
        if not isinstance(constraints, Constraints):
            raise MPCTypeError(f"constraints must be a Constraints, got {type(constraints).__name__}")
        if not isinstance(unconstrained_first, bool):
            raise MPCTypeError(f"unconstrained_first must be a bool, got {type(unconstrained_first).__name__}")
        if solver_settings is not None and not isinstance(solver_settings, Mapping):
            raise MPCTypeError(f"solver_settings must be a mapping or None, got {type(solver_settings).__name__}")
        super().__init__(model, p, m, lam, u0=u0, u_min=constraints.u_min, u_max=constraints.u_max, N=N)
        self.constraints = constraints
        self.solver = solver
        self.backend: QPBackend = make_backend(solver, solver_settings)
        self.qp = DenseQP(self.G, self.lam, constraints)
        self.unconstrained_first = unconstrained_first

    def reset(self, u0: float | None = None) -> None:
        """Forget the history and the warm start; zero :attr:`fallback_count`.

        Parameters
        ----------
        u0 : float or None, optional
            Command [V] taken as applied before the next step, finite and within the
            voltage limits ``[u_min, u_max]`` of ``constraints``; ``None`` (default) uses
            the constructor's ``u0``.

        Raises
        ------
        MPCValueError
            ``u0`` outside ``[u_min, u_max]`` or not finite (see :meth:`DMC.reset`).
        """
        super().reset(u0)
        self.fallback_count = 0
        self.last_solution: Solution | None = None
        self.last_problem: QPProblem | None = None
        self._warm: WarmStart | None = None

    # ------------------------------------------------------------------ one QP
    def solve(self, f: ArrayLike, w: float | ArrayLike, u_prev: float) -> Solution:
        """Solve the QP for a free response, setpoints and previous command.

        Parameters
        ----------
        f : array_like, shape (p,)
            Free response ``f(t+1..t+p)`` (mm), finite.
        w : float or array_like
            Setpoint, scalar or length ``p`` (mm), finite.
        u_prev : float
            Command applied at the previous sample (V), finite.

        Returns
        -------
        Solution
            ``du`` has length m. On solver trouble it is the fallback plan (eq 21 projected
            onto the hard limits move by move) with ``fallback=True``.
        """
        fv = np.asarray(f, dtype=float)
        if fv.shape != (self.p,) or not np.all(np.isfinite(fv)):
            raise MPCValueError(f"f must be a finite array of length p = {self.p}, got shape {fv.shape}")
        wv = self._setpoint_vector(w)
        u_prev = check_real("u_prev", u_prev)
        return self._solve(fv, wv, u_prev)

    def _eq21_if_feasible(self, problem: QPProblem, f: np.ndarray, w: np.ndarray) -> Solution | None:
        """The eq 21 plan as the QP's solution when it breaks no limit, else None."""
        st = problem.structure
        x = np.zeros(st.n)
        x[: self.m] = self.K @ (w - f)
        if problem.violation(x) > 0.0:
            return None
        y = np.zeros(st.n_rows)
        if st.n_slack:
            y[st.rows.slack] = -problem.q[self.m]
        return Solution(du=x[: self.m].copy(), status=SOLVED, iterations=0, solve_time=0.0, slack=0.0,
                        objective=problem.objective(x), backend="eq21", x=x, y=y)

    def _solve(self, f: np.ndarray, w: np.ndarray, u_prev: float) -> Solution:
        problem = self.qp.problem(f, w, u_prev)
        if self.unconstrained_first:
            sol = self._eq21_if_feasible(problem, f, w)
            if sol is not None:
                self._warm = self.qp.shift(sol.x, sol.y)
                self.last_solution, self.last_problem = sol, problem
                return sol
        warm = self._warm if (self._warm is not None and self._warm.x.shape == (problem.structure.n,)) else None
        try:
            sol = self.backend.solve(problem, warm)
        except Exception as exc:  # noqa: BLE001 - step must never raise for solver trouble
            sol = Solution(du=np.full(self.m, math.nan), status=f"error: {type(exc).__name__}: {exc}",
                           backend=self.solver)
        reason = None
        if sol.status != SOLVED:
            reason = sol.status
        elif not (isinstance(sol.du, np.ndarray) and sol.du.shape == (self.m,)):
            reason = "nan_solution"
        else:
            v = self.qp.hard_violation(sol.du, u_prev)   # inf exactly when du is not finite
            if v == math.inf:
                reason = "nan_solution"
            elif v > HARD_TOL:
                reason = f"hard limits violated by {v:.3g} V"
        if reason is None:
            self._warm = self.qp.shift(sol.x, sol.y) if sol.x is not None else None
        else:
            logger.debug("constrained DMC fallback: %s", reason)
            self._warm = None
            sol = self._fallback(f, w, u_prev, sol, reason)
        self.last_solution = sol
        self.last_problem = problem
        return sol

    def _fallback(self, f: np.ndarray, w: np.ndarray, u_prev: float, failed: Solution, reason: str) -> Solution:
        """Eq 21 plan, projected move by move onto the voltage and slew limits."""
        du = projected_plan(self.K @ (w - f), u_prev, self.constraints)
        return Solution(
            du=du, status=f"fallback: {reason}", iterations=failed.iterations, solve_time=failed.solve_time,
            slack=0.0, objective=math.nan, fallback=True, backend=failed.backend or self.solver,
        )

    # ------------------------------------------------------------------ DMC hook
    def _choose_move(self, f: np.ndarray, w: np.ndarray) -> float:
        """First move of the QP solution (or of the fallback), through ``clip_move``."""
        sol = self._solve(f, w, self._u)
        if sol.fallback:
            self.fallback_count += 1
        d = float(sol.du[0])
        if not math.isfinite(d):  # cannot happen after _solve; kept as the last guard
            d = 0.0
        return self.constraints.clip_move(d, self._u)

    def __repr__(self) -> str:
        return (f"ConstrainedDMC(p={self.p}, m={self.m}, lam={self.lam}, solver={self.solver!r}, "
                f"constraints={self.constraints!r}, u_prev={self._u})")
