"""Measurements judged by the physics (issue 31): one rule (:class:`mpc.plausibility.Plausibility`)
for every controller family and both guards; spikes inside the old ±1e5 mm range are bad
samples, and no estimator learns from them."""

from __future__ import annotations

import copy
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from identification import RecursiveARX
from mpc import (
    BENCH_CONSTRAINTS, DMC, PD, BadMeasurementError, ExtendedKalmanFilter, LinkGuard,
    MPCValueError, NonlinearMPC, SelfTuningDMC, run_closed_loop,
)
from mpc.plausibility import Plausibility, SPEED_SAFETY, TOLERANCE_MM, bench_max_speed
from plant import CylinderParams

sys.path.insert(0, str(Path(__file__).parent))
from test_self_tuning import KW, REF, _Plant, _sr  # noqa: E402  (the linear plant of the self-tuning tests)

SPIKE = 9.0e4      # inside the old plausible range of ±1e5 mm


class _Spiky:
    """A plant whose measurement is off by ``SPIKE`` mm every ``every``-th sample."""

    def __init__(self, plant, every=50, amp=SPIKE):
        self.plant, self.every, self.amp, self.k = plant, every, amp, 0

    def step(self, u, Ts):
        y = self.plant.step(u, Ts)
        self.k += 1
        return y + self.amp if self.k % self.every == 0 else y


def test_the_bench_rule_is_the_stroke_and_the_terminal_speed():
    p = CylinderParams()
    v = bench_max_speed(p)
    assert v == pytest.approx(1000.0 * p.P_supply * p.A / p.B)     # viscous terminal speed binds
    rule = Plausibility.from_bench(p, 0.01)
    assert rule.max_step == pytest.approx(SPEED_SAFETY * v * 0.01 + TOLERANCE_MM)
    assert (rule.y_min, rule.y_max) == (-TOLERANCE_MM, 500.0 + TOLERANCE_MM)
    assert rule.reason(250.0 + SPIKE, last_good=250.0).startswith("outside the plausible range")
    assert rule.reason(250.0 + 1.1 * rule.max_step, last_good=250.0).startswith("jumps")
    assert rule.reason(250.0 + 1.9 * rule.max_step, last_good=250.0, gap=2) is None   # an outage widens it
    assert bench_max_speed(CylinderParams(B=0.0)) == pytest.approx(1000.0 * math.sqrt(2 * p.P_supply * p.A * p.L / p.M))


def test_the_model_rule_is_the_velocity_gain_times_half_the_command_range():
    sr = _sr(1.0)
    slope = sr.g[-1] - sr.g[-2]                # monotone increments: the largest is the last
    rule = Plausibility.from_model(sr, 0.0, 10.0)
    assert rule.max_step == pytest.approx(SPEED_SAFETY * 5.0 * slope + TOLERANCE_MM, rel=1e-6)
    assert Plausibility.from_model(sr, -math.inf, math.inf).max_step == math.inf
    assert DMC(sr, **KW).plausibility == rule
    with pytest.raises(MPCValueError, match="max_step must be > 0 mm"):
        Plausibility(max_step=0.0)
    with pytest.raises(MPCValueError, match="y_min must be < y_max"):
        Plausibility(1.0, 0.0)


def test_pd_refuses_an_implausible_measurement():
    pd = PD(kp=0.1)
    with pytest.raises(BadMeasurementError, match=r"^y = 1e\+300 mm is outside the plausible range"):
        pd.step(1e300, 250.0)
    assert pd.u_prev == 5.0


@pytest.mark.parametrize("make", [
    lambda: DMC(_sr(1.0), **KW),
    lambda: PD(kp=0.1, kd=0.002),
    lambda: SelfTuningDMC(_sr(1.0), **KW),
], ids=["dmc", "pd", "self-tuning"])
def test_spikes_inside_the_old_range_are_bad_samples_for_every_controller(make):
    tr = run_closed_loop(make(), _Spiky(_Plant(1.0)), REF[:600], Ts=0.01)
    spikes = np.arange(49, 600, 50)          # the loop's y_0 is the plant's first sample
    assert tr.bad_samples == spikes.size and np.all(tr.bad[spikes])
    assert np.max(np.abs(tr.y - 250.0)) < 100.0            # the controllers never saw a spike


def test_self_tuning_learns_nothing_from_spikes_and_swaps_in_no_model_from_their_windows():
    clean = SelfTuningDMC(_sr(1.0), **KW)
    run_closed_loop(clean, _Plant(0.3), REF, Ts=0.01)
    st = SelfTuningDMC(_sr(1.0), **KW)
    tr = run_closed_loop(st, _Spiky(_Plant(0.3)), REF[:-10], Ts=0.01)     # not ending on a spike
    assert st.held_samples == tr.bad_samples == REF.size // 50 - 1
    assert st.estimator.skipped["untrusted"] == st.held_samples * (st.estimator.na + 2)
    assert st.estimator.gain == pytest.approx(clean.estimator.gain, rel=0.2)  # learnt from clean samples only
    assert st.swaps == 0           # every record of 421 samples holds a spike: no swap on its evidence


def test_self_tuning_stepped_by_hand_rejects_a_spike_itself():
    st = SelfTuningDMC(_sr(1.0), **KW)
    plant, y = _Plant(0.3), 250.0
    for k in range(390):
        spike = k % 50 == 49
        if spike:        # what the DMC does on its own prediction
            u_pred = copy.deepcopy(st.controller).step(st.predict_output(), float(REF[k]))
        u = st.step(y + SPIKE if spike else y, float(REF[k]))
        if spike:
            assert u == u_pred
        y = plant.step(u, 0.01)
    assert st.held_samples == 7
    assert st.estimator.skipped["untrusted"] == 7 * (st.estimator.na + 2)


def test_a_few_early_spikes_only_delay_the_swap():
    st = SelfTuningDMC(_sr(1.0), **KW)
    spiky = _Spiky(_Plant(0.3), every=60)
    plant = type("P", (), {"step": lambda self, u, Ts: spiky.step(u, Ts) if spiky.k < 180 else
                           spiky.plant.step(u, Ts)})()
    run_closed_loop(st, plant, REF, Ts=0.01)
    assert st.held_samples == 3 and st.swaps >= 1
    record = st.window + st.p + st.controller.N + 1
    assert min(k for k, _, _ in st.swap_log) > 180 + record


def test_an_untrusted_sample_is_not_learnt_from_until_it_leaves_the_regressor():
    est = RecursiveARX(1, 2, 1, 0.995, integrating=True, u_offset=5.0)
    rng = np.random.default_rng(0)
    y, seen = 0.0, []
    for k in range(200):
        u = 5.0 + rng.choice([-2.0, 2.0])
        y += 0.5 * (u - 5.0) + rng.normal(0.0, 0.05)
        before = est.theta.copy()
        est.update(u, y, trusted=k != 100)
        if 100 <= k < 100 + est.na + 2:
            seen.append(np.array_equal(before, est.theta))
    assert seen == [True] * (est.na + 2) and est.skipped["untrusted"] == est.na + 2


def test_link_guard_judges_by_the_controllers_rule():
    pd = PD(kp=0.1)
    g = LinkGuard(pd, max_losses=5)
    assert g.rule == pd.plausibility
    assert g.admit(250.0) == 250.0
    assert g.admit(250.0 + 300.0) == 250.0          # a 300 mm jump in one sample: held
    assert g.counts["invalid"] == 1 and g.substituted == 1
    assert g.admit(260.0) == 260.0


def test_link_guard_tells_the_self_tuning_dmc_of_a_stand_in():
    st = SelfTuningDMC(_sr(1.0), **KW)
    g = LinkGuard(st, max_losses=5)
    st.step(g.admit(250.0), 250.0)
    y = g.admit(250.0 + SPIKE)
    st.step(y, 250.0)
    assert st.held_samples == 1


@pytest.fixture(scope="module")
def ekf_nmpc():
    p = CylinderParams()
    nmpc = NonlinearMPC(p, horizon=5, Ts=0.01, constraints=BENCH_CONSTRAINTS, solver="rti", jit=False)
    return nmpc, ExtendedKalmanFilter(p, 0.01, x0_guess=(0.25, 0.0, 4.5e5, 4.5e5))


def test_the_ekf_adapter_predicts_only_on_a_jump_the_bench_cannot_make(ekf_nmpc):
    nmpc, ekf = ekf_nmpc
    nmpc.reset(5.0)
    ekf.reset()
    nmpc.estimator = ekf
    ctl = nmpc
    assert ctl.plausibility == Plausibility.from_bench(CylinderParams(), 0.01)
    ctl.step(250.0, 250.0)
    n = ekf.n_updates
    ctl.step(250.0 + 200.0, 250.0)
    assert ctl.estimator.rejected == 1 and ekf.n_updates == n and abs(ctl.estimator.estimates[-1][0] - 0.25) < 0.01
    with pytest.raises(BadMeasurementError):
        ctl.step(1e300, 250.0)


def test_self_tuning_still_refuses_a_measurement_outside_the_plausible_range():
    st = SelfTuningDMC(_sr(1.0), **KW)
    st.step(250.0, 250.0)
    with pytest.raises(BadMeasurementError):
        st.step(math.nan, 250.0)
    with pytest.raises(BadMeasurementError):
        st.step(1e9, 250.0)
    assert st.held_samples == 0
