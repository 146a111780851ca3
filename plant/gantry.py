"""The simulated multi-axis bench: :class:`PneumaticGantry`, N cylinders on one supply.

Each axis is the paper's bench (eqs 1-10, Table I, Karnopp friction, end stops, its own
:class:`~plant.params.CylinderParams`); the axes are coupled through the shared receiver of
:class:`~plant.params.SupplyParams` (its pressure is every valve's supply pressure and every
filling valve drains it) and through mounting (an axis carried by another adds its moving
mass to the carrier's; the axes are taken as orthogonal, so a carried axis's own thrust
does not push its carrier). All of it is integrated together by the compiled kernel
:func:`plant.physics.gantry_advance` (one RK4 step for every axis and the receiver).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from . import physics as _ph
from .cylinder import _check_h_max, _check_Ts
from .errors import PlantTypeError, PlantValueError
from .gantry_build import GantryLayout, layout
from .params import CylinderParams, SupplyParams

__all__ = ["PneumaticGantry", "GantryResult"]


@dataclass(frozen=True)
class GantryResult:
    """Output of :meth:`PneumaticGantry.simulate`, one row per sample.

    Attributes
    ----------
    t : ndarray, shape (T,)
        Sample times [s] at the end of each held command (the bench clock).
    u : ndarray, shape (T, n_axes)
        Commands applied (saturated into [0, u_max]) [V].
    y : ndarray, shape (T, n_axes)
        Measured positions [mm] (quantised, with noise if ``noise_std > 0``).
    states : ndarray, shape (T, n_axes, 4)
        True ``(x, v, P1, P2)`` of every axis after each sample [m, m/s, Pa, Pa].
    receiver : ndarray, shape (T,)
        Receiver (supply) pressure after each sample [Pa].
    """

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    states: np.ndarray
    receiver: np.ndarray


class PneumaticGantry:
    """N pneumatic axes on one supply, stepped at their own sampling period.

    Parameters
    ----------
    params : sequence of CylinderParams
        One per axis (1 to 16): its own stroke, mass, friction, valves and scale. Ideal
        valves (``valve_tau = 0``), no ``delay_samples``, one air, and ``P_supply`` equal to
        ``supply.P_compressor``.
    carried_by : sequence of (int or None), optional
        Per axis, the axis whose carriage it rides on (None: the frame). ``[None, 0]`` is an
        XY gantry whose Y axis rides on X. Default: every axis on the frame.
    supply : SupplyParams, optional
        The shared receiver and supply line (default ``SupplyParams()``);
        ``SupplyParams.constant(P)`` holds the supply at ``P``, the single cylinder's case.
    Ts : float, optional
        Sampling period [s] of :meth:`step`, in (0, 1]. Default 0.01.
    x0 : float or sequence of float, optional
        Initial positions [m], each in [0, L]; one value for all axes. Default 0.25.
    seed : int, optional
        Seed of the measurement-noise generator (used where ``noise_std > 0``).
    h_max : float, optional
        Longest internal RK4 step [s]; default the shortest the axes' and the receiver's
        stiffness allow, at most :data:`plant.integrator.H_MAX`.

    Notes
    -----
    Plant protocol (:mod:`plant.protocol`): ``step(u)`` holds the command vector ``u`` [V]
    for ``Ts`` and returns the measured positions [mm]; :meth:`measure`, :meth:`reset`.
    Commands outside [0, u_max] saturate and are counted per axis in
    :attr:`saturated_steps`. With one axis and ``SupplyParams.constant(p.P_supply)`` the
    bench is :class:`plant.PneumaticCylinder` (same equations, same steps).
    """

    def __init__(self, params: Sequence[CylinderParams], carried_by: Optional[Sequence[Optional[int]]] = None,
                 supply: Optional[SupplyParams] = None, Ts: float = 0.01, x0: object = 0.25,
                 seed: Optional[int] = None, h_max: Optional[float] = None) -> None:
        from . import integrator as _ig  # lazy, as PneumaticCylinder: numba on first construction

        self._ig = _ig
        self._layout: GantryLayout = layout(params, carried_by, supply, _ig.H_MAX)
        self._h_max = self._layout.h_max if h_max is None else _check_h_max(h_max)
        self._Ts = _check_Ts(Ts)
        self._n = _ig.n_substeps(self._Ts, self._h_max)
        lay = self._layout
        self._u_max = np.array([p.u_max for p in lay.params])
        self._res = np.array([p.resolution for p in lay.params])
        self._quantised = bool(np.all(self._res > 0.0))
        self._res_safe = np.where(self._res > 0.0, self._res, 1.0)
        self._noise = np.array([p.noise_std for p in lay.params])
        self._noisy = bool(np.any(self._noise > 0.0))
        self._P0 = np.array([_ph.reference_pressure(0.5 * p.u_max, p.as_array()) for p in lay.params])
        self._seed = seed
        self._x0 = self._check_x0(x0)
        self._work = np.zeros((5, lay.n_axes, 4))
        self.reset()

    # ------------------------------------------------------------------ helpers
    def _check_x0(self, x0: object) -> np.ndarray:
        try:
            x = np.broadcast_to(np.asarray(x0, dtype=float), (self.n_axes,)).copy()
        except (TypeError, ValueError):
            raise PlantTypeError(f"x0 must be a position [m] or one per axis ({self.n_axes}), got {x0!r}") from None
        L = np.array([p.L for p in self._layout.params])
        if not np.all((x >= 0.0) & (x <= L)):
            raise PlantValueError(f"x0 must be in [0, L] m on every axis (L = {L.tolist()}), got {x0!r}")
        return x

    def _commands(self, u: object, shape: tuple) -> np.ndarray:
        raw = np.asarray(u)
        if raw.dtype.kind not in "iuf":     # text, bytes, bools and objects are mistakes, not volts
            raise PlantTypeError(f"u must be real voltages, one per axis ({self.n_axes}), got {u!r}")
        arr = raw.astype(np.float64)
        if arr.shape != shape:
            raise PlantValueError(f"u must have shape {shape} (voltages, one per axis), got {np.shape(u)}")
        if not np.all(np.isfinite(arr)):
            raise PlantValueError("u must hold finite voltages (saturated into [0, u_max] V)")
        return arr

    def _measured(self, x_m: np.ndarray) -> np.ndarray:
        """Positions [m] as the scales read them [mm]: noise, then quantisation."""
        y = x_m * 1000.0
        if self._noisy:
            y = y + self._noise * self._rng.standard_normal(y.shape)
        if self._quantised:
            return np.round(y / self._res) * self._res
        return np.where(self._res > 0.0, np.round(y / self._res_safe) * self._res_safe, y)

    # ------------------------------------------------------------------ public API
    @property
    def n_axes(self) -> int:
        """Number of axes (inputs and outputs)."""
        return self._layout.n_axes

    @property
    def Ts(self) -> float:
        """Sampling period of :meth:`step` [s]."""
        return self._Ts

    @property
    def h_max(self) -> float:
        """The longest internal RK4 step in use [s]."""
        return self._h_max

    @property
    def params(self) -> tuple:
        """The axes' parameters, as given."""
        return self._layout.params

    @property
    def supply(self) -> SupplyParams:
        """The shared supply."""
        return self._layout.supply

    @property
    def carried_by(self) -> tuple:
        """Per axis, the axis it rides on (None: the frame)."""
        return self._layout.carried_by

    @property
    def moving_mass(self) -> tuple:
        """Per axis, its moving mass with the axes it carries [kg] (eq 1's M)."""
        return self._layout.moving_mass

    @property
    def state(self) -> np.ndarray:
        """True state, ``(n_axes, 4)``: ``(x [m], v [m/s], P1 [Pa], P2 [Pa])`` per axis (a copy)."""
        return self._S[:, :4].copy()

    @property
    def supply_pressure(self) -> float:
        """The receiver pressure [Pa abs], every valve's supply pressure."""
        return float(self._sup[0])

    def reset(self, x0: object = None) -> None:
        """Return to rest at ``x0`` [m] (default: the constructor's) with every chamber at its
        neutral pressure P_ref(u_max/2) of eq 10, the receiver charged to the compressor
        pressure; reset the clock, the counters and the noise generator.

        Parameters
        ----------
        x0 : float or sequence of float, optional
            New rest positions [m], each in [0, L]; they become the ones later resets use.

        Raises
        ------
        PlantValueError, PlantTypeError
            ``x0`` out of the stroke or not real (the state is unchanged).
        """
        if x0 is not None:
            self._x0 = self._check_x0(x0)
        self._S = np.array([self._ig.initial_state(x, P0) for x, P0 in zip(self._x0, self._P0)])
        self._sup = self._layout.supply.as_array()
        self._P = self._layout.P.copy()
        self._rng = np.random.default_rng(self._seed)
        self.saturated_steps = np.zeros(self.n_axes, dtype=int)
        self.pressure_clip_events = 0
        self.time = 0.0

    def measure(self) -> np.ndarray:
        """The positions the scales read now [mm], without advancing time (draws noise)."""
        return self._measured(self._S[:, 0])

    def step(self, u: Sequence[float], Ts: Optional[float] = None) -> np.ndarray:
        """Hold the commands ``u`` [V] for one sample (zero-order hold) and return the measured
        positions [mm], quantised to each axis's ``resolution`` (plus noise).

        Parameters
        ----------
        u : sequence of float
            One voltage per axis; outside [0, u_max] saturated (counted per axis in
            ``saturated_steps``). Each drives its axis's two valves in opposition.
        Ts : float, optional
            Sampling period [s], in (0, 1]; default the bench's :attr:`Ts` (the single
            cylinder's ``step(u, Ts)`` form).

        Returns
        -------
        numpy.ndarray
            Measured positions [mm], shape ``(n_axes,)``.

        Raises
        ------
        PlantValueError, PlantTypeError
            ``u`` of the wrong shape, not finite or not real; ``Ts`` out of range (the state
            is unchanged).
        """
        arr = self._commands(u, (self.n_axes,))
        n, Ts_used = self._n, self._Ts
        if Ts is not None and Ts != self._Ts:
            Ts_used = _check_Ts(Ts)
            n = self._ig.n_substeps(Ts_used, self._h_max)
        low, high = arr < 0.0, arr > self._u_max
        if low.any() or high.any():
            self.saturated_steps += low | high
            arr = np.clip(arr, 0.0, self._u_max)
        self.pressure_clip_events += int(self._ig.NB.gantry_advance(self._S, arr, Ts_used / n, n, self._P,
                                                               self._sup, self._work))
        self.time += Ts_used
        return self._measured(self._S[:, 0])

    def simulate(self, u_sequence: object) -> GantryResult:
        """Apply a whole command sequence (one sample of :attr:`Ts` per row) in one compiled
        loop: the same as :meth:`step` row by row, much faster. The bench's state advances.

        Parameters
        ----------
        u_sequence : array_like, shape (T, n_axes)
            Commands [V], finite (saturated into [0, u_max]).
        """
        U = self._commands(u_sequence, (np.shape(u_sequence)[0] if np.ndim(u_sequence) == 2 else -1,
                                        self.n_axes))
        self.saturated_steps += np.sum((U < 0.0) | (U > self._u_max), axis=0)
        U = np.ascontiguousarray(np.clip(U, 0.0, self._u_max))
        T = U.shape[0]
        states = np.empty((T, self.n_axes, 4))
        receiver = np.empty(T)
        self.pressure_clip_events += int(self._ig.NB.gantry_run(self._S, U, self._Ts / self._n, self._n, self._P,
                                                           self._sup, self._work, states, receiver))
        t = self.time + self._Ts * np.arange(1, T + 1)
        self.time += self._Ts * T
        return GantryResult(t=t, u=U, y=self._measured(states[:, :, 0]), states=states, receiver=receiver)
