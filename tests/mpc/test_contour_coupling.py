"""The study of where the gantry's contour error comes from (the axes or their coupling)."""

from __future__ import annotations

import numpy as np
import pytest

from mpc.experiments.contour import INDEPENDENT, MULTIVARIABLE, ContourSettings
from mpc.experiments.contour_coupling import (SMALL_SUPPLY, _bench, _ReceiverLog, coupling_study, coupling_table,
                                              cross_term_ratio)
from plant import SupplyParams

from mpc import StepResponse

from _mpc_linear_plant import LinearPlant, integrating_plant


@pytest.mark.parametrize("coupling", [0.0, 0.05, 0.2])
def test_the_cross_term_ratio_is_the_coupling_of_a_known_model(coupling):
    """Integrating axes of 2 and 3 mm per sample per V, a cross pair of ``coupling`` times the
    smaller (2): the ratio is ``coupling``."""
    axis = integrating_plant().model(80)
    fast = LinearPlant([0.6, 0.0], np.convolve([1.0, -1.0], [1.0, -0.8])).model(80)
    cross = None if coupling == 0.0 else LinearPlant([0.4 * coupling, 0.0], np.convolve([1.0, -1.0], [1.0, -0.8])).model(80)
    sr = StepResponse.from_pairs([[axis, cross], [None, fast]])
    assert cross_term_ratio(sr) == pytest.approx(coupling, rel=1e-6, abs=1e-12)


def test_the_small_supply_sags_when_both_valves_open_and_the_ideal_one_does_not():
    lows = {}
    for name, supply in (("nominal", SupplyParams()), ("small", SMALL_SUPPLY), ("ideal", SupplyParams.constant())):
        bench = _bench(supply)
        bench.reset(np.array([0.25, 0.25]))
        log = _ReceiverLog(bench)
        for _ in range(30):
            log.step([7.0, 3.0])
        lows[name] = min(log.pressure) / 1e5
    assert lows["ideal"] == pytest.approx(SupplyParams().P_compressor / 1e5)
    assert lows["small"] < lows["nominal"] - 1.0 < lows["ideal"] - 1.0


def test_the_study_runs_each_controller_on_the_gantry_and_its_ideal_twin():
    rows = coupling_study(ContourSettings(seed=0, cycles=2), frequency=1.0, supplies=("nominal",))
    assert [(r.supply, r.coupled, r.controller) for r in rows] == [
        ("nominal", True, MULTIVARIABLE), ("nominal", True, INDEPENDENT), ("nominal", False, MULTIVARIABLE),
        ("nominal", False, INDEPENDENT), ("ideal", False, MULTIVARIABLE), ("ideal", False, INDEPENDENT)]
    twin = [r for r in rows if not r.coupled]
    assert all(r.p_min == pytest.approx(SupplyParams().P_compressor / 1e5) for r in twin)
    assert all(r.p_min < twin[0].p_min for r in rows if r.coupled)
    assert all(0.0 < r.contour_max < 5.0 and np.isfinite(r.contour_rms) for r in rows)
    assert "receiver min" in coupling_table(rows).to_markdown()
