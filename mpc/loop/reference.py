"""Piecewise-constant reference trajectories, such as the paper's Figure 6."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike

from .._validation import check_positive, check_real
from ..errors import MPCValueError

__all__ = ["StepReference", "paper_reference", "PAPER_LEVELS_MM"]

PAPER_LEVELS_MM: tuple[float, ...] = (100.0, 250.0, 400.0, 150.0, 300.0, 200.0)
"""Plateau levels of :func:`paper_reference` in mm: steps across the 500 mm stroke, up and
down, that cross the high-friction regions near 120 and 380 mm several times."""


@dataclass(frozen=True)
class StepReference:
    """A staircase of plateaus: ``levels[i]`` held for ``durations[i]`` seconds.

    Callable ``t ↦ w(t)`` (scalar or array ``t``); past the end the last level is held and
    before 0 the first.

    Parameters
    ----------
    levels : sequence of float
        Plateau values (mm), finite, at least one.
    durations : sequence of float
        Plateau lengths (s), each ``> 0``, same length as ``levels``.
    """

    levels: tuple[float, ...]
    durations: tuple[float, ...]

    def __post_init__(self) -> None:
        levels = tuple(check_real("levels[i]", v) for v in self.levels)
        durations = tuple(check_real("durations[i]", v) for v in self.durations)
        if not levels:
            raise MPCValueError("levels must hold at least one plateau")
        if len(levels) != len(durations):
            raise MPCValueError(f"levels and durations must have the same length, got {len(levels)} and {len(durations)}")
        if any(d <= 0.0 for d in durations):
            raise MPCValueError(f"every duration must be > 0 s, got {durations}")
        object.__setattr__(self, "levels", levels)
        object.__setattr__(self, "durations", durations)

    @property
    def duration(self) -> float:
        """Total length in s."""
        return float(sum(self.durations))

    @property
    def starts(self) -> np.ndarray:
        """Start time of each plateau in s."""
        return np.concatenate([[0.0], np.cumsum(self.durations)[:-1]])

    @property
    def plateaus(self) -> tuple[tuple[float, float, float], ...]:
        """``(t_start, t_end, level)`` for each plateau."""
        ends = np.cumsum(self.durations)
        return tuple((float(s), float(e), lv) for s, e, lv in zip(self.starts, ends, self.levels))

    def __call__(self, t: float | ArrayLike) -> float | np.ndarray:
        idx = np.searchsorted(np.cumsum(self.durations)[:-1], np.asarray(t, dtype=float), side="right")
        out = np.asarray(self.levels)[idx]
        return float(out) if np.ndim(out) == 0 else out


def paper_reference(levels: Sequence[float] = PAPER_LEVELS_MM, plateau: float = 2.5) -> StepReference:
    """A reference like the paper's Figure 6: steps across the stroke, plateaus that settle.

    Parameters
    ----------
    levels : sequence of float, optional
        Plateau levels in mm; default :data:`PAPER_LEVELS_MM` (100 → 250 → 400 → 150 → 300 →
        200 mm), which crosses the friction bumps at 120 and 380 mm.
    plateau : float, optional
        Length of each plateau in s (default 2.5 s, 15 s in all).

    Returns
    -------
    StepReference
        Callable ``t ↦ w`` with ``.duration`` and ``.plateaus``.

    Notes
    -----
    The paper shows the trajectory only as a figure; these levels and times are this
    project's choice of the same shape.
    """
    plateau = check_positive("plateau", plateau, unit="s")
    levels = tuple(levels)
    return StepReference(levels=levels, durations=(plateau,) * len(levels))
