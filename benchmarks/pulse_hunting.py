"""Issue 27, second pass: the hunting of the pulse stage once near the target, and the changes
measured against it on a development set (identification seeds 30-49: neither the tuning seeds
0-9 nor the held-out 10-29). docs/pulse.md, "Hunting" keeps the table and the decisions
(``docs/make_pulse.py``).

The mechanism, traced with ``benchmarks/pulse_trace.py`` (``--controller paper`` and
``constrained-1V``, heavy bench): the free policy (no tight slew limit) had no precision check of
a crossing on purpose, so on the heavy bench, where its jumps are 0.2-1 mm and miss their aim
by about 0.1 mm, an error below the smallest jump seen was crossed again and again, and the
pulses were still landing in the settle window. Variants:

* the free policy before this pass (``cross_precision=0``: no precision check);
* the stage now: the free policy refuses a crossing the landing precision shown cannot beat
  (as the slew-limited policy does) and holds (``FreePolicy.holds_when_blocked``);
* a slope learnt only from two breakaways whose jumps bracket the wanted jump, never from a
  pair extrapolated beyond (:class:`BracketSlopeFree`, :class:`BracketSlopeSlew`): two
  breakaways close in excess gave a slope of 0.4 mm/V and a crossing planned with it jumped
  twice its aim;
* the precision check relative to the legs' size (:class:`RelativeCheckState`): the expected
  miss taken as the median relative miss shown times the first leg;
* without ``max_worse`` (the slew-limited policy's give-up after unplanned slips).

    PYTHONPATH=$PWD python benchmarks/pulse_hunting.py                 # seeds 30-49
    PYTHONPATH=$PWD python benchmarks/pulse_hunting.py --first-seed 0 --seeds 10 --jobs 2
"""

from __future__ import annotations

import argparse
import math
import warnings
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

from mpc import (BENCH_CONSTRAINTS, DMC, ConstrainedDMC, OverrunWarning, PulsePositioner, StickSlipCompensation,
                 paper_reference, run_closed_loop)
from mpc.friction.pulse import FreePolicy, PulseState, SlewLimitedPolicy
from mpc.friction.pulse.constants import CROSSING_REACH, PRECISION_MEMORY, RESOLVED, REST_MM
from mpc.report import Table
from plant import PneumaticCylinder
from precision import BENCHES, FAST_SLEW, SUMMARY_COLUMNS, TS, identified, summary_row
from pulse_ablation import NoMaxWorse


def bracket_slope(policy: FreePolicy, jm, view, d: float) -> float:
    """``FreePolicy._interpolate`` with the slope learnt only from a pair bracketing ``d``."""
    pair = sorted(view.breaks, key=lambda b: abs(b.jump - d))[:2]
    k = jm.k
    if (len(pair) == 2 and abs(pair[1].excess - pair[0].excess) > RESOLVED
            and min(b.jump for b in pair) <= d <= max(b.jump for b in pair)):
        k_loc = (pair[1].jump - pair[0].jump) / (pair[1].excess - pair[0].excess)
        if k_loc > 0.0:
            k = jm.k = min(max(k_loc, policy.settings.k_min), policy.settings.k_max)
    return pair[0].excess + (d - pair[0].jump) / k


class BracketSlopeFree(FreePolicy):
    _interpolate = bracket_slope


class BracketSlopeSlew(SlewLimitedPolicy):
    _interpolate = bracket_slope


class RelativeCheckState(PulseState):
    """A crossing refused when the median relative miss shown times its first leg is not below
    the error (the policy then holds or judges the direct pulse, as now)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.relative: list[float] = []

    def observe(self, y, w):
        p = self.in_flight
        if p is not None and abs(y - p.start) > self.rest_mm and p.warm and p.expected > 0.0:
            self.relative.append(abs(p.direction * (y - p.start) - p.expected) / p.expected)
            del self.relative[:-PRECISION_MEMORY]
        super().observe(y, w)

    def aim(self, e, y):
        s = 1.0 if e > 0.0 else -1.0
        d, j_min = abs(e), self.maps[s].least_seen(y)
        other = self.maps[-s].least_seen(y)
        j_min, other = self.policy.stand_ins(self.maps[s], self.maps[-s], y, j_min, other)
        if 0.0 < other <= CROSSING_REACH * self.settings.capture and d < j_min - self.tolerance:
            last = sorted(self.relative)
            rho = last[len(last) // 2] if len(last) >= 2 else 0.0
            return (s, d, True) if rho * (d + other) >= d else (s, d + other, False)
        return s, d, False


@dataclass(frozen=True)
class RelativeCheckPositioner(PulsePositioner):
    """The stage's settings with :class:`RelativeCheckState` as its run-time state."""

    def new_state(self, tolerance, y_min=-math.inf, y_max=math.inf, du=math.inf, w=0.0, rest_mm=REST_MM):
        tol = self.tolerance if self.tolerance is not None else tolerance
        return RelativeCheckState(self.resolved(du, w), tol, y_min, y_max, du, rest_mm)


#: name -> the pulse settings of the free policy's controllers (paper DMC, 1 V per sample)
FREE = {
    "before (no precision check, cross_precision=0)": PulsePositioner(cross_precision=0.0),
    "now: a refused crossing holds (kept)": PulsePositioner(),
    "now + slope only from a bracketing pair": PulsePositioner(policy=BracketSlopeFree),
    "relative precision check, refused crossing holds": RelativeCheckPositioner(),
}

#: name -> the pulse settings of the constrained DMC (BENCH_CONSTRAINTS: the slew-limited policy)
SLEW = {
    "the stage (unchanged by this pass)": PulsePositioner(),
    "slope only from a bracketing pair": PulsePositioner(policy=BracketSlopeSlew),
    "relative precision check": RelativeCheckPositioner(),
    "no max_worse": PulsePositioner(policy=NoMaxWorse),
}

CONTROLLERS = (
    ("paper DMC", FREE, lambda sr: DMC(sr, 20, 20, 80.0, u0=5.0, u_min=0.0, u_max=10.0)),
    ("constrained DMC, 1 V/sample", FREE, lambda sr: ConstrainedDMC(sr, 20, 20, 80.0, FAST_SLEW, u0=5.0)),
    ("constrained DMC", SLEW, lambda sr: ConstrainedDMC(sr, 20, 20, 80.0, BENCH_CONSTRAINTS, u0=5.0)),
)


def one_seed(bench: str, seed: int) -> tuple:
    """``(band, {name: metrics})`` of every variant on one bench and identification seed."""
    warnings.filterwarnings("ignore", category=OverrunWarning)     # timing is not what is measured here
    prm = dict(BENCHES)[bench]
    _, sr, db = next(identified(prm, 1, True, seed))
    out = {}
    for label, table, make in CONTROLLERS:
        for name, pulse in table.items():
            ctl = StickSlipCompensation(db, scale=0.5, pulse=pulse).wrap(make(sr))
            out[f"{label}: {name}"] = run_closed_loop(ctl, PneumaticCylinder(prm, x0=0.1), paper_reference(),
                                                      Ts=TS).metrics()
    return db, out


def hunting_table(seeds: int, first: int, jobs: int = 1) -> Table:
    rows = []
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        for bench, _ in BENCHES:
            results = list(pool.map(one_seed, [bench] * seeds, range(first, first + seeds)))
            bands = [db for db, _ in results]
            for name in results[0][1]:
                rows.append(summary_row(bench, name, [out[name] for _, out in results], bands)[:8])
    return Table(SUMMARY_COLUMNS[:8], rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=30)
    ap.add_argument("--jobs", type=int, default=1, help="processes (the figures do not depend on it)")
    args = ap.parse_args()
    print(f"hunting near the target: the pulse stage's variants (issue 27, second pass), identification seeds "
          f"{args.first_seed}-{args.first_seed + args.seeds - 1}, paper reference, worst plateau per run")
    print(hunting_table(args.seeds, args.first_seed, args.jobs).to_markdown())


if __name__ == "__main__":
    main()
