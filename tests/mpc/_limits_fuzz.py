"""Closed-loop fuzz episodes of the constrained DMC on the bench (shared by the fuzz test and
the figures in docs/): random limit sets, horizons, references inside and far outside the
stroke bounds, measurement noise and NaN samples."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mpc import ConstrainedDMC, Constraints, StepReference, run_closed_loop
from plant import CylinderParams, PneumaticCylinder

TS = 0.01
STEPS = 80


class NoisyPlant:
    """The bench with seeded Gaussian sensor noise and occasional NaN samples."""

    def __init__(self, plant: PneumaticCylinder, rng: np.random.Generator, noise: float, nan_rate: float):
        self.plant, self.rng, self.noise, self.nan_rate = plant, rng, noise, nan_rate
        self.true_y: list[float] = []

    def step(self, u: float, Ts: float) -> float:
        y = self.plant.step(u, Ts)
        self.true_y.append(y)
        if len(self.true_y) > 1 and self.rng.random() < self.nan_rate:   # the first sample is good
            return math.nan
        return y + self.noise * self.rng.standard_normal()


@dataclass(frozen=True)
class Episode:
    """One fuzz episode's outcome."""

    solver: str
    constraints: Constraints
    p: int
    m: int
    start_mm: float
    started_outside: bool
    u: np.ndarray
    true_y: np.ndarray
    relaxed_steps: int
    peak_slack: float
    fallbacks: int
    bad_samples: int

    @property
    def excursion(self) -> float:
        """Worst true position beyond a stroke bound, mm (0 inside)."""
        c = self.constraints
        return float(max(0.0, self.true_y.max() - c.y_max, c.y_min - self.true_y.min()))

    @property
    def braking_possible(self) -> bool:
        """Whether the model found an admissible plan inside the bounds at every step
        (no step needed the minimum-violation relaxation)."""
        return self.relaxed_steps == 0


def episode(model, solver: str, seed: int, margins) -> Episode:
    """Draw and run one episode; ``margins`` is an array (mm per step) or a callable
    ``margins(constraints, p)`` returning the controller's ``y_margin``."""
    rng = np.random.default_rng(seed)
    y_min = float(rng.uniform(20.0, 150.0))
    y_max = float(rng.uniform(y_min + 120.0, 480.0))
    c = Constraints(u_min=float(rng.uniform(0.0, 3.0)), u_max=float(rng.uniform(7.0, 10.0)),
                    du_max=float(rng.uniform(0.1, 1.5)), y_min=y_min, y_max=y_max)
    p = int(rng.integers(10, 61))
    m = int(rng.integers(2, min(15, p) + 1))
    lam = float(rng.uniform(5.0, 100.0))
    outside = rng.random() < 0.1
    start = (y_max + rng.uniform(3.0, 15.0)) if outside else float(rng.uniform(y_min + 5.0, y_max - 5.0))
    levels = [float(rng.choice([rng.uniform(y_min, y_max), y_max + rng.uniform(50.0, 300.0),
                                y_min - rng.uniform(50.0, 200.0)])) for _ in range(2)]
    ref = StepReference(levels=tuple(levels), durations=(STEPS * TS / 2,) * 2)
    y_margin = margins(c, p) if callable(margins) else margins[:p]
    ctl = ConstrainedDMC(model, p, m, lam, c, solver=solver, u0=5.0, y_margin=y_margin)
    plant = NoisyPlant(PneumaticCylinder(CylinderParams(), x0=start / 1000.0), rng,
                       noise=float(rng.uniform(0.0, 0.1)), nan_rate=0.02)
    slack = _SlackRecorder(ctl)
    tr = run_closed_loop(slack, plant, ref, TS)
    relaxed = sum(ctl.path_counts[k] for k in ("relaxed", "min_violation", "brake"))
    return Episode(solver, c, p, m, start, outside, tr.u, np.array(plant.true_y), relaxed, slack.peak,
                   ctl.fallback_count, tr.bad_samples)


class _SlackRecorder:
    """The controller, recording the largest stroke relaxation its plans needed."""

    def __init__(self, ctl: ConstrainedDMC):
        self.ctl, self.peak = ctl, 0.0

    def __getattr__(self, name):
        return getattr(self.ctl, name)

    def step(self, y, w):
        u = self.ctl.step(y, w)
        self.peak = max(self.peak, self.ctl.last_solution.slack)
        return u
