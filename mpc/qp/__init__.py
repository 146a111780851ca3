"""The dense QP of constrained DMC and its solver backends.

:mod:`mpc.qp.formulation` builds the QP (equations in its docstring), :mod:`mpc.qp.solution`
holds the common result type, :mod:`mpc.qp.backends` the solver registry and
:mod:`mpc.qp.kkt` an exact reference solution on a given active set.
"""

from .backends import available_backends, make_backend, solve_qp
from .formulation import DenseQP, QPProblem, QPStructure, WarmStart, stroke_multiplier_sum
from .kkt import active_set, solve_kkt
from .solution import SOLVED, Solution

__all__ = [
    "DenseQP",
    "QPProblem",
    "QPStructure",
    "SOLVED",
    "Solution",
    "WarmStart",
    "active_set",
    "available_backends",
    "make_backend",
    "solve_kkt",
    "solve_qp",
    "stroke_multiplier_sum",
]
