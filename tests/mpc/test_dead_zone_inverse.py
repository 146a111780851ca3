"""The dead-zone inverse a tracking model is identified through (issue 28)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from identification import identify_plant
from mpc import MPCTypeError, MPCValueError
from mpc.friction.dead_zone_inverse import DeadZoneInverse, band_half_width

from _mpc_linear_plant import integrating_plant
from _mpc_multi_plant import two_axis_plant


class DeadZonePlant:
    """The integrating test plant behind an exact input dead zone of half-width ``band``
    around 5 V (a stand-in for the dry friction's command band)."""

    Ts = 0.01

    def __init__(self, band):
        self.band, self.inner = band, integrating_plant(u_ref=5.0, y0=250.0)
        self.received = []

    def reset(self, *args):
        self.inner.reset()

    def measure(self):
        return self.inner.measure()

    def step(self, u, Ts=0.01):
        self.received.append(u)
        d = u - 5.0
        return self.inner.step(5.0 + math.copysign(max(abs(d) - self.band, 0.0), d), Ts)


def test_command_adds_the_band_in_the_direction_of_the_command_and_stays_in_range():
    inv = DeadZoneInverse(DeadZonePlant(0.7), 0.7, width=0.05)
    assert inv.command(6.0)[0] == pytest.approx(6.0 + 0.7 * math.tanh(20.0))
    assert inv.command(4.0)[0] == pytest.approx(4.0 - 0.7 * math.tanh(20.0))
    assert inv.command(5.0)[0] == 5.0
    assert inv.command(9.8)[0] == 10.0 and inv.command(0.1)[0] == 0.0
    inv.step(6.0)
    assert inv.plant.received == [pytest.approx(6.7)]


def test_identification_through_the_inverse_recovers_the_gain_the_band_hides():
    """The test plant moves 2 mm/sample per V beyond its band: the plain identification
    sees a smaller gain, the one through the inverse the true one."""
    kw = dict(Ts=0.01, seed=0, order=1, n=1500, x0=None, guard=None)
    plain = identify_plant(DeadZonePlant(0.5), **kw).step_response
    seen = identify_plant(DeadZoneInverse(DeadZonePlant(0.5), 0.5), **kw).step_response
    slope = lambda sr: sr.g[-1] - sr.g[-2]
    assert slope(plain) < 0.8 * 2.0
    assert slope(seen) == pytest.approx(2.0, rel=0.05)


def test_a_multi_axis_bench_keeps_its_axes_and_gets_one_amplitude_per_axis():
    bench = two_axis_plant(coupling=0.0)
    bench.n_axes = 2
    inv = DeadZoneInverse(bench, [0.5, 0.0])
    assert inv.n_axes == 2 and inv.Ts == bench.Ts
    np.testing.assert_allclose(inv.command([6.0, 6.0]), [6.0 + 0.5 * math.tanh(20.0), 6.0])
    assert np.shape(inv.step([5.0, 5.0])) == (2,)
    assert not hasattr(DeadZoneInverse(DeadZonePlant(0.5), 0.5), "n_axes")


@pytest.mark.parametrize("kw", [{"band": -0.1}, {"band": math.nan}, {"band": [0.5, 0.5]}, {"width": 0.0},
                                {"u_min": 10.0, "u_max": 0.0}])
def test_bad_arguments_are_refused(kw):
    with pytest.raises(MPCValueError):
        DeadZoneInverse(DeadZonePlant(0.5), **({"band": 0.5} | kw))


def test_a_non_plant_and_a_bad_command_are_refused():
    with pytest.raises(MPCTypeError):
        DeadZoneInverse(object(), 0.5)
    with pytest.raises(MPCValueError):
        DeadZoneInverse(DeadZonePlant(0.5), 0.5).command([5.0, 5.0])


def test_band_half_width_of_a_measured_band():
    assert band_half_width(4.285, 5.715) == pytest.approx(0.715)
    with pytest.raises(MPCValueError):
        band_half_width(5.2, 5.7)
