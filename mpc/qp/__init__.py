"""The dense QP of constrained DMC and its solver backends.

:mod:`mpc.qp.formulation` builds the QP (equations in its docstring), :mod:`mpc.qp.solution`
holds the common result type and its status, :mod:`mpc.qp.backends` the solver registry,
:mod:`mpc.qp.min_violation` phase 1 of the lexicographic softening of the stroke limits,
:mod:`mpc.qp.chain` the chain from a QP to an applicable plan, :mod:`mpc.qp.polish` the
active-set polish of approximate solutions and :mod:`mpc.qp.kkt` an exact reference
solution on a given active set.
"""

from .backends import available_backends, make_backend, solve_qp
from .chain import HARD_TOL, SolveChain, projected_plan
from .formulation import (DenseQP, KKTResiduals, QPProblem, QPStructure, WarmStart, stroke_margins,
                          stroke_multiplier_sum)
from .kkt import active_set, solve_kkt
from .min_violation import MinimumViolation, MinimumViolationLP, minimum_violation
from .solution import SOLVED, Solution, SolveStatus

__all__ = [
    "DenseQP",
    "HARD_TOL",
    "KKTResiduals",
    "MinimumViolation",
    "MinimumViolationLP",
    "QPProblem",
    "QPStructure",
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
