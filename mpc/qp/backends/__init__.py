"""Registry of QP backends, one small module per solver (in the manner of qpsolvers'
``solvers/`` folder).

Every backend module defines ``NAME``, ``is_available() -> bool`` and a class ``Backend``
with ``Backend(settings: Mapping | None)`` and ``Backend.solve(problem, warm) -> Solution``.
A backend translates and nothing else: it hands the problem to its solver's public API and
the answer back (status, ``x``, ``y``, iterations); verifying and falling back happen once, in
:class:`mpc.qp.chain.SolveChain`. A backend may keep state between calls (OSQP and DAQP set
their matrices up once and afterwards only update the vectors); :func:`solve_qp` is the
one-shot form of the same signature.
"""

from __future__ import annotations

import importlib
from typing import Any, Mapping, Protocol

from ...errors import SolverNotAvailableError
from ..problem import QPProblem, WarmStart
from ..solution import Solution

__all__ = ["BACKEND_MODULES", "QPBackend", "available_backends", "make_backend", "solve_qp"]

BACKEND_MODULES: dict[str, str] = {
    "osqp": "osqp_backend",
    "daqp": "daqp_backend",
    "quadprog": "quadprog_backend",
    "proxqp": "proxqp_backend",
    "piqp": "piqp_backend",
    "clarabel": "clarabel_backend",
}
"""Backend name -> module in this package."""


class QPBackend(Protocol):
    """What every backend object offers."""

    name: str

    def solve(self, problem: QPProblem, warm: WarmStart | None = None) -> Solution:
        """Solve one QP, optionally from a warm start."""
        ...

    # optional: ``prepare(problem)`` sets the solver up for the problem's structure ahead of
    # the first solve (osqp, daqp, quadprog have it; :class:`mpc.qp.chain.SolveChain` calls it)
    # optional: ``proves_infeasibility = True`` says that an infeasible hard QP costs the
    # backend no more than a feasible one (an active-set method proves it in a few steps,
    # where an ADMM or interior-point solver spends its whole budget); the chain then tries
    # the backend before phase 1 even after an infeasible step (daqp, quadprog)


def _module(name: str) -> Any:
    return importlib.import_module(f"{__name__}.{BACKEND_MODULES[name]}")


def available_backends() -> tuple[str, ...]:
    """Names of the backends whose solver is installed, in registry order."""
    out = []
    for name in BACKEND_MODULES:
        try:
            if _module(name).is_available():
                out.append(name)
        except ImportError:
            continue
    return tuple(out)


def make_backend(name: str, settings: Mapping[str, Any] | None = None) -> QPBackend:
    """Create a backend object.

    Parameters
    ----------
    name : str
        One of :data:`BACKEND_MODULES` that is installed.
    settings : mapping, optional
        Solver settings, merged over the backend's documented defaults.

    Raises
    ------
    SolverNotAvailableError
        If ``name`` is unknown or its solver is not installed; the message lists the
        available backends.
    """
    if not isinstance(name, str) or name not in BACKEND_MODULES:
        raise SolverNotAvailableError(
            f"unknown QP backend {name!r}; available backends: {', '.join(available_backends())}"
        )
    try:
        mod = _module(name)
        ok = mod.is_available()
    except ImportError:
        ok = False
    if not ok:
        raise SolverNotAvailableError(
            f"QP backend {name!r} is not installed; available backends: {', '.join(available_backends())}"
        )
    if settings is not None and not isinstance(settings, Mapping):
        from ...errors import MPCTypeError

        raise MPCTypeError(f"solver_settings must be a mapping or None, got {type(settings).__name__}")
    return mod.Backend(settings)


def solve_qp(
    problem: QPProblem,
    backend: str = "osqp",
    warm: WarmStart | None = None,
    settings: Mapping[str, Any] | None = None,
) -> Solution:
    """Solve one QP with a fresh backend object (no state kept).

    Parameters
    ----------
    problem : QPProblem
        The QP ``min ½xᵀPx + qᵀx  s.t.  l ≤ Ax ≤ u`` (e.g. from :meth:`DenseQP.problem`).
    backend : str, default "osqp"
        Backend name, one of :func:`available_backends` (see :func:`make_backend`).
    warm : WarmStart or None, optional
        Starting point. OSQP uses the primal and, when its length matches the rows, the
        dual; the qpsolvers-based backends at most the primal (``initvals``); interior-point
        backends (Clarabel) and DAQP (which warm-starts from its kept working set) ignore it.
        ``None`` (default): a cold start.
    settings : mapping or None, optional
        Solver settings merged over the backend's documented defaults.

    Returns
    -------
    Solution

    Raises
    ------
    SolverNotAvailableError
        ``backend`` unknown or not installed (the message lists the available ones).
    """
    return make_backend(backend, settings).solve(problem, warm)
