"""The one-axis NMPC's condensed real-time iteration (``mpc.nmpc.condensed_rti``, its default)
against two independent answers: CasADi's ``sqpmethod`` taking the same Gauss-Newton step on
the uncondensed QP, and IPOPT solving the NLP to convergence at a fixed point; the hard limits
on fuzzed references and starts; the old module path.

Every controller is built with ``jit=False`` (the JIT compiles for a minute)."""

import dataclasses
import warnings

import casadi as ca
import numpy as np
import pytest

from plant import CylinderParams, PneumaticCylinder

from mpc import Constraints, paper_reference, run_closed_loop
from mpc.errors import MPCValueError
from mpc.nmpc import NonlinearMPC, SmoothCylinderModel, StateFeedback
from mpc.nmpc import condensed_rti
from mpc.nmpc.condensed_rti import CondensedRTI, linearisation
from mpc.nmpc.ocp import gauss_newton_hessian

PARAMS = CylinderParams()
LIMITS = Constraints(u_min=1.0, u_max=9.0, du_max=0.4, y_min=20.0, y_max=300.0)
"""Tight enough that the slew and stroke limits are active on far setpoints."""


@pytest.fixture(scope="module")
def model():
    return SmoothCylinderModel(PARAMS)


@pytest.fixture(scope="module")
def ctl(model):
    return NonlinearMPC(PARAMS, horizon=8, constraints=LIMITS, model=model, estimator=None, jit=False)


@pytest.fixture(scope="module")
def sqp(ctl):
    """``sqpmethod``'s one Gauss-Newton step on the same OCP, qpOASES on the sparse QP."""
    return ctl._make_solver(ca, ctl._ocp, "rti-sqp", "gauss-newton", 1, None, "qpoases", {})


def _args(ctl, state, w):
    """The solver's arguments at the controller's next guess (the cold start solved first)."""
    z0 = ctl.model.to_scaled(np.asarray(state, dtype=float))
    x0, _, _ = ctl._initial_guess(z0)
    p = np.concatenate([z0, [ctl.u_prev], np.full(ctl.horizon, w), [0.0]])
    o = ctl._ocp
    return {"x0": x0, "p": p, "lbx": o.lbx, "ubx": o.ubx, "lbg": o.lbg, "ubg": o.ubg}


def _same_step(mine, ref, tol_x=1e-6, tol_lam=1e-5):
    xr, lg, lx = (np.asarray(ref[k]).ravel() for k in ("x", "lam_g", "lam_x"))
    scale = max(1.0, np.max(np.abs(lg)))
    assert np.max(np.abs(mine["x"] - xr)) < tol_x * max(1.0, np.max(np.abs(xr)))
    assert np.max(np.abs(mine["lam_g"] - lg)) < tol_lam * scale
    assert np.max(np.abs(mine["lam_x"] - lx)) < tol_lam * scale
    assert float(mine["f"]) == pytest.approx(float(ref["f"]), rel=1e-6, abs=1e-8)


def _moving_starts(rng, n):
    """Plant states after a few random commands: moving, pressures off neutral."""
    for _ in range(n):
        cyl = PneumaticCylinder(PARAMS, x0=rng.uniform(0.05, 0.45))
        for _ in range(8):
            cyl.step(5.0 + rng.uniform(-2.0, 2.0), 0.01)
        yield cyl.state


@pytest.mark.parametrize("far", [False, True], ids=["near", "far: limits active"])
def test_the_condensed_step_is_sqpmethods_gauss_newton_step(ctl, sqp, far):
    assert isinstance(ctl._nlp_solver, CondensedRTI) and ctl.solver == "rti"
    rng = np.random.default_rng(21 if far else 22)
    o, active = ctl._ocp, 0
    for state in _moving_starts(rng, 3):
        ctl.reset(float(rng.uniform(3.0, 7.0)))
        w = rng.uniform(-100.0, 600.0) if far else 1e3 * state[0] + rng.uniform(-5.0, 5.0)
        ctl.step_state(state, w)                 # the cold start: a converged warm start
        args = _args(ctl, state, w)
        mine, ref = ctl._nlp_solver(**args), sqp(**args)
        assert ctl._nlp_solver.stats()["success"] and not ctl._nlp_solver.stats()["uncondensed"]
        _same_step(mine, ref)
        lg, lx = np.asarray(ref["lam_g"]).ravel(), np.asarray(ref["lam_x"]).ravel()
        active += int(np.sum(np.abs(lg[o.nZ:]) > 1e-8) + np.sum(np.abs(lx[o.iU]) > 1e-8))
    if far:
        assert active > 0          # rows and bounds at their limits: the multipliers were exercised


def test_a_step_that_leaves_the_states_box_is_solved_again_with_its_rows(ctl, sqp):
    # the velocities' box narrowed below the speed the step would reach: the step without the
    # box's rows leaves it, and the one with them is sqpmethod's
    rng = np.random.default_rng(4)
    state = next(_moving_starts(rng, 1))
    ctl.reset()
    w = 1e3 * state[0] + 40.0
    ctl.step_state(state, w)
    args = _args(ctl, state, w)
    free = ctl._nlp_solver(**args)
    assert not ctl._nlp_solver.stats()["box_rows"]
    v = np.arange(4 + 1, ctl._ocp.nZ, 4)                        # the velocities of nodes 1..M
    peak = np.max(np.abs(free["x"][v]))
    lbx, ubx = args["lbx"].copy(), args["ubx"].copy()
    lbx[v], ubx[v] = -0.9 * peak, 0.9 * peak
    args.update(lbx=lbx, ubx=ubx, x0=np.clip(args["x0"], lbx, ubx))
    mine, ref = ctl._nlp_solver(**args), sqp(**args)
    assert ctl._nlp_solver.stats()["box_rows"]
    _same_step(mine, ref)
    assert np.max(np.abs(np.asarray(ref["lam_x"]).ravel()[v])) > 1e-8     # the box was active


def test_along_the_paper_reference_every_step_is_sqpmethods_the_ill_conditioned_uncondensed(model):
    # from rest, the steep smooth friction at v = 0 makes the linearised RK4 explosive: the
    # condensed Hessian's diagonal spans many decades and those steps go to the uncondensed QP
    ctl = NonlinearMPC(PARAMS, horizon=20, model=model, jit=False)
    sqp = ctl._make_solver(ca, ctl._ocp, "rti-sqp", "gauss-newton", 1, None, "qpoases", {})
    seen = {"steps": 0, "uncondensed": 0}
    call = ctl._call

    def compare(nlp, x0, p, lam_g0, lam_x0, ocp=None):
        sol, stats = call(nlp, x0, p, lam_g0, lam_x0, ocp)
        if nlp is ctl._nlp_solver:
            o = ctl._ocp
            ref = sqp(x0=x0, p=p, lbx=o.lbx, ubx=o.ubx, lbg=o.lbg, ubg=o.ubg)
            dx, dr = sol["x"] - x0, np.asarray(ref["x"]).ravel() - x0
            # the commands' step: sqpmethod's (qpOASES on the sparse QP) within 1e-6 V
            assert np.max(np.abs(dx[o.iU] - dr[o.iU])) < 1e-6
            seen["steps"] += 1
            seen["uncondensed"] += int(stats["uncondensed"])
        return sol, stats

    ctl._call = compare
    cyl = PneumaticCylinder(PARAMS, x0=0.1)
    ctl.estimator = StateFeedback(cyl)
    run_closed_loop(ctl, cyl, paper_reference(), Ts=0.01, duration=1.5, preview=True)
    assert seen["steps"] > 100 and ctl.counters.failures == 0
    assert 0 < seen["uncondensed"] < seen["steps"] // 4     # taken, and only where needed


def test_a_qp_the_linearisation_cannot_meet_fails_and_the_rescue_brakes(model):
    # hard stroke limit at 400 mm, the piston rising fast towards it: the QP of this iterate has
    # no solution (the linearised braking cannot keep every node below 400 mm); the step fails
    # (sqpmethod would take its QP solver's unsolved answer) and the NMPC's minimum-violation
    # rescue, the condensed step of the softened problem, brakes at the slew limit
    c = Constraints(u_min=0.0, u_max=10.0, du_max=1.0, y_min=0.0, y_max=400.0, soft_output=False)
    ctl = NonlinearMPC(PARAMS, horizon=20, constraints=c, model=model, estimator=None, jit=False)
    cyl = PneumaticCylinder(PARAMS, x0=0.3)
    for _ in range(11):
        cyl.step(ctl.step_state(cyl.state, 480.0), 0.01)
    assert 360.0 < 1e3 * cyl.state[0] < 400.0 and cyl.state[1] > 0.5       # near the limit, fast
    z0 = ctl.model.to_scaled(cyl.state)
    x0, _, _ = ctl._initial_guess(z0)
    ctl._phase = (ctl._phase - 1) % ctl.block                             # the guess is taken again below
    p = np.concatenate([z0, [ctl.u_prev], np.full(20, 480.0), [0.0]])
    o = ctl._ocp
    ctl._nlp_solver(x0=x0, p=p, lbx=o.lbx, ubx=o.ubx, lbg=o.lbg, ubg=o.ubg)
    assert not ctl._nlp_solver.stats()["success"]
    u_prev = ctl.u_prev
    u = ctl.step_state(cyl.state, 480.0)
    assert ctl.counters.relaxed == 1 and ctl.counters.failures == 0
    assert u == pytest.approx(u_prev - c.du_max)                          # it brakes as hard as allowed


@pytest.mark.parametrize("w, u0", [(130.0, 5.0), (400.0, 5.0)], ids=["free", "slew and stroke limits active"])
def test_repeated_condensed_steps_at_a_fixed_point_converge_to_ipopts_optimum(model, ctl, w, u0):
    # the NLP solved to convergence by IPOPT (exact Hessian, tight tolerances) is the independent
    # answer; the real-time iteration's steps from one state and setpoint converge to it
    tight = {"ipopt.tol": 1e-10, "ipopt.acceptable_tol": 1e-10, "ipopt.constr_viol_tol": 1e-10}
    ip = NonlinearMPC(PARAMS, horizon=8, constraints=LIMITS, model=model, estimator=None, jit=False,
                      solver="ipopt", block=ctl.block, max_iter=500, solver_options=tight)
    state = PneumaticCylinder(PARAMS, x0=0.12).state
    ctl.reset(u0)
    ctl.step_state(state, w)
    args = _args(ctl, state, w)
    ref = ip._nlp_solver(**args)
    assert ip._nlp_solver.stats()["return_status"] == "Solve_Succeeded"
    x = args["x0"]
    for _ in range(60):
        x = ctl._nlp_solver(**dict(args, x0=x))["x"]
    last = ctl._nlp_solver(**dict(args, x0=x))
    o, xr = ctl._ocp, np.asarray(ref["x"]).ravel()
    assert np.max(np.abs(last["x"] - x)) < 1e-7                       # a fixed point of the iteration
    assert np.max(np.abs(x[o.iU] - xr[o.iU])) < 1e-4                  # IPOPT's commands, V
    assert float(last["f"]) == pytest.approx(float(ref["f"]), rel=1e-6)
    if w > 300.0:
        assert np.any(np.abs(np.diff(np.concatenate([[u0], x[o.iU]]))) > LIMITS.du_max - 1e-6)


def test_every_hard_limit_holds_on_fuzzed_references_and_starts(model):
    c = Constraints(u_min=1.5, u_max=8.5, du_max=0.3, y_min=10.0, y_max=490.0)
    ctl = NonlinearMPC(PARAMS, horizon=10, constraints=c, model=model, estimator=None, jit=False)
    rng = np.random.default_rng(12)
    hits = 0
    for state in _moving_starts(rng, 5):
        ctl.reset(float(np.clip(5.0 + rng.uniform(-2.0, 2.0), c.u_min, c.u_max)))
        cyl = PneumaticCylinder(PARAMS, x0=state[0])
        w0, vel = rng.uniform(-200.0, 700.0), rng.uniform(-300.0, 300.0)
        u_prev = ctl.u_prev
        for k in range(6):
            u = ctl.step_state(cyl.state, w0 + vel * 0.01 * np.arange(k + 1, k + 11))
            assert np.isfinite(u) and c.u_min - 1e-9 <= u <= c.u_max + 1e-9
            assert abs(u - u_prev) <= c.du_max + 1e-9
            hits += int(np.isclose(abs(u - u_prev), c.du_max))
            cyl.step(u, 0.01)
            u_prev = u
    assert hits > 0                 # the slew limit was reached: the fuzz was not idle
    assert ctl.counters.holds == 0


def test_the_old_path_rti_sqp_is_an_option_and_a_wrong_one_a_named_error(model):
    old = NonlinearMPC(PARAMS, horizon=4, model=model, estimator=None, jit=False, solver="rti-sqp")
    assert old.solver == "rti-sqp" and old._qpsol == "proxqp" and old.block == 2
    assert not isinstance(old._nlp_solver, CondensedRTI)
    assert old.step_state(PneumaticCylinder(PARAMS, x0=0.2).state, 230.0) > 5.0 and old.last_record.success
    with pytest.raises(MPCValueError, match=r"^solver must be one of \('rti', 'rti-sqp', 'ipopt'\)"):
        NonlinearMPC(PARAMS, horizon=4, model=model, jit=False, solver="condensed")


def test_the_condensing_refuses_an_ocp_without_the_shooting_layout(ctl):
    ocp = ctl._ocp
    hess = gauss_newton_hessian(ca, ocp, 1e-3, upper=False)
    shifted = dataclasses.replace(ocp, nZ=ocp.nZ - 4)          # the equality rows miscounted
    with pytest.raises(ValueError, match="multiple shooting"):
        CondensedRTI(ca, shifted, linearisation(ca, ocp), hess, "daqp", {}, 1e-3)


def test_the_constant_hessian_is_evaluated_once(ctl):
    rti = ctl._nlp_solver
    assert rti._hess is None and rti._hess_fixed.shape == (ctl._ocp.lbx.size,) * 2


def test_the_gantry_module_path_is_an_alias_of_the_shared_one():
    import sys

    sys.modules.pop("mpc.nmpc.gantry_rti", None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        from mpc.nmpc.gantry_rti import CondensedRTI as Old
    assert Old is condensed_rti.CondensedRTI
    assert any("mpc.nmpc.gantry_rti moved to mpc.nmpc.condensed_rti" in str(w.message) for w in caught)
