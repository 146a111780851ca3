"""Random constrained-DMC problems shared by the QP and constrained-DMC tests (seeded)."""

from __future__ import annotations

import math

import numpy as np

from mpc import Constraints, StepResponse
from mpc.controllers.dmc import dmc_gain, dynamic_matrix
from mpc.qp import DenseQP


def random_model(rng: np.random.Generator, n: int = 40) -> StepResponse:
    """A stable first-order or an integrating (lagged velocity) step response."""
    a = rng.uniform(0.5, 0.95)
    k = rng.uniform(0.5, 3.0)
    h = k * (1 - a ** np.arange(1, n + 1))
    if rng.random() < 0.5:
        return StepResponse(np.cumsum(h), integrating=True)
    return StepResponse(k * (1 - a ** np.arange(1, n + 1)), integrating=False)


def random_case(rng: np.random.Generator, *, stroke: bool = True, soft: bool = True):
    """(G, K, lam, constraints, f, w, u_prev) with limits that are usually active."""
    model = random_model(rng)
    p = int(rng.integers(5, 16))
    m = int(rng.integers(2, p + 1))
    lam = float(rng.uniform(1.0, 100.0))
    G = dynamic_matrix(model, p, m)
    K = dmc_gain(G, lam)
    u_prev = float(rng.uniform(3.0, 7.0))
    y0 = float(rng.uniform(50.0, 300.0))
    f = y0 + np.cumsum(rng.normal(0.0, 1.0, p))
    w = np.full(p, y0 + rng.uniform(-80.0, 80.0))
    c = Constraints(
        u_min=0.0, u_max=10.0, du_max=float(rng.uniform(0.05, 1.0)),
        y_min=(y0 - 200.0) if stroke else -math.inf,
        y_max=float(f.max() + rng.uniform(1.0, 40.0)) if stroke else math.inf,
        soft_output=soft,
    )
    return G, K, lam, c, f, w, u_prev


def problem_of(case):
    G, K, lam, c, f, w, u_prev = case
    qp = DenseQP(G, lam, c)
    return qp, qp.problem(f, w, u_prev)
