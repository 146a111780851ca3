"""quadprog (Goldfarb-Idnani dual active set, dense), called natively (``quadprog.solve_qp``).

Per :class:`~mpc.qp.problem.QPStructure`, once: the inverse ``R⁻¹`` of the Cholesky
factor of the Hessian (``P = RᵀR``), passed with ``factorized=True`` so quadprog does not
factorise ``P`` at every step, and the constraint matrix in quadprog's form
``Cᵀx ≥ b`` with only the finite sides: ``C = [A_l; −A_u]ᵀ`` for the rows with a finite
lower resp. upper side (the selection is fixed with the structure, as in
:meth:`QPProblem.inequalities`; checked per step). Per step only ``b = [l_l; −u_u]`` is
built. No infinite or huge finite bound ever reaches quadprog. Its multipliers are mapped
back to the rows of ``A`` in OSQP's sign convention.

No settings (quadprog has none worth changing: any key raises at construction); exact up
to round-off. It needs a positive definite Hessian (``λ > 0`` or a full-rank ``G``). No
warm start (Goldfarb-Idnani starts from the unconstrained minimiser).

Calling ``solve_qp`` directly instead of through ``qpsolvers.solve_problem`` removes the
per-call conversion (stacking, negating and transposing ``G``) and the Cholesky of ``P``.
"""

from __future__ import annotations

import math
import time
from typing import Any, Mapping

import numpy as np

from ..problem import QPProblem, QPStructure, WarmStart
from ..solution import Solution, SolveStatus
from ._common import SetUpAhead, check_settings, failed, solved, without_rows

NAME = "quadprog"
DEFAULT_SETTINGS: dict[str, Any] = {}


def is_available() -> bool:
    """Whether ``quadprog`` can be imported."""
    try:
        import quadprog  # noqa: F401
    except ImportError:
        return False
    return True


class Backend(SetUpAhead):
    """quadprog behind the common backend interface (module docstring)."""

    name = NAME
    proves_infeasibility = True   # an active-set method (the chain tries it before phase 1)

    def __init__(self, settings: Mapping[str, Any] | None = None) -> None:
        import quadprog

        self.settings = check_settings(NAME, settings, {})
        self._solve_qp = quadprog.solve_qp
        self._structure: QPStructure | None = None

    def _is_set_up_for(self, structure: QPStructure) -> bool:
        return self._structure is structure

    def _set_up(self, problem: QPProblem) -> None:
        self._setup(problem.structure)

    def _setup(self, st: QPStructure) -> None:
        R = np.linalg.cholesky(st.P_dense).T          # P = RᵀR, R upper triangular
        self._Rinv = np.linalg.solve(R, np.eye(st.n))  # R⁻¹ (upper triangular)
        self._lo = np.flatnonzero(st.finite_l)
        self._up = np.flatnonzero(st.finite_u)
        A = st.A_dense
        self._C = np.array(np.concatenate([A[self._lo], -A[self._up]]).T)
        self._structure = st

    def solve(self, problem: QPProblem, warm: WarmStart | None = None) -> Solution:
        """Solve one QP; never raises for solver trouble (the status says what happened)."""
        st = problem.structure
        t0 = time.perf_counter()
        try:
            if self._structure is not st:
                self._setup(st)
            lo, up = self._lo, self._up
            if lo.size + up.size == 0:   # no finite row: the linear system P x = -q (eq 21)
                return without_rows(problem, NAME, t0)
            b = np.concatenate([problem.l[lo], -problem.u[up]])
            if not math.isfinite(float(b.sum())):
                G, h = problem.inequalities()   # this step's own finite rows (not expected)
                C, b = np.array(-G.T), -h
                lo = up = None
            else:
                C = self._C
            x, obj, _, iters, lag, _ = self._solve_qp(self._Rinv, -problem.q, C, b, 0, True)
        except ValueError as exc:
            msg = str(exc)
            status = (SolveStatus.INFEASIBLE if "no solution" in msg or "inconsistent" in msg
                      else SolveStatus.ERROR)
            return failed(problem, status, NAME, t0, cause=f"ValueError: {msg}")
        except Exception as exc:  # noqa: BLE001 - a backend failure must not stop the loop
            return failed(problem, SolveStatus.ERROR, NAME, t0, cause=f"{type(exc).__name__}: {exc}")
        y = None
        if lo is not None:
            y = np.zeros(st.n_rows)
            y[lo] = -lag[: lo.size]
            y[up] += lag[lo.size :]
        return solved(problem, np.asarray(x, dtype=float), NAME, t0, int(iters[0]), objective=obj, y=y)
