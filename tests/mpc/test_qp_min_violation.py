"""Phase 1 of the lexicographic softening (mpc.qp.min_violation): the least total predicted
stroke violation within the voltage and slew limits, against two independent answers
(scipy's linprog on the LP written row by row, CVXPY's model from G, f and the limits) on
random feasible and infeasible problems up to long horizons; determinism of the kept model."""

import math

import numpy as np
import pytest
from scipy.optimize import linprog

from mpc import Constraints
from mpc.controllers.dmc import dynamic_matrix
from mpc.qp import DenseQP, MinimumViolation, minimum_violation
from mpc.qp.min_violation import FEASIBILITY_TOL, MinimumViolationLP

from _mpc_cvx_reference import minimum_violation as cvx_minimum_violation
from _mpc_cvx_reference import plan_violation
from _mpc_qp_cases import random_model


def _linprog_total(problem) -> float:
    """The LP of the module docstring by scipy's linprog: every row of A as two one-sided
    rows, one slack per stroke row and side (not the ranged rows of the implementation)."""
    st = problem.structure
    A, m, rs = st.A_dense, st.n_du, st.rows.stroke
    p = rs.stop - rs.start
    hard = np.ones(st.n_rows, dtype=bool)
    hard[rs] = False
    z = np.zeros((int(hard.sum()), 2 * p))
    Aub = np.vstack([np.hstack([A[hard], z]), np.hstack([-A[hard], z]),
                     np.hstack([-A[rs], -np.eye(p), np.zeros((p, p))]),
                     np.hstack([A[rs], np.zeros((p, p)), -np.eye(p)])])
    bub = np.r_[problem.u[hard], -problem.l[hard], -problem.l[rs], problem.u[rs]]
    ok = np.isfinite(bub)
    res = linprog(np.r_[np.zeros(m), np.ones(2 * p)], A_ub=Aub[ok], b_ub=bub[ok],
                  bounds=[(None, None)] * m + [(0.0, None)] * (2 * p), method="highs")
    assert res.status == 0
    return float(res.fun)


def _case(rng, p, m, infeasible):
    """A random model and step; ``infeasible`` puts the free response beyond y_max by more
    than the slew limit can brake (the stroke rows cannot all be met)."""
    model = random_model(rng)
    G = dynamic_matrix(model, p, m)
    du_max = float(rng.uniform(0.05, 0.5))
    y0 = float(rng.uniform(100.0, 300.0))
    f = y0 + np.cumsum(rng.uniform(0.5, 3.0, p)) if infeasible else y0 + np.cumsum(rng.normal(0.0, 1.0, p))
    y_max = float(f[0] + rng.uniform(-5.0, 0.0)) if infeasible else float(f.max() + rng.uniform(1.0, 40.0))
    c = Constraints(u_min=0.0, u_max=10.0, du_max=du_max, y_min=y0 - 200.0, y_max=y_max)
    u_prev = float(rng.uniform(3.0, 7.0))
    qp = DenseQP(G, float(rng.uniform(1.0, 100.0)), c)
    w = np.full(p, y0)
    return G, c, f, u_prev, qp, qp.problem(f, w, u_prev)


@pytest.mark.parametrize("p, m", [(8, 4), (20, 20), (80, 40), (160, 40)])
@pytest.mark.parametrize("infeasible", [False, True])
def test_least_violation_is_that_of_linprog_and_the_plan_achieves_it(p, m, infeasible):
    rng = np.random.default_rng(100 * p + m + infeasible)
    lp = None
    for _ in range(4):
        G, c, f, u_prev, qp, pr = _case(rng, p, m, infeasible)
        lp = MinimumViolationLP(pr.structure)   # one model per structure
        for _step in range(2):                  # a second solve from the kept basis
            mv = lp.solve(pr)
            ref = _linprog_total(pr)
            assert mv.total == pytest.approx(ref, rel=1e-7, abs=1e-6)
            assert mv.feasible == (ref <= FEASIBILITY_TOL)
            assert qp.hard_violation(mv.x, u_prev) <= 1e-7          # within voltage and slew
            assert plan_violation(G, c, f, mv.x) == pytest.approx(mv.total, rel=1e-9, abs=1e-9)
            if infeasible:
                assert mv.total > 1.0 and not mv.feasible
    assert lp.solves == 2


@pytest.mark.parametrize("seed", range(6))
def test_least_violation_is_cvxpys_from_g_f_and_the_limits(seed):
    rng = np.random.default_rng(seed)
    G, c, f, u_prev, qp, pr = _case(rng, 30, 10, infeasible=seed % 2 == 0)
    mv = minimum_violation(pr)
    assert mv.total == pytest.approx(cvx_minimum_violation(G, c, f, u_prev), rel=1e-6, abs=1e-5)


def test_slacks_are_the_plans_own_violation_per_row_and_side():
    rng = np.random.default_rng(7)
    G, c, f, u_prev, qp, pr = _case(rng, 20, 8, infeasible=True)
    mv = minimum_violation(pr)
    y = G[qp.stroke_steps] @ mv.x + f[qp.stroke_steps]
    np.testing.assert_allclose(mv.s_upper, np.maximum(y - c.y_max, 0.0), atol=1e-12)
    np.testing.assert_allclose(mv.s_lower, np.maximum(c.y_min - y, 0.0), atol=1e-12)
    assert mv.peak == pytest.approx(float(mv.s_upper.max()))


def test_one_sided_stroke_limits_give_zero_slacks_on_the_absent_side():
    G = dynamic_matrix(random_model(np.random.default_rng(3)), 12, 6)
    f = 100.0 + np.cumsum(np.full(12, 2.0))
    for c in (Constraints(du_max=0.1, y_max=101.0), Constraints(du_max=0.1, y_min=200.0)):
        qp = DenseQP(G, 10.0, c)
        mv = minimum_violation(qp.problem(f, f, 5.0))
        assert mv.total > 0.0
        absent = mv.s_lower if math.isinf(c.y_min) else mv.s_upper
        assert not absent.any()
        assert mv.total == pytest.approx(_linprog_total(qp.problem(f, f, 5.0)), rel=1e-7, abs=1e-6)


def test_contradictory_voltage_and_slew_rows_give_none():
    G = dynamic_matrix(random_model(np.random.default_rng(4)), 6, 3)
    qp = DenseQP(G, 10.0, Constraints(u_min=0.0, u_max=10.0, du_max=0.1, y_max=500.0))
    assert minimum_violation(qp.problem(np.zeros(6), np.zeros(6), 12.0)) is None   # 2 V above u_max, 0.1 V/sample


def test_the_kept_model_is_deterministic_and_independent_of_a_fresh_one():
    """The same sequence of steps gives the same plans bit for bit, from a kept model as
    from one model per step (ties between optimal vertices aside, the totals agree)."""
    rng = np.random.default_rng(11)
    G, c, f, u_prev, qp, _ = _case(rng, 40, 20, infeasible=True)
    steps = [qp.problem(f + k * rng.uniform(0.0, 2.0), np.full(40, 150.0), u_prev) for k in range(6)]
    runs = []
    for _ in range(2):
        lp = MinimumViolationLP(qp.structure)
        runs.append([lp.solve(pr) for pr in steps])
    for a, b, pr in zip(*runs, steps):
        assert isinstance(a, MinimumViolation)
        np.testing.assert_array_equal(a.x, b.x)
        np.testing.assert_array_equal(a.s_upper, b.s_upper)
        assert a.total == pytest.approx(minimum_violation(pr).total, rel=1e-7, abs=1e-6)


class _Counting:
    """A backend wrapper that records the stroke bounds of every QP it is given."""

    def __init__(self, backend):
        self.inner, self.name, self.seen = backend, backend.name, []

    def solve(self, problem, warm=None):
        self.seen.append(problem.u[problem.structure.rows.stroke].copy())
        return self.inner.solve(problem, warm)


@pytest.mark.parametrize("solver", ["osqp", "daqp"])
def test_after_an_infeasible_step_phase_1_runs_first_and_the_hard_attempt_is_skipped(solver):
    from mpc.qp import SolveChain, make_backend

    rng = np.random.default_rng(21)
    G, c, f, u_prev, qp, pr = _case(rng, 20, 10, infeasible=True)
    pr2 = qp.problem(f + 0.5, np.full(20, 150.0), u_prev)
    least = minimum_violation(pr2).total
    counting = _Counting(make_backend(solver))
    chain = SolveChain(qp, counting)
    first = chain.solve(pr, u_prev, None)
    assert first.path == "relaxed" and len(counting.seen) == 2          # hard attempt, then the relaxation
    np.testing.assert_array_equal(counting.seen[0], pr.u[qp.structure.rows.stroke])
    warm = qp.shift(first.x, first.y)
    second = chain.solve(pr2, u_prev, warm)
    assert second.path == "relaxed" and len(counting.seen) == 3         # the relaxation only
    assert (counting.seen[2] > pr2.u[qp.structure.rows.stroke]).any()
    assert plan_violation(G, c, f + 0.5, second.du) == pytest.approx(least, rel=1e-4, abs=1e-3)
    chain.solve(pr2, u_prev, None)                                       # no warm start (a reset): usual order
    assert len(counting.seen) == 5
