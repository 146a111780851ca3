"""``set_applied``: a controller told the command the plant really has (a lost command over
a link) keeps a model history of what the plant received and moves from it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from identification import RecursiveARX
from mpc import PD, BENCH_CONSTRAINTS, ConstrainedDMC, DMC, MPCValueError, SelfTuningDMC, StepResponse

N = 40
G = 20.0 * (1.0 - np.exp(-np.arange(1, N + 1) / 8.0))          # mm per V, settles within N


def _stable():
    return StepResponse(G, Ts=0.01, integrating=False)


def _integrating():
    return StepResponse(np.cumsum(np.linspace(0.05, 0.5, N)), Ts=0.01, integrating=True)


def _controllers(model):
    return [DMC(model, p=20, m=5, lam=5.0, u0=5.0, u_min=0.0, u_max=10.0),
            ConstrainedDMC(model, p=20, m=5, lam=5.0, constraints=BENCH_CONSTRAINTS, u0=5.0)]


class _FIRPlant:
    """``y(t) = 200 + Σ_i g_min(i, N)·Δu(t − i)``: exactly the stable model, fed the
    commands it really receives."""

    def __init__(self):
        self.moves, self.u = [], 5.0

    def apply(self, u):
        self.moves.append(u - self.u)
        self.u = u

    def y(self):
        d = np.asarray(self.moves[::-1])
        g = np.concatenate([G, np.full(max(d.size - N, 0), G[-1])])[: d.size]
        return 200.0 + float(g @ d)


@pytest.mark.parametrize("told", [True, False])
@pytest.mark.parametrize("k", [0, 1])
def test_told_the_applied_commands_the_model_predicts_the_plant_exactly(k, told):
    """An exact model, a plant that misses 30 % of the commands (holds the last one):
    told, the controller's one-step prediction equals the plant's output to rounding;
    not told (the independent answer), it is wrong."""
    ctl, plant, rng = _controllers(_stable())[k], _FIRPlant(), np.random.default_rng(3)
    errors = []
    for t in range(300):
        y = plant.y()
        if t > 0:
            errors.append(abs(ctl.predict_output() - y))
        u = ctl.step(y, 230.0 if t < 150 else 180.0)
        lost = rng.random() < 0.3
        plant.apply(plant.u if lost else u)       # a lost command: the plant holds the last one
        if lost and told:
            ctl.set_applied(plant.u)
    if told:
        assert max(errors) < 1e-9
    else:
        assert max(errors) > 0.1


@pytest.mark.parametrize("make", [_stable, _integrating])
@pytest.mark.parametrize("k", [0, 1])
def test_the_history_holds_the_applied_moves_and_the_recursion_matches_eq_15(make, k):
    ctl, rng = _controllers(make())[k], np.random.default_rng(0)
    applied, y = [5.0], 100.0
    for _ in range(90):
        y += rng.normal()
        u = ctl.step(float(y), 150.0)
        if rng.random() < 0.3:
            ctl.set_applied(applied[-1])
            assert ctl.u_prev == applied[-1]
        applied.append(ctl.u_prev)
    assert np.allclose(ctl.du_past, np.diff(applied)[::-1][:N], rtol=0, atol=1e-12)
    # the recursive state against the stateless free response on that history
    fr = ctl.free_response(y + 1.0, ctl.du_past, ctl.y_prev)
    assert np.allclose(ctl._predict_free(y + 1.0), fr, rtol=0, atol=1e-9)


def test_the_constrained_dmc_moves_from_the_applied_command():
    ctl = _controllers(_stable())[1]
    ctl.step(200.0, 400.0)
    u1 = ctl.step(200.0, 400.0)                     # ramping up at the slew limit
    ctl.set_applied(u1 - 0.5)                       # the plant still holds the command before
    u2 = ctl.step(200.0, 400.0)
    assert u2 - (u1 - 0.5) == pytest.approx(0.5) and u2 <= u1 + 1e-12


def test_before_the_first_step_it_sets_the_initial_command():
    ctl = _controllers(_stable())[0]
    ctl.set_applied(6.0)
    assert ctl.u_prev == 6.0 and not np.any(ctl.du_past)
    assert ctl.step(200.0, 200.0) == pytest.approx(6.0)           # y = w, no history: no move


@pytest.mark.parametrize("bad", [math.nan, math.inf, -0.1, 10.5])
def test_a_bad_applied_command_is_refused_and_changes_nothing(bad):
    for ctl in _controllers(_stable()) + [PD(kp=0.1, u0=5.0, u_min=0.0, u_max=10.0)]:
        ctl.step(200.0, 220.0)
        before = (ctl.u_prev, ctl.du_past.tolist() if hasattr(ctl, "du_past") else None)
        with pytest.raises(MPCValueError, match="u"):
            ctl.set_applied(bad)
        assert (ctl.u_prev, ctl.du_past.tolist() if hasattr(ctl, "du_past") else None) == before


def test_pd_records_the_applied_command_but_computes_from_the_error():
    pd = PD(kp=0.1, u0=5.0, u_min=0.0, u_max=10.0)
    a = pd.step(200.0, 210.0)
    pd.set_applied(5.0)
    assert pd.u_prev == 5.0 and pd.step(200.0, 210.0) == a


def test_self_tuning_dmc_passes_it_to_the_controller_and_the_estimator():
    st = SelfTuningDMC(StepResponse.from_tf([0.0, 0.2, 0.1], [1.0, -1.5, 0.5], N=N), p=20, m=5, lam=5.0,
                       u0=5.0, u_min=0.0, u_max=10.0)
    st.step(200.0, 210.0)
    u = st.step(201.0, 210.0)
    st.set_applied(5.0 + (u - 5.0) / 2)
    assert st.u_prev == 5.0 + (u - 5.0) / 2
    assert st._u_hist[-1] == st.u_prev


def test_recursive_arx_replaces_the_last_input_of_its_regressor():
    a, b = RecursiveARX(2, 2, 1, u_offset=5.0), RecursiveARX(2, 2, 1, u_offset=5.0)
    for t, (u, y) in enumerate([(5.5, 1.0), (6.0, 1.2), (6.5, 1.6)]):
        a.update(u, y)
        b.update(5.8 if t == 2 else u, y)
    a.replace_last_input(5.8)
    a.update(6.0, 2.0)
    b.update(6.0, 2.0)
    assert np.array_equal(a._regressor(), b._regressor())
    assert list(a._du) == list(b._du)
