"""LinkGuard: what the controller is given when a sample is missing or invalid."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpc import DMC, PD, ConstrainedDMC, Constraints
from mpc.errors import MPCValueError
from mpc.loop.guards import LinkGuard

from _mpc_linear_plant import integrating_plant, stable_plant


def test_valid_samples_pass_unchanged_and_reset_the_run():
    g = LinkGuard(PD(kp=0.1), max_losses=3)
    assert g.admit(10.0) == 10.0
    assert g.admit(None) == 10.0 and g.admit(math.nan) == 10.0
    assert g.consecutive == 2 and g.admit(11.0) == 11.0 and g.consecutive == 0
    assert dict(g.counts) == {"missing": 1, "invalid": 1} and g.substituted == 2


def test_trips_exactly_at_max_losses_and_stays_tripped():
    g = LinkGuard(max_losses=4)
    g.admit(1.0)
    got = [g.admit(None) for _ in range(4)]
    assert got == [1.0, 1.0, 1.0, None] and g.tripped
    assert g.admit(2.0) == 2.0 and g.tripped          # a trip is not undone by a good sample
    g.reset()
    assert not g.tripped and g.substituted == 0


def test_infinite_and_implausible_values_are_invalid():
    g = LinkGuard(max_losses=10, y_range=(0.0, 500.0))
    g.admit(250.0)
    for bad in (math.inf, -math.inf, 900.0, -3.0):
        assert g.admit(bad) == 250.0
    assert g.counts["invalid"] == 4


def test_nothing_to_give_before_the_first_valid_sample():
    g = LinkGuard(max_losses=5)
    assert g.admit(None) is None and not g.tripped
    with pytest.raises(MPCValueError, match="no valid measurement"):
        g.estimate()


def test_bad_arguments_are_refused_by_name():
    with pytest.raises(MPCValueError, match="max_losses"):
        LinkGuard(max_losses=0)
    with pytest.raises(MPCValueError, match="y_range"):
        LinkGuard(y_range=(5.0, 1.0))


def _prediction_errors(make_plant, ctl_factory, disturb, n=80):
    """Run the loop on the exact linear plant; at each sample compare the guard's estimate
    (computed before the measurement is admitted) with the true measurement."""
    plant = make_plant()
    ctl = ctl_factory(plant.model(N=120))
    guard = LinkGuard(ctl, max_losses=5)
    y = plant.measure()
    errs = []
    for k in range(n):
        if k >= 2:
            errs.append(guard.estimate() - y)
        u = ctl.step(guard.admit(y), 10.0 if k < 40 else -5.0)
        if k == 20:
            disturb(plant)
        y = plant.step(u, 0.01)
    return np.array(errs)


FACTORIES = [
    lambda sr: DMC(sr, p=15, m=5, lam=1.0, u0=0.0),
    lambda sr: ConstrainedDMC(sr, p=15, m=5, lam=1.0, constraints=Constraints(du_max=0.3), u0=0.0),
]


@pytest.mark.parametrize("factory", FACTORIES)
def test_dmc_prediction_is_exact_on_an_integrating_plant_but_at_an_output_jump(factory):
    # the guard's stand-in is the controller's predict_output (one rule in process and on a
    # link): a jump of the position is unforeseen at its sample, taken for one sample's slope
    # at the next (the increment model's disturbance, held as the free response holds it), and
    # exact from then on
    def jump(plant):
        plant.d_out = 2.0

    e = _prediction_errors(integrating_plant, factory, jump)
    wrong = np.flatnonzero(np.abs(e) > 1e-9) + 2
    assert wrong.tolist() == [21, 22]
    assert e[21 - 2] == pytest.approx(-2.0) and e[22 - 2] == pytest.approx(2.0)


@pytest.mark.parametrize("factory", FACTORIES)
def test_dmc_prediction_after_an_input_offset_misses_by_the_unexplained_increment(factory):
    # an input offset on 1/((z-1)(z-0.8)) adds an increment that settles as 1 - 0.8^k to the
    # model's: the stand-in carries the last sample's extra increment, so it misses by that
    # increment's change only, 0.2·0.8^(k-1) of the settled one, and becomes exact as it
    # settles (holding the position instead missed by the whole settled increment forever)
    def offset(plant):
        plant.d_in = 0.3

    e = _prediction_errors(integrating_plant, factory, offset)
    assert np.max(np.abs(e[:19])) < 1e-9
    tail = -e[19:40]
    gain = integrating_plant().model(N=120).extended_increments(200)[-1]     # the settled increment per V
    k = np.arange(1, tail.size + 1)
    np.testing.assert_allclose(tail, 0.3 * gain * 0.2 * 0.8 ** (k - 1), rtol=1e-6, atol=1e-9)


def test_dmc_prediction_is_exact_on_a_stable_plant_with_an_output_step():
    def step(plant):
        plant.d_out = 2.0

    e = _prediction_errors(stable_plant, lambda sr: DMC(sr, p=10, m=3, lam=0.5, u0=0.0), step)
    assert np.max(np.abs(e[:18])) < 1e-9 and np.max(np.abs(e[21:])) < 1e-9


def test_other_controllers_hold_the_last_value():
    g = LinkGuard(PD(kp=0.1, kd=0.01), max_losses=5)
    g.admit(3.0)
    g.admit(4.0)
    assert g.estimate() == 4.0


def test_a_run_of_stand_ins_on_a_slope_stays_inside_the_guards_range():
    # the stand-in carries the last increment's slope (DMC.predict_output): a long run of lost
    # samples while the piston moves at its largest command drifts with it, but never past
    # what the guard accepts as a measurement
    plant = integrating_plant()
    ctl = DMC(plant.model(N=120), p=15, m=5, lam=1.0, u0=0.0, u_min=-1.0, u_max=1.0)
    guard = LinkGuard(ctl, max_losses=1000, y_range=(-50.0, 60.0))
    y = plant.measure()
    for k in range(10):                       # towards a setpoint out of reach, saturated
        y = plant.step(ctl.step(guard.admit(y), 1000.0), 0.01)
    assert 0.0 < y < 40.0
    given = []
    for k in range(100):                      # the sensor is gone: stand-ins only
        v = guard.admit(None)
        given.append(v)
        ctl.step(v, 1000.0)
    assert given[-1] == 60.0 and min(given) > 0.0 and max(given) == 60.0
    assert ctl.predict_output() > 60.0        # the model has moved on: the guard clipped it
