"""The braking experiment (issue 10): full-speed runs braked at the slew limit, inside the
travel, deterministic, on the default bench; bad arguments refused."""

import numpy as np
import pytest

from identification import IOData, braking_experiment
from plant import CylinderParams, PneumaticCylinder


@pytest.fixture(scope="module")
def run():
    return braking_experiment(PneumaticCylinder(CylinderParams(), x0=0.25), seed=3, du_max=0.5)


def test_runs_reach_full_speed_and_stay_inside_the_travel(run):
    v = np.diff(run.y)
    assert v.max() > 9.0 and v.min() < -9.0              # both directions near full speed (~11.5)
    assert 60.0 - 10.0 < run.y.min() and run.y.max() < 440.0 + 10.0
    assert 0.0 <= run.u.min() and run.u.max() <= 10.0
    assert np.max(np.abs(np.diff(run.u))) <= 0.5 + 1e-12  # ramps and braking at the slew limit
    assert np.sum(np.abs(v) < 0.01) > 100               # rests between runs


def test_same_seed_same_record_other_seed_other_record(run):
    again = braking_experiment(PneumaticCylinder(CylinderParams(), x0=0.25), seed=3, du_max=0.5)
    other = braking_experiment(PneumaticCylinder(CylinderParams(), x0=0.25), seed=4, du_max=0.5)
    assert np.array_equal(again.u, run.u) and np.array_equal(again.y, run.y)
    assert not (other.u.size == run.u.size and np.array_equal(other.u, run.u))


@pytest.mark.parametrize("kwargs, match", [
    (dict(du_max=0.0), "du_max"),
    (dict(travel=(300.0, 100.0)), "travel"),
    (dict(u_limits=(4.0, 10.0)), "u_limits"),
    (dict(runs=0), "runs"),
    (dict(seed=-1), "seed"),
    (dict(travel=5.0), "travel must be a pair"),
])
def test_bad_arguments_are_refused_before_the_plant_moves(kwargs, match):
    class Counting:
        n = 0

        def step(self, u, Ts):
            Counting.n += 1
            return 250.0

    with pytest.raises(ValueError, match=match):
        braking_experiment(Counting(), **kwargs)
    assert Counting.n == 0
