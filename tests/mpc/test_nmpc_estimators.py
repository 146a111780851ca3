"""NonlinearMPC with its estimator as a peer: ``step(y, w)`` against the state-vector API it
is built on, the EKF's sampling period from the controller, the deprecated adapters."""

import warnings

import numpy as np
import pytest

from plant import CylinderParams, PneumaticCylinder

from mpc import Constraints, run_closed_loop
from mpc.errors import MPCTypeError, MPCValueError
from mpc.nmpc import (EKFEstimator, EstimatedStateNMPC, ExtendedKalmanFilter, NonlinearMPC, SmoothCylinderModel,
                      StateFeedback, StateFeedbackNMPC)

PARAMS = CylinderParams()


@pytest.fixture(scope="module")
def model():
    return SmoothCylinderModel(PARAMS)


def _nmpc(model, **kw):
    kw.setdefault("jit", False)
    kw.setdefault("horizon", 6)
    return NonlinearMPC(PARAMS, model=model, **kw)


def test_step_with_state_feedback_is_step_state_on_the_plants_state(model):
    cyl, twin = PneumaticCylinder(PARAMS, x0=0.2), PneumaticCylinder(PARAMS, x0=0.2)
    ctl, ref = _nmpc(model, estimator=StateFeedback(cyl)), _nmpc(model, estimator=None)
    y = cyl.step(5.0, 0.01)
    twin.step(5.0, 0.01)
    for _ in range(6):
        u = ctl.step(y, 240.0)
        assert u == ref.step_state(twin.state, 240.0)
        y = cyl.step(u, 0.01)
        twin.step(u, 0.01)
    assert ctl.u_prev == ref.u_prev and ctl.counters == ref.counters


def test_step_with_the_ekf_is_the_filters_estimate_fed_to_step_state(model):
    # the old EstimatedStateNMPC by hand: update without prediction first, then with the
    # command in force over the last sample (set_applied's when the plant had another one)
    cyl = PneumaticCylinder(PARAMS, x0=0.2)
    ctl, ref = _nmpc(model), _nmpc(model, estimator=None)
    assert isinstance(ctl.estimator, EKFEstimator) and ctl.estimator.ekf.Ts == ctl.Ts
    ekf = ExtendedKalmanFilter(PARAMS, 0.01, model=model)
    y, u_applied = cyl.step(5.0, 0.01), None
    for k in range(6):
        u = ctl.step(y, 235.0)
        assert u == ref.step_state(ekf.update(y, u_applied), 235.0)
        if k == 2:            # the link lost the command: the plant kept the old one
            ctl.set_applied(5.0)
            ref.set_applied(5.0)
        u_applied = ctl.u_prev
        y = cyl.step(u_applied, 0.01)
    np.testing.assert_array_equal(ctl.estimator.estimates[-1], ekf.state)
    ctl.reset()
    assert ctl.estimator.ekf.n_updates == 0 and ctl.estimator.estimates == [] and ctl.u_prev == 5.0


def test_a_guards_stand_in_only_predicts_the_ekf(model):
    ctl = _nmpc(model)
    ctl.step(200.0, 210.0)
    ctl.note_bad_sample()
    ctl.step(200.0, 210.0)
    assert ctl.estimator.rejected == 1 and ctl.estimator.ekf.n_updates == 1


def test_the_state_vector_call_of_the_earlier_api_warns_and_answers_as_step_state(model):
    state = PneumaticCylinder(PARAMS, x0=0.2).state
    ctl, ref = _nmpc(model), _nmpc(model, estimator=None)
    with pytest.warns(DeprecationWarning, match=r"step_state\(state, w\)"):
        u = ctl.step(state, 230.0)
    assert u == ref.step_state(state, 230.0)
    assert ctl.estimator.ekf.n_updates == 0               # the estimator was not consulted
    with pytest.warns(DeprecationWarning):
        ctl.step(list(state), 230.0, disturbance=10.0)


@pytest.mark.parametrize("call, exc, match", [
    (lambda c: c.step(200.0, 210.0, disturbance=1.0), MPCValueError, r"^disturbance is given by the estimator"),
    (lambda c: c.step(np.float64(200.0), [1.0, 2.0]), MPCValueError, r"^w must be a scalar or have length"),
    (lambda c: c.step("200", 210.0), MPCTypeError, r"^y must be the measured position in mm"),
    (lambda c: c.step(None, 210.0), MPCTypeError, r"^y must be the measured position in mm"),
])
def test_bad_calls_of_step_leave_the_estimator_untouched(model, call, exc, match):
    ctl = _nmpc(model)
    with pytest.raises(exc, match=match):
        call(ctl)
    assert ctl.estimator.ekf.n_updates == 0 and ctl.counters.steps == 0


def test_without_an_estimator_a_measurement_is_refused_with_the_way_out(model):
    ctl = _nmpc(model, estimator=None)
    with pytest.raises(MPCValueError, match=r"^step\(y, w\) with a measured position needs an estimator"):
        ctl.step(200.0, 210.0)
    with pytest.raises(MPCTypeError, match=r"^estimator must be 'ekf', an ExtendedKalmanFilter"):
        _nmpc(model, estimator="kalman")


def test_the_ekf_takes_the_controllers_sampling_period(model):
    ekf = ExtendedKalmanFilter(PARAMS, model=model)
    assert ekf.Ts == 0.01                                  # alone: the default period
    ctl = _nmpc(model, Ts=0.02, estimator=ekf)
    assert ekf.Ts == 0.02 and ctl.estimator.ekf is ekf
    # the same prediction as a filter built at 0.02 s
    ref = ExtendedKalmanFilter(PARAMS, 0.02, model=model)
    for f in (ekf, ref):
        f.update(200.0)
        f.update(200.5, 7.0)
    np.testing.assert_allclose(ekf.state, ref.state, rtol=1e-12)
    mine = ExtendedKalmanFilter(PARAMS, 0.02, model=model)
    with pytest.raises(MPCValueError, match=r"^ExtendedKalmanFilter Ts = 0.02 s differs from NonlinearMPC "
                                            r"Ts = 0.01 s"):
        _nmpc(model, estimator=mine)
    assert mine.Ts == 0.02                                 # unchanged
    ctl = _nmpc(model)
    with pytest.raises(MPCValueError, match=r"^ExtendedKalmanFilter Ts = 0.02 s differs"):
        ctl.estimator = mine
    assert isinstance(ctl.estimator, EKFEstimator) and ctl.estimator.ekf is not mine     # kept its own
    ctl.estimator = None
    ctl.estimator = "ekf"                                  # the default, built again
    assert isinstance(ctl.estimator, EKFEstimator) and ctl.estimator.ekf.Ts == 0.01
    cyl = PneumaticCylinder(PARAMS, x0=0.2)
    filt = ExtendedKalmanFilter(PARAMS, 0.02, model=model, disturbance_std=5.0)
    with pytest.raises(MPCValueError, match=r"^ExtendedKalmanFilter Ts = 0.02 s differs from NonlinearMPC"):
        _nmpc(model, estimator=StateFeedback(cyl, filt))


def test_u_min_u_max_are_the_shorthand_of_a_command_range(model):
    short = _nmpc(model, u_min=1.0, u_max=9.0)
    assert short.constraints == Constraints(u_min=1.0, u_max=9.0) and short.u0 == 5.0
    c = Constraints(u_min=0.0, u_max=10.0, du_max=0.5)
    assert _nmpc(model, u_min=0.0, u_max=10.0, constraints=c).constraints == c      # agreeing: the same
    with pytest.raises(MPCValueError, match=r"^u_min = 1.0 disagrees with constraints.u_min = 0.0"):
        _nmpc(model, u_min=1.0, u_max=10.0, constraints=c)
    with pytest.raises(MPCValueError, match=r"^constraints must have a finite command range"):
        _nmpc(model, u_min=1.0)
    # the one u0 default: neutral when the range holds it, else the range's middle
    assert _nmpc(model, u_min=6.0, u_max=10.0).u0 == 8.0


def test_the_deprecated_adapters_warn_and_build_the_nmpc_with_its_estimator(model):
    cyl = PneumaticCylinder(PARAMS, x0=0.2)
    ctl = _nmpc(model)
    with pytest.warns(DeprecationWarning, match=r"^StateFeedbackNMPC is deprecated"):
        out = StateFeedbackNMPC(ctl, cyl)
    assert out is ctl and isinstance(ctl.estimator, StateFeedback) and ctl.estimator.plant is cyl
    ekf = ExtendedKalmanFilter(PARAMS, 0.01, model=model)
    with pytest.warns(DeprecationWarning, match=r"^EstimatedStateNMPC is deprecated"):
        out = EstimatedStateNMPC(ctl, ekf)
    assert out is ctl and ctl.estimator.ekf is ekf
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        with pytest.raises(MPCTypeError, match=r"^nmpc must be a NonlinearMPC"):
            StateFeedbackNMPC(object(), cyl)
    # the same loop as the new spelling
    with pytest.warns(DeprecationWarning):
        old = StateFeedbackNMPC(_nmpc(model), cyl)
    a = run_closed_loop(old, cyl, 230.0, Ts=0.01, duration=0.1)
    cyl2 = PneumaticCylinder(PARAMS, x0=0.2)
    b = run_closed_loop(_nmpc(model, estimator=StateFeedback(cyl2)), cyl2, 230.0, Ts=0.01, duration=0.1)
    np.testing.assert_array_equal(a.u, b.u)


def test_the_nmpc_is_a_controller_of_the_project_protocols(model):
    from mpc import Controller, make_controller
    from mpc.protocol import CountsFallbacks, JudgesMeasurements, NotesBadSamples, Previews

    ctl = _nmpc(model)
    for proto in (Controller, CountsFallbacks, JudgesMeasurements, NotesBadSamples, Previews):
        assert isinstance(ctl, proto), proto.__name__
    assert ctl.Ts == 0.01 and ctl.u_prev == 5.0 and ctl.p == ctl.horizon
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)        # the preset uses no deprecated name
        preset = make_controller("nmpc", Ts=0.01)
    assert isinstance(preset, NonlinearMPC) and isinstance(preset, Controller)
    assert isinstance(preset.estimator, EKFEstimator) and preset.estimator.ekf.Ts == preset.Ts


def test_reset_refuses_a_u0_outside_the_range_and_keeps_the_old_one(model):
    ctl = _nmpc(model, u0=6.0)
    with pytest.raises(MPCValueError, match=r"^u0 must lie in \[u_min, u_max\] = \[0.0, 10.0\], got 11.0"):
        ctl.reset(u0=11.0)
    assert ctl.u0 == 6.0 and ctl.u_prev == 6.0
