"""The pulse stage's policies, as named strategies: how a pulse is planned from the jump map,
what landing it is expected to make, when the stage crosses the setpoint on purpose, the
command levels of preload and pulse, and when it stops.

* :class:`FreePolicy`: without a tight slew limit the brake acts within two samples and the
  smallest jump is of the order of the tolerance; the stage aims every pulse at the setpoint
  (or crosses it on purpose) and stops within the tolerance, after ``max_pulses``, or when it
  refuses a crossing the landing precision it has shown cannot beat (on a stickier bench the
  jumps are several times the tolerance even so, and the searches below them ping-ponged).
* :class:`SlewLimitedPolicy`: a tight slew limit (:meth:`PulsePositioner.tight
  <mpc.friction.pulse.settings.PulsePositioner.tight>`) keeps the brake from acting soon, so
  the smallest jump is several times the tolerance and an error below it can only be crossed,
  not closed. The policy adds the stopping rule (fire only when the landing is expected closer
  than the piston already is) and the map and crossing rules that keep its expectations from
  stopping the stage early. Each rule is one method, so a rule can be measured by turning it
  off in a subclass (``benchmarks/pulse_ablation.py``; docs/pulse.md has the rules and
  their figures).

:class:`SlewLimitedPolicy` lives in :mod:`.slew_limited`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from .constants import ABOVE_FAILURE, RESOLVED
from .jump_map import JumpMap
from .records import LocalView

if TYPE_CHECKING:
    from .settings import PulsePositioner

__all__ = ["FreePolicy"]


def midpoint(a: float, b: float) -> float:
    """Half-way between ``a`` and ``b`` (the bisection of a bracket)."""
    return 0.5 * (a + b)


class FreePolicy:
    """The pulse stage's policy without a tight slew limit (module docstring).

    Parameters
    ----------
    settings : PulsePositioner
        The settings, with ``stop_rule`` and the priors resolved (:meth:`PulsePositioner.new_state`).
    du : float, optional
        The smaller magnitude of the slew limits (V per sample). Default none.
    """

    def __init__(self, settings: "PulsePositioner", du: float = math.inf) -> None:
        self.settings = settings
        self.du = du

    # --- planning from the map -------------------------------------------------------------

    def plan(self, jm: JumpMap, d: float, y: float) -> float:
        """The excess for a jump ``d`` (mm) at ``y`` (mm), above the failures seen there and
        within ``±max_excess`` (V).

        A cold map starts from the threshold prior (or the threshold search); a jump below the
        smallest seen goes towards the threshold (:meth:`below_smallest`); a jump inside the
        range seen is interpolated between the two observed jumps nearest to it (their slope,
        within ``[k_min, k_max]``, is kept for later).

        Parameters
        ----------
        jm : JumpMap
            The map of the pulse's direction.
        d : float
            Wanted jump (mm).
        y : float
            Position (mm).
        """
        st = self.settings
        view = jm.local(y)
        probe = jm.probe(view.lo, st.step_up)
        if not view.warm:
            a = max(st.threshold0, probe) + max(d - st.jump0, 0.0) / jm.k
        elif d <= view.smallest.jump:
            a = self.below_smallest(jm, view, d, probe)
        else:
            a = self._interpolate(jm, view, d)
        return min(max(a, view.lo + ABOVE_FAILURE, -st.max_excess), st.max_excess)

    def below_smallest(self, jm: JumpMap, view: LocalView, d: float, probe: float) -> float:
        """The excess for a jump ``d`` at most the smallest jump seen: down from it with the
        slope, but within a bracket of the threshold (a failure below it) by bisection, at
        least the search's probe and never past the bracket's midpoint (V).

        Parameters
        ----------
        jm : JumpMap
            The map.
        view : LocalView
            What it knows here (warm).
        d : float
            Wanted jump (mm).
        probe : float
            The threshold search's next excess (:meth:`JumpMap.probe`, V).
        """
        b = view.smallest
        a = b.excess - (b.jump - d) / jm.k
        if view.bracketed:
            a = b.excess if b.excess - view.lo <= RESOLVED else min(max(a, probe), midpoint(view.lo, b.excess))
        return a

    def _interpolate(self, jm: JumpMap, view: LocalView, d: float) -> float:
        pair = sorted(view.breaks, key=lambda b: abs(b.jump - d))[:2]
        k = jm.k
        if len(pair) == 2 and abs(pair[1].excess - pair[0].excess) > RESOLVED:
            k_loc = (pair[1].jump - pair[0].jump) / (pair[1].excess - pair[0].excess)
            if k_loc > 0.0:
                k = jm.k = min(max(k_loc, self.settings.k_min), self.settings.k_max)
        return pair[0].excess + (d - pair[0].jump) / k

    def expect(self, jm: JumpMap, a: float, y: float) -> float:
        """The jump the map expects from excess ``a`` at ``y`` (mm, at least ``jump0``).

        Parameters
        ----------
        jm : JumpMap
            The map of the pulse's direction.
        a : float
            Excess (V).
        y : float
            Position (mm).
        """
        st = self.settings
        view = jm.local(y)
        if not view.warm:
            return st.jump0 + jm.k * max(a - self.cold_threshold(jm, view), 0.0)
        inside = self.expect_in_bracket(view, a)
        if inside is not None:
            return inside
        near = min(view.breaks, key=lambda b: abs(b.excess - a))
        return max(near.jump + jm.k * (a - near.excess), st.jump0)

    def cold_threshold(self, jm: JumpMap, view: LocalView) -> float:
        """The threshold excess a cold map expects from (V): the prior ``threshold0``.

        Parameters
        ----------
        jm : JumpMap
            The map.
        view : LocalView
            What it knows here (cold).
        """
        return self.settings.threshold0

    def expect_in_bracket(self, view: LocalView, a: float) -> float | None:
        """The expected jump inside a bracket of the threshold, or None to extrapolate from
        the nearest breakaway (always here).

        Parameters
        ----------
        view : LocalView
            What the map knows here (warm).
        a : float
            Excess (V).
        """
        return None

    # --- crossing the setpoint on purpose --------------------------------------------------

    def stand_ins(self, this: JumpMap, opposite: JumpMap, y: float, j_min: float,
                  other: float) -> tuple[float, float]:
        """The smallest jumps ``(this side, other side)`` a crossing is decided with, from the
        smallest jumps seen near ``y`` (mm; 0 for none): unchanged here.

        Parameters
        ----------
        this, opposite : JumpMap
            The maps of the error's direction and of the other one.
        y : float
            Position (mm).
        j_min, other : float
            The smallest jumps seen near ``y`` on this side and the other (mm; 0 for none).
        """
        return j_min, other

    def blocks_crossing(self, d: float, precision: float) -> bool:
        """Whether a crossing of the error ``d`` (mm) is refused given the landing precision
        shown (mm): when ``d`` is at most ``cross_precision`` times it, since two legs that
        each miss by about that cannot be expected to end closer.

        Parameters
        ----------
        d : float
            ``|error|`` (mm).
        precision : float
            :attr:`PulseState.precision` (mm).
        """
        return d <= self.settings.cross_precision * precision

    def holds_when_blocked(self) -> bool:
        """Whether the stage holds when a crossing is refused (:meth:`blocks_crossing`): here
        yes, since the error is below the smallest jump seen towards the setpoint and, without
        the stopping rule, a direct pulse would search below that jump with failures and slips
        that ping-pong across the setpoint.
        """
        return True

    # --- command levels ----------------------------------------------------------------------

    def preload_level(self, jm: JumpMap, wb: float, a: float, start: float) -> float:
        """The preload's offset from neutral in the pulse's direction (V): the side's preload
        fraction of the band's half-width ``wb``, inside the band so nothing moves.

        Parameters
        ----------
        jm : JumpMap
            The map of the pulse's direction.
        wb : float
            The band's half-width on that side at the position (V).
        a : float
            The pulse's planned excess (V).
        start : float
            Position the pulse starts from (mm).
        """
        return jm.preload * wb

    def pulse_level(self, jm: JumpMap, wb: float, a: float) -> float:
        """The pulse's offset from neutral in its direction (V): the band's edge plus the
        excess, never below the preload (a negative excess: the band is narrower than
        estimated).

        Parameters
        ----------
        jm : JumpMap
            The map of the pulse's direction.
        wb : float
            The band's half-width on that side (V).
        a : float
            The planned excess (V).
        """
        return max(wb + a, jm.preload * wb)

    # --- stopping ------------------------------------------------------------------------------

    def gives_up(self, worse: int) -> bool:
        """Whether to hold for good after ``worse`` unplanned breakaways that ended farther
        away: never here (``max_pulses`` bounds the pulses).

        Parameters
        ----------
        worse : int
            The count since the stage took over.
        """
        return False

    def worth_firing(self, e: float, d: float, expected: float) -> bool:
        """Whether a pulse planned for ``d`` and expected to jump ``expected`` is fired at the
        error ``e`` (mm): always here.

        Parameters
        ----------
        e : float
            Current ``|error|`` (mm).
        d : float
            Planned jump (mm; ``> e`` for a crossing).
        expected : float
            The jump the map expects from the planned excess (mm).
        """
        return True
