"""The physics of the pneumatic bench, one small function per equation of the paper.

This module is the *one source of truth* for the equations: the compiled simulator
(:mod:`plant.integrator`, via numba) and the CasADi nonlinear MPC evaluate the very same
function code, re-bound to different primitives by :func:`bind`.

Conventions
-----------
* Every function takes **scalars** (``float`` or CasADi ``SX``/``MX`` scalars) and the
  parameter vector ``p`` as its last argument, and returns a scalar or a tuple of scalars.
* ``p`` is the flat parameter vector of :meth:`plant.params.CylinderParams.as_array`
  (``float64`` array; use it for numba) or :meth:`~plant.params.CylinderParams.as_tuple`
  (Python floats; preferred for CasADi, although the array works with ``SX`` too).
  Entries are addressed with the index constants ``I_A, I_X01, ..., I_BUMPS`` of this
  module (defined here, re-exported by :mod:`plant.params`). ``p`` must be *numeric*
  (the friction-bump loop needs the count ``int(p[I_NBUMPS])``); the states and the
  command may be symbolic (``casadi.SX`` or ``casadi.MX``).
* Units are SI: x [m], v [m/s], P [Pa], S [m²], u [V].
* The equation code uses only arithmetic (``+ - * / **`` and comparisons) and the
  primitives ``sqrt, exp, tanh, sign, fmin, fmax, if_else(cond, a, b)``; it has no Python
  ``if`` on states, so it is valid for symbolic arguments. Both branches of ``if_else``
  are evaluated.

Binding to other primitives
---------------------------
``bind(primitives, decorator=None, overrides=None)`` rebuilds every function of
:data:`EQUATIONS` with ``types.FunctionType(f.__code__, new_globals, ...)`` where
``new_globals`` is a copy of this module's namespace updated with ``primitives``; calls
between equation functions resolve to the re-bound versions. The result is a
``types.SimpleNamespace`` with one attribute per equation. ``decorator`` (e.g.
``numba.njit(cache=True)``) is applied to each re-bound function.

``overrides`` maps equation names to replacements: an override takes the place of that
equation *for every other bound function that calls it* (and is the namespace's
attribute of that name), e.g. a smooth ``valve_term`` makes ``pressure_rates`` and ``rhs``
smooth. An override is used as given (not re-bound, so it keeps its own globals); to call
other bound equations from it, refer to the returned namespace (late binding)::

    def smooth_valve_term(u_i, P_i, p):
        S = eq.valve_area(eq.reference_pressure(u_i, p), P_i, p)
        ...
    eq = bind(casadi_primitives(), overrides={"valve_term": smooth_valve_term})

For CasADi::

    import casadi as ca
    from plant import CylinderParams
    from plant.physics import bind_casadi          # = bind(casadi_primitives())
    eq = bind_casadi()
    p = CylinderParams().as_tuple()
    x, v, P1, P2, u = (ca.SX.sym(n) for n in ("x", "v", "P1", "P2", "u"))
    F_df = eq.smooth_coulomb_friction(v, x, 0.01, p)   # or 0 / your own friction model
    dx, dv, dP1, dP2 = eq.rhs(x, v, P1, P2, u, F_df, p)
    f = ca.Function("f", [x, v, P1, P2, u], [ca.vertcat(dx, dv, dP1, dP2)])

The plain module-level functions use float primitives (``math``) and work in pure Python;
:data:`NUMBA_PRIMITIVES`/``plant.integrator`` give the compiled float path.

Equation functions (signatures)
-------------------------------
``valve_commands(u, p) -> (u1, u2)``                 SISO mapping u1 = u, u2 = u_max − u
``reference_pressure(u_i, p) -> P_ref``              eq 10, saturated at P_supply
``valve_area(P_ref, P_i, p) -> S_i``                 eq 9, clipped at ±S_max
``port_pressures(S_i, P_i, p) -> (P_u, P_d)``        Table I (filling if S_i >= 0)
``flow_coefficient(r, p) -> Y``                      eq 8
``flow_function(P_u, P_d, p) -> f_i``                eq 7
``valve_flow(P_ref, P_i, p) -> f_i·S_i``            eqs 7-9 and Table I for a reference P_ref
``valve_term(u_i, P_i, p) -> f_i·S_i``               eqs 7-10 and Table I together
``chamber_rates(x, v, P1, P2, q1, q2, p)``           eqs 5-6 for valve terms q1, q2
``pressure_rates(x, v, P1, P2, u, p) -> (dP1, dP2)`` eqs 5-6
``valve_lag_rate(P_ref, P_lag, p) -> dP_lag``        first-order valve lag (not in the paper)
``lagged_reference_rates(u, R1, R2, p)``             the lag for both valves of command u
``lagged_pressure_rates(x, v, P1, P2, R1, R2, p)``   eqs 5-6 with lagged references R1, R2
``friction_factor(x, p) -> 1 + Σ g·exp(−((x−c)/w)²)`` position-dependent dry friction
``static_friction_limit(x, p) -> F_s·factor``        breakaway force (Karnopp, eqs 1, 4)
``coulomb_friction(v, x, p) -> F_c·factor·sign(v)``  sliding dry friction F_df
``smooth_coulomb_friction(v, x, v_smooth, p)``       F_c·factor·tanh(v/v_smooth) (for NMPC)
``pressure_force(P1, P2, p) -> A(P1 − P2)``
``piston_acceleration(v, P1, P2, F_df, p) -> dv``    eqs 3-4
``rhs(x, v, P1, P2, u, F_df, p) -> (dx, dv, dP1, dP2)``  eqs 1-10, given the dry friction
``rhs_valve_lag(x, v, P1, P2, R1, R2, u, F_df, p)``  the same with the valve lag (6 states)

Valve dynamics (off by default)
-------------------------------
The paper's valves are pressure servos whose reference follows the command at once (eq 10).
Real proportional pressure valves answer with their own lag. With ``valve_tau`` = τ > 0 the
reference pressure R_i each valve regulates to is a state, dR_i/dt = (P_ref(u_i) − R_i)/τ,
and eqs 9 and 7 use R_i in place of P_ref(u_i). τ = 0 (default) is the paper's model: the
simulator then never evaluates the lag and its results are those of eqs 1-10 unchanged.

The stick/slip switching of the Karnopp model and the end stops are *not* smooth: they are
the float-only :data:`KERNELS` (``karnopp_substep``, ``advance``, ``simulate_run``) at the
end of this module, compiled by :mod:`plant.integrator`.

Reading of eq 7
---------------
With ``R`` the *specific* gas constant, the mass flow through an orifice of area S is
ṁ = S·P_u·sqrt(2/(R T))·Y(r) (eq 8a is then the textbook choked flux
sqrt(γ/(RT))·(2/(γ+1))^((γ+1)/(2(γ−1))) per unit P_u·S). For a chamber of volume
A·(x0 + x) at constant T, dP/dt = γ R T ṁ/V − γ P V̇/V, so the factor of eq 5,
f = γ R T ṁ/(A S) = (γ T/A)·sqrt(2R/T)·P_u·Y(r), exactly the paper's eq 7; f·S/(x0 + x)
is in Pa/s. Eq 8 is implemented as Y(r) = Y_sub(max(r, r_crit)) with the subsonic
branch Y_sub of eq 8b: this is continuous at r_crit for any r_crit and equals eq 8a's
constant to 1e-7 (relative) for the default r_crit = 0.528 (the exact critical ratio of
γ = 1.4 is 0.5283, where Y_sub is maximal). r is clipped to <= 1 (no reverse flow).
"""

from __future__ import annotations

import math
import types
from typing import Callable, Dict, Mapping, Optional

import numpy as np

from .errors import PlantTypeError, PlantValueError

# Layout of the flat parameter array ``p`` (CylinderParams.as_array); defined here so
# that numba's cache, keyed on this file, sees any change of it.
I_A = 0          # piston area A [m^2]
I_X01 = 1        # dead-volume length of chamber 1 [m]
I_X02 = 2        # dead-volume length of chamber 2 [m]
I_L = 3          # stroke L [m]
I_M = 4          # moving mass M [kg]
I_B = 5          # viscous coefficient B [N s/m]
I_FS = 6         # static friction F_s [N]
I_FC = 7         # Coulomb friction F_c [N]
I_VSTICK = 8     # Karnopp stick window v_stick [m/s]
I_PSUP = 9       # supply pressure [Pa abs]
I_PATM = 10      # atmospheric pressure [Pa]
I_T = 11         # air temperature [K]
I_R = 12         # specific gas constant [J/(kg K)]
I_GAMMA = 13     # ratio of specific heats
I_RCRIT = 14     # critical pressure ratio (eq 8)
I_DF = 15        # downstream factor (Table I)
I_VGAIN = 16     # valve gain b_i [Pa/V] (eq 10)
I_VDZ = 17       # valve dead zone a_oi [V] (eq 10)
I_VOFF = 18      # valve offset a_i [Pa] (eq 10)
I_SMAX = 19      # orifice limit S_max [m^2] (eq 9)
I_KV = 20        # valve coefficient k_i [m^2/Pa] (eq 9)
I_UMAX = 21      # command range maximum [V]
I_VTAU = 22      # valve time constant tau [s] (0: ideal valves, the paper's model)
I_NBUMPS = 23    # number of friction bumps (as a float)
I_BUMPS = 24     # then (centre [m], width [m], gain) per bump
N_FIXED = 24

__all__ = [
    "EQUATIONS", "KERNELS", "PRIMITIVE_NAMES", "FLOAT_PRIMITIVES", "bind", "casadi_primitives",
    "bind_casadi", "numba_primitives",
    "valve_commands", "reference_pressure", "valve_area", "port_pressures",
    "flow_coefficient", "flow_function", "valve_flow", "valve_term", "chamber_rates",
    "pressure_rates", "valve_lag_rate", "lagged_reference_rates", "lagged_pressure_rates",
    "friction_factor", "static_friction_limit", "coulomb_friction", "smooth_coulomb_friction",
    "pressure_force", "piston_acceleration", "rhs", "rhs_valve_lag",
    "friction_mode", "rk4_ideal", "rk4_valve_lag", "end_stops", "karnopp_substep",
    "advance", "simulate_run",
    "valve_mass_flow", "supply_draw", "axis_rates", "supply_line_flow", "receiver_pressure_rate",
    "pressure_clip", "gantry_modes", "gantry_stages", "gantry_substep", "gantry_advance", "gantry_run",
]


# --------------------------------------------------------------------------- primitives
def _fmin(a, b):
    return a if a < b else b


def _fmax(a, b):
    return a if a > b else b


def _if_else(cond, a, b):
    return a if cond else b


def _sign(a):
    return 1.0 if a > 0.0 else (-1.0 if a < 0.0 else 0.0)


#: The primitive names the equation code may use.
PRIMITIVE_NAMES = ("sqrt", "exp", "tanh", "sign", "fmin", "fmax", "if_else")

#: Float (pure Python) primitives; the module-level functions use these.
FLOAT_PRIMITIVES: Dict[str, Callable] = {
    "sqrt": math.sqrt, "exp": math.exp, "tanh": math.tanh, "sign": _sign,
    "fmin": _fmin, "fmax": _fmax, "if_else": _if_else,
}
sqrt = math.sqrt
exp = math.exp
tanh = math.tanh
sign = _sign
fmin = _fmin
fmax = _fmax
if_else = _if_else


# --------------------------------------------------------------------------- equations
def valve_commands(u, p):
    """SISO input mapping: one command drives both valves in opposition.

    Returns ``(u1, u2) = (u, u_max − u)`` [V]; 5 V is neutral for u_max = 10 V.
    """
    return u, p[I_UMAX] - u


def reference_pressure(u_i, p):
    """Eq 10: reference pressure of valve i [Pa] for its input voltage ``u_i`` [V].

    P_ref = a_i + b_i·u_i for u_i > a_oi (10a), P_atm for 0 <= u_i <= a_oi (10b), with
    a_i = P_atm − b_i·a_oi (``valve_offset``) so the map is continuous; then saturated at
    P_supply, as a real proportional pressure valve's reference is: it cannot regulate to
    more than the pressure it is fed. With the default parameters eq 10 stays below the
    supply over the whole command range and the saturation is never active; it lets a user
    lower ``P_supply`` without retuning ``valve_gain`` (the valve then reaches full
    pressure before ``u_max``).
    """
    return fmin(if_else(u_i > p[I_VDZ], p[I_VOFF] + p[I_VGAIN] * u_i, p[I_PATM]), p[I_PSUP])


def valve_area(P_ref, P_i, p):
    """Eq 9: orifice area of the pressure-servo valve, S_i = k_i (P_iref − P_i), clipped
    at ±S_max [m²]. Positive: connected to supply (filling); negative: venting."""
    return fmin(fmax(p[I_KV] * (P_ref - P_i), -p[I_SMAX]), p[I_SMAX])


def port_pressures(S_i, P_i, p):
    """Table I: upstream and downstream pressures ``(P_u, P_d)`` of valve i [Pa].

    Filling (S_i >= 0): P_u = P_supply, P_d = downstream_factor·P_i.
    Venting (S_i < 0): P_u = P_i, P_d = downstream_factor·P_atm.
    """
    filling = S_i >= 0.0
    Pu = if_else(filling, p[I_PSUP], P_i)
    Pd = if_else(filling, p[I_DF] * P_i, p[I_DF] * p[I_PATM])
    return Pu, Pd


def flow_coefficient(r, p):
    """Eq 8: flow coefficient Y(r) of the pressure ratio r = P_d/P_u.

    Choked (8a) for r <= r_crit, subsonic (8b) above; implemented as
    Y_sub(min(max(r, r_crit), 1)) (see the module docstring).
    """
    g = p[I_GAMMA]
    rr = fmin(fmax(r, p[I_RCRIT]), 1.0)
    # r^(2/g) - r^((g+1)/g) = q (q - r) with q = r^(1/g): one power instead of two
    q = rr ** (1.0 / g)
    return sqrt(g / (g - 1.0)) * sqrt(fmax(q * (q - rr), 0.0))


def flow_function(Pu, Pd, p):
    """Eq 7: f_i = (γ T/A)·sqrt(2R/T)·P_u·Y(P_d/P_u) [Pa/(m·s)], so that f_i·S_i/(x0 + x)
    is a pressure rate in Pa/s (R: specific gas constant; see the module docstring)."""
    T = p[I_T]
    return p[I_GAMMA] * T / p[I_A] * sqrt(2.0 * p[I_R] / T) * Pu * flow_coefficient(Pd / Pu, p)


def valve_flow(P_ref, P_i, p):
    """f_i·S_i of eq 5 for valve i regulating to the reference pressure ``P_ref`` [Pa]:
    eq 9, Table I and eqs 7-8 chained [Pa·m/s]."""
    S = valve_area(P_ref, P_i, p)
    Pu, Pd = port_pressures(S, P_i, p)
    return flow_function(Pu, Pd, p) * S


def valve_term(u_i, P_i, p):
    """f_i·S_i of eq 5 for valve i: eqs 10, 9, Table I and eqs 7-8 chained [Pa·m/s]."""
    return valve_flow(reference_pressure(u_i, p), P_i, p)


def chamber_rates(x, v, P1, P2, q1, q2, p):
    """Eqs 5-6 for given valve terms ``q_i = f_i·S_i`` [Pa·m/s]: ``(dP1/dt, dP2/dt)`` [Pa/s].

    dP1 = q1/(x01 + x) − γ P1 v/(x01 + x)  (5a),
    dP2 = q2/(L + x02 − x) + γ P2 v/(L + x02 − x)  (5b).
    """
    l1 = p[I_X01] + x
    l2 = p[I_L] + p[I_X02] - x
    g = p[I_GAMMA]
    dP1 = q1 / l1 - g * P1 * v / l1
    dP2 = q2 / l2 + g * P2 * v / l2
    return dP1, dP2


def pressure_rates(x, v, P1, P2, u, p):
    """Eqs 5-6: chamber pressure rates ``(dP1/dt, dP2/dt)`` [Pa/s] for command ``u`` [V]
    (ideal valves: the reference pressure of eq 10 acts at once)."""
    u1, u2 = valve_commands(u, p)
    return chamber_rates(x, v, P1, P2, valve_term(u1, P1, p), valve_term(u2, P2, p), p)


def valve_lag_rate(P_ref, P_lag, p):
    """Valve dynamics (not in the paper): dR/dt = (P_ref − R)/τ [Pa/s], τ = ``valve_tau``.

    The reference pressure R [Pa] a proportional pressure valve regulates to follows the
    commanded P_ref of eq 10 with a first-order lag (the valve spool and its pilot stage
    take time); only defined for τ > 0.
    """
    return (P_ref - P_lag) / p[I_VTAU]


def lagged_reference_rates(u, R1, R2, p):
    """``(dR1/dt, dR2/dt)`` [Pa/s]: :func:`valve_lag_rate` of both valves towards the eq 10
    references of command ``u`` [V] (one command in opposition, :func:`valve_commands`)."""
    u1, u2 = valve_commands(u, p)
    return (valve_lag_rate(reference_pressure(u1, p), R1, p),
            valve_lag_rate(reference_pressure(u2, p), R2, p))


def lagged_pressure_rates(x, v, P1, P2, R1, R2, p):
    """Eqs 5-6 with lagged valves: :func:`chamber_rates` with each valve regulating to its
    lagged reference R_i [Pa] instead of P_ref(u_i) [Pa/s]."""
    return chamber_rates(x, v, P1, P2, valve_flow(R1, P1, p), valve_flow(R2, P2, p), p)


def friction_factor(x, p):
    """Position-dependent dry-friction multiplier 1 + Σ gain·exp(−((x − centre)/width)²)
    (the paper's remark on high dry friction at some positions, section 5)."""
    fac = 1.0
    for k in range(int(p[I_NBUMPS])):
        j = I_BUMPS + 3 * k
        z = (x - p[j]) / p[j + 1]
        fac = fac + p[j + 2] * exp(-(z * z))
    return fac


def static_friction_limit(x, p):
    """Breakaway force F_s·factor(x) [N] of the Karnopp model (F_df of eqs 1, 4 at rest)."""
    return p[I_FS] * friction_factor(x, p)


def coulomb_friction(v, x, p):
    """Sliding dry friction F_df = F_c·factor(x)·sign(v) [N] (eqs 1, 4)."""
    return p[I_FC] * friction_factor(x, p) * sign(v)


def smooth_coulomb_friction(v, x, v_smooth, p):
    """Smooth approximation F_c·factor(x)·tanh(v/v_smooth) [N] of :func:`coulomb_friction`
    for gradient-based optimisation (not used by the simulator)."""
    return p[I_FC] * friction_factor(x, p) * tanh(v / v_smooth)


def pressure_force(P1, P2, p):
    """Pneumatic force A(P1 − P2) [N] (right-hand side of eq 1)."""
    return p[I_A] * (P1 - P2)


def piston_acceleration(v, P1, P2, F_df, p):
    """Eqs 3-4: dv/dt = −(B/M) v + (A/M)·ΔP_net, ΔP_net = (P1 − P2) − F_df/A [m/s²]."""
    A = p[I_A]
    M = p[I_M]
    dP_net = (P1 - P2) - F_df / A
    return -p[I_B] / M * v + A / M * dP_net


def rhs(x, v, P1, P2, u, F_df, p):
    """Right-hand side ``(dx, dv, dP1, dP2)`` of eqs 1-10 for a given dry friction F_df [N].

    The stick/slip choice of F_df and the end stops are the integrator's job.
    """
    dv = piston_acceleration(v, P1, P2, F_df, p)
    dP1, dP2 = pressure_rates(x, v, P1, P2, u, p)
    return v, dv, dP1, dP2


def rhs_valve_lag(x, v, P1, P2, R1, R2, u, F_df, p):
    """Right-hand side ``(dx, dv, dP1, dP2, dR1, dR2)`` of eqs 1-9 with lagged valves
    (:func:`valve_lag_rate`, τ > 0) for a given dry friction F_df [N]."""
    dv = piston_acceleration(v, P1, P2, F_df, p)
    dP1, dP2 = lagged_pressure_rates(x, v, P1, P2, R1, R2, p)
    dR1, dR2 = lagged_reference_rates(u, R1, R2, p)
    return v, dv, dP1, dP2, dR1, dR2


def valve_mass_flow(q_i, p):
    """Mass flow [kg/s] of a valve term ``q_i = f_i·S_i`` [Pa·m/s] of eq 5: eq 7 read back,
    ṁ = q_i·A/(γ R T) (see the module docstring)."""
    return q_i * p[I_A] / (p[I_GAMMA] * p[I_R] * p[I_T])


def supply_draw(q1, q2, p):
    """Mass flow [kg/s] both valves of one axis draw from the supply: the filling ones only
    (q_i > 0, Table I's P_u = P_supply); venting flows go to the atmosphere."""
    return valve_mass_flow(fmax(q1, 0.0) + fmax(q2, 0.0), p)


def axis_rates(x, v, P1, P2, u, F_df, p):
    """``(dx, dv, dP1, dP2, m_draw)``: :func:`rhs` (eqs 1-10) of one axis of a multi-axis
    bench plus the mass flow :func:`supply_draw` [kg/s] its valves take from the supply,
    whose pressure is ``p[I_PSUP]``."""
    u1, u2 = valve_commands(u, p)
    q1 = valve_term(u1, P1, p)
    q2 = valve_term(u2, P2, p)
    dv = piston_acceleration(v, P1, P2, F_df, p)
    dP1, dP2 = chamber_rates(x, v, P1, P2, q1, q2, p)
    return v, dv, dP1, dP2, supply_draw(q1, q2, p)


def supply_line_flow(P_c, P_r, S_line, p):
    """Mass flow [kg/s] from the compressor at ``P_c`` into the receiver at ``P_r`` [Pa]
    through a supply line of effective area ``S_line`` [m²]: eqs 7-8 with P_u = P_c and
    P_d = P_r (no flow back: r is clipped to 1)."""
    return valve_mass_flow(flow_function(P_c, P_r, p) * S_line, p)


def receiver_pressure_rate(m_in, m_out, V_r, p):
    """dP_r/dt [Pa/s] of an isothermal receiver of volume ``V_r`` [m³] (the paper's
    isothermal supply): R T (ṁ_in − ṁ_out)/V_r."""
    return p[I_R] * p[I_T] * (m_in - m_out) / V_r


#: Names of the equation functions re-bound by :func:`bind`.
EQUATIONS = (
    "valve_commands", "reference_pressure", "valve_area", "port_pressures",
    "flow_coefficient", "flow_function", "valve_flow", "valve_term", "chamber_rates",
    "pressure_rates", "valve_lag_rate", "lagged_reference_rates", "lagged_pressure_rates",
    "friction_factor", "static_friction_limit", "coulomb_friction", "smooth_coulomb_friction",
    "pressure_force", "piston_acceleration", "rhs", "rhs_valve_lag",
    "valve_mass_flow", "supply_draw", "axis_rates", "supply_line_flow", "receiver_pressure_rate",
)


# --------------------------------------------------------------------------- hybrid stepping
# Float-only code (Python ``if``): Karnopp stick-slip and the end stops. It lives here, next
# to the equations it calls, so numba's cache (keyed on this file) never goes stale; it is
# compiled through ``bind(numba_primitives(), decorator=njit(cache=True), kernels=True)``
# in :mod:`plant.integrator`, and also runs (slowly) in pure Python with the float
# primitives.

def friction_mode(x, v, P1, P2, p):
    """Karnopp friction mode at the start of a step: ``(stuck, d)``.

    With F_e = A(P1 − P2) the piston is stuck if |v| < v_stick and |F_e| <= F_s·factor(x),
    or if it rests at an end stop with F_e pushing into it (d = 0). Sliding: d = sign(v),
    sign(F_e) at breakaway; the dry friction over the step is F_c·factor(x)·d.
    """
    Fe = pressure_force(P1, P2, p)
    stuck = False
    if abs(v) < p[I_VSTICK]:
        if abs(Fe) <= static_friction_limit(x, p):
            stuck = True
        elif x <= 0.0 and Fe <= 0.0:
            stuck = True
        elif x >= p[I_L] and Fe >= 0.0:
            stuck = True
    d = 0.0
    if stuck:
        d = 0.0
    elif v > 0.0:
        d = 1.0
    elif v < 0.0:
        d = -1.0
    elif Fe > 0.0:
        d = 1.0
    else:
        d = -1.0
    return stuck, d


def rk4_ideal(x, v, P1, P2, u, F_df, m, h, p):
    """Classical RK4 step of length ``h`` [s] of :func:`rhs` (ideal valves); ``m`` = 0
    freezes x and v (stuck piston). Returns the new ``(x, v, P1, P2)``."""
    hh = 0.5 * h
    k1x, k1v, k1a, k1b = rhs(x, v, P1, P2, u, F_df, p)
    k1x *= m
    k1v *= m
    k2x, k2v, k2a, k2b = rhs(x + hh * k1x, v + hh * k1v, P1 + hh * k1a, P2 + hh * k1b,
                             u, F_df, p)
    k2x *= m
    k2v *= m
    k3x, k3v, k3a, k3b = rhs(x + hh * k2x, v + hh * k2v, P1 + hh * k2a, P2 + hh * k2b,
                             u, F_df, p)
    k3x *= m
    k3v *= m
    k4x, k4v, k4a, k4b = rhs(x + h * k3x, v + h * k3v, P1 + h * k3a, P2 + h * k3b,
                             u, F_df, p)
    k4x *= m
    k4v *= m
    h6 = h / 6.0
    return (x + h6 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x),
            v + h6 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v),
            P1 + h6 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a),
            P2 + h6 * (k1b + 2.0 * k2b + 2.0 * k3b + k4b))


def rk4_valve_lag(s, u, F_df, m, h, p):
    """Classical RK4 step of :func:`rhs_valve_lag` on ``s = [x, v, P1, P2, R1, R2]``
    (valve lag τ > 0); ``m`` = 0 freezes x and v. Writes R1, R2 into ``s`` and returns
    the new ``(x, v, P1, P2)``."""
    x, v, P1, P2, R1, R2 = s[0], s[1], s[2], s[3], s[4], s[5]
    hh = 0.5 * h
    k1 = rhs_valve_lag(x, v, P1, P2, R1, R2, u, F_df, p)
    k2 = rhs_valve_lag(x + hh * m * k1[0], v + hh * m * k1[1], P1 + hh * k1[2],
                       P2 + hh * k1[3], R1 + hh * k1[4], R2 + hh * k1[5], u, F_df, p)
    k3 = rhs_valve_lag(x + hh * m * k2[0], v + hh * m * k2[1], P1 + hh * k2[2],
                       P2 + hh * k2[3], R1 + hh * k2[4], R2 + hh * k2[5], u, F_df, p)
    k4 = rhs_valve_lag(x + h * m * k3[0], v + h * m * k3[1], P1 + h * k3[2],
                       P2 + h * k3[3], R1 + h * k3[4], R2 + h * k3[5], u, F_df, p)
    h6 = h / 6.0
    s[4] = R1 + h6 * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4])
    s[5] = R2 + h6 * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5])
    return (x + h6 * m * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
            v + h6 * m * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
            P1 + h6 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
            P2 + h6 * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]))


def end_stops(x, v, stuck, d, p):
    """Velocity reversal (v·d < 0 while sliding sets v = 0: the next step decides stick or
    breakaway) and inelastic end stops (x clipped into [0, L], the velocity into the stop
    set to zero). Returns ``(x, v)``."""
    if (not stuck) and v * d < 0.0:
        v = 0.0
    if x <= 0.0:
        x = 0.0
        if v < 0.0:
            v = 0.0
    elif x >= p[I_L]:
        x = p[I_L]
        if v > 0.0:
            v = 0.0
    return x, v


def pressure_clip(P1, P2, lo, hi):
    """Clip of both chamber pressures into ``[lo, hi]`` [Pa] (the ideal relief and
    anti-vacuum valves of :func:`karnopp_substep`). Returns ``(P1, P2, clipped)``, clipped
    1 if either moved, else 0."""
    clipped = 0
    if P1 < lo:
        P1 = lo
        clipped = 1
    elif P1 > hi:
        P1 = hi
        clipped = 1
    if P2 < lo:
        P2 = lo
        clipped = 1
    elif P2 > hi:
        P2 = hi
        clipped = 1
    return P1, P2, clipped


def karnopp_substep(s, u, h, p):
    """One RK4 step of length ``h`` [s] of eqs 1-10 with Karnopp stick-slip friction and
    inelastic end stops; ``s = [x, v, P1, P2, R1, R2]`` is updated in place (R1, R2: the
    valves' reference pressures, states of the valve lag when ``valve_tau`` > 0, else set
    to P_ref(u_i) of eq 10).

    1. Friction mode at the start of the step (:func:`friction_mode`); stuck: v = 0, only
       the pressures (and valve references) are integrated. Sliding: F_df = F_c·factor(x)·d
       held over the step.
    2. Classical RK4 with :func:`rhs` (:func:`rk4_ideal`) or, with a valve lag,
       :func:`rhs_valve_lag` (:func:`rk4_valve_lag`).
    3. Velocity reversal and end stops (:func:`end_stops`).
    4. Clip of P1, P2 into [0.9·P_atm, P_supply]: an ideal relief / anti-vacuum valve,
       active only in violent full-range reversals (see :mod:`plant.integrator`).

    Returns 1 if the pressure safety clip acted, else 0.
    """
    x = s[0]
    v = s[1]
    stuck, d = friction_mode(x, v, s[2], s[3], p)
    if stuck:
        v = 0.0
    F_df = p[I_FC] * friction_factor(x, p) * d
    m = 0.0 if stuck else 1.0
    if p[I_VTAU] > 0.0:
        s[1] = v
        x, v, P1, P2 = rk4_valve_lag(s, u, F_df, m, h, p)
    else:
        x, v, P1, P2 = rk4_ideal(x, v, s[2], s[3], u, F_df, m, h, p)
        u1, u2 = valve_commands(u, p)
        s[4] = reference_pressure(u1, p)
        s[5] = reference_pressure(u2, p)
    x, v = end_stops(x, v, stuck, d, p)
    P1, P2, clipped = pressure_clip(P1, P2, 0.9 * p[I_PATM], p[I_PSUP])
    s[0] = x
    s[1] = v
    s[2] = P1
    s[3] = P2
    return clipped


def advance(s, u, h, n, p):
    """Hold the command ``u`` [V] (already inside [0, u_max]) for ``n`` steps of ``h`` [s]
    (zero-order hold); ``s`` in place. Returns the number of pressure-clip events."""
    clips = 0
    for _ in range(n):
        clips += karnopp_substep(s, u, h, p)
    return clips


def simulate_run(s, u_seq, h, n, p, states):
    """Run a command sequence, one sample of ``n·h`` seconds per entry of ``u_seq``;
    ``states[k, :]`` receives the state after sample k, ``s`` is advanced in place.
    Returns the number of pressure-clip events."""
    clips = 0
    for k in range(u_seq.shape[0]):
        clips += advance(s, u_seq[k], h, n, p)
        states[k, 0] = s[0]
        states[k, 1] = s[1]
        states[k, 2] = s[2]
        states[k, 3] = s[3]
    return clips


# Multi-axis bench (plant.gantry): the axes of eqs 1-10 side by side, coupled through one
# supply receiver (its pressure is each axis's p[I_PSUP] at every RK4 stage) and through the
# carried masses (already in each carrier's p[I_M]). Layouts: S[k] = [x, v, P1, P2, R1, R2]
# of axis k, P[k] its parameter array (padded to one length), sup = [P_r, P_c, V_r, S_line]
# (receiver pressure, compressor pressure, receiver volume, line area; V_r = inf is a
# constant supply at P_c), work an array (5, n_axes, 4): the four RK4 stages' rates and the
# new state. The four stages run inside :func:`gantry_stages`, one call per step rather than
# one array-passing call per stage.

def gantry_modes(S, P, F, m, d):
    """Karnopp friction mode of every axis at the start of a step (:func:`friction_mode`):
    a stuck axis's velocity set to 0, its dry friction ``F[k]``, motion flag ``m[k]`` (0:
    x and v frozen) and direction ``d[k]``."""
    for k in range(S.shape[0]):
        stuck, dk = friction_mode(S[k, 0], S[k, 1], S[k, 2], S[k, 3], P[k])
        if stuck:
            S[k, 1] = 0.0
        F[k] = P[k, I_FC] * friction_factor(S[k, 0], P[k]) * dk
        m[k] = 0.0 if stuck else 1.0
        d[k] = dk


def gantry_stages(S, u, h, P, sup, F, m, work, r):
    """The four classical RK4 stages of every axis and the receiver: ``work[s, k]`` the rates
    ``(dx, dv, dP1, dP2)`` of axis k at stage s (x, v frozen where ``m[k]`` = 0), ``r[s]``
    the receiver's dP_r/dt (0 for a constant supply); each axis sees the stage's receiver
    pressure as its ``p[I_PSUP]``."""
    P_r = sup[0]
    for stage in range(4):
        c = 0.0 if stage == 0 else (h if stage == 3 else 0.5 * h)
        P_s = P_r if stage == 0 else P_r + c * r[stage - 1]
        m_out = 0.0
        for k in range(S.shape[0]):
            pk = P[k]
            pk[I_PSUP] = P_s
            if stage == 0:
                x, v, P1, P2 = S[k, 0], S[k, 1], S[k, 2], S[k, 3]
            else:
                x = S[k, 0] + c * work[stage - 1, k, 0]
                v = S[k, 1] + c * work[stage - 1, k, 1]
                P1 = S[k, 2] + c * work[stage - 1, k, 2]
                P2 = S[k, 3] + c * work[stage - 1, k, 3]
            dx, dv, dP1, dP2, draw = axis_rates(x, v, P1, P2, u[k], F[k], pk)
            work[stage, k, 0] = dx * m[k]
            work[stage, k, 1] = dv * m[k]
            work[stage, k, 2] = dP1
            work[stage, k, 3] = dP2
            m_out += draw
        r[stage] = 0.0
        if sup[2] != math.inf:
            r[stage] = receiver_pressure_rate(supply_line_flow(sup[1], P_s, sup[3], P[0]), m_out, sup[2], P[0])


def gantry_substep(S, u, h, P, sup, F, m, d, work, r):
    """One RK4 step of length ``h`` [s] of every axis and the receiver, each axis's Karnopp
    stick-slip, velocity reversal, end stops and pressure clip (at most P_c) as
    :func:`karnopp_substep` does (``F``, ``m``, ``d``, ``work``, ``r``: scratch of
    :func:`gantry_modes` and :func:`gantry_stages`). ``S`` and ``sup[0]`` in place; returns
    the number of axes whose pressure clip acted."""
    gantry_modes(S, P, F, m, d)
    gantry_stages(S, u, h, P, sup, F, m, work, r)
    h6 = h / 6.0
    sup[0] = fmin(sup[0] + h6 * (r[0] + 2.0 * r[1] + 2.0 * r[2] + r[3]), sup[1])
    clips = 0
    for k in range(S.shape[0]):
        for i in range(4):
            work[4, k, i] = S[k, i] + h6 * (work[0, k, i] + 2.0 * work[1, k, i] + 2.0 * work[2, k, i] + work[3, k, i])
        x, v = end_stops(work[4, k, 0], work[4, k, 1], m[k] == 0.0, d[k], P[k])
        P[k, I_PSUP] = sup[0]
        P1, P2, clipped = pressure_clip(work[4, k, 2], work[4, k, 3], 0.9 * P[k, I_PATM], sup[1])
        u1, u2 = valve_commands(u[k], P[k])
        S[k, 0], S[k, 1], S[k, 2], S[k, 3] = x, v, P1, P2
        S[k, 4] = reference_pressure(u1, P[k])
        S[k, 5] = reference_pressure(u2, P[k])
        clips += clipped
    return clips


def gantry_advance(S, u, h, n, P, sup, work):
    """Hold the commands ``u[k]`` [V] (inside [0, u_max]) for ``n`` RK4 steps of ``h`` [s];
    ``S`` and ``sup`` in place. Returns the number of pressure-clip events."""
    na = S.shape[0]
    F = np.zeros(na)
    m = np.zeros(na)
    d = np.zeros(na)
    r = np.zeros(4)
    clips = 0
    for _ in range(n):
        clips += gantry_substep(S, u, h, P, sup, F, m, d, work, r)
    return clips


def gantry_run(S, U, h, n, P, sup, work, states, receiver):
    """Run a command sequence ``U[j, k]`` (sample j, axis k), one sample of ``n·h`` seconds
    per row; ``states[j, k, :]`` receives axis k's ``(x, v, P1, P2)`` after sample j and
    ``receiver[j]`` the receiver pressure. Returns the number of pressure-clip events."""
    clips = 0
    for j in range(U.shape[0]):
        clips += gantry_advance(S, U[j], h, n, P, sup, work)
        for k in range(S.shape[0]):
            for i in range(4):
                states[j, k, i] = S[k, i]
        receiver[j] = sup[0]
    return clips


#: Float-only hybrid-stepping functions, re-bound by ``bind(..., kernels=True)``.
KERNELS = ("friction_mode", "rk4_ideal", "rk4_valve_lag", "end_stops", "pressure_clip",
           "karnopp_substep", "advance", "simulate_run", "gantry_modes", "gantry_stages",
           "gantry_substep", "gantry_advance", "gantry_run")


# --------------------------------------------------------------------------- binding
def bind(primitives: Optional[Dict[str, Callable]] = None, *,
         decorator: Optional[Callable[[Callable], Callable]] = None,
         kernels: bool = False,
         overrides: Optional[Mapping[str, Callable]] = None) -> types.SimpleNamespace:
    """Re-bind the equation functions of this module to other primitives.

    Parameters
    ----------
    primitives : dict, optional
        Maps names of :data:`PRIMITIVE_NAMES` to callables (missing names keep the float
        versions). Unknown names raise :class:`~plant.errors.PlantValueError`.
    decorator : callable, optional
        Applied to each re-bound function (e.g. ``numba.njit(cache=True)``).
    kernels : bool, optional
        Also re-bind the float-only hybrid stepping functions of :data:`KERNELS`
        (Python ``if`` on states: not for symbolic primitives).
    overrides : mapping of str to callable, optional
        Replacements of equations by name (names of :data:`EQUATIONS`, and of
        :data:`KERNELS` when ``kernels`` is true). Each replacement is what every other
        bound function calls under that name, and the namespace's attribute of that name;
        it is used as given (its own globals; ``decorator`` is applied to it too, so with
        numba it must be compilable). Unknown names raise
        :class:`~plant.errors.PlantValueError` listing the allowed names, non-callables
        :class:`~plant.errors.PlantTypeError`. Do not combine overrides with a *caching*
        decorator (``numba.njit(cache=True)``): numba's cache is keyed on this file, not on
        the globals a compiled caller resolved, so it could serve code compiled with the
        original equation.

    Returns
    -------
    types.SimpleNamespace
        One attribute per name of :data:`EQUATIONS` (and :data:`KERNELS` if asked), plus
        ``primitives`` (the dict used).
        Calls between equations go to the re-bound versions.
    """
    names = EQUATIONS + (KERNELS if kernels else ())
    overrides = dict(overrides) if overrides else {}
    unknown = sorted(set(overrides) - set(names))
    if unknown:
        raise PlantValueError(
            f"overrides has unknown equation names {unknown}; allowed: {list(names)}")
    for name, fn in overrides.items():
        if not callable(fn):
            raise PlantTypeError(
                f"overrides[{name!r}] must be callable, got {type(fn).__name__}")
    prims = dict(FLOAT_PRIMITIVES)
    if primitives:
        unknown = sorted(set(primitives) - set(PRIMITIVE_NAMES))
        if unknown:
            raise PlantValueError(
                f"primitives has unknown names {unknown}; allowed: {list(PRIMITIVE_NAMES)}")
        prims.update(primitives)
    new_globals = dict(globals())
    new_globals.update(prims)
    ns = types.SimpleNamespace(primitives=prims)
    for name in names:
        if name in overrides:
            g = overrides[name]
        else:
            f = globals()[name]
            g = types.FunctionType(f.__code__, new_globals, name, f.__defaults__, f.__closure__)
            g.__doc__ = f.__doc__
            g.__qualname__ = f.__qualname__
            g.__module__ = f.__module__
        if decorator is not None:
            g = decorator(g)
        new_globals[name] = g
        setattr(ns, name, g)
    return ns


def casadi_primitives() -> Dict[str, Callable]:
    """The CasADi versions of :data:`PRIMITIVE_NAMES` (``casadi.sqrt``, ``casadi.if_else``, ...)."""
    import casadi as ca

    return {"sqrt": ca.sqrt, "exp": ca.exp, "tanh": ca.tanh, "sign": ca.sign,
            "fmin": ca.fmin, "fmax": ca.fmax, "if_else": ca.if_else}


def bind_casadi() -> types.SimpleNamespace:
    """``bind(casadi_primitives())``: the equations on CasADi ``SX``/``MX`` scalars."""
    return bind(casadi_primitives())


def numba_primitives() -> Dict[str, Callable]:
    """numba-compilable versions of :data:`PRIMITIVE_NAMES` (used by :mod:`plant.integrator`)."""
    from numba import njit

    return {"sqrt": math.sqrt, "exp": math.exp, "tanh": math.tanh,
            "sign": njit(cache=True, inline="always")(_sign),
            "fmin": njit(cache=True, inline="always")(_fmin),
            "fmax": njit(cache=True, inline="always")(_fmax),
            "if_else": njit(cache=True, inline="always")(_if_else)}
