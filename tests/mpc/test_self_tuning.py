"""SelfTuningDMC: swaps in a better model on a changed linear plant (and only then), keeps
the history across a swap, updates OSQP in place, and the bench's set_params."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.signal import lfilter

from mpc import DMC, BENCH_CONSTRAINTS, MPCTypeError, MPCValueError, SelfTuningDMC, StepResponse, run_closed_loop
from mpc.controllers.self_tuning import predictor_cost
from plant import CylinderParams, PneumaticCylinder, PlantTypeError

A_STAR = np.convolve([1.0, -0.8], [1.0, -0.3])
B = np.array([0.05, 0.04])


def _sr(gain_scale, N=60):
    return StepResponse.from_tf(np.r_[gain_scale * B, 0.0], np.convolve(A_STAR, [1, -1]), N=N)


class _Plant:
    """Integrating linear plant ``A* Δy = q^-1 k B (u - 5)`` around 250 mm."""

    def __init__(self, k):
        self.k, self.uh, self.zh, self.y = k, [0.0, 0.0], [0.0, 0.0], 250.0

    def step(self, u, Ts):
        self.uh = [float(u) - 5.0, self.uh[0]]      # u(t) acts on y(t+1): nk = 1
        z = float(-A_STAR[1] * self.zh[0] - A_STAR[2] * self.zh[1]
                  + self.k * (B[0] * self.uh[0] + B[1] * self.uh[1]))
        self.zh = [z, self.zh[0]]
        self.y += z
        return self.y


REF = np.repeat([250.0, 300.0, 220.0, 320.0, 260.0, 240.0, 310.0, 230.0], 150)
KW = dict(p=20, m=10, lam=5.0, u0=5.0, u_min=0.0, u_max=10.0)


def test_predictor_cost_is_zero_for_the_true_model_and_not_for_a_wrong_one():
    ctl = DMC(_sr(1.0), **KW)
    tr = run_closed_loop(ctl, _Plant(1.0), REF[:600], Ts=0.01)
    assert predictor_cost(_sr(1.0), tr.u, tr.y, 20, 300) < 1e-8     # N = 60 truncates h by ~1e-6
    assert predictor_cost(_sr(0.4), tr.u, tr.y, 20, 300) > 1e-2


def test_swaps_towards_the_true_model_after_a_gain_change():
    st = SelfTuningDMC(_sr(1.0), **KW)
    tr = run_closed_loop(st, _Plant(0.3), REF, Ts=0.01)
    assert st.swaps >= 1
    g_true = _sr(0.3).g
    assert abs(st.model.steady_state_gain - _sr(0.3).steady_state_gain) < 0.1 * _sr(0.3).steady_state_gain
    assert np.max(np.abs(st.model.g[:20] - g_true[:20])) < 0.1 * g_true[19]
    fixed = run_closed_loop(DMC(_sr(1.0), **KW), _Plant(0.3), REF, Ts=0.01)
    assert np.abs(tr.e[-600:]).sum() < np.abs(fixed.e[-600:]).sum()


def test_no_swap_when_the_model_is_right():
    st = SelfTuningDMC(_sr(1.0), **KW)
    run_closed_loop(st, _Plant(1.0), REF, Ts=0.01)
    assert st.swaps == 0 and st.model is st.controller.model


def test_a_swap_keeps_the_history_and_matches_a_controller_built_on_the_new_model():
    old, new = _sr(1.0), _sr(0.5)
    a, b = DMC(old, **KW), DMC(new, **KW)
    plant = _Plant(0.7)
    y = plant.y
    for k in range(120):      # b replays a's moves: same history, other model
        u = a.step(y, float(REF[k + 100]))
        b._commit(y, u - b.u_prev)
        y = plant.step(u, 0.01)
    a.replace_model(new)
    np.testing.assert_allclose(a._predict_free(y), b._predict_free(y), atol=1e-9)
    assert a.step(y, 300.0) == pytest.approx(b.step(y, 300.0), abs=1e-9)
    with pytest.raises(MPCValueError, match="integrating"):
        a.replace_model(StepResponse(new.g))


def test_constrained_swap_updates_osqp_in_place():
    st = SelfTuningDMC(_sr(1.0), **{**KW, "u_min": -np.inf, "u_max": np.inf},
                       constraints=dataclasses.replace(BENCH_CONSTRAINTS, du_max=0.2, du_min=-0.2))
    run_closed_loop(st, _Plant(0.3), REF, Ts=0.01)
    be = st.controller.backend
    assert st.swaps >= 1
    assert be.setups == 1 and be.matrix_updates == st.swaps
    assert st.controller.qp.structure.P_dense[0, 0] == pytest.approx(2 * (st.controller.G[:, 0] @ st.controller.G[:, 0] + KW["lam"]))


def test_bad_arguments_are_refused():
    with pytest.raises(MPCTypeError, match="model"):
        SelfTuningDMC(np.ones(5), **KW)
    with pytest.raises(MPCValueError, match="improvement"):
        SelfTuningDMC(_sr(1.0), improvement=1.0, **KW)
    with pytest.raises(MPCValueError, match="u_min/u_max"):
        SelfTuningDMC(_sr(1.0), **{**KW, "u_max": 9.0}, constraints=BENCH_CONSTRAINTS)
    with pytest.raises(MPCValueError, match="window"):
        SelfTuningDMC(_sr(1.0), window=0, **KW)


def test_set_params_keeps_the_state_and_changes_the_dynamics():
    p0 = CylinderParams()
    a, b = PneumaticCylinder(p0, x0=0.2), PneumaticCylinder(p0, x0=0.2)
    for _ in range(20):
        a.step(6.5, 0.01), b.step(6.5, 0.01)
    state = a.state
    heavy = dataclasses.replace(p0, M=12.0, P_supply=p0.P_atm + 4e5, valve_gain=p0.valve_gain * 4 / 7)
    a.set_params(heavy)
    assert a.state[:2] == state[:2] and a.params is heavy and a.time == pytest.approx(b.time)
    assert a.state[2:] == tuple(min(P, heavy.P_supply) for P in state[2:])   # vented to the new supply
    ya = [a.step(6.5, 0.01) for _ in range(15)]
    yb = [b.step(6.5, 0.01) for _ in range(15)]
    assert ya[-1] < yb[-1] - 5.0          # less supply, more mass: the piston lags
    assert max(a.state[2], a.state[3]) <= heavy.P_supply
    with pytest.raises(PlantTypeError, match="params"):
        a.set_params({"M": 3.0})
