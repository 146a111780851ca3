"""The braking experiment: full-speed runs stopped at the controller's slew limit, the
record from which speed-dependent stroke margins are fitted (:mod:`identification.margins`).

The identification experiment of the paper (§4) excites the bench with a small PRBS
(±1.5 V around neutral) inside a proportional loop: the model fits that range well, but a
constrained DMC that approaches a stroke limit at full command and brakes at its slew limit
leaves that range: the bench's chamber pressures lag more when it decelerates from high
speed than the linear model says, so it stops later than predicted, by far more than the
prediction errors of the PRBS validation record (figures in ``docs/solver-benchmark.md``).
A margin fitted on the PRBS record cannot see that. This experiment records exactly the manoeuvre a constrained
DMC performs there: ramp the command at the slew limit to a level (random, seeded), run,
and brake at the slew limit back to neutral when a simple stopping-distance estimate says
the piston would otherwise pass a target position near the end of the travel range; rest;
repeat in the other direction.

Only the plant protocol ``step(u, Ts) -> y`` is used, so it runs against the simulator,
hardware or the UDP link alike.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ._checks import check_nonneg_int, check_positive, check_positive_int, check_real
from .data import IOData
from .errors import IdentificationValueError

__all__ = ["braking_experiment"]


def _check_range(name: str, value: Any, what: str) -> tuple[float, float]:
    try:
        lo, hi = (check_real(f"{name}[0]", value[0]), check_real(f"{name}[1]", value[1]))
    except (TypeError, IndexError, KeyError):
        raise IdentificationValueError(f"{name} must be a pair (low, high) of {what}, got {value!r}") from None
    if not lo < hi:
        raise IdentificationValueError(f"{name} must satisfy low < high, got {value!r}")
    return lo, hi


class _Recorder:
    """Applies commands to the plant and keeps the record (u[t] with the y[t] before it)."""

    def __init__(self, plant: Any, Ts: float, y0: float) -> None:
        self.plant, self.Ts, self.y = plant, Ts, y0
        self.u: list[float] = []
        self.ys: list[float] = []

    def apply(self, u: float) -> float:
        self.u.append(u)
        self.ys.append(self.y)
        self.y = float(self.plant.step(u, self.Ts))
        return self.y


def _run(rec: _Recorder, sign: float, level: float, target: float, u0: float, du: float,
         rest: int, max_samples: int) -> None:
    """One run in direction ``sign``: ramp to ``level`` at the slew ``du``, brake at the
    slew back to ``u0`` once the stopping distance reaches ``target``, then rest."""
    u = u0
    for _ in range(max_samples):
        v = rec.y - (rec.ys[-1] if rec.ys else rec.y)     # mm per sample, signed
        n_brake = abs(u - u0) / du                         # samples to neutral at the slew limit
        stop = rec.y + v * (0.5 * n_brake + 4.0)           # ramp-down + pressure lag, crude
        if sign * (stop - target) >= 0.0 or sign * (rec.y - target) >= 0.0:
            break
        u = u + sign * min(du, abs(level - u))
        rec.apply(u)
    while abs(u - u0) > 1e-12:
        u = u - sign * min(du, abs(u - u0))
        rec.apply(u)
    for _ in range(rest):
        rec.apply(u0)


def braking_experiment(plant: Any, Ts: float = 0.01, seed: int = 0, *, du_max: float = 0.5,
                       u_limits: tuple[float, float] = (0.0, 10.0), u0: float = 5.0,
                       travel: tuple[float, float] = (60.0, 440.0), runs: int = 12,
                       rest: int = 40, min_offset: float = 1.5) -> IOData:
    """Record full-speed runs braked at the slew limit (module docstring), for
    :func:`identification.speed_margins`.

    Runs alternate in direction, starting towards the farther end of ``travel``. Each
    run ramps from ``u0`` at ``du_max`` per sample to a level drawn uniformly (seeded)
    between ``u0 ± min_offset`` and the command limit on that side, and brakes at
    ``du_max`` per sample when ``y + v·(n/2 + 4)`` (``v`` the last increment, ``n`` the
    samples to neutral at the slew limit) reaches a target drawn uniformly in the last
    quarter of ``travel`` on that side; then rests ``rest`` samples at ``u0``.

    Parameters
    ----------
    plant : object
        Anything with ``step(u, Ts) -> y`` (V in, mm out), at rest inside ``travel``; left
        where the last run ended.
    Ts : float, optional
        Sampling period (s), ``> 0``. Default 0.01.
    seed : int, optional
        Seed of the levels and targets, ``>= 0``. Default 0.
    du_max : float, optional
        Slew of the ramps and of the braking (V per sample), ``> 0``: the constrained
        DMC's slew limit, so the record shows the braking it will do. Default 0.5.
    u_limits : (float, float), optional
        Command range (V), containing ``u0 ± min_offset``. Default (0, 10).
    u0 : float, optional
        Neutral command (V): 5 V holds the bench's piston. Default 5.0.
    travel : (float, float), optional
        Positions (mm) the runs must stay inside; the braking targets are in its last
        quarters. Default (60, 440) on the 500 mm stroke.
    runs : int, optional
        Number of runs, ``>= 1``. Default 12.
    rest : int, optional
        Samples at ``u0`` after each run, ``>= 1``. Default 40.
    min_offset : float, optional
        Smallest command offset from ``u0`` of a run's level (V), ``> 0``; above the dead
        band so that every run moves. Default 1.5.

    Returns
    -------
    IOData
        The record (u applied, y measured before it), with the settings in its description.

    Raises
    ------
    IdentificationValueError
        An argument outside its range (named in the message).
    """
    Ts = check_positive("Ts", Ts, unit="s")
    seed = check_nonneg_int("seed", seed)
    du = check_positive("du_max", du_max, unit="V")
    u_lo, u_hi = _check_range("u_limits", u_limits, "commands in V")
    y_lo, y_hi = _check_range("travel", travel, "positions in mm")
    u0 = check_real("u0", u0)
    off = check_positive("min_offset", min_offset, unit="V")
    if not (u_lo <= u0 - off and u0 + off <= u_hi):
        raise IdentificationValueError(f"u_limits {u_limits} must contain u0 ± min_offset = {u0} ± {off}")
    runs = check_positive_int("runs", runs)
    rest = check_positive_int("rest", rest)
    rng = np.random.default_rng(seed)
    rec = _Recorder(plant, Ts, float(plant.step(u0, Ts)))
    quarter = 0.25 * (y_hi - y_lo)
    sign = 1.0 if y_hi - rec.y >= rec.y - y_lo else -1.0
    max_samples = int(math.ceil(5.0 / Ts))
    for _ in range(runs):
        level = u0 + sign * rng.uniform(off, (u_hi - u0) if sign > 0 else (u0 - u_lo))
        target = (y_hi - rng.uniform(0.0, quarter)) if sign > 0 else (y_lo + rng.uniform(0.0, quarter))
        _run(rec, sign, level, target, u0, du, rest, max_samples)
        sign = -sign
    desc = (f"braking experiment: seed {seed}, {runs} runs, slew {du} V/sample, travel {y_lo}-{y_hi} mm, "
            f"levels ±[{off}, max] V around {u0} V")
    return IOData(u=np.asarray(rec.u), y=np.asarray(rec.ys), Ts=Ts, description=desc)
