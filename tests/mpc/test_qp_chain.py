"""The order of the solve chain (mpc.qp.chain) after a step whose stroke limits could not be
met: phase 1 first for a backend that would spend its budget on an infeasible hard QP, the
backend first for one that proves infeasibility in a few steps; the same plan either way."""

import numpy as np
import pytest

from mpc import Constraints
from mpc.controllers.dmc import dynamic_matrix
from mpc.qp import DenseQP, SolveStatus, make_backend
from mpc.qp.chain import SolveChain
from mpc.qp.min_violation import MinimumViolationLP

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


class _Failing:
    name = "failing"

    def solve(self, problem, warm=None):
        from mpc.qp.backends._common import failed
        return failed(problem, SolveStatus.ERROR, "failing", 0.0, cause="broken on purpose")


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


def _braking_reference(qp, problem, u_prev):
    """The three braking plans written out move by move (hold, full slew down, full slew up,
    each projected by ``clip_move``), and their predicted stroke violations."""
    c = qp.constraints
    plans = []
    for d in (0.0, -min(abs(c.du_min), abs(c.du_max), 10.0), min(abs(c.du_min), abs(c.du_max), 10.0)):
        u, plan = u_prev, []
        for _ in range(qp.m):
            step = c.clip_move(d, u)
            plan.append(step)
            u += step
        plans.append(np.array(plan))
    rs = problem.structure.rows.stroke
    A = problem.structure.A_dense[rs]
    viol = [max(0.0, float(np.max(np.r_[A @ x - problem.u[rs], problem.l[rs] - A @ x]))) for x in plans]
    return plans, viol


@pytest.mark.parametrize("u_prev, f_level", [(5.0, 470.0), (9.8, 470.0), (0.2, -30.0), (5.0, 200.0)])
def test_the_braking_plan_is_the_one_of_least_predicted_stroke_violation(u_prev, f_level):
    qp = _qp()
    problem = qp.problem(np.linspace(f_level - 20.0, f_level + 30.0, qp.p), np.full(qp.p, f_level), u_prev)
    chain = SolveChain(qp, make_backend("daqp"))
    got = chain._brake(problem, u_prev)
    plans, viol = _braking_reference(qp, problem, u_prev)
    best = int(np.argmin(viol))            # the first on a tie, as min() keeps it
    np.testing.assert_allclose(got, plans[best], atol=1e-12)
    assert qp.hard_violation(got, u_prev) <= 1e-12


def test_where_phase_1_fails_too_the_chain_brakes_and_counts_it_as_a_fallback(monkeypatch):
    qp = _qp()
    bad, _ = _steps(qp)
    chain = SolveChain(qp, _Failing())
    chain.second = None
    monkeypatch.setattr(chain._lp, "solve", lambda problem: None)   # HiGHS finds nothing
    sol = chain.solve(bad, 5.0, None)
    assert sol.path == "brake" and sol.status is SolveStatus.FALLBACK and sol.cause.startswith("error")
    plans, viol = _braking_reference(qp, bad, 5.0)
    np.testing.assert_allclose(sol.du, plans[int(np.argmin(viol))], atol=1e-12)
    assert sol.objective == pytest.approx(bad.objective(sol.du))


def test_without_a_slew_limit_the_braking_plans_move_one_volt_per_sample():
    c = Constraints(u_min=0.0, u_max=10.0, y_min=0.0, y_max=400.0)
    qp = DenseQP(dynamic_matrix(random_model(np.random.default_rng(3)), 15, 5), 10.0, c)
    problem = qp.problem(np.linspace(450.0, 500.0, qp.p), np.full(qp.p, 450.0), 5.0)
    got = SolveChain(qp, make_backend("daqp"))._brake(problem, 5.0)
    np.testing.assert_allclose(got, [-1.0] * 5)          # full "slew" down: 1 V per sample


def test_projected_plan_accumulates_the_command_and_zeroes_non_finite_moves():
    from mpc.qp.chain import projected_plan

    c = Constraints(u_min=0.0, u_max=10.0, du_max=0.5)
    got = projected_plan(np.array([0.4, 0.9, np.nan, 0.5, 0.5, -np.inf, -2.0]), 9.0, c)
    # 9.0 -> 9.4 -> 9.9 (slew 0.5) -> 9.9 (NaN: hold) -> 10.0 (range) -> 10.0 -> 10.0 (-inf: hold) -> 9.5
    np.testing.assert_allclose(got, [0.4, 0.5, 0.0, 0.1, 0.0, 0.0, -0.5], atol=1e-12)
    assert projected_plan(np.array([3.0]), 5.0, c)[0] == 0.5


def test_a_fallback_plan_carries_its_objective_problem_and_the_failed_solve_s_counts(monkeypatch):
    qp = _qp()
    bad, _ = _steps(qp)

    class Failing:
        name = "failing"

        def solve(self, problem, warm=None):
            from dataclasses import replace
            from mpc.qp.backends._common import failed
            return replace(failed(problem, SolveStatus.ITERATION_LIMIT, "failing", 0.0, iterations=77,
                                  cause="out of budget"), solve_time=0.25)

    chain = SolveChain(qp, Failing())
    chain.second = None
    monkeypatch.setattr(chain._lp, "solve", lambda problem: None)
    sol = chain.solve(bad, 5.0, None)
    assert sol.path == sol.backend == "brake" and sol.iterations == 77 and sol.solve_time == 0.25
    assert sol.slack == 0.0 and sol.problem is bad and sol.x is not None
    assert sol.x.dtype == np.float64 and np.array_equal(sol.x, sol.du) and sol.x is not sol.du
    assert sol.objective == pytest.approx(bad.objective(sol.du)) and sol.cause.startswith("iteration_limit")


def test_the_exact_second_solver_s_answer_keeps_the_relaxation_s_slack_only_when_relaxed():
    qp = _qp()
    bad, good = _steps(qp)

    class Refused:   # an answer the chain must refuse: it breaks the slew limit
        name = "refused"

        def solve(self, problem, warm=None):
            from mpc.qp.backends._common import solved
            return solved(problem, np.full(problem.structure.n, 5.0), "refused", 0.0, 1)

    chain = SolveChain(qp, Refused())
    relaxed = chain.solve(bad, 5.0, None)
    assert relaxed.path == "exact_fallback" and relaxed.slack > 0.0 and relaxed.cause.startswith("error")
    chain = SolveChain(qp, Refused())
    active = qp.problem(np.full(qp.p, 200.0), np.full(qp.p, 390.0), 5.0)   # feasible, the slew limit binds
    hard = chain.solve(active, 5.0, None)
    assert hard.path == "exact_fallback" and hard.slack == 0.0


def test_where_both_solvers_fail_the_phase_1_plan_is_applied_with_its_violation_as_slack():
    qp = _qp()
    bad, _ = _steps(qp)
    chain = SolveChain(qp, _Failing())
    chain.second = _Failing()
    sol = chain.solve(bad, 5.0, None)
    mv = chain._lp.solve(qp.relaxed(bad, np.zeros(qp.p), np.zeros(qp.p)))
    assert sol.path == "min_violation" and sol.status is SolveStatus.FALLBACK and sol.cause.startswith("error")
    np.testing.assert_allclose(sol.du, mv.x, atol=1e-9)
    assert sol.slack == pytest.approx(mv.peak) and sol.slack > 0.0
    # a feasible step where both fail: phase 1 says the hard problem is feasible; its plan then
    # breaks no stroke row and the slack is that plan's (zero) violation
    feasible = qp.problem(np.full(qp.p, 200.0), np.full(qp.p, 390.0), 5.0)
    sol = SolveChain(qp, _Failing())
    sol.second = _Failing()
    got = sol.solve(feasible, 5.0, None)
    assert got.path == "min_violation" and got.slack == pytest.approx(0.0, abs=1e-6)
    assert qp.hard_violation(got.du, 5.0) <= 1e-9


@pytest.mark.parametrize("du_min, du_max, step", [(-0.2, 0.4, 0.2), (-0.4, 0.2, 0.2), (-20.0, 20.0, 10.0)])
def test_the_braking_plans_slew_at_the_smaller_slew_limit_and_at_most_10_v(du_min, du_max, step):
    c = Constraints(u_min=-100.0, u_max=100.0, du_min=du_min, du_max=du_max, y_min=0.0, y_max=400.0)
    qp = DenseQP(dynamic_matrix(random_model(np.random.default_rng(3)), 15, 5), 10.0, c)
    high = qp.problem(np.linspace(450.0, 500.0, qp.p), np.full(qp.p, 450.0), 0.0)
    low = qp.problem(np.linspace(-50.0, -10.0, qp.p), np.full(qp.p, -40.0), 0.0)
    chain = SolveChain(qp, make_backend("daqp"))
    np.testing.assert_allclose(chain._brake(high, 0.0), [-step] * 5)
    np.testing.assert_allclose(chain._brake(low, 0.0), [step] * 5)


def test_phase_1_follows_a_rebuilt_structure():
    qp = _qp()
    chain = SolveChain(qp, make_backend("daqp"))
    old = chain._lp
    G = qp.G.copy()
    assert qp.replace_G(np.vstack([G[1:], G[-1:]])) in (True, False)   # another model
    bad, _ = _steps(qp)
    mv = chain._phase1(bad)
    assert chain._lp.structure is bad.structure and (chain._lp is not old) == (old.structure is not bad.structure)
    ref = MinimumViolationLP(bad.structure).solve(bad)
    np.testing.assert_allclose(mv.x, ref.x, atol=1e-9)


def test_the_unconstrained_link_answers_eq_21_with_zero_multipliers_and_no_solver():
    qp = _qp()
    be = _Counting()
    chain = SolveChain(qp, be)
    pr = qp.problem(np.full(qp.p, 200.0), np.full(qp.p, 201.0), 5.0)    # a small move: nothing binds
    sol = chain.solve(pr, 5.0, None)
    assert be.calls == 0 and sol.path == "unconstrained" and sol.backend == "eq21" and sol.iterations == 0
    assert sol.problem is pr and sol.status is SolveStatus.SOLVED
    np.testing.assert_allclose(sol.x, qp.unconstrained_plan(pr), atol=1e-12)
    assert np.array_equal(sol.du, sol.x) and sol.y.shape == (pr.structure.n_rows,) and not sol.y.any()
    assert sol.objective == pytest.approx(pr.objective(sol.x), rel=1e-12)


def test_feasible_steps_after_feasible_steps_never_run_phase_1():
    qp = _qp()
    chain = SolveChain(qp, _Counting())
    lp_before = chain._lp.solves
    warm = None
    for k in range(6):   # constrained (the slew limit binds), always feasible
        pr = qp.problem(np.full(qp.p, 200.0 + k), np.full(qp.p, 390.0), 5.0)
        sol = chain.solve(pr, 5.0, warm)
        assert sol.path == "qp"
        warm = qp.shift(sol.x, sol.y)
    assert chain._lp.solves == lp_before


def test_why_an_answer_is_refused_is_said_in_the_cause():
    from mpc.qp import Solution
    qp = _qp()
    pr = qp.problem(np.full(qp.p, 200.0), np.full(qp.p, 390.0), 5.0)
    chain = SolveChain(qp, make_backend("daqp"))
    nan = np.full(qp.m, np.nan)
    cases = [
        (Solution(du=nan, status=SolveStatus.ITERATION_LIMIT, cause="maximum iterations reached"),
         "iteration_limit: maximum iterations reached"),
        (Solution(du=nan, status=SolveStatus.ERROR), "error"),
        (Solution(du=np.zeros(qp.m), status=SolveStatus.SOLVED, x=None), "error: no plan"),
        (Solution(du=np.zeros(qp.m + 1), status=SolveStatus.SOLVED, x=np.zeros(qp.m + 1)), "error: no plan"),
        (Solution(du=nan, status=SolveStatus.SOLVED, x=nan), "error: non-finite plan"),
        (Solution(du=np.full(qp.m, 0.4), status=SolveStatus.SOLVED, x=np.full(qp.m, 0.4)),
         "error: hard limits violated by 0.1 V"),
    ]
    for sol, why in cases:
        assert chain._reject(sol, pr, 5.0) == why
    ok = make_backend("daqp").solve(pr)
    assert chain._reject(ok, pr, 5.0) is None


def test_a_backend_that_raises_gives_an_error_solution_named_for_it():
    from mpc.qp.chain import _call

    class Raising:
        name = "raising"

        def solve(self, problem, warm=None):
            raise ZeroDivisionError("inside the solver")

    qp = _qp()
    pr = qp.problem(np.full(qp.p, 200.0), np.full(qp.p, 390.0), 5.0)
    sol = _call(Raising(), pr, None)
    assert sol.status is SolveStatus.ERROR and sol.backend == "raising" and sol.problem is pr
    assert sol.cause == "ZeroDivisionError: inside the solver" and sol.du.shape == (qp.m,) and np.isnan(sol.du).all()
    anonymous = type("Anonymous", (), {"solve": Raising.solve})()
    assert _call(anonymous, pr, None).backend == "?"


def test_the_exact_second_solver_is_daqp_or_quadprog_when_daqp_asked_first():
    qp = _qp()
    assert SolveChain(qp, make_backend("osqp")).second.name == "daqp"
    assert SolveChain(qp, make_backend("daqp")).second.name == "quadprog"
    assert SolveChain(qp, make_backend("quadprog")).second.name == "daqp"


def test_the_chain_sets_its_solvers_up_ahead_from_a_probe_inside_the_command_range():
    seen = []

    class Recording(_Counting):
        def prepare(self, problem):
            seen.append(problem)

    c = Constraints(u_min=2.0, u_max=4.0, du_max=0.3, y_min=0.0, y_max=400.0)
    qp = DenseQP(dynamic_matrix(random_model(np.random.default_rng(3)), 15, 5), 10.0, c)
    chain = SolveChain(qp, Recording())
    v = qp.rows.voltage
    assert len(seen) == 1 and np.allclose(seen[0].u[v], 4.0 - 3.0) and np.allclose(seen[0].l[v], 2.0 - 3.0)
    assert chain._lp.solves == 1 and chain.second.setups == 1     # HiGHS and DAQP set up too
    one_sided = Constraints(u_max=4.0, du_max=0.3)
    seen.clear()
    chain = SolveChain(DenseQP(qp.G, 10.0, one_sided), Recording())
    assert np.allclose(seen[0].u[qp.rows.voltage], 4.0) and chain._lp is None   # probe at 0 V; no stroke rows


def test_a_backend_whose_setup_fails_ahead_is_logged_and_set_up_by_its_first_solve(caplog):
    import logging

    class FailingSetup(_Counting):
        def prepare(self, problem):
            raise RuntimeError("no memory")

    qp = _qp()
    with caplog.at_level(logging.DEBUG, logger="mpc.qp.chain"):
        chain = SolveChain(qp, FailingSetup())
    msg = [r for r in caplog.records if "setup ahead of the first step failed" in r.getMessage()]
    assert msg and "counting" in msg[0].getMessage() and msg[0].exc_info is not None
    sol = chain.solve(qp.problem(np.full(qp.p, 200.0), np.full(qp.p, 390.0), 5.0), 5.0, None)
    assert sol.path == "qp"


def test_the_first_constrained_step_asks_the_backend_before_phase_1():
    qp = _qp()
    be = _Counting()
    chain = SolveChain(qp, be)
    solves = chain._lp.solves
    sol = chain.solve(qp.problem(np.full(qp.p, 200.0), np.full(qp.p, 390.0), 5.0), 5.0,
                      qp.shift(np.zeros(qp.m), np.zeros(qp.structure.n_rows)))
    assert sol.path == "qp" and be.calls == 1 and chain._lp.solves == solves
