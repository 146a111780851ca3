"""ExtendedKalmanFilter: convergence on the simulator from a wrong guess, bad arguments."""

import re

import numpy as np
import pytest

from plant import CylinderParams, PneumaticCylinder

from mpc.errors import MPCTypeError, MPCValueError
from mpc.nmpc import ExtendedKalmanFilter, SmoothCylinderModel

PARAMS = CylinderParams()
TS = 0.01


@pytest.fixture(scope="module")
def model():
    return SmoothCylinderModel(PARAMS)


def _commands(n):
    t = np.arange(n) * TS
    return 5.0 + 1.5 * np.sin(2 * np.pi * 1.5 * t)  # moves the piston back and forth


def _run(ekf, cyl, us):
    est, true = [], []
    y, u_prev = cyl.state[0] * 1000.0, None
    for u in us:
        est.append(ekf.update(y, u_prev))
        true.append(cyl.state)
        y = cyl.step(u, TS)
        u_prev = u
    return np.array(est), np.array(true)


def test_ekf_converges_from_wrong_pressures_and_position(model):
    cyl = PneumaticCylinder(PARAMS, x0=0.2)
    s0 = cyl.state
    # pressures 1.8 bar low, position 15 mm off, velocity unknown
    guess = (s0[0] + 0.015, 0.0, 2.5e5, 2.5e5)
    ekf = ExtendedKalmanFilter(PARAMS, TS, x0_guess=guess, model=model)
    est, true = _run(ekf, cyl, _commands(100))
    err = est - true
    assert abs(err[0, 2]) > 1.5e5  # the start really is wrong
    late = slice(30, None)          # after 0.3 s
    assert np.max(np.abs(err[late, 0])) < 0.5e-3     # m
    assert np.max(np.abs(err[late, 1])) < 0.05       # m/s
    assert np.max(np.abs(err[late, 2:])) < 0.15e5    # Pa (0.15 bar; stiction phases)
    assert np.median(np.abs(err[late, 2:])) < 0.02e5  # Pa
    # the measurement update is what fixes the position: the open-loop model keeps the
    # 15 mm offset it started with
    open_loop = model.simulate(guess, _commands(100)[:-1], TS)
    assert np.abs(open_loop[-1, 0] - true[-1, 0]) > 5e-3
    assert np.all(np.isfinite(ekf.covariance)) and np.all(np.linalg.eigvalsh(ekf.covariance) > 0)


def test_ekf_without_guess_starts_at_the_first_measurement(model):
    cyl = PneumaticCylinder(PARAMS, x0=0.3)
    ekf = ExtendedKalmanFilter(PARAMS, TS, model=model)
    assert np.all(np.isnan(ekf.state))
    est = ekf.update(300.0)
    assert abs(est[0] - 0.3) < 1e-4 and abs(est[2] - cyl.neutral_pressure) < 1.0
    ekf.reset()
    assert ekf.n_updates == 0 and np.all(np.isnan(ekf.state))


@pytest.mark.parametrize(
    "kwargs, exc, name",
    [
        ({"Ts": 0.0}, MPCValueError, "Ts"),
        ({"R": -1.0}, MPCValueError, "R"),
        ({"Q": [1.0, 2.0]}, MPCValueError, "Q"),
        ({"Q": -np.eye(4)}, MPCValueError, "Q"),
        ({"P0": "big"}, MPCValueError, "P0"),
        ({"x0_guess": (0.1, 0.0, 4e5)}, MPCValueError, "x0_guess"),
        ({"x0_guess": (0.1, 0.0, -4e5, 4e5)}, MPCValueError, "x0_guess"),
        ({"substeps": 0}, MPCValueError, "substeps"),
    ],
)
def test_bad_arguments_raise_named_errors(model, kwargs, exc, name):
    with pytest.raises((exc, MPCTypeError), match=rf"^{re.escape(name)} "):
        ExtendedKalmanFilter(PARAMS, **{"Ts": TS, "model": model, **kwargs})


def test_bad_update_leaves_the_estimate_unchanged(model):
    ekf = ExtendedKalmanFilter(PARAMS, TS, x0_guess=(0.2, 0.0, 4e5, 4e5), model=model)
    before = ekf.state.copy()
    with pytest.raises(MPCValueError, match=r"^y_mm "):
        ekf.update(float("nan"), 5.0)
    with pytest.raises(MPCTypeError, match=r"^u_applied "):
        ekf.update(200.0, "5 V")
    np.testing.assert_array_equal(ekf.state, before)
    assert ekf.n_updates == 0


def _disturbed_model_run(model, F_d, n, x0=0.2):
    # the smooth model itself pushed by a constant force F_d [N] is the "plant": the
    # filter's model is then exact up to the unknown F_d
    F = model.discretize(TS, disturbance=True)
    Pn = PneumaticCylinder(PARAMS).neutral_pressure
    z = model.to_scaled([x0, 0.0, Pn, Pn])
    states = []
    for u in _commands(n):
        states.append(model.from_scaled(z))
        z = np.asarray(F(z, u, F_d)).ravel()
    return np.array(states)


@pytest.mark.parametrize("full_state", [False, True], ids=["position", "full-state"])
def test_disturbance_state_converges_to_an_unknown_constant_force(model, full_state):
    us = _commands(150)
    true = _disturbed_model_run(model, 40.0, 150)
    ekf = ExtendedKalmanFilter(PARAMS, TS, model=model, disturbance_std=5.0)
    assert ekf.has_disturbance and ekf.disturbance == 0.0
    d = []
    for k in range(150):
        u_prev = None if k == 0 else float(us[k - 1])
        if full_state:
            ekf.update_state(true[k], u_prev)
        else:
            ekf.update(true[k, 0] * 1000.0, u_prev)
        d.append(ekf.disturbance)
    assert abs(d[0]) < 20.0                      # it starts from 0
    assert abs(np.mean(d[-50:]) - 40.0) < 5.0     # N, last 0.5 s
    assert ekf.covariance.shape == (5, 5)
    assert np.all(np.linalg.eigvalsh(ekf.covariance) > 0)


def test_filter_without_disturbance_state_reports_zero(model):
    ekf = ExtendedKalmanFilter(PARAMS, TS, model=model)
    ekf.update(200.0)
    assert not ekf.has_disturbance and ekf.disturbance == 0.0 and ekf.covariance.shape == (4, 4)
    with pytest.raises(MPCValueError, match=r"^disturbance_std "):
        ExtendedKalmanFilter(PARAMS, TS, model=model, disturbance_std=0.0)
    with pytest.raises(MPCValueError, match=r"^state "):
        ekf.update_state((0.1, 0.0, 4e5))
