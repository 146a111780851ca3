"""The adaptation experiment (issue 12) on the bench: the self-tuning DMC near the oracle on
the last pass, and a small version of the random-change study (the 20-change one is
docs/make_self_tuning.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from identification import identify_plant
from mpc.experiments import changed_params, run_adaptation_demo, run_adaptation_study
from plant import CylinderParams, PneumaticCylinder


@pytest.fixture(scope="module")
def models():
    nominal = identify_plant(PneumaticCylinder(CylinderParams()), Ts=0.01, seed=0).step_response
    oracle = identify_plant(PneumaticCylinder(changed_params()), Ts=0.01, seed=0).step_response
    return nominal, oracle


def test_self_tuning_reaches_the_oracle_on_the_last_pass(models):
    res = run_adaptation_demo(nominal=models[0], oracle=models[1], include_nmpc=False)
    fixed, st, orc = res.row("fixed"), res.row("self-tuning"), res.row("oracle")
    assert st.swaps >= 1
    assert st.passes[-1].iae <= 1.10 * orc.passes[-1].iae
    assert st.passes[-1].overshoot <= 10.0
    assert st.passes[-1].iae < fixed.passes[-1].iae
    assert st.u_violations == st.y_violations == 0
    assert "IAE after 2" in res.table().to_markdown()


def test_small_random_change_study(models):
    study = run_adaptation_study(2, seed=1, nominal=models[0])
    for row in study.self_tuning:
        assert np.all(np.isfinite(row.trajectory.y)) and np.all(np.isfinite(row.trajectory.u))
        assert row.u_violations == row.y_violations == 0
        assert np.abs(row.trajectory.e[-50:]).max() < 20.0          # no divergence: settled at the end
    assert np.all(study.ratios() <= 1.05)
    assert len(study.table().rows) == 2


def test_changed_params_scales_the_valve_span_with_the_supply():
    p = changed_params(payload=5.0, supply_gauge=3.5, friction_scale=(1.2, 2.0))
    base = CylinderParams()
    assert p.M == 5.0 and p.P_supply - p.P_atm == pytest.approx(3.5e5)
    assert p.valve_gain == pytest.approx(base.valve_gain * 3.5e5 / (base.P_supply - base.P_atm))
    assert p.F_s == pytest.approx(1.2 * base.F_s) and p.F_c == p.F_s     # Coulomb capped at static
    assert not math.isnan(p.valve_offset)
