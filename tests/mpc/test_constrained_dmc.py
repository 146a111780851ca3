"""ConstrainedDMC: shares DMC's model code, equals DMC when no limit is active, respects the
hard limits, soft stroke limits are exact when feasible, and the fallback on solver trouble."""

import dataclasses
import math

import numpy as np
import pytest

from mpc import Constraints, SolverNotAvailableError
from mpc.constrained_dmc import ConstrainedDMC
from mpc.dmc import DMC
from mpc.errors import MPCTypeError, MPCValueError
from mpc.qp import DenseQP, Solution, active_set, solve_kkt, solve_qp, stroke_multiplier_sum

from _mpc_linear_plant import integrating_plant, stable_plant
from _mpc_qp_cases import random_case

BENCH = Constraints(u_min=0.0, u_max=10.0, du_max=0.3, y_min=0.0, y_max=200.0)
DET = {"time_limit": 10.0}   # iteration budget only, so that the tests are deterministic


def _loop(ctl, plant, ref):
    y = plant.y
    us = []
    for w in ref:
        u = ctl.step(y, w)
        us.append(u)
        y = plant.step(u, 0.01)
    return np.array(us)


def test_is_a_dmc_with_the_same_dynamic_matrix_and_gain():
    model = integrating_plant().model()
    c = ConstrainedDMC(model, 15, 5, 10.0, BENCH, u0=5.0)
    d = DMC(model, 15, 5, 10.0, u0=5.0)
    assert isinstance(c, DMC)
    np.testing.assert_array_equal(c.G, d.G)
    np.testing.assert_array_equal(c.K, d.K)
    f = d.free_response(3.0, np.zeros(model.N))
    np.testing.assert_array_equal(c.free_response(3.0, np.zeros(model.N)), f)


@pytest.mark.parametrize("solver", ["osqp", "daqp"])
@pytest.mark.parametrize("make", [stable_plant, integrating_plant])
def test_without_active_limits_the_loop_equals_unconstrained_dmc(solver, make):
    plant = make(u_ref=5.0, y0=50.0)
    model = plant.model()
    far = Constraints(u_min=-100.0, u_max=100.0, du_max=100.0, y_min=-1e4, y_max=1e4)
    ref = np.r_[np.full(10, 50.0), np.full(40, 52.0)]
    cd = ConstrainedDMC(model, 15, 5, 10.0, far, solver=solver, u0=5.0, solver_settings=DET)
    u_c = _loop(cd, plant, ref)
    plant.reset()
    u_d = _loop(DMC(model, 15, 5, 10.0, u0=5.0), plant, ref)
    np.testing.assert_allclose(u_c, u_d, atol=1e-5)
    assert cd.fallback_count == 0 and cd.last_solution.status == "solved"


def test_solve_returns_a_frozen_solution_with_m_moves():
    model = integrating_plant().model()
    ctl = ConstrainedDMC(model, 15, 5, 10.0, BENCH, u0=5.0)
    sol = ctl.solve(np.full(15, 100.0), 150.0, 5.0)
    assert isinstance(sol, Solution) and sol.du.shape == (5,)
    assert sol.status == "solved" and not sol.fallback and sol.iterations >= 0 and sol.solve_time > 0
    assert math.isfinite(sol.objective) and sol.slack >= 0
    with pytest.raises(dataclasses.FrozenInstanceError):
        sol.status = "x"
    assert ctl.last_solution is sol


def test_slew_and_voltage_limits_shape_the_plan():
    model = integrating_plant().model()
    ctl = ConstrainedDMC(model, 15, 5, 1.0, Constraints(u_min=0.0, u_max=6.0, du_max=0.3), u0=5.0)
    sol = ctl.solve(np.full(15, 0.0), 300.0, 5.0)   # far setpoint: push as hard as allowed
    np.testing.assert_allclose(sol.du, [0.3, 0.3, 0.3, 0.1, 0.0], atol=1e-6)


@pytest.mark.parametrize("seed", range(6))
def test_soft_stroke_limits_give_the_hard_solution_whenever_it_is_feasible(seed):
    rng = np.random.default_rng(200 + seed)
    G, K, lam, c, f, w, u_prev = random_case(rng)
    hard = dataclasses.replace(c, soft_output=False)
    pr_h = DenseQP(G, lam, hard).problem(f, w, u_prev)
    ref = solve_qp(pr_h, "quadprog")
    if ref.status != "solved":
        pytest.skip("hard problem infeasible for this draw")
    scale = max(1.0, float(np.abs(pr_h.structure.A_dense @ ref.x).max()))
    kkt = solve_kkt(pr_h, active_set(pr_h, ref.x, tol=1e-8 * scale))
    assert kkt.optimal
    # the exactness condition of the module docstring holds for these draws ...
    assert stroke_multiplier_sum(pr_h, kkt.y) < c.slack_l1
    for solver in ("osqp", "daqp", "quadprog"):
        sol = solve_qp(DenseQP(G, lam, c).problem(f, w, u_prev), solver, settings=DET if solver == "osqp" else None)
        assert sol.status == "solved"
        assert sol.slack == pytest.approx(0.0, abs=1e-6)     # ... so the slack stays 0
        np.testing.assert_allclose(sol.du, kkt.x, atol=1e-5)


def test_unreachable_stroke_limit_uses_the_slack_and_keeps_hard_limits():
    plant = integrating_plant(u_ref=5.0, y0=195.0)
    model = plant.model()
    c = Constraints(u_min=0.0, u_max=10.0, du_max=0.2, y_min=0.0, y_max=100.0)   # already beyond
    ctl = ConstrainedDMC(model, 15, 5, 10.0, c, u0=5.0, solver_settings=DET)
    u = ctl.step(plant.y, 150.0)
    assert ctl.last_solution.status == "solved" and ctl.last_solution.slack > 0
    assert 0.0 <= u <= 10.0 and abs(u - 5.0) <= 0.2 + 1e-12
    assert u < 5.0   # it heads back towards the stroke range


class _Stub:
    """A backend that misbehaves in a chosen way."""

    name = "stub"

    def __init__(self, mode):
        self.mode = mode

    def solve(self, problem, warm=None):
        m = problem.structure.n_du
        if self.mode == "raise":
            raise RuntimeError("solver crashed")
        if self.mode == "nan":
            return Solution(du=np.full(m, np.nan), status="solved", backend="stub")
        if self.mode == "violate":
            return Solution(du=np.full(m, 5.0), status="solved", backend="stub", x=np.zeros(problem.structure.n))
        return Solution(du=np.zeros(m), status="max_iter", backend="stub")


@pytest.mark.parametrize("mode, why", [("raise", "RuntimeError"), ("nan", "nan"), ("violate", "hard limits"),
                                       ("budget", "max_iter")])
def test_solver_trouble_falls_back_to_the_projected_closed_form(mode, why):
    plant = integrating_plant(u_ref=5.0, y0=50.0)
    model = plant.model()
    ctl = ConstrainedDMC(model, 15, 5, 10.0, BENCH, u0=5.0)
    ctl.backend = _Stub(mode)
    y, w = plant.y, 120.0
    f = ctl._predict_free(y)
    expected = BENCH.clip_move(float(ctl.K[0] @ (np.full(15, w) - f)), 5.0)
    u = ctl.step(y, w)
    sol = ctl.last_solution
    assert sol.fallback and why in sol.status and ctl.fallback_count == 1
    assert u == pytest.approx(5.0 + expected)
    assert np.all(np.isfinite(sol.du)) and ctl.qp.hard_violation(sol.du, 5.0) <= 1e-12   # a feasible plan
    ctl.reset(5.0)
    assert ctl.fallback_count == 0


def test_osqp_with_max_iter_1_falls_back_and_counts():
    plant = integrating_plant(u_ref=5.0, y0=50.0)
    ctl = ConstrainedDMC(plant.model(), 15, 5, 10.0, BENCH, u0=5.0,
                         solver_settings={"max_iter": 1, "check_termination": 1, "polishing": False})
    us = _loop(ctl, plant, np.full(20, 150.0))
    assert ctl.fallback_count >= 1 and "max_iter" in ctl.last_solution.status
    assert np.all((us >= 0.0) & (us <= 10.0)) and np.all(np.abs(np.diff(np.r_[5.0, us])) <= 0.3 + 1e-12)


def test_bad_arguments_raise_and_leave_state_unchanged():
    model = integrating_plant().model()
    with pytest.raises(MPCTypeError, match="constraints"):
        ConstrainedDMC(model, 15, 5, 10.0, {"u_max": 10.0})
    with pytest.raises(SolverNotAvailableError, match="available backends"):
        ConstrainedDMC(model, 15, 5, 10.0, BENCH, solver="gurobi")
    with pytest.raises(MPCValueError, match="u0"):
        ConstrainedDMC(model, 15, 5, 10.0, BENCH, u0=11.0)
    with pytest.raises(MPCTypeError, match="solver_settings"):
        ConstrainedDMC(model, 15, 5, 10.0, BENCH, solver_settings=[("max_iter", 3)])
    ctl = ConstrainedDMC(model, 15, 5, 10.0, BENCH, u0=5.0)
    with pytest.raises(MPCValueError, match="f"):
        ctl.solve(np.zeros(14), 1.0, 5.0)
    with pytest.raises(MPCValueError, match="f"):
        ctl.solve(np.full(15, np.nan), 1.0, 5.0)
    with pytest.raises(MPCValueError, match="u_prev"):
        ctl.solve(np.zeros(15), 1.0, math.nan)
    with pytest.raises(MPCValueError, match="w"):
        ctl.step(1.0, np.zeros(3))
    with pytest.raises(MPCValueError, match="y"):
        ctl.step(math.nan, 1.0)
    assert ctl.u_prev == 5.0 and ctl.last_solution is None


@pytest.mark.parametrize("make", [stable_plant, integrating_plant])
def test_unconstrained_first_gives_the_same_loop_and_skips_the_solver_when_nothing_is_active(make):
    plant = make(u_ref=5.0, y0=50.0)
    model = plant.model()
    ref = np.r_[np.full(5, 50.0), np.full(40, 120.0)]   # slew and voltage limits bind early on
    plain = ConstrainedDMC(model, 15, 5, 10.0, BENCH, u0=5.0, solver="daqp")
    u_plain = _loop(plain, plant, ref)
    plant.reset()
    first = ConstrainedDMC(model, 15, 5, 10.0, BENCH, u0=5.0, solver="daqp", unconstrained_first=True)
    backends = []
    y = plant.y
    us = []
    for w in ref:
        us.append(first.step(y, w))
        backends.append(first.last_solution.backend)
        y = plant.step(us[-1], 0.01)
    np.testing.assert_allclose(us, u_plain, atol=1e-8)
    assert "eq21" in backends and "daqp" in backends   # both paths taken
    with pytest.raises(MPCTypeError, match="unconstrained_first"):
        ConstrainedDMC(model, 15, 5, 10.0, BENCH, unconstrained_first=1)
