"""The QP layer of constrained DMC.

:mod:`mpc.qp.problem` holds the application-free QP (:class:`QPProblem`, its fixed
:class:`QPStructure`, :class:`WarmStart`, :class:`KKTResiduals`) and :mod:`mpc.qp.solution`
the result every backend returns; :mod:`mpc.qp.backends` the solver registry (translators:
OSQP and DAQP natively, the others through qpsolvers); :mod:`mpc.qp.dense_dmc` the builder
of the constrained DMC's QP (eqs 18-20, the stroke rows, the margins);
:mod:`mpc.qp.min_violation` phase 1 of the lexicographic softening of the stroke limits;
:mod:`mpc.qp.chain` the one fallback ladder from a QP to an applicable plan, which alone
verifies answers; :mod:`mpc.qp.kkt` an exact reference solution on a given active set (for
analysis and tests).
"""

from .backends import available_backends, make_backend, solve_qp
from .chain import HARD_TOL, SolveChain, projected_plan
from .dense_dmc import DenseQP, stroke_margins, stroke_multiplier_sum
from .kkt import active_set, solve_kkt
from .min_violation import MinimumViolation, MinimumViolationLP, minimum_violation
from .problem import KKTResiduals, QPProblem, QPStructure, RowBlocks, WarmStart
from .solution import SOLVED, Solution, SolveStatus

__all__ = [
    "DenseQP",
    "HARD_TOL",
    "KKTResiduals",
    "MinimumViolation",
    "MinimumViolationLP",
    "QPProblem",
    "QPStructure",
    "RowBlocks",
    "SOLVED",
    "Solution",
    "SolveChain",
    "SolveStatus",
    "WarmStart",
    "active_set",
    "available_backends",
    "make_backend",
    "minimum_violation",
    "projected_plan",
    "solve_kkt",
    "solve_qp",
    "stroke_margins",
    "stroke_multiplier_sum",
]
