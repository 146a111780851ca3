"""Property tests: whatever the model, setpoints and limits, the constrained DMC never returns
NaN or a command outside the hard limits, also when the stroke limits cannot be met; then its
plan is one of least predicted violation (checked against an independent CVXPY model).

Hypothesis runs derandomized (the same examples on every run) and keeps no example database
(nothing is written into the working tree)."""

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mpc import Constraints, StepResponse
from mpc.controllers.constrained_dmc import ConstrainedDMC

from _mpc_cvx_reference import minimum_violation, plan_violation

PROFILE = dict(deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow])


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
    ctl = ConstrainedDMC(model, p, m, lam, c, solver=solver, u0=u0)
    seen = []
    solve = ctl.chain.solve

    def recorded(problem, u_prev, warm):
        sol = solve(problem, u_prev, warm)
        seen.append((problem, u_prev, sol))
        return sol

    ctl.chain.solve = recorded
    ctl.seen = seen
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


@settings(max_examples=40, **PROFILE)
@given(setups())
def test_commands_always_respect_the_hard_limits(args):
    _run(*args)


@settings(max_examples=25, **PROFILE)
@given(setups(unreachable=True))
def test_unreachable_stroke_limits_give_the_least_violation_within_the_hard_limits(args):
    ctl = _run(*args)
    problem, u_prev, sol = ctl.seen[0]       # the first step: the output sits beyond y_max
    assert np.all(np.isfinite(sol.du)) and ctl.qp.hard_violation(sol.du, u_prev) <= 1e-4
    assert sol.slack > 0.0 and sol.path in ("relaxed", "exact_fallback", "min_violation")
    # the plan's predicted violation is the least any admissible plan has (independent model)
    c = ctl.constraints
    rs = problem.structure.rows.stroke
    f = np.full(ctl.p, np.nan)
    f[ctl.qp.stroke_steps] = c.y_max - problem.u[rs]        # the free response behind the stroke rows
    keep = ctl.qp.stroke_steps
    G = np.zeros_like(ctl.G)
    G[keep] = ctl.G[keep]
    f = np.where(np.isnan(f), 0.0, f)
    least = minimum_violation(G, c, f, u_prev)
    tol = 1e-3 if ctl.solver != "osqp" else 0.05 * ctl.p
    assert least - 1e-4 <= plan_violation(G, c, f, sol.du) <= least + tol
