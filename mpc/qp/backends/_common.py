"""Pieces every backend module shares: the :class:`~mpc.qp.solution.Solution` of a solved,
a failed and a row-free QP, and the check of user settings (no logic of a particular
solver)."""

from __future__ import annotations

import math
import time
from typing import Any, Callable, Mapping

import numpy as np

from ...errors import MPCTypeError, MPCValueError
from ..problem import QPProblem
from ..solution import SolveStatus, Solution

__all__ = ["SettingRule", "check_settings", "failed", "solved", "without_rows"]

SettingRule = Callable[[Any], bool]
"""A predicate on one setting's value, with its description in the rules table."""


def check_settings(backend: str, settings: Mapping[str, Any] | None,
                   rules: Mapping[str, tuple[SettingRule, str]]) -> dict[str, Any]:
    """Validate user settings against a backend's table of accepted keys.

    Parameters
    ----------
    backend : str
        Backend name, for the message.
    settings : mapping or None
        The user's settings.
    rules : mapping
        Accepted key -> (predicate on the value, what is allowed).

    Returns
    -------
    dict
        The settings, unchanged.

    Raises
    ------
    MPCTypeError
        ``settings`` is not a mapping.
    MPCValueError
        An unknown key (the message lists the accepted ones) or a value its rule rejects
        (the message names the key and what is allowed).
    """
    if settings is None:
        return {}
    if not isinstance(settings, Mapping):
        raise MPCTypeError(f"solver_settings must be a mapping or None, got {type(settings).__name__}")
    unknown = sorted(set(settings) - set(rules), key=str)
    if unknown:
        raise MPCValueError(f"unknown {backend} setting(s) {unknown}; accepted: {', '.join(sorted(rules))}")
    for key, value in settings.items():
        ok, allowed = rules[key]
        try:
            good = bool(ok(value))
        except (TypeError, ValueError):
            good = False
        if not good:
            raise MPCValueError(f"{backend} setting {key!r} must be {allowed}, got {value!r}")
    return dict(settings)


def is_int(lo: int, hi: float = math.inf) -> SettingRule:
    """Predicate: an int (not a bool) in ``[lo, hi]``."""
    return lambda v: isinstance(v, (int, np.integer)) and not isinstance(v, bool) and lo <= v <= hi


def is_real(lo: float, hi: float = math.inf, *, open_lo: bool = False, open_hi: bool = False) -> SettingRule:
    """Predicate: a finite real (not a bool) in the interval, ends open or closed."""
    def ok(v: Any) -> bool:
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
            return False
        x = float(v)
        if not math.isfinite(x):
            return False
        return (x > lo if open_lo else x >= lo) and (x < hi if open_hi else x <= hi)
    return ok


def is_bool(v: Any) -> bool:
    """Predicate: a bool (or 0/1)."""
    return isinstance(v, (bool, np.bool_)) or (isinstance(v, int) and v in (0, 1))


def failed(problem: QPProblem, status: SolveStatus, name: str, t0: float, iterations: int = -1,
           cause: str = "") -> Solution:
    """A failed solve: NaN moves and the status (and cause) that say why."""
    return Solution(du=np.full(problem.structure.n_du, math.nan), status=status, iterations=iterations,
                    solve_time=time.perf_counter() - t0, backend=name, cause=cause, problem=problem)


def solved(problem: QPProblem, x: np.ndarray, name: str, t0: float, iterations: int,
           objective: float | None = None, y: np.ndarray | None = None,
           status: SolveStatus = SolveStatus.SOLVED) -> Solution:
    """A solution from the solver's primal point ``x`` (and dual ``y`` in OSQP's sign
    convention, if known); ``ERROR`` if ``x`` has the wrong shape or is not finite.
    ``objective`` is the solver's ``½xᵀPx + qᵀx`` at ``x`` (computed here if None)."""
    dt = time.perf_counter() - t0
    st = problem.structure
    x = np.asarray(x, dtype=float)
    if x.shape != (st.n,) or not math.isfinite(float(x.sum())):
        return Solution(du=np.full(st.n_du, math.nan), status=SolveStatus.ERROR, iterations=iterations,
                        solve_time=dt, backend=name, cause="non-finite or misshaped solution", problem=problem)
    if y is not None and not math.isfinite(float(np.sum(y))):
        y = None
    obj = problem.objective(x) if objective is None else float(objective)
    return Solution(du=x[: st.n_du].copy(), status=status, iterations=iterations, solve_time=dt,
                    objective=obj, backend=name, x=x, y=y, problem=problem)


def without_rows(problem: QPProblem, name: str, t0: float) -> Solution:
    """A QP without any finite row: the linear system ``P x = −q`` (eq 21), by numpy."""
    x = -(problem.structure.P_inv @ problem.q)
    return solved(problem, x, name, t0, 0, y=np.zeros(0))


class SetUpAhead:
    """Mixin of the backends that set their solver up once per QP structure (osqp, daqp,
    quadprog): :meth:`prepare` runs that setup ahead of the first solve. A backend says
    whether it is set up for a structure (:meth:`_is_set_up_for`) and how to set up
    (:meth:`_set_up`)."""

    def prepare(self, problem: QPProblem) -> None:
        """Set the solver up for ``problem``'s structure now (the controller's chain calls
        this at construction), so that the first control step that needs the solver does
        not pay for the setup; nothing happens when it is already set up for it.

        Parameters
        ----------
        problem : QPProblem
            Any QP of the structure (its vectors only need ``l <= u``).
        """
        if not self._is_set_up_for(problem.structure):
            self._set_up(problem)

    def _is_set_up_for(self, structure: Any) -> bool:   # pragma: no cover - each backend's
        raise NotImplementedError

    def _set_up(self, problem: QPProblem) -> None:      # pragma: no cover - each backend's
        raise NotImplementedError
