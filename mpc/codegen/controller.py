"""The controller the command line generates: one function from options to a controller
and its folder (the CLI only parses and prints)."""

from __future__ import annotations

from pathlib import Path

from ..controllers.constrained_dmc import ConstrainedDMC
from ..constraints import BENCH_CONSTRAINTS
from ..controllers.dmc import DMC
from ..errors import MPCValueError
from ..step_response import StepResponse
from .generate import QP_SOLVERS, generate

__all__ = ["CONSTRAINT_PRESETS", "generate_controller"]

CONSTRAINT_PRESETS = {"none": None, "bench": BENCH_CONSTRAINTS}
"""``--constraints`` choices: ``none`` gives the paper's DMC (eq 21, clipped into 0-10 V),
``bench`` a ConstrainedDMC with :data:`mpc.constraints.BENCH_CONSTRAINTS`."""


def generate_controller(model: StepResponse, out: str | Path, p: int = 20, m: int = 20, lam: float = 80.0,
                        constraints: str = "bench", u0: float = 5.0, qp_solver: str = "osqp") -> Path:
    """Build the DMC or ConstrainedDMC of the options and write its C code into ``out``.

    Parameters
    ----------
    model : StepResponse
        Step-response model of the plant.
    out : str or pathlib.Path
        Output folder (:func:`mpc.codegen.generate`).
    p, m : int, optional
        Prediction and control horizons (default 20, 20: the paper's best trial).
    lam : float, optional
        Move weight λ (default 80).
    constraints : {"none", "bench"}, optional
        :data:`CONSTRAINT_PRESETS` key.
    u0 : float, optional
        Command before the first step [V] (default 5.0, neutral).
    qp_solver : {"osqp", "dual_active_set"}, optional
        The C QP backend of a constrained controller (:data:`mpc.codegen.generate.QP_SOLVERS`):
        the controller is built with the Python solver it is generated from.
    """
    if constraints not in CONSTRAINT_PRESETS:
        raise MPCValueError(f"constraints must be one of {sorted(CONSTRAINT_PRESETS)}, got {constraints!r}")
    c = CONSTRAINT_PRESETS[constraints]
    if qp_solver not in QP_SOLVERS:
        raise MPCValueError(f"qp_solver must be one of {', '.join(map(repr, QP_SOLVERS))}, got {qp_solver!r}")
    if c is None:
        return generate(DMC(model, p, m, lam, u0=u0, u_min=0.0, u_max=10.0), out)
    ctl = ConstrainedDMC(model, p, m, lam, c, u0=u0, solver=QP_SOLVERS[qp_solver])
    return generate(ctl, out, qp_solver=qp_solver)
