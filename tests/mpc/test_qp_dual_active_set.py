"""The dual active-set finish (mpc.qp.dual_active_set) against independent solvers: DAQP on
the same QP and CVXPY modelled from G, f, w and the limits; hot starts from wrong and stale
active sets; infeasible problems; the step cap."""

from __future__ import annotations

import numpy as np
import pytest

from mpc import Constraints
from mpc.dmc import dynamic_matrix
from mpc.qp import DenseQP
from mpc.qp.backends import make_backend
from mpc.qp.dual_active_set import DualActiveSet, DualStatus

from _mpc_cvx_reference import hard_plan
from _mpc_qp_cases import random_model

HORIZONS = [(10, 5), (20, 20), (40, 20), (80, 40), (160, 40)]


def _case(rng: np.random.Generator, p: int, m: int, jump: float = 150.0, room: float = 40.0):
    """(G, lam, constraints, f, w, u_prev) of this project's QP with limits usually active."""
    G = dynamic_matrix(random_model(rng, n=max(p, 40)), p, m)
    lam = float(rng.uniform(0.1, 100.0))
    u_prev = float(rng.uniform(1.0, 9.0))
    y0 = float(rng.uniform(50.0, 300.0))
    f = y0 + np.cumsum(rng.normal(0.0, 1.0, p))
    w = np.full(p, y0 + rng.uniform(-jump, jump))
    c = Constraints(u_min=0.0, u_max=10.0, du_max=float(rng.uniform(0.05, 1.0)),
                    y_min=y0 - 200.0, y_max=float(f.max() + rng.uniform(0.5, room)))
    return G, lam, c, f, w, u_prev


def _feasible_cases(seed: int, count: int):
    rng = np.random.default_rng(seed)
    daqp = make_backend("daqp")
    out = []
    while len(out) < count:
        p, m = HORIZONS[len(out) % len(HORIZONS)]
        G, lam, c, f, w, u_prev = _case(rng, p, m)
        qp = DenseQP(G, lam, c)
        pr = qp.problem(f, w, u_prev)
        ref = daqp.solve(pr)
        if ref.ok:
            out.append((qp, pr, ref, (G, lam, c, f, w, u_prev)))
    return out


@pytest.mark.parametrize("seed", range(4))
def test_cold_start_gives_daqps_solution_within_the_step_cap(seed):
    active_seen = 0
    for qp, pr, ref, _ in _feasible_cases(seed, 10):
        d = DualActiveSet(qp.structure)
        got = d.solve(pr)
        assert got.status is DualStatus.SOLVED
        assert got.steps <= d.default_steps()
        np.testing.assert_allclose(got.x, ref.x, atol=1e-7, rtol=0)
        assert pr.is_optimal(got.x, got.y, 1e-7)
        assert got.objective == pytest.approx(pr.objective(got.x), rel=1e-10, abs=1e-10)
        active_seen += bool(np.any(got.y != 0.0))
    assert active_seen >= 8   # the limits were active: the method had work to do


def test_matches_cvxpy_modelled_from_g_and_the_limits():
    for qp, pr, _, (G, lam, c, f, w, u_prev) in _feasible_cases(11, 5):
        ref = hard_plan(G, lam, c, f, w, u_prev)
        assert ref is not None
        got = DualActiveSet(qp.structure).solve(pr)
        assert got.ok
        np.testing.assert_allclose(got.x, ref, atol=1e-6, rtol=0)   # Clarabel's own accuracy


def test_wrong_and_stale_hot_starts_still_converge():
    rng = np.random.default_rng(5)
    for qp, pr, ref, _ in _feasible_cases(21, 10):
        d = DualActiveSet(qp.structure)
        nr = qp.structure.n_rows
        exact_active = ref.y != 0.0
        guesses = [
            (rng.random(nr) < 0.5, rng.random(nr) < 0.5),                  # random rows, random sides
            (np.ones(nr, bool), np.ones(nr, bool)),                          # every row at its upper side
            (exact_active, ~(ref.y > 0.0)),                                  # the right rows, wrong sides
            (np.roll(exact_active, 3), np.roll(ref.y > 0.0, 3)),             # a stale (shifted) guess
        ]
        for active, upper in guesses:
            got = d.solve(pr, active, upper)
            assert got.ok, got.status
            assert got.steps <= d.default_steps()
            np.testing.assert_allclose(got.x, ref.x, atol=1e-7, rtol=0)


def test_the_right_active_set_needs_one_step():
    for qp, pr, ref, _ in _feasible_cases(31, 5):
        got = DualActiveSet(qp.structure).solve(pr, ref.y != 0.0, ref.y > 0.0)
        assert got.ok and got.steps <= 2
        np.testing.assert_allclose(got.x, ref.x, atol=1e-7, rtol=0)


def test_infeasible_stroke_limits_are_reported_not_answered():
    rng = np.random.default_rng(3)
    daqp, found = make_backend("daqp"), 0
    for k in range(40):
        p, m = HORIZONS[k % len(HORIZONS)]
        G, lam, c, f, w, u_prev = _case(rng, p, m)
        # the free response already runs 30-80 mm past y_max: no plan within the slew limit can stop it
        f = f + (c.y_max - f.min()) + rng.uniform(30.0, 80.0)
        qp = DenseQP(G, lam, c)
        pr = qp.problem(f, w, u_prev)
        got = DualActiveSet(qp.structure).solve(pr)
        ref = daqp.solve(pr)
        if ref.ok:                         # feasible after all: then it must be DAQP's answer
            assert got.ok
            np.testing.assert_allclose(got.x, ref.x, atol=1e-7, rtol=0)
            continue
        assert got.status is DualStatus.INFEASIBLE and got.x is None
        found += 1
    assert found >= 20


def test_step_cap_is_respected_and_reported():
    qp, pr, ref, _ = _feasible_cases(41, 2)[1]       # p = m = 20, many active rows
    d = DualActiveSet(qp.structure)
    full = d.solve(pr)
    assert full.ok and full.steps > 3
    for cap in (1, 2, full.steps - 1):
        got = d.solve(pr, max_steps=cap)
        assert got.status is DualStatus.STEP_LIMIT and got.steps <= cap and got.x is None


def test_without_rows_is_eq21():
    G = dynamic_matrix(random_model(np.random.default_rng(0)), 10, 4)
    qp = DenseQP(G, 5.0, Constraints())
    pr = qp.problem(np.zeros(10), np.full(10, 50.0), 0.0)
    got = DualActiveSet(qp.structure).solve(pr)
    assert got.ok
    np.testing.assert_allclose(got.x, qp.unconstrained_plan(pr), atol=1e-12)


def test_osqp_backend_finishes_exactly_and_counts_where():
    """Through the OSQP backend: a sequence of related QPs (warm-started by the shift) is
    solved exactly, ended by the active-set finish, with the steps reported."""
    rng = np.random.default_rng(8)
    G, lam, c, f, w, u_prev = _case(rng, 40, 20)
    qp = DenseQP(G, lam, c)
    be, daqp = make_backend("osqp"), make_backend("daqp")
    warm = None
    for k in range(25):
        pr = qp.problem(f + 1.5 * k, w + 40.0 * np.sin(k / 4.0), u_prev)
        sol, ref = be.solve(pr, warm), daqp.solve(pr)
        assert sol.ok == ref.ok
        if ref.ok:
            assert sol.is_optimal(1e-7) and sol.active_set_steps >= 1
            np.testing.assert_allclose(sol.x, ref.x, atol=1e-7, rtol=0)
            warm = qp.shift(sol.x, sol.y)
        else:
            assert sol.status == "infeasible"
    fc = be.finish_counts
    assert fc["shifted"] + fc["short"] + fc["infeasible"] == 25 and fc["shifted"] >= 10
