"""Parameters of the simulated pneumatic bench (paper eqs 1-10, Table I).

The defaults are those of ``shared/plant-parameters.md``. :meth:`CylinderParams.as_array`
exports the numbers as a flat ``float64`` array, the parameter argument ``p`` of every
function in :mod:`plant.physics`; the ``I_*`` index constants into it are defined in
:mod:`plant.physics` and re-exported here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Tuple

import numpy as np

from ._validation import check_nonneg, check_nonneg_int, check_positive, check_real
from .errors import PlantTypeError, PlantValueError
from .stiffness import H_MIN, Stiffness, stiffness

__all__ = [
    "CylinderParams",
    "SupplyParams",
    "PARAM_NAMES",
    "N_FIXED",
    "I_A", "I_X01", "I_X02", "I_L", "I_M", "I_B", "I_FS", "I_FC", "I_VSTICK",
    "I_PSUP", "I_PATM", "I_T", "I_R", "I_GAMMA", "I_RCRIT", "I_DF",
    "I_VGAIN", "I_VDZ", "I_VOFF", "I_SMAX", "I_KV", "I_UMAX", "I_VTAU", "I_NBUMPS", "I_BUMPS",
]

# Layout of the flat parameter array ``p``: the index constants are defined in
# plant/physics.py (the file numba's cache is keyed on, so a layout change recompiles).
from .physics import (  # noqa: E402,F401
    I_A, I_B, I_BUMPS, I_DF, I_FC, I_FS, I_GAMMA, I_KV, I_L, I_M, I_NBUMPS, I_PATM,
    I_PSUP, I_R, I_RCRIT, I_SMAX, I_T, I_UMAX, I_VDZ, I_VGAIN, I_VOFF, I_VSTICK, I_VTAU,
    I_X01, I_X02, N_FIXED,
)

PARAM_NAMES: Tuple[str, ...] = (
    "A", "x01", "x02", "L", "M", "B", "F_s", "F_c", "v_stick", "P_supply", "P_atm", "T",
    "R", "gamma", "r_crit", "downstream_factor", "valve_gain", "valve_deadzone",
    "valve_offset", "S_max", "k_valve", "u_max", "valve_tau", "n_bumps",
)

#: Smallest valve time constant accepted [s] besides 0 (see ``CylinderParams.valve_tau``).
VALVE_TAU_MIN = 1e-3

#: Largest transport delay accepted [samples] (10 s at the bench's 10 ms): far beyond any
#: horizon, and the queue of commands in flight stays small.
DELAY_SAMPLES_MAX = 1000

#: Most friction bumps accepted: each is evaluated at every RK4 stage.
BUMPS_MAX = 16

Bump = Tuple[float, float, float]


@dataclass(frozen=True)
class CylinderParams:
    """Physical parameters of the rodless cylinder, its two servo valves and the scale.

    Defaults and sources: ``shared/plant-parameters.md``. SI units except ``resolution``
    and ``noise_std`` (mm) and ``valve_deadzone``/``u_max`` (V).

    Parameters
    ----------
    D : float
        Bore [m], > 0. The piston area is the property :attr:`A` = πD²/4.
    L : float
        Stroke [m], > 0 (eq 6).
    x01, x02 : float
        Dead-volume lengths of chambers 1 and 2 [m], > 0 (eq 5).
    M : float
        Moving mass [kg], > 0 (eq 1).
    B : float
        Viscous coefficient [N s/m], >= 0 (eq 1).
    F_s, F_c : float
        Static and Coulomb dry friction [N], 0 <= F_c <= F_s (eqs 1, 4).
    v_stick : float
        Karnopp stick window [m/s], > 0.
    friction_bumps : tuple of (centre [m], width [m], gain)
        Both friction levels are multiplied by 1 + Σ gain·exp(−((x − centre)/width)²);
        width > 0, gain >= 0, centre finite; at most 16 bumps.
    P_supply, P_atm : float
        Supply (absolute) and atmospheric pressures [Pa], 0 < P_atm < P_supply.
    T : float
        Air temperature [K], > 0 (eq 7).
    R : float
        Specific gas constant [J/(kg K)], > 0 (eq 7).
    gamma : float
        Ratio of specific heats, > 1 (eqs 5, 7, 8).
    r_crit : float
        Critical pressure ratio, 0 < r_crit < 1 (eq 8).
    downstream_factor : float
        Table I factor, 0 < downstream_factor <= 1.
    valve_gain : float
        b_i [Pa/V], > 0 (eq 10).
    valve_deadzone : float
        a_oi [V], 0 <= valve_deadzone < u_max (eq 10).
    S_max : float
        Orifice area limit [m²], > 0 (eq 9).
    k_valve : float
        k_i [m²/Pa], > 0 (eq 9).
    u_max : float
        Upper end of the command range [V], > 0 (minimum is 0).
    resolution : float
        Scale resolution [mm], >= 0 (0: no quantisation).
    noise_std : float
        Standard deviation of the Gaussian measurement noise [mm], >= 0: the scale's
        electrical noise and vibration.
    valve_tau : float
        Time constant τ [s] of each valve's first-order lag (0 or in [1e-3, 1] s; default 0,
        the paper's ideal valves). Real proportional pressure valves answer a step of the
        command with their own response; with τ > 0 the reference pressure each valve
        regulates to is a state of the integrator (:func:`plant.physics.valve_lag_rate`).
    delay_samples : int
        Transport delay [whole samples], in [0, 1000] (default 0): a command given to
        ``PneumaticCylinder.step`` reaches the valves this many samples later (until then
        the valves hold the earlier commands, neutral u_max/2 at the start). It stands for
        acquisition and computation time on a real bench; in the loop a measurement delay
        of the same length is indistinguishable from it.

    Notes
    -----
    The reference pressure of eq 10 saturates at the supply, P_ref = min(a_i + b_i·u_i,
    P_supply) (:func:`plant.physics.reference_pressure`), as on a real proportional
    pressure valve. So ``P_supply`` can be lowered without changing ``valve_gain``: with
    ``valve_gain·(u_max − valve_deadzone) > P_supply − P_atm`` the valve reaches the supply
    pressure before ``u_max`` and commands above that point change nothing. (With the
    defaults, P_ref(u_max) = 7.80e5 Pa < P_supply = 8.013e5 Pa: no saturation.)

    Stiffness: the simulator's internal step adapts to the parameters
    (:attr:`stiffness`, :mod:`plant.stiffness`); parameters so stiff that they would need
    a step below :data:`plant.stiffness.H_MIN` (1e-6 s: a very large B/M, a very small mass
    on the chambers' air, an extremely fast valve into tiny dead volumes) are refused here,
    with the stiffest rate named.
    """

    D: float = 0.032
    L: float = 0.5
    x01: float = 0.02
    x02: float = 0.02
    M: float = 2.0
    B: float = 200.0
    F_s: float = 80.0
    F_c: float = 60.0
    v_stick: float = 1e-3
    friction_bumps: Tuple[Bump, ...] = ((0.12, 0.02, 0.4), (0.38, 0.02, 0.4))
    P_supply: float = 8.013e5
    P_atm: float = 1.01325e5
    T: float = 293.15
    R: float = 287.0
    gamma: float = 1.4
    r_crit: float = 0.528
    downstream_factor: float = 0.9
    valve_gain: float = 0.07e6
    valve_deadzone: float = 0.3
    S_max: float = 5e-6
    k_valve: float = 1e-10
    u_max: float = 10.0
    resolution: float = 1e-3
    noise_std: float = 0.0
    valve_tau: float = 0.0
    delay_samples: int = 0

    def __post_init__(self) -> None:
        checks = {
            # name: (lower, lower_inclusive, upper, upper_inclusive, text)
            "D": (0.0, False, math.inf, False, "> 0 m"),
            "L": (0.0, False, math.inf, False, "> 0 m"),
            "x01": (0.0, False, math.inf, False, "> 0 m"),
            "x02": (0.0, False, math.inf, False, "> 0 m"),
            "M": (0.0, False, math.inf, False, "> 0 kg"),
            "B": (0.0, True, math.inf, False, ">= 0 N s/m"),
            "F_s": (0.0, True, math.inf, False, ">= 0 N"),
            "F_c": (0.0, True, math.inf, False, ">= 0 N"),
            "v_stick": (0.0, False, math.inf, False, "> 0 m/s"),
            "P_atm": (0.0, False, math.inf, False, "> 0 Pa"),
            "P_supply": (0.0, False, math.inf, False, "> 0 Pa"),
            "T": (0.0, False, math.inf, False, "> 0 K"),
            "R": (0.0, False, math.inf, False, "> 0 J/(kg K)"),
            "gamma": (1.0, False, math.inf, False, "> 1"),
            "r_crit": (0.0, False, 1.0, False, "in (0, 1)"),
            "downstream_factor": (0.0, False, 1.0, True, "in (0, 1]"),
            "valve_gain": (0.0, False, math.inf, False, "> 0 Pa/V"),
            "valve_deadzone": (0.0, True, math.inf, False, ">= 0 V"),
            "S_max": (0.0, False, math.inf, False, "> 0 m^2"),
            "k_valve": (0.0, False, math.inf, False, "> 0 m^2/Pa"),
            "u_max": (0.0, False, math.inf, False, "> 0 V"),
            "resolution": (0.0, True, math.inf, False, ">= 0 mm"),
            "noise_std": (0.0, True, math.inf, False, ">= 0 mm"),
        }
        for name, (lo, lo_inc, hi, hi_inc, text) in checks.items():
            v = check_real(name, getattr(self, name))
            ok_lo = v >= lo if lo_inc else v > lo
            ok_hi = v <= hi if hi_inc else v < hi
            if not (ok_lo and ok_hi):
                raise PlantValueError(f"{name} must be {text}, got {v!r}")
            object.__setattr__(self, name, v)
        if self.F_c > self.F_s:
            raise PlantValueError(
                f"F_c must be <= F_s = {self.F_s!r} N (and >= 0), got {self.F_c!r}")
        if self.P_supply <= self.P_atm:
            raise PlantValueError(
                f"P_supply must be > P_atm = {self.P_atm!r} Pa, got {self.P_supply!r}")
        if self.valve_deadzone >= self.u_max:
            raise PlantValueError(
                f"valve_deadzone must be in [0, u_max = {self.u_max!r}) V, "
                f"got {self.valve_deadzone!r}")
        object.__setattr__(self, "friction_bumps", self._checked_bumps(self.friction_bumps))
        self._check_realism()
        self._check_stiffness()

    def _check_stiffness(self) -> None:
        s = stiffness(self.as_array())
        if not s.step >= H_MIN:
            name, rate = s.dominant
            raise PlantValueError(
                f"these parameters need an internal RK4 step of {s.step:.3g} s, below H_MIN = "
                f"{H_MIN:g} s, the smallest step the simulator takes: the stiffest rate is {name} = "
                f"{rate:.3g} 1/s (plant.stiffness)")
        object.__setattr__(self, "_stiffness", s)

    @property
    def stiffness(self) -> Stiffness:
        """The rates of the linearised equations and the internal step they allow
        (:mod:`plant.stiffness`)."""
        return self._stiffness  # type: ignore[attr-defined]

    def _check_realism(self) -> None:
        tau = check_real("valve_tau", self.valve_tau)
        if tau != 0.0 and not VALVE_TAU_MIN <= tau <= 1.0:
            raise PlantValueError(
                f"valve_tau must be 0 (ideal valves) or in [{VALVE_TAU_MIN:g}, 1] s, got {tau!r}")
        object.__setattr__(self, "valve_tau", tau)
        d = check_nonneg_int("delay_samples", self.delay_samples)
        if d > DELAY_SAMPLES_MAX:
            raise PlantValueError(f"delay_samples must be an integer in [0, {DELAY_SAMPLES_MAX}] "
                                  f"(samples), got {d}")
        object.__setattr__(self, "delay_samples", d)

    @staticmethod
    def _checked_bumps(bumps: object) -> Tuple[Bump, ...]:
        try:
            items = tuple(bumps)  # type: ignore[arg-type]
        except TypeError:
            raise PlantTypeError(
                "friction_bumps must be a sequence of (centre, width, gain) triples, "
                f"got {type(bumps).__name__}") from None
        if len(items) > BUMPS_MAX:
            raise PlantValueError(f"friction_bumps must hold at most {BUMPS_MAX} bumps, got {len(items)}")
        out = []
        for k, b in enumerate(items):
            try:
                triple = tuple(b)
            except TypeError:
                raise PlantTypeError(
                    f"friction_bumps[{k}] must be a (centre, width, gain) triple, "
                    f"got {type(b).__name__}") from None
            if len(triple) != 3:
                raise PlantValueError(
                    f"friction_bumps[{k}] must be a (centre, width, gain) triple, "
                    f"got {len(triple)} values")
            c = check_real(f"friction_bumps[{k}] centre", triple[0])
            w = check_positive(f"friction_bumps[{k}] width", triple[1], unit="m")
            g = check_nonneg(f"friction_bumps[{k}] gain", triple[2])
            out.append((c, w, g))
        return tuple(out)

    @property
    def A(self) -> float:
        """Piston area πD²/4 [m²] (eqs 1-7)."""
        return math.pi * self.D ** 2 / 4.0

    @property
    def valve_offset(self) -> float:
        """a_i of eq 10 [Pa]: P_atm − b·a_oi, so P_ref is continuous at u = a_oi."""
        return self.P_atm - self.valve_gain * self.valve_deadzone

    def as_array(self) -> np.ndarray:
        """Return the flat ``float64`` parameter array ``p`` of :mod:`plant.physics`.

        Layout: the ``I_*`` index constants of :mod:`plant.params` (names in
        :data:`PARAM_NAMES`), then ``(centre, width, gain)`` for each friction bump from
        index :data:`I_BUMPS`; ``p[I_NBUMPS]`` holds the number of bumps.
        """
        fixed = [
            self.A, self.x01, self.x02, self.L, self.M, self.B, self.F_s, self.F_c,
            self.v_stick, self.P_supply, self.P_atm, self.T, self.R, self.gamma,
            self.r_crit, self.downstream_factor, self.valve_gain, self.valve_deadzone,
            self.valve_offset, self.S_max, self.k_valve, self.u_max, self.valve_tau,
            float(len(self.friction_bumps)),
        ]
        for b in self.friction_bumps:
            fixed.extend(b)
        return np.asarray(fixed, dtype=np.float64)

    def as_tuple(self) -> Tuple[float, ...]:
        """The same numbers as :meth:`as_array`, as a tuple of Python floats (handy for
        the CasADi binding of :mod:`plant.physics`)."""
        return tuple(float(v) for v in self.as_array())



#: The heavier, stickier bench with a lower supply of the precision figures (issue 11,
#: docs/precision.md): twice the moving mass, 1.5 times the static and Coulomb friction, a
#: 0.5 MPa gauge supply: a wider dead band and a larger smallest breakaway jump than the
#: default bench (their figures in docs/precision.md).
HEAVY_BENCH = CylinderParams(M=4.0, F_s=120.0, F_c=90.0, P_supply=0.5e6 + 1.01325e5)


@dataclass(frozen=True)
class SupplyParams:
    """The shared supply of a multi-axis bench (:class:`plant.PneumaticGantry`): a receiver
    of volume ``V_receiver`` fed through a supply line from the compressor, drained by the
    filling flow of every valve (:func:`plant.physics.receiver_pressure_rate`).

    The receiver's pressure is the supply pressure of eqs 7 and 10 (Table I's P_u when
    filling) of every axis; it sags when the axes draw more than the line delivers.
    Defaults (assumptions, as in ``shared/plant-parameters.md``): the bench's 0.7 MPa gauge
    compressor, a 1 L receiver, a line restriction (regulator, 4 mm tube) of 4 mm²
    effective area, less than the 10 mm² two fully open filling valves take.

    Parameters
    ----------
    P_compressor : float
        Compressor (upstream) pressure [Pa abs], > 0; each axis's ``P_supply`` must equal it.
    V_receiver : float
        Receiver volume [m³], > 0; ``math.inf`` is a constant supply at ``P_compressor``
        (:meth:`constant`, the single cylinder's supply).
    S_line : float
        Effective area of the supply line [m²], > 0 (eqs 7-8 with P_u = ``P_compressor``).
    """

    P_compressor: float = 8.013e5
    V_receiver: float = 1e-3
    S_line: float = 4e-6

    def __post_init__(self) -> None:
        object.__setattr__(self, "P_compressor", check_positive("P_compressor", self.P_compressor, unit="Pa"))
        object.__setattr__(self, "V_receiver",
                           check_positive("V_receiver", self.V_receiver, unit="m^3", allow_inf=True))
        object.__setattr__(self, "S_line", check_positive("S_line", self.S_line, unit="m^2"))

    @classmethod
    def constant(cls, P_supply: float = 8.013e5) -> "SupplyParams":
        """An ideal supply (infinite receiver): the constant supply the single cylinder sees.

        Parameters
        ----------
        P_supply : float, optional
            The pressure it holds [Pa abs], > 0; the axes' ``CylinderParams.P_supply``.
            Default 8.013e5 (0.7 MPa gauge).
        """
        return cls(P_compressor=P_supply, V_receiver=math.inf)

    @property
    def is_constant(self) -> bool:
        """Whether the supply pressure never sags (``V_receiver`` infinite)."""
        return math.isinf(self.V_receiver)

    def as_array(self) -> np.ndarray:
        """The supply array ``[P_r, P_c, V_r, S_line]`` of :func:`plant.physics.gantry_substep`,
        the receiver charged to the compressor pressure (``P_r = P_c``)."""
        return np.array([self.P_compressor, self.P_compressor, self.V_receiver, self.S_line])
