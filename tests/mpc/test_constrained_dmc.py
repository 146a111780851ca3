"""ConstrainedDMC: the plan is the hard-constrained optimum whenever one exists (checked
against an independent CVXPY model), the minimum-violation plan otherwise, eq 21 exactly
when no limit is active, and the fallback chain keeps every hard limit and the stroke limits."""

import dataclasses
import logging
import math

import numpy as np
import pytest

from mpc import Constraints, SolverNotAvailableError, StepResponse
from mpc.controllers.constrained_dmc import ClippedDMC, ConstrainedDMC
from mpc.errors import MPCTypeError, MPCValueError
from mpc.qp import HARD_TOL, Solution, SolveStatus, available_backends

from _mpc_cvx_reference import hard_plan, minimum_violation, plan_violation, stroke_active
from _mpc_linear_plant import integrating_plant, stable_plant
from _mpc_qp_cases import random_model

BENCH = Constraints(u_min=0.0, u_max=10.0, du_max=0.3, y_min=0.0, y_max=200.0)
EXACT = [b for b in ("osqp", "daqp", "quadprog") if b in available_backends()]


def _loop(ctl, plant, ref):
    y = plant.y
    us = []
    for w in ref:
        u = ctl.step(y, w)
        us.append(u)
        y = plant.step(u, 0.01)
    return np.array(us)


def _gain(g, p, m, lam):
    """G of eq 18 and K of eq 21 built here from the coefficients, independently."""
    g = np.asarray(g, dtype=float)
    G = np.array([[g[i - j] if i >= j else 0.0 for j in range(m)] for i in range(p)])
    return G, np.linalg.solve(G.T @ G + lam * np.eye(m), G.T)


def test_dynamic_matrix_and_gain_are_eqs_18_and_21():
    model = stable_plant().model()
    c = ConstrainedDMC(model, 15, 5, 10.0, BENCH, u0=5.0)
    G, K = _gain(model.g, 15, 5, 10.0)
    np.testing.assert_allclose(c.G, G, atol=1e-12)
    np.testing.assert_allclose(c.K, K, atol=1e-10)


def _far_case(rng, *, feasible_bias=True):
    """A long-horizon, far-reference draw: (G, lam, c, f, w, u_prev)."""
    model = random_model(rng, n=80)
    p = int(rng.integers(20, 61))
    m = int(rng.integers(3, min(16, p) + 1))
    lam = float(rng.uniform(0.5, 100.0))
    G, _ = _gain(model.extended(p), p, m, lam)
    u_prev = float(rng.uniform(3.0, 7.0))
    y0 = float(rng.uniform(100.0, 300.0))
    drift = rng.normal(0.0, 1.5)
    f = y0 + drift * np.arange(1, p + 1) + np.cumsum(rng.normal(0.0, 0.3, p))
    above = rng.random() < 0.5
    room = rng.uniform(2.0, 60.0) if feasible_bias else rng.uniform(-30.0, 5.0)
    if above:
        y_max, y_min = float(max(y0, f[: 3].max()) + room), -math.inf
        w = y_max + rng.uniform(50.0, 400.0)                 # far beyond the bound
    else:
        y_min, y_max = float(min(y0, f[: 3].min()) - room), math.inf
        w = y_min - rng.uniform(50.0, 400.0)
    c = Constraints(u_min=0.0, u_max=10.0, du_max=float(rng.uniform(0.05, 1.0)), y_min=y_min, y_max=y_max)
    return G, lam, c, f, np.full(p, w), u_prev, model


def _close(du, ref, solver):
    """The applied move within 1e-5 V (exact backends; the reference is Clarabel's interior
    point) or 1e-4 V (OSQP, ADMM, when its point does not verify as exact); the whole plan
    within 1e-4 V resp. 5 mV."""
    exact = solver != "osqp"
    assert abs(du[0] - ref[0]) <= (1e-5 if exact else 1e-4)
    np.testing.assert_allclose(du, ref, atol=1e-4 if exact else 5e-3)


def _controller(model, G, lam, c, solver):
    p, m = G.shape
    return ConstrainedDMC(model, p, m, lam, c, solver=solver, u0=5.0)


@pytest.mark.parametrize("solver", EXACT)
def test_soft_stroke_limits_give_the_hard_solution_on_long_horizons_and_far_references(solver):
    rng = np.random.default_rng(310)
    checked = active = rescued = 0
    for _ in range(40):
        G, lam, c, f, w, u_prev, model = _far_case(rng)
        ref = hard_plan(G, lam, c, f, w, u_prev)
        if ref is None or minimum_violation(G, c, f, u_prev) > 1e-6:
            continue
        sol = _controller(model, G, lam, c, solver).solve(f, w, u_prev)
        assert sol.slack == 0.0 and sol.path in ("qp", "exact_fallback"), (sol.status, sol.cause)
        # a cold-started OSQP may not converge on a far-reference draw: the exact second solver answers
        rescued += sol.path == "exact_fallback"
        _close(sol.du, ref, "daqp" if sol.path == "exact_fallback" else solver)
        checked += 1
        active += stroke_active(G, c, f, ref)
    assert checked >= 15 and active >= 10   # the stroke limits bind in most of the draws checked
    assert rescued <= (checked // 5 if solver == "osqp" else 0)


@pytest.mark.parametrize("solver", EXACT)
def test_infeasible_stroke_limits_get_the_minimum_violation_plan(solver):
    rng = np.random.default_rng(320)
    checked = 0
    for _ in range(40):
        G, lam, c, f, w, u_prev, model = _far_case(rng, feasible_bias=False)
        least = minimum_violation(G, c, f, u_prev)
        if least <= 1e-3:
            continue
        for soft in (True, False):
            cc = dataclasses.replace(c, soft_output=soft)
            ctl = _controller(model, G, lam, cc, solver)
            sol = ctl.solve(f, w, u_prev)
            assert ctl.qp.hard_violation(sol.du, u_prev) <= HARD_TOL
            rows = G.shape[0]
            tol = 1e-3 if solver != "osqp" else 0.05 * rows   # OSQP: STROKE_TOL per row at most
            # an ADMM plan may be HARD_TOL outside a slew or voltage limit, which can lower
            # the predicted violation by at most HARD_TOL x sum |G|
            below = 1e-4 + (HARD_TOL * np.abs(G).sum() if solver == "osqp" else 0.0)
            assert least - below <= plan_violation(G, cc, f, sol.du) <= least + tol
            assert sol.slack > 0 and sol.path in ("relaxed", "exact_fallback", "min_violation")
            if soft:
                assert sol.status in (SolveStatus.SOLVED, SolveStatus.FALLBACK)
            else:
                assert sol.status is SolveStatus.FALLBACK and sol.cause.startswith(("infeasible", "inaccurate",
                                                                                     "error", "iteration"))
        checked += 1
    assert checked >= 10


def test_hard_limits_that_cannot_be_met_are_counted_and_logged_once_per_decade(caplog):
    plant = integrating_plant(u_ref=5.0, y0=100.0)
    c = Constraints(u_min=0.0, u_max=10.0, du_max=0.3, y_min=300.0, y_max=500.0, soft_output=False)
    ctl = ConstrainedDMC(plant.model(), 20, 5, 10.0, c, u0=5.0, solver="daqp")
    with caplog.at_level(logging.WARNING, logger="mpc.controllers.constrained_dmc"):
        us = _loop(ctl, plant, np.full(120, 400.0))
    n = ctl.fallback_causes["infeasible"]
    assert n >= 10 and n == ctl.fallback_count
    logged = [r.getMessage() for r in caplog.records if "infeasible" in r.getMessage()]
    assert len(logged) == 1 + int(math.log10(n))    # the 1st, 10th, 100th, ...
    assert [int(msg.split("#")[1].split()[0]) for msg in logged] == [10 ** k for k in range(len(logged))]
    # each warning names the cause, the full reason and where the plan came from
    assert all("'infeasible' (infeasible: hard stroke limits cannot be met)" in msg and "'relaxed'" in msg
               for msg in logged)
    assert plant.y > 300.0      # the minimum-violation plan drives it into the band: not eq 21 blindly
    assert np.all((us >= 0.0) & (us <= 10.0)) and np.all(np.abs(np.diff(np.r_[5.0, us])) <= 0.3 + 1e-12)


def test_a_hard_stroke_limit_holds_when_the_reference_lies_beyond_it():
    # the case where hard limits used to fall back to eq 21 and pass the limit
    plant = integrating_plant(u_ref=5.0, y0=100.0)
    c = Constraints(u_min=0.0, u_max=10.0, du_max=0.5, y_max=150.0, soft_output=False)
    ctl = ConstrainedDMC(plant.model(), 30, 8, 10.0, c, u0=5.0, solver="osqp")
    _loop(ctl, plant, np.full(200, 400.0))
    assert plant.y <= 150.0 + 1e-6 and plant.y >= 149.0


@pytest.mark.parametrize("solver", EXACT)
@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("side", ["u_max", "u_min", "du_max", "du_min", "y_max", "y_min"])
def test_eq21_is_used_exactly_when_its_plan_is_inside_every_limit(solver, seed, side):
    """Each limit placed just outside and just inside eq 21's plan: inside, the answer is
    eq 21 with no solver call; outside, the QP runs and its plan meets the limit."""
    rng = np.random.default_rng(400 + seed)
    model = integrating_plant().model() if seed % 2 else stable_plant().model()
    p, m, lam = 15, 5, float(rng.uniform(1.0, 20.0))
    G, K = _gain(model.g, p, m, lam)
    u_prev = 5.0
    f = 50.0 + np.cumsum(rng.normal(0.0, 0.5, p))
    w = np.full(p, 50.0 + rng.uniform(-40.0, 40.0))
    plan = K @ (w - f)
    u, y = u_prev + np.cumsum(plan), G @ plan + f
    value = {"u_max": u.max(), "u_min": u.min(), "du_max": plan.max(), "du_min": plan.min(),
             "y_max": y.max(), "y_min": y.min()}[side]
    for delta, inside in ((1e-6, True), (-1e-3, False)):
        outward = delta if side.endswith("max") else -delta
        lim = {side: value + outward}
        if side.startswith("du") and ((side == "du_max") != (value > 0)):
            continue   # a slew limit on the wrong side of zero is not a valid limit
        if (side == "u_min" and value + outward > u_prev) or (side == "u_max" and value + outward < u_prev):
            continue   # the limit would exclude the command already applied
        if side == "du_max":
            lim["du_min"] = -math.inf
        elif side == "du_min":
            lim["du_max"] = math.inf
        c = Constraints(**lim)
        ctl = ConstrainedDMC(model, p, m, lam, c, solver=solver, u0=u_prev)
        sol = ctl.solve(f, w, u_prev)
        assert sol.status is SolveStatus.SOLVED
        if inside:
            assert sol.path == "unconstrained" and sol.iterations == 0
            np.testing.assert_allclose(sol.du, plan, atol=1e-9)
        else:
            assert sol.path == "qp" and sol.backend == solver
            ref = hard_plan(G, lam, c, f, w, u_prev)
            _close(sol.du, ref, solver)


def test_slew_and_voltage_limits_shape_the_plan():
    model = integrating_plant().model()
    ctl = ConstrainedDMC(model, 15, 5, 1.0, Constraints(u_min=0.0, u_max=6.0, du_max=0.3), u0=5.0)
    sol = ctl.solve(np.full(15, 0.0), 300.0, 5.0)   # far setpoint: push as hard as allowed
    np.testing.assert_allclose(sol.du, [0.3, 0.3, 0.3, 0.1, 0.0], atol=1e-6)
    with pytest.raises(dataclasses.FrozenInstanceError):
        sol.status = "x"
    assert ctl.last_solution is sol


class _Stub:
    """A backend that misbehaves in a chosen way."""

    name = "stub"

    def __init__(self, mode, over=0.0):
        self.mode, self.over = mode, over

    def solve(self, problem, warm=None):
        m = problem.structure.n_du
        if self.mode == "raise":
            raise RuntimeError("solver crashed")
        if self.mode == "nan":
            return Solution(du=np.full(m, np.nan), status=SolveStatus.SOLVED, backend="stub", x=np.full(m, np.nan))
        if self.mode == "violate":   # a plan `over` V beyond the slew limit on its first move
            x = np.zeros(m)
            x[0] = 0.3 + self.over
            return Solution(du=x.copy(), status=SolveStatus.SOLVED, backend="stub", x=x, problem=problem)
        status = {"budget": SolveStatus.ITERATION_LIMIT, "clock": SolveStatus.TIME_LIMIT}[self.mode]
        return Solution(du=np.zeros(m), status=status, backend="stub")


def _failing(mode, c=BENCH, second=None, **kw):
    plant = integrating_plant(u_ref=5.0, y0=50.0)
    ctl = ConstrainedDMC(plant.model(), 15, 5, 10.0, c, u0=5.0)
    ctl.backend = ctl.chain.backend = _Stub(mode, **kw)
    ctl.chain.second = second
    return plant, ctl


@pytest.mark.parametrize("mode, why", [("raise", "error"), ("nan", "error"), ("violate", "error"),
                                       ("budget", "iteration_limit"), ("clock", "time_limit")])
def test_solver_trouble_falls_back_to_the_exact_second_solver(mode, why):
    plant, ctl = _failing(mode, second=ConstrainedDMC(integrating_plant().model(), 15, 5, 10.0, BENCH,
                                                        solver="daqp").backend, over=1.0)
    w = np.full(15, 120.0)
    f = ctl._predict_free(plant.y)
    sol = ctl.solve(f, w, 5.0)
    ref = hard_plan(ctl.G, 10.0, BENCH, f, w, 5.0)
    assert sol.fallback and sol.cause.startswith(why) and sol.path == "exact_fallback"
    np.testing.assert_allclose(sol.du, ref, atol=1e-6)


def test_without_a_second_solver_the_stroke_limits_still_hold():
    c = Constraints(u_min=0.0, u_max=10.0, du_max=0.3, y_max=60.0)
    plant, ctl = _failing("budget", c=c)
    us = _loop(ctl, plant, np.full(150, 120.0))
    assert ctl.fallback_causes["iteration_limit"] == ctl.fallback_count >= 100
    assert ctl.path_counts["min_violation"] + ctl.path_counts["unconstrained"] == 150
    assert plant.y <= 60.0 + 0.5    # braked in time: not eq 21's 120 mm
    assert np.all(np.abs(np.diff(np.r_[5.0, us])) <= 0.3 + 1e-12)


def test_without_output_limits_the_last_link_is_eq21_projected():
    c = Constraints(u_min=0.0, u_max=10.0, du_max=0.3)
    plant, ctl = _failing("raise", c=c)
    f = ctl._predict_free(plant.y)
    w = np.full(15, 120.0)
    _, K = _gain(ctl.model.extended(15), 15, 5, 10.0)
    first = float(np.clip((K @ (w - f))[0], -0.3, 0.3))
    u = ctl.step(plant.y, 120.0)
    assert ctl.last_solution.path == "eq21_projected" and u == pytest.approx(5.0 + first, abs=1e-12)


def test_fallbacks_are_counted_under_the_first_word_of_their_cause():
    # the cause of a crashed backend holds two colons: "error: RuntimeError: solver crashed"
    plant, ctl = _failing("raise", c=Constraints(u_min=0.0, u_max=10.0, du_max=0.3))
    ctl.step(plant.y, 120.0)
    ctl.step(plant.y, 120.0)
    assert ctl.last_solution.cause == "error: RuntimeError: solver crashed"
    assert dict(ctl.fallback_causes) == {"error": 2} and ctl.fallback_count == 2
    assert dict(ctl.path_counts) == {"eq21_projected": 2}


def test_a_fallback_without_a_cause_is_counted_as_unknown():
    plant, ctl = _failing("raise")
    bare = Solution(du=np.zeros(5), status=SolveStatus.FALLBACK, backend="stub", path="brake")
    ctl.chain.solve = lambda problem, u_prev, warm: bare
    assert ctl.step(plant.y, 120.0) == pytest.approx(5.0)
    assert dict(ctl.fallback_causes) == {"unknown": 1} and ctl.fallback_count == 1


def test_a_non_finite_first_move_from_the_chain_holds_the_command():
    # the last guard of step(): whatever reaches it, the applied move is finite and no move at all for NaN
    plant, ctl = _failing("raise")
    bad = Solution(du=np.full(5, np.nan), status=SolveStatus.SOLVED, backend="stub", path="qp")
    ctl.chain.solve = lambda problem, u_prev, warm: bad
    assert ctl.step(plant.y, 120.0) == 5.0
    assert ctl.u_prev == 5.0
    assert ctl.last_problem is not None and ctl.last_problem.q.shape == (5,)   # the step's QP, not None


@pytest.mark.parametrize("over, rejected", [(2e-4, True), (5e-5, False)])
def test_a_plan_over_a_hard_limit_by_more_than_the_tolerance_is_rejected(over, rejected):
    c = Constraints(u_min=0.0, u_max=10.0, du_max=0.3)
    plant, ctl = _failing("violate", c=c, over=over)
    u = ctl.step(plant.y, 120.0)
    assert ctl.last_solution.fallback is rejected
    assert u - 5.0 <= 0.3   # the applied move is projected in either case


def test_u_prev_at_a_voltage_limit_and_an_asymmetric_slew():
    model = integrating_plant().model()
    c = Constraints(u_min=0.0, u_max=10.0, du_max=0.5, du_min=-0.1, y_max=1000.0)
    for solver in EXACT:
        ctl = ConstrainedDMC(model, 15, 5, 1.0, c, solver=solver, u0=10.0)
        up = ctl.solve(np.zeros(15), 300.0, 10.0)      # wants more: already at u_max
        np.testing.assert_allclose(up.du, 0.0, atol=1e-6)
        down = ctl.solve(np.full(15, 300.0), 0.0, 10.0)  # wants less: at most 0.1 V per sample
        np.testing.assert_allclose(down.du, -0.1, atol=1e-6)


def test_bad_settings_raise_at_construction_and_nothing_is_printed(capfd):
    model = integrating_plant().model()
    with pytest.raises(MPCValueError, match=r"unknown osqp setting\(s\) \['bogus_key'\]; accepted: "):
        ConstrainedDMC(model, 15, 5, 10.0, BENCH, solver_settings={"bogus_key": 1})
    with pytest.raises(MPCValueError, match=r"osqp setting 'max_iter' must be an int >= 1, got -5"):
        ConstrainedDMC(model, 15, 5, 10.0, BENCH, solver_settings={"max_iter": -5})
    with pytest.raises(MPCValueError, match=r"unknown daqp setting"):
        ConstrainedDMC(model, 15, 5, 10.0, BENCH, solver="daqp", solver_settings={"max_iter": 5})
    for solver in EXACT:
        plant = integrating_plant(u_ref=5.0, y0=150.0)
        _loop(ConstrainedDMC(plant.model(), 15, 5, 10.0, BENCH, solver=solver, u0=5.0), plant, np.full(60, 400.0))
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_default_budget_is_iterations_not_wall_clock():
    from mpc.qp.backends.osqp_backend import DEFAULT_SETTINGS
    assert "time_limit" not in DEFAULT_SETTINGS and DEFAULT_SETTINGS["adaptive_rho_interval"] > 0


def test_bad_arguments_raise_and_leave_state_unchanged():
    model = integrating_plant().model()
    with pytest.raises(MPCTypeError, match=r"^constraints must be a Constraints, got dict"):
        ConstrainedDMC(model, 15, 5, 10.0, {"u_max": 10.0})
    with pytest.raises(SolverNotAvailableError, match=r"available backends"):
        ConstrainedDMC(model, 15, 5, 10.0, BENCH, solver="gurobi")
    with pytest.raises(MPCValueError, match=r"^u0 must lie in"):
        ConstrainedDMC(model, 15, 5, 10.0, BENCH, u0=11.0)
    with pytest.raises(MPCValueError, match=r"^u0 must lie in \[u_min, u_max\] = \[0.0, 10.0\]"):
        ConstrainedDMC(model, 15, 5, 10.0, BENCH, u0=-1.0)
    with pytest.raises(MPCTypeError, match=r"^solver_settings must be a mapping or None, got list"):
        ConstrainedDMC(model, 15, 5, 10.0, BENCH, solver_settings=[("max_iter", 3)])
    with pytest.raises(MPCTypeError, match=r"^unconstrained_first must be a bool, got int"):
        ConstrainedDMC(model, 15, 5, 10.0, BENCH, unconstrained_first=1)
    ctl = ConstrainedDMC(model, 15, 5, 10.0, BENCH, u0=5.0)
    with pytest.raises(MPCValueError, match=r"^f must be a finite array of length p = 15"):
        ctl.solve(np.zeros(14), 1.0, 5.0)
    with pytest.raises(MPCValueError, match=r"^f must be a finite array"):
        ctl.solve(np.full(15, np.nan), 1.0, 5.0)
    with pytest.raises(MPCValueError, match=r"^u_prev must be a finite real number"):
        ctl.solve(np.zeros(15), 1.0, math.nan)
    assert ctl.u_prev == 5.0 and ctl.last_solution is None and ctl.last_problem is None


@pytest.mark.parametrize("make", [stable_plant, integrating_plant])
def test_qp_at_every_step_gives_the_same_loop_as_eq21_first(make):
    plant = make(u_ref=5.0, y0=50.0)
    model = plant.model()
    ref = np.r_[np.full(5, 50.0), np.full(40, 120.0)]   # slew and voltage limits bind early on
    every = ConstrainedDMC(model, 15, 5, 10.0, BENCH, u0=5.0, solver="daqp", unconstrained_first=False)
    u_every = _loop(every, plant, ref)
    plant.reset()
    first = ConstrainedDMC(model, 15, 5, 10.0, BENCH, u0=5.0, solver="daqp")
    u_first = _loop(first, plant, ref)
    np.testing.assert_allclose(u_first, u_every, atol=1e-8)
    assert first.path_counts["unconstrained"] > 0 and first.path_counts["qp"] > 0
    assert every.path_counts["unconstrained"] == 0


def test_clipped_dmc_moves_by_eq_21_when_no_limit_binds_and_takes_its_range_from_the_constraints():
    model = stable_plant().model()
    c = Constraints(u_min=-1.0, u_max=10.0, du_max=0.5)
    ctl = ClippedDMC(model, 15, 5, 10.0, c)
    assert ctl.u_prev == 5.0                               # the documented default u0 (neutral)
    _, K = _gain(model.extended(15), 15, 5, 10.0)
    # at rest with no past moves the free response is the measurement: f = 40 mm everywhere
    first = float(K[0] @ np.full(15, 0.5))
    assert 0.0 < first < 0.5                               # eq 21's move, inside the slew limit
    assert ctl.step(40.0, 40.5) == pytest.approx(5.0 + first, abs=1e-12)
    with pytest.raises(MPCValueError, match=r"^u0 must lie in \[u_min, u_max\] = \[-1.0, 10.0\]"):
        ClippedDMC(model, 15, 5, 10.0, c, u0=-2.0)
    with pytest.raises(MPCValueError, match=r"^u0 must lie in"):
        ClippedDMC(model, 15, 5, 10.0, c, u0=11.0)
    assert ClippedDMC(model, 15, 5, 10.0, c, N=20).N == 20
    with pytest.raises(MPCTypeError, match=r"^constraints must be a Constraints, got dict"):
        ClippedDMC(model, 15, 5, 10.0, {"u_max": 10.0})


def _dead_time_model(d):
    """A first-order step response with d samples of dead time (g_1 = ... = g_d = 0)."""
    g = np.r_[np.zeros(d), 2.0 * (1.0 - 0.8 ** np.arange(1, 41))]
    return StepResponse(g)


def test_a_refused_model_leaves_the_controller_and_its_qp_unchanged():
    # λ = 0 needs a full-rank G: 10 samples of dead time (more than p) leave no move any effect
    ctl = ConstrainedDMC(_dead_time_model(0), 8, 3, 0.0, BENCH, solver="daqp", u0=5.0)
    old, G = ctl.model, ctl.G.copy()
    with pytest.raises(MPCValueError, match=r"^lam = 0"):
        ctl.replace_model(_dead_time_model(10))
    assert ctl.model is old
    np.testing.assert_array_equal(ctl.G, G)
    np.testing.assert_array_equal(ctl.qp.G, G)


def test_replace_model_works_for_a_backend_without_in_place_updates():
    ctl = ConstrainedDMC(_dead_time_model(0), 8, 3, 1.0, BENCH, solver="daqp", u0=5.0)
    new = _dead_time_model(1)
    ctl.replace_model(new)
    assert ctl.model is new
    np.testing.assert_allclose(ctl.qp.structure.P_dense, 2.0 * (ctl.G.T @ ctl.G + np.eye(3)))


def test_each_qp_is_warm_started_from_the_previous_plan_shifted_by_one_sample():
    model = integrating_plant().model()
    ctl = ConstrainedDMC(model, 15, 5, 1.0, Constraints(u_min=0.0, u_max=10.0, du_max=0.3), u0=5.0,
                         solver="daqp", unconstrained_first=False)
    seen = []
    solve = ctl.backend.solve
    ctl.backend.solve = ctl.chain.backend.solve = lambda problem, warm=None: seen.append(warm) or solve(problem, warm)
    first = ctl.solve(np.zeros(15), 300.0, 5.0)            # slew-limited: [0.3, 0.3, 0.3, 0.3, 0.3]
    ctl.solve(np.zeros(15), 300.0, 5.3)
    assert seen[0] is None
    np.testing.assert_allclose(seen[1].x, np.r_[first.du[1:], 0.0])
    y = first.y                                             # 5 voltage rows, then 5 slew rows
    np.testing.assert_allclose(seen[1].y, np.r_[y[1:5], y[4], y[6:10], y[9]])
    ctl.reset()
    ctl.solve(np.zeros(15), 300.0, 5.0)
    assert seen[2] is None                                  # reset forgets the warm start


def test_constructor_arguments_reach_the_controller_and_its_qp():
    model = integrating_plant().model()
    c = Constraints(u_min=0.0, u_max=10.0, du_max=0.3, y_max=500.0)
    ctl = ConstrainedDMC(model, 15, 5, 10.0, c, solver="daqp", N=25, unconstrained_first=False, y_margin=2.0)
    assert ctl.u_prev == 5.0 and ctl.N == 25 and ctl.solver == "daqp" and ctl.unconstrained_first is False
    np.testing.assert_array_equal(ctl.qp.margins, np.full(15, 2.0))
    assert "solver='daqp'" in repr(ctl)
    ctl.reset(7.0)
    assert ctl.u_prev == 7.0


def test_last_problem_is_the_relaxed_qp_when_the_stroke_limits_cannot_be_met():
    plant = integrating_plant(u_ref=5.0, y0=100.0)
    c = Constraints(u_min=0.0, u_max=10.0, du_max=0.3, y_min=300.0, y_max=500.0)
    ctl = ConstrainedDMC(plant.model(), 20, 5, 10.0, c, u0=5.0, solver="daqp")
    f, w = np.full(20, 100.0), np.full(20, 400.0)
    sol = ctl.solve(f, w, 5.0)
    hard = ctl.qp.problem(f, w, 5.0)
    rs = hard.structure.rows.stroke
    assert sol.path == "relaxed" and ctl.last_problem is sol.problem
    assert np.all(ctl.last_problem.l[rs] <= hard.l[rs]) and np.any(ctl.last_problem.l[rs] < hard.l[rs] - 1.0)
