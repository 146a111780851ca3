"""Issue 27, third pass: the free policy's (paper DMC's) remaining hunting on the heavy bench,
and the rules measured against it on the development seeds (identification seeds 30-59:
neither the tuning seeds 0-9 nor the held-out 10-29). docs/pulse.md, "Chains of crossings"
keeps the table and the decisions (``docs/make_pulse.py``).

The mechanism, traced with ``benchmarks/pulse_trace.py --bench heavy --controller paper`` on the
development seeds that hunt: the stage's own pulses. A crossing on purpose aims past the
setpoint by the other side's smallest jump seen; when it lands short of that, the error left is
again below the smallest jump towards the setpoint and the next pulse is another crossing. The
chain ends when a landing can be closed directly; on the heavy bench, where the threshold
searches of cold maps cost several cycles first, its last legs land in the settle window.
Variants (each changes the free policy only; the paper DMC runs it):

* the stage as it is;
* no crossing right after a crossing that broke away: the stage holds instead
  (:class:`NoChainState`);
* the same only once the landing precision shown exceeds the tolerance, when a landing within
  the tolerance cannot be expected (:class:`ChainWhenImpreciseState`);
* a crossing aimed past the setpoint by the other side's smallest jump plus the landing
  precision shown, so that a short landing still leaves the other side's pulse direct
  (:class:`AimPastState`);
* a cold side's threshold search started just above the other side's failures at the position
  (the friction is the same both ways; :class:`OtherSideFloor`).

``--start`` measures, for the paper DMC and the constrained DMC at 1 V per sample (which runs
the same free policy), a cold position's threshold search started ``step_up`` below the smallest
excess that broke away anywhere, in either direction (:class:`BreakawayStart`), against the
stage as it is.

    PYTHONPATH=$PWD python benchmarks/pulse_chains.py                 # seeds 30-59
    PYTHONPATH=$PWD python benchmarks/pulse_chains.py --first-seed 0 --seeds 10 --jobs 2
    PYTHONPATH=$PWD python benchmarks/pulse_chains.py --start --jobs 2   # the cold start
"""

from __future__ import annotations

import argparse
import math
import warnings
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

from mpc import DMC, ConstrainedDMC, OverrunWarning, PulsePositioner, StickSlipCompensation, paper_reference, run_closed_loop
from mpc.friction.pulse import FreePolicy, PulseState
from mpc.friction.pulse.constants import REST_MM
from mpc.report import Table
from plant import PneumaticCylinder
from precision import BENCHES, FAST_SLEW, SUMMARY_COLUMNS, TS, identified, summary_row


class NoChainState(PulseState):
    """The free policy holds instead of crossing right after a crossing that broke away."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.after_crossing = False

    def _engage(self, y, w, at_rest):
        was = self.engaged
        engaged = super()._engage(y, w, at_rest)
        if engaged and not was:
            self.after_crossing = False
        return engaged

    def observe(self, y, w):
        p = self.in_flight
        if p is not None and abs(y - p.start) > self.rest_mm:
            self.after_crossing = p.crossing
        super().observe(y, w)

    def refuses_chain(self) -> bool:
        """Whether a crossing is refused now (right after one)."""
        return self.after_crossing

    def aim(self, e, y):
        s, d, blocked = super().aim(e, y)
        if d > abs(e) and type(self.policy) is FreePolicy and self.refuses_chain():
            return s, abs(e), True
        return s, d, blocked


class ChainWhenImpreciseState(NoChainState):
    """:class:`NoChainState` only while the landing precision shown exceeds the tolerance."""

    def refuses_chain(self) -> bool:
        return self.after_crossing and self.precision > self.tolerance


class AimPastState(PulseState):
    """The free policy's crossing aims past the setpoint by the other side's smallest jump plus
    the landing precision shown."""

    def aim(self, e, y):
        s, d, blocked = super().aim(e, y)
        if d > abs(e) and type(self.policy) is FreePolicy:
            d += self.precision
        return s, d, blocked


class OtherSideFloor(FreePolicy):
    """A side without a breakaway or a failure near the position starts its threshold search
    ``step_up`` above the other side's largest failure there (when it has one)."""

    maps: dict = {}

    def plan(self, jm, d, y):
        st = self.settings
        view = jm.local(y)
        other = next((m for m in self.maps.values() if m is not jm), None)
        if other is not None and not view.warm and not view.bracketed and other.local(y).bracketed:
            a = max(st.threshold0, other.local(y).lo + st.step_up) + max(d - st.jump0, 0.0) / jm.k
            return min(max(a, -st.max_excess), st.max_excess)
        return super().plan(jm, d, y)


class OtherSideFloorState(PulseState):
    """:class:`OtherSideFloor` in place of the free policy (it reads both maps)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        if type(self.policy) is FreePolicy:
            self.policy = OtherSideFloor(self.settings, self.du)
            self.policy.maps = self.maps


class BreakawayStart(FreePolicy):
    """A cold position without failures near it starts its threshold search ``step_up`` below
    the smallest excess that broke away anywhere, in either direction (at least
    ``threshold0``)."""

    maps: dict = {}

    def plan(self, jm, d, y):
        st = self.settings
        view = jm.local(y)
        broke = [o.excess for m in self.maps.values() for o in m.obs if o.moved]
        if not view.warm and not view.bracketed and broke:
            a = max(st.threshold0, min(broke) - st.step_up) + max(d - st.jump0, 0.0) / jm.k
            return min(max(a, -st.max_excess), st.max_excess)
        return super().plan(jm, d, y)


class BreakawayStartState(PulseState):
    """:class:`BreakawayStart` in place of the free policy (it reads both maps)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        if type(self.policy) is FreePolicy:
            self.policy = BreakawayStart(self.settings, self.du)
            self.policy.maps = self.maps


def positioner(state: type[PulseState]) -> PulsePositioner:
    """The default settings with ``state`` as the run-time state."""

    @dataclass(frozen=True)
    class Variant(PulsePositioner):
        def new_state(self, tolerance, y_min=-math.inf, y_max=math.inf, du=math.inf, w=0.0, rest_mm=REST_MM):
            tol = self.tolerance if self.tolerance is not None else tolerance
            return state(self.resolved(du, w), tol, y_min, y_max, du, rest_mm)

    return Variant()


#: name -> the pulse settings of the paper DMC (the free policy)
VARIANTS = {
    "the stage as it is": PulsePositioner(),
    "no crossing right after a crossing (hold)": positioner(NoChainState),
    "no crossing right after a crossing while the precision shown exceeds the tolerance":
        positioner(ChainWhenImpreciseState),
    "crossing aimed past by the other side's jump + the precision shown": positioner(AimPastState),
    "cold threshold search from the other side's failures": positioner(OtherSideFloorState),
}


#: name -> the pulse settings of ``--start``
START = {
    "the stage as it is": PulsePositioner(),
    "cold search below the smallest breakaway seen": positioner(BreakawayStartState),
}

#: controller name -> its constructor from the step response (both run the free policy)
CONTROLLERS = {
    "paper DMC": lambda sr: DMC(sr, 20, 20, 80.0, u0=5.0, u_min=0.0, u_max=10.0),
    "constrained DMC, 1 V/sample": lambda sr: ConstrainedDMC(sr, 20, 20, 80.0, FAST_SLEW, u0=5.0),
}


def one_seed(bench: str, seed: int, start: bool = False) -> tuple:
    """``(band, {name: metrics})`` of every variant on one bench and identification seed
    (``start``: the cold-start variants, on both free-policy controllers)."""
    warnings.filterwarnings("ignore", category=OverrunWarning)     # timing is not what is measured here
    prm = dict(BENCHES)[bench]
    _, sr, db = next(identified(prm, 1, True, seed))
    runs = ([(c, START) for c in CONTROLLERS] if start else [("paper DMC", VARIANTS)])
    out = {}
    for label, variants in runs:
        for name, pulse in variants.items():
            ctl = StickSlipCompensation(db, scale=0.5, pulse=pulse).wrap(CONTROLLERS[label](sr))
            out[f"{label}: {name}"] = run_closed_loop(ctl, PneumaticCylinder(prm, x0=0.1), paper_reference(),
                                                      Ts=TS).metrics()
    return db, out


def chains_table(seeds: int, first: int, jobs: int = 1, start: bool = False) -> Table:
    rows = []
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        for bench, _ in BENCHES:
            results = list(pool.map(one_seed, [bench] * seeds, range(first, first + seeds), [start] * seeds))
            bands = [db for db, _ in results]
            for name in results[0][1]:
                rows.append(summary_row(bench, name, [out[name] for _, out in results], bands)[:8])
    return Table(SUMMARY_COLUMNS[:8], rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=30)
    ap.add_argument("--first-seed", type=int, default=30)
    ap.add_argument("--jobs", type=int, default=1, help="processes (the figures do not depend on it)")
    ap.add_argument("--start", action="store_true", help="the cold start of the threshold search instead")
    args = ap.parse_args()
    what = "the cold start of the threshold search" if args.start else "the free policy's variants"
    print(f"chains of crossings: {what} (issue 27, third pass), identification seeds "
          f"{args.first_seed}-{args.first_seed + args.seeds - 1}, paper reference, worst plateau per run")
    print(chains_table(args.seeds, args.first_seed, args.jobs, args.start).to_markdown())


if __name__ == "__main__":
    main()
