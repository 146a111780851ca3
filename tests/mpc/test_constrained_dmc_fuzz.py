"""Fuzz: 260 closed-loop episodes of the constrained DMC on the bench (100 each for OSQP and
DAQP with the PRBS record's constant margins, 60 with DAQP and speed-dependent margins
fitted on a braking experiment at each episode's slew limit) with random limit sets, horizons up to 60, references inside and far outside the
stroke bounds, sensor noise and NaN samples (episodes in :mod:`_limits_fuzz`).

How "could not brake" is decided: the controller itself reports it. Whenever no plan within
the voltage and slew limits keeps the model's prediction inside the (margin-tightened)
stroke bounds, the chain uses the minimum-violation relaxation and reports the largest
predicted violation as ``Solution.slack``. An episode whose peak slack is 0 could brake at
every step; its true position must stay within 1 mm of the bounds (the margins from the
identification cover the model's prediction error). An episode that could not brake may
pass a bound, but never by more than the violation the controller foresaw plus 1 mm.
"""

import numpy as np
import pytest

from identification import identify_plant
from mpc.experiments.margins import bench_speed_margins
from plant import CylinderParams, PneumaticCylinder

from _limits_fuzz import episode

EPISODES = 100
TOL_MM = 1.0


@pytest.fixture(scope="module")
def identified():
    return identify_plant(PneumaticCylinder(CylinderParams()), Ts=0.01, seed=0)


@pytest.mark.parametrize("solver, kind, n", [("daqp", "constant", EPISODES), ("osqp", "constant", EPISODES),
                                             ("daqp", "speed", 60)])
def test_limits_hold_in_fuzzed_closed_loops(identified, solver, kind, n):
    if kind == "constant":
        margins = identified.prediction_margins(60)
    else:
        def margins(c, p):
            return bench_speed_margins(identified, p, c.du_max)
    eps = [episode(identified.step_response, solver, 1000 + s, margins) for s in range(n)]
    for e in eps:
        c = e.constraints
        assert not np.isnan(e.u).any()
        assert np.all((e.u >= c.u_min - 1e-12) & (e.u <= c.u_max + 1e-12))
        du = np.diff(np.r_[5.0, e.u])
        assert np.all((du >= c.du_min - 1e-12) & (du <= c.du_max + 1e-12))
        if e.started_outside:
            continue
        allowed = TOL_MM + e.peak_slack
        assert e.excursion <= allowed, (e.p, e.m, e.excursion, e.peak_slack)
    inside = [e for e in eps if not e.started_outside]
    could_brake = [e for e in inside if e.peak_slack == 0.0]
    # the draws cover both kinds, NaN samples and references beyond the bounds
    assert len(could_brake) >= 5 and len(inside) - len(could_brake) >= n // 5
    assert sum(e.bad_samples for e in eps) >= n // 2
    assert sum(e.started_outside for e in eps) >= 3
