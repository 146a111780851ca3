"""The order of the solve chain (mpc.qp.chain) after a step whose stroke limits could not be
met: phase 1 first for a backend that would spend its budget on an infeasible hard QP, the
backend first for one that proves infeasibility in a few steps; the same plan either way."""

import numpy as np
import pytest

from mpc import Constraints
from mpc.dmc import dynamic_matrix
from mpc.qp import DenseQP, SolveStatus, make_backend
from mpc.qp.chain import SolveChain

from _mpc_qp_cases import random_model

_C = Constraints(u_min=0.0, u_max=10.0, du_max=0.3, y_min=0.0, y_max=400.0)


class _Counting:
    """A backend that delegates to DAQP and counts its calls; says nothing about
    infeasibility (like an ADMM or interior-point backend)."""

    name = "counting"

    def __init__(self) -> None:
        self.inner = make_backend("daqp")
        self.calls = 0

    def solve(self, problem, warm=None):
        self.calls += 1
        return self.inner.solve(problem, warm)


def _qp():
    G = dynamic_matrix(random_model(np.random.default_rng(3)), 15, 5)
    return DenseQP(G, 10.0, _C)


def _steps(qp):
    """An infeasible step (the free response runs 30 mm past y_max at once: no plan within
    the slew limit brakes in time) followed by a feasible one far inside the stroke."""
    p = qp.p
    over = np.linspace(430.0, 470.0, p)
    inside = np.full(p, 200.0)
    return qp.problem(over, np.full(p, 420.0), 5.0), qp.problem(inside, np.full(p, 210.0), 5.0)


@pytest.mark.parametrize("name", ["daqp", "quadprog"])
def test_an_active_set_backend_is_tried_before_phase_1_after_an_infeasible_step(name):
    qp = _qp()
    bad, good = _steps(qp)
    chain = SolveChain(qp, make_backend(name))
    first = chain.solve(bad, 5.0, None)
    assert first.path == "relaxed" and first.slack > 0.0
    lp_before = chain._lp.solves
    sol = chain.solve(good, 5.0, qp.shift(first.x, first.y))
    assert sol.status is SolveStatus.SOLVED and sol.path in ("qp", "unconstrained")
    assert chain._lp.solves == lp_before   # the feasible step needed no LP
    ref = make_backend("daqp").solve(good)
    np.testing.assert_allclose(sol.du, ref.du, atol=1e-6)


def test_osqp_admm_does_not_claim_to_prove_infeasibility():
    assert make_backend("osqp").proves_infeasibility is False


def test_a_backend_that_proves_nothing_gets_phase_1_first_after_an_infeasible_step():
    qp = _qp()
    bad, good = _steps(qp)
    be = _Counting()
    chain = SolveChain(qp, be)
    first = chain.solve(bad, 5.0, None)
    assert first.path == "relaxed"
    calls, lp_before = be.calls, chain._lp.solves
    sol = chain.solve(bad, 5.0, qp.shift(first.x, first.y))   # still infeasible
    assert sol.path == "relaxed"
    assert chain._lp.solves == lp_before + 1 and be.calls == calls + 1   # LP, then only the relaxed QP
    np.testing.assert_allclose(sol.du, first.du, atol=1e-6)
