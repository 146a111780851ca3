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
from mpc import StickSlipCompensation
from mpc.codegen import CompiledController, build, generate
from mpc.codegen.build import compiler_missing
from mpc.codegen.equivalence import PYTHON_ONLY_PATHS, compare, record_loop, replay
from mpc.experiments.solver_benchmark import (BENCHMARK_CONSTRAINTS, BENCHMARK_REFERENCE, LINEAR_MODEL,
                                              _LinearPlant)
from mpc.reference import StepReference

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
    for i, make in enumerate((lambda: DMC(stable, 15, 5, 2.0, u_min=-2.0, u_max=2.0),
                              lambda: ConstrainedDMC(stable, 15, 5, 2.0, c))):
        cc = _compiled(make(), tmp_path, f"c{i}")
        rec = record_loop(make(), Lag(), ref, TS, preview=True)
        assert isinstance(rec.w[0], np.ndarray) and rec.w[0].shape == (15,)
        cmp = compare(rec, replay(cc, rec)[0])
        assert cmp.max_diff <= (1e-6 if i == 0 else 1e-3) and cmp.python_only == 0


def test_fallback_plans_equal_the_python_chains_last_link(tmp_path):
    """Both QP methods starved (one active-set step, 2 OSQP iterations): where the C step
    falls back, its move is the Python chain's braking plan (stroke limits) resp. eq 21
    projected (none), on the same state."""
    model = LINEAR_MODEL.step_response(100, TS)
    for i, c in enumerate((BENCHMARK_CONSTRAINTS, Constraints(u_min=0.0, u_max=10.0, du_max=0.5))):
        py = ConstrainedDMC(model, 20, 20, 80.0, c, u0=5.0, solver_settings={"max_iter": 2})
        cc = CompiledController(generate(ConstrainedDMC(model, 20, 20, 80.0, c, u0=5.0), tmp_path / f"f{i}",
                                         max_iter=2, as_max_iter=1))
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
                    from mpc.qp.chain import projected_plan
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
    with pytest.raises(MPCValueError, match="no generated controller"):
        CompiledController(tmp_path)
    ok = ConstrainedDMC(model, 20, 20, 80.0, BENCHMARK_CONSTRAINTS)
    with pytest.raises(MPCValueError, match="as_max_iter"):
        generate(ok, tmp_path / "c", as_max_iter=0)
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


def _replay_work(cc, rec):
    """Commands, paths, active-set steps and OSQP iterations of the compiled controller."""
    u, paths, steps, iters = np.empty(rec.y.size), [], [], []
    for k, (y, w) in enumerate(zip(rec.y, rec.w)):
        u[k] = cc.step(float(y), w)
        paths.append(cc.last_path)
        steps.append(cc.last_as_steps)
        iters.append(cc.last_iterations)
    return u, paths, np.array(steps), np.array(iters)


@pytest.mark.parametrize("scenario", ["linear", "bench"])
def test_compiled_qp_work_is_bounded_and_exact_without_admm_on_the_benchmark_loops(scenario, bench_model, tmp_path,
                                                                                  record_property):
    """The deterministic stand-in for the time bound: every QP step ends within 60 active-set
    steps (the generated budget is 120 a control step: 2 per row), with no OSQP rescue, on
    the path Python's chain took (C's exact method where Python needed its second solver)
    and its plan."""
    model, plant = _scenario(scenario, bench_model)
    make = lambda: ConstrainedDMC(model, 20, 20, 80.0, BENCHMARK_CONSTRAINTS, u0=5.0)   # noqa: E731
    cc = _compiled(make(), tmp_path)
    rec = record_loop(make(), plant(), REF, TS)
    u, paths, steps, iters = _replay_work(cc, rec)
    record_property("max_as_steps", int(steps.max()))
    assert cc.as_step_budget == 120 and steps.max() <= 60 and not iters.any()
    qp = np.array([p == "qp" for p in paths])
    assert qp.sum() >= 50 and np.all(steps[qp] >= 1) and np.all(steps[~qp & (np.array(paths) == "unconstrained")] == 0)
    for py_path, c_path in zip(rec.path, paths):
        assert c_path == py_path or (py_path == "exact_fallback" and c_path in ("qp", "relaxed"))
    assert np.max(np.abs(u - rec.u)) <= 1e-5
    assert cc.path_counts == Counter(paths)


def test_an_infeasible_start_is_relaxed_as_python_relaxes_it(tmp_path):
    """A start 15 mm beyond y_max, moving out: no plan within the voltage and slew limits
    keeps the prediction inside. The dual active-set method proves it (no OSQP rescue) and
    the C step solves the QP with the stroke rows widened, as Python's chain does after its
    minimum-violation LP; the commands agree there and after the piston is back inside.
    Python's state follows the compiled commands."""
    model = LINEAR_MODEL.step_response(100, TS)
    make = lambda: ConstrainedDMC(model, 20, 20, 80.0, BENCHMARK_CONSTRAINTS, u0=8.0)   # noqa: E731
    cc, py = _compiled(make(), tmp_path), make()
    c = BENCHMARK_CONSTRAINTS
    plant = _LinearPlant(LINEAR_MODEL, 495.0)
    y, relaxed = 495.0, 0
    for k in range(300):
        w = 470.0 if k < 150 else 300.0
        sol = py.solve(py._predict_free(y), w, py.u_prev)
        u_c = cc.step(y, w)
        assert cc.last_as_steps <= 60 and cc.last_iterations == 0 and 0.0 <= u_c <= 10.0
        assert cc.last_path == sol.path or (sol.path == "exact_fallback" and cc.last_path in ("qp", "relaxed"))
        relaxed += cc.last_path == "relaxed"
        assert abs(u_c - (py.u_prev + c.clip_move(float(sol.du[0]), py.u_prev))) <= 1e-5
        py._commit(y, u_c - py.u_prev)
        y = plant.step(u_c, TS)
    assert relaxed >= 3


def test_long_horizon_small_weight_and_a_reference_beyond_the_stroke_limit_match_an_exact_solver(tmp_path):
    """Hostile settings: p = 60, m = 30 (150 rows), λ = 0.5, a reference 40 mm beyond
    y_max so the stroke limit is ridden for seconds. The Python controller here uses DAQP
    (an exact dual active-set solver of its own, independent of the C code and of OSQP);
    the compiled controller (generated from the OSQP twin) gives its commands."""
    model = LINEAR_MODEL.step_response(100, TS)
    c = BENCHMARK_CONSTRAINTS
    ref = StepReference((100.0, 520.0, 60.0, 400.0), (0.3, 2.0, 1.5, 1.0))
    cc = _compiled(ConstrainedDMC(model, 60, 30, 0.5, c, u0=5.0), tmp_path)
    rec = record_loop(ConstrainedDMC(model, 60, 30, 0.5, c, u0=5.0, solver="daqp"), _LinearPlant(LINEAR_MODEL, Y0),
                      ref, TS)
    u, paths, steps, iters = _replay_work(cc, rec)
    cmp = compare(rec, u)
    assert cmp.python_only == 0 and cmp.max_diff <= 1e-6
    assert paths.count("qp") >= 200 and steps.max() <= 100 and not iters.any()
    riding = (rec.y > c.y_max - 5.0).sum()
    assert riding >= 100   # the stroke limit is ridden, not merely touched


def test_without_the_osqp_rescue_and_with_a_tight_budget_the_commands_are_still_pythons(tmp_path):
    """max_iter=0 (no ADMM at all) and a budget of 60 active-set steps a control step (the
    bench loop's most is 44): the dual active-set method alone gives Python's commands, and
    no step goes past its budget."""
    model = LINEAR_MODEL.step_response(100, TS)
    make = lambda: ConstrainedDMC(model, 20, 20, 80.0, BENCHMARK_CONSTRAINTS, u0=5.0)   # noqa: E731
    cc = CompiledController(generate(make(), tmp_path / "n", max_iter=0, as_max_iter=60))
    rec = record_loop(make(), _LinearPlant(LINEAR_MODEL, Y0), REF, TS)
    u, paths, steps, iters = _replay_work(cc, rec)
    assert cc.as_step_budget == 60 and steps.max() <= 60 and not iters.any()
    assert compare(rec, u).max_diff <= 1e-9 and paths.count("qp") >= 100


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
        assert sol.path in ("relaxed", "exact_fallback") and cc.last_path == "brake" and cc.last_as_steps <= cc.as_step_budget
        hard = py.qp.problem(f, py._setpoint_vector(470.0), py.u_prev)
        assert u_c == pytest.approx(py.u_prev + c.clip_move(py.chain._brake(hard, py.u_prev)[0], py.u_prev), abs=1e-9)
        py._commit(y, u_c - py.u_prev)
        y = plant.step(u_c, TS)
