"""The one-source-of-truth contract: the same equation code evaluated with CasADi symbols
(for the NMPC) and compiled by numba (for the simulator) gives the float results."""

import numpy as np
import pytest

from plant import CylinderParams
from plant import physics as ph
from plant.errors import PlantTypeError, PlantValueError

import casadi as ca

P = CylinderParams()
p_arr = P.as_array()
p_tup = P.as_tuple()


def _random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    return np.column_stack([
        rng.uniform(0.0, P.L, n),                 # x
        rng.uniform(-1.0, 1.0, n),                # v
        rng.uniform(0.9 * P.P_atm, P.P_supply, n),  # P1
        rng.uniform(0.9 * P.P_atm, P.P_supply, n),  # P2
        rng.uniform(0.0, P.u_max, n),             # u
        rng.uniform(-100.0, 100.0, n),            # F_df
    ])


@pytest.fixture(scope="module")
def casadi_rhs():
    eq = ph.bind_casadi()
    x, v, P1, P2, u, F = (ca.SX.sym(n) for n in ("x", "v", "P1", "P2", "u", "F"))
    out = eq.rhs(x, v, P1, P2, u, F, p_tup)
    assert all(isinstance(o, ca.SX) for o in out[1:])
    extra = [eq.smooth_coulomb_friction(v, x, 0.01, p_tup), eq.coulomb_friction(v, x, p_tup),
             eq.friction_factor(x, p_tup)]
    return ca.Function("f", [x, v, P1, P2, u, F], [ca.vertcat(*out, *extra)])


def test_casadi_bound_equations_match_float_equations_at_random_states(casadi_rhs):
    for row in _random_states(300):
        x, v, P1, P2, u, F = row
        ref = list(ph.rhs(x, v, P1, P2, u, F, p_arr)) + [
            ph.smooth_coulomb_friction(v, x, 0.01, p_arr), ph.coulomb_friction(v, x, p_arr),
            ph.friction_factor(x, p_arr)]
        got = np.array(casadi_rhs(x, v, P1, P2, u, F)).ravel()
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-9)


def test_casadi_binding_covers_both_branches_of_every_switch():
    # dead zone (eq 10b), choked/subsonic (eq 8), filling/venting (Table I), S clip (eq 9)
    eq = ph.bind_casadi()
    u, Pi = ca.SX.sym("u"), ca.SX.sym("P")
    f = ca.Function("vt", [u, Pi], [eq.valve_term(u, Pi, p_tup)])
    for uu in (0.1, 0.3, 0.31, 2.0, 5.0, 9.9):
        for PP in (0.95e5, 1.5e5, 3e5, 4.3e5, 4.31e5, 6e5, 8e5):
            assert float(f(uu, PP)) == pytest.approx(ph.valve_term(uu, PP, p_arr),
                                                     rel=1e-12, abs=1e-6)


def test_casadi_binding_gives_finite_jacobians_inside_the_operating_range():
    eq = ph.bind_casadi()
    xs = ca.SX.sym("s", 4)
    u = ca.SX.sym("u")
    F = eq.smooth_coulomb_friction(xs[1], xs[0], 0.01, p_tup)
    f = ca.vertcat(*eq.rhs(xs[0], xs[1], xs[2], xs[3], u, F, p_tup))
    J = ca.Function("J", [xs, u], [ca.jacobian(f, ca.vertcat(xs, u))])
    for row in _random_states(50, seed=3):
        Jv = np.array(J(row[:4], row[4]))
        assert np.all(np.isfinite(Jv))


def test_numba_compiled_equations_match_float_equations():
    from plant.integrator import NB

    for row in _random_states(200, seed=1):
        x, v, P1, P2, u, F = row
        assert NB.rhs(x, v, P1, P2, u, F, p_arr) == pytest.approx(
            ph.rhs(x, v, P1, P2, u, F, p_arr), rel=1e-13, abs=1e-9)


def test_numba_kernel_is_the_python_kernel_compiled():
    # the same stepping code run by the Python interpreter (float primitives) and by numba
    from plant.integrator import NB, initial_state

    rng = np.random.default_rng(7)
    u_seq = np.repeat(rng.uniform(2.0, 8.0, 6), 10)
    P0 = ph.reference_pressure(5.0, p_arr)
    s_py, s_nb = initial_state(0.1, P0), initial_state(0.1, P0)
    st_py, st_nb = np.empty((u_seq.size, 4)), np.empty((u_seq.size, 4))
    ph.simulate_run(s_py, u_seq, 1e-3, 10, p_arr, st_py)
    NB.simulate_run(s_nb, u_seq, 1e-3, 10, p_arr, st_nb)
    np.testing.assert_allclose(st_nb, st_py, rtol=1e-9, atol=1e-9)
    assert np.ptp(st_py[:, 0]) > 0.01  # it did move



def test_override_replaces_an_equation_for_every_bound_caller():
    # a valve_term override changes pressure_rates and rhs, which call it; the piston
    # acceleration is untouched, and the module and other bindings stay as they were
    plain = ph.bind()

    def doubled_valve_term(u_i, P_i, p):
        return 2.0 * plain.valve_term(u_i, P_i, p)

    eq = ph.bind(overrides={"valve_term": doubled_valve_term})
    assert eq.valve_term is doubled_valve_term
    x, v, P1, P2, u, F = 0.2, 0.0, 3.0e5, 5.0e5, 7.0, 0.0   # v = 0: only the valve terms
    ref1, ref2 = ph.pressure_rates(x, v, P1, P2, u, p_arr)
    assert ref1 != 0.0 and ref2 != 0.0
    dP1, dP2 = eq.pressure_rates(x, v, P1, P2, u, p_arr)
    assert dP1 == pytest.approx(2.0 * ref1, rel=1e-12) and dP2 == pytest.approx(2.0 * ref2, rel=1e-12)
    out = eq.rhs(x, v, P1, P2, u, F, p_arr)
    assert out[2] == pytest.approx(2.0 * ref1, rel=1e-12)
    assert out[1] == ph.rhs(x, v, P1, P2, u, F, p_arr)[1]
    assert ph.pressure_rates(x, v, P1, P2, u, p_arr) == (ref1, ref2)
    assert plain.pressure_rates(x, v, P1, P2, u, p_arr) == (ref1, ref2)


def test_override_is_seen_by_casadi_bound_callers():
    # with the valves shut by the override, dP1 is the compression term of eq 5a only
    def shut_valve_term(u_i, P_i, p):
        return 0.0 * P_i

    eq = ph.bind(ph.casadi_primitives(), overrides={"valve_term": shut_valve_term})
    s = ca.SX.sym("s", 4)
    u = ca.SX.sym("u")
    f = ca.Function("f", [s, u], [ca.vertcat(*eq.rhs(s[0], s[1], s[2], s[3], u, 0.0, p_tup))])
    got = np.array(f([0.2, 0.1, 4e5, 3e5], 8.0)).ravel()
    l1 = p_arr[ph.I_X01] + 0.2
    assert got[2] == pytest.approx(-p_arr[ph.I_GAMMA] * 4e5 * 0.1 / l1, rel=1e-12)


@pytest.mark.parametrize("overrides, exc, match", [
    ({"valve_trm": abs}, PlantValueError, r"^overrides has unknown equation names \['valve_trm'\].*valve_term"),
    ({"karnopp_substep": abs}, PlantValueError, r"^overrides has unknown equation names"),  # kernels=False
    ({"valve_term": 3.0}, PlantTypeError, r"^overrides\['valve_term'\] must be callable"),
])
def test_override_bad_names_and_values_raise(overrides, exc, match):
    with pytest.raises(exc, match=match):
        ph.bind(overrides=overrides)
