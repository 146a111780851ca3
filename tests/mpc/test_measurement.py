"""Measurement sanity at the controller boundary (issue 18): implausible measurements, the
DMC's own prediction of the output, the NMPC's state in SI units, sampling periods."""

import math

import numpy as np
import pytest
from _mpc_linear_plant import integrating_plant, stable_plant

from mpc import (
    BENCH_CONSTRAINTS, DMC, BadMeasurementError, MeasurementGuard, MPCTypeError, MPCValueError,
    NonlinearMPC, run_closed_loop,
)
from mpc.nmpc import StateFeedback
from plant import CylinderParams, PneumaticCylinder


@pytest.mark.parametrize("y", [1e9, -1e9, math.nan, math.inf])
def test_dmc_refuses_an_implausible_measurement_and_keeps_its_state(y):
    dmc = DMC(integrating_plant().model(N=40), p=10, m=3, lam=1.0, u0=5.0)
    dmc.step(100.0, 120.0)
    before = (dmc.u_prev, dmc.du_past.tolist(), dmc.y_prev, dmc.predict_output())
    with pytest.raises(BadMeasurementError, match=r"^y\b"):
        dmc.step(y, 120.0)
    assert (dmc.u_prev, dmc.du_past.tolist(), dmc.y_prev, dmc.predict_output()) == before
    assert isinstance(BadMeasurementError("x"), ValueError)


def test_the_plausible_range_names_the_value_and_the_range():
    dmc = DMC(integrating_plant().model(N=40), p=10, m=3, lam=1.0, u0=0.0)
    with pytest.raises(BadMeasurementError,
                       match=r"^y = 1000000000\.0 mm is outside the plausible range \[-100000, 100000\] mm"):
        dmc.step(1e9, 0.0)
    assert dmc.step(99_999.0, 99_999.0) == pytest.approx(0.0)   # inside: accepted
    with pytest.raises(MPCTypeError, match=r"^y must be a real number"):
        dmc.step("100", 0.0)


@pytest.mark.parametrize("make", [integrating_plant, stable_plant])
def test_predict_output_equals_the_next_measurement_of_an_exact_model(make):
    plant = make(u_ref=0.0, y0=3.0)
    dmc = DMC(plant.model(N=160), p=15, m=3, lam=0.5, u0=0.0)
    assert dmc.predict_output() is None                       # no measurement yet
    y = plant.measure()
    rng = np.random.default_rng(1)
    for k in range(40):
        dmc.step(y, float(rng.uniform(-5, 5)))
        y = plant.step(dmc.u_prev, 0.01)
        # independent answer: the plant's own output (lfilter), not the controller's state
        assert dmc.predict_output() == pytest.approx(y, abs=1e-9)
    dmc.reset()
    assert dmc.predict_output() is None


def test_predict_output_keeps_an_output_disturbance_in_a_stable_model():
    plant = stable_plant(y0=0.0)
    dmc = DMC(plant.model(N=160), p=15, m=3, lam=0.5, u0=0.0)
    plant.d_out = 7.0                  # a constant output offset the model does not know
    y = plant.measure() + 7.0
    for k in range(10):
        dmc.step(y, 1.0)
        y = plant.step(dmc.u_prev, 0.01)
        assert dmc.predict_output() == pytest.approx(y, abs=1e-9)   # eq 13: d held


def test_measurement_guard_validates_its_arguments():
    with pytest.raises(MPCValueError, match=r"^on_bad_sample must be one of \('hold', 'raise'\)"):
        MeasurementGuard(on_bad_sample="predict")
    with pytest.raises(MPCValueError, match=r"^y_range must be a pair"):
        MeasurementGuard(y_range=(1.0,))
    g = MeasurementGuard(y_range=(0.0, 500.0))
    assert [g.is_good(v) for v in (0.0, 500.0, 500.1, -0.1, math.nan, "5", True)] == \
        [True, True, False, False, False, False, False]


@pytest.fixture
def nmpc():
    # jit=False: the checks of the state and of the loop's period come before any solve, so the
    # compiled code (a build of tens of seconds) would test nothing more; one per test, as the
    # second test sets its estimator
    return NonlinearMPC(CylinderParams(), horizon=10, Ts=0.01, constraints=BENCH_CONSTRAINTS,
                        solver="rti", jit=False)


def test_nmpc_refuses_a_state_with_the_position_in_mm(nmpc):
    cyl = PneumaticCylinder(CylinderParams(), x0=0.25)
    x, v, P1, P2 = cyl.state
    with pytest.raises(MPCValueError, match=r"^state x = 250\.0 m is outside the stroke \[0, 0\.5\] m"):
        nmpc.step_state((x * 1000.0, v, P1, P2), 250.0)
    with pytest.raises(MPCValueError, match=r"^state x = -0\.06 m is outside the stroke"):
        nmpc.step_state((-0.06, v, P1, P2), 250.0)
    u = nmpc.step_state((-0.04, v, P1, P2), 250.0)    # within the margin an estimate may need
    assert 0.0 <= u <= 10.0


def test_nmpc_refuses_a_loop_at_another_sampling_period(nmpc):
    cyl = PneumaticCylinder(CylinderParams(), x0=0.25)
    nmpc.estimator = StateFeedback(cyl)
    with pytest.raises(MPCValueError, match=r"^Ts = 0\.02 s .*controller\.Ts = 0\.01 s"):
        run_closed_loop(nmpc, cyl, 250.0, Ts=0.02, duration=0.1)
