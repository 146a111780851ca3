"""Property tests: whatever the model, setpoints and limits, the constrained DMC never returns
NaN or a command outside the hard limits, also when the stroke limits cannot be met."""

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mpc import Constraints, StepResponse
from mpc.constrained_dmc import ConstrainedDMC

DET = {"time_limit": 10.0}


@st.composite
def setups(draw, unreachable=False):
    a = draw(st.floats(0.3, 0.95))
    k = draw(st.floats(0.2, 5.0))
    integrating = draw(st.booleans())
    n = 30
    h = k * (1 - a ** np.arange(1, n + 1))
    model = StepResponse(np.cumsum(h) if integrating else h, integrating=integrating)
    p = draw(st.integers(3, 12))
    m = draw(st.integers(1, p))
    lam = draw(st.floats(0.1, 200.0))
    u_min = draw(st.floats(-5.0, 4.0))
    u_max = u_min + draw(st.floats(0.5, 10.0))
    du_max = draw(st.floats(0.01, 2.0))
    y0 = draw(st.floats(-100.0, 100.0))
    if unreachable:   # the output already sits far beyond y_max
        y_max = y0 - draw(st.floats(5.0, 100.0))
        y_min = y_max - draw(st.floats(1.0, 50.0))
    else:
        y_min = y0 - draw(st.floats(1.0, 300.0))
        y_max = y0 + draw(st.floats(1.0, 300.0))
    c = Constraints(u_min=u_min, u_max=u_max, du_max=du_max, y_min=y_min, y_max=y_max)
    u0 = draw(st.floats(u_min, u_max))
    w = draw(st.lists(st.floats(-500.0, 500.0), min_size=4, max_size=4))
    solver = draw(st.sampled_from(["osqp", "daqp", "quadprog"]))
    return model, p, m, lam, c, u0, y0, w, solver


def _run(model, p, m, lam, c, u0, y0, w, solver):
    ctl = ConstrainedDMC(model, p, m, lam, c, solver=solver, u0=u0, solver_settings=DET if solver == "osqp" else None)
    # a crude integrating/lagged "plant" driven by the commands: outputs move, limits get hit
    y, v, u_prev = y0, 0.0, u0
    for k in range(12):
        u = ctl.step(y, w[k // 3])
        assert math.isfinite(u)
        assert c.u_min - 1e-9 <= u <= c.u_max + 1e-9
        assert c.du_min - 1e-9 <= u - u_prev <= c.du_max + 1e-9
        v = 0.7 * v + 0.3 * (u - u0) * 3.0
        y += v
        u_prev = u
    return ctl


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(setups())
def test_commands_always_respect_the_hard_limits(args):
    _run(*args)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(setups(unreachable=True))
def test_unreachable_stroke_limits_still_give_a_command_within_the_hard_limits(args):
    ctl = _run(*args)
    sol = ctl.last_solution
    assert np.all(np.isfinite(sol.du))
    assert sol.fallback or sol.status == "solved"
