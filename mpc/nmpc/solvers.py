"""CasADi solver options of :class:`mpc.nmpc.NonlinearMPC`: IPOPT, the real-time iteration
(``sqpmethod`` limited to one Gauss-Newton SQP step) and CasADi's JIT with the system's gcc.

Only option dictionaries and the compiler lookup live here; the NLP is in :mod:`.ocp`.
"""

from __future__ import annotations

import glob
import logging
import os
import shlex
import shutil
import tempfile
from typing import Any

__all__ = ["compiler_available", "ipopt_options", "rti_options", "JitBuild"]

_log = logging.getLogger(__name__)
_said_no_compiler = False

COMPILER = "gcc"
"""The C compiler CasADi's ``shell`` JIT calls (its default on Linux)."""

# The compiler wrapper of JitBuild: runs the compiler, leaves a marker if it died of a signal
# (exit status above 128) or the wrapper itself got SIGINT.
_WRAPPER = """#!/bin/sh
trap ': > {marker}; exit 130' INT
{compiler} "$@"
status=$?
if [ "$status" -gt 128 ]; then : > {marker}; fi
exit "$status"
"""


def compiler_available() -> bool:
    """Whether CasADi's JIT can compile here: the ``gcc`` of CasADi's shell compiler is found.

    When it is not, say so once per process through :mod:`logging` (the NMPC then runs its
    functions interpreted, several times slower).

    Returns
    -------
    bool
    """
    global _said_no_compiler
    found = shutil.which(COMPILER) is not None
    if not found and not _said_no_compiler:
        _said_no_compiler = True
        _log.warning("no C compiler (%s) found: the NMPC runs without CasADi's JIT, several "
                     "times slower, and may not meet its sample time", COMPILER)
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


class JitBuild:
    """CasADi JIT options for one controller, and the clean-up of what the build leaves.

    The objects go to a private temporary directory that :meth:`clean` removes right after
    the build: the compiled library is loaded by then (an unlinked file stays mapped), and
    CasADi's own clean-up at destruction is switched off, since it would leave the empty
    directory behind. CasADi 3.8 also writes the generated source ``<jit_name><suffix>.c``
    to the working directory: the name is unique to the owner, and :meth:`clean` removes
    those files too.

    CasADi runs the compiler through ``system()``, which ignores Ctrl-C in the caller: an
    interrupted build would surface as a compiler failure. The compiler is therefore called
    through a small shell wrapper in the build directory that leaves a marker when the
    compiler dies of a signal (or the wrapper gets SIGINT); :meth:`interrupted` reads it.

    Parameters
    ----------
    owner : object
        The controller whose lifetime bounds the compiled objects' directory.
    flags : list of str
        Compiler flags.
    """

    def __init__(self, owner: Any, flags: list[str]) -> None:
        self.directory = tempfile.mkdtemp(prefix="mpc_nmpc_jit_")
        self.name = f"mpc_nmpc_jit_{os.getpid()}_{id(owner):x}_"
        self.flags = list(flags)
        self._marker = os.path.join(self.directory, "interrupted")
        self.wrapper = os.path.join(self.directory, "cc.sh")
        with open(self.wrapper, "w", encoding="utf-8") as fh:
            fh.write(_WRAPPER.format(marker=shlex.quote(self._marker), compiler=shlex.quote(COMPILER)))
        os.chmod(self.wrapper, 0o700)

    def interrupted(self) -> bool:
        """Whether the compiler was interrupted (Ctrl-C, or killed by another signal)."""
        return os.path.exists(self._marker)

    def options(self) -> dict[str, Any]:
        """The ``nlpsol`` options that switch the JIT on.

        Returns
        -------
        dict
        """
        return {"jit": True, "compiler": "shell", "jit_name": self.name, "jit_cleanup": False,
                "jit_options": {"flags": self.flags, "verbose": False, "cleanup": False,
                                "directory": self.directory + "/", "compiler": self.wrapper,
                                "linker": self.wrapper}}

    def clean(self) -> None:
        """Remove the build directory and the generated sources left in the working directory."""
        shutil.rmtree(self.directory, ignore_errors=True)
        for leftover in glob.glob(glob.escape(self.name) + "*.c"):
            try:
                os.remove(leftover)
            except OSError:  # pragma: no cover - removed meanwhile
                pass
