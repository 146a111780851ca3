"""The simulated bench: :class:`PneumaticCylinder` (plant protocol ``step(u, Ts) -> mm``).

The dynamics are those of :mod:`plant.physics` (paper eqs 1-10, Table I), integrated by the
compiled RK4 kernel of :mod:`plant.integrator` (internal step <= ``H_MAX`` = 0.25 ms, shorter
when the parameters are stiffer: :mod:`plant.stiffness`).
"""

from __future__ import annotations

import logging
import math
from numbers import Real
from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np

from ._validation import check_positive
from .errors import PlantTypeError, PlantValueError
from . import physics as _ph
from .params import CylinderParams
from .stiffness import H_MIN

__all__ = ["PneumaticCylinder", "SimulationResult", "TS_MAX"]

logger = logging.getLogger(__name__)

#: Longest sample one ``step``/``simulate`` call accepts [s]: at the smallest internal step
#: (:data:`plant.stiffness.H_MIN`) one such sample is 1e6 RK4 steps, about half a second.
TS_MAX = 1.0


def _is_real_scalar(v: object) -> bool:
    """A real number (Python or numpy, or a 0-d numeric array), not a bool, str or bytes."""
    if isinstance(v, (bool, np.bool_)):
        return False
    if isinstance(v, Real):
        return True
    return isinstance(v, np.ndarray) and v.ndim == 0 and v.dtype.kind in "iuf"


def _check_Ts(Ts: object, name: str = "Ts") -> float:
    v = check_positive(name, Ts, unit="s")
    if v > TS_MAX:
        raise PlantValueError(f"{name} must be in (0, {TS_MAX:g}] s (one call of at most "
                              f"{TS_MAX:g} s of bench time), got {Ts!r}")
    return v


def _check_h_max(h_max: object) -> float:
    v = check_positive("h_max", h_max, unit="s")
    if not H_MIN <= v <= TS_MAX:
        raise PlantValueError(f"h_max must be in [{H_MIN:g}, {TS_MAX:g}] s, got {h_max!r}")
    return v


@dataclass(frozen=True)
class SimulationResult:
    """Output of :meth:`PneumaticCylinder.simulate` (arrays, one entry per sample).

    Attributes
    ----------
    t : ndarray
        Sample times [s] at the end of each held command (the bench clock, so a run after
        earlier steps continues from :attr:`PneumaticCylinder.time`).
    u : ndarray
        Commands actually applied to the valves (saturated into [0, u_max], and delayed by
        ``delay_samples``) [V].
    y : ndarray
        Measured positions [mm] (quantised, with noise if ``noise_std > 0``).
    x, v, P1, P2 : ndarray
        True states after each sample [m, m/s, Pa, Pa].
    """

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    x: np.ndarray
    v: np.ndarray
    P1: np.ndarray
    P2: np.ndarray

    @property
    def states(self) -> np.ndarray:
        """The states as an (N, 4) array ``[x, v, P1, P2]``."""
        return np.column_stack([self.x, self.v, self.P1, self.P2])


class PneumaticCylinder:
    """Simulated rodless cylinder with two pressure-servo valves and a linear scale.

    Parameters
    ----------
    params : CylinderParams, optional
        Physical parameters (defaults: ``shared/plant-parameters.md``).
    x0 : float, optional
        Initial position [m], in [0, L]. The piston starts at rest with both chambers at
        the neutral reference pressure P_ref(u_max/2) of eq 10.
    seed : int, optional
        Seed of the measurement-noise generator (used if ``params.noise_std > 0``).
    h_max : float, optional
        Maximum internal RK4 step [s], in [1e-6, 1] s. Default: the shorter of
        :data:`plant.integrator.H_MAX` and the step the parameters' stiffness allows
        (:attr:`CylinderParams.stiffness`), so that every accepted parameter set is integrated
        stably and accurately. A given ``h_max`` is taken as it is (convergence studies); one
        longer than the stiffness step logs a warning.
    Ts : float, optional
        The bench's sampling period [s], in (0, 1]: what :meth:`step` holds a command for
        when called as ``step(u)`` (the plant protocol, :class:`plant.protocol.Plant`).
        Default 0.01.

    Notes
    -----
    Plant protocol (:class:`plant.protocol.Plant`): ``step(u)`` holds ``u`` [V] for
    :attr:`Ts` [s] and returns the measured position [mm] (``step(u, Ts)`` for another period). Commands outside [0, u_max] saturate, as a DAQ output does, and
    are counted in :attr:`saturated_steps`. Pressures stay within [0.9·P_atm, P_supply];
    :attr:`pressure_clip_events` counts internal steps where the relief/anti-vacuum clip
    of :func:`plant.physics.karnopp_substep` acted (only full-range 0 <-> 10 V reversals
    next to a stop need it; see :mod:`plant.integrator`).
    """

    def __init__(self, params: Optional[CylinderParams] = None, x0: float = 0.25,
                 seed: Optional[int] = None, h_max: Optional[float] = None, *, Ts: float = 0.01) -> None:
        from . import integrator as _ig  # lazy: numba is imported on first construction

        if params is None:
            params = CylinderParams()
        if not isinstance(params, CylinderParams):
            raise PlantTypeError(
                f"params must be a CylinderParams, got {type(params).__name__}")
        self._ig = _ig
        self._params = params
        self._p = params.as_array()
        self._h_given = None if h_max is None else _check_h_max(h_max)
        if self._h_given is not None and 0.0 < params.valve_tau < self._h_given:
            raise PlantValueError(
                f"h_max must be <= valve_tau = {params.valve_tau!r} s (the RK4 step must "
                f"resolve the valve lag), got {self._h_given!r}")
        self._h_max = self._internal_step(params)
        self._u_max = params.u_max
        self._P0 = float(_ph.reference_pressure(0.5 * params.u_max, self._p))  # eq 10
        self._x0 = self._check_x0(x0)
        self._seed = seed
        self._rng = np.random.default_rng(seed)
        self._noise_mm = params.noise_std
        self._res = params.resolution
        self._Ts_cache = (math.nan, 1, 0.0)  # (Ts, n, h); NaN never matches
        self._Ts = _check_Ts(Ts)
        self._advance = _ig.advance
        self._s = _ig.initial_state(self._x0, self._P0)
        self._pending = self._neutral_queue()
        self.saturated_steps = 0
        self.pressure_clip_events = 0
        self.time = 0.0

    # ------------------------------------------------------------------ helpers
    def _internal_step(self, params: CylinderParams) -> float:
        """The longest internal step for ``params``: ``h_max`` if given, else the shorter of
        ``H_MAX`` and the stiffness step (:mod:`plant.stiffness`)."""
        stiff = params.stiffness.step
        if self._h_given is None:
            return min(self._ig.H_MAX, stiff)
        if self._h_given > stiff:
            logger.warning("h_max = %g s is longer than the %.3g s these parameters' stiffness allows "
                           "(%s): the simulation may be inaccurate or unstable", self._h_given, stiff,
                           params.stiffness.dominant[0])
        return self._h_given

    @property
    def h_max(self) -> float:
        """The longest internal RK4 step in use [s] (``h_max`` or the stiffness step)."""
        return self._h_max

    def _check_x0(self, x0: object) -> float:
        try:
            x = float(x0)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise PlantTypeError(f"x0 must be a real number of metres, got {x0!r}") from None
        if not (0.0 <= x <= self._params.L):
            raise PlantValueError(f"x0 must be in [0, L = {self._params.L!r}] m, got {x0!r}")
        return x

    def _neutral_queue(self) -> list:
        """Commands in flight (transport delay): neutral u_max/2 until the first arrive."""
        return [0.5 * self._u_max] * self._params.delay_samples

    def _delayed(self, uf: float) -> float:
        """The command that reaches the valves this sample, ``uf`` queued behind it."""
        q = self._pending
        if not q:
            return uf
        q.append(uf)
        return q.pop(0)

    # ------------------------------------------------------------------ public API
    @property
    def params(self) -> CylinderParams:
        """The parameters of this bench."""
        return self._params

    @property
    def state(self) -> Tuple[float, float, float, float]:
        """True state ``(x [m], v [m/s], P1 [Pa], P2 [Pa])``."""
        s = self._s
        return (float(s[0]), float(s[1]), float(s[2]), float(s[3]))

    @property
    def valve_references(self) -> Tuple[float, float]:
        """Reference pressures ``(R1, R2)`` [Pa] the valves regulate to: the lag states
        when ``params.valve_tau`` > 0, else P_ref(u_i) of eq 10 for the last command."""
        return (float(self._s[4]), float(self._s[5]))

    @property
    def pending_commands(self) -> Tuple[float, ...]:
        """Commands given but not yet at the valves (``params.delay_samples`` of them),
        oldest first [V]."""
        return tuple(self._pending)

    @property
    def neutral_pressure(self) -> float:
        """P_ref(u_max/2) [Pa] (eq 10), the initial pressure of both chambers."""
        return self._P0

    def set_params(self, params: CylinderParams) -> None:
        """Change the physical parameters mid-run, keeping the state (a payload put on, the
        supply pressure dropping, friction growing), the clock and the counters.

        The state ``(x, v, P1, P2)`` carries over; the chamber pressures are clipped into
        the new ``[0.9·P_atm, P_supply]`` band the simulator keeps (a supply drop vents
        the chambers down to it at once), and a position beyond a new stroke is refused.
        Later :meth:`reset` calls start at the new neutral pressure.

        Parameters
        ----------
        params : CylinderParams
            The new parameters.

        Raises
        ------
        PlantTypeError
            ``params`` is not a :class:`CylinderParams` (nothing changes).
        PlantValueError
            The current position lies outside the new stroke ``[0, L]`` (nothing changes).
        """
        if not isinstance(params, CylinderParams):
            raise PlantTypeError(f"params must be a CylinderParams, got {type(params).__name__}")
        if not 0.0 <= float(self._s[0]) <= params.L:
            raise PlantValueError(f"the position {float(self._s[0])!r} m lies outside the new stroke "
                                  f"[0, L = {params.L!r}] m")
        if self._h_given is not None and 0.0 < params.valve_tau < self._h_given:
            raise PlantValueError(f"params.valve_tau = {params.valve_tau!r} s is shorter than this bench's "
                                  f"h_max = {self._h_given!r} s (the RK4 step must resolve the valve lag)")
        self._params = params
        self._p = params.as_array()
        self._h_max = self._internal_step(params)
        self._Ts_cache = (math.nan, 1, 0.0)
        self._u_max = params.u_max
        self._P0 = float(_ph.reference_pressure(0.5 * params.u_max, self._p))  # eq 10
        self._noise_mm = params.noise_std
        self._res = params.resolution
        lo = 0.9 * params.P_atm
        for i in (2, 3):
            self._s[i] = min(max(float(self._s[i]), lo), params.P_supply)

    def reset(self, x0: Optional[float] = None) -> None:
        """Return to rest at ``x0`` [m] (default: the constructor's) with both chambers at
        the neutral pressure; reset the counters, the clock, the noise generator and the
        commands in flight (transport delay).

        Parameters
        ----------
        x0 : float or None, optional
            New rest position [m] measured from the end of chamber 1, in [0, L]; it also
            becomes the position later resets return to. ``None`` (default) keeps the
            current one.

        Raises
        ------
        PlantValueError
            ``x0`` outside [0, L] (the state is unchanged).
        PlantTypeError
            ``x0`` not a real number.
        """
        x = self._x0 if x0 is None else self._check_x0(x0)
        self._x0 = x
        self._s = self._ig.initial_state(x, self._P0)
        self._pending = self._neutral_queue()
        self._rng = np.random.default_rng(self._seed)
        self.saturated_steps = 0
        self.pressure_clip_events = 0
        self.time = 0.0

    @property
    def Ts(self) -> float:
        """The sampling period [s] one :meth:`step` holds the command for (the
        constructor's ``Ts``; :class:`plant.protocol.Plant`)."""
        return self._Ts

    def step(self, u: float, Ts: Optional[float] = None) -> float:
        """Hold command ``u`` [V] for ``Ts`` [s] (zero-order hold); return the measured
        position [mm], quantised to ``resolution`` plus optional Gaussian noise.

        Parameters
        ----------
        u : float
            Command voltage [V]; values outside [0, ``u_max``] are saturated (and counted in
            ``saturated_steps``). One voltage drives both valves: u1 = u, u2 = u_max - u,
            so 5 V is neutral on the default bench. With ``params.delay_samples`` = d > 0
            it reaches the valves d samples later (transport delay).
        Ts : float or None, optional
            Sampling period [s], in (0, 1]; default the bench's own :attr:`Ts` (the plant
            protocol's ``step(u)``). The integrator splits it into equal substeps no longer
            than :attr:`h_max`.

        Returns
        -------
        float
            Measured position [mm] at the end of the sample.

        Raises
        ------
        PlantValueError
            ``u`` not finite, or ``Ts`` not in (0, 1] s (the state is unchanged).
        PlantTypeError
            ``u`` or ``Ts`` not a real number (``"7.5"``, ``b"7"`` and ``True`` are
            refused, not converted: a voltage read as text or a flag is a mistake).
        """
        # kept lean: this is the per-sample hot path of every closed loop
        if type(u) is not float and not _is_real_scalar(u):
            raise PlantTypeError(f"u must be a real number of volts (not a string, bytes or "
                                 f"bool), got {type(u).__name__} {u!r}")
        uf = float(u)
        if uf - uf != 0.0:  # NaN or ±inf
            raise PlantValueError(f"u must be a finite voltage (saturated into [0, "
                                  f"{self._u_max!r}] V), got {u!r}")
        cache = self._Ts_cache
        if Ts is None:
            Ts = self._Ts
        if Ts != cache[0]:
            Ts = _check_Ts(Ts)
            n = self._ig.n_substeps(Ts, self._h_max)
            cache = self._Ts_cache = (Ts, n, Ts / n)
        if uf < 0.0:
            uf = 0.0
            self.saturated_steps += 1
        elif uf > self._u_max:
            uf = self._u_max
            self.saturated_steps += 1
        if self._pending:
            uf = self._delayed(uf)
        s = self._s
        clips = self._advance(s, uf, cache[2], cache[1], self._p)
        if clips:
            self.pressure_clip_events += clips
        self.time += cache[0]
        y = float(s[0]) * 1000.0
        if self._noise_mm > 0.0:
            y += self._noise_mm * self._rng.standard_normal()
        if self._res > 0.0:
            y = round(y / self._res) * self._res
        return y

    def simulate(self, u_sequence: Sequence[float], Ts: float) -> SimulationResult:
        """Apply a whole command sequence (one sample of ``Ts`` each) in one compiled loop.

        Equivalent to calling :meth:`step` for each command (same saturation counting,
        same measurement), but much faster. The bench's state advances.

        Parameters
        ----------
        u_sequence : array_like, shape (N,)
            Commands [V]; must be finite (saturated into [0, u_max]).
        Ts : float
            Sampling period [s], in (0, 1].
        """
        Ts = _check_Ts(Ts)
        try:
            u = np.array(u_sequence, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise PlantTypeError("u_sequence must be a 1-D sequence of real numbers") from None
        if u.size and not np.all(np.isfinite(u)):
            raise PlantValueError("u_sequence must contain only finite voltages")
        sat = (u < 0.0) | (u > self._u_max)
        u = np.clip(u, 0.0, self._u_max)
        if self._pending:  # transport delay: the queue first, the newest d commands stay queued
            full = np.concatenate([np.asarray(self._pending, dtype=np.float64), u])
            u, self._pending = full[:u.size], [float(c) for c in full[u.size:]]
        n = self._ig.n_substeps(Ts, self._h_max)
        h = Ts / n
        states = np.empty((u.size, 4), dtype=np.float64)
        clips = self._ig.simulate_kernel(self._s, u, h, n, self._p, states)
        self.saturated_steps += int(sat.sum())
        self.pressure_clip_events += int(clips)
        t = self.time + Ts * np.arange(1, u.size + 1)
        self.time += Ts * u.size
        y_mm = states[:, 0] * 1000.0
        if self._noise_mm > 0.0:
            y_mm = y_mm + self._noise_mm * self._rng.standard_normal(u.size)
        if self._res > 0.0:
            y_mm = np.round(y_mm / self._res) * self._res
        return SimulationResult(t, u, y_mm, states[:, 0], states[:, 1], states[:, 2],
                                states[:, 3])
