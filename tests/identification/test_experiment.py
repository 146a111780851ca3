import re

import numpy as np
import pytest

from ident_helpers import A_INT, A_STABLE, B_INC, B_STABLE, LinearPlant
from identification import IOData, arx, prbs, run_experiment, white_noise


def test_open_loop_record_aligns_u_t_with_y_t_plus_one():
    plant = LinearPlant(A_STABLE, B_STABLE, x0=0.0)
    e = white_noise(300, 1.0, 0)
    d = run_experiment(plant, e, Ts=0.01, u0=5.0)
    assert isinstance(d, IOData) and d.n == 300
    assert np.allclose(d.u, 5.0 + e)
    # the record fits the plant exactly with nk = 1
    m = arx(d.detrend(5.0, 0.0)[0], 2, 2, 1)
    assert np.allclose(m.a, A_STABLE, atol=1e-9) and np.allclose(m.b, B_STABLE, atol=1e-9)
    assert plant.n_steps == 301  # one initial sample at u0 gives the first measurement


def test_proportional_loop_keeps_an_integrating_plant_near_the_setpoint():
    e = prbs(3000, 1.5, 10, seed=1)
    open_loop = run_experiment(LinearPlant(A_INT, B_INC), e, Ts=0.01)
    closed = run_experiment(LinearPlant(A_INT, B_INC), e, Ts=0.01, kp=0.05)
    assert np.ptp(open_loop.y) > 3 * np.ptp(closed.y)
    assert np.all(np.abs(closed.y - 250.0) < 150.0)
    r = 250.0
    assert np.allclose(closed.u, np.clip(5.0 + 0.05 * (r - closed.y) + e, 0, 10))


def test_stroke_guard_keeps_the_output_in_range_and_commands_in_limits():
    e = white_noise(4000, 3.0, 2, band=0.05)  # slow, large: drives the open loop far
    free = run_experiment(LinearPlant(A_INT, B_INC), e, Ts=0.01)
    assert free.y.min() < 0.0 or free.y.max() > 500.0  # unguarded: beyond the stroke
    d, log = run_experiment(LinearPlant(A_INT, B_INC), e, Ts=0.01, guard=(150.0, 350.0), return_log=True)
    assert log.n_guarded > 0
    # the lag of the plant carries it past the guard by a bounded overshoot
    assert d.y.min() > 150.0 - 60.0 and d.y.max() < 350.0 + 60.0
    assert np.all((d.u >= 0.0) & (d.u <= 10.0))
    # the 3 V noise drives commands past the range: each clipped one sits exactly on a limit
    assert log.n_clipped > 0
    assert log.n_clipped == int(np.sum((d.u == 0.0) | (d.u == 10.0)))
    assert "guarded=" in d.description


def test_command_is_clipped_to_the_range():
    d = run_experiment(LinearPlant(A_STABLE, B_STABLE), np.full(20, 8.0), Ts=0.01)
    assert np.all(d.u == 10.0)


def test_time_varying_setpoint_is_followed():
    r = np.concatenate([np.full(1000, 250.0), np.full(1000, 300.0)])
    d = run_experiment(LinearPlant(A_INT, B_INC), np.zeros(2000), Ts=0.01, kp=0.05, setpoint=r)
    assert abs(d.y[999] - 250.0) < 1.0 and abs(d.y[-1] - 300.0) < 1.0


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(Ts=0.0), "Ts"),
        (dict(kp=-0.1), "kp"),
        (dict(guard=(300.0, 200.0)), "guard"),
        (dict(u0=11.0), "u0"),
        (dict(setpoint=np.ones(3)), "setpoint"),
        (dict(excitation=[0.0, np.nan, 1.0]), "excitation"),
    ],
)
def test_bad_experiment_arguments_raise_value_error(kwargs, name):
    kw = dict(excitation=np.zeros(10), Ts=0.01)
    kw.update(kwargs)
    with pytest.raises(ValueError, match=rf"\b{re.escape(name)}\b"):
        run_experiment(LinearPlant(A_STABLE, B_STABLE), **kw)


def test_object_without_step_is_rejected():
    with pytest.raises(TypeError, match=r"\bplant\b"):
        run_experiment(object(), np.zeros(10))


def test_closed_loop_data_keep_arx_consistent_and_bias_oe():
    # ARX noise (white equation error) inside a proportional loop: the regressors are past
    # data, so ARX stays consistent; the input correlates with the noise, so OE is biased
    from identification import oe

    errs = {}
    for kp in (None, 0.3):
        plant = LinearPlant(A_STABLE, B_STABLE, eq_noise=1.0, seed=1, x0=0.0)
        d = run_experiment(plant, white_noise(5000, 0.5, 2), kp=kp, setpoint=0.0).detrend(5.0, 0.0)[0]
        ma, mo = arx(d, 2, 2, 1), oe(d, 2, 2, 1)
        errs[kp] = (
            np.linalg.norm(np.r_[ma.a - A_STABLE, ma.b - B_STABLE]),
            np.linalg.norm(np.r_[mo.f - A_STABLE, mo.b - B_STABLE]),
        )
    assert errs[None][0] < 0.1 and errs[0.3][0] < 0.1  # ARX: open and closed loop
    assert errs[None][1] < 0.2  # OE in open loop: consistent for any noise colour
    assert errs[0.3][1] > 1.0  # OE in closed loop: biased
