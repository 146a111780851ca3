"""Candidate changes of the pulse stage for issue 27 (its precision on held-out seeds), each
measured against the stage as it is on a development set (identification seeds 30-49: neither
the tuning seeds 0-9 nor the held-out 10-29). docs/pulse.md, "Held-out diagnosis", keeps the
table and the decisions (``docs/make_pulse.py``).

Each candidate answers a mechanism traced pulse by pulse (``benchmarks/pulse_trace.py``):

* under the tight slew limit (constrained DMC, ``BENCH_CONSTRAINTS``), a threshold search that
  stops because its doubled probe is expected to overshoot: the probe shrunk to the largest the
  stopping rule accepts (:class:`ProbeWithinRule`); a first large pulse that lands 0.07-0.17 mm
  short, below the smallest jump a pulse can make: the approach aimed short of the setpoint by
  twice the prior jump at the threshold, so the last pulse closes from the same side
  (:class:`AimShortState`); a pulse shaped nearer the breakaway (a higher preload);
* without it (paper DMC, constrained DMC at 1 V per sample), crossings on purpose that
  ping-pong into the settle window: the slew-limited policy's precision check for the free
  policy too (:class:`FreeWithPrecisionCheck`).

    PYTHONPATH=$PWD python benchmarks/pulse_candidates.py                 # seeds 30-49
    PYTHONPATH=$PWD python benchmarks/pulse_candidates.py --first-seed 0 --seeds 10
"""

from __future__ import annotations

import argparse
import math
import warnings
from dataclasses import dataclass

from mpc import BENCH_CONSTRAINTS, DMC, ConstrainedDMC, OverrunWarning, PulsePositioner, StickSlipCompensation
from mpc.friction.pulse import FreePolicy, PulseState, SlewLimitedPolicy
from mpc.friction.pulse.constants import ABOVE_FAILURE, REST_MM
from mpc.friction.pulse.policies import midpoint
from mpc.report import Table
from precision import FAST_SLEW
from pulse_ablation import ablation_table

#: Halvings of the bisection that shrinks a probe (far below the excess resolution).
BISECTIONS = 30

#: The short approach leaves this multiple of the prior jump at the threshold to the last pulse.
SHORT = 2.0


class ProbeWithinRule(SlewLimitedPolicy):
    """A direct pulse (wanted jump = error) that the stopping rule would refuse because its
    expected jump is too large is shrunk, above the largest failure, to the largest excess the
    rule accepts; a crossing is planned as before."""

    def plan(self, jm, d, y):
        a = super().plan(jm, d, y)
        expected = self.expect(jm, a, y)
        low = jm.local(y).lo + ABOVE_FAILURE
        if expected <= d or self.worth_firing(d, d, expected) or not low < a:
            return a
        if not self.worth_firing(d, d, self.expect(jm, low, y)):
            return a
        high = a
        for _ in range(BISECTIONS):
            mid = midpoint(low, high)
            low, high = (mid, high) if self.worth_firing(d, d, self.expect(jm, mid, y)) else (low, mid)
        return low


class AimShortState(PulseState):
    """A direct jump wanted above ``(SHORT + 1)·jump0`` is aimed ``SHORT·jump0`` short of the
    setpoint (and judged by the stopping rule against that aim), so that the error left stays
    above the smallest jump and the last pulse closes from the same side; crossings as before."""

    def wanted_jump(self, e, y):
        s, d = super().wanted_jump(e, y)
        floor = self.settings.jump0
        if d <= abs(e) and d > (SHORT + 1.0) * floor:
            d -= SHORT * floor
        return s, d


@dataclass(frozen=True)
class AimShortPositioner(PulsePositioner):
    """The stage's settings, with :class:`AimShortState` as its run-time state."""

    def new_state(self, tolerance, y_min=-math.inf, y_max=math.inf, du=math.inf, w=0.0, rest_mm=REST_MM):
        tol = self.tolerance if self.tolerance is not None else tolerance
        return AimShortState(self.resolved(du, w), tol, y_min, y_max, du, rest_mm)


class FreeWithPrecisionCheck(FreePolicy):
    """The free policy with the slew-limited policy's precision check of a crossing, a refused
    crossing replaced by the direct pulse (not a hold)."""

    holds_when_blocked = SlewLimitedPolicy.holds_when_blocked


#: name -> the pulse settings of the constrained DMC (BENCH_CONSTRAINTS: the slew-limited policy)
SLEW_CANDIDATES = {
    "the stage as it is": PulsePositioner(),
    "probe shrunk to the stopping rule's limit": PulsePositioner(policy=ProbeWithinRule),
    "approach aimed 2 x jump0 short": AimShortPositioner(),
    "both": AimShortPositioner(policy=ProbeWithinRule),
    "preload 0.95 (nearer the breakaway)": PulsePositioner(preload=0.95),
}

#: name -> the pulse settings of the free policy's controllers (paper DMC, 1 V per sample)
FREE_CANDIDATES = {
    "the stage as it is": PulsePositioner(),
    "precision check of a crossing": PulsePositioner(policy=FreeWithPrecisionCheck),
}


def candidates(sr, db):
    for name, pulse in SLEW_CANDIDATES.items():
        comp = StickSlipCompensation(db, scale=0.5, pulse=pulse)
        yield "constrained DMC: " + name, comp.wrap(ConstrainedDMC(sr, 20, 20, 80.0, BENCH_CONSTRAINTS, u0=5.0))
    for name, pulse in FREE_CANDIDATES.items():
        comp = StickSlipCompensation(db, scale=0.5, pulse=pulse)
        yield "paper DMC: " + name, comp.wrap(DMC(sr, 20, 20, 80.0, u0=5.0, u_min=0.0, u_max=10.0))
        yield "constrained DMC, 1 V/sample: " + name, comp.wrap(ConstrainedDMC(sr, 20, 20, 80.0, FAST_SLEW, u0=5.0))


def candidates_table(seeds: int, first: int) -> Table:
    return ablation_table(seeds, first, make=candidates, columns=8)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=30)
    args = ap.parse_args()
    warnings.filterwarnings("ignore", category=OverrunWarning)     # timing is not what is measured here
    print(f"candidate changes of the pulse stage (issue 27), identification seeds {args.first_seed}-"
          f"{args.first_seed + args.seeds - 1}, paper reference, worst plateau per run")
    print(candidates_table(args.seeds, args.first_seed).to_markdown())


if __name__ == "__main__":
    main()
