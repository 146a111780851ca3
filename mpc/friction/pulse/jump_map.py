"""The learnt jump map of one direction: the most recent pulses and what they say near a
position (the threshold's lower bound, the breakaways, the slope).

Why learnt online: the jump a pulse of a given excess makes varies along the stroke (friction
bumps) and with the bench (load, supply), and the band estimate the excess is measured from is
local too; the pulses themselves are the measurement (docs/pulse.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .constants import LOCAL_MM, MAX_DOUBLINGS, MEMORY
from .records import Breakaway, LocalView, Observation


@dataclass
class JumpMap:
    """The learnt jump map of one direction (docs/pulse.md).

    The policies (:mod:`.policies`) plan and expect jumps from what :meth:`local` returns;
    the map only remembers, forgets contradicted pulses and keeps the slope.

    Parameters
    ----------
    k : float
        Slope (mm/V) used where the local observations give none; a policy's plan updates it
        from the two local breakaways nearest the wanted jump.
    preload : float
        Preload fraction of this side (lowered when a preload itself broke away).
    obs : list of Observation, optional
        The pulses remembered, oldest first (at most :data:`~.constants.MEMORY`).
    fails : int, optional
        Pulses in a row that did not break away.
    """

    k: float
    preload: float
    obs: list[Observation] = field(default_factory=list)
    fails: int = 0

    def local(self, y: float) -> LocalView:
        """What the map knows within :data:`~.constants.LOCAL_MM` of ``y`` (mm).

        Parameters
        ----------
        y : float
            Position (mm).
        """
        near = [o for o in self.obs if abs(o.position - y) <= LOCAL_MM]
        breaks = tuple(sorted(Breakaway(o.excess, o.jump) for o in near if o.moved))
        a_min = breaks[0].excess if breaks else math.inf
        fails = [o.excess for o in near if not o.moved and o.excess < a_min]
        return LocalView(max(fails) if fails else -math.inf, breaks)

    def probe(self, lo: float, step_up: float) -> float:
        """The next excess of the threshold search: up from the failed excess ``lo`` by
        ``step_up``, doubled per failure in a row (V).

        Parameters
        ----------
        lo : float
            The largest failed excess (V).
        step_up : float
            The search's first step (V).
        """
        return lo + step_up * 2.0 ** min(max(self.fails - 1, 0), MAX_DOUBLINGS)

    def least_seen(self, y: float) -> float:
        """The smallest breakaway jump seen near ``y`` (mm; 0 if none).

        Parameters
        ----------
        y : float
            Position (mm).
        """
        return min((b.jump for b in self.local(y).breaks), default=0.0)

    def least_anywhere(self) -> float:
        """The smallest breakaway jump remembered at any position (mm; 0 if none)."""
        return min((o.jump for o in self.obs if o.moved), default=0.0)

    def is_local(self, y: float) -> bool:
        """Whether a breakaway near ``y`` is remembered (the map is warm there).

        Parameters
        ----------
        y : float
            Position (mm).
        """
        return self.local(y).warm

    def learn(self, y: float, a: float, jump: float, moved: bool) -> None:
        """Record a pulse of excess ``a`` fired at ``y`` that moved the piston by ``jump``.

        The newest pulse wins over older local ones it contradicts (a breakaway at or below a
        failed excess, a failure at or above a breaking one): the bench drifts and the band
        estimate is local.

        Parameters
        ----------
        y : float
            Position the pulse started from (mm).
        a : float
            Excess the pulse used (V).
        jump : float
            Observed displacement in the pulse's direction (mm).
        moved : bool
            Whether the pulse broke the piston away.
        """
        self.fails = 0 if moved else self.fails + 1
        self.obs = [o for o in self.obs if abs(o.position - y) > LOCAL_MM or o.moved == moved
                    or (o.excess < a if moved else o.excess > a)]
        self.obs.append(Observation(y, a, max(jump, 0.0), moved))
        del self.obs[:-MEMORY]
