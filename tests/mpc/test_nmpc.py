"""NonlinearMPC: hard limits in closed loop, tracking, warm start, fallback, bad arguments.

Every controller here is built with ``jit=False`` (the default compiles for seconds) and
short horizons, except the tests of the defaults themselves."""

import logging
import math
import shutil
import sys
import threading

import numpy as np
import pytest

from plant import CylinderParams, PneumaticCylinder

from mpc import Constraints, run_closed_loop
from mpc.errors import MPCTypeError, MPCValueError
from mpc.nmpc import ExtendedKalmanFilter, NonlinearMPC, SmoothCylinderModel, StateFeedback

PARAMS = CylinderParams()
TIGHT = Constraints(u_min=2.0, u_max=8.0, du_max=0.3, y_min=0.0, y_max=260.0)


STEP_LIMITS = Constraints(u_min=0.0, u_max=10.0, du_max=1.0, y_min=0.0, y_max=500.0)
"""The limits of the first-move and step cases: 0-10 V, 1 V per sample, 0-500 mm."""


@pytest.fixture(scope="module")
def model():
    return SmoothCylinderModel(PARAMS)


def _nmpc(model, **kw):
    kw.setdefault("jit", False)
    return NonlinearMPC(PARAMS, model=model, **kw)


def _loop(ctl, x0, reference, duration):
    cyl = PneumaticCylinder(PARAMS, x0=x0)
    ctl.estimator = StateFeedback(cyl)
    tr = run_closed_loop(ctl, cyl, reference, Ts=0.01, duration=duration)
    return tr, cyl


@pytest.mark.parametrize("solver", ["rti", "ipopt"])
def test_closed_loop_keeps_every_hard_limit_and_the_soft_stroke_limit(model, solver):
    # Setpoint 300 mm beyond the stroke limit 260 mm, tight voltage and slew limits.
    # no CPU-time budget here: the test is about limits, not speed (jit off)
    ctl = _nmpc(model, horizon=10, constraints=TIGHT, solver=solver)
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
    ctl = _nmpc(model, horizon=10, solver="rti")
    tr, _ = _loop(ctl, 0.1, 200.0, 1.5)
    e = np.abs(np.asarray(tr.w) - np.asarray(tr.y))
    assert e[0] > 99.0
    assert np.mean(e[-20:]) < 3.0  # mm, within the stiction band of the real bench
    assert ctl.counters.failures == 0


def test_ipopt_converges_and_warm_start_cuts_iterations(model):
    ctl = _nmpc(model, horizon=10, solver="ipopt")
    cyl = PneumaticCylinder(PARAMS, x0=0.2)
    iters = []
    for _ in range(6):
        u = ctl.step_state(cyl.state, 220.0)
        rec = ctl.last_record
        assert rec.success and not rec.fallback
        assert rec.status.split(" (")[0] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
        iters.append(rec.iterations)
        cyl.step(u, 0.01)
    assert np.mean(iters[1:]) < iters[0]
    assert ctl.plan is not None and ctl.plan.shape == (10,)


def test_forced_solver_failure_falls_back_to_the_next_move_of_the_plan(model):
    ctl = _nmpc(model, horizon=10, solver="ipopt")
    cyl = PneumaticCylinder(PARAMS, x0=0.1)
    u0 = ctl.step_state(cyl.state, 250.0)
    plan = ctl.plan
    assert ctl.last_record.success and u0 == pytest.approx(plan[0], abs=1e-6)
    # the accepted plan keeps the limits, so replaying it needs no clipping: the fallback
    # moves must reproduce the plan's commands themselves
    assert np.all(np.abs(np.diff(plan)) <= 0.5 + 1e-6) and plan.min() >= -1e-6 and plan.max() <= 10.0 + 1e-6
    cyl.step(u0, 0.01)

    def broken(**kwargs):
        raise RuntimeError("forced failure")

    ctl._nlp_solver = broken
    ctl._cold = (broken, broken, threading.Lock())  # the cold start after a crash fails as well
    for k in range(1, 4):
        u = ctl.step_state(cyl.state, 250.0)
        rec = ctl.last_record
        assert rec.fallback and not rec.success and rec.status.startswith("exception")
        assert u == pytest.approx(plan[k], abs=1e-5)
        cyl.step(u, 0.01)
    assert ctl.counters.failures == 3 and ctl.counters.fallbacks == 3 and ctl.counters.steps == 4
    assert ctl.counters.holds == 0


def test_non_converged_solve_is_counted_and_replays_the_plan(model):
    # the cold start converges (its own budget); then one IPOPT iteration cannot follow a
    # setpoint reversed from 250 to 50 mm: every later solve hits the iteration limit
    ctl = _nmpc(model, horizon=10, solver="ipopt", max_iter=1)
    cyl = PneumaticCylinder(PARAMS, x0=0.1)
    u = ctl.step_state(cyl.state, 250.0)
    assert ctl.last_record.success and ctl.last_record.status.endswith("(cold start)")
    plan = ctl.plan
    cyl.step(u, 0.01)
    for k in range(1, 5):
        u = ctl.step_state(cyl.state, 50.0)
        rec = ctl.last_record
        assert rec.status == "Maximum_Iterations_Exceeded" and rec.fallback and not rec.success
        assert math.isnan(rec.cost) and u == pytest.approx(plan[k], abs=1e-5)
        cyl.step(u, 0.01)
    assert ctl.counters.failures == 4 and ctl.counters.steps == 5 and ctl.counters.holds == 0


def test_without_any_plan_the_fallback_holds_u0_and_warns_rate_limited(model, caplog):
    ctl = _nmpc(model, horizon=3, solver="rti", u0=6.0)

    def broken(**kwargs):
        raise RuntimeError("forced failure")

    ctl._nlp_solver = broken
    ctl._cold = (broken, broken, threading.Lock())
    cyl = PneumaticCylinder(PARAMS, x0=0.2)
    with caplog.at_level(logging.WARNING, logger="mpc.nmpc.nmpc"):
        us = [ctl.step_state(cyl.state, 300.0) for _ in range(12)]
    assert us == [6.0] * 12  # held at u0: the piston is not controlled
    assert ctl.counters.holds == 12 and ctl.counters.failures == 12
    holds = [r for r in caplog.records if "NOT controlled" in r.getMessage()]
    fails = [r for r in caplog.records if "solves not accepted" in r.getMessage()]
    # rate-limited: the 1st and the 10th occurrence, not twelve warnings each
    assert len(holds) == 2 and len(fails) == 2
    assert "10 samples in a row" in holds[1].getMessage()


def test_nan_solution_is_rejected(model):
    ctl = _nmpc(model, horizon=5, solver="rti")
    cyl = PneumaticCylinder(PARAMS, x0=0.2)
    u1 = ctl.step_state(cyl.state, 300.0)  # the cold start, accepted
    plan = ctl.plan
    cyl.step(u1, 0.01)
    real = ctl._nlp_solver

    class NaNSolver:
        def __call__(self, **kwargs):
            sol = real(**kwargs)
            sol["x"] = sol["x"] * np.nan
            return sol

        def stats(self):
            return real.stats()

    ctl._nlp_solver = NaNSolver()
    u = ctl.step_state(cyl.state, 300.0)
    assert ctl.last_record.fallback and "non-finite" in ctl.last_record.status
    assert u == pytest.approx(plan[1], abs=1e-5)


def test_preview_and_reset(model):
    ctl = _nmpc(model, horizon=5, solver="rti", u0=4.0)
    cyl = PneumaticCylinder(PARAMS, x0=0.2)
    u = ctl.step_state(cyl.state, np.linspace(200, 260, 5))
    assert 3.5 <= u <= 4.5
    assert ctl.step_state(cyl.state, 250.0) and not ctl.last_record.status.endswith("(cold start)")
    ctl.reset(u0=6.0)
    assert ctl.u_prev == 6.0 and ctl.counters.steps == 0 and ctl.plan is None
    ctl.step_state(cyl.state, 250.0)
    assert ctl.last_record.status.endswith("(cold start)")


@pytest.mark.parametrize(
    "kwargs, exc, name",
    [
        ({"horizon": 0}, MPCValueError, r"^horizon must be an integer >= 1"),
        ({"horizon": 2.5}, MPCTypeError, r"^horizon must be an integer"),
        ({"Ts": -0.01}, MPCValueError, r"^Ts must be > 0"),
        ({"lam": -1.0}, MPCValueError, r"^lam must be >= 0"),
        ({"q_y": float("nan")}, MPCValueError, r"^q_y must be a finite"),
        ({"u0": 11.0}, MPCValueError, r"^u0 must lie in \[u_min, u_max\] = \[0.0, 10.0\], got 11.0"),
        ({"solver": "newton"}, MPCValueError, r"^solver must be one of"),
        ({"qpsol": "nope"}, MPCValueError, r"^qpsol must name"),
        ({"substeps": 0}, MPCValueError, r"^substeps must be an integer >= 1"),
        ({"hessian": "bfgs"}, MPCValueError, r"^hessian must be"),
        ({"solver": "sqp"}, MPCValueError, r"^solver='sqp' .*not offered"),
        ({"solver": "rti", "hessian": "exact"}, MPCValueError, r"^hessian='exact' is only"),
        ({"constraints": Constraints(du_max=0.5)}, MPCValueError, r"^constraints must have a finite command range"),
        ({"constraints": "bench"}, MPCTypeError, r"^constraints must be a Constraints"),
        ({"max_cpu_time": 0.0}, MPCValueError, r"^max_cpu_time must be > 0"),
        ({"max_iter": -1}, MPCValueError, r"^max_iter must be an integer >= 0"),
        ({"jit": "yes"}, MPCTypeError, r"^jit must be a bool"),
        ({"formulation": "dae"}, MPCValueError, r"^formulation must be"),
        ({"solver_options": [1]}, MPCTypeError, r"^solver_options must be a mapping"),
        ({"block": 3}, MPCValueError, r"^block must divide horizon=20"),
        ({"block": 0}, MPCValueError, r"^block must be an integer >= 1"),
    ],
)
def test_bad_constructor_arguments_raise_named_errors(model, kwargs, exc, name):
    with pytest.raises(exc, match=name):
        NonlinearMPC(PARAMS, model=model, **kwargs)


def test_bad_step_arguments_raise_and_leave_state_unchanged(model):
    ctl = _nmpc(model, horizon=5, solver="rti")
    good = PneumaticCylinder(PARAMS).state
    for state, w, name in [((0.1, 0.0, 4e5), 100.0, r"^state must be 4 finite"),
                           ((0.1, 0.0, 4e5, float("nan")), 100.0, r"^state must be 4 finite"),
                           ((0.1, 0.0, -1.0, 4e5), 100.0, r"^state pressures P1, P2 must be > 0"),
                           ("abc", 100.0, r"^state must be a sequence"),
                           (good, [1.0, 2.0], r"^w must be a scalar or have length horizon=5"),
                           (good, float("inf"), r"^w must be a finite"), (good, "far", r"^w must be a real"),
                           (good, [1.0, "x", 2.0, 3.0, 4.0], r"^w must be a number or a sequence")]:
        with pytest.raises((MPCValueError, MPCTypeError), match=name):
            ctl.step_state(state, w)
    assert ctl.counters.steps == 0 and ctl.u_prev == 5.0 and ctl.last_record is None


def test_rti_settles_a_downward_step_without_excursions(model):
    # regression: the 300 -> 200 mm step of the paper reference once sent the RTI iterate
    # astray (before the gap-free re-simulated warm start)
    from mpc.loop.reference import StepReference

    ref = StepReference(levels=(300.0, 200.0), durations=(0.3, 1.2))
    ctl = _nmpc(model, horizon=20, solver="rti")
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
    ctl = _nmpc(model, horizon=5, constraints=c, solver="rti")
    cyl = PneumaticCylinder(PARAMS, x0=0.2)
    us = []
    for _ in range(10):
        u = ctl.step_state(cyl.state, 260.0)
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
        ctl = _nmpc(model, horizon=10, solver="ipopt")
        ctl.step_state(cyl.state, 205.0, disturbance=d)
        assert ctl.last_record.success
        peaks.append(ctl.plan.max())
    assert peaks[0] > peaks[1] + 0.2 and peaks[1] > peaks[2] + 0.2
    ctl = _nmpc(model, horizon=10, solver="rti")
    for bad, exc in ((float("nan"), MPCValueError), ("10 N", MPCTypeError)):
        with pytest.raises(exc, match=r"^disturbance must be"):
            ctl.step_state(cyl.state, 205.0, disturbance=bad)
    assert ctl.counters.steps == 0


def test_state_feedback_with_a_disturbance_filter_estimates_and_uses_it(model):
    cyl = PneumaticCylinder(PARAMS, x0=0.2)
    filt = ExtendedKalmanFilter(PARAMS, model=model, disturbance_std=10.0)
    est = StateFeedback(cyl, filt)
    ctl = _nmpc(model, horizon=10, solver="rti", estimator=est)
    tr = run_closed_loop(ctl, cyl, 240.0, Ts=0.01, duration=1.0)
    d = np.asarray(est.disturbances)
    assert d.size == len(tr.t) and np.all(np.isfinite(d))
    # the stiction the smooth model lacks shows up as a force against the motion
    assert np.max(np.abs(d)) > 20.0
    assert ctl.counters.failures == 0 and np.all(np.isfinite(tr.u))
    with pytest.raises(MPCValueError, match=r"^disturbance_filter must have a disturbance state"):
        StateFeedback(cyl, ExtendedKalmanFilter(PARAMS, model=model))
    with pytest.raises(MPCTypeError, match=r"^disturbance_filter must be an ExtendedKalmanFilter"):
        StateFeedback(cyl, "ekf")


def test_jit_build_leaves_no_generated_source_in_the_working_directory(model, tmp_path, tmp_path_factory,
                                                                       monkeypatch):
    import tempfile

    monkeypatch.chdir(tmp_path)
    private = tmp_path_factory.mktemp("private_tmp")
    monkeypatch.setattr(tempfile, "tempdir", str(private))
    # -O0 and one RK4 substep: the build, not the speed, is under test
    cache = tmp_path_factory.mktemp("jit_cache")
    ctl = _nmpc(model, horizon=2, substeps=1, solver="rti", jit=True, cache_dir=cache,
                solver_options={"jit_options": {"flags": ["-O0"], "verbose": False}})
    u = ctl.step_state(PneumaticCylinder(PARAMS, x0=0.2).state, 210.0)
    assert math.isfinite(u) and ctl.last_record.success and ctl.jit
    assert list(tmp_path.iterdir()) == []
    assert list(private.iterdir()) == []  # nothing in the temporary folder either
    # only the entries (library, manifest, lock) are in the cache, no sources or temporaries
    assert sorted({p.suffix for p in cache.iterdir()}) == [".json", ".lock", ".so"]
    assert len(list(cache.iterdir())) == 7  # two entries of three files, one index


def test_defaults_are_rti_with_the_jit_whenever_gcc_is_found(model, monkeypatch, caplog):
    from mpc.nmpc import solvers

    fast = {"jit_options": {"flags": ["-O0"], "verbose": False}}
    ctl = NonlinearMPC(PARAMS, horizon=2, substeps=1, model=model, solver_options=fast)
    assert ctl.solver == "rti" and ctl.hessian == "gauss-newton"
    assert ctl.jit is (shutil.which("gcc") is not None)
    monkeypatch.setattr(solvers.shutil, "which", lambda name: None)
    monkeypatch.setattr(solvers, "_said_no_compiler", False)
    with caplog.at_level(logging.WARNING, logger="mpc.nmpc.solvers"):
        a = NonlinearMPC(PARAMS, horizon=2, model=model)
        b = NonlinearMPC(PARAMS, horizon=2, model=model)
    assert a.jit is False and b.jit is False
    said = [r for r in caplog.records if "no C compiler" in r.getMessage()]
    assert len(said) == 1  # once per process, not per controller


@pytest.mark.parametrize("solver", ["rti", "ipopt"])
@pytest.mark.parametrize("x0, target, sign", [(0.15, 300.0, 1.0), (0.45, 50.0, -1.0)])
def test_first_moves_after_construction_go_at_the_slew_limit_towards_the_setpoint(model, solver, x0, target, sign):
    # 150-400 mm from the setpoint with lam = 80 and 1 V per sample: every move of the first
    # samples is worth far more in tracking than it costs, so the optimum climbs at the slew
    # limit from 5 V (hand check: one more volt of a 20-sample plan saves > 10^4 mm^2 of
    # squared error against 80 V^2 of move penalty)
    ctl = _nmpc(model, horizon=20, constraints=STEP_LIMITS, solver=solver)
    cyl = PneumaticCylinder(PARAMS, x0=x0)
    us = []
    for _ in range(4):
        us.append(ctl.step_state(cyl.state, target))
        cyl.step(us[-1], 0.01)
    np.testing.assert_allclose(np.diff([5.0] + us), sign * 1.0, atol=1e-4)
    assert ctl.counters.failures == 0


# (start m, target mm): steps across the stroke from rest, both directions, short and long
STEPS = [(0.15, 300.0), (0.05, 450.0), (0.45, 50.0), (0.25, 200.0)]


@pytest.mark.parametrize("solver", ["rti", "ipopt"])
def test_steps_across_the_stroke_from_rest_converge_without_a_failure(model, solver):
    # bound: 3 mm after 0.8 s, the stiction band the smooth (nominal, F_d = 0) model
    # misses; the worst measured is 2.4 mm (rti, 150 -> 300 mm)
    ctl = _nmpc(model, horizon=10, constraints=STEP_LIMITS, solver=solver)
    for x0, target in STEPS:
        ctl.reset()
        tr, _ = _loop(ctl, x0, target, 0.8)
        e = target - np.asarray(tr.y)
        assert abs(e[0]) > 49.0
        assert np.max(np.abs(e[-10:])) < 3.0, (x0, target)
        assert ctl.counters.failures == 0 and ctl.counters.holds == 0, (x0, target)


@pytest.mark.parametrize("solver, soft", [("rti", False), ("rti", True), ("ipopt", False)],
                         ids=["rti-hard", "rti-soft", "ipopt-hard"])
def test_a_setpoint_beyond_the_stroke_limit_stops_the_piston_at_the_limit(model, solver, soft):
    # setpoint 480 mm, limit 400 mm: the piston runs up to the limit and stays within
    # 0.5 mm of it (tolerance: the smooth model's mismatch against the simulator). With the
    # default lam = 3 the approach is fast and a 10-sample horizon does not see the braking
    # distance (a hard limit is then overrun by about 15 mm): the RTI runs with the default
    # horizon 20; IPOPT (interpreted, slow at 20) with horizon 10 and the paper's lam = 80
    c = Constraints(u_min=0.0, u_max=10.0, du_max=1.0, y_min=0.0, y_max=400.0, soft_output=soft)
    kw = {"horizon": 20} if solver == "rti" else {"horizon": 10, "lam": 80.0}
    ctl = _nmpc(model, constraints=c, solver=solver, **kw)
    tr, _ = _loop(ctl, 0.3, 480.0, 0.8)
    y = np.asarray(tr.y)
    assert y.max() <= 400.5
    assert y[-10:].min() > 398.0  # it did approach the limit: the limit, not the model, stopped it
    assert ctl.counters.failures == 0


@pytest.mark.parametrize("solver", ["rti", "ipopt"])
def test_a_start_past_a_hard_stroke_limit_is_relaxed_not_held_and_returns_inside(model, solver):
    # from 410 mm with a hard limit at 400 mm no plan meets the limit at the first nodes: the
    # hard problem is infeasible, the move comes from the minimum-violation problem (counted
    # as relaxed, not as a failure or a hold) and the piston comes back inside
    c = Constraints(u_min=0.0, u_max=10.0, du_max=1.0, y_min=0.0, y_max=400.0, soft_output=False)
    ctl = _nmpc(model, horizon=10, constraints=c, solver=solver)
    tr, _ = _loop(ctl, 0.41, 480.0, 0.15)
    y = np.asarray(tr.y)
    assert y[0] > 409.0 and y[-5:].max() <= 400.5          # back inside within 0.1 s
    assert ctl.counters.relaxed >= 1
    assert ctl.counters.failures == 0 and ctl.counters.holds == 0
    # the runners' counts (mpc.protocol.CountsFallbacks): the plan predicted the start's excursion
    assert ctl.relaxed_count == ctl.counters.relaxed and ctl.fallback_count == 0
    assert 5.0 < ctl.relaxed_excursion_max < 100.0
    ctl.reset()
    assert ctl.relaxed_count == 0 and ctl.relaxed_excursion_max == 0.0


def test_a_downward_step_runs_on_u_min_and_never_below_it(model):
    c = Constraints(u_min=3.5, u_max=10.0, du_max=1.0, y_min=0.0, y_max=500.0)
    ctl = _nmpc(model, horizon=10, constraints=c, solver="rti")
    tr, _ = _loop(ctl, 0.3, 150.0, 0.8)
    u = np.asarray(tr.u)
    assert u.min() >= 3.5 - 1e-9
    assert np.sum(np.abs(u - 3.5) < 1e-6) >= 10  # the limit was active for a while
    assert abs(150.0 - tr.y[-1]) < 3.0
    assert ctl.counters.failures == 0


@pytest.mark.parametrize("solver, options, match", [
    ("rti-sqp", {"max_iterr": 3}, r"^solver_options: unknown option 'max_iterr' \(did you mean 'max_iter'\?\)"),
    ("rti-sqp", {"max_iter": "x"}, r"^solver_options: option 'max_iter' has the wrong type"),
    ("rti", {"max_iterr": 3}, r"^solver_options: unknown option 'max_iterr' .*\(options of the condensed QP's "
                              r"solver, CasADi's 'daqp' conic plugin\)"),
])
def test_a_solver_options_typo_is_a_named_error_not_a_casadi_traceback(model, solver, options, match):
    with pytest.raises(MPCValueError, match=match):
        _nmpc(model, horizon=2, solver=solver, solver_options=options)


def _fake_compiler(tmp_path, body):
    fake = tmp_path / "fake-gcc"
    fake.write_text(f"#!/bin/sh\n{body}\n")
    fake.chmod(0o755)
    return str(fake)


def test_an_interrupted_jit_build_is_an_interrupt_not_a_compiler_failure(model, tmp_path, monkeypatch):
    from mpc.nmpc import NMPCCompileError, nmpc

    cache = tmp_path / "cache"
    # Ctrl-C hits gcc: a compiler that dies of SIGINT whatever disposition it inherited (a shell
    # started in the background inherits SIGINT ignored and cannot restore it)
    fake = tmp_path / "interrupted-gcc"
    fake.write_text(f"#!{sys.executable}\nimport os, signal\nsignal.signal(signal.SIGINT, signal.SIG_DFL)\n"
                    "os.kill(os.getpid(), signal.SIGINT)\n")
    fake.chmod(0o755)
    monkeypatch.setattr(nmpc, "COMPILER", str(fake))
    with pytest.raises(KeyboardInterrupt, match="JIT build of the NMPC was interrupted"):
        _nmpc(model, horizon=2, solver="rti", jit=True, cache_dir=cache)
    monkeypatch.setattr(nmpc, "COMPILER", _fake_compiler(tmp_path, "exit 1"))          # gcc fails
    with pytest.raises(NMPCCompileError, match="failed"):
        _nmpc(model, horizon=2, solver="rti", jit=True, cache_dir=cache)
    monkeypatch.setattr(nmpc, "COMPILER", _fake_compiler(tmp_path, "exit 0"))          # gcc writes nothing
    with pytest.raises(NMPCCompileError, match="wrote no library"):
        _nmpc(model, horizon=2, solver="rti", jit=True, cache_dir=cache)
    assert not [f for f in cache.iterdir() if f.suffix == ".so"]     # nothing half-built left behind


@pytest.mark.parametrize("x0, target", [(0.10, 250.0), (0.30, 150.0)], ids=["up", "down"])
@pytest.mark.parametrize("feedback", ["state", "ekf"])
def test_a_150_mm_move_from_rest_settles_within_1_mm_within_1_5_s(model, feedback, x0, target):
    # the default weights (lam = 3): with the paper's lam = 80 the optimum overshoots and the
    # bench's stiction holds the piston there (docs/nmpc.md)
    cyl = PneumaticCylinder(PARAMS, x0=x0)
    ctl = _nmpc(model, constraints=STEP_LIMITS, estimator=StateFeedback(cyl) if feedback == "state" else "ekf")
    assert ctl.horizon == 20 and ctl.lam == 3.0 and repr(ctl) == f"NMPC(rti, {'state feedback' if feedback == 'state' else 'EKF'})"
    tr = run_closed_loop(ctl, cyl, target, Ts=0.01, duration=2.0)
    e = np.abs(target - np.asarray(tr.y))
    t = np.asarray(tr.t)
    assert e[0] > 149.0
    assert np.max(e[t >= 1.5 - 1e-9]) < 1.0
    assert ctl.counters.failures == 0 and ctl.counters.holds == 0


@pytest.mark.parametrize("kwargs, block", [
    ({}, 2),
    ({"horizon": 5}, 1),
    ({"solver": "ipopt"}, 1),
    ({"constraints": Constraints(u_min=0.0, u_max=10.0, du_max=0.5, y_min=0.0, y_max=500.0,
                                 soft_output=False)}, 1),
    ({"block": 4}, 4),
], ids=["rti-soft", "odd-horizon", "ipopt", "hard-stroke", "given"])
def test_move_blocking_defaults_to_two_samples_for_the_rti_with_soft_limits(model, kwargs, block):
    ctl = _nmpc(model, **kwargs)
    assert ctl.block == block and ctl._ocp.nodes == ctl.horizon // block
    u = ctl.step_state(PneumaticCylinder(PARAMS, x0=0.2).state, 230.0)
    # the plan has one command per sample, held over each interval
    plan = ctl.plan
    assert plan.shape == (ctl.horizon,) and math.isfinite(u)
    np.testing.assert_array_equal(plan.reshape(-1, block), np.repeat(plan[::block], block).reshape(-1, block))
