"""Multivariable DMC (issue 28): the block model against the SISO one, eq 21 in block form
against the QP, the constrained controller against CVXPY, the dispatch from DMC and
ConstrainedDMC."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpc import (DMC, ClippedDMC, ConstrainedDMC, ConstrainedMultivariableDMC, Constraints, MPCTypeError, MPCValueError,
                 MultivariableDMC, StepResponse, run_closed_loop, supply_limit)
from mpc.dmc import dynamic_matrix
from mpc.contour_error import contour_weights, path_tangents

from _mpc_cvx_block import block_min_violation, block_plan
from _mpc_linear_plant import integrating_plant, stable_plant
from _mpc_multi_plant import LinearMultiPlant, two_axis_plant

C2 = Constraints(u_min=[0, 0], u_max=[10, 10], du_max=[0.5, 0.5], y_min=[0, 0], y_max=[500, 500])


@pytest.fixture(scope="module")
def coupled():
    return two_axis_plant(coupling=0.05).model(80)


def test_block_dynamic_matrix_is_the_siso_matrices_of_each_pair(coupled):
    ctl = MultivariableDMC(coupled, p=12, m=5, lam=1.0)
    for i in range(2):
        for j in range(2):
            block = ctl.G[i * 12 : (i + 1) * 12, j * 5 : (j + 1) * 5]
            np.testing.assert_array_equal(block, dynamic_matrix(coupled.siso(i, j), 12, 5))


def test_uncoupled_model_moves_exactly_like_two_siso_dmcs():
    plant = LinearMultiPlant([[integrating_plant(), None], [None, stable_plant()]], y0=(100.0, 0.0))
    sr = plant.model(60)
    mimo = DMC(sr, p=15, m=4, lam=3.0, u0=[5.0, 5.0])
    sisos = [DMC(sr.siso(i, i), p=15, m=4, lam=3.0, u0=5.0) for i in range(2)]
    y = plant.measure()
    rng = np.random.default_rng(1)
    for k in range(40):
        w = rng.uniform(-20, 20, size=(15, 2)) + [120.0, 5.0]
        u = mimo.step(y, w)
        u_ref = [sisos[i].step(float(y[i]), w[:, i]) for i in range(2)]
        np.testing.assert_allclose(u, u_ref, rtol=0, atol=1e-9)
        y = plant.step(u, 0.01)


def test_output_and_move_weights_scale_the_block_cost(coupled):
    base = MultivariableDMC(coupled, p=10, m=3, lam=2.0)
    weighted = MultivariableDMC(coupled, p=10, m=3, lam=2.0, output_weights=[4.0, 4.0], move_weights=[4.0, 4.0])
    np.testing.assert_allclose(weighted.K, base.K, atol=1e-12)        # q and r scaled alike: same plan
    G = base.G
    Q, R = np.diag(np.repeat([1.0, 9.0], 10)), 2.0 * np.diag(np.repeat([1.0, 0.5], 3))
    K = np.linalg.solve(G.T @ Q @ G + R, G.T @ Q)
    np.testing.assert_allclose(MultivariableDMC(coupled, p=10, m=3, lam=2.0, output_weights=[1, 9],
                                                move_weights=[1, 0.5]).K, K, atol=1e-10)


def test_dmc_and_constrained_dmc_dispatch_a_multivariable_model(coupled):
    assert isinstance(DMC(coupled, p=20, m=10, lam=80.0), MultivariableDMC)
    ctl = ConstrainedDMC(coupled, p=20, m=10, lam=80.0, constraints=C2, u0=[5, 5])
    assert isinstance(ctl, ConstrainedMultivariableDMC)
    assert ctl.G.shape == (40, 20) and ctl.u_prev.tolist() == [5.0, 5.0]
    assert type(DMC(coupled.siso(0, 0), p=20, m=10, lam=80.0)) is DMC


def test_subclasses_without_a_multivariable_form_refuse_one(coupled):

    with pytest.raises(MPCTypeError, match="single-input"):
        ClippedDMC(coupled, p=20, m=10, lam=80.0, constraints=C2)


@pytest.mark.parametrize("kw, match", [
    ({"u0": [5, 5, 5]}, "u0"), ({"u0": [11, 5]}, "u0"), ({"output_weights": [1, -1]}, "output_weights"),
    ({"move_weights": [0, 1]}, "move_weights"), ({"contour_weight": 0.5}, "contour_weight"),
])
def test_bad_arguments_are_refused_by_name(coupled, kw, match):
    with pytest.raises(MPCValueError, match=match):
        ConstrainedDMC(coupled, p=20, m=10, lam=80.0, constraints=C2, **({"u0": [5, 5]} | kw))


def test_bad_measurement_or_setpoint_leaves_the_state_unchanged(coupled):
    ctl = ConstrainedDMC(coupled, p=20, m=10, lam=80.0, constraints=C2, u0=[5, 5])
    ctl.step([250.0, 250.0], [255.0, 245.0])
    before = (ctl.u_prev, ctl.du_past)
    for y, w in (([math.nan, 250.0], 250.0), ([250.0], 250.0), ([250.0, 250.0], np.ones((3, 2)))):
        with pytest.raises(MPCValueError):
            ctl.step(y, w)
    np.testing.assert_array_equal(ctl.u_prev, before[0])
    np.testing.assert_array_equal(ctl.du_past, before[1])


def test_eq21_in_block_form_is_the_qp_solution_when_no_limit_is_active(coupled):
    wide = Constraints(u_min=[-1e3, -1e3], u_max=[1e3, 1e3], du_max=[1e3, 1e3], y_min=[-1e5, -1e5], y_max=[1e5, 1e5])
    for kappa in (1.0, 3.0):
        free = MultivariableDMC(coupled, p=20, m=10, lam=80.0, u0=[5, 5], contour_weight=kappa)
        qp = ConstrainedMultivariableDMC(coupled, p=20, m=10, lam=80.0, constraints=wide, u0=[5, 5],
                                         unconstrained_first=False, solver="daqp", contour_weight=kappa)
        plant = two_axis_plant(coupling=0.05)
        y = plant.measure()
        for k in range(25):
            w = np.column_stack([250 + 20 * np.sin(0.1 * (k + np.arange(1, 21))), 250 + 20 * np.cos(0.1 * (k + np.arange(1, 21)))])
            u_free, u_qp = free.step(y, w), qp.step(y, w)
            np.testing.assert_allclose(u_qp, u_free, atol=1e-7)
            assert qp.last_solution.path == "qp"
            y = plant.step(u_free, 0.01)


def _state(seed):
    rng = np.random.default_rng(seed)
    f = np.stack([rng.uniform(50, 450) + np.cumsum(rng.normal(0, 3, 20)) for _ in range(2)])
    w = f + rng.uniform(-80, 80, size=(2, 1))
    return f, w, rng.uniform(2, 8, size=2)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("solver", ["osqp", "daqp"])
def test_constrained_plan_matches_cvxpy_with_per_axis_and_joint_limits(coupled, seed, solver):
    c = Constraints(u_min=[1, 0], u_max=[9, 10], du_max=[0.3, 0.5], y_min=[40, 40], y_max=[460, 460],
                    joint=supply_limit(4.0))
    f, w, u_prev = _state(seed)
    u_prev = 5.0 + (u_prev - 5.0) * min(1.0, 3.5 / np.abs(u_prev - 5.0).sum())     # inside the joint limit
    ctl = ConstrainedMultivariableDMC(coupled, p=20, m=10, lam=8.0, constraints=c, solver=solver)
    sol = ctl.solve(f.reshape(-1), w.T, u_prev)
    ref = block_plan(coupled, 20, 10, 8.0, c, f, w, u_prev)
    if ref is None:
        assert sol.slack > 0.0
        return
    np.testing.assert_allclose(sol.du, ref, atol=2e-3 if solver == "osqp" else 1e-5)


@pytest.mark.parametrize("seed", range(3))
def test_contour_weighted_plan_matches_cvxpy(coupled, seed):
    f, _, u_prev = _state(seed)
    t = np.arange(1, 21) * 0.02
    w = np.stack([250 + 50 * np.cos(t * 3), 250 + 50 * np.sin(t * 3)])
    ctl = ConstrainedMultivariableDMC(coupled, p=20, m=10, lam=8.0, constraints=C2, solver="daqp", contour_weight=5.0)
    sol = ctl.solve(f.reshape(-1), w.T, u_prev)
    W = contour_weights(w.T, np.ones(2), 5.0)
    assert np.all(np.linalg.eigvalsh(W) > 0.19)
    np.testing.assert_allclose(sol.du, block_plan(coupled, 20, 10, 8.0, C2, f, w, u_prev, W=W), atol=1e-5)


def test_stroke_limits_that_cannot_be_met_are_violated_least_and_no_more(coupled):
    c = Constraints(u_min=[0, 0], u_max=[10, 10], du_max=[0.1, 0.1], y_min=[100, 100], y_max=[400, 400])
    f = np.stack([np.linspace(395, 440, 20), np.linspace(105, 60, 20)])     # heading out of both
    ctl = ConstrainedMultivariableDMC(coupled, p=20, m=10, lam=8.0, constraints=c, solver="daqp")
    sol = ctl.solve(f.reshape(-1), np.full((20, 2), 250.0), [5.0, 5.0])
    assert sol.path == "relaxed" and sol.slack > 0.0
    yhat = ctl.G @ sol.du + f.reshape(-1)
    total = float(np.sum(np.maximum(yhat - 400, 0)) + np.sum(np.maximum(100 - yhat, 0)))
    assert total == pytest.approx(block_min_violation(coupled, 20, 10, c, f, [5.0, 5.0]), abs=1e-3)


@pytest.mark.parametrize("seed", range(8))
def test_fuzzed_limits_are_never_broken_in_closed_loop(seed):
    rng = np.random.default_rng(100 + seed)
    lo = rng.uniform(0, 4, 2)
    hi = lo + rng.uniform(2, 6, 2)
    u0 = np.clip([5.0, 5.0], lo, hi)
    total = float(np.abs(u0 - 5.0).sum() + rng.uniform(0.2, 3.0))      # the start command within it
    c = Constraints(u_min=lo, u_max=hi, du_max=rng.uniform(0.05, 1.0, 2), y_min=[150, 150], y_max=[350, 350],
                    joint=supply_limit(total))
    plant = two_axis_plant(coupling=0.05, y0=tuple(rng.uniform(160, 340, 2)))
    ctl = ConstrainedDMC(plant.model(80), p=int(rng.integers(5, 25)), m=int(rng.integers(1, 5)), lam=float(rng.uniform(0.1, 50)),
                         constraints=c, u0=u0, solver=str(rng.choice(["osqp", "daqp"])))
    ref = rng.uniform(0, 500, 2)
    traj = run_closed_loop(ctl, plant, ref, duration=1.5)
    u = np.vstack([ctl.u0, traj.u])
    du = np.diff(u, axis=0)
    tol = 1e-9
    assert np.all(traj.u >= np.asarray(c.u_min) - tol) and np.all(traj.u <= np.asarray(c.u_max) + tol)
    assert np.all(du <= np.asarray(c.du_max) + tol) and np.all(du >= np.asarray(c.du_min) - tol)
    assert c.joint.violation(traj.u) <= tol


def test_contour_weight_is_normal_to_a_straight_previewed_path():
    w = np.column_stack([np.linspace(0, 19, 20), np.full(20, 3.0)])        # along x
    W = contour_weights(w, np.array([4.0, 2.0]), 5.0)
    Wk = W.reshape(2, 20, 2, 20)[:, 7, :, 7]
    np.testing.assert_allclose(Wk, [[4.0 / 5.0, 0.0], [0.0, 2.0]])        # the lag weighs 1/5, the normal error q
    assert np.count_nonzero(W.reshape(2, 20, 2, 20)[:, 3, :, 4]) == 0     # no coupling across steps
    diag = np.column_stack([np.arange(20.0), np.arange(20.0)])             # along the diagonal, q = 1
    Wd = contour_weights(diag, np.ones(2), 3.0).reshape(2, 20, 2, 20)[:, 5, :, 5]
    t, n = np.array([1.0, 1.0]) / math.sqrt(2), np.array([1.0, -1.0]) / math.sqrt(2)
    assert t @ Wd @ t == pytest.approx(1.0 / 3.0) and n @ Wd @ n == pytest.approx(1.0) and t @ Wd @ n == pytest.approx(0.0)
    np.testing.assert_allclose(path_tangents(np.full((5, 2), 2.0)), 0.0)  # a held setpoint: no tangent
    held = contour_weights(np.full((5, 2), 2.0), np.array([1.0, 3.0]), 5.0).reshape(2, 5, 2, 5)[:, 0, :, 0]
    np.testing.assert_allclose(held, np.diag([1.0, 3.0]))


def test_contour_weight_needs_two_outputs():
    sr = StepResponse.from_pairs([[integrating_plant().model(40), stable_plant().model(40)]])
    with pytest.raises(MPCValueError, match="contour_weight"):
        MultivariableDMC(sr, p=10, m=2, lam=1.0, contour_weight=2.0)


def test_compiled_free_response_is_the_block_formula_for_integrating_and_stable_outputs():
    # BlockModel.free_response (one compiled pass, mpc.controllers.multivariable.free_kernel)
    # against the module docstring's formula in numpy: output 0 integrating (increment form),
    # output 1 stable (position form)
    from mpc.controllers.multivariable.model import BlockModel

    plant = LinearMultiPlant([[integrating_plant(), stable_plant()], [None, stable_plant()]], y0=(100.0, 0.0))
    sr = plant.model(50)
    p, m, N = 15, 4, 50
    bm = BlockModel(sr, p, m, N)
    assert bm.integrating.tolist() == [True, False]
    g, h = sr.extended(N + p), sr.extended_increments(N + p)
    rng = np.random.default_rng(3)
    for _ in range(5):
        du = rng.normal(0, 0.3, (2, N))
        y, dy = rng.uniform(0, 400, 2), rng.normal(0, 2, 2)
        want = np.empty((2, p))
        for i in range(2):
            c = h[:, i, :] if bm.integrating[i] else g[:, i, :]
            inc = np.array([sum((c[k + lag - 1, j] - c[lag - 1, j]) * du[j, lag - 1] for j in range(2)
                                for lag in range(1, N + 1)) for k in range(1, p + 1)])
            want[i] = y[i] + (np.cumsum(inc + dy[i]) if bm.integrating[i] else inc)
        np.testing.assert_allclose(bm.free_response(y, dy, du), want.reshape(-1), rtol=1e-12, atol=1e-9)
