"""Shared adapter from :class:`~mpc.qp.problem.QPProblem` to ``qpsolvers.solve_problem``.

The constraints go to qpsolvers as ``G x ≤ h`` with only the finite rows
(:meth:`QPProblem.inequalities`, selected per step from the actual ``l``/``u``), no ``lb``/
``ub`` and no equality rows, so no backend ever sees an infinite or huge finite bound.
qpsolvers does not take dual warm starts; the primal warm start goes in as ``initvals``
(backends that ignore it say so in their module). A QP without any finite row is the
linear system ``P x = −q`` (eq 21) and is solved with numpy, without calling the solver
(qpsolvers' own unconstrained path rejects some of these well-posed problems).
"""

from __future__ import annotations

import time
from typing import Any, Callable, Mapping

import numpy as np
import scipy.sparse as sp

from ..problem import QPProblem, WarmStart
from ..solution import Solution, SolveStatus
from ._common import SettingRule, check_settings, failed, solved, without_rows


def qpsolvers_has(name: str) -> bool:
    """Whether qpsolvers is installed and lists ``name`` among its available solvers."""
    try:
        import qpsolvers
    except ImportError:
        return False
    return name in qpsolvers.available_solvers


class QpsolversBackend:
    """One qpsolvers solver behind the common backend interface.

    Parameters
    ----------
    name : str
        qpsolvers' solver name.
    defaults : mapping
        Default keyword settings, documented in each backend module.
    settings : mapping or None
        User settings merged over the defaults, checked against ``rules``.
    rules : mapping
        Accepted setting -> (check, what is allowed); an unknown key or a bad value raises
        :class:`~mpc.errors.MPCValueError` at construction.
    sparse : bool
        Hand CSC matrices to the solver (for solvers that want them).
    iterations : callable
        Extracts the iteration count from a ``qpsolvers.Solution`` (-1 if unknown).
    use_initvals : bool
        Pass the primal warm start as ``initvals``.
    """

    def __init__(
        self,
        name: str,
        defaults: Mapping[str, Any],
        settings: Mapping[str, Any] | None,
        rules: Mapping[str, tuple[SettingRule, str]],
        *,
        sparse: bool = False,
        iterations: Callable[[Any], int] = lambda sol: -1,
        use_initvals: bool = False,
    ) -> None:
        import qpsolvers

        self._qps = qpsolvers
        self.name = name
        self.settings = {**dict(defaults), **check_settings(name, settings, rules)}
        self._sparse = sparse
        self._iterations = iterations
        self._use_initvals = use_initvals

    def solve(self, problem: QPProblem, warm: WarmStart | None = None) -> Solution:
        """Solve one QP; exceptions of the solver become a failed :class:`Solution`."""
        st = problem.structure
        t0 = time.perf_counter()
        try:
            G, h = problem.inequalities()
            if h.size == 0:   # no finite row: the QP is the linear system P x = -q (eq 21)
                return without_rows(problem, self.name, t0)
            P: Any = st.P_dense.copy()  # solvers may write into P (read-only in the structure)
            if self._sparse:
                P = sp.csc_matrix(P)
                G = sp.csc_matrix(G)
            else:
                G = np.array(G)   # solvers may write into G (read-only in the structure)
            qp = self._qps.Problem(P, problem.q, G if h.size else None, h if h.size else None)
            init = warm.x if (warm is not None and self._use_initvals) else None
            sol = self._qps.solve_problem(qp, self.name, initvals=init, **self.settings)
        except Exception as exc:  # noqa: BLE001 - a backend failure must not stop the loop
            return failed(problem, SolveStatus.ERROR, self.name, t0, cause=f"{type(exc).__name__}: {exc}")
        it = int(self._iterations(sol))
        if not sol.found or sol.x is None:
            return failed(problem, SolveStatus.ERROR, self.name, t0, it, cause="the solver found no solution")
        return solved(problem, np.asarray(sol.x, dtype=float), self.name, t0, it)


def info_iter(sol: Any) -> int:
    """Iterations from ``extras["info"].iter`` (proxqp, piqp)."""
    info = getattr(sol, "extras", {}).get("info")
    return int(getattr(info, "iter", -1)) if info is not None else -1
