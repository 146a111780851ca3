"""DAQP (dual active-set, dense), used natively through its reusable ``daqp.Model``.

Set up once per :class:`~mpc.qp.problem.QPStructure` (``H``, the constraint matrix and
DAQP's factorisations), then per step only ``Model.update(f=, bupper=, blower=)`` and
``solve()``. The model keeps its working set from the previous solve, which is DAQP's warm
start (the ``warm`` argument is not needed). What it gets:

* the rows of ``A`` that are unit rows, one per variable (the slew limits on each move), as
  DAQP's *simple bounds*; all other rows as
  two-sided general rows ``blower ≤ A_i x ≤ bupper`` (no row is split in two);
* absent sides as DAQP's own infinity ``±1e30`` (``DAQP_INF`` in its C source, the value it
  tests to recognise a side as absent; qpsolvers hands it the same), no other large number;
* its multipliers mapped back to the rows of ``A``; DAQP's sign convention is OSQP's
  (``y > 0`` at an upper bound, ``y < 0`` at a lower one).

Defaults: DAQP's own tolerances (``primal_tol = 1e-6``): an active-set solution is exact up
to round-off; ``iter_limit = 1000``. Settings are checked at construction against DAQP's own list of
settings (an unknown key raises :class:`~mpc.errors.MPCValueError` naming the accepted ones).
After a failure the model is set up again from scratch at the next call.

Calling the model directly instead of ``qpsolvers.solve_problem`` removes the per-call
conversion and the setup of a new workspace at every step.
"""

from __future__ import annotations

import time
from typing import Any, Mapping

import numpy as np

from ...errors import MPCValueError
from ..problem import QPProblem, QPStructure, WarmStart
from ..solution import Solution, SolveStatus
from ._common import SetUpAhead, check_settings, failed, is_int, is_real, solved, without_rows

NAME = "daqp"
DEFAULT_SETTINGS: dict[str, Any] = {"iter_limit": 1000}
"""Settings handed to ``daqp.Model.settings`` (merged with the user's)."""

DAQP_INF = 1e30
"""DAQP's representation of an absent side (``DAQP_INF``)."""

_EXITFLAGS = {-1: SolveStatus.INFEASIBLE, -4: SolveStatus.ITERATION_LIMIT}
"""DAQP exit flags with a status of their own; other negative flags are ``ERROR``."""

_TOL = (is_real(0.0, open_lo=True), "a real > 0")
RULES = {
    "primal_tol": _TOL, "dual_tol": _TOL, "zero_tol": _TOL, "pivot_tol": _TOL, "progress_tol": _TOL,
    "sing_tol": _TOL, "refactor_tol": _TOL, "fval_bound": _TOL,
    "cycle_tol": (is_int(0), "an int >= 0"), "iter_limit": (is_int(1), "an int >= 1"),
    "rel_subopt": (is_real(0.0), "a real >= 0"), "abs_subopt": (is_real(0.0), "a real >= 0"),
    "time_limit": (is_real(0.0), "a real >= 0 (seconds; 0: none)"),
}
"""Accepted settings (a subset of DAQP's ``Model.settings``) -> (check, what is allowed). The
proximal and soft-constraint settings are not accepted: this project's QP is strictly convex
and its softening is done outside the solver (:mod:`mpc.qp.min_violation`)."""


def is_available() -> bool:
    """Whether ``daqp`` (with its ``Model`` class) can be imported."""
    try:
        import daqp
    except ImportError:
        return False
    return hasattr(daqp, "Model")


def _simple_bound_rows(A: np.ndarray) -> np.ndarray | None:
    """Row indices ``r_j`` with ``A[r_j] = e_j`` for every variable j, or None if some
    variable has no unit row. Of several unit rows on one variable the last is taken (the
    slew row of the first move rather than the first voltage row); the others stay general."""
    n = A.shape[1]
    nz = A != 0.0
    unit = (nz.sum(axis=1) == 1) & (A.sum(axis=1) == 1.0)
    rows = np.full(n, -1)
    for r in np.flatnonzero(unit):
        rows[int(np.flatnonzero(nz[r])[0])] = r
    return rows if (rows >= 0).all() else None


class Backend(SetUpAhead):
    """DAQP behind the common backend interface (module docstring).

    Attributes
    ----------
    setups : int
        How many times a DAQP model was set up.
    """

    name = NAME
    proves_infeasibility = True   # an active-set method (the chain tries it before phase 1)

    def __init__(self, settings: Mapping[str, Any] | None = None) -> None:
        import daqp

        self._daqp = daqp
        self.settings = {**DEFAULT_SETTINGS, **check_settings(NAME, settings, RULES)}
        self._model: Any = None
        self._structure: QPStructure | None = None
        self._keep: tuple[np.ndarray, ...] = ()
        self._keep_step: tuple[np.ndarray, ...] = ()
        self.setups = 0

    def _is_set_up_for(self, structure: QPStructure) -> bool:
        return self._model is not None and self._structure is structure

    def _set_up(self, problem: QPProblem) -> None:
        self._setup(problem)

    def _setup(self, problem: QPProblem) -> None:
        st = problem.structure
        model = self._daqp.Model()
        A = st.A_dense
        simple = _simple_bound_rows(A)
        if simple is None:
            perm = np.arange(A.shape[0])
            general = perm
        else:
            general = np.setdiff1d(np.arange(A.shape[0]), simple)
            perm = np.concatenate([simple, general])
        self._perm = perm
        H = np.array(st.P_dense)              # DAQP keeps pointers into these: held below
        Ag = np.array(A[general], order="C")
        bu, bl = self._bounds(problem)
        sense = np.zeros(perm.size, dtype=np.intc)
        f = np.array(problem.q)
        flag = model.setup(H, f, Ag, bu, bl, sense)
        flag = flag[0] if isinstance(flag, tuple) else flag
        if flag < 0:
            raise MPCValueError(f"DAQP setup failed (exitflag {flag})")
        model.settings = dict(self.settings)
        self._keep = (H, Ag, sense)
        self._keep_step = (f, bu, bl)
        self._model, self._structure = model, st
        self.setups += 1

    def _bounds(self, problem: QPProblem) -> tuple[np.ndarray, np.ndarray]:
        bu = problem.u[self._perm]
        bl = problem.l[self._perm]
        np.minimum(bu, DAQP_INF, out=bu)
        np.maximum(bl, -DAQP_INF, out=bl)
        return bu, bl

    def solve(self, problem: QPProblem, warm: WarmStart | None = None) -> Solution:
        """Solve one QP; never raises for solver trouble (the status says what happened)."""
        st = problem.structure
        t0 = time.perf_counter()
        try:
            if not st.n_rows:
                return without_rows(problem, NAME, t0)
            if self._model is None or self._structure is not st:
                self._setup(problem)
            else:
                bu, bl = self._bounds(problem)
                q = problem.q
                flag = self._model.update(f=q, bupper=bu, blower=bl)
                if flag < 0:
                    raise MPCValueError(f"DAQP update failed (exitflag {flag})")
                self._keep_step = (q, bu, bl)
            x, fval, exitflag, info = self._model.solve()
        except Exception as exc:  # noqa: BLE001 - a backend failure must not stop the loop
            self._model = None
            return failed(problem, SolveStatus.ERROR, NAME, t0, cause=f"{type(exc).__name__}: {exc}")
        it = int(info.get("iterations", -1))
        if exitflag != 1:
            self._model = None   # start the next solve from scratch
            return failed(problem, _EXITFLAGS.get(int(exitflag), SolveStatus.ERROR), NAME, t0, it,
                          cause=f"DAQP exit flag {int(exitflag)}")
        y = np.empty(st.n_rows)
        y[self._perm] = info["lam"]
        return solved(problem, np.asarray(x, dtype=float), NAME, t0, it, objective=fval, y=y)
