"""The block QP of multivariable DMC (mpc.qp.block_dmc): the warm start's shift against the
one-axis builder's, and the rows it maps between."""

from __future__ import annotations

import numpy as np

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
