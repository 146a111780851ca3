"""One way to build a controller (issue 26): the protocols, one Constraints for every
controller, one u0 default, friction stages that wrap any controller, self-tuning by
composition, the presets, and the deprecated forms that still work."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from identification import DeadBand
from mpc import (BENCH_CONSTRAINTS, DMC, NEUTRAL_COMMAND, PAPER_TUNING, PD, ClippedDMC, CompensatedController,
                 ConstrainedDMC, Constraints, Controller, DMCTuning, MPCTypeError, MPCValueError, Plant,
                 SelfTuningDMC, StepReference, StepResponse, StickSlipCompensation, make_controller,
                 run_closed_loop)
from mpc.protocol import TwoPhaseController
from plant import CylinderParams, PneumaticCylinder

BAND = DeadBand(lower=4.3, upper=5.8, neutral=5.0)


def integrating_model(gain=0.5, N=60, Ts=0.01, pole=0.8):
    """An integrator behind a first-order lag: ``y = gain·(1 − pole)/(1 − pole z⁻¹)/(1 − z⁻¹) u``."""
    return StepResponse.from_tf([gain * (1.0 - pole)], np.convolve([1.0, -pole], [1.0, -1.0]), N=N, Ts=Ts)


def _quiet(fn, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        return fn(*args, **kwargs)


CONTROLLERS = [
    lambda: DMC(integrating_model(), 20, 20, 80.0),
    lambda: DMC(integrating_model(), 20, 20, 80.0, constraints=Constraints(u_min=0.0, u_max=10.0, du_max=0.5)),
    lambda: ConstrainedDMC(integrating_model(), 20, 20, 80.0, constraints=BENCH_CONSTRAINTS),
    lambda: PD(kp=0.1),
    lambda: SelfTuningDMC(DMC(integrating_model(), 20, 20, 80.0, u_min=0.0, u_max=10.0)),
    lambda: StickSlipCompensation(BAND).wrap(DMC(integrating_model(), 20, 20, 80.0, u_min=0.0, u_max=10.0)),
    lambda: StickSlipCompensation(BAND).wrap(PD(kp=0.1)),
]


@pytest.mark.parametrize("build", CONTROLLERS)
def test_every_controller_satisfies_the_protocol_and_starts_at_the_one_default(build):
    ctl = build()
    assert isinstance(ctl, Controller)
    assert ctl.Ts == 0.01 and ctl.u_prev == NEUTRAL_COMMAND
    assert isinstance(ctl.constraints, Constraints)


def test_the_simulator_satisfies_the_plant_protocol_and_owns_its_period():
    cyl = PneumaticCylinder(CylinderParams(), Ts=0.02)
    assert isinstance(cyl, Plant) and cyl.Ts == 0.02
    other = PneumaticCylinder(CylinderParams())
    y_own = cyl.step(6.0)
    y_given = other.step(6.0, 0.02)
    assert y_own == y_given                     # step(u) holds for its own Ts
    with pytest.raises(ValueError, match="Ts"):
        PneumaticCylinder(CylinderParams(), Ts=0.0)


def test_a_runner_refuses_a_plant_of_another_period_naming_both():
    ctl = DMC(integrating_model(Ts=0.01), 20, 20, 80.0, u_min=0.0, u_max=10.0)
    plant = PneumaticCylinder(CylinderParams(), Ts=0.02)
    with pytest.raises(MPCValueError, match=r"plant\.Ts = 0\.02 s.*controller\.Ts = 0\.01 s"):
        run_closed_loop(ctl, plant, 100.0, duration=0.1)
    with pytest.raises(MPCValueError, match=r"controller\.Ts = 0\.01 s"):
        run_closed_loop(ctl, PneumaticCylinder(CylinderParams()), 100.0, Ts=0.02, duration=0.1)
    # the controller's period is the loop's: no Ts argument needed
    traj = run_closed_loop(ctl, PneumaticCylinder(CylinderParams(), Ts=0.01), 260.0, duration=0.2)
    assert traj.Ts == 0.01 and traj.t.size == 20


def test_u_min_u_max_are_a_shorthand_for_constraints_and_must_agree_with_them():
    a = DMC(integrating_model(), 20, 20, 80.0, u_min=0.0, u_max=10.0)
    b = DMC(integrating_model(), 20, 20, 80.0, constraints=Constraints(u_min=0.0, u_max=10.0))
    assert a.constraints == b.constraints
    for y, w in ((250.0, 300.0), (251.0, 300.0), (252.5, 240.0)):
        assert a.step(y, w) == b.step(y, w)
    with pytest.raises(MPCValueError, match="u_max = 8.0 disagrees with constraints.u_max = 10.0"):
        DMC(integrating_model(), 20, 20, 80.0, u_max=8.0, constraints=Constraints(u_min=0.0, u_max=10.0))
    with pytest.raises(MPCValueError, match="stroke limits"):
        DMC(integrating_model(), 20, 20, 80.0, constraints=BENCH_CONSTRAINTS)
    with pytest.raises(MPCTypeError, match="constraints must be a Constraints"):
        PD(kp=0.1, constraints={"u_max": 10.0})


def test_the_default_u0_is_neutral_or_the_middle_of_a_range_without_it():
    assert DMC(integrating_model(), 5, 5, 1.0).u_prev == 5.0
    assert DMC(integrating_model(), 5, 5, 1.0, u_min=-1.0, u_max=1.0).u_prev == 0.0
    assert PD(kp=0.1, u_min=6.0, u_max=10.0).u_prev == 8.0
    with pytest.raises(MPCValueError, match="u0 must lie"):
        DMC(integrating_model(), 5, 5, 1.0, u0=11.0, u_min=0.0, u_max=10.0)


def test_dmc_with_constraints_is_the_deprecated_clipped_dmc():
    c = Constraints(u_min=0.0, u_max=10.0, du_max=0.3, y_max=400.0)
    with pytest.warns(DeprecationWarning, match="ClippedDMC is deprecated"):
        old = ClippedDMC(integrating_model(), 15, 5, 10.0, c)
    new = DMC(integrating_model(), 15, 5, 10.0, constraints=Constraints(u_min=0.0, u_max=10.0, du_max=0.3))
    for y, w in ((100.0, 300.0), (101.0, 300.0), (104.0, 300.0), (110.0, 50.0)):
        u_old, u_new = old.step(y, w), new.step(y, w)
        assert u_old == u_new
    assert abs(new.u_prev - 5.0) <= 4 * 0.3 + 1e-12


def _bench_run(ctl, w=250.0, duration=3.0):
    return run_closed_loop(ctl, PneumaticCylinder(CylinderParams(), x0=0.2), w, duration=duration)


@pytest.mark.parametrize("kind", ["dmc", "cdmc", "pd"])
def test_the_wrapper_reproduces_the_deprecated_compensation_keyword_exactly(kind):
    comp = StickSlipCompensation(BAND, scale=0.5)
    sr = integrating_model(gain=2.5)

    def build(**kw):
        if kind == "dmc":
            return DMC(sr, 20, 20, 80.0, u_min=0.0, u_max=10.0, **kw)
        if kind == "cdmc":
            return ConstrainedDMC(sr, 20, 20, 80.0, BENCH_CONSTRAINTS, solver="daqp", **kw)
        return PD(kp=0.1, **kw)

    with pytest.warns(DeprecationWarning, match="compensation=c\\) is deprecated"):
        old = build(compensation=comp)
    new = comp.wrap(build())
    assert isinstance(old, CompensatedController) and isinstance(new, Controller)
    a, b = _bench_run(old), _bench_run(new)
    np.testing.assert_array_equal(a.u, b.u)
    np.testing.assert_array_equal(a.y, b.y)


def test_the_wrapper_takes_any_controller_and_keeps_its_hard_limits():
    comp = StickSlipCompensation(BAND, du_max=0.3)
    for inner in (PD(kp=0.2), DMC(integrating_model(gain=2.5), 20, 20, 80.0, u_min=1.0, u_max=9.0),
                  SelfTuningDMC(ConstrainedDMC(integrating_model(gain=2.5), 20, 20, 80.0, BENCH_CONSTRAINTS,
                                               solver="daqp"))):
        ctl = comp.wrap(inner)
        traj = _bench_run(ctl, w=StepReference([0.0, 1.0], [120.0, 330.0]), duration=2.0)
        lo, hi = inner.constraints.u_min, inner.constraints.u_max
        assert np.all(traj.u >= lo) and np.all(traj.u <= hi)
        steps = np.abs(np.diff(np.concatenate([[traj.u_init], traj.u])))
        assert steps.max() <= 0.3 + 1e-12
        # the wrapped controller's history holds the model command, the wrapper the applied one
        assert ctl.u_prev == traj.u[-1] and ctl.u_model == inner.u_prev


def test_a_two_phase_step_equals_propose_then_observe():
    a = ConstrainedDMC(integrating_model(), 20, 10, 5.0, BENCH_CONSTRAINTS, solver="daqp")
    b = ConstrainedDMC(integrating_model(), 20, 10, 5.0, BENCH_CONSTRAINTS, solver="daqp")
    assert isinstance(a, TwoPhaseController)
    for y, w in ((100.0, 300.0), (100.5, 300.0), (102.0, 300.0), (105.0, 20.0)):
        u = b.propose(y, w)
        b.observe(y, u)
        assert a.step(y, w) == u and b.u_prev == a.u_prev


def test_self_tuning_wraps_any_dmc_family_controller_with_its_margins():
    inner = ConstrainedDMC(integrating_model(), 20, 20, 80.0, BENCH_CONSTRAINTS, solver="daqp", y_margin=2.0)
    st = SelfTuningDMC(inner, window=50, check_every=10)
    assert st.controller is inner and st.constraints is BENCH_CONSTRAINTS and st.Ts == 0.01
    assert np.all(inner.qp.margins == 2.0)
    with pytest.raises(MPCValueError, match="belong to the controller's constructor"):
        SelfTuningDMC(inner, p=10)
    with pytest.raises(MPCTypeError, match="DMC-family"):
        SelfTuningDMC(PD(kp=0.1))
    with pytest.warns(DeprecationWarning, match="SelfTuningDMC\\(model, p, m, lam"):
        old = SelfTuningDMC(integrating_model(), 20, 20, 80.0, constraints=BENCH_CONSTRAINTS, solver="daqp")
    assert isinstance(old.controller, ConstrainedDMC)


def test_presets_build_the_papers_controllers_by_name():
    sr = integrating_model(gain=2.5)
    dmc = make_controller("dmc", sr)
    assert (dmc.p, dmc.m, dmc.lam) == (20, 20, 80.0) and (dmc.u_min, dmc.u_max) == (0.0, 10.0)
    cdmc = make_controller("cdmc", sr, solver="daqp", tuning=DMCTuning(p=15, m=5, lam=10.0))
    assert isinstance(cdmc, ConstrainedDMC) and cdmc.constraints == BENCH_CONSTRAINTS and cdmc.p == 15
    assert isinstance(make_controller("stdmc", sr, solver="daqp"), SelfTuningDMC)
    assert isinstance(make_controller("pd"), PD)
    assert PAPER_TUNING == DMCTuning(20, 20, 80.0)
    with pytest.raises(MPCValueError, match="name must be one of"):
        make_controller("lqr", sr)
    with pytest.raises(MPCValueError, match="needs a step-response model"):
        make_controller("cdmc")
    with pytest.raises(MPCValueError, match="m \\(control horizon\\)"):
        DMCTuning(p=5, m=6)


@pytest.mark.parametrize("old, new, name", [
    ("mpc.compensation", "mpc.friction.compensation", "StickSlipCompensation"),
    ("mpc.dmc", "mpc.controllers.dmc", "DMC"),
    ("mpc.constrained_dmc", "mpc.controllers.constrained_dmc", "ConstrainedDMC"),
    ("mpc.pd", "mpc.controllers.pd", "PD"),
    ("mpc.self_tuning", "mpc.controllers.self_tuning", "SelfTuningDMC"),
])
def test_the_old_module_paths_still_import_with_a_warning(old, new, name):
    import importlib
    import sys
    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=f"{old} moved to {new}"):
        mod = importlib.import_module(old)
    assert mod is importlib.import_module(new)          # the same module, so the same names
    assert getattr(mod, name) is getattr(importlib.import_module("mpc"), name)


def test_a_legacy_controller_and_plant_still_run_with_a_warning():
    class OnlyStep:
        def step(self, y, w):
            return 5.0 + 0.01 * (w - y)

    class OldPlant:
        def __init__(self):
            self.y = 0.0

        def step(self, u, Ts):
            self.y += (u - 5.0) * Ts
            return self.y

    with pytest.warns(DeprecationWarning):
        traj = run_closed_loop(OnlyStep(), OldPlant(), 1.0, Ts=0.01, duration=0.05)
    assert traj.t.size == 5 and math.isfinite(traj.y[-1])
