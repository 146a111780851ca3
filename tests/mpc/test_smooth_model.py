"""The smooth CasADi model of mpc.nmpc against the simulator and the shared physics."""

import math

import numpy as np
import pytest

from plant import CylinderParams, PneumaticCylinder
from plant import physics as ph

from mpc.errors import MPCTypeError, MPCValueError
from mpc.nmpc import STATE_SCALE, SmoothCylinderModel, Smoothing

PARAMS = CylinderParams()


@pytest.fixture(scope="module")
def model():
    return SmoothCylinderModel(PARAMS)


def _run_both(model, x0, u_seq, Ts=0.01):
    cyl = PneumaticCylinder(PARAMS, x0=x0)
    s0 = cyl.state
    sim = []
    for u in u_seq:
        cyl.step(u, Ts)
        sim.append(cyl.state)
    return np.array(sim), model.simulate(s0, u_seq, Ts, substeps=4)


@pytest.mark.parametrize(
    "x0, u_seq",
    [
        (0.25, [6.5] * 30),                          # 0.3 s extending, mid stroke
        (0.30, [3.5] * 30),                          # retracting
        (0.20, [6.0] * 15 + [4.0] * 25),             # reversal at 0.15 s
        (0.15, [7.0] * 10 + [5.0] * 10 + [3.0] * 20),  # across the friction bump at 0.12 m
    ],
)
def test_smooth_model_predicts_simulator_within_2mm_over_03_to_04_s(model, x0, u_seq):
    # Commands at least 1 V away from neutral: outside the stiction dead band (~0.7 V),
    # where the model's smooth Coulomb friction is the simulator's sliding friction.
    sim, pred = _run_both(model, x0, u_seq)
    assert np.max(np.abs(pred[:, 0] - sim[:, 0])) < 2e-3          # m
    assert np.max(np.abs(pred[:, 1] - sim[:, 1])) < 0.05          # m/s (breakaway: stiction holds the first sample)
    assert np.max(np.abs(pred[:, 2:] - sim[:, 2:])) < 0.05e5      # Pa (0.05 bar)
    # and the motion is real: the piston travelled tens of mm
    assert np.ptp(sim[:, 0]) > 0.02


def test_smooth_model_is_the_shared_rhs_away_from_the_switches():
    # With tiny smoothing widths the model equals plant.physics.rhs (float primitives,
    # Coulomb friction) at states away from every switch: one source of truth.
    m = SmoothCylinderModel(PARAMS, Smoothing(v_friction=1e-6, u_deadzone=1e-6, area=1e-6, minmax=1e-6))
    p = PARAMS.as_array()
    for x, v, P1, P2, u in [(0.25, 0.2, 5.0e5, 3.5e5, 6.0), (0.1, -0.3, 3.0e5, 5.0e5, 3.7),
                            (0.4, 0.05, 4.4e5, 4.2e5, 5.3)]:
        F_df = ph.coulomb_friction(v, x, p)
        ref = np.array(ph.rhs(x, v, P1, P2, u, F_df, p))
        got = np.asarray(m.rhs_si([x, v, P1, P2], u)).ravel()
        np.testing.assert_allclose(got, ref, rtol=1e-4, atol=1e-6 * np.abs(ref).max())


def test_smooth_model_rhs_is_finite_and_differentiable_at_the_switches(model):
    import casadi as ca

    z = ca.SX.sym("z", 4)
    u = ca.SX.sym("u")
    jac = ca.Function("j", [z, u], [ca.jacobian(model.rhs(z, u), ca.vertcat(z, u))])
    Pn = ph.reference_pressure(5.0, PARAMS.as_array())
    # at rest (v = 0: friction sign), at the pressure equilibrium (S = 0: filling/venting),
    # at the dead zone (u2 = a_o) and at the clip corner
    for state, uu in [((0.25, 0.0, Pn, Pn), 5.0), ((0.25, 0.0, 4e5, 4e5), 9.7),
                      ((0.25, 0.0, Pn + 0.05e6, Pn), 5.0)]:
        J = np.asarray(jac(np.asarray(state) / STATE_SCALE, uu))
        assert np.all(np.isfinite(J))


def test_scaling_round_trip_and_output(model):
    s = np.array([0.123, -0.2, 4.1e5, 3.3e5])
    z = model.to_scaled(s)
    assert np.all(np.abs(z) < 10)
    np.testing.assert_allclose(model.from_scaled(z), s)
    assert math.isclose(float(model.output_mm(z)), 123.0)


def test_bad_arguments_raise_named_errors(model):
    with pytest.raises(MPCValueError, match=r"^v_friction "):
        Smoothing(v_friction=0.0)
    with pytest.raises(MPCTypeError, match=r"^area "):
        Smoothing(area="wide")
    with pytest.raises(MPCTypeError, match=r"^params "):
        SmoothCylinderModel({"M": 2.0})
    with pytest.raises(MPCValueError, match=r"^Ts "):
        model.discretize(-0.01)
    with pytest.raises(MPCValueError, match=r"^substeps "):
        model.discretize(0.01, substeps=0)


def test_force_disturbance_enters_the_acceleration_only(model):
    # F_d is an extra force on the piston: dv/dt grows by F_d/M, nothing else changes
    s = np.array([0.2, 0.1, 4.5e5, 4.0e5])
    base = np.asarray(model.rhs_si(s, 6.0)).ravel()
    pushed = np.asarray(model.rhs_si_d(s, 6.0, 30.0)).ravel()
    assert pushed[1] - base[1] == pytest.approx(30.0 / PARAMS.M, rel=1e-9)
    np.testing.assert_array_equal(pushed[[0, 2, 3]], base[[0, 2, 3]])
    F = model.discretize(0.01, disturbance=True)
    F0 = model.discretize(0.01)
    z = model.to_scaled(s)
    np.testing.assert_allclose(np.asarray(F(z, 6.0, 0.0)).ravel(), np.asarray(F0(z, 6.0)).ravel(), rtol=1e-12)
    with pytest.raises(MPCTypeError, match=r"^disturbance "):
        model.discretize(0.01, disturbance="yes")
