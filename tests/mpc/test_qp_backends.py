"""QP backends: registry, agreement with eq 21 and with an exact KKT solution, absent limits
never sent as huge numbers, OSQP set up once and accurate to well under 1 mV."""

import math

import numpy as np
import pytest

from mpc.errors import MPCValueError

import mpc.qp.backends as backends
from mpc import Constraints, SolverNotAvailableError
from mpc.qp import SolveStatus, DenseQP, active_set, available_backends, make_backend, solve_kkt, solve_qp
from mpc.qp.backends import BACKEND_MODULES

from _mpc_qp_cases import problem_of, random_case

ALL = ("osqp", "daqp", "quadprog", "proxqp", "piqp", "clarabel")
EXACT_TOL = {"osqp": 1e-5, "daqp": 1e-7, "quadprog": 1e-7, "proxqp": 1e-5, "piqp": 1e-5, "clarabel": 1e-5}


def test_all_registered_backends_are_installed_here():
    assert set(ALL) <= set(BACKEND_MODULES)
    assert set(available_backends()) == set(ALL)


def test_unknown_backend_raises_listing_the_available_ones():
    with pytest.raises(SolverNotAvailableError, match="available backends: osqp, daqp"):
        make_backend("cplex")


def test_uninstalled_backend_raises_listing_the_available_ones(monkeypatch):
    mod = backends._module("piqp")
    monkeypatch.setattr(mod, "is_available", lambda: False)
    with pytest.raises(SolverNotAvailableError, match="not installed; available backends: .*clarabel"):
        make_backend("piqp")
    assert "piqp" not in available_backends()


@pytest.mark.parametrize("name", ALL)
def test_without_active_limits_every_backend_reproduces_eq_21(name):
    rng = np.random.default_rng(10)
    G, K, lam, _, f, w, u_prev = random_case(rng)
    du21 = K @ (w - f)
    loose = Constraints(u_min=u_prev - 100.0, u_max=u_prev + 100.0, du_max=100.0,
                        y_min=-1e4, y_max=1e4)   # finite but far away: nothing active
    for c in (Constraints(), loose):
        pr = DenseQP(G, lam, c).problem(f, w, u_prev)
        sol = solve_qp(pr, name)
        assert sol.status == "solved", sol.status
        np.testing.assert_allclose(sol.du, du21, atol=1e-6 * max(1.0, np.abs(du21).max()))
        assert abs(sol.slack) < 1e-6


def _reference(pr):
    ref = solve_qp(pr, "quadprog")
    assert ref.status == "solved"
    scale = max(1.0, float(np.abs(pr.structure.A_dense @ ref.x).max()))
    kkt = solve_kkt(pr, active_set(pr, ref.x, tol=1e-8 * scale))
    assert kkt.optimal, (kkt.violation, kkt.dual_sign_error)
    return kkt


@pytest.mark.parametrize("seed", range(8))
def test_backends_agree_with_each_other_and_with_the_exact_kkt_solution(seed):
    rng = np.random.default_rng(100 + seed)
    case = random_case(rng, soft=bool(seed % 4))
    qp, pr = problem_of(case)
    if not case[3].soft_output and solve_qp(pr, "quadprog").status != "solved":
        pytest.skip("hard stroke limits infeasible for this draw")   # the soft draws cover it
    kkt = _reference(pr)
    n_active = int((np.abs(kkt.y) > 0).sum())
    plans = {}
    for name in ALL:
        sol = solve_qp(pr, name)
        assert sol.status == "solved", (name, sol.status)
        plans[name] = sol.du
        np.testing.assert_allclose(sol.du, kkt.x[: qp.m], atol=EXACT_TOL[name], err_msg=name)
    assert n_active > 0   # the draws do exercise limits
    for a in ALL:
        for b in ALL:
            assert np.abs(plans[a] - plans[b]).max() < 2e-5


def test_random_draws_hit_every_kind_of_limit():
    kinds = set()
    for seed in range(8):
        rng = np.random.default_rng(100 + seed)
        qp, pr = problem_of(random_case(rng, soft=bool(seed % 4)))
        sol = solve_qp(pr, "quadprog")
        if sol.status != "solved":
            continue
        a = active_set(pr, sol.x, tol=1e-7)
        r = pr.structure.rows
        for name, s in (("voltage", r.voltage), ("slew", r.slew), ("stroke", r.stroke)):
            if np.any((a.rows >= s.start) & (a.rows < s.stop)):
                kinds.add(name)
    assert kinds == {"voltage", "slew", "stroke"}


def test_osqp_warm_started_sequence_stays_within_1_mV_of_exact():
    rng = np.random.default_rng(7)
    G, K, lam, c, f, w, u_prev = random_case(rng, stroke=False)
    qp = DenseQP(G, lam, c)
    be = make_backend("osqp")   # deterministic: iteration budget only
    warm = None
    worst = 0.0
    for k in range(40):
        fk = f + 2.0 * k
        wk = w + 30.0 * math.sin(k / 3.0)
        pr = qp.problem(fk, wk, u_prev)
        sol = be.solve(pr, warm)
        assert sol.status == "solved"
        kkt = _reference(pr)
        worst = max(worst, abs(sol.du[0] - kkt.x[0]))
        warm = qp.shift(sol.x, sol.y)
        u_prev = min(max(u_prev + sol.du[0], c.u_min), c.u_max)
    assert worst < 1e-3
    assert be.setups == 1     # matrices set up once, then only update(q, l, u)


def test_osqp_receives_its_own_infinity_for_absent_sides_not_other_huge_numbers():
    import osqp

    G = np.tril(np.ones((6, 4)))
    pr = DenseQP(G, 1.0, Constraints(u_max=10.0, y_max=100.0)).problem(np.zeros(6), np.ones(6), 5.0)
    be = make_backend("osqp")
    be.solve(pr)
    seen = {}
    class Spy:   # around the extension object that osqp's public update() hands the vectors to
        def __init__(self, ext):
            self.ext = ext

        def update_data_vec(self, **kw):
            seen.update(kw)
            return self.ext.update_data_vec(**kw)

        def __getattr__(self, name):
            return getattr(self.ext, name)

    be._solver._solver = Spy(be._solver._solver)
    assert be.solve(pr).status == "solved"
    inf = osqp.constant("OSQP_INFTY")
    l, u = np.asarray(seen["l"]), np.asarray(seen["u"])
    assert np.all(np.isfinite(l)) and np.all(np.isfinite(u))
    assert set(np.abs(l[np.abs(l) > 1e6])) <= {inf} and set(np.abs(u[np.abs(u) > 1e6])) <= {inf}


@pytest.mark.parametrize("name", [n for n in ALL if n not in ("osqp", "daqp", "quadprog")])
def test_qpsolvers_backends_receive_only_finite_rows(name, monkeypatch):
    import qpsolvers

    seen = []
    real = qpsolvers.solve_problem

    def spy(problem, solver, **kw):
        seen.append(problem)
        return real(problem, solver, **kw)

    monkeypatch.setattr(qpsolvers, "solve_problem", spy)
    G = np.tril(np.ones((6, 4)))
    pr = DenseQP(G, 1.0, Constraints(u_max=10.0, du_max=0.5, y_max=100.0)).problem(np.zeros(6), np.ones(6), 5.0)
    assert solve_qp(pr, name).status == "solved"
    qp = seen[0]
    assert qp.lb is None and qp.ub is None and qp.A is None
    h = np.asarray(qp.h)
    assert np.isfinite(h).all() and np.abs(h).max() < 1e3
    assert h.size == np.isfinite(pr.l).sum() + np.isfinite(pr.u).sum()


def _limits_problem():
    G = np.tril(np.ones((6, 4)))
    return DenseQP(G, 1.0, Constraints(u_max=10.0, du_max=0.5, y_max=100.0)).problem(np.zeros(6), np.ones(6), 5.0)


def test_daqp_receives_its_own_infinity_for_absent_sides_not_other_huge_numbers(monkeypatch):
    import daqp

    seen = []
    real = daqp.Model

    class Spy:
        def __init__(self):
            self._m = real()

        @property
        def settings(self):
            return self._m.settings

        @settings.setter
        def settings(self, value):
            self._m.settings = value

        def setup(self, H, f, A, bupper, blower, sense):
            seen.append((A.copy(), bupper.copy(), blower.copy()))
            return self._m.setup(H, f, A, bupper, blower, sense)

        def update(self, **kw):
            seen.append((None, kw["bupper"].copy(), kw["blower"].copy()))
            return self._m.update(**kw)

        def solve(self):
            return self._m.solve()

    monkeypatch.setattr(daqp, "Model", Spy)
    pr = _limits_problem()
    backend = make_backend("daqp")
    ref = solve_qp(pr, "quadprog")
    for _ in range(2):   # setup, then update
        sol = backend.solve(pr)
        assert sol.status == "solved"
        np.testing.assert_allclose(sol.x, ref.x, atol=1e-7)
    assert [a is None for a, _, _ in seen] == [False, True]
    for _, bu, bl in seen:
        assert bu.size == bl.size == pr.l.size                 # two-sided rows, none split
        assert np.sum(bu == 1e30) == np.isposinf(pr.u).sum()   # exactly the absent sides
        assert np.sum(bl == -1e30) == np.isneginf(pr.l).sum()
        finite = np.concatenate([bu[bu < 1e30], bl[bl > -1e30]])
        assert np.isfinite(finite).all() and np.abs(finite).max() < 1e3
    # the slew rows (unit rows on each move) and the slack sign row became simple bounds
    assert seen[0][0].shape[0] == pr.l.size - pr.structure.n


def test_quadprog_receives_only_finite_rows(monkeypatch):
    import quadprog

    seen = []
    real = quadprog.solve_qp

    def spy(G, a, C, b, meq, factorized):
        seen.append((C.copy(), b.copy(), factorized))
        return real(G, a, C, b, meq, factorized)

    monkeypatch.setattr(quadprog, "solve_qp", spy)
    pr = _limits_problem()
    sol = solve_qp(pr, "quadprog")
    assert sol.status == "solved"
    C, b, factorized = seen[0]
    assert factorized
    assert np.isfinite(b).all() and np.abs(b).max() < 1e3
    assert b.size == C.shape[1] == np.isfinite(pr.l).sum() + np.isfinite(pr.u).sum()
    kkt = solve_kkt(pr, active_set(pr, sol.x))
    assert kkt.optimal
    np.testing.assert_allclose(sol.y, kkt.y, atol=1e-6 * max(1.0, np.abs(kkt.y).max()))


def test_unknown_settings_raise_at_construction_naming_the_key():
    for name in ("osqp", "daqp", "quadprog"):
        with pytest.raises(MPCValueError, match=rf"unknown {name} setting\(s\) \['no_such_setting'\]"):
            make_backend(name, {"no_such_setting": 1})


def test_backend_errors_become_failed_solutions_not_exceptions(monkeypatch):
    G = np.tril(np.ones((6, 4)))
    pr = DenseQP(G, 1.0, Constraints(u_max=10.0)).problem(np.zeros(6), np.ones(6), 5.0)
    be = make_backend("daqp")
    monkeypatch.setattr(be, "_setup", lambda problem: (_ for _ in ()).throw(RuntimeError("boom")))
    sol = be.solve(pr)
    assert sol.status is SolveStatus.ERROR and sol.cause == "RuntimeError: boom" and np.isnan(sol.du).all()


def test_osqp_closed_loop_moves_match_the_exact_kkt_solution_within_1_mV():
    from mpc.controllers.constrained_dmc import ConstrainedDMC
    from mpc.experiments.solver_benchmark import BENCHMARK_CONSTRAINTS, LINEAR_MODEL, _LinearPlant

    ctl = ConstrainedDMC(LINEAR_MODEL.step_response(100), 20, 20, 80.0, BENCHMARK_CONSTRAINTS, u0=5.0,
                         solver_settings=None)
    plant = _LinearPlant(LINEAR_MODEL, 100.0)
    y = plant.y
    worst, active_steps = 0.0, 0
    for k in range(120):   # a 370 mm jump towards a plateau 10 mm inside the stroke bound
        u = ctl.step(y, 100.0 if k < 5 else 470.0)
        sol, pr = ctl.last_solution, ctl.last_problem
        assert sol.status == "solved" and not sol.fallback
        kkt = _reference(pr)
        worst = max(worst, abs(sol.du[0] - kkt.x[0]))
        active_steps += bool(np.any(kkt.y))
        y = plant.step(u, 0.01)
    assert worst < 1e-3
    assert active_steps >= 20   # slew, voltage and stroke limits were active on the way


def test_osqp_iteration_budget_bounds_all_stages_together():
    rng = np.random.default_rng(7)
    G, K, lam, c, f, w, u_prev = random_case(rng)
    qp = DenseQP(G, lam, c)
    be = make_backend("osqp", {"max_iter": 10})   # below what these steps need
    warm, statuses = None, set()
    for k in range(30):
        sol = be.solve(qp.problem(f + 2.0 * k, w + 30.0 * math.sin(k / 3.0), u_prev), warm)
        assert sol.iterations <= 10
        statuses.add(sol.status)
        warm = qp.shift(sol.x, sol.y) if sol.x is not None else None
    assert SolveStatus.ITERATION_LIMIT in statuses   # the budget did bind on this sequence


def _degenerate_jump_problem():
    """A setpoint jump: 0.5 V slews up to the 10 V limit, where the slew rows of the first
    moves and the voltage row they reach are all active (more active rows than variables)."""
    from mpc.controllers.dmc import dynamic_matrix
    from mpc.experiments.solver_benchmark import BENCHMARK_CONSTRAINTS, LINEAR_MODEL

    G = dynamic_matrix(LINEAR_MODEL.step_response(100, 0.01), 20, 20)
    return DenseQP(G, 80.0, BENCHMARK_CONSTRAINTS).problem(np.full(20, 100.0), np.full(20, 400.0), 5.0)


def test_osqp_on_a_degenerate_active_set_stays_within_the_hard_tolerance_when_its_polish_fails():
    # more active rows than variables: OSQP's polish (the reduced KKT system on the active set
    # ADMM found) fails here; the ADMM answer at the default tolerances is what is returned,
    # and it must still keep the hard rows within the chain's tolerance
    from mpc.qp.chain import HARD_TOL

    pr = _degenerate_jump_problem()
    ref = solve_qp(pr, "daqp")
    act = active_set(pr, ref.x, tol=1e-6 * np.abs(pr.structure.A_dense @ ref.x).max())
    assert act.rows.size > np.linalg.matrix_rank(pr.structure.A_dense[act.rows])   # degenerate
    be = make_backend("osqp")
    sol = be.solve(pr)
    assert sol.status == "solved" and sol.iterations > 0      # OSQP's ADMM ran
    assert be.polish_counts[-1] == 1                         # its polish failed
    assert pr.violation(sol.x) < HARD_TOL
    np.testing.assert_allclose(sol.du, ref.du, atol=1e-4)
    tight = make_backend("osqp", {"eps_abs": 1e-7, "eps_rel": 1e-7}).solve(pr)
    np.testing.assert_allclose(tight.du, ref.du, atol=1e-6)   # converges to DAQP's answer


def test_osqp_each_solve_runs_on_its_own_vectors_and_warm_start():
    # a cold solve after a run of warm-started ones gives what a fresh OSQP gives: nothing of
    # the earlier steps (vectors, iterate) leaks into it
    rng = np.random.default_rng(11)
    G, K, lam, c, f, w, u_prev = random_case(rng, soft=False)
    qp = DenseQP(G, lam, c)
    be = make_backend("osqp")
    warm, checked = None, 0
    for k in range(25):
        pr = qp.problem(f - 0.5 * k, w + 40.0 * math.sin(k / 2.0), u_prev)   # x = 0 stays feasible
        if k % 3 == 2:
            sol, fresh = be.solve(pr, None), make_backend("osqp").solve(pr, None)
            assert sol.status == fresh.status == "solved"
            np.testing.assert_allclose(sol.du, fresh.du, atol=1e-5)   # ρ may differ: OSQP adapts it
            checked += 1
        else:
            sol = be.solve(pr, warm)
            assert sol.status == "solved", sol.cause
        warm = qp.shift(sol.x, sol.y)
    assert checked == 8 and be.setups == 1


def test_osqp_dual_warm_start_is_used():
    # the exact primal-dual answer as the warm start: OSQP stops at its first termination check
    pr = _degenerate_jump_problem()
    ref = solve_qp(pr, "daqp")
    be = make_backend("osqp", {"polishing": False})
    cold = be.solve(pr, None)
    from mpc.qp import WarmStart
    hot = be.solve(pr, WarmStart(ref.x, ref.y))
    assert cold.status == hot.status == "solved"
    assert hot.iterations < cold.iterations
    no_dual = be.solve(pr, WarmStart(ref.x, None))
    assert hot.iterations < no_dual.iterations


def test_osqp_prints_nothing_even_where_its_polish_finds_no_active_set(capfd):
    # OSQP's C polish prints "Polishing not needed" whatever verbose says (osqp/osqp#785)
    qp = DenseQP(np.tril(np.ones((6, 4))), 1.0, Constraints(u_min=0.0, u_max=10.0, du_max=0.5))
    be = make_backend("osqp")
    for _ in range(3):
        sol = be.solve(qp.problem(np.zeros(6), np.full(6, 0.1), 5.0))   # no limit active
        assert sol.status == "solved"
    assert be.polish_counts[1] == 0 and sum(be.polish_counts.values()) == 3
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    print("after")   # the real standard output is back
    assert capfd.readouterr().out == "after\n"


def test_setting_predicates_accept_exactly_their_documented_ranges():
    from mpc.qp.backends._common import is_bool, is_int, is_real

    closed, open_ = is_real(0.0, 2.0), is_real(0.0, 2.0, open_lo=True, open_hi=True)
    assert closed(0.0) and closed(2.0) and closed(1) and closed(np.float64(1.5)) and closed(np.int64(1))
    assert not open_(0.0) and not open_(2.0) and open_(1e-12) and open_(2.0 - 1e-12)
    for bad in (-1e-12, 2.0 + 1e-12, math.nan, math.inf, True, "1", None, [1.0]):
        assert not closed(bad), bad
    assert is_real(1.0)(1e300) and not is_real(1.0)(0.999)            # no upper end by default
    ints = is_int(1, 5)
    assert ints(1) and ints(5) and ints(np.int32(3))
    for bad in (0, 6, 2.0, True, "3", None):
        assert not ints(bad), bad
    assert is_int(0)(10 ** 12) and not is_int(0)(-1)
    assert is_bool(True) and is_bool(False) and is_bool(0) and is_bool(1) and is_bool(np.bool_(True))
    assert not is_bool(2) and not is_bool("True") and not is_bool(None)


def test_osqp_takes_a_new_model_s_matrices_in_place_and_solves_the_new_qp():
    from mpc.controllers.dmc import dynamic_matrix
    from mpc.experiments.solver_benchmark import BENCHMARK_CONSTRAINTS, LINEAR_MODEL

    sr = LINEAR_MODEL.step_response(100, 0.01)
    qp = DenseQP(dynamic_matrix(sr, 20, 10), 80.0, BENCHMARK_CONSTRAINTS)
    be = make_backend("osqp")
    assert be.update_structure(qp.structure) is False                 # nothing set up yet
    f, w = np.full(20, 100.0), np.full(20, 106.0)                      # a small move: no limit binds
    be.solve(qp.problem(f, w, 5.0))
    assert qp.replace_G(1.7 * qp.G) is True                            # same pattern, new values
    assert be.update_structure(qp.structure) is True and be.matrix_updates == 1 and be.setups == 1
    pr = qp.problem(f, w, 5.0)
    got, ref = be.solve(pr), solve_qp(pr, "daqp")
    assert be.setups == 1 and got.status == "solved"
    np.testing.assert_allclose(got.du, ref.du, atol=1e-4)              # the new QP, not the old one
    old = DenseQP(dynamic_matrix(sr, 20, 10), 80.0, BENCHMARK_CONSTRAINTS).problem(f, w, 5.0)
    assert np.abs(solve_qp(old, "daqp").du - ref.du).max() > 1e-2      # ... which differs from it
    near = (np.full(20, 470.0), np.full(20, 520.0))                     # the stroke rows (G) bind
    pr = qp.problem(*near, 5.0)
    got, ref = be.solve(pr), solve_qp(pr, "daqp")
    np.testing.assert_allclose(got.du, ref.du, atol=1e-4)
    assert np.abs(solve_qp(DenseQP(dynamic_matrix(sr, 20, 10), 80.0, BENCHMARK_CONSTRAINTS).problem(*near, 5.0),
                           "daqp").du - ref.du).max() > 1e-2
    other = DenseQP(dynamic_matrix(sr, 20, 5), 80.0, BENCHMARK_CONSTRAINTS)   # another pattern
    assert be.update_structure(other.structure) is False and be.matrix_updates == 1
    pa = qp.structure
    import dataclasses
    import scipy.sparse as sp
    A2 = sp.csc_matrix(pa.A_dense + np.eye(*pa.A_dense.shape) * 0.0)
    A2.eliminate_zeros()
    assert be.update_structure(dataclasses.replace(pa, A=A2[:, ::-1].tocsc())) is False   # same P, other A


@pytest.mark.parametrize("name", ["osqp", "daqp", "quadprog", "proxqp"])
def test_a_qp_without_rows_is_eq_21_named_for_the_backend_with_an_empty_dual(name):
    qp = DenseQP(np.tril(np.ones((6, 4))), 2.0, Constraints())
    pr = qp.problem(np.zeros(6), np.full(6, 3.0), 0.0)
    assert pr.structure.n_rows == 0
    sol = make_backend(name).solve(pr)
    assert sol.status == "solved" and sol.backend == name and sol.iterations == 0
    assert sol.y is not None and sol.y.shape == (0,)
    np.testing.assert_allclose(sol.du, qp.unconstrained_plan(pr), atol=1e-12)


def test_same_pattern_needs_equal_shape_column_pointers_and_row_indices():
    import scipy.sparse as sp
    from mpc.qp.backends.osqp_backend import _same_pattern

    a = sp.csc_matrix(np.array([[1.0, 0.0], [0.0, 2.0]]))
    assert _same_pattern(a, sp.csc_matrix(np.array([[3.0, 0.0], [0.0, 4.0]])))
    assert not _same_pattern(a, sp.csc_matrix(np.array([[0.0, 2.0], [1.0, 0.0]])))    # same indptr, other rows
    assert not _same_pattern(a, sp.csc_matrix(np.array([[1.0, 1.0], [0.0, 2.0]])))    # another indptr
    tall = sp.csc_matrix((a.data, a.indices, a.indptr), shape=(3, 2))                  # same arrays, other shape
    assert not _same_pattern(a, tall)


class _FakeOSQP:
    """Stands in for the set-up ``osqp.OSQP`` object: raises, or answers with a given status."""

    def __init__(self, status_val=None, raises=None):
        self.status_val, self.raises = status_val, raises

    def update(self, **kw):
        pass

    def warm_start(self, **kw):
        pass

    def solve(self, raise_error=True):
        import types
        assert raise_error is False        # the backend never lets osqp raise for a failed solve
        if self.raises is not None:
            raise self.raises
        info = types.SimpleNamespace(status_val=self.status_val, status="fake status", status_polish=0, iter=7,
                                     obj_val=0.0)
        return types.SimpleNamespace(info=info, x=np.zeros(4), y=None)


def _osqp_with(fake):
    qp = DenseQP(np.tril(np.ones((6, 4))), 1.0, Constraints(u_min=0.0, u_max=10.0, du_max=0.5, y_max=100.0))
    pr = qp.problem(np.full(6, 10.0), np.full(6, 400.0), 5.0)
    be = make_backend("osqp")
    be.prepare(pr)
    be._solver = fake
    return be, pr


def test_an_exception_inside_osqp_becomes_an_error_solution_and_the_next_solve_sets_up_afresh():
    be, pr = _osqp_with(_FakeOSQP(raises=RuntimeError("workspace broken")))
    sol = be.solve(pr)
    assert sol.status is SolveStatus.ERROR and sol.backend == "osqp" and sol.problem is pr
    assert sol.cause == "RuntimeError: workspace broken" and np.isnan(sol.du).all() and sol.du.shape == (4,)
    assert be._solver is None and be.setups == 1
    again = be.solve(pr)
    assert again.status is SolveStatus.SOLVED and be.setups == 2


def test_osqp_statuses_map_to_the_solution_status_and_an_unknown_one_is_an_error():
    import osqp

    S = osqp.SolverStatus
    for val, status in ((S.OSQP_MAX_ITER_REACHED, SolveStatus.ITERATION_LIMIT),
                        (S.OSQP_SOLVED_INACCURATE, SolveStatus.INACCURATE),
                        (S.OSQP_PRIMAL_INFEASIBLE, SolveStatus.INFEASIBLE),
                        (S.OSQP_TIME_LIMIT_REACHED, SolveStatus.TIME_LIMIT),
                        (S.OSQP_DUAL_INFEASIBLE, SolveStatus.ERROR)):
        be, pr = _osqp_with(_FakeOSQP(status_val=int(val)))
        sol = be.solve(pr)
        assert sol.status is status and sol.backend == "osqp" and sol.iterations == 7
        assert sol.cause == "fake status" and np.isnan(sol.du).all()


def test_osqp_starts_from_the_given_primal_point_not_from_its_last_iterate():
    # solve A, then B from B's exact answer: at once; from zeros (or A's answer): many iterations
    from mpc.qp import WarmStart

    qp = DenseQP(np.tril(np.ones((8, 4))) * 3.0, 1.0, Constraints(u_min=0.0, u_max=10.0, du_max=0.5, y_max=100.0))
    a = qp.problem(np.full(8, 90.0), np.full(8, 140.0), 5.0)
    b = qp.problem(np.full(8, 10.0), np.full(8, 12.0), 5.0)
    ref = solve_qp(b, "daqp")
    runs = []
    for x0 in (ref.x, np.zeros(4), None):
        be = make_backend("osqp", {"polishing": False})   # the same history for each start
        be.solve(a)
        runs.append(be.solve(b, WarmStart(ref.x, ref.y) if x0 is None else WarmStart(x0, ref.y)))
    hot, cold, again = runs
    assert hot.iterations < cold.iterations and again.iterations == hot.iterations
    assert hot.objective == pytest.approx(b.objective(hot.x), rel=1e-9)   # OSQP's own objective, at its x
    assert hot.y is not None and hot.y.shape == (b.structure.n_rows,) and hot.x.dtype == np.float64


def test_daqp_reports_its_iterations_and_recovers_from_a_failed_update():
    from mpc.controllers.dmc import dynamic_matrix
    from mpc.experiments.solver_benchmark import BENCHMARK_CONSTRAINTS, LINEAR_MODEL

    qp = DenseQP(dynamic_matrix(LINEAR_MODEL.step_response(100, 0.01), 20, 10), 80.0, BENCHMARK_CONSTRAINTS)
    pr = qp.problem(np.full(20, 100.0), np.full(20, 400.0), 5.0)
    be = make_backend("daqp")
    first = be.solve(pr)
    assert first.status == "solved" and isinstance(first.iterations, int) and first.iterations >= 1
    model = be._model

    class Refusing:   # the kept model refuses its update once (a negative DAQP flag)
        def __init__(self, inner):
            self.inner = inner

        def update(self, **kw):
            return -3

        def __getattr__(self, name):
            return getattr(self.inner, name)

    be._model = Refusing(model)
    bad = be.solve(pr)
    assert bad.status is SolveStatus.ERROR and bad.backend == "daqp" and "DAQP update failed (exitflag -3)" in bad.cause
    assert be._model is None                                  # set up afresh next time
    again = be.solve(pr)
    assert again.status == "solved" and be.setups == 2
    np.testing.assert_allclose(again.du, first.du, atol=1e-12)


def test_a_failed_solution_has_nan_moves_no_cause_by_default_and_its_elapsed_time():
    import time
    from mpc.qp.backends._common import failed

    qp = DenseQP(np.tril(np.ones((4, 2))), 1.0, Constraints(u_min=0.0, u_max=10.0))
    pr = qp.problem(np.zeros(4), np.zeros(4), 5.0)
    t0 = time.perf_counter()
    sol = failed(pr, SolveStatus.ERROR, "x", t0)
    assert sol.cause == "" and sol.iterations == -1 and np.isnan(sol.du).all() and sol.problem is pr
    assert 0.0 <= sol.solve_time <= time.perf_counter() - t0


@pytest.mark.parametrize("flag, status", [(-1, SolveStatus.INFEASIBLE), (-4, SolveStatus.ITERATION_LIMIT),
                                          (-6, SolveStatus.ERROR)])
def test_daqp_exit_flags_become_statuses_with_the_flag_in_the_cause(flag, status):
    from mpc.controllers.dmc import dynamic_matrix
    from mpc.experiments.solver_benchmark import BENCHMARK_CONSTRAINTS, LINEAR_MODEL

    qp = DenseQP(dynamic_matrix(LINEAR_MODEL.step_response(100, 0.01), 20, 10), 80.0, BENCHMARK_CONSTRAINTS)
    pr = qp.problem(np.full(20, 100.0), np.full(20, 400.0), 5.0)
    be = make_backend("daqp")
    be.solve(pr)

    class Flagging:
        def __init__(self, inner):
            self.inner = inner

        def update(self, **kw):
            return self.inner.update(**kw)

        def solve(self):
            return np.zeros(10), 0.0, flag, {"iterations": 9, "lam": np.zeros(pr.structure.n_rows)}

    be._model = Flagging(be._model)
    sol = be.solve(pr)
    assert sol.status is status and sol.backend == "daqp" and sol.iterations == 9 and sol.problem is pr
    assert sol.cause == f"DAQP exit flag {flag}" and np.isnan(sol.du).all() and be._model is None


def test_daqp_is_set_up_once_per_structure_ahead_of_the_first_solve():
    from mpc.controllers.dmc import dynamic_matrix
    from mpc.experiments.solver_benchmark import BENCHMARK_CONSTRAINTS, LINEAR_MODEL

    sr = LINEAR_MODEL.step_response(100, 0.01)
    a = DenseQP(dynamic_matrix(sr, 20, 10), 80.0, BENCHMARK_CONSTRAINTS)
    b = DenseQP(dynamic_matrix(sr, 20, 5), 80.0, BENCHMARK_CONSTRAINTS)
    be = make_backend("daqp")
    pa = a.problem(np.full(20, 100.0), np.full(20, 400.0), 5.0)
    be.prepare(pa)
    be.prepare(pa)
    assert be.setups == 1
    sol = be.solve(pa)
    assert be.setups == 1 and sol.status == "solved"
    be.prepare(b.problem(np.full(20, 100.0), np.full(20, 400.0), 5.0))
    assert be.setups == 2
    np.testing.assert_allclose(be.solve(pa).du, sol.du, atol=1e-12)   # back to a: set up again, same answer
    assert be.setups == 3


def test_solved_refuses_a_misshaped_or_non_finite_point_and_drops_a_non_finite_dual():
    import time
    from mpc.qp.backends._common import solved

    qp = DenseQP(np.tril(np.ones((4, 2))), 1.0, Constraints(u_min=0.0, u_max=10.0))
    pr = qp.problem(np.zeros(4), np.ones(4), 5.0)
    t0 = time.perf_counter()
    for x in (np.zeros(3), np.array([0.0, np.nan]), np.array([np.inf, 0.0])):
        sol = solved(pr, x, "b", t0, 4)
        assert sol.status is SolveStatus.ERROR and sol.backend == "b" and sol.iterations == 4 and sol.problem is pr
        assert sol.cause == "non-finite or misshaped solution" and sol.du.shape == (2,) and np.isnan(sol.du).all()
        assert 0.0 <= sol.solve_time <= time.perf_counter() - t0
    ok = solved(pr, [1, 2], "b", t0, 3, y=np.array([np.nan, 0.0]))
    assert ok.status is SolveStatus.SOLVED and ok.x.dtype == np.float64 and ok.y is None
    assert ok.objective == pr.objective(np.array([1.0, 2.0])) and 0.0 <= ok.solve_time <= time.perf_counter() - t0


def test_settings_errors_name_the_key_the_type_and_what_is_allowed():
    from mpc.errors import MPCTypeError
    from mpc.qp.backends._common import check_settings, is_real

    rules = {"a": (is_real(0.0), "a real >= 0"), "b": (lambda v: v + 1 < 4, "a small int")}
    with pytest.raises(MPCTypeError, match="solver_settings must be a mapping or None, got list"):
        check_settings("x", [1], rules)
    with pytest.raises(MPCValueError, match=r"unknown x setting\(s\) \[1, 'zz'\]; accepted: a, b"):
        check_settings("x", {"zz": 1, 1: 2}, rules)
    with pytest.raises(MPCValueError, match="x setting 'b' must be a small int, got 'text'"):
        check_settings("x", {"b": "text"}, rules)          # the rule itself raises: a bad value, named
    assert check_settings("x", {"a": 1.0, "b": 2}, rules) == {"a": 1.0, "b": 2}
    assert check_settings("x", None, rules) == {}


def test_backends_say_they_are_unavailable_when_their_solver_is_missing_or_too_old(monkeypatch):
    import sys
    import types
    from mpc.qp.backends import daqp_backend, osqp_backend

    monkeypatch.setitem(sys.modules, "osqp", None)       # import osqp raises ImportError
    monkeypatch.setitem(sys.modules, "daqp", None)
    assert osqp_backend.is_available() is False and daqp_backend.is_available() is False
    monkeypatch.setitem(sys.modules, "osqp", types.SimpleNamespace(__version__="0.6.7"))
    assert osqp_backend.is_available() is False
    monkeypatch.setitem(sys.modules, "osqp", types.SimpleNamespace(__version__="1.0.0"))
    assert osqp_backend.is_available() is True
    monkeypatch.setitem(sys.modules, "osqp", types.SimpleNamespace())
    assert osqp_backend.is_available() is False           # no version: not 1.x
    monkeypatch.setitem(sys.modules, "daqp", types.SimpleNamespace())
    assert daqp_backend.is_available() is False           # no Model class


def test_daqp_simple_bounds_are_unit_rows_one_per_variable():
    from mpc.qp.backends.daqp_backend import _simple_bound_rows

    A = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    np.testing.assert_array_equal(_simple_bound_rows(A), [0, 1])
    assert _simple_bound_rows(np.array([[2.0, 0.0], [0.0, 1.0]])) is None          # 2 x1: not a unit row
    assert _simple_bound_rows(np.array([[1.0, 1.0], [0.0, 1.0]])) is None          # x0 has no unit row
    np.testing.assert_array_equal(_simple_bound_rows(np.array([[1.0, 1.0], [0.0, 1.0], [1.0, 0.0]])), [2, 1])
