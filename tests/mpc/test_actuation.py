"""The in-process actuation offset (:mod:`mpc.loop.actuation`, ``run_closed_loop(actuation_offset=D)``)
and the step response of a move that acts ``D`` into its sample (:func:`mpc.step_response.delayed`)."""

from __future__ import annotations

import numpy as np
import pytest

from mpc import PD, StepResponse, run_closed_loop
from mpc.errors import MPCTypeError, MPCValueError
from mpc.step_response import delayed

TS, D = 0.01, 0.004


class Recorder:
    """A plant that records ``(u, dt)`` of every step (position: the time so far)."""

    Ts = TS

    def __init__(self):
        self.calls, self.t = [], 0.0

    def step(self, u, Ts=None):
        self.calls.append((u, Ts))
        self.t += TS if Ts is None else Ts
        return 100.0 + self.t

    def reset(self):
        self.__init__()


def _pd():
    return PD(kp=0.1, u0=5.0, u_min=0.0, u_max=10.0, Ts=TS)


def test_each_sample_holds_the_previous_command_for_the_offset_and_the_new_one_for_the_rest():
    plant = Recorder()
    tr = run_closed_loop(_pd(), plant, 150.0, duration=0.05, y0=100.0, actuation_offset=D)
    held = [5.0] + list(tr.u[:-1])
    assert plant.calls == [c for k in range(5) for c in ((held[k], D), (tr.u[k], TS - D))]


def test_without_an_offset_the_loop_steps_once_per_sample_at_the_plants_period():
    plant = Recorder()
    run_closed_loop(_pd(), plant, 150.0, duration=0.05, y0=100.0)
    assert [dt for _, dt in plant.calls] == [None] * 5


@pytest.mark.parametrize("bad", [-1e-3, 0.02, 1e-6, float("nan"), "4 ms"])
def test_a_bad_offset_is_refused_by_name(bad):
    with pytest.raises(MPCValueError, match="actuation_offset"):
        run_closed_loop(_pd(), Recorder(), 150.0, duration=0.05, y0=100.0, actuation_offset=bad)


def test_a_plant_whose_step_takes_no_duration_cannot_take_an_offset():
    class OnePeriod(Recorder):
        def step(self, u):
            return 100.0

    with pytest.raises(MPCTypeError, match="duration"):
        run_closed_loop(_pd(), OnePeriod(), 150.0, duration=0.05, y0=100.0, actuation_offset=D)


def _ramp_lag(t, K=2.0, tau=0.03):
    """Unit-step response of K / (s (tau s + 1)) at times ``t`` (0 before the step)."""
    t = np.maximum(np.asarray(t, dtype=float), 0.0)
    return K * (t - tau * (1.0 - np.exp(-t / tau)))


@pytest.mark.parametrize("offset", [0.002, 0.004, 0.007])
def test_the_delayed_step_response_is_the_shifted_continuous_one_to_interpolation_accuracy(offset):
    """Against the exact samples of the continuous step response shifted by D: the
    interpolated model is close where the plain one is off by the shift's whole slope."""
    i = np.arange(1, 81)
    model = StepResponse(_ramp_lag(i * TS), Ts=TS, integrating=True)
    exact = _ramp_lag(i * TS - offset)
    got = delayed(model, offset)
    err, plain = np.max(np.abs(got.g - exact)), np.max(np.abs(model.g - exact))
    assert err < 0.2 * plain
    assert got.integrating and got.Ts == TS and got.N == model.N
    assert delayed(model, 0.0) is model


@pytest.mark.parametrize("bad", [-0.001, 0.01, float("nan")])
def test_a_delay_outside_the_sample_is_refused(bad):
    model = StepResponse(_ramp_lag(np.arange(1, 21) * TS), Ts=TS, integrating=True)
    with pytest.raises(MPCValueError, match="offset"):
        delayed(model, bad)
