"""The layout of a multi-axis bench (:class:`plant.PneumaticGantry`): the axes' parameters
checked against one supply, the carried masses added to their carriers, the parameter
matrix of :func:`plant.physics.gantry_substep` and the internal RK4 step it needs.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np

from . import physics as _ph
from .errors import PlantTypeError, PlantValueError
from .params import CylinderParams, SupplyParams
from .stiffness import H_MIN, RK4_COURANT

__all__ = ["GantryLayout", "layout", "MAX_AXES"]

#: Most axes a bench may have: each adds its equations to every RK4 stage.
MAX_AXES = 16

#: Receiver pressures of the grid on which the supply line's slope is bounded.
_N_RECEIVER = 257

#: Chamber (and receiver) pressures of the coarser grid of the valves' draw.
_N_CHAMBER = 16

#: The fields that describe the air, shared by every axis and the supply line (eqs 7-8).
_AIR = ("P_atm", "T", "R", "gamma", "r_crit")


@dataclass(frozen=True)
class GantryLayout:
    """A checked multi-axis layout.

    Attributes
    ----------
    params : tuple of CylinderParams
        The axes as given.
    carried_by : tuple of (int or None)
        The axis each axis rides on (None: on the frame).
    moving_mass : tuple of float
        Each axis's moving mass with every axis it carries, directly or not [kg] (eq 1's M).
    P : numpy.ndarray
        ``(n_axes, n_p)`` parameter matrix, one :meth:`CylinderParams.as_array` per row with
        the moving mass in ``I_M``, padded with zeros (after the friction bumps).
    supply : SupplyParams
        The shared supply.
    h_max : float
        The longest internal RK4 step the axes' and the receiver's stiffness allow [s].
    """

    params: Tuple[CylinderParams, ...]
    carried_by: Tuple[Optional[int], ...]
    moving_mass: Tuple[float, ...]
    P: np.ndarray
    supply: SupplyParams
    h_max: float

    @property
    def n_axes(self) -> int:
        """Number of axes."""
        return len(self.params)


def _check_params(params: object) -> Tuple[CylinderParams, ...]:
    try:
        axes = tuple(params)  # type: ignore[arg-type]
    except TypeError:
        raise PlantTypeError(f"params must be a sequence of CylinderParams, got {type(params).__name__}") from None
    if not 1 <= len(axes) <= MAX_AXES:
        raise PlantValueError(f"params must hold 1 to {MAX_AXES} CylinderParams (one per axis), got {len(axes)}")
    for k, p in enumerate(axes):
        if not isinstance(p, CylinderParams):
            raise PlantTypeError(f"params[{k}] must be a CylinderParams, got {type(p).__name__}")
        if p.valve_tau != 0.0 or p.delay_samples != 0:
            raise PlantValueError(
                f"params[{k}] has valve_tau = {p.valve_tau!r} s and delay_samples = {p.delay_samples!r}: "
                "the gantry simulates the paper's ideal valves without transport delay (both must be 0)")
        for name in _AIR:
            if getattr(p, name) != getattr(axes[0], name):
                raise PlantValueError(
                    f"params[{k}].{name} = {getattr(p, name)!r} differs from params[0].{name} = "
                    f"{getattr(axes[0], name)!r}: the axes share one supply of the same air")
    return axes


def _check_carried_by(carried_by: object, n: int) -> Tuple[Optional[int], ...]:
    if carried_by is None:
        return (None,) * n
    try:
        links = tuple(carried_by)  # type: ignore[arg-type]
    except TypeError:
        raise PlantTypeError(f"carried_by must be a sequence of axis indices or None, "
                             f"got {type(carried_by).__name__}") from None
    if len(links) != n:
        raise PlantValueError(f"carried_by must have one entry per axis ({n}), got {len(links)}")
    for k, c in enumerate(links):
        if c is None:
            continue
        if isinstance(c, (bool, np.bool_)) or not isinstance(c, (int, np.integer)) or not 0 <= c < n or c == k:
            raise PlantValueError(
                f"carried_by[{k}] must be None (on the frame) or the index of another axis in [0, {n - 1}], got {c!r}")
    out = tuple(None if c is None else int(c) for c in links)
    for k in range(n):
        seen, c = {k}, out[k]
        while c is not None:
            if c in seen:
                raise PlantValueError(f"carried_by has a cycle through axis {k}: no axis can carry itself")
            seen.add(c)
            c = out[c]
    return out


def _moving_masses(axes: Sequence[CylinderParams], links: Sequence[Optional[int]]) -> Tuple[float, ...]:
    """Each axis's own moving mass plus that of every axis riding on it (recursively)."""
    mass = [p.M for p in axes]
    for k in range(len(axes)):
        c = links[k]
        while c is not None:
            mass[c] += axes[k].M
            c = links[c]
    return tuple(mass)


def _draw_slope(p: np.ndarray, grid: np.ndarray) -> float:
    """max |dṁ/dP_r| [kg/(s·Pa)] of one fully open filling valve of axis ``p`` over receiver
    pressures ``grid`` and chamber pressures between 0.9·P_atm and the receiver's."""
    q = p.copy()
    slopes = [0.0]
    for P_i in np.linspace(0.9 * p[_ph.I_PATM], grid[-1], _N_CHAMBER):
        draw = []
        for P_r in grid:
            q[_ph.I_PSUP] = P_r
            draw.append(_ph.supply_draw(_ph.valve_flow(P_r, P_i, q), 0.0, q))
        slopes.append(float(np.max(np.abs(np.diff(draw) / np.diff(grid)))))
    return max(slopes)


def _receiver_step(supply: SupplyParams, rows: Sequence[np.ndarray]) -> float:
    """The step the receiver allows [s]: ``RK4_COURANT`` over R T/V_r times the largest slope
    of its net inflow in its own pressure (the supply line's, plus both filling valves of
    every axis), on a grid of receiver pressures up to the compressor's."""
    if supply.is_constant:
        return math.inf
    p, Pc = rows[0], supply.P_compressor
    grid = np.linspace(p[_ph.I_PATM], Pc, _N_RECEIVER)
    flow = np.array([_ph.supply_line_flow(Pc, P_r, supply.S_line, p) for P_r in grid])
    slope = float(np.max(np.abs(np.diff(flow) / np.diff(grid))))
    slope += sum(2.0 * _draw_slope(r, grid[::_N_RECEIVER // _N_CHAMBER]) for r in rows)
    rate = p[_ph.I_R] * p[_ph.I_T] * slope / supply.V_receiver
    return math.inf if rate <= 0.0 else RK4_COURANT / rate


def layout(params: object, carried_by: object, supply: object, h_max_default: float) -> GantryLayout:
    """Check a multi-axis bench's arguments and build its :class:`GantryLayout`.

    Parameters
    ----------
    params : sequence of CylinderParams
        One per axis (1 to :data:`MAX_AXES`), ideal valves (``valve_tau = 0``), no transport
        delay, the same air (``P_atm, T, R, gamma, r_crit``) and ``P_supply`` equal to the
        supply's ``P_compressor``.
    carried_by : sequence of (int or None) or None
        Per axis, the index of the axis whose carriage it rides on, or None; no cycles.
    supply : SupplyParams or None
        The shared supply (None: ``SupplyParams()``).
    h_max_default : float
        The integrator's default longest step [s] (:data:`plant.integrator.H_MAX`).

    Raises
    ------
    PlantTypeError, PlantValueError
        Naming the argument and what is allowed.
    """
    axes = _check_params(params)
    links = _check_carried_by(carried_by, len(axes))
    if supply is None:
        supply = SupplyParams()
    if not isinstance(supply, SupplyParams):
        raise PlantTypeError(f"supply must be a SupplyParams, got {type(supply).__name__}")
    for k, p in enumerate(axes):
        if p.P_supply != supply.P_compressor:
            raise PlantValueError(
                f"params[{k}].P_supply = {p.P_supply!r} Pa must equal supply.P_compressor = "
                f"{supply.P_compressor!r} Pa: every axis is fed by the one supply")
    mass = _moving_masses(axes, links)
    loaded = [dataclasses.replace(p, M=m) for p, m in zip(axes, mass)]
    rows = [p.as_array() for p in loaded]
    P = np.zeros((len(rows), max(r.size for r in rows)))
    for k, r in enumerate(rows):
        P[k, :r.size] = r
    h_receiver = _receiver_step(supply, rows)
    if h_receiver < H_MIN:
        raise PlantValueError(
            f"supply.V_receiver = {supply.V_receiver!r} m^3 is too small for its line and valves: the receiver "
            f"would need an internal RK4 step of {h_receiver:.3g} s, below H_MIN = {H_MIN:g} s")
    h = min([h_max_default, h_receiver] + [p.stiffness.step for p in loaded])
    return GantryLayout(params=axes, carried_by=links, moving_mass=mass, P=P, supply=supply, h_max=h)
