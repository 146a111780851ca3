"""Argument checks of :class:`~mpc.nmpc.NonlinearMPC`: weights, limits, solver choices, move
blocking, the ``estimator`` and ``u_min``/``u_max`` shorthand, and CasADi's option errors in a
sentence."""

from __future__ import annotations

import math
import re
from typing import Any, Mapping

import numpy as np

from .._validation import check_positive_int, check_real
from ..constraints import BENCH_CONSTRAINTS, Constraints, command_limits, initial_command
from ..errors import MPCTypeError, MPCValueError
from .solvers import compiler_available

__all__ = ["SOLVERS", "check_block", "check_budgets", "check_method", "check_options", "default_qpsol",
           "is_ekf_name", "is_scalar", "option_error", "resolve_constraints"]

SOLVERS = ("rti", "rti-sqp", "ipopt")
"""Solver options of :class:`NonlinearMPC`: real-time iterations, one Gauss-Newton SQP step per
sample, warm-started, condensed (``"rti"``, the default: :mod:`.condensed_rti`) or taken by
``sqpmethod`` limited to one iteration on the uncondensed QP (``"rti-sqp"``, the same step);
and IPOPT (interior point, to convergence). ``sqpmethod`` to convergence is not offered
(module docstring of :mod:`.nmpc`)."""

_DEFAULT_QPSOL = {"rti": "daqp", "rti-sqp": "proxqp", "ipopt": "proxqp"}


def check_options(c: Constraints, q_y: Any, lam: Any, u0: Any, solver: Any) -> tuple[float, float, float]:
    if not isinstance(c, Constraints):
        raise MPCTypeError(f"constraints must be a Constraints, got {type(c).__name__}")
    if not (math.isfinite(c.u_min) and math.isfinite(c.u_max)):
        raise MPCValueError("constraints must have a finite command range u_min..u_max (V)")
    q_y, lam = check_real("q_y", q_y), check_real("lam", lam)
    if q_y < 0.0:
        raise MPCValueError(f"q_y must be >= 0, got {q_y}")
    if lam < 0.0:
        raise MPCValueError(f"lam must be >= 0, got {lam}")
    u0 = initial_command(u0, c)
    if solver == "sqp":
        raise MPCValueError(
            "solver='sqp' (sqpmethod to convergence) is not offered: its iterates cycle on "
            "this problem (see the mpc.nmpc.nmpc module docstring); use 'rti', 'rti-sqp' or 'ipopt'")
    if not isinstance(solver, str) or solver not in SOLVERS:
        raise MPCValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
    return q_y, lam, u0


def default_qpsol(solver: str) -> str:
    """The QP plugin of ``solver``'s Gauss-Newton steps when none is given: DAQP on the condensed
    (dense) QP of ``"rti"``, ProxQP on ``sqpmethod``'s sparse QP otherwise (docs/nmpc-benchmarks.md)."""
    return _DEFAULT_QPSOL[solver]


def is_ekf_name(estimator: Any) -> bool:
    return isinstance(estimator, str) and estimator == "ekf"


def is_scalar(y: Any) -> bool:
    """Whether ``y`` is a measurement (a real scalar), not a state vector (:meth:`~mpc.nmpc.NonlinearMPC.step`)."""
    return isinstance(y, (int, float, np.integer, np.floating)) or (isinstance(y, np.ndarray) and y.ndim == 0)


def resolve_constraints(constraints: Any, u_min: Any, u_max: Any) -> Constraints:
    """``constraints`` and the ``u_min``/``u_max`` shorthand as one :class:`Constraints`
    (:func:`mpc.constraints.command_limits`); neither given: the bench's."""
    if constraints is None and u_min is None and u_max is None:
        return BENCH_CONSTRAINTS
    return command_limits(constraints, u_min, u_max)


def check_block(block: Any, N: int, c: Constraints, solver: str) -> int:
    """Samples per shooting interval: a divisor of the horizon; None: 2 for the RTI (either
    method) with an even N and soft or no stroke limits, else 1."""
    if block is None:
        hard = c.has_y_limits and not c.soft_output
        return 2 if solver in ("rti", "rti-sqp") and N % 2 == 0 and not hard else 1
    block = check_positive_int("block", block)
    if N % block:
        raise MPCValueError(f"block must divide horizon={N} (samples per shooting interval), got {block}")
    return block


def check_budgets(max_iter: Any, max_cpu_time: Any) -> tuple[int | None, float | None]:
    if max_iter is not None:
        max_iter = check_positive_int("max_iter", max_iter, minimum=0)
    if max_cpu_time is not None:
        max_cpu_time = check_real("max_cpu_time", max_cpu_time)
        if max_cpu_time <= 0.0:
            raise MPCValueError(f"max_cpu_time must be > 0 (s), got {max_cpu_time}")
    return max_iter, max_cpu_time


def check_method(ca: Any, solver: str, qpsol: Any, jit: Any, hessian: Any, formulation: Any,
                  solver_options: Any) -> tuple[bool, str, bool]:
    """Validate the solver choices; return (jit, hessian, use_mx) with the defaults resolved."""
    if not isinstance(qpsol, str) or not ca.has_conic(qpsol):
        raise MPCValueError(f"qpsol must name an installed CasADi QP solver, got {qpsol!r}")
    if jit is not None and not isinstance(jit, bool):
        raise MPCTypeError(f"jit must be a bool or None, got {type(jit).__name__}")
    if solver_options is not None and not isinstance(solver_options, Mapping):
        raise MPCTypeError("solver_options must be a mapping of CasADi options")
    if hessian is None:
        hessian = "exact" if solver == "ipopt" else "gauss-newton"
    if hessian not in ("gauss-newton", "exact"):
        raise MPCValueError(f"hessian must be 'gauss-newton' or 'exact', got {hessian!r}")
    if solver != "ipopt" and hessian == "exact":
        raise MPCValueError(
            f"hessian='exact' is only available with solver='ipopt', not {solver!r} "
            "(one regularised exact-Hessian SQP step per sample goes astray on this "
            "problem); use 'gauss-newton'")
    if formulation not in ("mx", "sx", None):
        raise MPCValueError(f"formulation must be 'mx', 'sx' or None, got {formulation!r}")
    jit = compiler_available() if jit is None else jit
    use_mx = (formulation or ("mx" if jit else "sx")) == "mx"
    return jit, hessian, use_mx


_OPTION_ERRORS = (
    re.compile(r"Unknown option: (\S+)"),
    re.compile(r"No such IPOPT option: (\S+)"),
    re.compile(r"Illegal type for (\S+): ([^\n|]+)"),
)


def option_error(message: str) -> str | None:
    """The option CasADi refused, in a sentence, from its error ``message``; None when the
    error is not about an option."""
    for pattern in _OPTION_ERRORS:
        m = pattern.search(message)
        if m is None:
            continue
        if len(m.groups()) == 2:
            return f"option {m.group(1)!r} has the wrong type ({m.group(2).strip().rstrip('.')})"
        hint = re.search(r'Did you mean one of the following\?\s*>\s*"([^"]+)"', message)
        return f"unknown option {m.group(1)!r}" + (f" (did you mean {hint.group(1)!r}?)" if hint else "")
    return None
