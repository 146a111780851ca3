"""The gantry's new equations (plant.physics) against textbook forms written here, and the
receiver's integration step."""

import math

import numpy as np
import pytest

from plant import CylinderParams, PlantValueError, PneumaticGantry, SupplyParams
from plant import physics as ph


def _orifice_mass_flow(S, P_u, P_d, p):
    """ṁ = S·P_u·sqrt(2/(R T))·sqrt(γ/(γ−1))·sqrt(r^(2/γ) − r^((γ+1)/γ)), r = max(P_d/P_u, r_crit)."""
    g, R, T = p.gamma, p.R, p.T
    r = min(max(P_d / P_u, p.r_crit), 1.0)
    Y = math.sqrt(g / (g - 1.0)) * math.sqrt(max(r ** (2.0 / g) - r ** ((g + 1.0) / g), 0.0))
    return S * P_u * math.sqrt(2.0 / (R * T)) * Y


@pytest.mark.parametrize("P_r, P_i", [(8.013e5, 1.2e5), (8.013e5, 6.5e5), (5.0e5, 4.8e5), (7.0e5, 2.0e5)])
def test_a_filling_valve_draws_the_orifice_mass_flow_of_eqs_7_8(P_r, P_i):
    params = CylinderParams()
    p = params.as_array()
    p[ph.I_PSUP] = P_r
    S = min(params.k_valve * (P_r - P_i), params.S_max)                      # eq 9, fully commanded
    expected = _orifice_mass_flow(S, P_r, params.downstream_factor * P_i, params)
    draw = ph.supply_draw(ph.valve_flow(P_r, P_i, p), 0.0, p)
    assert draw == pytest.approx(expected, rel=1e-12)
    assert ph.supply_draw(ph.valve_flow(params.P_atm, P_i, p), 0.0, p) == 0.0   # venting draws nothing


def test_the_supply_line_and_the_receiver_rate():
    params = CylinderParams()
    p = params.as_array()
    for P_r in (2e5, 5e5, 7.9e5):
        flow = ph.supply_line_flow(8.013e5, P_r, 4e-6, p)
        assert flow == pytest.approx(_orifice_mass_flow(4e-6, 8.013e5, P_r, params), rel=1e-12)
    assert ph.supply_line_flow(8.013e5, 8.013e5, 4e-6, p) == 0.0
    assert ph.receiver_pressure_rate(2e-3, 5e-4, 1e-3, p) == pytest.approx(params.R * params.T * 1.5e-3 / 1e-3)


def test_a_small_receiver_is_integrated_with_a_shorter_step_and_a_tiny_one_refused():
    small = PneumaticGantry([CylinderParams()] * 2, supply=SupplyParams(V_receiver=1e-5))
    assert small.h_max < PneumaticGantry([CylinderParams()] * 2).h_max
    rng = np.random.default_rng(3)
    r = small.simulate(np.repeat(rng.uniform(2.0, 8.0, size=(40, 2)), 10, axis=0))
    assert np.all(np.isfinite(r.receiver)) and r.receiver.max() <= 8.013e5 and r.receiver.min() > 1.5e5
    with pytest.raises(PlantValueError, match="V_receiver"):
        PneumaticGantry([CylinderParams()] * 2, supply=SupplyParams(V_receiver=1e-9))
