"""Smooth CasADi model of the pneumatic bench (paper eqs 1-10), for the NMPC and the EKF.

One source of truth: the right-hand side is :func:`plant.physics.rhs` itself, re-bound to
CasADi primitives with :func:`plant.physics.bind`; nothing of eqs 1-10 is re-typed here.
Where the simulator is non-smooth the model uses these documented smooth approximations
(widths in :class:`Smoothing`):

* **fmin / fmax** (orifice clip at ±S_max of eq 9, the choked/subsonic switch
  Y(max(r, r_crit)) of eq 8, the r <= 1 clip) become the smooth max
  ``(a + b + sqrt((a − b)² + δ²(a² + b²)))/2`` (and the matching min), a hyperbola whose
  corner width is the fraction δ = ``Smoothing.minmax`` of the operands' size, so it is
  scale-free (m² for S, dimensionless for r).
* **Dead zone of eq 10**: ``reference_pressure`` is fed ``u_eff = a_o + softplus(u − a_o)``
  (width ``Smoothing.u_deadzone``), which is always on the linear branch (10a), so
  P_ref = P_atm + b·softplus(u − a_o): the kink at a_o is rounded.
* **Filling/venting switch of Table I** at S_i = 0 (right at the pressure equilibrium):
  the flow f_i·S_i is the logistic blend σ(S/ε)·f_fill·S + (1 − σ)·f_vent·S with
  ε = ``Smoothing.area``·S_max, both branches evaluated by ``port_pressures`` and
  ``flow_function`` of :mod:`plant.physics` (``valve_term`` recomposed from them).
* **Karnopp stick-slip** (the simulator's friction) is replaced by smooth Coulomb friction
  :func:`plant.physics.smooth_coulomb_friction` ``F_c·factor(x)·tanh(v/v_f)``,
  ``v_f = Smoothing.v_friction``; there is no stick phase, hence no dead band in the model.
* **End stops and the pressure relief clip** are left out: the stroke limits keep the
  piston away from the stops.

Disturbance input
-----------------
What the smooth model gets wrong at steady state (above all the stiction it does not have)
is lumped into an unmeasured force ``F_d`` [N] on the piston, positive towards +x. It enters
the shared :func:`plant.physics.rhs` through its friction argument, ``F_df − F_d`` (eqs 3-4:
ΔP_net = (P1 − P2) − (F_df − F_d)/A), so nothing is re-typed. :attr:`SmoothCylinderModel.rhs_d`
and ``discretize(..., disturbance=True)`` take it as an extra input; the offset-free NMPC
holds its estimate constant over the horizon (the constant-disturbance assumption of the
paper's DMC, eq 13).

States are scaled for conditioning, z = (x, v, P1, P2) / :data:`STATE_SCALE`: position in
units of 0.1 m, velocity in 0.1 m/s, pressures in bar.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from plant import physics as ph
from plant.params import CylinderParams

from .._validation import check_int_in_range, check_positive
from ..errors import MPCTypeError

__all__ = ["STATE_SCALE", "DISTURBANCE_SCALE", "MAX_SUBSTEPS", "Smoothing", "SmoothCylinderModel", "smooth_primitives"]

STATE_SCALE = np.array([0.1, 0.1, 1.0e5, 1.0e5])
"""Scale of the model state: z = (x [m], v [m/s], P1 [Pa], P2 [Pa]) / STATE_SCALE."""

DISTURBANCE_SCALE = 10.0
"""Scale of the force disturbance F_d [N] where it is a filter state (d = F_d / 10 N)."""

#: Largest number of integration steps per sample (RK4) of :meth:`SmoothCylinderModel.discretize`:
#: beyond it the CasADi expression (and its build time) grows with no gain in accuracy.
MAX_SUBSTEPS = 100


@dataclass(frozen=True)
class Smoothing:
    """Widths of the smooth approximations (see the module docstring).

    Parameters
    ----------
    v_friction : float
        Velocity scale v_f [m/s] of tanh(v/v_f) in the Coulomb friction, > 0. Default 0.02.
        Smaller is closer to sign(v) but stiffer (slope F_c/(M v_f) in 1/s).
    u_deadzone : float
        Softplus width [V] at the valve dead zone of eq 10, > 0. Default 0.05.
    area : float
        Width of the filling/venting blend as a fraction of S_max, > 0. Default 0.05.
    minmax : float
        Relative corner width δ of the smooth min/max, > 0. Default 0.05.
    """

    v_friction: float = 0.02
    u_deadzone: float = 0.05
    area: float = 0.05
    minmax: float = 0.05

    def __post_init__(self) -> None:
        for name in ("v_friction", "u_deadzone", "area", "minmax"):
            v = check_positive(name, getattr(self, name))
            object.__setattr__(self, name, v)


def smooth_primitives(delta: float) -> dict:
    """CasADi primitives for :func:`plant.physics.bind` with smooth ``fmin``/``fmax`` and
    ``sign`` = tanh; the rest as CasADi's.

    Parameters
    ----------
    delta : float
        Relative corner width δ of the smooth min/max (module docstring).

    Returns
    -------
    dict
        Primitive name -> callable, for ``plant.physics.bind``.
    """
    import casadi as ca

    d2 = float(delta) ** 2

    def fmax(a: Any, b: Any) -> Any:
        return 0.5 * (a + b + ca.sqrt((a - b) ** 2 + d2 * (a * a + b * b)))

    def fmin(a: Any, b: Any) -> Any:
        return 0.5 * (a + b - ca.sqrt((a - b) ** 2 + d2 * (a * a + b * b)))

    return {"sqrt": ca.sqrt, "exp": ca.exp, "tanh": ca.tanh, "sign": ca.tanh,
            "fmin": fmin, "fmax": fmax, "if_else": ca.if_else}


def _softplus(z: Any, width: float) -> Any:
    import casadi as ca

    # width·log(1 + exp(z/width)), written to avoid overflow for large z
    s = z / width
    return width * (ca.fmax(s, 0) + ca.log1p(ca.exp(-ca.fabs(s))))


class SmoothCylinderModel:
    """Continuous-time smooth model ż = f(z, u) of the bench in scaled states.

    Parameters
    ----------
    params : plant.CylinderParams
        Bench parameters.
    smoothing : Smoothing, optional
        Widths of the smooth approximations.

    Attributes
    ----------
    rhs : casadi.Function
        ``rhs(z, u) -> dz/dt`` in scaled units (z = state / :data:`STATE_SCALE`).
    rhs_si : casadi.Function
        ``rhs_si(s, u) -> ds/dt`` in SI units (s = (x, v, P1, P2)).
    rhs_d, rhs_si_d : casadi.Function
        The same with the force disturbance F_d [N] as a third input (module docstring);
        ``rhs`` and ``rhs_si`` are these at F_d = 0.
    """

    def __init__(self, params: Any, smoothing: Smoothing | None = None) -> None:
        import casadi as ca

        if not isinstance(params, CylinderParams):
            raise MPCTypeError(f"params must be a plant.CylinderParams, got {type(params).__name__}")
        smoothing = Smoothing() if smoothing is None else smoothing
        if not isinstance(smoothing, Smoothing):
            raise MPCTypeError(f"smoothing must be a Smoothing, got {type(smoothing).__name__}")
        self.params = params
        self.smoothing = smoothing
        p = params.as_tuple()
        a_o = params.valve_deadzone
        eps_S = smoothing.area * params.S_max

        def smooth_valve_term(u_i: Any, P_i: Any, p: Any) -> Any:
            # valve_term of plant.physics (eqs 10, 9, Table I, 7-8) with the smooth dead
            # zone and the blended filling/venting switch (module docstring)
            u_eff = a_o + _softplus(u_i - a_o, smoothing.u_deadzone)
            S = eq.valve_area(eq.reference_pressure(u_eff, p), P_i, p)
            f_fill = eq.flow_function(*eq.port_pressures(1.0, P_i, p), p)
            f_vent = eq.flow_function(*eq.port_pressures(-1.0, P_i, p), p)
            sig = 0.5 * (1.0 + ca.tanh(S / (2.0 * eps_S)))  # logistic σ(S/ε)
            return (sig * f_fill + (1.0 - sig) * f_vent) * S

        # the override replaces valve_term for every bound caller (pressure_rates, rhs);
        # smooth_valve_term itself calls the other bound equations through ``eq``
        eq = ph.bind(smooth_primitives(smoothing.minmax),
                     overrides={"valve_term": smooth_valve_term})
        self._eq = eq

        s = ca.SX.sym("s", 4)
        u = ca.SX.sym("u")
        d = ca.SX.sym("F_d")
        x, v, P1, P2 = (s[i] for i in range(4))
        F_df = eq.smooth_coulomb_friction(v, x, smoothing.v_friction, p)
        ds = ca.vertcat(*eq.rhs(x, v, P1, P2, u, F_df - d, p))
        self.rhs_si_d = ca.Function("rhs_si_d", [s, u, d], [ds], ["s", "u", "F_d"], ["ds"])
        self.rhs_si = ca.Function("rhs_si", [s, u], [self.rhs_si_d(s, u, 0.0)], ["s", "u"], ["ds"])
        z = ca.SX.sym("z", 4)
        dz = self.rhs_si_d(z * STATE_SCALE, u, d) / STATE_SCALE
        self.rhs_d = ca.Function("rhs_d", [z, u, d], [dz], ["z", "u", "F_d"], ["dz"])
        self.rhs = ca.Function("rhs", [z, u], [self.rhs_d(z, u, 0.0)], ["z", "u"], ["dz"])

    @staticmethod
    def to_scaled(state: Sequence[float]) -> np.ndarray:
        """SI state (x, v, P1, P2) -> scaled state z.

        Parameters
        ----------
        state : sequence of 4 floats
            (x [m], v [m/s], P1 [Pa], P2 [Pa]).
        """
        return np.asarray(state, dtype=float).ravel() / STATE_SCALE

    @staticmethod
    def from_scaled(z: Sequence[float]) -> np.ndarray:
        """Scaled state z -> SI state (x, v, P1, P2).

        Parameters
        ----------
        z : sequence of 4 floats
            Scaled state (state / :data:`STATE_SCALE`).
        """
        return np.asarray(z, dtype=float).ravel() * STATE_SCALE

    @staticmethod
    def output_mm(z: Any) -> Any:
        """Position in mm of scaled state(s).

        Parameters
        ----------
        z : array_like or casadi.SX/MX
            One scaled state (4,) or a 4 × n matrix of them (first row: position).
        """
        return z[0, :] * (STATE_SCALE[0] * 1000.0) if hasattr(z, "shape") and len(z.shape) == 2 \
            else z[0] * (STATE_SCALE[0] * 1000.0)

    def discretize(self, Ts: float, substeps: int = 4, *, disturbance: bool = False) -> Any:
        """Zero-order-hold discretisation by classical RK4 with ``substeps`` equal steps.

        Parameters
        ----------
        Ts : float
            Sample period, s, > 0.
        substeps : int, optional
            RK4 steps per sample, >= 1. Default 4.
        disturbance : bool, optional
            Add the force disturbance F_d [N] (held over the sample) as a third input.

        Returns
        -------
        casadi.Function
            ``F(z, u) -> z_next`` (or ``F(z, u, F_d)``), scaled states, the command held
            over ``Ts`` seconds.
        """
        import casadi as ca

        Ts = check_positive("Ts", Ts, unit="s")
        n = check_int_in_range("substeps", substeps, 1, MAX_SUBSTEPS)
        if not isinstance(disturbance, bool):
            raise MPCTypeError(f"disturbance must be a bool, got {type(disturbance).__name__}")
        z = ca.SX.sym("z", 4)
        u = ca.SX.sym("u")
        d = ca.SX.sym("F_d") if disturbance else 0.0
        h = Ts / n
        zk = z
        for _ in range(n):
            k1 = self.rhs_d(zk, u, d)
            k2 = self.rhs_d(zk + h / 2 * k1, u, d)
            k3 = self.rhs_d(zk + h / 2 * k2, u, d)
            k4 = self.rhs_d(zk + h * k3, u, d)
            zk = zk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if disturbance:
            return ca.Function("F", [z, u, d], [zk], ["z", "u", "F_d"], ["z_next"])
        return ca.Function("F", [z, u], [zk], ["z", "u"], ["z_next"])

    def simulate(self, state: Sequence[float], u_sequence: Sequence[float], Ts: float,
                 substeps: int = 4) -> np.ndarray:
        """Open-loop prediction of the nominal model (F_d = 0).

        Parameters
        ----------
        state : sequence of 4 floats
            Initial SI state (x [m], v [m/s], P1 [Pa], P2 [Pa]).
        u_sequence : sequence of float
            Commands in V, each held for ``Ts``.
        Ts : float
            Sample period, s, > 0.
        substeps : int, optional
            RK4 steps per sample, >= 1. Default 4.

        Returns
        -------
        numpy.ndarray
            (N, 4) SI states after each command.
        """
        F = self.discretize(Ts, substeps)
        z = self.to_scaled(state)
        out = []
        for uk in np.asarray(u_sequence, dtype=float).ravel():
            z = np.asarray(F(z, float(uk))).ravel()
            out.append(self.from_scaled(z))
        return np.array(out)
