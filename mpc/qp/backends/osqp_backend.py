"""OSQP (ADMM, sparse) through its public Python API (osqp 1.x), the way OSQP's documentation
recommends for MPC: ``setup`` once per :class:`~mpc.qp.problem.QPStructure`, then per solve
``update(q=, l=, u=)``, ``warm_start(x=, y=)`` and ``solve()``; a new model's matrices go in
with ``update(Px=, Ax=)`` when their pattern is unchanged (:meth:`Backend.update_structure`).

A translator only: it hands the problem to OSQP and OSQP's answer back as a
:class:`~mpc.qp.solution.Solution` (status, ``x``, ``y``, iterations, objective). It does not
verify the answer, retry or fall back: :class:`mpc.qp.chain.SolveChain` does that, once, for
every backend. What ran is OSQP: ``Solution.iterations`` are its ADMM iterations and
:attr:`Backend.polish_counts` how its own polish ended.

Defaults (:data:`DEFAULT_SETTINGS`): OSQP's polish on (it solves the reduced KKT system on
the active set ADMM found, which makes the answer exact up to round-off when it succeeds; it
fails where more rows are active than there are moves, e.g. a slew limit and the voltage
limit it runs into), warm start on, ρ adapted at a fixed interval, and termination judged
on OSQP's scaled problem (``scaled_termination``): the stroke rows are hundreds of mm where
the slew rows are fractions of a volt, so a tolerance relative to the unscaled ``‖Ax‖∞``
would let an unpolished answer break a slew row by millivolts. The budgets
are counts: ``max_iter`` ADMM iterations; OSQP's ``time_limit`` is off unless given (paced
real-time runs), and ``adaptive_rho_interval`` is fixed because OSQP's automatic choice (0)
depends on the measured setup time, so a busy machine would change the iterates. The same
inputs give the same answer on an idle and a loaded machine.

Nothing is printed: ``verbose`` must be False, and OSQP's polish, which prints "Polishing not
needed" from its C code whatever ``verbose`` says (osqp/osqp#785), runs with the C-level
standard output silenced (:func:`~mpc.qp._c_stdout.c_stdout_silenced`). Settings are checked
at construction against :data:`SETTING_RULES` (OSQP's own rules); an unknown key or a bad
value raises :class:`~mpc.errors.MPCValueError` naming it. Absent limits arrive as ``±inf``,
which OSQP clamps to its own ``OSQP_INFTY``.
"""

from __future__ import annotations

import time
from collections import Counter
from contextlib import nullcontext
from typing import Any, Mapping

import numpy as np

from .._c_stdout import c_stdout_silenced
from ..problem import QPProblem, QPStructure, WarmStart
from ..solution import Solution, SolveStatus
from ._common import SetUpAhead, check_settings, failed, is_bool, is_int, is_real, solved, without_rows

NAME = "osqp"

DEFAULT_SETTINGS: dict[str, Any] = {
    "eps_abs": 1e-5,
    "eps_rel": 1e-5,
    "polishing": True,
    "polish_refine_iter": 3,
    "max_iter": 4000,
    "check_termination": 10,
    "scaled_termination": True,
    "adaptive_rho": True,
    "adaptive_rho_interval": 25,
    "warm_starting": True,
    "scaling": 10,
    "verbose": False,
}
"""OSQP settings used unless the user gives others (module docstring; the benchmark that
chose them is ``docs/solver-benchmark.md``)."""

SETTING_RULES = {
    "eps_abs": (is_real(0.0), "a real >= 0"),
    "eps_rel": (is_real(0.0), "a real >= 0"),
    "eps_prim_inf": (is_real(0.0, open_lo=True), "a real > 0"),
    "eps_dual_inf": (is_real(0.0, open_lo=True), "a real > 0"),
    "rho": (is_real(0.0, open_lo=True), "a real > 0"),
    "sigma": (is_real(0.0, open_lo=True), "a real > 0"),
    "alpha": (is_real(0.0, 2.0, open_lo=True, open_hi=True), "a real in (0, 2)"),
    "delta": (is_real(0.0, open_lo=True), "a real > 0"),
    "max_iter": (is_int(1), "an int >= 1"),
    "check_termination": (is_int(0), "an int >= 0"),
    "polishing": (is_bool, "a bool"),
    "polish_refine_iter": (is_int(0), "an int >= 0"),
    "adaptive_rho": (is_bool, "a bool"),
    "adaptive_rho_interval": (is_int(1), "an int >= 1 (0, OSQP's timing-based choice, is not deterministic)"),
    "adaptive_rho_tolerance": (is_real(1.0), "a real >= 1"),
    "adaptive_rho_fraction": (is_real(0.0, open_lo=True), "a real > 0"),
    "warm_starting": (is_bool, "a bool"),
    "scaling": (is_int(0), "an int >= 0"),
    "scaled_termination": (is_bool, "a bool"),
    "check_dualgap": (is_bool, "a bool"),
    "verbose": (lambda v: v is False or v == 0, "False (library code prints nothing)"),
    "time_limit": (is_real(0.0, open_lo=True), "a real > 0 (seconds, for paced real-time runs)"),
}
"""Accepted settings -> (check, what is allowed)."""


def is_available() -> bool:
    """Whether ``osqp`` 1.x can be imported."""
    try:
        import osqp
    except ImportError:
        return False
    return int(str(getattr(osqp, "__version__", "0")).split(".")[0]) >= 1


class Backend(SetUpAhead):
    """OSQP behind the common backend interface (module docstring).

    Parameters
    ----------
    settings : mapping or None
        Merged over :data:`DEFAULT_SETTINGS`; checked against :data:`SETTING_RULES`.

    Attributes
    ----------
    setups : int
        How many times OSQP was set up.
    matrix_updates : int
        How many times :meth:`update_structure` replaced the matrix values in place.
    polish_counts : collections.Counter
        OSQP's ``info.status_polish`` of every solve (1 polished, 0 polish off, -1 failed,
        2 no active set found, ...).
    """

    name = NAME
    proves_infeasibility = False   # ADMM spends its budget on an infeasible QP (mpc.qp.chain)

    def __init__(self, settings: Mapping[str, Any] | None = None) -> None:
        import osqp

        self._osqp = osqp
        self.settings = {**DEFAULT_SETTINGS, **check_settings(NAME, settings, SETTING_RULES)}
        S = osqp.SolverStatus
        self._status = {
            int(S.OSQP_SOLVED): SolveStatus.SOLVED,
            int(S.OSQP_SOLVED_INACCURATE): SolveStatus.INACCURATE,
            int(S.OSQP_MAX_ITER_REACHED): SolveStatus.ITERATION_LIMIT,
            int(S.OSQP_TIME_LIMIT_REACHED): SolveStatus.TIME_LIMIT,
            int(S.OSQP_PRIMAL_INFEASIBLE): SolveStatus.INFEASIBLE,
            int(S.OSQP_PRIMAL_INFEASIBLE_INACCURATE): SolveStatus.INFEASIBLE,
        }
        self._quiet = c_stdout_silenced if self.settings["polishing"] else nullcontext
        self._solver: Any = None
        self._structure: QPStructure | None = None
        self.setups = 0
        self.matrix_updates = 0
        self.polish_counts: Counter[int] = Counter()

    def _is_set_up_for(self, structure: QPStructure) -> bool:
        return self._solver is not None and self._structure is structure

    def _set_up(self, problem: QPProblem) -> None:
        s = self._osqp.OSQP()
        s.setup(problem.P, problem.q, problem.A, problem.l, problem.u, **self.settings)
        self._solver, self._structure = s, problem.structure
        self.setups += 1

    def update_structure(self, structure: QPStructure) -> bool:
        """Take the matrices of ``structure`` into the set-up problem in place, with OSQP's
        public ``update(Px=, Ax=)`` (values only: OSQP keeps its scaling and refactors the
        KKT matrix), instead of a new setup at the next solve.

        Parameters
        ----------
        structure : QPStructure
            The new fixed part; its ``P`` and ``A`` must have the sparsity pattern (shape,
            ``indptr``, ``indices``) of the set-up problem's.

        Returns
        -------
        bool
            True when updated in place; False when nothing is set up yet or the pattern
            differs (the next :meth:`solve` then sets up, counted in :attr:`setups`).
        """
        old = self._structure
        if self._solver is None or old is None or not (_same_pattern(old.P, structure.P)
                                                       and _same_pattern(old.A, structure.A)):
            return False
        self._solver.update(Px=np.asarray(structure.P.data, dtype=float), Ax=np.asarray(structure.A.data, dtype=float))
        self._structure = structure
        self.matrix_updates += 1
        return True

    def solve(self, problem: QPProblem, warm: WarmStart | None = None) -> Solution:
        """Solve one QP from ``warm`` (a cold start from zero when None); never raises for
        solver trouble (the status says what happened).

        Parameters
        ----------
        problem : QPProblem
            The QP.
        warm : WarmStart or None, optional
            Primal and, when its length matches the rows, dual start.
        """
        st = problem.structure
        t0 = time.perf_counter()
        if not st.n_rows:
            return without_rows(problem, NAME, t0)
        try:
            if not self._is_set_up_for(st):
                self._set_up(problem)
            s = self._solver
            s.update(q=problem.q, l=problem.l, u=problem.u)
            x0 = np.zeros(st.n) if warm is None else warm.x
            y0 = warm.y if (warm is not None and warm.y is not None and warm.y.shape == (st.n_rows,)) \
                else np.zeros(st.n_rows)
            s.warm_start(x=x0, y=y0)
            with self._quiet():
                res = s.solve(raise_error=False)
        except Exception as exc:  # noqa: BLE001 - a backend failure must not stop the loop
            self._solver = None   # set up afresh at the next call
            return failed(problem, SolveStatus.ERROR, NAME, t0, cause=f"{type(exc).__name__}: {exc}")
        info = res.info
        self.polish_counts[int(info.status_polish)] += 1
        status = self._status.get(int(info.status_val), SolveStatus.ERROR)
        it = int(info.iter)
        if status is not SolveStatus.SOLVED:
            return failed(problem, status, NAME, t0, it, cause=str(info.status))
        return solved(problem, np.array(res.x, dtype=float), NAME, t0, it, objective=float(info.obj_val),
                      y=np.array(res.y, dtype=float))


def _same_pattern(a: Any, b: Any) -> bool:
    """Whether two CSC matrices have the same shape and sparsity pattern."""
    return (a.shape == b.shape and np.array_equal(a.indptr, b.indptr) and np.array_equal(a.indices, b.indices))
