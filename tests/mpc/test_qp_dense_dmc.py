"""The dense QP: matrices of the formulation, dropped infinite rows, finite-row export,
warm-start shift."""

import math

import numpy as np
import pytest
import scipy.sparse as sp

from mpc import Constraints
from mpc.errors import MPCTypeError, MPCValueError
from mpc.qp import DenseQP
from mpc.qp.dense_dmc import stroke_margins
from mpc.qp.problem import KKTResiduals

from _mpc_qp_cases import problem_of, random_case


def test_hessian_and_gradient_are_those_of_eq_20():
    rng = np.random.default_rng(1)
    G, K, lam, c, f, w, u_prev = case = random_case(rng)
    qp, pr = problem_of(case)
    m = G.shape[1]
    np.testing.assert_allclose(pr.structure.P_dense[:m, :m], 2 * (G.T @ G + lam * np.eye(m)))
    np.testing.assert_allclose(pr.q, 2 * G.T @ (f - w))
    assert pr.structure.n == m                      # the moves only: no slack variable
    assert sp.isspmatrix_csc(pr.P) and sp.isspmatrix_csc(pr.A)
    assert sp.tril(pr.P, -1).nnz == 0   # upper triangle only, for OSQP


def test_unconstrained_minimiser_is_eq_21():
    rng = np.random.default_rng(2)
    G, K, lam, c, f, w, u_prev = random_case(rng)
    pr = DenseQP(G, lam, Constraints()).problem(f, w, u_prev)
    x = np.linalg.solve(pr.structure.P_dense, -pr.q)
    np.testing.assert_allclose(x, K @ (w - f), rtol=1e-9, atol=1e-9)


def test_rows_express_voltage_slew_and_stroke_limits():
    rng = np.random.default_rng(3)
    G, K, lam, c, f, w, u_prev = case = random_case(rng)
    qp, pr = problem_of(case)
    r = pr.structure.rows
    m = G.shape[1]
    du = rng.normal(0, 0.3, m)
    Ax = pr.structure.A_dense @ du
    # voltage rows: u_prev + cumulative sum within [u_min, u_max]
    np.testing.assert_allclose(Ax[r.voltage] + u_prev, u_prev + np.cumsum(du))
    np.testing.assert_allclose(pr.u[r.voltage] + u_prev, c.u_max)
    np.testing.assert_allclose(pr.l[r.voltage] + u_prev, c.u_min)
    np.testing.assert_allclose(Ax[r.slew], du)
    # stroke rows: the prediction G du + f within [y_min, y_max], hard
    y_hat = G @ du + f
    np.testing.assert_allclose(Ax[r.stroke] + f, y_hat)
    np.testing.assert_allclose(pr.l[r.stroke] + f, c.y_min)
    np.testing.assert_allclose(pr.u[r.stroke] + f, c.y_max)


def test_stroke_margins_tighten_each_prediction_step():
    G = np.tril(np.ones((6, 4)))
    c = Constraints(y_min=0.0, y_max=100.0)
    pr = DenseQP(G, 1.0, c, y_margin=[0.5, 1.0, 2.0]).problem(np.zeros(6), np.zeros(6), 5.0)
    r = pr.structure.rows
    np.testing.assert_allclose(pr.u[r.stroke], 100.0 - np.array([0.5, 1.0, 2.0, 2.0, 2.0, 2.0]))
    np.testing.assert_allclose(pr.l[r.stroke], np.array([0.5, 1.0, 2.0, 2.0, 2.0, 2.0]))
    with pytest.raises(MPCValueError, match=r"y_margin leaves no room"):
        DenseQP(G, 1.0, c, y_margin=50.5)
    pr = DenseQP(G, 1.0, c, y_margin=50.0).problem(np.zeros(6), np.zeros(6), 5.0)   # a band of one point
    np.testing.assert_allclose(pr.l[r.stroke], 50.0)
    np.testing.assert_allclose(pr.u[r.stroke], 50.0)
    with pytest.raises(MPCValueError, match=r"y_margin must be >= 0"):
        DenseQP(G, 1.0, c, y_margin=-1.0)


def test_dead_time_steps_get_no_stroke_row():
    # g1 = 0: the first prediction step is fixed by the past moves, no plan can change it
    G = np.tril(np.ones((6, 4)))
    G[0, :] = 0.0
    qp = DenseQP(G, 1.0, Constraints(y_max=100.0))
    np.testing.assert_array_equal(qp.stroke_steps, np.arange(1, 6))
    assert qp.structure.n_rows == 5
    pr = qp.problem(np.full(6, 150.0), np.zeros(6), 5.0)   # the past drives y(t+1) beyond the limit
    np.testing.assert_allclose(pr.u, 100.0 - 150.0)


def test_blocks_without_a_finite_side_are_not_built():
    G = np.tril(np.ones((6, 4)))
    assert DenseQP(G, 1.0, Constraints()).structure.n_rows == 0
    st = DenseQP(G, 1.0, Constraints(y_max=100.0)).structure
    assert st.rows.stroke.stop - st.rows.stroke.start == 6 and st.n_rows == 6
    assert st.rows.voltage.stop == st.rows.voltage.start and st.rows.slew.stop == st.rows.slew.start


def test_absent_sides_stay_infinite_and_inequalities_keep_only_finite_rows():
    G = np.tril(np.ones((6, 4)))
    qp = DenseQP(G, 1.0, Constraints(u_max=10.0, du_max=0.5, y_max=100.0))
    pr = qp.problem(np.zeros(6), np.ones(6), 5.0)
    assert np.isneginf(pr.l[pr.structure.rows.voltage]).all()      # no u_min: -inf, not -1e20
    Gi, h = pr.inequalities()
    assert np.isfinite(h).all() and np.abs(h).max() < 1e3
    assert Gi.shape[0] == np.isfinite(pr.l).sum() + np.isfinite(pr.u).sum()
    rng = np.random.default_rng(4)
    for _ in range(50):   # same feasible set
        x = rng.normal(0, 1.0, pr.structure.n)
        assert (pr.violation(x) <= 1e-12) == bool(np.all(Gi @ x <= h + 1e-12))


def test_structure_is_shared_between_steps_and_vectors_change():
    rng = np.random.default_rng(5)
    G, K, lam, c, f, w, u_prev = case = random_case(rng)
    qp, pr1 = problem_of(case)
    pr2 = qp.problem(f + 3.0, w, u_prev + 0.2)
    assert pr1.structure is pr2.structure
    assert not np.allclose(pr1.u, pr2.u) and not np.allclose(pr1.q, pr2.q)


def test_relaxed_problem_widens_only_the_stroke_rows_by_their_own_slack():
    G = np.tril(np.ones((6, 4)))
    qp = DenseQP(G, 1.0, Constraints(u_min=0.0, u_max=10.0, du_max=0.5, y_min=-20.0, y_max=100.0))
    pr = qp.problem(np.full(6, 10.0), np.zeros(6), 5.0)
    s_lo = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    s_up = np.array([6.0, 0.0, 0.5, 0.0, 0.25, 7.0])
    rx = qp.relaxed(pr, s_lo, s_up)
    r = pr.structure.rows
    # stroke rows of the step: y_min - f = -30 and y_max - f = 90 mm, widened outwards
    np.testing.assert_array_equal(rx.l[r.stroke], -30.0 - s_lo)
    np.testing.assert_array_equal(rx.u[r.stroke], 90.0 + s_up)
    for block in (r.voltage, r.slew):   # the hard rows keep their bounds
        np.testing.assert_array_equal(rx.l[block], pr.l[block])
        np.testing.assert_array_equal(rx.u[block], pr.u[block])
    assert rx.structure is pr.structure and rx.q is pr.q
    np.testing.assert_array_equal(pr.l[r.stroke], np.full(6, -30.0))   # the hard problem is left as it was
    np.testing.assert_array_equal(pr.u[r.stroke], np.full(6, 90.0))


def test_violation_of_a_row_block_counts_only_that_block():
    G = np.tril(np.ones((3, 2)))
    qp = DenseQP(G, 1.0, Constraints(u_min=0.0, u_max=10.0, du_max=0.5, y_max=100.0))
    pr = qp.problem(np.full(3, 99.0), np.zeros(3), 9.8)     # 1 mm of stroke, 0.2 V of command left
    r = pr.structure.rows
    x = np.array([0.5, 0.0])                                # command 10.3 V (0.3 over), ŷ ≤ 99.5 mm
    assert pr.violation(x) == pytest.approx(0.3)
    assert pr.violation(x, rows=r.voltage) == pytest.approx(0.3)
    assert pr.violation(x, rows=r.stroke) == 0.0 and pr.violation(x, rows=r.slew) == 0.0
    pr = qp.problem(np.full(3, 101.0), np.zeros(3), 5.0)    # the free response is 1 mm over
    assert pr.violation(np.zeros(2), rows=r.stroke) == pytest.approx(1.0)
    assert pr.violation(np.zeros(2), rows=r.voltage) == 0.0
    assert pr.violation(np.array([np.nan, 0.0])) == math.inf
    assert DenseQP(G, 1.0, Constraints()).problem(np.zeros(3), np.zeros(3), 5.0).violation(np.ones(2)) == 0.0


def test_shift_moves_the_plan_by_one_sample():
    G = np.tril(np.ones((6, 4)))
    qp = DenseQP(G, 1.0, Constraints(u_min=0.0, u_max=10.0, du_max=0.5, y_max=100.0))
    x = np.array([1.0, 2.0, 3.0, 4.0])
    y = np.arange(qp.structure.n_rows, dtype=float)
    ws = qp.shift(x, y)
    np.testing.assert_array_equal(ws.x, [2.0, 3.0, 4.0, 0.0])
    v = qp.structure.rows.voltage
    np.testing.assert_array_equal(ws.y[v], np.r_[y[v][1:], y[v][-1]])


def test_bad_arguments_raise():
    with pytest.raises(MPCValueError, match=r"^G must be a non-empty 2-D array"):
        DenseQP(np.ones(3), 1.0, Constraints())
    with pytest.raises(MPCValueError, match=r"^lam must be >= 0"):
        DenseQP(np.ones((3, 2)), -1.0, Constraints())
    with pytest.raises(MPCTypeError, match=r"^constraints must be a Constraints, got dict"):
        DenseQP(np.ones((3, 2)), 1.0, {"u_max": 1.0})
    with pytest.raises(MPCTypeError, match=r"^lam must be a real number"):
        DenseQP(np.ones((3, 2)), "1", Constraints())
    with pytest.raises(MPCValueError, match=r"^lam must be a finite"):
        DenseQP(np.ones((3, 2)), np.nan, Constraints())
    with pytest.raises(MPCValueError, match=r"^G must be a non-empty 2-D array"):
        DenseQP(np.ones((0, 2)), 1.0, Constraints())
    with pytest.raises(MPCValueError, match=r"^G must be finite"):
        DenseQP(np.array([[1.0, np.inf]]), 1.0, Constraints())
    qp = DenseQP(np.array([[2.0]]), 1.0, Constraints(y_max=10.0))            # p = m = 1 is a QP too
    np.testing.assert_allclose(qp.structure.P_dense, [[2.0 * (4.0 + 1.0)]])


# A QP small enough to solve by hand: G = [[1, 0], [1, 1]], λ = 1, f = 0, w = 1 gives
# P = 2(GᵀG + I) = [[6, 2], [2, 4]] and q = 2Gᵀ(f − w) = [−4, −2]; with the slew limit
# |Δu| <= 0.5 the optimum is x* = [0.5, 0.25] (eq 21's [0.6, 0.2] clipped, then x1 from
# ∂J/∂x1 = 0), the gradient there is [−0.5, 0], so y* = [0.5, 0] (OSQP's sign: upper row).
_G2 = np.array([[1.0, 0.0], [1.0, 1.0]])
_X_STAR, _Y_STAR = np.array([0.5, 0.25]), np.array([0.5, 0.0])


def _hand_qp(c=Constraints(du_max=0.5), w=1.0):
    return DenseQP(_G2, 1.0, c).problem(np.zeros(2), np.full(2, w), 5.0)


def test_residuals_of_the_hand_solved_optimum_are_zero_and_it_is_optimal():
    pr = _hand_qp()
    np.testing.assert_allclose(pr.structure.P_dense, [[6.0, 2.0], [2.0, 4.0]])
    np.testing.assert_allclose(pr.q, [-4.0, -2.0])
    res = pr.residuals(_X_STAR, _Y_STAR)
    assert (res.primal, res.dual, res.complementarity) == (0.0, 0.0, 0.0)
    assert pr.is_optimal(_X_STAR, _Y_STAR)


def test_residuals_measure_each_kkt_condition_against_hand_values():
    pr = _hand_qp()
    # a multiplier on a row away from its bound: x1 = 0.25 is 0.25 below du_max
    res = pr.residuals(_X_STAR, np.array([0.5, 0.3]))
    assert res.dual == pytest.approx(0.3 / 4.0)            # ‖Px + q + Aᵀy‖∞ / max(1, ‖q‖∞ = 4, ‖Px‖∞ = 3.5)
    assert res.complementarity == pytest.approx(0.3)       # 0.3 / max(1, ‖y‖∞ = 0.5)
    # the multiplier of the active row with the wrong sign (it would hold a lower bound)
    res = pr.residuals(_X_STAR, np.array([-0.5, 0.0]))
    assert res.dual == pytest.approx(1.0 / 4.0) and res.complementarity == pytest.approx(0.5)
    # a large multiplier away from its bound, relative to max(1, ‖y‖∞ = 2)
    assert pr.residuals(_X_STAR, np.array([2.0, 1.0])).complementarity == pytest.approx(0.5)
    # a NaN point is never optimal: its residuals are inf, not NaN (max() would skip a NaN)
    nan = np.array([np.nan, 0.25])
    assert pr.residuals(nan, _Y_STAR).dual == math.inf and not pr.is_optimal(nan, _Y_STAR)
    # a primal point 0.2 V over the slew limit; an interior one has no primal residual (not a negative one)
    assert pr.residuals(np.array([0.7, 0.25]), _Y_STAR).primal == pytest.approx(0.2)
    assert pr.residuals(np.zeros(2), np.zeros(2)).primal == 0.0
    # "at its bound" means within 1e-7·max(1, ‖Ax‖∞): here ‖Ax‖∞ = 0.5, so 1e-7
    near = np.array([0.5, 0.5 - 1.5e-7])
    assert pr.residuals(near, np.array([0.5, 1e-3])).complementarity == pytest.approx(1e-3)   # / max(1, ‖y‖∞)
    assert pr.residuals(np.array([0.5, 0.5 - 0.5e-7]), np.array([0.5, 1e-3])).complementarity == 0.0
    # the dual scale: ‖Px‖∞ = 60 dominates at x = [10, 0] (r = [56, 18])
    assert pr.residuals(np.array([10.0, 0.0]), np.zeros(2)).dual == pytest.approx(56.0 / 60.0)
    # ... and 1 when q and Px are small: w = 0.1 gives q = [−0.4, −0.2]
    assert _hand_qp(w=0.1).residuals(np.zeros(2), np.zeros(2)).dual == pytest.approx(0.4)


def test_objective_is_eq_20_without_its_constant():
    # at x* the prediction is G x* = [0.5, 0.75] for w = 1: ‖Gx − w‖² + λ‖x‖² − ‖w‖² = 0.3125 + 0.3125 − 2
    assert _hand_qp().objective(_X_STAR) == pytest.approx(-1.375)


def test_residuals_without_rows_have_only_the_dual_part():
    pr = _hand_qp(c=Constraints())
    assert pr.structure.n_rows == 0
    res = pr.residuals(np.zeros(2), np.zeros(0))
    assert (res.primal, res.dual, res.complementarity) == (0.0, 1.0, 0.0)   # ‖q‖∞ / ‖q‖∞
    assert pr.residuals(np.array([np.nan, 0.0]), np.zeros(0)).dual == math.inf
    assert pr.is_optimal(np.array([0.6, 0.2]), np.zeros(0))                   # eq 21 by hand


def test_worst_residual_scales_only_the_primal_part():
    res = KKTResiduals(primal=3.0, dual=1.0, complementarity=0.5)
    assert res.worst() == 3.0 and res.worst(2.0) == 1.5 and res.worst(10.0) == 1.0
    assert KKTResiduals(0.1, 0.2, 0.7).worst() == 0.7


def test_is_optimal_uses_the_tolerance_and_a_primal_scale_of_the_rows():
    pr = _hand_qp()
    off = _Y_STAR + np.array([0.0, 1e-6])       # complementarity 1e-6
    assert not pr.is_optimal(_X_STAR, off) and pr.is_optimal(_X_STAR, off, tol=2e-6)
    assert pr.is_optimal(_X_STAR, off, tol=1e-6)   # within: the residual equals the tolerance
    # rows below 1 V: the primal residual is relative to 1, not to ‖Ax‖∞ = 0.5 (both moves at
    # du_max, x0 1.5e-7 V over it; w = 10 mm puts y = −(Px + q) > 0 on both upper rows)
    far = _hand_qp(w=10.0)
    x = np.array([0.5 + 1.5e-7, 0.5])
    y = -(far.structure.P_dense @ x + far.q)
    assert (y > 0).all() and far.residuals(x, y).primal == pytest.approx(1.5e-7)
    assert not far.is_optimal(x, y) and far.is_optimal(x, y, tol=2e-7)
    # rows in the hundreds: both moves at du_max = 100 (x0 5e-6 V over it), y = −(Px + q) > 0
    # on both upper rows, so only the primal residual is not zero: 5e-6 / max(1, ‖Ax‖∞) = 5e-8
    big = DenseQP(_G2, 1.0, Constraints(du_max=100.0)).problem(np.zeros(2), np.full(2, 1e4), 5.0)
    x = np.array([100.0 + 5e-6, 100.0])
    y = -(big.structure.P_dense @ x + big.q)
    res = big.residuals(x, y)
    assert res.primal == pytest.approx(5e-6) and res.dual < 1e-12 and res.complementarity == 0.0
    assert big.is_optimal(x, y) and not big.is_optimal(x, y, tol=1e-8)
    # ... and "at its bound" is relative too: 5e-6 V below du_max = 100 counts as at it (1e-7·100 = 1e-5)
    x = np.array([100.0 - 5e-6, 100.0])
    assert big.residuals(x, -(big.structure.P_dense @ x + big.q)).complementarity == 0.0


@pytest.mark.parametrize("du, u_prev, excess", [
    ([0.3, -0.1, 0.0], 5.0, 0.0),          # admissible
    ([0.5, 0.5, 0.5], 9.0, 0.5),           # commands 9.5, 10, 10.5 V: 0.5 V over u_max
    ([0.7, 0.0, 0.0], 5.0, 0.2),           # 0.2 V over du_max = 0.5
    ([0.0, -0.45, 0.0], 5.0, 0.25),        # 0.25 V under du_min = -0.2
    ([-0.2, -0.2, -0.2], 0.3, 0.3),        # commands 0.1, -0.1, -0.3 V: 0.3 V under u_min
    ([-0.2, -0.2, 0.0], 12.0, 1.8),        # u_prev (12 V) is not a planned command: 11.8 V, not 2 V
    ([0.1, 0.6, 0.1], 9.9, 0.7),           # the larger of the du (0.1 V) and u (0.7 V) excesses
    ([0.0, np.nan, 0.0], 5.0, math.inf),
    ([0.0, 0.0, math.inf], 5.0, math.inf),
])
def test_hard_violation_is_the_largest_excess_over_the_voltage_and_slew_ranges(du, u_prev, excess):
    c = Constraints(u_min=0.0, u_max=10.0, du_max=0.5, du_min=-0.2, y_max=1.0)
    qp = DenseQP(np.tril(np.ones((4, 3))), 1.0, c)
    assert qp.hard_violation(np.array(du), u_prev) == pytest.approx(excess, abs=1e-12)


def test_shift_moves_every_row_block_of_the_dual_and_handles_one_move():
    G = np.tril(np.ones((6, 4)))
    qp = DenseQP(G, 1.0, Constraints(u_min=0.0, u_max=10.0, du_max=0.5, y_max=100.0))
    y = np.arange(qp.structure.n_rows, dtype=float) + 1.0
    ws = qp.shift(np.array([1.0, 2.0, 3.0, 4.0]), y)
    for block in qp.structure.rows.all():
        np.testing.assert_array_equal(ws.y[block], np.r_[y[block][1:], y[block][-1]])
    assert qp.shift(np.array([1.0, 2.0, 3.0, 4.0])).y is None
    two = DenseQP(G[:, :2], 1.0, Constraints(u_max=10.0, du_max=0.5))     # blocks of two rows
    ws = two.shift(np.array([0.3, 0.2]), np.array([1.0, 2.0, 3.0, 4.0]))
    np.testing.assert_array_equal(ws.x, [0.2, 0.0])
    np.testing.assert_array_equal(ws.y, [2.0, 2.0, 4.0, 4.0])
    one = DenseQP(G[:, :1], 1.0, Constraints(du_max=0.5))
    ws = one.shift(np.array([0.4]), np.array([0.7]))
    np.testing.assert_array_equal(ws.x, [0.0])
    np.testing.assert_array_equal(ws.y, [0.7])


def test_stroke_margins_from_none_a_number_or_an_array():
    np.testing.assert_array_equal(stroke_margins(None, 3), [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(stroke_margins(0.5, 3), [0.5, 0.5, 0.5])
    np.testing.assert_array_equal(stroke_margins(0, 2), [0.0, 0.0])
    np.testing.assert_array_equal(stroke_margins([0.1, 0.2, 0.3, 0.4], 2), [0.1, 0.2])     # cut
    np.testing.assert_array_equal(stroke_margins(np.array([0.1, 0.2]), 4), [0.1, 0.2, 0.2, 0.2])
    np.testing.assert_array_equal(stroke_margins([0.0], 1), [0.0])


@pytest.mark.parametrize("bad, error", [
    (-0.1, MPCValueError), (math.nan, MPCValueError), (math.inf, MPCValueError), ("1", MPCTypeError),
    ([], MPCValueError), ([[0.1, 0.2]], MPCValueError), ([0.1, -0.1], MPCValueError),
    ([0.1, math.nan], MPCValueError), ([math.inf], MPCValueError),
])
def test_bad_stroke_margins_raise_naming_y_margin(bad, error):
    with pytest.raises(error, match=r"^y_margin\b"):
        stroke_margins(bad, 3)


def test_lam_zero_is_accepted_only_with_a_full_rank_dynamic_matrix():
    G = np.tril(np.ones((4, 2)))
    P = DenseQP(G, 0.0, Constraints()).structure.P_dense          # eq 21 without move weight: P = 2GᵀG
    np.testing.assert_allclose(P, 2.0 * np.array([[4.0, 3.0], [3.0, 3.0]]))
    dead = np.c_[G[:, :1], np.zeros(4)]                            # the second move changes nothing
    with pytest.raises(MPCValueError, match=r"^lam = 0: G is rank-deficient"):
        DenseQP(dead, 0.0, Constraints())
    assert DenseQP(dead, 1e-3, Constraints()).structure.n == 2    # any λ > 0 makes it strictly convex


def test_lam_zero_with_a_full_rank_but_ill_conditioned_g_is_refused_for_what_it_is():
    # issue 31: a full-rank G whose GᵀG is numerically singular was reported as "rank-deficient G"
    G = np.array([[1.0, 1.0], [1.0, 1.0 + 1e-9], [0.0, 0.0]])
    assert np.linalg.matrix_rank(G) == 2 and np.linalg.matrix_rank(G.T @ G) == 1
    with pytest.raises(MPCValueError, match=r"^lam = 0: G has full rank but GᵀG is numerically singular "
                                            r"\(condition number .*\), so the QP's Hessian"):
        DenseQP(G, 0.0, Constraints())


def test_fixed_matrices_are_read_only():
    qp = DenseQP(np.tril(np.ones((4, 2))), 1.0, Constraints(u_max=10.0, du_max=0.5, y_max=100.0))
    st = qp.structure
    for a in (st.P_dense, st.A_dense, st.finite_l, st.finite_u, st.G_ineq, st.P_inv):
        with pytest.raises(ValueError, match="read-only"):
            a[0] = 0


def test_a_single_prediction_step_that_a_move_can_change_gets_its_stroke_row():
    G = np.zeros((4, 2))
    G[3] = [1.0, 0.5]                              # dead time: only the last step depends on the plan
    qp = DenseQP(G, 1.0, Constraints(y_max=100.0))
    np.testing.assert_array_equal(qp.stroke_steps, [3])
    pr = qp.problem(np.array([0.0, 0.0, 0.0, 90.0]), np.zeros(4), 5.0)
    np.testing.assert_allclose(pr.u, [10.0])      # y_max − f_4
    np.testing.assert_allclose(pr.structure.A_dense, [[1.0, 0.5]])


def test_replace_g_keeps_the_rows_and_pattern_and_a_new_zero_row_always_holds():
    G = np.tril(np.ones((4, 2)))
    qp = DenseQP(G, 1.0, Constraints(u_max=10.0, y_min=0.0, y_max=100.0))
    A_before = qp.structure.A
    G2 = 2.0 * G
    G2[1] = 0.0                                    # the model now says step 2 does not depend on the plan
    assert qp.replace_G(G2) is True
    st = qp.structure
    np.testing.assert_array_equal(qp.stroke_steps, [0, 1, 2, 3])
    np.testing.assert_array_equal(st.A.indices, A_before.indices)        # same pattern: update in place
    np.testing.assert_array_equal(st.A.indptr, A_before.indptr)
    np.testing.assert_allclose(st.A.toarray(), st.A_dense)
    np.testing.assert_allclose(st.P_dense, 2.0 * (G2.T @ G2 + np.eye(2)))
    np.testing.assert_allclose(st.P.toarray(), np.triu(st.P_dense))
    f = np.array([50.0, 150.0, 60.0, 70.0])        # the past alone drives step 2 beyond y_max
    pr = qp.problem(f, np.zeros(4), 5.0)
    rs = st.rows.stroke
    np.testing.assert_allclose(pr.l[rs], [-50.0, -1.0, -60.0, -70.0])    # step 2: [-1, 1], never binding
    np.testing.assert_allclose(pr.u[rs], [50.0, 1.0, 40.0, 30.0])
    np.testing.assert_allclose(pr.u[st.rows.voltage], 5.0)
    one_sided = DenseQP(G, 1.0, Constraints(y_max=100.0))    # no y_min: the idle row stays open below
    G3 = G.copy()
    G3[2] = 0.0
    one_sided.replace_G(G3)
    pr = one_sided.problem(f, np.zeros(4), 5.0)
    np.testing.assert_array_equal(pr.l, [-np.inf] * 4)
    np.testing.assert_allclose(pr.u, [50.0, -50.0, 1.0, 30.0])
    lower_only = DenseQP(G, 1.0, Constraints(y_min=0.0))    # no y_max: open above
    lower_only.replace_G(G3)
    pr = lower_only.problem(f, np.zeros(4), 5.0)
    np.testing.assert_array_equal(pr.u, [np.inf] * 4)
    np.testing.assert_allclose(pr.l, [-50.0, -150.0, -1.0, -70.0])


def test_replace_g_rebuilds_the_rows_for_less_dead_time_and_refuses_bad_matrices():
    G = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 1.0], [3.0, 2.0]])     # one step of dead time, full rank
    qp = DenseQP(G, 0.0, Constraints(y_max=100.0))
    np.testing.assert_array_equal(qp.stroke_steps, [1, 2, 3])
    assert qp.replace_G(np.tril(np.ones((4, 2)))) is False
    np.testing.assert_array_equal(qp.stroke_steps, [0, 1, 2, 3])
    assert qp.structure.n_rows == 4
    before = qp.structure
    with pytest.raises(MPCValueError, match=r"^G must have shape \(p, m\) = \(4, 2\)"):
        qp.replace_G(np.ones((3, 2)))
    with pytest.raises(MPCValueError, match=r"^lam = 0"):
        qp.replace_G(np.c_[np.ones(4), np.zeros(4)])
    with pytest.raises(MPCValueError, match=r"^G must be finite"):
        qp.replace_G(np.full((4, 2), np.nan))
    assert qp.structure is before                                       # unchanged


def test_replace_g_reports_a_new_pattern_when_a_zero_of_a_becomes_nonzero():
    G = np.tril(np.ones((4, 2)))                   # A's stroke rows have zeros above the diagonal
    qp = DenseQP(G, 1.0, Constraints(y_max=100.0))
    assert qp.replace_G(np.ones((4, 2))) is False
    np.testing.assert_allclose(qp.structure.A.toarray(), np.ones((4, 2)))
    assert qp.replace_G(np.ones((4, 2))) is True   # the same values again fit the pattern


def test_replace_g_keeps_an_entry_of_p_that_becomes_zero_in_the_pattern():
    G = np.tril(np.ones((4, 2)))
    qp = DenseQP(G, 1.0, Constraints(y_max=100.0))
    P_before = qp.structure.P
    G2 = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0]])   # orthogonal columns: P[0, 1] = 0
    assert qp.replace_G(G2) is True
    P = qp.structure.P
    np.testing.assert_array_equal(P.indices, P_before.indices)           # the zero stays an explicit entry
    np.testing.assert_array_equal(P.indptr, P_before.indptr)
    np.testing.assert_allclose(P.toarray(), [[4.0, 0.0], [0.0, 4.0]])


def test_stroke_multiplier_sum_adds_the_absolute_multipliers_of_the_stroke_rows_only():
    from mpc.qp import stroke_multiplier_sum

    G = np.tril(np.ones((4, 2)))
    qp = DenseQP(G, 1.0, Constraints(u_min=0.0, u_max=10.0, du_max=0.5, y_max=10.0))
    pr = qp.problem(np.full(4, 9.0), np.full(4, 40.0), 5.0)
    y = np.zeros(pr.structure.n_rows)
    y[pr.structure.rows.stroke] = [0.5, -1.5, 0.0, 2.0]
    y[pr.structure.rows.slew] = 7.0   # not a stroke row: not counted
    assert stroke_multiplier_sum(pr, y) == 4.0


def _numpy_residuals(pr, x, y):
    """The residuals written out with numpy (the definitions of KKTResiduals), the
    independent answer for the compiled kernel."""
    st = pr.structure
    Px = st.P_dense @ x
    r = Px + pr.q + y @ st.A_dense
    dual = np.abs(r).max() / max(1.0, np.abs(pr.q).max(), np.abs(Px).max())
    Ax = st.A_dense @ x
    du, dl = pr.u - Ax, Ax - pr.l
    primal = max(0.0, -du.min(), -dl.min())
    tg = 1e-7 * max(1.0, np.abs(Ax).max())
    bad = np.where(y > 0.0, du > tg, dl > tg) & (y != 0.0)
    comp = np.abs(y[bad]).max() / max(1.0, np.abs(y).max()) if bad.any() else 0.0
    return primal, dual, comp, max(1.0, np.abs(Ax).max())


def test_compiled_residuals_match_the_numpy_definitions_on_random_points():
    rng = np.random.default_rng(7)
    for _ in range(40):
        _, pr = problem_of(random_case(rng))
        st = pr.structure
        for _ in range(5):
            x = rng.normal(scale=rng.choice([1e-3, 1.0, 30.0]), size=st.n)
            y = rng.normal(size=st.n_rows) * (rng.random(st.n_rows) < 0.4)
            want = _numpy_residuals(pr, x, y)
            got = pr.residuals(x, y)
            np.testing.assert_allclose([got.primal, got.dual, got.complementarity], want[:3], rtol=1e-9, atol=1e-12)
            assert pr.is_optimal(x, y, 1e-3) == (max(want[0] / want[3], want[1], want[2]) <= 1e-3)


def test_residuals_refuse_points_of_the_wrong_shape_instead_of_reading_past_them():
    pr = _hand_qp()
    with pytest.raises(MPCValueError, match="shape"):
        pr.residuals(np.zeros(3), _Y_STAR)
    with pytest.raises(MPCValueError, match="shape"):
        pr.is_optimal(_X_STAR, np.zeros(5))
    # a NaN multiplier makes the check fail, never pass
    assert pr.residuals(_X_STAR, np.array([np.nan, 0.0])).dual == math.inf
    assert not pr.is_optimal(_X_STAR, np.array([np.nan, 0.0]))


def test_compiled_step_vectors_match_numpy_and_the_cached_plan_matches_a_fresh_one():
    # DenseQP.problem builds q, l, u and eq 21's plan in one compiled pass (mpc.qp.step_kernel):
    # against the formulas in numpy, and the plan/feasibility it caches for the chain against
    # the same computed afresh for an equal problem that is not the cached object
    from mpc.qp.problem import QPProblem

    rng = np.random.default_rng(5)
    feasible_seen = infeasible_seen = 0
    for k in range(60):
        case = random_case(rng)
        qp, _ = problem_of(case)
        G, f, w, u_prev = qp.G, case[4], case[5], case[6]
        if k % 2:   # a small tracking error: eq 21's plan usually breaks no row
            w = f + rng.normal(0.0, 0.05, qp.p)
        got = qp.problem(f, w, u_prev)
        np.testing.assert_allclose(got.q, 2.0 * G.T @ (f - w), rtol=1e-12, atol=1e-9)
        d = qp._B @ np.r_[f, u_prev]
        np.testing.assert_array_equal(np.isinf(got.l), np.isinf(qp._l0))
        np.testing.assert_allclose(got.l, qp._l0 - d, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(got.u, qp._u0 - d, rtol=1e-12, atol=1e-9)
        fresh = QPProblem(got.structure, got.q.copy(), got.l.copy(), got.u.copy())
        a, b = qp.unconstrained_step(got), qp.unconstrained_step(fresh)
        assert (a is None) == (b is None)
        if a is None:
            infeasible_seen += 1
            continue
        feasible_seen += 1
        np.testing.assert_allclose(a[0], b[0], rtol=1e-10, atol=1e-12)
        assert a[2] == pytest.approx(b[2], rel=1e-9, abs=1e-9) and a[2] == pytest.approx(got.objective(a[0]), rel=1e-9, abs=1e-9)
        assert not np.shares_memory(a[0], qp.unconstrained_step(got)[0])   # callers get their own copy
    assert feasible_seen >= 5 and infeasible_seen >= 5


def test_problem_refuses_vectors_of_the_wrong_length():
    qp = DenseQP(_G2, 1.0, Constraints(du_max=0.5))
    with pytest.raises(MPCValueError, match="shape"):
        qp.problem(np.zeros(3), np.ones(2), 5.0)
    with pytest.raises(MPCValueError, match="shape"):
        qp.problem(np.zeros(2), np.ones(1), 5.0)


def test_row_blocks_are_named_immutable_slices_in_row_order():
    import copy
    import pickle

    from mpc.qp import RowBlocks

    rows = RowBlocks(bounds=slice(0, 3), outputs=slice(3, 5))
    assert rows.bounds == slice(0, 3) and rows.outputs == slice(3, 5)
    assert rows.names() == ("bounds", "outputs") and rows.all() == (slice(0, 3), slice(3, 5))
    assert repr(rows) == "RowBlocks(bounds=slice(0, 3, None), outputs=slice(3, 5, None))"
    same, other = RowBlocks(bounds=slice(0, 3), outputs=slice(3, 5)), RowBlocks(bounds=slice(0, 3))
    assert rows == same and hash(rows) == hash(same) and rows != other and rows != (slice(0, 3), slice(3, 5))
    assert hash(rows) != hash(RowBlocks(outputs=slice(3, 5), bounds=slice(0, 3)))   # the order is part of it
    assert pickle.loads(pickle.dumps(rows)) == rows and copy.deepcopy(rows) == rows
    with pytest.raises(AttributeError, match="no row block 'stroke'"):
        rows.stroke
    with pytest.raises(AttributeError, match="immutable"):
        rows.bounds = slice(0, 1)
    with pytest.raises(TypeError, match="row block 'bounds' must be a slice"):
        RowBlocks(bounds=(0, 3))


def test_unconstrained_solution_is_eq_21_with_zero_multipliers_only_where_it_breaks_no_row():
    G = np.tril(np.ones((6, 4)))
    qp = DenseQP(G, 1.0, Constraints(u_min=0.0, u_max=10.0, du_max=0.5, y_max=100.0))
    inside = qp.problem(np.full(6, 10.0), np.full(6, 10.2), 5.0)     # a small move: no row binds
    x, y = qp.unconstrained_solution(inside)
    np.testing.assert_allclose(x, np.linalg.solve(G.T @ G + np.eye(4), G.T @ np.full(6, 0.2)), atol=1e-12)
    assert y.shape == (inside.structure.n_rows,) and not y.any()
    assert inside.is_optimal(x, y)
    far = qp.problem(np.full(6, 10.0), np.full(6, 400.0), 5.0)        # eq 21 would slew far too fast
    assert qp.unconstrained_solution(far) is None
    other = qp.problem(np.full(6, 10.0), np.full(6, 10.2), 5.0)       # not the last problem built
    qp.problem(np.full(6, 10.0), np.full(6, 400.0), 5.0)
    x2, _ = qp.unconstrained_solution(other)
    np.testing.assert_allclose(x2, x, atol=1e-12)


def test_residuals_take_integer_lists_and_refuse_vectors_of_the_wrong_length():
    import dataclasses

    G = np.tril(np.ones((4, 2)))
    qp = DenseQP(G, 1.0, Constraints(u_min=0.0, u_max=10.0, du_max=0.5, y_max=10.0))
    pr = qp.problem(np.full(4, 9.0), np.full(4, 40.0), 5.0)
    k = pr.structure.n_rows
    r = pr.residuals([0, 0], [0] * k)                       # ints: converted, the compiled kernel's types
    assert r == pr.residuals(np.zeros(2), np.zeros(k)) and pr.is_optimal([0, 0], [0] * k) is False
    for bad in (dataclasses.replace(pr, u=pr.u[:-1]), dataclasses.replace(pr, l=pr.l[:-1]),
                dataclasses.replace(pr, q=pr.q[:-1])):
        with pytest.raises(MPCValueError, match="must have shape"):
            bad.residuals(np.zeros(2), np.zeros(k))


def test_the_shifted_warm_start_is_float_whatever_it_was_given():
    qp = DenseQP(np.tril(np.ones((4, 3))), 1.0, Constraints(u_min=0.0, u_max=10.0, du_max=0.5))
    k = qp.structure.n_rows
    warm = qp.shift([1, 2, 3], list(range(k)))
    assert warm.x.dtype == np.float64 and warm.y.dtype == np.float64
    np.testing.assert_array_equal(warm.x, [2.0, 3.0, 0.0])
