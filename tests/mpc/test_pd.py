"""PD baseline: law, clipping, derivative modes, validation."""

import math
import re

import numpy as np
import pytest
from _mpc_linear_plant import integrating_plant

from mpc import PD, MPCValueError, run_closed_loop


def test_pd_law_with_derivative_on_measurement():
    pd = PD(kp=0.1, kd=0.02, u0=5.0, Ts=0.01)
    assert pd.step(100.0, 110.0) == pytest.approx(5.0 + 0.1 * 10.0)      # no derivative at first
    # y rose by 1 mm in 0.01 s: rate 100 mm/s, derivative term -0.02*100 = -2 V
    assert pd.step(101.0, 110.0) == pytest.approx(5.0 + 0.9 - 2.0)
    # a setpoint step gives no derivative kick on measurement
    assert pd.step(101.0, 150.0) == pytest.approx(5.0 + 0.1 * 49.0)


def test_pd_derivative_on_error_kicks_at_setpoint_steps():
    pd = PD(kp=0.0, kd=0.001, u0=5.0, u_min=-math.inf, u_max=math.inf, Ts=0.01, derivative="error")
    pd.step(0.0, 0.0)
    assert pd.step(0.0, 10.0) == pytest.approx(5.0 + 0.001 * 1000.0)


def test_pd_output_is_clipped_and_window_setpoints_use_the_first():
    pd = PD(kp=1.0)
    assert pd.step(0.0, 400.0) == 10.0
    assert pd.step(400.0, 0.0) == 0.0
    assert pd.step(0.0, np.array([1.0, 300.0])) == pytest.approx(6.0)


def test_pd_leaves_a_steady_state_error_on_a_plant_with_a_dead_band():
    class DeadBand:
        """Integrating plant that does not move while |u - 5| < 0.7 V (stiction)."""

        def __init__(self):
            self.inner = integrating_plant(u_ref=5.0, y0=100.0)

        def measure(self):
            return self.inner.measure()

        def step(self, u, Ts):
            v = u - 5.0
            v = 0.0 if abs(v) < 0.7 else v - math.copysign(0.7, v)
            return self.inner.step(5.0 + v, Ts)

    traj = run_closed_loop(PD(kp=0.1), DeadBand(), 150.0, duration=5.0)
    err = abs(150.0 - traj.y[-1])
    assert 0.5 < err <= 7.0 + 1e-9          # stuck inside the dead band 0.7 V / 0.1 V/mm


def test_pd_non_finite_input_raises_and_keeps_state():
    pd = PD(kp=0.1, kd=0.01)
    pd.step(1.0, 2.0)
    u = pd.u_prev
    with pytest.raises(ValueError, match=r"\by\b"):
        pd.step(math.nan, 2.0)
    with pytest.raises(ValueError, match=r"\bw\b"):
        pd.step(1.0, math.inf)
    assert pd.u_prev == u
    assert pd.step(1.0, 2.0) == pytest.approx(5.0 + 0.1)       # derivative from the kept sample


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(kp=-1.0), "kp"), (dict(kp=1.0, kd=-1.0), "kd"), (dict(kp=math.nan), "kp"),
        (dict(kp=1.0, u_min=10.0, u_max=0.0), "u_min"), (dict(kp=1.0, u0=11.0), "u0"),
        (dict(kp=1.0, Ts=0.0), "Ts"), (dict(kp=1.0, derivative="both"), "derivative"),
    ],
)
def test_pd_invalid_arguments(kwargs, match):
    with pytest.raises(MPCValueError, match=rf"\b{re.escape(match)}\b"):
        PD(**kwargs)


def test_pd_reset():
    pd = PD(kp=0.1, kd=0.1)
    pd.step(0.0, 0.0)
    pd.reset(u0=4.0)
    assert pd.u_prev == 4.0 and pd.step(0.0, 0.0) == 4.0
