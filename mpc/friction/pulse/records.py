"""Named records of the pulse stage: one pulse remembered by a jump map, a breakaway seen near
a position, what a map knows near a position, and the pulse in flight."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Observation:
    """One pulse remembered by a jump map.

    Parameters
    ----------
    position : float
        Where the pulse started (mm).
    excess : float
        Its excess over the band's edge (V).
    jump : float
        The displacement it caused in its direction (mm, ``>= 0``).
    moved : bool
        Whether it broke the piston away.
    """

    position: float
    excess: float
    jump: float
    moved: bool


@dataclass(frozen=True, order=True)
class Breakaway:
    """A pulse that broke away, as the map uses it near a position (ordered by excess, then jump).

    Parameters
    ----------
    excess : float
        Excess of the pulse (V).
    jump : float
        Its jump (mm).
    """

    excess: float
    jump: float


@dataclass(frozen=True)
class LocalView:
    """What a jump map knows near a position (within :data:`~.constants.LOCAL_MM`).

    Parameters
    ----------
    lo : float
        The largest failed excess below every local breakaway (V; ``-inf`` for none): a lower
        bound of the threshold.
    breaks : tuple of Breakaway
        The local breakaways, sorted by excess.
    """

    lo: float
    breaks: tuple[Breakaway, ...]

    @property
    def warm(self) -> bool:
        """Whether a breakaway is known here."""
        return bool(self.breaks)

    @property
    def bracketed(self) -> bool:
        """Whether a failure bounds the threshold from below here."""
        return math.isfinite(self.lo)

    @property
    def smallest(self) -> Breakaway:
        """The breakaway of the smallest excess (only when :attr:`warm`)."""
        return self.breaks[0]


@dataclass(frozen=True)
class InFlight:
    """The pulse being fired, from its plan until its landing is observed.

    Parameters
    ----------
    direction : float
        ``+1`` upwards, ``-1`` downwards.
    excess : float
        The planned excess over the band's edge (V).
    start : float
        Position the pulse started from (mm).
    error : float
        ``|error|`` when it was planned (mm).
    expected : float
        The jump the map expected (mm).
    crossing : bool
        Whether it aims past the setpoint on purpose (a crossing).
    warm : bool
        Whether it was planned from a local map (its miss then measures the precision).
    """

    direction: float
    excess: float
    start: float
    error: float
    expected: float
    crossing: bool
    warm: bool
