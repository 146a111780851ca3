"""The command dead band of a plant with stiction, from slow ramp experiments or from logs.

With the piston at rest a pressure-servo valve pair holds the chamber pressures at the
references of eq 10, so the pneumatic force is ``2·b·A·(u − u_n)`` (``u_n``: the neutral
command) and the piston breaks away only once it exceeds the static friction ``F_s``
(eqs 1, 4, Karnopp): the band ``|u − u_n| < F_s/(2·b·A)`` does not move it. ``F_s`` varies
along the stroke (the paper's remark on high friction at some positions), so the band is
measured at several positions.

:func:`estimate_dead_band` drives the plant (only through the plant protocol
``step(u, Ts) -> y``) to each position with a crude proportional move, waits at the
neutral command, then ramps the command slowly up from neutral until the piston moves,
returns to neutral and ramps down. :func:`dead_band_from_data` finds the same breakaway
events in any recorded :class:`~identification.IOData` (a user with only logs): a sample
where the output starts to move after a stretch at rest; the command there is a side of
the band. The ramp's rate biases a breakaway command outwards by about ``rate·τ`` (``τ``
the pressure lag, 50-70 ms on the bench), so the ramp is slow (0.25 V/s: ~0.015 V).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ._checks import check_nonneg, check_positive, check_positive_int, check_real
from .data import IOData
from .errors import IdentificationTypeError, IdentificationValueError

__all__ = ["DeadBand", "estimate_dead_band", "dead_band_from_data", "breakaway_events"]


@dataclass(frozen=True)
class DeadBand:
    """The command band around neutral inside which the plant does not break away (V).

    Attributes
    ----------
    lower, upper : float
        The band's sides: the median over positions of the breakaway commands below and
        above neutral (V, absolute: about 4.29 and 5.71 on the default bench).
    neutral : float
        The neutral command the band surrounds (V).
    positions : tuple of float
        Where each pair of experiments started (mm), sorted.
    lower_per_position, upper_per_position : tuple of float
        The breakaway commands at each position (V; NaN where none was seen).
    lower_spread, upper_spread : float
        ``max − min`` over positions of each side (V): how much the friction varies.
    """

    lower: float
    upper: float
    neutral: float
    positions: tuple[float, ...] = ()
    lower_per_position: tuple[float, ...] = ()
    upper_per_position: tuple[float, ...] = ()
    lower_spread: float = 0.0
    upper_spread: float = 0.0

    def __post_init__(self) -> None:
        lo = check_real("lower", self.lower)
        hi = check_real("upper", self.upper)
        u_n = check_real("neutral", self.neutral)
        if not lo <= u_n <= hi:
            raise IdentificationValueError(
                f"the dead band must surround neutral: lower <= neutral <= upper, got {lo}, {u_n}, {hi}")
        n = len(self.positions)
        if len(self.lower_per_position) != n or len(self.upper_per_position) != n:
            raise IdentificationValueError("positions, lower_per_position and upper_per_position must have equal lengths")

    @property
    def widths(self) -> tuple[float, float]:
        """``(neutral − lower, upper − neutral)``: the half-widths of the band below and above (V)."""
        return self.neutral - self.lower, self.upper - self.neutral

    def at(self, y: float) -> tuple[float, float]:
        """The half-widths ``(below, above)`` at position ``y`` (mm), interpolated linearly
        between the measured positions (held beyond them); the medians where no position
        was measured.

        Parameters
        ----------
        y : float
            Position in mm.
        """
        lo, hi = self.widths
        if not self.positions:
            return lo, hi
        pos = np.asarray(self.positions)
        wl = self.neutral - np.asarray(self.lower_per_position)
        wu = np.asarray(self.upper_per_position) - self.neutral
        ok_l, ok_u = np.isfinite(wl), np.isfinite(wu)
        below = float(np.interp(y, pos[ok_l], wl[ok_l])) if ok_l.any() else lo
        above = float(np.interp(y, pos[ok_u], wu[ok_u])) if ok_u.any() else hi
        return below, above


def breakaway_events(data: IOData, *, rest_samples: int = 10, move_mm: float = 0.005,
                     delay: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Breakaway events in a record: samples where the output starts to move after a rest.

    Parameters
    ----------
    data : IOData
        The record (``u`` in V, ``y`` in mm).
    rest_samples : int, optional
        How many samples the output must have stayed within ``move_mm`` of its value
        before the event. Default 10.
    move_mm : float, optional
        The displacement that counts as motion (mm, ``> 0``; above the sensor's
        resolution and noise). Default 0.005.
    delay : int, optional
        Samples from the command to the first measured motion (``>= 1``: ``u[t]`` acts
        from ``y[t+1]`` on, :class:`IOData`). Default 1.

    Returns
    -------
    commands : numpy.ndarray
        The command ``delay`` samples before each first moved sample (V).
    directions : numpy.ndarray
        The direction of each motion, ``+1`` or ``−1``.
    """
    if not isinstance(data, IOData):
        raise IdentificationTypeError(f"data must be an IOData, got {type(data).__name__}")
    rest_samples = check_positive_int("rest_samples", rest_samples)
    move_mm = check_positive("move_mm", move_mm, unit="mm")
    delay = check_positive_int("delay", delay)
    y, u = data.y, data.u
    cmds, dirs = [], []
    anchor = 0          # first sample of the current rest
    for k in range(1, y.size):
        d = y[k] - y[anchor]
        if abs(d) < move_mm:
            continue
        if k - anchor >= rest_samples and k - delay >= 0:
            cmds.append(float(u[k - delay]))
            dirs.append(1.0 if d > 0 else -1.0)
        anchor = k
    return np.asarray(cmds), np.asarray(dirs)


def dead_band_from_data(data: IOData | Sequence[IOData], neutral: float = 5.0, *, rest_samples: int = 10,
                        move_mm: float = 0.005, delay: int = 1, group_mm: float = 5.0) -> DeadBand:
    """The dead band from recorded experiments: the breakaway commands of
    :func:`breakaway_events` above and below ``neutral``, their medians and spread.

    Only events whose command lies on the side of ``neutral`` the motion went to count
    (a piston still coasting from an earlier push is not a breakaway). Events whose rest
    positions lie within ``group_mm`` of each other form one entry of ``positions``.

    Parameters
    ----------
    data : IOData or sequence of IOData
        The records.
    neutral : float, optional
        The neutral command (V). Default 5.0 (the bench's).
    rest_samples : int, optional
        As for :func:`breakaway_events`. Default 10.
    move_mm : float, optional
        As for :func:`breakaway_events` (mm). Default 0.005.
    delay : int, optional
        As for :func:`breakaway_events`. Default 1.
    group_mm : float, optional
        Events closer than this (mm, ``>= 0``) count as one position. Default 5.

    Returns
    -------
    DeadBand

    Raises
    ------
    IdentificationValueError
        If the records hold no breakaway in one of the two directions (the band's side
        cannot be told from them: run :func:`estimate_dead_band` or ramp experiments).
    """
    records = [data] if isinstance(data, IOData) else list(data)
    if not records:
        raise IdentificationValueError("data must hold at least one IOData record")
    u_n = check_real("neutral", neutral)
    group_mm = check_nonneg("group_mm", group_mm, unit="mm")
    ups, downs = [], []     # (position, command)
    for rec in records:
        cmds, dirs = breakaway_events(rec, rest_samples=rest_samples, move_mm=move_mm, delay=delay)
        at = _event_positions(rec, rest_samples, move_mm)
        for c, s, y in zip(cmds, dirs, at):
            if s > 0 and c > u_n:
                ups.append((y, c))
            elif s < 0 and c < u_n:
                downs.append((y, c))
    if not ups or not downs:
        raise IdentificationValueError(
            f"the records hold {len(ups)} breakaway(s) above and {len(downs)} below neutral = {u_n} V; "
            "both sides need at least one (slow ramps from rest, see estimate_dead_band)")
    up_c = np.array([c for _, c in ups])
    dn_c = np.array([c for _, c in downs])
    pos, dn_at, up_at = _per_position(ups, downs, group_mm)
    return DeadBand(lower=float(np.median(dn_c)), upper=float(np.median(up_c)), neutral=u_n,
                    positions=pos, lower_per_position=dn_at, upper_per_position=up_at,
                    lower_spread=float(np.ptp(dn_c)), upper_spread=float(np.ptp(up_c)))


def _per_position(ups: list[tuple[float, float]], downs: list[tuple[float, float]],
                  group_mm: float) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    """Group events whose positions lie within ``group_mm`` of the previous one; per group
    its mean position and the mean breakaway command of each side (NaN if none)."""
    events = sorted([(y, c, -1) for y, c in downs] + [(y, c, 1) for y, c in ups])
    groups: list[list[tuple[float, float, int]]] = []
    for ev in events:
        if groups and ev[0] - groups[-1][-1][0] <= group_mm:
            groups[-1].append(ev)
        else:
            groups.append([ev])

    def side(g: list[tuple[float, float, int]], s: int) -> float:
        cs = [c for _, c, d in g if d == s]
        return float(np.mean(cs)) if cs else math.nan

    return (tuple(float(np.mean([y for y, _, _ in g])) for g in groups),
            tuple(side(g, -1) for g in groups), tuple(side(g, 1) for g in groups))


def _event_positions(data: IOData, rest_samples: int, move_mm: float) -> list[float]:
    """The rest position before each event of :func:`breakaway_events` (same order)."""
    y = data.y
    out, anchor = [], 0
    for k in range(1, y.size):
        if abs(y[k] - y[anchor]) < move_mm:
            continue
        if k - anchor >= rest_samples:
            out.append(float(y[anchor]))
        anchor = k
    return out


def _move_to(plant: Any, target: float, Ts: float, neutral: float, u_lim: tuple[float, float],
             kp: float = 0.05, push: float = 1.5, max_samples: int = 800, unstick: bool = False,
             stall_samples: int = 20, boost_step: float = 0.25, max_boost: float = 2.0) -> float:
    """Drive the plant to about ``target`` (mm) with a saturated proportional command,
    then hold neutral until it rests; returns the last measurement.

    With ``unstick``, where the piston stalls on the way (no motion of 0.01 mm for
    ``stall_samples``: a friction bump whose band exceeds the push, as on the heavy
    bench's bumps), the push grows by ``boost_step`` per stall, up to ``max_boost``, until the
    piston is 2 mm past the stall point. Without it the move ends on the bump, the band is
    measured there instead of at the planned position, and interpolated from there over
    the neighbouring positions it reads the bump's band far from it."""
    y = float(plant.step(neutral, Ts))
    anchor, still, boost, stuck_at = y, 0, 0.0, None
    for _ in range(max_samples):
        e = target - y
        if abs(e) < 2.0:
            break
        if abs(y - anchor) >= 0.01:
            anchor, still = y, 0
        else:
            still += 1
        if unstick and still >= stall_samples:
            boost, stuck_at, still = min(boost + boost_step, max_boost), y, 0
        elif stuck_at is not None and abs(y - stuck_at) > 2.0:
            boost, stuck_at = 0.0, None
        u = neutral + math.copysign(min(push, max(1.0, kp * abs(e))) + boost, e)
        y = float(plant.step(min(max(u, u_lim[0]), u_lim[1]), Ts))
    for _ in range(int(round(0.5 / Ts))):
        y = float(plant.step(neutral, Ts))
    return y


def _ramp(plant: Any, Ts: float, neutral: float, sign: float, rate: float, max_offset: float,
          rest: int, u_lim: tuple[float, float]) -> IOData:
    """One ramp from neutral (after ``rest`` samples there) in direction ``sign`` until the
    plant moves by 0.05 mm or the offset reaches ``max_offset``; then back to neutral."""
    us, ys = [], []
    y = float(plant.step(neutral, Ts))
    for _ in range(rest):
        us.append(neutral)
        ys.append(y)
        y = float(plant.step(neutral, Ts))
    y0 = y
    n = int(math.ceil(max_offset / (rate * Ts)))
    for k in range(1, n + 1):
        u = min(max(neutral + sign * rate * Ts * k, u_lim[0]), u_lim[1])
        us.append(u)
        ys.append(y)
        y = float(plant.step(u, Ts))
        if abs(y - y0) >= 0.05:
            break
    us.append(neutral)
    ys.append(y)
    for _ in range(int(round(0.5 / Ts))):
        plant.step(neutral, Ts)
    return IOData(u=np.asarray(us), y=np.asarray(ys), Ts=Ts, description=f"dead-band ramp {sign:+.0f}")


def estimate_dead_band(plant: Any, Ts: float = 0.01, seed: int = 0, *, positions: Sequence[float] | None = None,
                       neutral: float = 5.0, rate: float = 0.25, max_offset: float = 3.0,
                       u_limits: tuple[float, float] = (0.0, 10.0), jitter_mm: float = 5.0,
                       move_mm: float = 0.005, unstick: bool = True) -> DeadBand:
    """Measure the dead band by slow ramps from rest at several positions along the stroke.

    At each position (visited in a random order, each jittered by up to ``jitter_mm``) the
    plant is driven there, rests at ``neutral`` for 0.5 s, and the command is ramped at
    ``rate`` up from neutral until the piston moves, then (after 0.5 s at neutral) down. The
    records go to :func:`dead_band_from_data`.

    Parameters
    ----------
    plant : object
        Anything with ``step(u, Ts) -> y`` (V in, mm out): the simulator, a hardware driver,
        the UDP link. Left wherever the last ramp ended.
    Ts : float, optional
        Sampling period (s), ``> 0``. Default 0.01.
    seed : int, optional
        Seed of the order and jitter of the positions, ``>= 0``. Default 0.
    positions : sequence of float, optional
        Nominal positions (mm); default 50, 100, ..., 450 (the 500 mm stroke without its ends).
    neutral : float, optional
        Neutral command (V). Default 5.0.
    rate : float, optional
        Ramp rate (V/s, ``> 0``). Default 0.25: its lag bias is about ``rate × 60 ms``.
    max_offset : float, optional
        Largest offset from neutral a ramp goes to (V, ``> 0``). Default 3.0.
    u_limits : (float, float), optional
        Command range (V). Default the bench's 0-10 V.
    jitter_mm : float, optional
        Random shift of each position, uniform in ``±jitter_mm`` (mm, ``>= 0``). Default 5.
    move_mm : float, optional
        Displacement that counts as a breakaway (mm, ``> 0``). Default 0.005.
    unstick : bool, optional
        Push harder where the move to a position stalls on the way (a friction bump whose
        band exceeds the move's push, as on the heavy bench's bumps), so each position is measured where it was planned. Without it such a move ends on
        the bump: the band is measured there, the positions on either side of the bump may
        merge into one, and :meth:`DeadBand.at` interpolates the bump's band over the
        neighbouring positions. Default True (the controllers' figures in docs/precision.md
        are measured with it; ``False`` gives the earlier estimate, identical where nothing
        stalls, as on the default bench).

    Returns
    -------
    DeadBand
    """
    Ts = check_positive("Ts", Ts, unit="s")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise IdentificationValueError(f"seed must be an integer >= 0, got {seed!r}")
    rate = check_positive("rate", rate, unit="V/s")
    max_offset = check_positive("max_offset", max_offset, unit="V")
    jitter_mm = check_nonneg("jitter_mm", jitter_mm, unit="mm")
    neutral = check_real("neutral", neutral)
    if len(u_limits) != 2 or not u_limits[0] < neutral < u_limits[1]:
        raise IdentificationValueError(f"u_limits must be a pair (low, high) around neutral = {neutral}, got {u_limits!r}")
    pos = np.arange(50.0, 451.0, 50.0) if positions is None else np.asarray(positions, dtype=float).ravel()
    if pos.size == 0 or not np.all(np.isfinite(pos)):
        raise IdentificationValueError("positions must be a non-empty sequence of finite positions in mm")
    if not isinstance(unstick, (bool, np.bool_)):
        raise IdentificationTypeError(f"unstick must be a bool, got {type(unstick).__name__}")
    if not callable(getattr(plant, "step", None)):
        raise IdentificationTypeError(f"plant must have a step(u, Ts) method, got {type(plant).__name__}")
    rng = np.random.default_rng(int(seed))
    order = rng.permutation(pos.size)
    shifts = rng.uniform(-jitter_mm, jitter_mm, pos.size)
    rest = int(round(0.5 / Ts))
    records = []
    for i in order:
        _move_to(plant, float(pos[i] + shifts[i]), Ts, neutral, u_limits, unstick=bool(unstick))
        for sign in (1.0, -1.0):
            records.append(_ramp(plant, Ts, neutral, sign, rate, max_offset, rest, u_limits))
    return dead_band_from_data(records, neutral, rest_samples=rest // 2, move_mm=move_mm)
