"""Smooth CasADi model of the multi-axis bench (:class:`plant.PneumaticGantry`), for the
gantry's NMPC.

N axes, each the one-axis smooth model of paper eqs 1-10 (:class:`.model.SmoothCylinderModel`,
its smoothing and its bound equations: nothing re-typed), coupled as the simulator couples them:

* **mounting**: each axis's moving mass M of eq 1 is its own plus that of every axis it
  carries, from :func:`plant.gantry_build.layout` (the simulator's own layout and checks);
* **shared supply**: every valve's supply pressure (``P_supply`` of Table I) is the receiver
  pressure P_r, a state fed from the compressor through the supply line and drained by every
  filling valve: dP_r/dt = R T (ṁ_line − Σ ṁ_draw)/V_r with ṁ_line =
  :func:`plant.physics.supply_line_flow` and ṁ_draw = :func:`plant.physics.supply_draw` of each
  axis (:func:`plant.physics.axis_rates`); with ``SupplyParams.constant`` there is no receiver
  state (the one-axis model's case).

The valves' draw max(q_i, 0) of :func:`plant.physics.supply_draw` (the filling flows only) has a
kink at q_i = 0, right where a valve at neutral sits, and the smooth max of :mod:`.model` (a
relative corner width) keeps it there; the model replaces it by the hyperbola
``(q + sqrt(q² + ε²) − ε)/2``, ε = :data:`DRAW_WIDTH` times the flow term of a fully open
filling valve into a chamber at atmospheric pressure (bias below ε/2 per valve).

Friction smoothing: the slope F_c/(M v_f) of the smooth Coulomb friction at v = 0 is an
eigenvalue of the model near standstill; RK4 is stable for h·F_c/(M v_f) <= 2.78. The one-axis
default v_f = 0.02 m/s gives 3000 1/s on a 1 kg carriage, beyond what 4 steps of a 10 ms
sample (h = 2.5 ms) can integrate, and the optimiser then fails from rest. The gantry's
default is :data:`GANTRY_SMOOTHING`, v_f = 0.06 m/s (1000 1/s on 1 kg, h·slope = 2.5), which
softens the friction the model sees below 0.06 m/s.

The simulator clips P_r at the compressor pressure; the model has the smooth r <= 1 clip of
eq 8 instead (:mod:`.model`), so a receiver with nothing drawn settles slightly above it.

State z (scaled): axis 0's (x, v, P1, P2) / :data:`.model.STATE_SCALE`, axis 1's, ..., then
P_r / :data:`RECEIVER_SCALE`. Command u: one voltage per axis.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Sequence

import numpy as np

from plant import physics as ph
from plant.gantry_build import layout
from plant.params import SupplyParams

from .._validation import check_int_in_range, check_positive
from ..errors import MPCTypeError, MPCValueError
from .model import MAX_SUBSTEPS, STATE_SCALE, SmoothCylinderModel, Smoothing, smooth_primitives
from .ocp import state_box

__all__ = ["DRAW_WIDTH", "GANTRY_SMOOTHING", "RECEIVER_SCALE", "SmoothGantryModel"]

RECEIVER_SCALE = 1.0e5
"""Scale of the receiver-pressure state (bar)."""

GANTRY_SMOOTHING = Smoothing(v_friction=0.06)
"""The gantry model's default smoothing (module docstring: RK4 stability on a light carriage)."""

DRAW_WIDTH = 0.01
"""Corner width ε of the smooth draw, a fraction of a fully open filling valve's flow term."""


def _axis_equations(ax: SmoothCylinderModel) -> Any:
    """The equations of one axis bound as in ``ax`` (its smooth valve term), with the smooth
    draw of the module docstring in place of :func:`plant.physics.supply_draw`."""
    import casadi as ca

    eq, p = ax._eq, ax.params.as_tuple()
    eps = DRAW_WIDTH * float(eq.flow_function(p[ph.I_PSUP], p[ph.I_DF] * p[ph.I_PATM], p)) * p[ph.I_SMAX]

    def smooth_draw(q1: Any, q2: Any, p: Any) -> Any:
        pos = [0.5 * (q + ca.sqrt(q * q + eps * eps) - eps) for q in (q1, q2)]
        return eq.valve_mass_flow(pos[0] + pos[1], p)

    return ph.bind(smooth_primitives(ax.smoothing.minmax),
                   overrides={"valve_term": eq.valve_term, "supply_draw": smooth_draw})


class SmoothGantryModel:
    """Continuous-time smooth model ż = f(z, u) of an N-axis bench, in scaled states.

    Parameters
    ----------
    params : sequence of plant.CylinderParams
        One per axis, as :class:`plant.PneumaticGantry` takes them (its checks apply).
    carried_by : sequence of (int or None), optional
        Per axis, the axis whose carriage it rides on (None: the frame).
    supply : plant.SupplyParams, optional
        The shared supply; default ``SupplyParams()``.
    smoothing : Smoothing, optional
        Widths of the smooth approximations (every axis); default :data:`GANTRY_SMOOTHING`.

    Attributes
    ----------
    axes : tuple of SmoothCylinderModel
        The axes' models, each with its moving mass.
    n_axes, nz : int
        Axes (inputs and outputs) and scaled states.
    rhs : casadi.Function
        ``rhs(z, u) -> dz/dt``.
    """

    def __init__(self, params: Sequence[Any], carried_by: Sequence[int | None] | None = None,
                 supply: SupplyParams | None = None, smoothing: Smoothing | None = None) -> None:
        import casadi as ca

        lay = layout(params, carried_by, supply, math.inf)   # PlantValueError/PlantTypeError on bad benches
        self.params, self.carried_by, self.supply = lay.params, lay.carried_by, lay.supply
        self.moving_mass = lay.moving_mass
        smoothing = GANTRY_SMOOTHING if smoothing is None else smoothing
        self.axes = tuple(SmoothCylinderModel(dataclasses.replace(p, M=m), smoothing)
                          for p, m in zip(lay.params, lay.moving_mass))
        self.smoothing = self.axes[0].smoothing
        self.n_axes = n = len(self.axes)
        self.has_receiver = not lay.supply.is_constant
        self.nz = 4 * n + (1 if self.has_receiver else 0)
        z, u = ca.SX.sym("z", self.nz), ca.SX.sym("u", n)
        P_r = z[4 * n] * RECEIVER_SCALE if self.has_receiver else lay.supply.P_compressor
        rates, drawn = [], 0.0
        for k, ax in enumerate(self.axes):
            x, v, P1, P2 = (z[4 * k + i] * STATE_SCALE[i] for i in range(4))
            p = list(ax.params.as_tuple())
            p[ph.I_PSUP] = P_r                             # every valve fills from the receiver
            eq = _axis_equations(ax)
            F_df = eq.smooth_coulomb_friction(v, x, self.smoothing.v_friction, p)
            *ds, draw = eq.axis_rates(x, v, P1, P2, u[k], F_df, p)
            rates += [d / s for d, s in zip(ds, STATE_SCALE)]
            drawn = drawn + draw
        if self.has_receiver:
            eq, p0, sup = self.axes[0]._eq, self.axes[0].params.as_tuple(), lay.supply
            m_in = eq.supply_line_flow(sup.P_compressor, P_r, sup.S_line, p0)
            rates.append(eq.receiver_pressure_rate(m_in, drawn, sup.V_receiver, p0) / RECEIVER_SCALE)
        self.rhs = ca.Function("gantry_rhs", [z, u], [ca.vertcat(*rates)], ["z", "u"], ["dz"])

    def to_scaled(self, states: Any, receiver: float | None = None) -> np.ndarray:
        """SI states -> scaled state z.

        Parameters
        ----------
        states : array_like, shape (n_axes, 4)
            (x [m], v [m/s], P1 [Pa], P2 [Pa]) per axis (``PneumaticGantry.state``).
        receiver : float or None
            Receiver pressure [Pa abs] (``PneumaticGantry.supply_pressure``); needed when the
            model has a receiver, ignored otherwise.
        """
        s = np.asarray(states, dtype=float).reshape(self.n_axes, 4) / STATE_SCALE
        z = s.ravel()
        if self.has_receiver:
            if receiver is None:
                raise MPCValueError("receiver (the supply pressure, Pa) is needed: this model has a receiver state")
            z = np.append(z, float(receiver) / RECEIVER_SCALE)
        return z

    def output_mm(self, Z: Any) -> Any:
        """Positions in mm of scaled states: ``(n_axes, m)`` from ``(nz, m)`` (or ``(nz,)``).

        Parameters
        ----------
        Z : array_like or casadi.SX/MX
            Scaled states, one per column.
        """
        rows = [4 * k for k in range(self.n_axes)]
        scale = STATE_SCALE[0] * 1000.0
        if hasattr(Z, "nnz"):                      # CasADi
            import casadi as ca

            return ca.vertcat(*[Z[r, :] for r in rows]) * scale
        Z = np.asarray(Z, dtype=float)
        return Z[rows] * scale

    def discretize(self, Ts: float, substeps: int = 4, nested: bool = False) -> Any:
        """Zero-order-hold discretisation by classical RK4 with ``substeps`` equal steps.

        Parameters
        ----------
        Ts : float
            Sample period, s, > 0.
        substeps : int, optional
            RK4 steps per sample, in ``[1, MAX_SUBSTEPS]``. Default 4.
        nested : bool, optional
            False (default): one SX function, every RK4 step inlined. True: an MX function
            that calls one SX RK4 step ``substeps`` times; the same map, but its derivatives
            (and their generated C) call that step's derivative instead of repeating it, so
            the compiled code is several times smaller, faster to build and to run
            (``F.expand()`` gives the inlined SX function back).

        Returns
        -------
        casadi.Function
            ``F(z, u) -> z_next``, the commands held over ``Ts``.
        """
        import casadi as ca

        Ts = check_positive("Ts", Ts, unit="s")
        n = check_int_in_range("substeps", substeps, 1, MAX_SUBSTEPS)
        z, u = ca.SX.sym("z", self.nz), ca.SX.sym("u", self.n_axes)
        h = Ts / n
        k1 = self.rhs(z, u)
        k2 = self.rhs(z + h / 2 * k1, u)
        k3 = self.rhs(z + h / 2 * k2, u)
        k4 = self.rhs(z + h * k3, u)
        rk4 = ca.Function("rk4", [z, u], [z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)], ["z", "u"], ["z_next"])
        Sym = ca.MX if nested else ca.SX
        z, u = Sym.sym("z", self.nz), Sym.sym("u", self.n_axes)
        zk = z
        for _ in range(n):
            zk = rk4(zk, u)
        return ca.Function("F", [z, u], [zk], ["z", "u"], ["z_next"])

    def state_box(self, nodes: int) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the scaled shooting states: each axis's :func:`.ocp.state_box`, the
        receiver within 0.5 P_atm .. 1.2 P_compressor.

        Parameters
        ----------
        nodes : int
            Shooting nodes; the box is repeated for each.
        """
        lo, hi = zip(*(state_box(ax.params, 0) for ax in self.axes))
        lo, hi = list(lo), list(hi)
        if self.has_receiver:
            lo.append(np.array([0.5 * self.params[0].P_atm / RECEIVER_SCALE]))
            hi.append(np.array([1.2 * self.supply.P_compressor / RECEIVER_SCALE]))
        return np.tile(np.concatenate(lo), nodes), np.tile(np.concatenate(hi), nodes)


def check_model(model: Any) -> SmoothGantryModel:
    """``model`` if it is a :class:`SmoothGantryModel`, else ``MPCTypeError``."""
    if not isinstance(model, SmoothGantryModel):
        raise MPCTypeError(f"model must be a SmoothGantryModel, got {type(model).__name__}")
    return model
