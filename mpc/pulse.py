"""Fine positioning by breakaway pulses, the last stage of :mod:`mpc.compensation`.

Why: with static friction above Coulomb friction every breakaway ends in a slip whose
length a smooth command cannot control (docs/precision.md): the force that breaks the
piston loose exceeds the sliding friction, and the chamber pressures follow the command
only with a lag of 50-70 ms. A short pulse of the command beyond the breakaway level,
followed at once by a counter-command (a brake), cuts the time the force stays above the
sliding friction, so the slip becomes short and, above a threshold, grows about linearly
with the pulse's height (impulsive control of stick-slip: Yang & Tomizuka, ASME JDSMC
1988; pneumatic precision positioning: Zhu & Barth, IJFP 2010).

The stage takes over from the controller once the piston rests within ``capture`` of the
setpoint. Each cycle:

1. **settle** at the neutral command until the piston has been at rest ``rest`` samples;
   if a pulse was fired, its displacement is observed now and the map is adapted;
   if ``|e|`` is within the tolerance (the hold band) nothing more is fired;
2. **preload** at ``u_n + s·preload·w(y)`` for ``preload_samples`` (``s`` the direction of
   the error, ``w(y)`` the band's half-width on that side at the position, from the
   dead band): inside the band, so nothing moves, and the pulse starts from a known force;
3. **pulse** at ``u_n + s·(w(y) + a)`` for ``width`` samples, ``a`` the excess over the
   band's edge chosen from the jump map for the jump ``|e|``;
4. **brake** at ``u_n − s·brake·w(y)`` for one sample, then back to 1.

The jump map, one per direction (:class:`JumpMap`), is learnt online from the pulses
themselves: the last :data:`MEMORY` pulses ``(position, excess, jump, broke away?)``, of
which those within :data:`LOCAL_MM` of the position count (friction varies along the
stroke). The rule is simple and bounded:

* a wanted jump inside the range seen is interpolated between the two observed jumps
  nearest to it (their slope, within ``[k_min, k_max]``, is kept for later);
* a pulse that did not break away is a lower bound of the threshold; the next excess
  grows from it by ``step_up`` (doubled per failure in a row), never past half-way to the
  lowest excess that did break away, so a jump below the smallest seen is searched for
  by bisection from both sides;
* the newest pulse wins over older local ones it contradicts (a breakaway at or below a
  failed excess, or the reverse): the bench drifts and the band estimate is local;
* an error smaller than the smallest jump seen towards it (less the tolerance) is not
  approached directly when the other side knows a small jump (at most ``capture/4``):
  the pulse aims past the setpoint by that jump, and the other side's known pulse lands
  (an overshoot on purpose instead of a ping-pong of pulses that cannot land);
* the excess stays within ``±max_excess`` and, at most ``max_pulses`` per setpoint.

**Stopping rule** (``stop_rule``; by default on only under a tight slew limit,
:meth:`PulsePositioner.tight`). A slew limit that keeps the brake from acting within two
samples makes the smallest jump larger than the tolerance by a factor of 3-5, so an error
below it can only be crossed, not closed: the stage then fires a pulse only when the map
expects it to land closer than the piston already is (by ``margin``), and holds for good
after ``max_worse`` unplanned breakaways that ended farther away. That bounds the hunting
(no pulse, no slip) and the reversals at the price of a remaining error of about the
smallest jump. It is the dead band on the error that the friction survey of
Armstrong-Hélouvry, Dupont & Canudas de Wit (Automatica 1994) names as the usual cure of
hunting, sized by the jump the pulses can make instead of a fixed width. Under such
a limit the map also starts from priors measured for it (:data:`SLEW_JUMP0`,
:data:`SLEW_SLOPE0`) instead of ``jump0``/``slope0``, and four rules of the map change
so that its expectations do not stop the stage early (docs/precision.md has the per-seed
diagnosis they answer):

* inside a bracket of the threshold (a failed excess ``lo`` below the smallest breakaway
  ``(a_b0, j_b0)``) the jump is interpolated between ``(lo, jump0)`` and ``(a_b0, j_b0)``,
  in the plan and in the expectation, instead of extrapolated down from ``a_b0`` with the
  slope (which expects far too large a jump: the map is steeper near the threshold); after
  failures in a row the excess is still at least the doubling probe (never past the
  bracket's midpoint), so the search does not creep up by a few millivolts per pulse;
* a cold local map (no breakaway near the position) expects its jump from the threshold
  the search has reached (at least the doubling probe above the failures), as it plans;
* the threshold jump found along the stroke in a direction (:attr:`JumpMap.jump_thr`)
  stands in for the smallest jump seen where the position has none yet, so an error
  below it is crossed on purpose (the overshoot rule above) from the first plateau on;
* a negative excess (the band narrower than estimated) lowers the preload with the pulse,
  so the preload stays below the pulse and does not itself break away;
* where pulses failed at the largest excess one sample can reach from the preload (the slew
  limit caps the peak at ``preload·w + du``: the band is under-estimated there, as at the
  friction bumps), the preload of the next pulse is raised so that its peak reaches the
  planned level, up to :data:`PRELOAD_MAX` of the band.

And three rules decide an overshoot on purpose (a *crossing*) under the stopping rule, where
an error below the smallest jump can only be closed from the other side:

* a side without a jump seen near the position nor a threshold jump found anywhere takes the
  other side's smallest jump seen there (the friction is the same both ways), so an error
  below it is crossed instead of searched for with failures and unplanned slips;
* an other side without a jump seen near the position nor a threshold found takes its
  smallest jump seen anywhere along the stroke as the landing it plans with;
* a crossing fires only when the error exceeds ``cross_precision`` times the landing
  precision the stage has shown (:attr:`PulseState.precision`: the median miss ``|jump −
  expected|`` of its last :data:`PRECISION_MEMORY` breakaways planned from a local map): two
  legs that each miss by about that cannot be expected to end closer, and on the heavy bench
  (jumps of 0.5-1 mm, misses of 0.05-0.2 mm) crossings of errors below it went on as a
  ping-pong into the settle window (docs/precision.md).

The stage only returns target commands; the caller passes them through
:meth:`mpc.Constraints.clip_move` (voltage and slew limits). A tight slew limit lowers and
widens the pulse and slows the brake, which makes the smallest jump larger
(docs/precision.md has the measured figures). Pulses towards a stroke limit fire only when
twice the planned jump stays inside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable

from ._validation import check_positive, check_positive_int, check_real
from .errors import MPCTypeError, MPCValueError

__all__ = ["PulsePositioner", "PulseState"]


@dataclass(frozen=True)
class PulsePositioner:
    """Settings of the pulse stage (module docstring); given to
    :class:`mpc.StickSlipCompensation` as ``pulse=``.

    Parameters
    ----------
    capture : float, optional
        Take over when the piston rests within this distance of the setpoint (mm, ``> 0``);
        hand back to the controller beyond ``1.5·capture`` or on a new setpoint. Default 3.
    tolerance : float or None, optional
        Stop pulsing within this error (mm, ``> 0``); None (default) uses the
        compensation's ``hold``.
    preload : float, optional
        Command offset before a pulse as a fraction of the band's half-width (``0 <= preload
        < 1``). Default 0.9.
    brake : float, optional
        Counter-command after a pulse as a fraction of the band's half-width (``0 <= brake
        < 1``: inside the band, it cannot start a slip the other way). Default 0.7.
    width : int, optional
        Samples of the pulse (``>= 1``). Default 1.
    rest : int, optional
        Samples at rest before the next cycle (``>= 1``). Default 6.
    preload_samples : int, optional
        Samples at the preload before the pulse (``>= 1``). Default 6.
    threshold0 : float, optional
        Initial excess over the band's edge at which a pulse breaks away (V, ``>= 0``).
        Default 0.1.
    slope0 : float, optional
        Initial slope of the map (mm per V of excess, ``> 0``). Default 3.
    jump0 : float, optional
        The jump at the threshold in the map (mm, ``>= 0``). Default 0.05.
    max_excess : float, optional
        Largest excess a pulse uses (V, ``> 0``). Default 1.0.
    step_up : float, optional
        Raise of the threshold after a pulse that did not break away (V, ``> 0``), doubled
        per failure in a row. Default 0.02.
    k_min, k_max : float, optional
        Bounds of the slope (mm/V, ``0 < k_min < k_max``). Defaults 0.3 and 30.
    max_pulses : int, optional
        Pulses per setpoint at most (``>= 1``); then the stage holds. Default 20.
    margin : float, optional
        The stopping rule (module docstring): a pulse fires only when its expected landing
        error is below the current error by at least this (mm, ``>= 0``). Default 0.01.
    stop_rule : bool or None, optional
        Use the stopping rule and ``max_worse``; None (default) uses them only under a
        tight slew limit (:meth:`tight`), with the priors :data:`SLEW_JUMP0` and
        :data:`SLEW_SLOPE0` in place of ``jump0`` and ``slope0`` unless those were changed.
    max_worse : int, optional
        Hold for good after this many breakaways per setpoint that ended farther from it
        than they started (unplanned; ``>= 1``). Default 2.
    cross_precision : float, optional
        Under the stopping rule, an overshoot on purpose fires only when the error exceeds
        this multiple of the landing precision the stage has shown (``>= 0``; 0 turns the
        check off). Default 0.7 (docs/precision.md, seeds 0-9: with 0.5 and 0.6 the heavy
        bench's crossings ping-pong on one seed, hunting 0.90 / 0.78 mm; 0.7-0.85 meet both
        benches' targets; 1.0 blocks crossings the default bench needs, 0.119 mm on one seed).
    """

    capture: float = 3.0
    tolerance: float | None = None
    preload: float = 0.9
    brake: float = 0.7
    width: int = 1
    rest: int = 6
    preload_samples: int = 6
    threshold0: float = 0.1
    slope0: float = 3.0
    jump0: float = 0.05
    max_excess: float = 1.0
    step_up: float = 0.02
    k_min: float = 0.3
    k_max: float = 30.0
    max_pulses: int = 20
    margin: float = 0.01
    max_worse: int = 2
    stop_rule: bool | None = None
    cross_precision: float = 0.7

    def __post_init__(self) -> None:
        for name in ("capture", "slope0", "max_excess", "step_up", "k_min", "k_max"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        if self.tolerance is not None:
            object.__setattr__(self, "tolerance", check_positive("tolerance", self.tolerance, unit="mm"))
        for name in ("preload", "brake"):
            v = check_real(name, getattr(self, name))
            if not 0.0 <= v < 1.0:
                raise MPCValueError(f"{name} must be in [0, 1) (a fraction of the band's half-width), got {v}")
            object.__setattr__(self, name, v)
        for name in ("threshold0", "jump0", "margin", "cross_precision"):
            v = check_real(name, getattr(self, name))
            if v < 0.0:
                raise MPCValueError(f"{name} must be >= 0, got {v}")
            object.__setattr__(self, name, v)
        for name in ("width", "rest", "preload_samples", "max_pulses", "max_worse"):
            object.__setattr__(self, name, check_positive_int(name, getattr(self, name)))
        if self.stop_rule is not None and not isinstance(self.stop_rule, bool):
            raise MPCTypeError(f"stop_rule must be a bool or None, got {type(self.stop_rule).__name__}")
        if not self.k_min < self.k_max:
            raise MPCValueError(f"k_min must be < k_max, got {self.k_min} and {self.k_max}")
        if not self.k_min <= self.slope0 <= self.k_max:
            raise MPCValueError(f"slope0 must lie in [k_min, k_max] = [{self.k_min}, {self.k_max}], got {self.slope0}")
        if self.threshold0 > self.max_excess:
            raise MPCValueError(f"threshold0 must be <= max_excess = {self.max_excess} V, got {self.threshold0}")

    def tight(self, du: float, w: float) -> bool:
        """Whether the slew limit ``du`` (V per sample) is tight for a band of half-width
        ``w`` (V): the brake from the band's edge to ``−brake·w`` takes more than two
        samples, so the smallest jump is several times larger (docs/precision.md: 0.12-0.19
        mm at 0.5 V per sample against 0.03-0.09 mm without a slew limit).

        Parameters
        ----------
        du : float
            The smaller of the slew limits' magnitudes (V per sample; ``inf`` for none).
        w : float
            The band's half-width (V).
        """
        return (1.0 + self.brake) * w > 2.0 * du

    def new_state(self, tolerance: float, y_min: float = -math.inf, y_max: float = math.inf,
                  du: float = math.inf, w: float = 0.0) -> "PulseState":
        """A fresh run-time state (learnt map at its initial values).

        Parameters
        ----------
        tolerance : float
            The tolerance to use when ``tolerance`` is None here (the hold band, mm).
        y_min, y_max : float, optional
            Stroke limits a pulse must not cross (mm). Default unbounded.
        du : float, optional
            The smaller magnitude of the controller's slew limits (V per sample). Default none.
        w : float, optional
            The band's half-width (V), for :meth:`tight`. Default 0.
        """
        tol = self.tolerance if self.tolerance is not None else tolerance
        settings = self
        tight = self.tight(du, w)
        if tight and self.stop_rule is None:
            changed = {}
            if self.jump0 == PulsePositioner.jump0:
                changed["jump0"] = SLEW_JUMP0
            if self.slope0 == PulsePositioner.slope0:
                changed["slope0"] = min(max(SLEW_SLOPE0, self.k_min), self.k_max)
            settings = replace(self, stop_rule=True, **changed)
        elif self.stop_rule is None:
            settings = replace(self, stop_rule=False)
        return PulseState(settings, tol, y_min, y_max, du)


#: Prior jump at the threshold under a tight slew limit (mm): the smallest jump measured at
#: 0.5 V per sample is 0.12-0.19 mm (docs/precision.md, ``--jump-map``).
SLEW_JUMP0 = 0.15

#: Prior slope of the jump map under a tight slew limit (mm/V): 6-8 mm/V measured at 0.5 V
#: per sample above the threshold (docs/precision.md), against about 3 without.
SLEW_SLOPE0 = 6.5


#: Highest preload (fraction of the band's estimated half-width) the stage raises to when
#: the slew limit caps its pulses below the breakaway level: held 100 samples at 0.5 V per
#: sample it stays put at 100-400 mm on both benches, 0.99 slides 66-100 mm at 100 and
#: 400 mm (docs/precision.md).
PRELOAD_MAX = 0.95

#: Observations of a jump map that count as local: within this distance of the position (mm,
#: the width of the bench's friction bumps).
LOCAL_MM = 20.0

#: Observations a jump map keeps (the most recent).
MEMORY = 12

#: Misses ``|jump − expected|`` the landing precision of :class:`PulseState` is the median of
#: (the most recent breakaways planned from a local map).
PRECISION_MEMORY = 3

#: Excesses closer than this count as the same (V): a bracket of the threshold this narrow
#: is resolved, and two breakaways this close give no slope.
RESOLVED = 0.01


@dataclass
class JumpMap:
    """The learnt jump map of one direction (module docstring).

    The most recent pulses ``(y, a, jump, moved)`` (position in mm, excess in V, jump in mm);
    those within :data:`LOCAL_MM` of the position count. The largest local excess that did
    not break away bounds the threshold from below (``lo``); the two local breakaways whose
    jumps lie nearest the wanted one give the local slope (bounded), the slope ``k`` of the
    last such pair stands in where there are fewer.

    Parameters
    ----------
    k : float
        Slope (mm/V) used where the local observations give none.
    preload : float
        Preload fraction of this side (lowered when a preload itself broke away).
    obs : list of (float, float, float, bool), optional
        The pulses ``(y, a, jump, moved)`` remembered, oldest first.
    fails : int, optional
        Pulses in a row that did not break away.
    jump_thr : float, optional
        The jump (mm) of the last breakaway within ``2·RESOLVED`` above a failed local
        excess anywhere along the stroke: the threshold jump of this direction, found by
        the search; NaN (default) until then. Under the stopping rule it stands in for the
        smallest jump seen where the position has none yet (:meth:`PulseState.wanted_jump`).
    """

    k: float
    preload: float
    obs: list = field(default_factory=list)
    fails: int = 0
    jump_thr: float = math.nan

    def _local(self, y: float) -> tuple[float, list]:
        """``(lo, breakaways)`` near ``y``: the largest failed excess below every local
        breakaway, and the local breakaways ``(a, jump)`` sorted by excess."""
        near = [(a, j, moved) for (yo, a, j, moved) in self.obs if abs(yo - y) <= LOCAL_MM]
        breaks = sorted((a, j) for a, j, moved in near if moved)
        a_min = breaks[0][0] if breaks else math.inf
        fails = [a for a, _, moved in near if not moved and a < a_min]
        return (max(fails) if fails else -math.inf), breaks

    def plan(self, d: float, y: float, st: "PulsePositioner") -> float:
        """The excess for a jump ``d`` (mm) at ``y`` (mm), above ``lo`` and at most
        ``max_excess`` (V).

        Parameters
        ----------
        d : float
            Wanted jump (mm).
        y : float
            Position (mm).
        st : PulsePositioner
            The settings.
        """
        lo, breaks = self._local(y)
        probe = self._probe(lo, st)
        if not breaks:
            a = max(st.threshold0, probe) + max(d - st.jump0, 0.0) / self.k
        elif st.stop_rule and d <= breaks[0][1] and math.isfinite(lo):
            # inside the bracket [lo, a_b0]: between (lo, jump0) and (a_b0, j_b0), but after
            # failures in a row at least the doubling probe (never past the midpoint)
            a_b0, j_b0 = breaks[0]
            frac = (d - st.jump0) / (j_b0 - st.jump0) if j_b0 > st.jump0 else 0.0
            a = lo + (a_b0 - lo) * min(max(frac, 0.0), 1.0)
            if self.fails:
                a = max(a, min(probe, 0.5 * (lo + a_b0)))
        elif d <= breaks[0][1]:
            # below the smallest jump seen: towards the threshold, bisecting [lo, a_b0]
            a_b0, j_b0 = breaks[0]
            a = a_b0 - (j_b0 - d) / self.k
            if math.isfinite(lo):
                # never past the bracket's midpoint
                a = a_b0 if a_b0 - lo <= RESOLVED else min(max(a, probe), 0.5 * (lo + a_b0))
        else:
            pair = sorted(breaks, key=lambda b: abs(b[1] - d))[:2]
            k = self.k
            if len(pair) == 2 and abs(pair[1][0] - pair[0][0]) > RESOLVED:
                k_loc = (pair[1][1] - pair[0][1]) / (pair[1][0] - pair[0][0])
                if k_loc > 0.0:
                    k = self.k = min(max(k_loc, st.k_min), st.k_max)
            a = pair[0][0] + (d - pair[0][1]) / k
        return min(max(a, lo + 0.5 * RESOLVED, -st.max_excess), st.max_excess)

    def least_seen(self, y: float) -> float:
        """The smallest breakaway jump seen near ``y`` (mm; 0 if none).

        Parameters
        ----------
        y : float
            Position (mm).
        """
        _, breaks = self._local(y)
        return min((j for _, j in breaks), default=0.0)

    def least_anywhere(self) -> float:
        """The smallest breakaway jump remembered at any position (mm; 0 if none)."""
        return min((j for (_, _, j, moved) in self.obs if moved), default=0.0)

    def is_local(self, y: float) -> bool:
        """Whether a breakaway near ``y`` is remembered (the map is warm there).

        Parameters
        ----------
        y : float
            Position (mm).
        """
        return bool(self._local(y)[1])

    def expect(self, a: float, y: float, st: "PulsePositioner") -> float:
        """The jump the map expects from excess ``a`` at ``y`` (mm, at least ``jump0``).

        Parameters
        ----------
        a : float
            Excess (V).
        y : float
            Position (mm).
        st : PulsePositioner
            The settings.
        """
        lo, breaks = self._local(y)
        if not breaks:
            # under the stopping rule the threshold assumed moves up with the failures, as
            # in plan (else a cold map expects far too large a jump after two failures)
            a0 = max(st.threshold0, self._probe(lo, st)) if st.stop_rule else st.threshold0
            return st.jump0 + self.k * max(a - a0, 0.0)
        a_b0, j_b0 = breaks[0]
        if st.stop_rule and math.isfinite(lo) and lo < a <= a_b0 and j_b0 > st.jump0:
            return st.jump0 + (j_b0 - st.jump0) * (a - lo) / (a_b0 - lo)
        a1, j1 = min(breaks, key=lambda b: abs(b[0] - a))
        return max(j1 + self.k * (a - a1), st.jump0)

    def _probe(self, lo: float, st: "PulsePositioner") -> float:
        """Up from the failed excess ``lo`` by ``step_up``, doubled per failure in a row."""
        return lo + st.step_up * 2.0 ** min(max(self.fails - 1, 0), 5)

    def learn(self, y: float, a: float, jump: float, moved: bool) -> None:
        """Record a pulse of excess ``a`` (V) fired at ``y`` (mm) that moved the piston by
        ``jump`` along the pulse (mm).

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
        lo, _ = self._local(y)
        if moved and a - lo <= 2.0 * RESOLVED:  # a breakaway just above a failure: the threshold
            self.jump_thr = max(jump, 0.0)
        self.fails = 0 if moved else self.fails + 1
        # the newest pulse wins over older local ones it contradicts (a breakaway at or
        # below a failed excess, a failure at or above a breaking one)
        self.obs = [o for o in self.obs if abs(o[0] - y) > LOCAL_MM or o[3] == moved
                    or (o[1] < a if moved else o[1] > a)]
        self.obs.append((y, a, max(jump, 0.0), moved))
        del self.obs[:-MEMORY]


def _finite_or_zero(x: float) -> float:
    return x if math.isfinite(x) else 0.0


class PulseState:
    """Run-time state of the pulse stage for one controller: the phase, the learnt jump
    maps (one per direction) and the pulse in flight.

    ``stopped`` says why the stage holds at the current setpoint (for diagnosis, e.g.
    ``benchmarks/precision.py --plateaus``): ``"tolerance"``, ``"max_pulses"``,
    ``"max_worse"`` (the stopping rule's count), ``"stroke"`` (the pulse would reach a
    stroke limit) or ``"no closer landing"`` (the stopping rule: no pulse is expected to
    land closer); None while it pulses or before it took over.

    Parameters
    ----------
    settings : PulsePositioner
        The settings.
    tolerance : float
        Stop pulsing within this error (mm).
    y_min, y_max : float
        Stroke limits (mm).
    du : float, optional
        The smaller magnitude of the controller's slew limits (V per sample). Default none.
    """

    def __init__(self, settings: PulsePositioner, tolerance: float, y_min: float, y_max: float,
                 du: float = math.inf) -> None:
        self.settings = settings
        self.tolerance = tolerance
        self.y_min, self.y_max = y_min, y_max
        self.du = du
        self.maps = {1.0: JumpMap(settings.slope0, settings.preload),
                     -1.0: JumpMap(settings.slope0, settings.preload)}
        self.engaged = False
        self.setpoint = math.nan
        self.pulses = 0          # pulses fired since engaged
        self.worse = 0           # unplanned breakaways since engaged that ended farther away
        self.total_pulses = 0
        self.misses: list[float] = []   # |jump − expected| of the last breakaways planned from a local map
        self.stopped: str | None = None   # why the stage holds, None while it pulses
        self._idle()

    def _idle(self) -> None:
        self.phase, self.count, self.rest_count = "settle", 0, 0
        # (direction, excess, y at start, |error| at start, expected jump, planned overshoot?,
        #  planned from a local map?)
        self.in_flight: tuple[float, float, float, float, float, bool, bool] | None = None

    def _engage(self, y: float, w: float, at_rest: bool) -> bool:
        """Take over, keep or hand back; True while the stage drives the command."""
        e = abs(w - y)
        if self.engaged and (w != self.setpoint or e > 1.5 * self.settings.capture):
            self.engaged = False
        elif not self.engaged and at_rest and e <= self.settings.capture:
            self.engaged, self.setpoint, self.pulses, self.worse, self.stopped = True, w, 0, 0, None
            for jm in self.maps.values():
                jm.fails = 0
            self._idle()
        return self.engaged

    def wanted_jump(self, e: float, y: float) -> tuple[float, float]:
        """The direction and size of the next jump for the error ``e`` at ``y`` (mm).

        Towards the setpoint, by ``|e|``; but when the threshold on that side is found and
        its jump exceeds ``|e|`` by more than the tolerance, the pulse cannot land there:
        it is aimed past the setpoint by the other side's smallest jump, from where that
        side's threshold pulse lands (an overshoot on purpose, instead of a ping-pong of
        threshold pulses). Under the stopping rule a side without a jump seen near ``y``
        uses the threshold jump its search found elsewhere (:attr:`JumpMap.jump_thr`), then
        the other side's smallest jump seen near ``y``; an other side with neither uses its
        smallest jump seen anywhere; and the crossing fires only when ``|e|`` exceeds
        ``cross_precision`` times :attr:`precision` (module docstring).

        Parameters
        ----------
        e : float
            Error ``w − y`` (mm).
        y : float
            Position (mm).
        """
        s = 1.0 if e > 0.0 else -1.0
        d, j_min = abs(e), self.maps[s].least_seen(y)
        other = self.maps[-s].least_seen(y)
        st = self.settings
        if st.stop_rule:
            # a cold local map: the threshold jump found elsewhere along the stroke stands in,
            # then the other side's jump here (this side) or its jump seen anywhere (the other)
            j_min = j_min or _finite_or_zero(self.maps[s].jump_thr) or other
            other = other or _finite_or_zero(self.maps[-s].jump_thr) or self.maps[-s].least_anywhere()
        if 0.0 < other <= 0.25 * st.capture and d < j_min - self.tolerance:
            if st.stop_rule and d <= st.cross_precision * self.precision:
                return s, d     # two legs that miss by about the precision: not expected closer
            return s, d + other
        return s, d

    @property
    def precision(self) -> float:
        """The landing precision the stage has shown (mm): the median miss ``|jump −
        expected|`` of its last :data:`PRECISION_MEMORY` breakaways planned from a local map,
        0 until there are two."""
        last = sorted(self.misses[-PRECISION_MEMORY:])
        return last[len(last) // 2] if len(last) >= 2 else 0.0

    def target(self, y: float, w: float, moving: float, widths: Callable[[float], tuple[float, float]]) -> float | None:
        """The target offset from neutral for this sample (V), or None when the controller
        drives (outside the capture band, or moving before the stage took over).

        Parameters
        ----------
        y : float
            Measured position (mm).
        w : float
            Setpoint (mm).
        moving : float
            Direction of motion since the last sample (``±1``) or 0 at rest.
        widths : callable
            ``y -> (below, above)``: the band's half-widths at a position (V).
        """
        if not self._engage(y, w, not moving):
            return None
        st = self.settings
        if self.phase == "settle":
            return self._settle(y, w, moving)
        s, a = self.in_flight[:2]  # type: ignore[index]
        wb = widths(y)[0 if s < 0 else 1]
        self.count += 1
        jm = self.maps[s]
        if self.phase == "preload":
            if moving:      # the preload itself broke away: the band is narrower here
                jm.preload = max(jm.preload - 0.05, 0.0)
                self.in_flight = None
                self.phase, self.count, self.rest_count = "settle", 0, 0
                return 0.0
            if self.count >= st.preload_samples:
                self.phase, self.count = "pulse", 0
            if st.stop_rule:    # a < 0 (the band is narrower here): the preload moves down with it
                level = max(jm.preload * wb + min(a, 0.0), 0.0)
                reach = level + self.du - wb       # the largest excess one sample can reach
                lo, _ = jm._local(self.in_flight[2])  # type: ignore[index]
                if a > reach and lo >= reach - RESOLVED:   # pulses failed at the cap: start higher
                    level = min(wb + a - self.du, PRELOAD_MAX * wb)
                return s * level
            return s * jm.preload * wb
        if self.phase == "pulse":
            if self.count >= st.width:
                self.phase, self.count = "brake", 0
            if st.stop_rule:
                return s * max(wb + a, 0.0)
            return s * max(wb + a, jm.preload * wb)    # a < 0: the band is narrower than estimated
        self.phase, self.count, self.rest_count = "settle", 0, 0   # brake: one sample
        return -s * st.brake * wb

    def _settle(self, y: float, w: float, moving: float) -> float:
        """Phase 1: neutral until at rest; then observe, and plan the next pulse."""
        st = self.settings
        self.rest_count = 0 if moving else self.rest_count + 1
        if self.rest_count < st.rest:
            return 0.0
        if self.in_flight is not None:
            self._observe(y, w)
        e = w - y
        self.stopped = ("tolerance" if abs(e) <= self.tolerance else "max_pulses" if self.pulses >= st.max_pulses
                        else "max_worse" if st.stop_rule and self.worse >= st.max_worse else None)
        if self.stopped:
            return 0.0
        s, d = self.wanted_jump(e, y)
        jm = self.maps[s]
        a = jm.plan(d, y, st)
        expected = jm.expect(a, y, st)
        room = (self.y_max - y) if s > 0 else (y - self.y_min)
        if 2.0 * expected > room:
            self.stopped = "stroke"
        elif st.stop_rule and not self.worth_firing(abs(e), d, expected):
            self.stopped = "no closer landing"
        if self.stopped:
            return 0.0
        self.in_flight = (s, a, y, abs(e), expected, d > abs(e), jm.is_local(y))
        self.phase, self.count = "preload", 0
        self.pulses += 1
        self.total_pulses += 1
        return 0.0

    def _observe(self, y: float, w: float) -> None:
        """The pulse in flight has ended: learn its jump and count an unplanned breakaway
        that ended farther from ``w``."""
        s, a, y0, e0, expected, overshoot, warm = self.in_flight  # type: ignore[misc]
        moved = abs(y - y0) > 2e-3
        jump = s * (y - y0)
        self.maps[s].learn(y0, a, jump, moved)
        self.in_flight = None
        if moved and warm:
            self.misses.append(abs(jump - expected))
            del self.misses[:-PRECISION_MEMORY]
        if moved and not overshoot and abs(w - y) > e0:
            self.worse += 1

    def worth_firing(self, e: float, d: float, expected: float) -> bool:
        """The stopping rule: fire only when the expected landing error is below the
        current error ``e`` by ``margin``.

        A pulse that cannot be expected to land closer than the piston already is would
        only trade one error for another (a ping-pong of jumps larger than the error), so
        the stage holds instead: the remaining error is then bounded by about the smallest
        jump the pulses can make. An overshoot on purpose (``d > e``) is judged by its
        plan: the other side's known pulse lands it. Weighting the landing by the observed
        spread of the map's predictions was measured and dropped (docs/precision.md): the
        early misses of a cold map are model error, not noise, and froze the stage.

        Parameters
        ----------
        e : float
            Current ``|error|`` (mm).
        d : float
            Planned jump (mm; ``> e`` for an overshoot on purpose).
        expected : float
            The jump the map expects from the planned excess (mm).
        """
        landing = abs(d - expected)
        return landing < e - self.settings.margin
