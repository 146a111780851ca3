"""The NMPC that knows the loop's actuation offset (``NonlinearMPC(actuation_offset=D)``): its
EKF predicts each sample with both commands, its OCP starts where its move acts (k·Ts + D)."""

from __future__ import annotations

import numpy as np
import pytest

from plant import CylinderParams, PneumaticCylinder

from mpc import run_closed_loop
from mpc.errors import MPCTypeError, MPCValueError
from mpc.nmpc import ExtendedKalmanFilter, NonlinearMPC, SmoothCylinderModel, StateFeedback

PARAMS = CylinderParams()
TS, D = 0.01, 0.005


@pytest.fixture(scope="module")
def model():
    return SmoothCylinderModel(PARAMS)


def _nmpc(model, **kw):
    kw.setdefault("jit", False)
    kw.setdefault("horizon", 6)
    return NonlinearMPC(PARAMS, model=model, **kw)


def _moving(model, offset):
    """An EKF that has followed a piston moving under 7 V for 20 samples."""
    ekf = ExtendedKalmanFilter(PARAMS, TS, model=model)
    ekf.bind_offset(offset)
    cyl = PneumaticCylinder(PARAMS, x0=0.1)
    y = cyl.step(5.0, TS)
    ekf.update(y)
    for _ in range(20):
        y = cyl.step(7.0, TS)
        ekf.update(y, 7.0, 7.0)
    return ekf


def test_the_split_prediction_is_the_plain_one_when_both_commands_agree_and_the_two_pieces_otherwise(model):
    split, plain = _moving(model, D), _moving(model, 0.0)
    np.testing.assert_allclose(split.state, plain.state, rtol=1e-6)   # u_before = u_applied: one sample (to RK4)
    z = split.predict(3.0, 7.0)
    # the independent answer: the smooth model integrated D under 7 V, then Ts - D under 3 V
    s0 = plain.state
    mid = model.discretize(D, 4)(model.to_scaled(s0), 7.0)
    end = model.from_scaled(np.asarray(model.discretize(TS - D, 4)(mid, 3.0)).ravel())
    np.testing.assert_allclose(z, end, rtol=1e-6)
    assert abs(plain.predict(3.0)[1] - z[1]) > 1e-3          # the unsplit prediction differs


def test_with_an_offset_the_ocp_starts_where_its_move_acts(model):
    s = PneumaticCylinder(PARAMS, x0=0.2).state
    late, now = _nmpc(model, estimator=None, actuation_offset=D), _nmpc(model, estimator=None)
    for ctl in (late, now):
        ctl.set_applied(6.5)
    ahead = model.from_scaled(np.asarray(model.discretize(D, 4, disturbance=True)(model.to_scaled(s), 6.5, 0.0)).ravel())
    assert late.step_state(s, 260.0) == now.step_state(ahead, 260.0)


def test_in_a_loop_with_the_offset_the_nmpc_that_knows_it_tracks_closer():
    model = SmoothCylinderModel(PARAMS)

    def iae(offset_known):
        ctl = _nmpc(model, horizon=10, actuation_offset=D if offset_known else 0.0)
        tr = run_closed_loop(ctl, PneumaticCylinder(PARAMS, x0=0.1), 250.0, duration=1.0, y0=100.0,
                             actuation_offset=D)
        return float(np.sum(np.abs(tr.y - 250.0)) * TS)

    assert iae(True) < 0.97 * iae(False)


@pytest.mark.parametrize("bad", [-0.001, 0.01, float("nan"), "5 ms", True])
def test_a_bad_offset_is_refused_by_name(model, bad):
    with pytest.raises(MPCValueError, match="actuation_offset"):
        _nmpc(model, actuation_offset=bad)


def test_an_estimator_that_cannot_split_its_prediction_is_refused(model):
    class Plain:
        def bind(self, params, Ts):
            pass

        def estimate(self, y, u_applied):
            return np.zeros(4), 0.0

        def reset(self):
            pass

        def note_bad_sample(self):
            pass

    with pytest.raises(MPCTypeError, match="bind_offset"):
        _nmpc(model, estimator=Plain(), actuation_offset=D)
    assert _nmpc(model, estimator=StateFeedback(PneumaticCylinder(PARAMS)), actuation_offset=D).actuation_offset == D
