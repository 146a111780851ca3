"""The paper's pipeline on the default simulated bench (plant.PneumaticCylinder)."""

import numpy as np
import pytest

import plant
from identification import identify_plant


@pytest.fixture(scope="module")
def bench_result():
    cyl = plant.PneumaticCylinder(plant.CylinderParams(), x0=0.25)
    return identify_plant(cyl, Ts=0.01, seed=0)


def test_bench_model_is_integrating_with_a_settled_positive_velocity_gain(bench_result):
    sr = bench_result.step_response
    assert sr.integrating and sr.N == 100
    h = sr.increments
    assert np.all(h > 0)  # +1 V above neutral moves the piston forward
    # steady speeds of the bench (plant-parameters.md): 6 V -> 2.1 mm/sample,
    # 6.5 V -> 4.3 mm/sample, i.e. 2.1..2.9 mm per sample per volt as secant gains
    assert 2.0 < h[-1] < 3.5
    assert abs(h[-1] - h[-11]) < 1e-3 * h[-1]  # the increment response has settled
    assert bench_result.model.integrating_factor and bench_result.model.denominator.size == 5  # 3rd order + integrator


def test_bench_validation_fits(bench_result):
    # the 3rd-order model reaches the 90 % target in all three senses at seed 0 (measured:
    # positions simulated over the whole 30 s validation record 93.1 %, increments 94.1 %,
    # 20-step prediction 97.4 %). The position simulation integrates the nonlinear
    # (stiction) mismatch, so it spreads with the validation record: 72.9-94.4 % over
    # seeds 0-9, 7 of 10 >= 90 %, while the increments stay at 94.0-94.2 %.
    assert bench_result.fit_percent >= 90.0
    assert bench_result.fit_increments >= 90.0
    assert bench_result.fit_prediction >= 90.0
    val = bench_result.data.validation
    assert np.ptp(val.y) > 100.0 and val.y.min() > 60.0 and val.y.max() < 440.0
    assert "guarded=0" in val.description


def test_dmc_controls_the_bench_with_the_identified_step_response(bench_result):
    from mpc import DMC, paper_reference, run_closed_loop

    dmc = DMC(bench_result.step_response, p=20, m=20, lam=80.0, u0=5.0, u_min=0.0, u_max=10.0)
    traj = run_closed_loop(dmc, plant.PneumaticCylinder(plant.CylinderParams(), x0=0.1), paper_reference(), Ts=0.01)
    m = traj.metrics()
    assert np.all(np.isfinite(traj.u)) and np.all((traj.u >= 0) & (traj.u <= 10))
    assert max(m.sse_per_plateau) < 2.0  # mm, at the end of each plateau
    assert m.overshoot_pct < 15.0
