"""The generated C controllers against the Python ones, on recorded closed loops of the
solver-benchmark scenarios (limits active part of the time); the folder's own build and
replay driver; input errors. Needs gcc and make (skipped with the reason otherwise)."""

from __future__ import annotations

import math
import subprocess
from collections import Counter

import numpy as np
import pytest

from mpc import ClippedDMC, ConstrainedDMC, Constraints, DMC, MPCTypeError, MPCValueError, StepResponse
from identification import DeadBand, SpeedMargins
from mpc import StickSlipCompensation, make_controller, run_closed_loop
from mpc.codegen import CompiledController, build, generate
from mpc.codegen.build import compiler_missing
from mpc.codegen.equivalence import PYTHON_ONLY_PATHS, compare, record_loop, replay
from mpc.experiments.solver_benchmark import (BENCHMARK_CONSTRAINTS, BENCHMARK_REFERENCE, LINEAR_MODEL,
                                              _LinearPlant)
from mpc.loop.reference import StepReference, paper_reference
from plant import CylinderParams, PneumaticCylinder
from mpc.qp.chain import projected_plan

pytestmark = pytest.mark.skipif(compiler_missing() is not None,
                                reason=f"the generated C needs the system compiler: {compiler_missing()}")

TS = 0.01
REF = StepReference(tuple(l for l, _ in BENCHMARK_REFERENCE), tuple(d for _, d in BENCHMARK_REFERENCE))
Y0 = BENCHMARK_REFERENCE[0][0]


@pytest.fixture(scope="module")
def bench_model() -> StepResponse:
    from identification import identify_plant
    from plant import CylinderParams, PneumaticCylinder
    return identify_plant(PneumaticCylinder(CylinderParams()), Ts=TS, seed=0).step_response


def _scenario(name, bench_model):
    if name == "linear":
        return LINEAR_MODEL.step_response(100, TS), lambda: _LinearPlant(LINEAR_MODEL, Y0)
    from plant import CylinderParams, PneumaticCylinder
    return bench_model, lambda: PneumaticCylinder(CylinderParams(), x0=Y0 / 1000.0)


def _compiled(ctl, tmp_path, name="ctl"):
    return CompiledController(generate(ctl, tmp_path / name))


def _follow(cc, py, plant, y0, setpoint, steps):
    """The compiled controller in closed loop; at every step the Python controller ``py``
    plans on the same state (its history follows the compiled commands). Returns the
    compiled commands, their paths, the Python plans' first commands and their paths."""
    c = py.constraints
    y, out = y0, []
    _follow.y = []
    for k in range(steps):
        w = setpoint(k)
        sol = py.solve(py._predict_free(y), w, py.u_prev)
        u_py = py.u_prev + c.clip_move(float(sol.du[0]), py.u_prev)
        problem = py.qp.problem(py._predict_free(y), py._setpoint_vector(w), py.u_prev)
        brake = py.u_prev + c.clip_move(py.chain._brake(problem, py.u_prev)[0], py.u_prev)
        u_c = cc.step(y, w)
        out.append((u_c, cc.last_path, u_py, sol.path, brake, cc.last_iterations))
        py._commit(y, u_c - py.u_prev)
        y = plant.step(u_c, TS)
        _follow.y.append(y)
    u_c, p_c, u_py, p_py, brake, iters = zip(*out)
    return np.array(u_c), list(p_c), np.array(u_py), list(p_py), np.array(brake), np.array(iters)


_follow.y = []   # the positions of the last followed loop


def _check_followed(cc, c, u_c, p_c, u_py, brake, iters, tol=1e-3):
    """What the compiled step promises on any loop: every command within the hard limits,
    the backend within its budget (and the exact second solver within its own where OSQP's
    answer was refused); an accepted QP plan, or the exact second solver's, within ``tol``
    [V] of the Python plan on the same state; a refused one replaced by the Python chain's
    braking plan (stroke limits)."""
    du = np.diff(np.r_[cc.u0, u_c])
    assert np.all((u_c >= c.u_min) & (u_c <= c.u_max)) and np.all((du >= c.du_min - 1e-12) & (du <= c.du_max + 1e-12))
    p_c = np.array(p_c)
    second = p_c == "exact_fallback"
    assert cc.exact_max_iter is not None or not second.any()
    assert np.all(iters[~second] <= cc.qp_max_iter)
    assert np.all(iters[second] <= cc.qp_max_iter + (cc.exact_max_iter or 0))
    qp = np.isin(p_c, ("qp", "relaxed", "unconstrained", "exact_fallback"))
    assert np.max(np.abs(u_c[qp] - u_py[qp])) <= tol
    br = p_c == "brake"
    assert np.array_equal(u_c[br], brake[br])
    return qp, br


@pytest.mark.parametrize("scenario", ["linear", "bench"])
def test_compiled_dmc_commands_equal_python_within_1e_6(scenario, bench_model, tmp_path):
    model, plant = _scenario(scenario, bench_model)
    make = lambda: DMC(model, 20, 20, 80.0, u0=5.0, u_min=0.0, u_max=10.0)   # noqa: E731
    cc = _compiled(make(), tmp_path)
    rec = record_loop(make(), plant(), REF, TS)
    u, _ = replay(cc, rec)
    cmp = compare(rec, u)
    assert cmp.compared == rec.u.size and cmp.max_diff <= 1e-6
    assert np.mean((rec.u <= 1e-9) | (rec.u >= 10.0 - 1e-9)) > 0.02   # the command range is hit


@pytest.mark.parametrize("scenario", ["linear", "bench"])
def test_compiled_constrained_dmc_commands_equal_python_within_1e_3(scenario, bench_model, tmp_path,
                                                                     record_property):
    model, plant = _scenario(scenario, bench_model)
    make = lambda: ConstrainedDMC(model, 20, 20, 80.0, BENCHMARK_CONSTRAINTS, u0=5.0)   # noqa: E731
    cc = _compiled(make(), tmp_path)
    rec = record_loop(make(), plant(), REF, TS)
    u, paths = replay(cc, rec)
    cmp = compare(rec, u)
    record_property("python_only_steps", cmp.python_only)
    record_property("max_diff_V", cmp.max_diff)
    assert cmp.max_diff <= 1e-3
    assert cmp.compared >= 0.95 * rec.u.size         # Python's extra solvers: a few steps at most
    assert paths.count("qp") >= 50 and paths.count("unconstrained") >= 50   # limits active part of the time
    assert np.all((u >= 0.0) & (u <= 10.0)) and np.max(np.abs(np.diff(np.r_[5.0, u]))) <= 0.5 + 1e-12


def test_preview_setpoints_and_a_stable_model_match_python(tmp_path):
    """A stable first-order lag (position form) and preview setpoints, a reference beyond
    both stroke limits: the DMC's commands equal Python's within 1e-6 V on the recorded
    loop; the constrained one's, followed on the same state, within 1e-3 V of an exact
    solver's (DAQP) wherever OSQP's answer is accepted, Python's braking plan elsewhere."""
    a = math.exp(-1.0 / 8.0)
    g = 3.0 * (1.0 - a ** np.arange(1, 61))            # a stable first-order lag: position form
    stable = StepResponse(g, Ts=TS, integrating=False)
    c = Constraints(u_min=-2.0, u_max=2.0, du_max=0.3, y_min=-4.0, y_max=5.5)

    class Lag:
        def __init__(self):
            self.y = 0.0

        def step(self, u, Ts):
            self.y = a * self.y + 3.0 * (1.0 - a) * u
            return self.y

    ref = StepReference((0.0, 5.0, -5.0, 2.0), (0.2, 1.0, 1.0, 1.0))
    make = lambda: DMC(stable, 15, 5, 2.0, u_min=-2.0, u_max=2.0)   # noqa: E731
    cc = _compiled(make(), tmp_path, "c0")
    rec = record_loop(make(), Lag(), ref, TS, preview=True)
    assert isinstance(rec.w[0], np.ndarray) and rec.w[0].shape == (15,)
    cmp = compare(rec, replay(cc, rec)[0])
    assert cmp.max_diff <= 1e-6 and cmp.python_only == 0
    cc = _compiled(ConstrainedDMC(stable, 15, 5, 2.0, c), tmp_path, "c1")
    py = ConstrainedDMC(stable, 15, 5, 2.0, c, solver="daqp")
    preview = lambda k: np.array([float(ref((k + i) * TS)) for i in range(1, 16)])   # noqa: E731
    u_c, p_c, u_py, p_py, brake, iters = _follow(cc, py, Lag(), 0.0, preview, 320)
    qp, br = _check_followed(cc, c, u_c, p_c, u_py, brake, iters)
    assert p_c.count("qp") >= 100 and br.sum() <= 0.1 * len(p_c)


def test_a_refused_osqp_answer_is_solved_again_exactly_as_pythons_chain_does(tmp_path):
    """OSQP starved (2 ADMM iterations): where the C step's OSQP answer is refused, its exact
    second solver (the dual active-set method) gives the plan DAQP, Python's second solver,
    gives for the same QP on the same state, within 1e-6 V; none of them brakes."""
    model = LINEAR_MODEL.step_response(100, TS)
    c = BENCHMARK_CONSTRAINTS
    py = ConstrainedDMC(model, 20, 20, 80.0, c, u0=5.0, solver_settings={"max_iter": 2})
    cc = CompiledController(generate(ConstrainedDMC(model, 20, 20, 80.0, c, u0=5.0), tmp_path / "e", max_iter=2))
    plant, second, y = _LinearPlant(LINEAR_MODEL, Y0), 0, Y0
    for k in range(300):
        w = float(REF(k * TS))
        problem = py.qp.problem(py._predict_free(y), py._setpoint_vector(w), py.u_prev)
        u_c = cc.step(y, w)
        assert cc.last_path != "brake"
        if cc.last_path == "exact_fallback":
            second += 1
            exact = py.chain.second.solve(problem)
            assert abs(u_c - (py.u_prev + c.clip_move(float(exact.du[0]), py.u_prev))) <= 1e-6
        py._commit(y, u_c - py.u_prev)      # keep the Python state on the compiled command
        y = plant.step(u_c, TS)
    assert second >= 5


def test_fallback_plans_equal_the_python_chains_last_link(tmp_path):
    """OSQP and the exact second solver starved (2 ADMM iterations, 1 active-set step): where
    the C step falls back, its move is the Python chain's braking plan (stroke limits) resp.
    eq 21 projected (none), on the same state."""
    model = LINEAR_MODEL.step_response(100, TS)
    for i, c in enumerate((BENCHMARK_CONSTRAINTS, Constraints(u_min=0.0, u_max=10.0, du_max=0.5))):
        py = ConstrainedDMC(model, 20, 20, 80.0, c, u0=5.0, solver_settings={"max_iter": 2})
        cc = CompiledController(generate(ConstrainedDMC(model, 20, 20, 80.0, c, u0=5.0), tmp_path / f"f{i}",
                                         max_iter=2, exact_max_iter=1))
        plant, fallbacks, y = _LinearPlant(LINEAR_MODEL, Y0), 0, Y0
        for k in range(500):
            w = float(REF(k * TS))
            f = py._predict_free(y)
            problem = py.qp.problem(f, py._setpoint_vector(w), py.u_prev)
            u_c = cc.step(y, w)
            if cc.last_path in ("brake", "eq21_projected"):
                fallbacks += 1
                if c.has_y_limits:
                    plan = py.chain._brake(problem, py.u_prev)
                else:
                    plan = projected_plan(py.qp.unconstrained_plan(problem), py.u_prev, c)
                assert abs(u_c - (py.u_prev + c.clip_move(plan[0], py.u_prev))) <= 1e-9
            py._commit(y, u_c - py.u_prev)      # keep the Python state on the compiled command
            y = plant.step(u_c, TS)
        assert fallbacks >= 5


def test_the_folder_builds_with_make_and_its_replay_driver_gives_the_bindings_commands(tmp_path):
    model = LINEAR_MODEL.step_response(100, TS)
    ctl = ConstrainedDMC(model, 20, 20, 80.0, BENCHMARK_CONSTRAINTS, u0=5.0)
    folder = build(generate(ctl, tmp_path / "g"))
    assert {"libpmpc.a", "libpmpc.so", "replay", "README.md", "pmpc.h"} <= {p.name for p in folder.iterdir()}
    rec = record_loop(ctl, _LinearPlant(LINEAR_MODEL, Y0), REF, TS)
    (tmp_path / "in.txt").write_text("".join(f"{float(y)!r} {float(w)!r}\n" for y, w in zip(rec.y, rec.w)))
    subprocess.run([str(folder / "replay"), str(tmp_path / "in.txt"), str(tmp_path / "out.txt"), "5.0"],
                   check=True, capture_output=True, timeout=60)
    out = np.loadtxt(tmp_path / "out.txt")
    u_bind, _ = replay(CompiledController(folder), rec)
    assert out.shape == (rec.u.size, 3) and np.array_equal(out[:, 0], u_bind) and np.all(out[:, 1] > 0)


def test_bad_input_raises_and_leaves_the_state_unchanged(tmp_path):
    model = LINEAR_MODEL.step_response(100, TS)
    cc = _compiled(ConstrainedDMC(model, 20, 20, 80.0, BENCHMARK_CONSTRAINTS, u0=5.0), tmp_path)
    twin = _compiled(ConstrainedDMC(model, 20, 20, 80.0, BENCHMARK_CONSTRAINTS, u0=5.0), tmp_path, "twin")
    for ctl in (cc, twin):
        ctl.step(100.0, 300.0)
    for y, w in ((math.nan, 300.0), (100.0, math.inf), (100.0, np.ones(7)), (100.0, np.full(20, math.nan))):
        with pytest.raises(MPCValueError):
            cc.step(y, w)
    assert cc.u_prev == twin.u_prev and cc.step(102.0, 300.0) == twin.step(102.0, 300.0)
    with pytest.raises(MPCValueError, match="u0"):
        cc.reset(11.0)
    cc.reset()
    assert cc.u_prev == 5.0


def test_generate_rejects_what_c_does_not_implement(tmp_path):
    model = LINEAR_MODEL.step_response(100, TS)
    with pytest.raises(MPCTypeError, match="DMC or a ConstrainedDMC"):
        generate(ClippedDMC(model, 20, 20, 80.0, BENCHMARK_CONSTRAINTS), tmp_path / "a")
    with pytest.raises(MPCValueError, match="osqp"):
        generate(ConstrainedDMC(model, 20, 20, 80.0, BENCHMARK_CONSTRAINTS, solver="daqp"), tmp_path / "b")
    with pytest.raises(MPCValueError, match="daqp"):
        generate(ConstrainedDMC(model, 20, 20, 80.0, BENCHMARK_CONSTRAINTS), tmp_path / "b", qp_solver="dual_active_set")
    with pytest.raises(MPCValueError, match="qp_solver must be one of"):
        generate(ConstrainedDMC(model, 20, 20, 80.0, BENCHMARK_CONSTRAINTS), tmp_path / "b", qp_solver="qpoases")
    with pytest.raises(MPCValueError, match="no generated controller"):
        CompiledController(tmp_path)
    ok = ConstrainedDMC(model, 20, 20, 80.0, BENCHMARK_CONSTRAINTS)
    with pytest.raises(MPCValueError, match="max_iter"):
        generate(ok, tmp_path / "c", max_iter=0)
    with pytest.raises(MPCValueError, match="max_iter"):
        generate(ok, tmp_path / "d", max_iter=-1)
    with pytest.raises(MPCTypeError, match="max_iter"):
        generate(ok, tmp_path / "e", max_iter=2.5)
    one = np.ones((3, 20))
    speed = SpeedMargins(edges=np.array([1.0]), upper=one, lower=one, upper_gain=0 * one, lower_gain=0 * one,
                         quantile=0.99, samples=np.ones(3))
    with pytest.raises(MPCValueError, match="speed-dependent y_margin"):
        generate(ConstrainedDMC(model, 20, 20, 80.0, BENCHMARK_CONSTRAINTS, y_margin=speed), tmp_path / "f")
    comp = StickSlipCompensation(DeadBand(lower=4.3, upper=5.7, neutral=5.0))
    with pytest.raises(MPCValueError, match="stick-slip compensation"):
        generate(DMC(model, 20, 20, 80.0, u0=5.0, u_min=0.0, u_max=10.0, compensation=comp), tmp_path / "g")
    assert not (tmp_path / "f").exists() and not (tmp_path / "g").exists()


def test_cli_codegen_writes_a_folder_that_builds_and_a_readme_on_calling_it(tmp_path, capsys):
    from mpc.cli import main
    assert main(["codegen", "--out", str(tmp_path / "x"), "--model", "linear", "--constraints", "none",
                 "--p", "12", "--m", "4"]) == 0
    readme = (tmp_path / "x" / "README.md").read_text()
    assert "pmpc_step(" in readme and "p = 12, m = 4" in readme
    cc = CompiledController(tmp_path / "x")
    assert cc.p == 12 and cc.kind == "DMC" and 0.0 <= cc.step(100.0, 150.0) <= 10.0
    for qp_solver in ("osqp", "dual_active_set"):
        assert main(["codegen", "--out", str(tmp_path / qp_solver), "--model", "linear", "--p", "12", "--m", "4",
                     "--qp-solver", qp_solver]) == 0
        cc = CompiledController(tmp_path / qp_solver)
        assert cc.kind == "ConstrainedDMC" and cc.qp_solver == qp_solver
        assert f"QP backend `{qp_solver}`" in (tmp_path / qp_solver / "README.md").read_text()


def _replay_work(cc, rec):
    """Commands, paths and OSQP iterations of the compiled controller."""
    u, paths, iters = np.empty(rec.y.size), [], []
    for k, (y, w) in enumerate(zip(rec.y, rec.w)):
        u[k] = cc.step(float(y), w)
        paths.append(cc.last_path)
        iters.append(cc.last_iterations)
    return u, paths, np.array(iters)


@pytest.mark.parametrize("scenario", ["linear", "bench"])
def test_compiled_qp_runs_osqps_generated_code_within_its_budget_on_pythons_paths(scenario, bench_model, tmp_path,
                                                                                 record_property):
    """Every QP step of the C loop is OSQP's generated ADMM (iterations > 0, within the
    budget it was generated with), on the path Python's chain took, with Python's plan."""
    model, plant = _scenario(scenario, bench_model)
    make = lambda: ConstrainedDMC(model, 20, 20, 80.0, BENCHMARK_CONSTRAINTS, u0=5.0)   # noqa: E731
    cc = _compiled(make(), tmp_path)
    rec = record_loop(make(), plant(), REF, TS)
    u, paths, iters = _replay_work(cc, rec)
    record_property("max_osqp_iterations", int(iters.max()))
    qp = np.array([p == "qp" for p in paths])
    unc = np.array([p == "unconstrained" for p in paths])
    second = np.array([p == "exact_fallback" for p in paths])
    assert cc.qp_max_iter == make().backend.settings["max_iter"] and iters[~second].max() <= cc.qp_max_iter
    assert np.all(iters[second] <= cc.qp_max_iter + cc.exact_max_iter)
    assert qp.sum() >= 50 and np.all(iters[qp] >= 1) and np.all(iters[unc] == 0)
    # C's chain has no LP, and its OSQP has no polish: where Python needed its second solver,
    # C's plan is its own (OSQP's answer, its exact second solver's, or the relaxation provable
    # without an LP) or the braking plan; where Python's polished OSQP answer (of the hard or
    # the relaxed QP) was accepted, C's embedded one may be refused and solved again exactly
    same = np.array([c_path == py_path for py_path, c_path in zip(rec.path, paths)])
    for py_path, c_path in zip(rec.path, paths):
        assert c_path == py_path or (py_path == "exact_fallback" and c_path in ("qp", "relaxed", "brake")) \
            or (py_path == "relaxed" and c_path == "brake") or (py_path in ("qp", "relaxed") and c_path == "exact_fallback")
    assert same.mean() >= 0.99
    assert np.max(np.abs(u - rec.u)[same]) <= 1e-3
    assert cc.path_counts == Counter(paths)


def test_an_infeasible_start_is_relaxed_as_python_relaxes_it(tmp_path):
    """A start 15 mm beyond y_max, moving out: no plan within the voltage and slew limits
    keeps the prediction inside. The C step proves it without an LP (the full-slew plan's
    least violations) and solves the QP with the stroke rows widened by them with OSQP, as
    Python's chain does after its minimum-violation LP; followed on the same state, the
    commands agree with an exact solver's (DAQP) there and after the piston is back inside."""
    model = LINEAR_MODEL.step_response(100, TS)
    c = BENCHMARK_CONSTRAINTS
    cc = _compiled(ConstrainedDMC(model, 20, 20, 80.0, c, u0=8.0), tmp_path)
    py = ConstrainedDMC(model, 20, 20, 80.0, c, u0=8.0, solver="daqp")
    u_c, p_c, u_py, p_py, brake, iters = _follow(cc, py, _LinearPlant(LINEAR_MODEL, 495.0), 495.0,
                                                 lambda k: 470.0 if k < 150 else 300.0, 300)
    qp, br = _check_followed(cc, c, u_c, p_c, u_py, brake, iters)
    relaxed = [k for k, p in enumerate(p_c) if p == "relaxed"]
    assert len(relaxed) >= 3 and all(p_py[k] == "relaxed" for k in relaxed)
    assert br.sum() <= 0.05 * len(p_c)


def test_long_horizon_small_weight_and_a_reference_beyond_the_stroke_limit_match_an_exact_solver(tmp_path):
    """Hostile settings: p = 60, m = 30 (150 rows), λ = 0.5, a reference 40 mm beyond
    y_max so the stroke limit is ridden for seconds. Followed on the same state, the
    compiled step (OSQP's generated ADMM) agrees within 1e-3 V with DAQP (exact, independent
    of the C code and of OSQP) wherever OSQP's answer is accepted, and brakes with Python's
    braking plan where it is refused; it never breaks a hard limit. On this ill-conditioned
    QP, ADMM's answer at the controller's tolerances is up to 14 mV from the exact one (no
    polish in OSQP's embedded code): the bound here is 20 mV, the benchmark loops' 1 mV. How
    often OSQP is refused here, and what braking then costs, is in docs/codegen.md."""
    model = LINEAR_MODEL.step_response(100, TS)
    c = BENCHMARK_CONSTRAINTS
    ref = StepReference((100.0, 520.0, 60.0, 400.0), (0.3, 2.0, 1.5, 1.0))
    cc = _compiled(ConstrainedDMC(model, 60, 30, 0.5, c, u0=5.0), tmp_path)
    py = ConstrainedDMC(model, 60, 30, 0.5, c, u0=5.0, solver="daqp")
    plant = _LinearPlant(LINEAR_MODEL, Y0)
    u_c, p_c, u_py, p_py, brake, iters = _follow(cc, py, plant, Y0, lambda k: float(ref(k * TS)), 480)
    qp, br = _check_followed(cc, c, u_c, p_c, u_py, brake, iters, tol=2e-2)
    assert p_c.count("qp") >= 100


def test_generating_again_into_a_folder_replaces_its_build(tmp_path):
    """A second generation into the same folder is what CompiledController loads: the first
    generation's library is not kept with the second one's metadata."""
    model = LINEAR_MODEL.step_response(100, TS)
    first = CompiledController(generate(DMC(model, 12, 4, 80.0, u_min=0.0, u_max=10.0), tmp_path / "g"))
    assert first._lib.pmpc_horizon() == 12
    second = CompiledController(generate(DMC(model, 8, 4, 80.0, u_min=0.0, u_max=10.0), tmp_path / "g"))
    assert second.p == 8 and second._lib.pmpc_horizon() == 8


def test_where_the_least_violation_needs_an_lp_the_compiled_step_brakes_like_pythons_last_link(tmp_path):
    """A start beyond y_max with a 40 mm stroke window and p = 60: full slew down, the plan
    that would prove each row's least violation, crosses y_min further ahead, so C cannot
    know phase 1's widening without an LP. It does not guess one: it brakes, with the
    Python chain's braking plan on the same state (Python relaxes through HiGHS)."""
    model = LINEAR_MODEL.step_response(100, TS)
    c = Constraints(u_min=0.0, u_max=10.0, du_max=0.5, y_min=440.0, y_max=480.0)
    make = lambda: ConstrainedDMC(model, 60, 30, 80.0, c, u0=8.0)   # noqa: E731
    cc, py = _compiled(make(), tmp_path), make()
    plant, y = _LinearPlant(LINEAR_MODEL, 495.0), 495.0
    for k in range(20):
        f = py._predict_free(y)
        sol = py.solve(f, 470.0, py.u_prev)
        u_c = cc.step(y, 470.0)
        assert sol.path in ("relaxed", "exact_fallback") and cc.last_path == "brake"
        hard = py.qp.problem(f, py._setpoint_vector(470.0), py.u_prev)
        assert u_c == pytest.approx(py.u_prev + c.clip_move(py.chain._brake(hard, py.u_prev)[0], py.u_prev), abs=1e-9)
        py._commit(y, u_c - py.u_prev)
        y = plant.step(u_c, TS)


# --------------------------------------------------------------------------- dual_active_set
def _dual(make_daqp, tmp_path, name="dual", **kw):
    return CompiledController(generate(make_daqp(), tmp_path / name, qp_solver="dual_active_set", **kw))


@pytest.mark.parametrize("scenario", ["linear", "bench"])
def test_the_c_dual_active_set_backend_gives_daqps_commands_in_bounded_work(scenario, bench_model, tmp_path):
    """The C-only backend against its Python twin (DAQP, exact and independent of it) on the
    benchmark loops: the same commands to round-off, every QP step within 60 active-set
    steps (the budget is 2 per row: 120), no OSQP code in the folder."""
    model, plant = _scenario(scenario, bench_model)
    make = lambda: ConstrainedDMC(model, 20, 20, 80.0, BENCHMARK_CONSTRAINTS, u0=5.0, solver="daqp")   # noqa: E731
    cc = _dual(make, tmp_path)
    assert cc.qp_solver == "dual_active_set" and cc.qp_max_iter == 120 and not (tmp_path / "dual" / "osqp").exists()
    rec = record_loop(make(), plant(), REF, TS)
    u, paths, iters = _replay_work(cc, rec)
    assert iters.max() <= 60 and paths.count("qp") >= 50
    for py_path, c_path in zip(rec.path, paths):
        assert c_path == py_path or (py_path == "exact_fallback" and c_path in ("qp", "relaxed"))
    assert np.max(np.abs(u - rec.u)) <= 1e-6


def test_the_c_dual_active_set_backend_matches_daqp_on_a_long_horizon_beyond_the_stroke_limit(tmp_path):
    """Hostile settings (p = 60, m = 30, λ = 0.5, a reference 40 mm beyond y_max): the C
    dual active-set method gives DAQP's commands to 1e-6 V on the recorded loop, within its
    step budget, riding the stroke limit."""
    model = LINEAR_MODEL.step_response(100, TS)
    c = BENCHMARK_CONSTRAINTS
    ref = StepReference((100.0, 520.0, 60.0, 400.0), (0.3, 2.0, 1.5, 1.0))
    make = lambda: ConstrainedDMC(model, 60, 30, 0.5, c, u0=5.0, solver="daqp")   # noqa: E731
    cc = _dual(make, tmp_path)
    rec = record_loop(make(), _LinearPlant(LINEAR_MODEL, Y0), ref, TS)
    u, paths, iters = _replay_work(cc, rec)
    cmp = compare(rec, u)
    assert cmp.python_only == 0 and cmp.max_diff <= 1e-6
    assert paths.count("qp") >= 200 and iters.max() <= cc.qp_max_iter
    assert (rec.y > c.y_max - 5.0).sum() >= 100


def test_the_c_dual_active_set_backend_relaxes_an_infeasible_start_as_python_does(tmp_path):
    """A start 15 mm beyond y_max moving out: the dual method proves the hard QP infeasible
    and the step solves the relaxation, DAQP's commands on the same state to 1e-6 V."""
    model = LINEAR_MODEL.step_response(100, TS)
    c = BENCHMARK_CONSTRAINTS
    make = lambda: ConstrainedDMC(model, 20, 20, 80.0, c, u0=8.0, solver="daqp")   # noqa: E731
    cc, py = _dual(make, tmp_path), make()
    u_c, p_c, u_py, p_py, brake, iters = _follow(cc, py, _LinearPlant(LINEAR_MODEL, 495.0), 495.0,
                                                 lambda k: 470.0 if k < 150 else 300.0, 300)
    _check_followed(cc, c, u_c, p_c, u_py, brake, iters, tol=1e-6)
    assert p_c.count("relaxed") >= 3 and p_c.count("brake") == 0


def test_a_reset_compiled_controller_answers_as_a_fresh_one(tmp_path):
    """OSQP adapts its step size ρ as it solves; a reset puts it back, so a second replay
    of a loop gives the first one's commands exactly."""
    model = LINEAR_MODEL.step_response(100, TS)
    make = lambda: ConstrainedDMC(model, 20, 20, 80.0, BENCHMARK_CONSTRAINTS, u0=5.0)   # noqa: E731
    cc = _compiled(make(), tmp_path)
    rec = record_loop(make(), _LinearPlant(LINEAR_MODEL, Y0), REF, TS)
    first, _ = replay(cc, rec)
    cc.reset(5.0)
    again, _ = replay(cc, rec)
    assert np.array_equal(first, again)


def test_the_compiled_preset_follows_the_python_controller_on_the_papers_reference(bench_model, tmp_path):
    """The constrained DMC preset (paper tuning, the bench's limits) from 250 mm, the paper's
    first steps: where C's embedded OSQP misses a slew row by more than the tolerance
    (Python's OSQP too, at the first step), both chains solve the QP again exactly; C
    never brakes, and tracks as Python does. (Without the exact second solver C braked
    from that first step on and held 250 mm: IAE x5.)"""
    cc = CompiledController(generate(make_controller("cdmc", bench_model), tmp_path / "preset"))
    runs = {}
    for name, ctl in (("python", make_controller("cdmc", bench_model)), ("c", cc)):
        runs[name] = run_closed_loop(ctl, PneumaticCylinder(CylinderParams(), x0=0.25), paper_reference(),
                                     duration=5.0)
    assert "brake" not in cc.path_counts and cc.path_counts["qp"] + cc.path_counts["exact_fallback"] >= 10
    iae = {k: r.metrics().iae for k, r in runs.items()}
    assert abs(iae["c"] - iae["python"]) <= 0.02 * iae["python"]
    assert abs(runs["c"].y[-1] - 250.0) <= 2.0
