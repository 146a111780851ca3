"""Bounded arguments (issue 31): every time, size and count argument has a range that keeps a
call finite in time and memory, checked before any work, the range in the message; and a
controller whose worst step exceeds its sample says so once."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from identification import IdentificationValueError, identify_plant
from mpc import (
    DMC, PD, ExtendedKalmanFilter, MPCValueError, NonlinearMPC, OverrunWarning, SelfTuningDMC,
    StepResponse, run_closed_loop,
)
from mpc.experiments import compare_controllers
from plant import CylinderParams, PneumaticCylinder

SR = StepResponse(np.linspace(0.1, 10.0, 50), Ts=0.01)


@pytest.mark.parametrize("call, match", [
    (lambda: NonlinearMPC(CylinderParams(), Ts=10.0), r"^Ts must lie in \[0\.002, 0\.05\] s, got 10\.0"),
    (lambda: NonlinearMPC(CylinderParams(), horizon=10**6), r"^horizon must be an integer in \[1, 1000\]"),
    (lambda: NonlinearMPC(CylinderParams(), substeps=10**4), r"^substeps must be an integer in \[1, 100\]"),
    (lambda: ExtendedKalmanFilter(CylinderParams(), Ts=10.0), r"^Ts must lie in \[0\.002, 0\.05\] s"),
    (lambda: DMC(SR, p=10**6, m=1, lam=1.0), r"^p must be an integer in \[1, 1000\]"),
    (lambda: DMC(SR, p=20, m=20, lam=1.0, N=10**7), r"^N must be an integer in \[1, 1000\]"),
    (lambda: PD(kp=0.1, Ts=1e6), r"^Ts must lie in \[1e-05, 60\] s"),
    (lambda: SelfTuningDMC(SR, p=20, m=5, lam=1.0, window=10**9), r"^window must be an integer in \[1, 100000\]"),
    (lambda: run_closed_loop(PD(kp=0.1), PneumaticCylinder(CylinderParams()), 100.0, duration=1e12),
     r"^duration must be at most 20000 s at Ts = 0\.01 s \(2000000 samples\)"),
    (lambda: run_closed_loop(PD(kp=0.1), PneumaticCylinder(CylinderParams()), 100.0, Ts=1e-9, duration=1.0),
     r"^Ts must lie in \[1e-05, 60\] s"),
    (lambda: compare_controllers(duration=1e12), r"^duration must be at most"),
    (lambda: compare_controllers(Ts=10.0), r"^Ts must lie in \[0\.002, 0\.05\] s"),
], ids=["nmpc-Ts", "nmpc-horizon", "nmpc-substeps", "ekf-Ts", "dmc-p", "dmc-N", "pd-Ts", "self-tuning-window",
        "loop-duration", "loop-Ts", "comparison-duration", "comparison-Ts"])
def test_out_of_range_arguments_are_refused_before_any_work(call, match):
    with pytest.raises(MPCValueError, match=match):
        call()


def test_identify_plant_refuses_an_experiment_too_long_to_hold():
    with pytest.raises(IdentificationValueError, match=r"^n must be an integer in \[1, 2000000\]"):
        identify_plant(PneumaticCylinder(CylinderParams()), n=10**12)
    with pytest.raises(IdentificationValueError, match=r"^order must be an integer in \[1, 50\]"):
        identify_plant(PneumaticCylinder(CylinderParams()), order=60)


class _Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


class _Echo:
    """A plant of the protocol that always measures 100 mm."""

    Ts = 0.01

    def step(self, u):
        return 100.0

    def reset(self):
        pass


class _Slow:
    """A controller whose ``k``-th step takes ``cost(k)`` seconds of the fake clock."""

    Ts = 0.01
    u_prev = 5.0

    def __init__(self, clock, cost):
        self.clock, self.cost, self.k = clock, cost, 0

    def step(self, y, w):
        self.clock.now += self.cost(self.k)
        self.k += 1
        return 5.0

    def reset(self):
        self.k = 0

    def set_applied(self, u):
        pass


def test_a_controller_slower_than_its_sample_says_so_once_with_the_figure():
    clock = _Clock()
    ctl = _Slow(clock, lambda k: 0.0378 if k in (3, 7) else 0.001)
    with pytest.warns(OverrunWarning) as record:
        run_closed_loop(ctl, _Echo(), 100.0, Ts=0.01, duration=0.2, y0=100.0, clock=clock)
    assert len(record) == 1
    msg = str(record[0].message)
    assert "worst step took 37.8 ms (sample 3), longer than the sampling period Ts = 10 ms" in msg
    assert "2 of 20 steps overran" in msg


def test_a_controller_within_its_sample_says_nothing():
    clock = _Clock()
    with warnings.catch_warnings():
        warnings.simplefilter("error", OverrunWarning)
        run_closed_loop(_Slow(clock, lambda k: 0.0099), _Echo(), 100.0, Ts=0.01, duration=0.2, y0=100.0, clock=clock)


def test_identification_orders_and_lengths_are_bounded():
    from identification import IOData, RecursiveARX, arx, prbs, white_noise

    data = IOData(np.zeros(10), np.zeros(10), 0.01)
    with pytest.raises(IdentificationValueError, match=r"^na must be an integer in \[0, 50\]"):
        arx(data, 10**6, 2, 1)
    with pytest.raises(IdentificationValueError, match=r"^nb must be an integer in \[1, 50\]"):
        RecursiveARX(1, 10**6, 1)
    with pytest.raises(IdentificationValueError, match=r"^n must be an integer in \[1, 2000000\]"):
        prbs(10**12, 1.0)
    with pytest.raises(IdentificationValueError, match=r"^n must be an integer in \[1, 2000000\]"):
        white_noise(10**12, 1.0)
