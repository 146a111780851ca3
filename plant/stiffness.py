"""How short the simulator's RK4 step must be for given parameters: a bound on the fastest
rate of the linearised equations (paper eqs 1-10), from which :class:`plant.PneumaticCylinder`
takes its internal step and :class:`plant.CylinderParams` refuses parameters no affordable
step resolves.

The rates, each an upper bound over the states the simulator allows (``x`` in ``[0, L]``,
chamber pressures in ``[0.9·P_atm, P_supply]``, valve references in ``[P_atm, P_supply]``):

``viscous``
    B/M [1/s], the velocity's own decay in eqs 3-4.
``air spring``
    ω = sqrt(γ·A·P_supply·(1/l1 + 1/l2)/M) [rad/s], the piston on the compressed air of both
    chambers (eqs 3-6 linearised in x), at the end of the stroke where one chamber is only its
    dead volume; friction bumps add their position stiffness F_c·Σ gain·max|d bump/dx|/M in
    quadrature (a position-dependent friction force acts as a spring).
``valve flow``
    (max |∂(f·S)/∂P| + γ·v_max)/min(x01, x02) [1/s], the chamber pressure's own rate in eq 5:
    the valve terms of eqs 7-9 and Table I differentiated numerically over the whole pressure
    box, plus the adiabatic term γ·P·v/l, at the smallest chamber (the dead volume at a stop).
    v_max is the viscous terminal speed A·(P_supply − 0.9·P_atm)/B, or, with B = 0, the speed
    at which the largest inflow only keeps the pressure of an expanding chamber.
``valve lag``
    1/valve_tau [1/s] when the valve lag is on.

Their sum bounds the spectral radius of the Jacobian (each row of it is dominated by one of
them), and the step is ``RK4_COURANT / sum``: at h·λ <= 1 classical RK4 is well inside its
stability interval (2.78 on the real axis, 2.83 on the imaginary one) and resolves the
fast modes instead of merely damping them. The default bench needs less than the default
step (:data:`plant.integrator.H_MAX`), so its trajectories do not change;
``docs/simulator-accuracy.md`` has the grid over parameters against converged references.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Tuple

import numpy as np

from . import physics as _ph

__all__ = ["RK4_COURANT", "OSCILLATION_COURANT", "TRAVEL_STEPS", "H_MIN", "Stiffness", "stiffness"]

#: Largest h·λ the simulator lets RK4 take on the fastest rate of :func:`stiffness`.
RK4_COURANT = 1.0

#: Largest h·ω RK4 may take on the air spring: its phase error, (h·ω)⁴/120 per radian,
#: accumulates over every period of a lightly damped piston instead of dying out.
OSCILLATION_COURANT = 1.0 / 16.0

#: Smallest internal step the simulator takes [s]: one second of bench time then costs 1e6
#: RK4 steps (about half a second). Parameters that need less are refused.
H_MIN = 1e-6

#: Internal steps the piston takes at least to cross the smaller dead volume at its top
#: speed: an end stop is met within one step, so this bounds how far the stop's timing errs.
TRAVEL_STEPS = 10.0

_NP = _ph.bind({"sqrt": np.sqrt, "exp": np.exp, "tanh": np.tanh, "sign": np.sign,
                "fmin": np.minimum, "fmax": np.maximum, "if_else": np.where})
_N_P = 257          # chamber pressures of the grid
_N_REF = 17         # valve reference pressures of the grid


@dataclass(frozen=True)
class Stiffness:
    """The rates of the module docstring [1/s] and the step they allow.

    Attributes
    ----------
    viscous, air_spring, valve_flow, valve_lag : float
        The rates (module docstring) [1/s].
    """

    viscous: float
    air_spring: float
    valve_flow: float
    valve_lag: float
    travel: float = 0.0

    @property
    def rate(self) -> float:
        """Their sum, a bound on the fastest rate of the linearised equations [1/s]."""
        return self.viscous + self.air_spring + self.valve_flow + self.valve_lag + self.travel

    @property
    def step(self) -> float:
        """The longest internal RK4 step these parameters allow [s]: ``RK4_COURANT / rate``,
        and at most ``OSCILLATION_COURANT / air_spring`` (module docstring)."""
        r = self.rate
        h = math.inf if r <= 0.0 else RK4_COURANT / r
        if self.air_spring > 0.0:
            h = min(h, OSCILLATION_COURANT / self.air_spring)
        return h

    @property
    def dominant(self) -> Tuple[str, float]:
        """``(name, rate)`` of the rate that limits the step most (the air spring weighted by
        ``RK4_COURANT / OSCILLATION_COURANT``)."""
        named = {"viscous B/M": self.viscous, "air spring (mass M on the chambers' air)": self.air_spring,
                 "valve flow into the dead volumes (k_valve, S_max, x01, x02)": self.valve_flow,
                 "valve lag 1/valve_tau": self.valve_lag,
                 "travel v_max/dead volume (a fast piston at the end stops)": self.travel}
        weight = {"air spring (mass M on the chambers' air)": RK4_COURANT / OSCILLATION_COURANT}
        name = max(named, key=lambda n: named[n] * weight.get(n, 1.0))
        return name, named[name]


def _valve_slope(p: np.ndarray) -> float:
    """max |∂(f·S)/∂P_i| [m/s] of eqs 7-9 and Table I over the pressure box (central
    differences on a grid of chamber and reference pressures)."""
    lo, hi = 0.9 * p[_ph.I_PATM], p[_ph.I_PSUP]
    P = np.linspace(lo, hi, _N_P)[:, None]
    ref = np.linspace(p[_ph.I_PATM], hi, _N_REF)[None, :]
    d = 1e-6 * hi
    with np.errstate(all="ignore"):
        slope = (_NP.valve_flow(ref, P + d, p) - _NP.valve_flow(ref, P - d, p)) / (2.0 * d)
    slope = np.abs(slope[np.isfinite(slope)])
    return float(slope.max()) if slope.size else math.inf


def _top_speed(p: np.ndarray, q_max: float) -> float:
    """An upper bound of the piston speed [m/s] (module docstring)."""
    dp = p[_ph.I_PSUP] - 0.9 * p[_ph.I_PATM]
    flow_bound = q_max / (p[_ph.I_GAMMA] * 0.9 * p[_ph.I_PATM])
    if p[_ph.I_B] > 0.0:
        return min(p[_ph.I_A] * dp / p[_ph.I_B], flow_bound)
    return flow_bound


def stiffness(p: np.ndarray) -> Stiffness:
    """The rates of the linearised bench (module docstring) for a parameter array.

    Parameters
    ----------
    p : numpy.ndarray
        The flat parameter array of :meth:`plant.CylinderParams.as_array`.

    Returns
    -------
    Stiffness
    """
    return _stiffness(tuple(float(v) for v in p))


@lru_cache(maxsize=256)
def _stiffness(values: Tuple[float, ...]) -> Stiffness:
    p = np.asarray(values, dtype=np.float64)
    A, M, g = p[_ph.I_A], p[_ph.I_M], p[_ph.I_GAMMA]
    L, x01, x02 = p[_ph.I_L], p[_ph.I_X01], p[_ph.I_X02]
    viscous = p[_ph.I_B] / M
    ends = max(1.0 / x01 + 1.0 / (L + x02), 1.0 / (L + x01) + 1.0 / x02)
    spring2 = g * A * p[_ph.I_PSUP] * ends / M
    bump_slope = 0.0
    for k in range(int(p[_ph.I_NBUMPS])):
        j = _ph.I_BUMPS + 3 * k
        bump_slope += p[j + 2] * math.sqrt(2.0 / math.e) / p[j + 1]   # max |d/dz exp(-z^2)| / width
    spring2 += p[_ph.I_FC] * bump_slope / M
    q_max = float(np.max(np.abs(_NP.valve_flow(np.array([p[_ph.I_PSUP], p[_ph.I_PATM]]),
                                                np.array([0.9 * p[_ph.I_PATM], p[_ph.I_PSUP]]), p))))
    v_max = _top_speed(p, q_max)
    valve = (_valve_slope(p) + g * v_max) / min(x01, x02)
    lag = 1.0 / p[_ph.I_VTAU] if p[_ph.I_VTAU] > 0.0 else 0.0
    return Stiffness(viscous=float(viscous), air_spring=math.sqrt(spring2), valve_flow=float(valve),
                     valve_lag=float(lag), travel=float(TRAVEL_STEPS * v_max / min(x01, x02)))
