"""The pulse stage's policies, as named strategies: how a pulse is planned from the jump map,
what landing it is expected to make, when the stage crosses the setpoint on purpose, the
command levels of preload and pulse, and when it stops.

* :class:`FreePolicy`: without a tight slew limit the brake acts within two samples and the
  smallest jump is of the order of the tolerance; the stage aims every pulse at the setpoint
  and stops only within the tolerance (or after ``max_pulses``).
* :class:`SlewLimitedPolicy`: a tight slew limit (:meth:`PulsePositioner.tight
  <mpc.friction.pulse.settings.PulsePositioner.tight>`) keeps the brake from acting soon, so
  the smallest jump is several times the tolerance and an error below it can only be crossed,
  not closed. The policy adds the stopping rule (fire only when the landing is expected closer
  than the piston already is) and the map and crossing rules that keep its expectations from
  stopping the stage early. Each rule is one method, so a rule can be measured by turning it
  off in a subclass (``benchmarks/precision.py --ablate``; docs/pulse.md has the rules and
  their figures).

The stopping rule is the dead band on the error that Armstrong-Hélouvry, Dupont & Canudas de
Wit (Automatica 1994) name as the usual cure of hunting, sized by the jump the pulses can make.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from .constants import ABOVE_FAILURE, PRELOAD_MAX, RESOLVED
from .jump_map import JumpMap
from .records import LocalView

if TYPE_CHECKING:
    from .settings import PulsePositioner

__all__ = ["FreePolicy", "SlewLimitedPolicy"]


def _midpoint(a: float, b: float) -> float:
    return 0.5 * (a + b)


def _finite_or_zero(x: float) -> float:
    return x if math.isfinite(x) else 0.0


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
            a = b.excess if b.excess - view.lo <= RESOLVED else min(max(a, probe), _midpoint(view.lo, b.excess))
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
        shown (mm): never here.

        Parameters
        ----------
        d : float
            ``|error|`` (mm).
        precision : float
            :attr:`PulseState.precision` (mm).
        """
        return False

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


class SlewLimitedPolicy(FreePolicy):
    """The pulse stage's policy under a tight slew limit (module docstring): the stopping rule,
    and the map, crossing and preload rules that go with it (docs/pulse.md).

    Parameters
    ----------
    settings : PulsePositioner
        The settings, resolved (the slew priors in ``jump0``/``slope0`` unless set).
    du : float, optional
        The smaller magnitude of the slew limits (V per sample). Default none.
    """

    def below_smallest(self, jm: JumpMap, view: LocalView, d: float, probe: float) -> float:
        """Inside a bracket of the threshold, interpolated between ``(lo, jump0)`` and the
        smallest breakaway instead of extrapolated down from it with the slope (the map is
        steeper near the threshold); after failures in a row at least the doubling probe,
        never past the bracket's midpoint. Without a bracket as :class:`FreePolicy`.

        Parameters
        ----------
        jm : JumpMap
            The map.
        view : LocalView
            What it knows here (warm).
        d : float
            Wanted jump (mm).
        probe : float
            The threshold search's next excess (V).
        """
        if not view.bracketed:
            return super().below_smallest(jm, view, d, probe)
        st = self.settings
        b = view.smallest
        frac = (d - st.jump0) / (b.jump - st.jump0) if b.jump > st.jump0 else 0.0
        a = view.lo + (b.excess - view.lo) * min(max(frac, 0.0), 1.0)
        if jm.fails:
            a = max(a, min(probe, _midpoint(view.lo, b.excess)))
        return a

    def cold_threshold(self, jm: JumpMap, view: LocalView) -> float:
        """A cold map expects from the threshold its search has reached (at least the probe
        above the failures), as it plans.

        Parameters
        ----------
        jm : JumpMap
            The map.
        view : LocalView
            What it knows here (cold).
        """
        return max(self.settings.threshold0, jm.probe(view.lo, self.settings.step_up))

    def expect_in_bracket(self, view: LocalView, a: float) -> float | None:
        """Inside a bracket of the threshold, the jump interpolated between ``(lo, jump0)``
        and the smallest breakaway, as planned (:meth:`below_smallest`).

        Parameters
        ----------
        view : LocalView
            What the map knows here (warm).
        a : float
            Excess (V).
        """
        st = self.settings
        b = view.smallest
        if view.bracketed and view.lo < a <= b.excess and b.jump > st.jump0:
            return st.jump0 + (b.jump - st.jump0) * (a - view.lo) / (b.excess - view.lo)
        return None

    def stand_ins(self, this: JumpMap, opposite: JumpMap, y: float, j_min: float,
                  other: float) -> tuple[float, float]:
        """Where a side has no jump seen near ``y``: this side takes the threshold jump its
        search found elsewhere, then the other side's jump seen here (the friction is the same
        both ways); the other side takes its threshold jump, then its smallest jump seen
        anywhere along the stroke.

        Parameters
        ----------
        this, opposite : JumpMap
            The maps of the error's direction and of the other one.
        y : float
            Position (mm).
        j_min, other : float
            The smallest jumps seen near ``y`` on this side and the other (mm; 0 for none).
        """
        return (j_min or _finite_or_zero(this.jump_thr) or other,
                other or _finite_or_zero(opposite.jump_thr) or opposite.least_anywhere())

    def blocks_crossing(self, d: float, precision: float) -> bool:
        """A crossing fires only when the error exceeds ``cross_precision`` times the landing
        precision shown: two legs that each miss by about that cannot be expected closer.

        Parameters
        ----------
        d : float
            ``|error|`` (mm).
        precision : float
            :attr:`PulseState.precision` (mm).
        """
        return d <= self.settings.cross_precision * precision

    def preload_level(self, jm: JumpMap, wb: float, a: float, start: float) -> float:
        """The preload moves down with a negative excess (the band narrower than estimated),
        so it stays below the pulse; where pulses failed at the largest excess one sample can
        reach from it (the slew limit caps the peak), it is raised so that the peak reaches
        the plan, up to :data:`~.constants.PRELOAD_MAX` of the band.

        Parameters
        ----------
        jm : JumpMap
            The map of the pulse's direction.
        wb : float
            The band's half-width on that side (V).
        a : float
            The planned excess (V).
        start : float
            Position the pulse starts from (mm).
        """
        level = self.lowered_preload(jm, wb, a)
        return self.raised_preload(jm, wb, a, start, level)

    def lowered_preload(self, jm: JumpMap, wb: float, a: float) -> float:
        """The side's preload, lowered by a negative excess (V, ``>= 0``).

        Parameters
        ----------
        jm : JumpMap
            The map.
        wb : float
            The band's half-width (V).
        a : float
            The planned excess (V).
        """
        return max(jm.preload * wb + min(a, 0.0), 0.0)

    def raised_preload(self, jm: JumpMap, wb: float, a: float, start: float, level: float) -> float:
        """``level`` raised where pulses failed at the slew limit's reach (V).

        Parameters
        ----------
        jm : JumpMap
            The map.
        wb : float
            The band's half-width (V).
        a : float
            The planned excess (V).
        start : float
            Position the pulse starts from (mm).
        level : float
            The preload so far (V).
        """
        reach = level + self.du - wb       # the largest excess one sample can reach
        if a > reach and jm.local(start).lo >= reach - RESOLVED:
            return min(wb + a - self.du, PRELOAD_MAX * wb)
        return level

    def pulse_level(self, jm: JumpMap, wb: float, a: float) -> float:
        """The band's edge plus the excess, at least neutral (the preload moved down with a
        negative excess, :meth:`lowered_preload`).

        Parameters
        ----------
        jm : JumpMap
            The map of the pulse's direction.
        wb : float
            The band's half-width on that side (V).
        a : float
            The planned excess (V).
        """
        return max(wb + a, 0.0)

    def gives_up(self, worse: int) -> bool:
        """Hold for good after ``max_worse`` unplanned breakaways that ended farther away.

        Parameters
        ----------
        worse : int
            The count since the stage took over.
        """
        return worse >= self.settings.max_worse

    def worth_firing(self, e: float, d: float, expected: float) -> bool:
        """The stopping rule: fire only when the expected landing error ``|d − expected|`` is
        below the current error ``e`` by ``margin``; a crossing (``d > e``) is judged by its
        plan, the other side's known pulse lands it.

        Parameters
        ----------
        e : float
            Current ``|error|`` (mm).
        d : float
            Planned jump (mm; ``> e`` for a crossing).
        expected : float
            The jump the map expects from the planned excess (mm).
        """
        return abs(d - expected) < e - self.settings.margin
