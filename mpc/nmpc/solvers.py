"""CasADi solver options of :class:`mpc.nmpc.NonlinearMPC`: IPOPT, the real-time iteration
(its QPs, condensed and not; ``sqpmethod`` limited to one Gauss-Newton SQP step), and the
lookup of the system's gcc that compiles them (:mod:`.jit_cache`).

Only option dictionaries and the compiler lookup live here; the NLP is in :mod:`.ocp`.
"""

from __future__ import annotations

import logging
import shutil
from typing import Any

__all__ = ["COMPILER", "SPARSE_QPSOL", "compiler_available", "condensed_qp_options", "ipopt_options", "rti_options",
           "uncondensed_qp_options"]

_log = logging.getLogger(__name__)
_said_no_compiler = False

COMPILER = "gcc"
"""The C compiler of the NMPC's compiled functions (:mod:`.jit_cache`)."""

SPARSE_QPSOL = "proxqp"
"""CasADi conic plugin of the condensed real-time iteration's uncondensed QP (an ill-conditioned
condensed QP, :mod:`.condensed_rti`): ``sqpmethod``'s default QP solver in :mod:`.nmpc`."""


def compiler_available() -> bool:
    """Whether CasADi's JIT can compile here: the ``gcc`` of CasADi's shell compiler is found.

    When it is not, say so once per process through :mod:`logging` (the NMPC then runs its
    functions interpreted, slower).

    Returns
    -------
    bool
    """
    global _said_no_compiler
    found = shutil.which(COMPILER) is not None
    if not found and not _said_no_compiler:
        _said_no_compiler = True
        _log.warning("no C compiler (%s) found: the NMPC runs without CasADi's JIT, slower, "
                     "and may not meet its sample time", COMPILER)
    return found


def ipopt_options(max_iter: int, max_cpu_time: float | None) -> dict[str, Any]:
    """IPOPT options: quiet, warm-started, an iteration budget and an optional time budget.

    Parameters
    ----------
    max_iter : int
        Iteration budget.
    max_cpu_time : float or None
        CPU- and wall-time budget in s; None: no time budget (the outcome then depends on
        the iterations only, not on the load of the machine).

    Returns
    -------
    dict
    """
    opts: dict[str, Any] = {
        "print_time": False,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.max_iter": max_iter,
        "ipopt.tol": 1e-3,
        "ipopt.acceptable_tol": 1e-2,
        "ipopt.acceptable_iter": 2,
        "ipopt.mu_strategy": "adaptive",
        "ipopt.warm_start_init_point": "yes",
        "ipopt.warm_start_bound_push": 1e-6,
        "ipopt.warm_start_slack_bound_push": 1e-6,
        "ipopt.warm_start_mult_bound_push": 1e-6,
        "ipopt.linear_solver": "mumps",
    }
    if max_cpu_time is not None:
        opts["ipopt.max_cpu_time"] = max_cpu_time
        opts["ipopt.max_wall_time"] = max_cpu_time
    return opts


def _qp_options(qpsol: str) -> dict[str, Any]:
    qopts: dict[str, Any] = {"error_on_fail": False}
    if qpsol == "qrqp":
        qopts.update({"print_iter": False, "print_header": False, "print_info": False})
    elif qpsol == "qpoases":
        qopts.update({"printLevel": "none", "sparse": True})
    elif qpsol == "proxqp":
        qopts["proxqp"] = {"eps_abs": 1e-6, "verbose": False, "max_iter": 200}
    elif qpsol == "osqp":
        qopts["osqp"] = {"verbose": False, "eps_abs": 1e-5, "eps_rel": 1e-5, "max_iter": 4000,
                         "polish": True}
    return qopts


def rti_options(qpsol: str, max_iter: int) -> dict[str, Any]:
    """``sqpmethod`` options of the real-time iteration: full steps, no line search.

    Parameters
    ----------
    qpsol : str
        CasADi conic plugin for the QP of each step.
    max_iter : int
        SQP steps per call (1: the real-time iteration).

    Returns
    -------
    dict
    """
    return {
        "print_time": False,
        "print_header": False,
        "print_iteration": False,
        "print_status": False,
        "qpsol": qpsol,
        "qpsol_options": _qp_options(qpsol),
        "max_iter": max_iter,
        "hessian_approximation": "exact",  # i.e. hess_lag: the Gauss-Newton one
        "error_on_fail": False,
        "tol_pr": 1e-4,
        "tol_du": 1e-2,
        "max_iter_ls": 0,
    }


def uncondensed_qp_options(qpsol: str) -> dict[str, Any]:
    """Options of the condensed real-time iteration's uncondensed QP (taken on the rare
    ill-conditioned steps, :mod:`.condensed_rti`): those :func:`rti_options` gives
    ``sqpmethod``'s QP, ProxQP's tolerance 1000 times tighter (the step is then as accurate as
    the dense solver's, for a few more of its iterations).

    Parameters
    ----------
    qpsol : str
        CasADi conic plugin.

    Returns
    -------
    dict
    """
    opts = _qp_options(qpsol)
    if qpsol == "proxqp":
        opts["proxqp"] = {**opts["proxqp"], "eps_abs": 1e-9, "max_iter": 1000}
    return opts


def condensed_qp_options(qpsol: str) -> dict[str, Any]:
    """Options of a dense QP (the condensed real-time iteration, :mod:`.condensed_rti`):
    those of :func:`rti_options`'s QP, qpOASES in its dense mode.

    Parameters
    ----------
    qpsol : str
        CasADi conic plugin.

    Returns
    -------
    dict
    """
    opts = _qp_options(qpsol)
    if qpsol == "qpoases":
        opts["sparse"] = False
    return opts
