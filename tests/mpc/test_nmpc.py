"""NonlinearMPC: hard limits in closed loop, tracking, warm start, fallback, bad arguments."""

import math

import numpy as np
import pytest

pytest.importorskip("casadi")

from plant import CylinderParams, PneumaticCylinder

from mpc import Constraints, run_closed_loop
from mpc.errors import MPCTypeError, MPCValueError
from mpc.nmpc import NonlinearMPC, SmoothCylinderModel, StateFeedbackNMPC

PARAMS = CylinderParams()
TIGHT = Constraints(u_min=2.0, u_max=8.0, du_max=0.3, y_min=0.0, y_max=260.0)


@pytest.fixture(scope="module")
def model():
    return SmoothCylinderModel(PARAMS)


def _loop(ctl, x0, reference, duration):
    cyl = PneumaticCylinder(PARAMS, x0=x0)
    tr = run_closed_loop(StateFeedbackNMPC(ctl, cyl), cyl, reference, Ts=0.01, duration=duration)
    return tr, cyl


@pytest.mark.parametrize("solver", ["rti", "ipopt"])
def test_closed_loop_keeps_every_hard_limit_and_the_soft_stroke_limit(model, solver):
    # Setpoint 300 mm beyond the stroke limit 260 mm, tight voltage and slew limits.
    # no CPU-time budget here: the test is about limits, not speed (jit off)
    ctl = NonlinearMPC(PARAMS, horizon=20, constraints=TIGHT, solver=solver, model=model, max_cpu_time=10.0)
    tr, cyl = _loop(ctl, 0.15, 300.0, 0.8)
    u = np.asarray(tr.u)
    du = np.diff(np.concatenate([[5.0], u]))
    assert np.all(np.isfinite(u))
    assert u.min() >= 2.0 and u.max() <= 8.0
    assert np.all(du <= 0.3 + 1e-12) and np.all(du >= -0.3 - 1e-12)
    # the command actually used its range (the limits were active)
    assert u.max() > 7.5 and np.any(np.abs(np.abs(du) - 0.3) < 1e-9)
    # soft stroke limit: the piston approached 260 mm but stayed within 3 mm of it
    y = np.asarray(tr.y)
    assert y.max() > 240.0
    assert y.max() < 263.0
    assert ctl.counters.steps == u.size


def test_closed_loop_tracks_a_step_on_the_simulator(model):
    ctl = NonlinearMPC(PARAMS, horizon=10, solver="rti", model=model)
    tr, _ = _loop(ctl, 0.1, 200.0, 1.5)
    e = np.abs(np.asarray(tr.w) - np.asarray(tr.y))
    assert e[0] > 99.0
    assert np.mean(e[-20:]) < 3.0  # mm, within the stiction band of the real bench
    assert ctl.counters.failures == 0


def test_ipopt_converges_and_warm_start_cuts_iterations(model):
    ctl = NonlinearMPC(PARAMS, horizon=10, solver="ipopt", model=model, max_cpu_time=10.0)
    cyl = PneumaticCylinder(PARAMS, x0=0.2)
    iters = []
    for _ in range(6):
        u = ctl.step(cyl.state, 220.0)
        rec = ctl.last_record
        assert rec.success and not rec.fallback and rec.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
        iters.append(rec.iterations)
        cyl.step(u, 0.01)
    assert np.mean(iters[1:]) < iters[0]
    assert ctl.plan is not None and ctl.plan.shape == (10,)


def test_forced_solver_failure_falls_back_to_the_next_move_of_the_plan(model):
    ctl = NonlinearMPC(PARAMS, horizon=10, solver="ipopt", model=model, max_cpu_time=10.0)
    cyl = PneumaticCylinder(PARAMS, x0=0.1)
    u0 = ctl.step(cyl.state, 250.0)
    plan = ctl.plan
    assert ctl.last_record.success
    cyl.step(u0, 0.01)

    def broken(**kwargs):
        raise RuntimeError("forced failure")

    ctl._nlp_solver = broken
    u_prev = u0
    for k in range(1, 4):
        u = ctl.step(cyl.state, 250.0)
        rec = ctl.last_record
        assert rec.fallback and not rec.success and rec.status.startswith("exception")
        expected = u_prev + ctl.constraints.clip_move(plan[k] - plan[k - 1], u_prev)
        assert math.isclose(u, expected, abs_tol=1e-12)
        cyl.step(u, 0.01)
        u_prev = u
    assert ctl.counters.failures == 3 and ctl.counters.fallbacks == 3 and ctl.counters.steps == 4


def test_non_converged_solve_is_counted_and_never_nan(model):
    # one IPOPT iteration cannot converge from a cold start 150 mm off the setpoint
    ctl = NonlinearMPC(PARAMS, horizon=10, solver="ipopt", model=model, max_iter=1)
    cyl = PneumaticCylinder(PARAMS, x0=0.1)
    us = []
    for _ in range(5):
        u = ctl.step(cyl.state, 250.0)
        us.append(u)
        cyl.step(u, 0.01)
    assert ctl.counters.failures >= 1
    assert all(math.isfinite(u) and 0.0 <= u <= 10.0 for u in us)
    assert not ctl.last_record.success or ctl.counters.failures < 5
    # without any accepted plan the fallback holds the command
    if ctl.counters.failures == 5:
        assert us == [5.0] * 5


def test_nan_solution_is_rejected(model):
    ctl = NonlinearMPC(PARAMS, horizon=5, solver="rti", model=model)
    real = ctl._nlp_solver

    class NaNSolver:
        def __call__(self, **kwargs):
            sol = real(**kwargs)
            sol["x"] = sol["x"] * np.nan
            return sol

        def stats(self):
            return real.stats()

    nan_solver = NaNSolver()
    ctl._nlp_solver = nan_solver
    cyl = PneumaticCylinder(PARAMS, x0=0.2)
    u = ctl.step(cyl.state, 300.0)
    assert u == 5.0 and ctl.last_record.fallback and "non-finite" in ctl.last_record.status


def test_preview_and_reset(model):
    ctl = NonlinearMPC(PARAMS, horizon=5, solver="rti", model=model, u0=4.0)
    cyl = PneumaticCylinder(PARAMS, x0=0.2)
    u = ctl.step(cyl.state, np.linspace(200, 260, 5))
    assert 3.5 <= u <= 4.5
    ctl.reset(u0=6.0)
    assert ctl.u_prev == 6.0 and ctl.counters.steps == 0 and ctl.plan is None


@pytest.mark.parametrize(
    "kwargs, exc, name",
    [
        ({"horizon": 0}, MPCValueError, "horizon"),
        ({"horizon": 2.5}, MPCTypeError, "horizon"),
        ({"Ts": -0.01}, MPCValueError, "Ts"),
        ({"lam": -1.0}, MPCValueError, "lam"),
        ({"q_y": float("nan")}, MPCValueError, "q_y"),
        ({"u0": 11.0}, MPCValueError, "u0"),
        ({"solver": "newton"}, MPCValueError, "solver"),
        ({"qpsol": "nope"}, MPCValueError, "qpsol"),
        ({"substeps": 0}, MPCValueError, "substeps"),
        ({"hessian": "bfgs"}, MPCValueError, "hessian"),
        ({"solver": "sqp"}, MPCValueError, "sqp.*not offered"),
        ({"solver": "rti", "hessian": "exact"}, MPCValueError, "hessian='exact' is only"),
        ({"constraints": Constraints(du_max=0.5)}, MPCValueError, "command range"),
        ({"constraints": "bench"}, MPCTypeError, "constraints"),
        ({"max_cpu_time": 0.0}, MPCValueError, "max_cpu_time"),
    ],
)
def test_bad_constructor_arguments_raise_named_errors(model, kwargs, exc, name):
    with pytest.raises(exc, match=name):
        NonlinearMPC(PARAMS, model=model, **kwargs)


def test_bad_step_arguments_raise_and_leave_state_unchanged(model):
    ctl = NonlinearMPC(PARAMS, horizon=5, solver="rti", model=model)
    good = PneumaticCylinder(PARAMS).state
    for state, w, name in [((0.1, 0.0, 4e5), 100.0, "state"), ((0.1, 0.0, 4e5, float("nan")), 100.0, "state"),
                           ((0.1, 0.0, -1.0, 4e5), 100.0, "pressures"), (good, [1.0, 2.0], "horizon"),
                           (good, float("inf"), "w"), (good, "far", "w")]:
        with pytest.raises((MPCValueError, MPCTypeError), match=name):
            ctl.step(state, w)
    assert ctl.counters.steps == 0 and ctl.u_prev == 5.0 and ctl.last_record is None


def test_rti_settles_a_downward_step_without_excursions(model):
    # regression: the 300 -> 200 mm step of the paper reference once sent the RTI iterate
    # astray (before the gap-free re-simulated warm start)
    from mpc.reference import StepReference

    ref = StepReference(levels=(300.0, 200.0), durations=(0.3, 1.2))
    ctl = NonlinearMPC(PARAMS, horizon=20, solver="rti", model=model)
    tr, _ = _loop(ctl, 0.3, ref, 1.5)
    y = np.asarray(tr.y)
    after = y[30:]
    assert after.max() < 301.0 and after.min() > 190.0
    assert abs(np.mean(y[-30:]) - 200.0) < 4.0
    assert ctl.counters.failures == 0


@pytest.mark.parametrize(
    "c",
    [Constraints(u_min=0.0, u_max=10.0, du_max=0.5, y_min=0.0, y_max=500.0, soft_output=False),
     Constraints(u_min=0.0, u_max=10.0, du_max=0.5)],
    ids=["hard-stroke", "no-stroke"],
)
def test_hard_and_absent_stroke_limits_build_and_move_towards_the_setpoint(model, c):
    ctl = NonlinearMPC(PARAMS, horizon=5, constraints=c, solver="rti", model=model)
    cyl = PneumaticCylinder(PARAMS, x0=0.2)
    us = []
    for _ in range(10):
        u = ctl.step(cyl.state, 260.0)
        us.append(u)
        cyl.step(u, 0.01)
    assert ctl.counters.failures == 0
    assert us[-1] > 5.0 and max(np.abs(np.diff([5.0] + us))) <= 0.5 + 1e-12


def test_disturbance_parameter_shifts_the_prediction_and_the_move(model):
    # a force pushing towards +x (F_d > 0) means less pressure difference is needed to
    # move 5 mm up: the planned commands peak lower the larger F_d (converged IPOPT plans)
    cyl = PneumaticCylinder(PARAMS, x0=0.2)
    peaks = []
    for d in (-60.0, 0.0, 60.0):
        ctl = NonlinearMPC(PARAMS, horizon=10, solver="ipopt", model=model, max_cpu_time=10.0)
        ctl.step(cyl.state, 205.0, disturbance=d)
        assert ctl.last_record.success
        peaks.append(ctl.plan.max())
    assert peaks[0] > peaks[1] + 0.2 and peaks[1] > peaks[2] + 0.2
    ctl = NonlinearMPC(PARAMS, horizon=10, solver="rti", model=model)
    for bad, exc in ((float("nan"), MPCValueError), ("10 N", MPCTypeError)):
        with pytest.raises(exc, match="disturbance"):
            ctl.step(cyl.state, 205.0, disturbance=bad)
    assert ctl.counters.steps == 0


def test_state_feedback_with_a_disturbance_filter_estimates_and_uses_it(model):
    from mpc.nmpc import ExtendedKalmanFilter

    ctl = NonlinearMPC(PARAMS, horizon=10, solver="rti", model=model)
    cyl = PneumaticCylinder(PARAMS, x0=0.2)
    filt = ExtendedKalmanFilter(PARAMS, 0.01, model=model, disturbance_std=10.0)
    adapter = StateFeedbackNMPC(ctl, cyl, filt)
    tr = run_closed_loop(adapter, cyl, 240.0, Ts=0.01, duration=1.0)
    d = np.asarray(adapter.disturbances)
    assert d.size == len(tr.t) and np.all(np.isfinite(d))
    # the stiction the smooth model lacks shows up as a force against the motion
    assert np.max(np.abs(d)) > 20.0
    assert ctl.counters.failures == 0 and np.all(np.isfinite(tr.u))
    with pytest.raises(MPCValueError, match="disturbance state"):
        StateFeedbackNMPC(ctl, cyl, ExtendedKalmanFilter(PARAMS, 0.01, model=model))
    with pytest.raises(MPCTypeError, match="disturbance_filter"):
        StateFeedbackNMPC(ctl, cyl, "ekf")


def test_jit_build_leaves_no_generated_source_in_the_working_directory(model, tmp_path, tmp_path_factory,
                                                                       monkeypatch):
    monkeypatch.chdir(tmp_path)
    # -O0: the build, not the speed, is under test (the objects' directory as the default)
    build = tmp_path_factory.mktemp("jit_objects")
    ctl = NonlinearMPC(PARAMS, horizon=2, solver="rti", model=model, jit=True,
                       solver_options={"jit_options": {"flags": ["-O0"], "verbose": False,
                                                       "directory": f"{build}/"}})
    u = ctl.step(PneumaticCylinder(PARAMS, x0=0.2).state, 210.0)
    assert math.isfinite(u) and ctl.last_record.success
    assert list(tmp_path.iterdir()) == []
