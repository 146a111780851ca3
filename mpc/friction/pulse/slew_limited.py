"""The pulse stage's policy under a tight slew limit: the stopping rule and the map, crossing
and preload rules that go with it (docs/pulse.md lists them with their figures).

The stopping rule is the dead band on the error that Armstrong-Hélouvry, Dupont & Canudas de
Wit (Automatica 1994) name as the usual cure of hunting, sized by the jump the pulses can make.
"""

from __future__ import annotations

from .constants import PRELOAD_MAX, RESOLVED
from .jump_map import JumpMap
from .policies import FreePolicy, midpoint
from .records import LocalView

__all__ = ["SlewLimitedPolicy"]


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
            a = max(a, min(probe, midpoint(view.lo, b.excess)))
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
        """A side without a jump seen near ``y`` takes the other side's jump seen there (the
        friction is the same both ways), so an error below it is crossed instead of searched
        for with failures and unplanned slips.

        Parameters
        ----------
        this, opposite : JumpMap
            The maps of the error's direction and of the other one.
        y : float
            Position (mm).
        j_min, other : float
            The smallest jumps seen near ``y`` on this side and the other (mm; 0 for none).
        """
        return j_min or other, other

    def holds_when_blocked(self) -> bool:
        """No: the stopping rule judges the direct pulse that replaces a refused crossing
        (:meth:`worth_firing`)."""
        return False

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
