"""The grid of a sweep: bench parameter scatter and the seeds of each scenario.

A sweep runs every DMC setting on every *scenario*, a (bench, seed) pair: the benches are
drawn by :class:`Scatter` around a base :class:`~plant.CylinderParams`, and each seed index
gets its own :class:`numpy.random.SeedSequence` child (``SeedSequence(root_seed).spawn``).
Everything here is decided before any task runs, from the arguments alone, so a serial run
and a run on any Dask cluster see the same numbers.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Tuple

import numpy as np

from plant import CylinderParams
from plant.params import VALVE_TAU_MIN

from .._validation import MAX_COUNT, check_int_in_range, check_nonneg_int
from ..errors import MPCTypeError, MPCValueError

__all__ = ["Scatter", "ScenarioSeeds", "BENCH_COLUMNS", "bench_row", "draw_benches", "scenario_seeds"]

#: Bench parameters recorded in every row of a sweep (their names in :class:`CylinderParams`).
BENCH_COLUMNS = ("F_s", "F_c", "M", "P_supply", "valve_gain", "valve_tau", "delay_samples",
                 "noise_std")


def _relative(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MPCTypeError(f"{name} must be a real relative spread, got {type(value).__name__}")
    v = float(value)
    if not 0.0 <= v < 1.0:
        raise MPCValueError(f"{name} must be a relative spread in [0, 1), got {value!r}")
    return v


def _interval(name: str, value: object, lo_allowed: float, hi_allowed: float) -> Tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise MPCTypeError(f"{name} must be a (low, high) pair of numbers, got {value!r}") from None
    if not (lo_allowed <= lo <= hi <= hi_allowed):
        raise MPCValueError(f"{name} must be (low, high) with {lo_allowed:g} <= low <= high <= "
                            f"{hi_allowed:g}, got {value!r}")
    return lo, hi


@dataclass(frozen=True)
class Scatter:
    """How the benches of a sweep differ from the base bench (uniform draws).

    Attributes
    ----------
    samples : int
        Number of benches drawn, >= 1.
    friction : float
        Relative half-width of the dry friction scatter: F_s and F_c are multiplied by one
        factor from U(1 − friction, 1 + friction) (worn or freshly greased seals), in [0, 1).
    mass : float
        Relative half-width of the moving mass scatter (payloads), in [0, 1).
    supply : float
        Relative half-width of the supply pressure scatter (compressor), in [0, 1). The
        valve gain is kept: below the valve's full-scale reference the valves saturate at
        the supply (eq 10, :func:`plant.physics.reference_pressure`).
    valve_tau : (float, float)
        Range of the valve time constant [s]: (0, 0) for ideal valves, else within
        [1e-3, 1] s (:attr:`plant.CylinderParams.valve_tau`).
    delay_samples : (int, int)
        Inclusive range of the transport delay [samples], 0 <= low <= high <= 10.
    noise_std : (float, float)
        Range of the measurement noise standard deviation [mm], 0 <= low <= high <= 1.
    seed : int
        Seed of the draws, >= 0 (the benches depend on it alone).
    """

    samples: int = 8
    friction: float = 0.25
    mass: float = 0.25
    supply: float = 0.05
    valve_tau: Tuple[float, float] = (0.01, 0.05)
    delay_samples: Tuple[int, int] = (0, 2)
    noise_std: Tuple[float, float] = (0.0, 0.02)
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "samples", check_int_in_range("samples", self.samples, 1, MAX_COUNT))
        object.__setattr__(self, "seed", check_nonneg_int("seed", self.seed))
        for name in ("friction", "mass", "supply"):
            object.__setattr__(self, name, _relative(name, getattr(self, name)))
        tau = _interval("valve_tau", self.valve_tau, 0.0, 1.0)
        if tau[1] > 0.0 and tau[0] < VALVE_TAU_MIN:
            raise MPCValueError(f"valve_tau must be (0, 0) or within [{VALVE_TAU_MIN:g}, 1] s, "
                                f"got {self.valve_tau!r}")
        d = _interval("delay_samples", self.delay_samples, 0, 10)
        if d != tuple(float(int(v)) for v in d):
            raise MPCValueError(f"delay_samples must be whole samples, got {self.delay_samples!r}")
        object.__setattr__(self, "valve_tau", tau)
        object.__setattr__(self, "delay_samples", (int(d[0]), int(d[1])))
        object.__setattr__(self, "noise_std", _interval("noise_std", self.noise_std, 0.0, 1.0))


def draw_benches(scatter: Scatter | None, base: CylinderParams) -> Tuple[CylinderParams, ...]:
    """The benches of a sweep: ``(base,)`` without scatter, else ``scatter.samples`` draws.

    Parameters
    ----------
    scatter : Scatter or None
        The scatter to draw from (seeded by ``scatter.seed``); None: the base bench only.
    base : CylinderParams
        The nominal bench the scatter is relative to.

    Returns
    -------
    tuple of CylinderParams
    """
    if not isinstance(base, CylinderParams):
        raise MPCTypeError(f"bench must be a CylinderParams, got {type(base).__name__}")
    if scatter is None:
        return (base,)
    if not isinstance(scatter, Scatter):
        raise MPCTypeError(f"scatter must be a Scatter or None, got {type(scatter).__name__}")
    rng = np.random.default_rng(np.random.SeedSequence(scatter.seed))
    out = []
    for _ in range(scatter.samples):
        fr, ms, sp = (1.0 + a * rng.uniform(-1.0, 1.0)
                      for a in (scatter.friction, scatter.mass, scatter.supply))
        tau = float(rng.uniform(*scatter.valve_tau))
        delay = int(rng.integers(scatter.delay_samples[0], scatter.delay_samples[1] + 1))
        noise = float(rng.uniform(*scatter.noise_std))
        out.append(dataclasses.replace(base, P_supply=base.P_supply * sp, F_s=base.F_s * fr,
                                       F_c=base.F_c * fr, M=base.M * ms, valve_tau=tau,
                                       delay_samples=delay, noise_std=noise))
    return tuple(out)


@dataclass(frozen=True)
class ScenarioSeeds:
    """The integer seeds of one seed index, from its ``SeedSequence`` child.

    Attributes
    ----------
    identification : int
        Seed of the identification experiment (``identify_plant(seed=...)``).
    ident_noise : int
        Seed of the identification bench's measurement noise.
    loop_noise : int
        Seed of the closed-loop bench's measurement noise (the same for every setting:
        common random numbers, so settings are compared on the same noise).
    """

    identification: int
    ident_noise: int
    loop_noise: int


def scenario_seeds(seeds: int, root_seed: int) -> Tuple[ScenarioSeeds, ...]:
    """``SeedSequence(root_seed).spawn(seeds)``, each child turned into three integer seeds.

    Parameters
    ----------
    seeds : int
        Number of seed indices, >= 1.
    root_seed : int
        Entropy of the root ``SeedSequence``, >= 0.

    Returns
    -------
    tuple of ScenarioSeeds
    """
    seeds = check_int_in_range("seeds", seeds, 1, MAX_COUNT)
    root_seed = check_nonneg_int("root_seed", root_seed)
    out = []
    for child in np.random.SeedSequence(root_seed).spawn(seeds):
        a, b, c = (int(x) for x in child.generate_state(3, dtype=np.uint32))
        out.append(ScenarioSeeds(identification=a, ident_noise=b, loop_noise=c))
    return tuple(out)


def bench_row(params: CylinderParams) -> dict:
    """The :data:`BENCH_COLUMNS` of a bench as a dict (plain Python numbers).

    Parameters
    ----------
    params : CylinderParams
        The bench.
    """
    return {k: (int(v) if isinstance(v, (int, np.integer)) and not isinstance(v, bool)
                else float(v)) for k, v in ((k, getattr(params, k)) for k in BENCH_COLUMNS)}

