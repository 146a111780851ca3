"""The equation functions of plant.physics (eqs 5-10, Table I), on floats."""

import math

import numpy as np
import pytest

from plant import CylinderParams
from plant import physics as ph

P = CylinderParams()
p = P.as_array()


def test_eq10_reference_pressure_is_atmospheric_in_dead_zone_and_affine_above():
    assert ph.reference_pressure(0.0, p) == P.P_atm
    assert ph.reference_pressure(P.valve_deadzone, p) == P.P_atm
    assert ph.reference_pressure(5.0, p) == pytest.approx(P.valve_offset + P.valve_gain * 5.0)
    # continuous at the dead zone edge
    eps = 1e-9
    assert ph.reference_pressure(P.valve_deadzone + eps, p) == pytest.approx(P.P_atm, abs=1e-3)


def test_eq10_reference_pressure_saturates_at_the_supply():
    low = CylinderParams(P_supply=101325 + 0.6e6)
    q = low.as_array()
    # eq 10 reaches the supply at u* = a_o + (P_supply − P_atm)/b (= 8.87 V here)
    u_star = low.valve_deadzone + (low.P_supply - low.P_atm) / low.valve_gain
    assert u_star == pytest.approx(8.8714, abs=1e-3)
    assert ph.reference_pressure(u_star - 0.5, q) == pytest.approx(
        low.P_atm + low.valve_gain * (u_star - 0.5 - low.valve_deadzone))
    assert ph.reference_pressure(u_star - 0.5, q) < low.P_supply
    for u in (u_star + 1e-6, 9.5, low.u_max):
        assert ph.reference_pressure(u, q) == low.P_supply
    # the default bench never reaches the saturation (eq 10 unchanged over 0..u_max)
    assert ph.reference_pressure(P.u_max, p) == pytest.approx(
        P.P_atm + P.valve_gain * (P.u_max - P.valve_deadzone))
    assert ph.reference_pressure(P.u_max, p) < P.P_supply


def test_siso_mapping_drives_valves_in_opposition():
    assert ph.valve_commands(6.5, p) == (6.5, 3.5)
    u1, u2 = ph.valve_commands(5.0, p)
    assert u1 == u2 == 5.0


def test_eq9_valve_area_is_proportional_then_clipped():
    assert ph.valve_area(4.0e5 + 1e4, 4.0e5, p) == pytest.approx(P.k_valve * 1e4)
    assert ph.valve_area(8e5, 1e5, p) == P.S_max
    assert ph.valve_area(1e5, 8e5, p) == -P.S_max


def test_table1_upstream_downstream_pressures():
    Pi = 3.0e5
    assert ph.port_pressures(1e-7, Pi, p) == (P.P_supply, pytest.approx(0.9 * Pi))
    assert ph.port_pressures(-1e-7, Pi, p) == (Pi, pytest.approx(0.9 * P.P_atm))


def _y_choked_eq8a(g):
    return math.sqrt(g / (g + 1.0)) * math.sqrt((2.0 / (g + 1.0)) ** (2.0 / (g - 1.0)))


def _y_sub_eq8b(r, g):
    return math.sqrt(g / (g - 1.0)) * math.sqrt(r ** (2.0 / g) - r ** ((g + 1.0) / g))


def test_flow_coefficient_is_continuous_at_r_crit_and_matches_eq8a():
    rc = P.r_crit
    below = ph.flow_coefficient(rc - 1e-9, p)
    above = ph.flow_coefficient(rc + 1e-9, p)
    assert abs(above - below) < 1e-8
    # the choked branch is eq 8a's constant (to 1e-6: r_crit = 0.528 vs 0.5283 exact)
    assert ph.flow_coefficient(0.1, p) == pytest.approx(_y_choked_eq8a(P.gamma), rel=1e-6)
    assert ph.flow_coefficient(0.0, p) == ph.flow_coefficient(0.3, p)


def test_flow_coefficient_follows_eq8b_above_r_crit_and_vanishes_at_one():
    for r in (0.55, 0.7, 0.9, 0.99):
        assert ph.flow_coefficient(r, p) == pytest.approx(_y_sub_eq8b(r, P.gamma), rel=1e-12)
    assert ph.flow_coefficient(1.0, p) == 0.0
    assert ph.flow_coefficient(1.2, p) == 0.0  # no reverse flow
    ys = [ph.flow_coefficient(r, p) for r in np.linspace(P.r_crit, 1.0, 50)]
    assert np.all(np.diff(ys) < 0)  # decreasing in r on the subsonic branch


def test_flow_coefficient_is_continuous_for_any_r_crit():
    q = CylinderParams(r_crit=0.3).as_array()
    assert abs(ph.flow_coefficient(0.3 - 1e-9, q) - ph.flow_coefficient(0.3 + 1e-9, q)) < 1e-7


def test_eq7_flow_function_equals_textbook_choked_mass_flux_times_gamma_R_T_over_A():
    # choked mass flux per area: Pu sqrt(g/(R T)) (2/(g+1))^((g+1)/(2(g-1)))
    g, R, T, A = P.gamma, P.R, P.T, P.A
    Pu, Pd = P.P_supply, 0.9 * 2e5
    mdot_per_area = Pu * math.sqrt(g / (R * T)) * (2 / (g + 1)) ** ((g + 1) / (2 * (g - 1)))
    assert ph.flow_function(Pu, Pd, p) == pytest.approx(g * R * T * mdot_per_area / A, rel=1e-6)


def test_valve_term_fills_below_reference_and_vents_above():
    Pref = ph.reference_pressure(6.0, p)
    assert ph.valve_term(6.0, Pref - 1e4, p) > 0
    assert ph.valve_term(6.0, Pref + 1e4, p) < 0
    assert ph.valve_term(6.0, Pref, p) == 0.0


def test_eq5_pressure_rates_with_valves_closed_are_adiabatic_compression():
    Pref1 = ph.reference_pressure(5.0, p)
    x, v = 0.1, 0.3
    dP1, dP2 = ph.pressure_rates(x, v, Pref1, Pref1, 5.0, p)
    assert dP1 == pytest.approx(-P.gamma * Pref1 * v / (P.x01 + x))
    assert dP2 == pytest.approx(P.gamma * Pref1 * v / (P.L + P.x02 - x))


def test_friction_factor_peaks_at_bump_centres():
    assert ph.friction_factor(0.12, p) == pytest.approx(1.4, abs=1e-6)
    assert ph.friction_factor(0.38, p) == pytest.approx(1.4, abs=1e-6)
    assert ph.friction_factor(0.25, p) == pytest.approx(1.0, abs=1e-12)
    assert ph.friction_factor(0.14, p) == pytest.approx(1 + 0.4 * math.exp(-1), abs=1e-9)


def test_eq3_4_piston_acceleration_balances_forces():
    a = ph.piston_acceleration(0.2, 5e5, 4e5, 60.0, p)
    assert a == pytest.approx((P.A * 1e5 - 60.0 - P.B * 0.2) / P.M)
    F = ph.coulomb_friction(-0.1, 0.25, p)
    assert F == pytest.approx(-P.F_c)
    assert ph.smooth_coulomb_friction(1.0, 0.25, 0.01, p) == pytest.approx(P.F_c)
    assert ph.static_friction_limit(0.12, p) == pytest.approx(1.4 * P.F_s, rel=1e-6)


def test_bind_rejects_unknown_primitive_names():
    from plant import PlantValueError

    with pytest.raises(PlantValueError, match=r"\bunknown\b"):
        ph.bind({"cos": math.cos})
