"""CylinderParams: the documented defaults, derived properties, array export, validation."""

import dataclasses
import math
import re

import numpy as np
import pytest

from plant import CylinderParams, PlantTypeError, PlantValueError
from plant import params as pp

DOC_DEFAULTS = dict(
    D=0.032, L=0.5, x01=0.02, x02=0.02, M=2.0, B=200.0, F_s=80.0, F_c=60.0, v_stick=1e-3,
    friction_bumps=((0.12, 0.02, 0.4), (0.38, 0.02, 0.4)), P_supply=8.013e5,
    P_atm=1.01325e5, T=293.15, R=287.0, gamma=1.4, r_crit=0.528, downstream_factor=0.9,
    valve_gain=0.07e6, valve_deadzone=0.3, S_max=5e-6, k_valve=1e-10, u_max=10.0,
    resolution=1e-3, noise_std=0.0,
    # bench realism beyond the paper (issue 13), off by default: the paper's model
    valve_tau=0.0, delay_samples=0,
)


def test_fields_and_defaults_are_exactly_those_of_plant_parameters_md():
    p = CylinderParams()
    assert tuple(DOC_DEFAULTS) == tuple(f.name for f in dataclasses.fields(p))
    for name, value in DOC_DEFAULTS.items():
        assert getattr(p, name) == value, name


def test_derived_area_and_valve_offset_make_eq10_continuous():
    p = CylinderParams()
    assert p.A == pytest.approx(8.042e-4, rel=1e-3)
    assert p.valve_offset + p.valve_gain * p.valve_deadzone == pytest.approx(p.P_atm)


def test_params_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        CylinderParams().M = 3.0  # type: ignore[misc]


def test_array_export_follows_the_index_constants():
    p = CylinderParams(friction_bumps=((0.1, 0.03, 0.2),))
    a = p.as_array()
    assert a.dtype == np.float64
    assert a[pp.I_A] == p.A and a[pp.I_M] == p.M and a[pp.I_VOFF] == p.valve_offset
    assert a[pp.I_UMAX] == p.u_max and a[pp.I_KV] == p.k_valve
    assert a[pp.I_NBUMPS] == 1.0
    assert tuple(a[pp.I_BUMPS:]) == (0.1, 0.03, 0.2)
    assert len(pp.PARAM_NAMES) == pp.N_FIXED == pp.I_BUMPS
    assert p.as_tuple() == tuple(a.tolist())


BAD_VALUES = [
    ("D", 0.0), ("D", -0.01), ("L", 0.0), ("x01", 0.0), ("x02", -1.0), ("M", 0.0),
    ("B", -1.0), ("F_s", -1.0), ("F_c", -1.0), ("v_stick", 0.0), ("P_atm", 0.0),
    ("P_supply", -5.0), ("T", 0.0), ("R", 0.0), ("gamma", 1.0), ("gamma", 0.5),
    ("r_crit", 0.0), ("r_crit", 1.0), ("downstream_factor", 0.0),
    ("downstream_factor", 1.1), ("valve_gain", 0.0), ("valve_deadzone", -0.1),
    ("S_max", 0.0), ("k_valve", 0.0), ("u_max", 0.0), ("resolution", -1e-3),
    ("noise_std", -0.1), ("M", math.nan), ("L", math.inf),
]


@pytest.mark.parametrize("field,value", BAD_VALUES)
def test_out_of_range_field_raises_value_error_naming_it(field, value):
    with pytest.raises(PlantValueError, match=rf"\b{re.escape(field)}\b"):
        CylinderParams(**{field: value})


@pytest.mark.parametrize("field,value", [("M", "2"), ("L", None), ("B", True)])
def test_non_numeric_field_raises_type_error_naming_it(field, value):
    with pytest.raises(PlantTypeError, match=rf"\b{re.escape(field)}\b"):
        CylinderParams(**{field: value})


def test_coulomb_above_static_friction_is_rejected():
    with pytest.raises(PlantValueError, match="F_c must be <= F_s"):
        CylinderParams(F_s=50.0, F_c=60.0)
    CylinderParams(F_s=60.0, F_c=60.0)  # equality allowed


def test_supply_not_above_atmosphere_is_rejected():
    with pytest.raises(PlantValueError, match="P_supply must be > P_atm"):
        CylinderParams(P_supply=1.0e5, P_atm=1.01325e5)


def test_deadzone_must_be_inside_the_command_range():
    with pytest.raises(PlantValueError, match=r"\bvalve_deadzone\b"):
        CylinderParams(valve_deadzone=10.0)


def test_a_lower_supply_is_accepted_without_retuning_the_valve_gain():
    # issue 18: 0.6 MPa gauge used to be refused because b·(u_max − a_o) > P_supply − P_atm;
    # the reference pressure now saturates at the supply (plant.physics.reference_pressure)
    P = CylinderParams(P_supply=101325 + 0.6e6)
    assert P.P_supply == 101325 + 0.6e6
    assert P.valve_gain == CylinderParams().valve_gain
    CylinderParams(valve_gain=0.1e6)  # the same case, reached by a larger gain


@pytest.mark.parametrize("bumps,match", [
    (((0.1, 0.02),), "triple"),
    (((0.1, 0.0, 0.4),), "width"),
    (((0.1, 0.02, -0.1),), "gain"),
    (((0.1, math.nan, 0.4),), "width"),
    ((("a", 0.02, 0.4),), "centre"),
])
def test_malformed_friction_bumps_are_rejected(bumps, match):
    with pytest.raises((PlantValueError, PlantTypeError), match=rf"\b{re.escape(match)}\b"):
        CylinderParams(friction_bumps=bumps)


def test_friction_bumps_must_be_a_sequence():
    with pytest.raises(PlantTypeError, match=r"\bfriction_bumps\b"):
        CylinderParams(friction_bumps=3.0)
    with pytest.raises(PlantTypeError, match=r"friction_bumps\[0\]"):
        CylinderParams(friction_bumps=(1.0,))


def test_bumps_are_normalised_to_float_tuples_and_empty_is_allowed():
    p = CylinderParams(friction_bumps=[[0.2, 0.05, 1]])
    assert p.friction_bumps == ((0.2, 0.05, 1.0),)
    assert CylinderParams(friction_bumps=()).as_array()[pp.I_NBUMPS] == 0.0
