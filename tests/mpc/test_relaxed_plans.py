"""Loud relaxed plans (issue 31): a step whose plan relaxes a stroke limit is counted by
cause, logged rate-limited with its predicted excursion, and reported by the run's metrics
with the worst predicted and actual excursion; soft_output=True (the default) included."""

from __future__ import annotations

import logging

import numpy as np

from mpc import ConstrainedDMC, Constraints, run_closed_loop
from mpc.controllers.constrained_dmc import RELAXED_CANNOT_HOLD, RELAXED_OUTSIDE
from mpc.experiments.solver_benchmark import LINEAR_MODEL, _LinearPlant

TS = 0.01
MODEL = LINEAR_MODEL.step_response(100, TS)


def test_a_slew_limit_too_slow_to_brake_is_counted_logged_and_reported(caplog):
    # 0.02 V per sample cannot brake a piston driven at full command towards y_max in time
    c = Constraints(u_min=0.0, u_max=10.0, du_max=0.02, y_min=0.0, y_max=300.0)
    ctl = ConstrainedDMC(MODEL, 20, 10, 80.0, c, u0=9.0, solver="daqp")
    with caplog.at_level(logging.WARNING, logger="mpc.controllers.constrained_dmc"):
        traj = run_closed_loop(ctl, _LinearPlant(LINEAR_MODEL, 150.0), 290.0, Ts=TS, duration=1.5)
    m = traj.metrics(y_limits=(c.y_min, c.y_max), u_limits=(c.u_min, c.u_max), du_limits=(c.du_min, c.du_max))
    assert ctl.fallback_count == 0                                  # the designed answer, not a fallback ...
    # ... but counted: first while still inside (it cannot brake), then beyond the limit
    assert ctl.relaxed_count == sum(ctl.relaxed_causes.values()) > 0
    assert ctl.relaxed_causes[RELAXED_CANNOT_HOLD] >= 1 and ctl.relaxed_causes[RELAXED_OUTSIDE] >= 1
    assert m.relaxed_steps == traj.relaxed_steps == ctl.relaxed_count
    assert m.relaxed_excursion == ctl.relaxed_excursion_max > 1.0     # predicted beyond y_max
    assert m.y_excess_max > 1.0                                      # and it happened
    logged = [r for r in caplog.records if "stroke limit relaxed" in r.getMessage()]
    assert len(logged) == sum(1 for n in ctl.relaxed_causes.values() for k in (1, 10, 100, 1000) if k <= n)
    assert "predicted excursion" in logged[0].getMessage() and RELAXED_CANNOT_HOLD in logged[0].getMessage()


def test_a_start_beyond_the_stroke_limit_is_its_own_cause_and_the_count_resets():
    c = Constraints(u_min=0.0, u_max=10.0, du_max=0.5, y_min=0.0, y_max=480.0)
    ctl = ConstrainedDMC(MODEL, 20, 20, 80.0, c, u0=8.0, solver="daqp")
    traj = run_closed_loop(ctl, _LinearPlant(LINEAR_MODEL, 495.0), 470.0, Ts=TS, duration=0.5)
    assert ctl.relaxed_causes[RELAXED_OUTSIDE] >= 1 and traj.relaxed_steps == ctl.relaxed_count
    assert traj.metrics(y_limits=(0.0, 480.0)).y_excess_max >= 15.0
    ctl.reset(5.0)
    assert ctl.relaxed_count == 0 and not ctl.relaxed_causes and ctl.relaxed_excursion_max == 0.0


def test_a_run_that_never_relaxes_reports_zero():
    c = Constraints(u_min=0.0, u_max=10.0, du_max=0.5, y_min=0.0, y_max=500.0)
    ctl = ConstrainedDMC(MODEL, 20, 20, 80.0, c, u0=5.0, solver="daqp")
    traj = run_closed_loop(ctl, _LinearPlant(LINEAR_MODEL, 100.0), 250.0, Ts=TS, duration=1.0)
    m = traj.metrics()
    assert ctl.relaxed_count == m.relaxed_steps == 0 and m.relaxed_excursion == 0.0
    assert np.isfinite(m.iae)
