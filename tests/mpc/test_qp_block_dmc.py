"""The block QP of multivariable DMC (mpc.qp.block_dmc): the warm start's shift against the
one-axis builder's, and the rows it maps between."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mpc import Constraints, supply_limit
from mpc.controllers.multivariable.model import BlockModel, as_block
from mpc.qp import DenseQP
from mpc.qp.block_dmc import BlockQP

from _mpc_multi_plant import two_axis_plant

ONE = Constraints(u_min=0.0, u_max=10.0, du_max=0.5, y_min=0.0, y_max=500.0)
TWO = Constraints(u_min=[0, 1], u_max=[10, 9], du_max=[0.5, 0.3], y_min=[0, 0], y_max=[500, 500],
                  joint=supply_limit(4.0))


def _block(sr, p, m, c):
    G = BlockModel(as_block(sr), p, m, sr.N).G
    return BlockQP(G, sr.ny, sr.nu, 8.0, c, np.ones(sr.ny), np.ones(sr.nu))


def test_one_by_one_block_shifts_the_warm_start_like_the_one_axis_builder():
    sr = two_axis_plant().model(60).siso(0, 0)
    block, dense = _block(sr, 12, 5, ONE), DenseQP(BlockModel(as_block(sr), 12, 5, 60).G, 8.0, ONE)
    assert block.structure.n_rows == dense.structure.n_rows
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=5), rng.normal(size=block.structure.n_rows)
    a, b = block.shift(x, y), dense.shift(x, y)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.y, b.y)
    assert block.shift(x).y is None


def test_two_axis_shift_moves_every_limits_multipliers_one_sample_earlier():
    p, m = 12, 5
    qp = _block(two_axis_plant().model(60), p, m, TWO)
    k = TWO.joint.A.shape[0]
    rows = qp.structure.rows
    n = qp.structure.n_rows
    assert rows.voltage.stop == 2 * m + k * m and rows.slew.stop - rows.slew.start == 2 * m
    y = np.arange(n, dtype=float)
    x = np.arange(2 * m, dtype=float)
    got = qp.shift(x, y)
    np.testing.assert_array_equal(got.x, [1, 2, 3, 4, 0, 6, 7, 8, 9, 0])      # input by input, last move 0
    want = np.arange(n)
    series = [j * m + np.arange(m) for j in range(2)]                          # each input's voltage rows
    series += [2 * m + a + k * np.arange(m) for a in range(k)]                 # each joint row, sample by sample
    series += [rows.slew.start + j * m + np.arange(m) for j in range(2)]
    series += [rows.stroke.start + i * p + np.arange(p) for i in range(2)]
    for s in series:
        want[s[:-1]] = s[1:]
    np.testing.assert_array_equal(got.y, want)
    # the rows it maps between are the same limit: equal fixed bounds
    np.testing.assert_array_equal(qp._l0[want], qp._l0)
    np.testing.assert_array_equal(qp._u0[want], qp._u0)


def test_compiled_block_vectors_match_numpy_and_the_cached_plan_matches_a_fresh_one():
    # BlockQP.problem builds q, l, u and eq 21's plan in the one-axis builder's compiled pass
    # (mpc.qp.step_kernel) with nu previous commands: against the formulas in numpy, with the
    # fixed and with a per-step weight matrix
    from mpc.qp.problem import QPProblem

    p, m = 12, 5
    qp = _block(two_axis_plant().model(60), p, m, TWO)
    rng = np.random.default_rng(7)
    feasible_seen = infeasible_seen = 0
    for k in range(40):
        f = np.concatenate([rng.uniform(50, 450) + np.cumsum(rng.normal(0, 2, p)) for _ in range(2)])
        w = f + (rng.normal(0, 0.05, 2 * p) if k % 2 else rng.uniform(-80, 80, 2 * p))
        u_prev = 5.0 + rng.uniform(-1.5, 1.5, 2)
        W = None
        if k % 4 == 3:
            L = rng.normal(0, 0.3, (2 * p, 2 * p))
            W = np.eye(2 * p) + L @ L.T
        got = qp.problem(f, w, u_prev, W)
        Wm = np.diag(np.ones(2 * p)) if W is None else W
        np.testing.assert_allclose(got.q, 2.0 * qp.G.T @ Wm @ (f - w), rtol=1e-11, atol=1e-8)
        d = qp._B @ np.r_[f, u_prev]
        np.testing.assert_array_equal(np.isinf(got.l), np.isinf(qp._l0))
        np.testing.assert_allclose(got.l, qp._l0 - d, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(got.u, qp._u0 - d, rtol=1e-12, atol=1e-9)
        P = got.structure.P_dense
        np.testing.assert_allclose(P, 2.0 * (qp.G.T @ Wm @ qp.G + np.diag(qp.R)), rtol=1e-12, atol=1e-9)
        fresh = QPProblem(got.structure, got.q.copy(), got.l.copy(), got.u.copy())
        a, b = qp.unconstrained_step(got), qp.unconstrained_step(fresh)
        assert (a is None) == (b is None)
        if a is None:
            infeasible_seen += 1
            continue
        feasible_seen += 1
        np.testing.assert_allclose(a[0], np.linalg.solve(P, -got.q), rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(a[0], b[0], rtol=1e-10, atol=1e-12)
        assert a[2] == pytest.approx(got.objective(a[0]), rel=1e-9, abs=1e-9)
    assert feasible_seen >= 5 and infeasible_seen >= 5


def test_hard_violation_is_the_largest_excess_over_the_voltage_slew_and_joint_limits():
    qp = _block(two_axis_plant().model(60), 12, 5, TWO)
    u_prev = np.array([5.0, 5.0])
    ok = np.array([0.2, 0.2, 0.0, -0.1, 0.0, 0.1, 0.1, 0.1, 0.0, 0.0])
    assert qp.hard_violation(ok, u_prev) == 0.0
    slew = ok.copy()
    slew[7] = 0.45                                                  # input 1's slew limit is 0.3 V
    assert qp.hard_violation(slew, u_prev) == pytest.approx(0.15)
    low = np.array([-0.5, -0.5, -0.5, -0.5, -0.5, 0, 0, 0, 0, 0])  # input 0 from 1.5 V down to -1.0 V
    assert qp.hard_violation(low, [1.5, 5.0]) == pytest.approx(2.0)  # 1 V below u_min, |u - 5| sums to 6 > 4
    boxes = _block(two_axis_plant().model(60), 12, 5, dataclasses.replace(TWO, joint=None))
    assert boxes.hard_violation(low, [1.5, 5.0]) == pytest.approx(1.0)
    joint = np.r_[np.full(5, 0.5), np.full(5, 0.3)]                 # |u_0 - 5| + |u_1 - 5| reaches 4.0
    assert qp.hard_violation(joint, u_prev) == pytest.approx(0.0, abs=1e-12)
    assert qp.hard_violation(joint, [5.5, 5.0]) == pytest.approx(0.5)
    assert qp.hard_violation(np.r_[np.nan, ok[1:]], u_prev) == np.inf
