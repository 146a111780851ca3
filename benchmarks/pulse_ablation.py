"""Each rule of the pulse stage turned off in turn: the figures that decide whether a rule stays.

The rules were chosen on identification seeds 0-9; a rule is judged on a development set outside
them and outside the held-out seeds 10-29 (default 30-59). Each variant is a subclass of the
policy with one method replaced by the free policy's (or a setting changed), run as the
constrained DMC + ``StickSlipCompensation(band, scale=0.5, pulse=...)`` (``BENCH_CONSTRAINTS``,
0.5 V per sample: the slew-limited policy) and, for the rule both policies share (the crossing
on purpose), the paper DMC too. docs/pulse.md keeps the tables (``docs/make_pulse.py``).

    PYTHONPATH=$PWD python benchmarks/pulse_ablation.py                      # seeds 30-59
    PYTHONPATH=$PWD python benchmarks/pulse_ablation.py --first-seed 0 --seeds 10   # the tuning seeds
"""

from __future__ import annotations

import argparse
import warnings

from mpc import (BENCH_CONSTRAINTS, DMC, ConstrainedDMC, OverrunWarning, PulsePositioner, StickSlipCompensation,
                 paper_reference, run_closed_loop)
from mpc.friction.pulse import FreePolicy, SlewLimitedPolicy
from mpc.report import Table
from plant import PneumaticCylinder
from precision import BENCHES, SUMMARY_COLUMNS, TS, identified, summary_row


class NoBracketPlan(SlewLimitedPolicy):
    below_smallest = FreePolicy.below_smallest


class NoBracketExpectation(SlewLimitedPolicy):
    expect_in_bracket = FreePolicy.expect_in_bracket


class NoColdSearchExpectation(SlewLimitedPolicy):
    cold_threshold = FreePolicy.cold_threshold


class WithJumpSeenAnywhere(SlewLimitedPolicy):
    """The dropped rule: the other side takes its smallest jump seen anywhere along the stroke."""

    def stand_ins(self, this, opposite, y, j_min, other):
        return j_min or other, other or opposite.least_anywhere()


class NoStandIns(SlewLimitedPolicy):
    stand_ins = FreePolicy.stand_ins


class NoPrecisionCheck(SlewLimitedPolicy):
    blocks_crossing = FreePolicy.blocks_crossing


class NoLoweredPreload(SlewLimitedPolicy):
    pulse_level = FreePolicy.pulse_level

    def lowered_preload(self, jm, wb, a):
        return jm.preload * wb


class NoRaisedPreload(SlewLimitedPolicy):
    def raised_preload(self, jm, wb, a, start, level):
        return level


class NoMaxWorse(SlewLimitedPolicy):
    gives_up = FreePolicy.gives_up


class NoStoppingRule(SlewLimitedPolicy):
    worth_firing = FreePolicy.worth_firing


class NoCrossingSlew(SlewLimitedPolicy):
    def blocks_crossing(self, d, precision):
        return True


class NoCrossingFree(FreePolicy):
    def blocks_crossing(self, d, precision):
        return True

    def holds_when_blocked(self):       # a refused crossing: the direct pulse, not a hold
        return False


#: name -> the pulse settings of the constrained DMC's variant
SLEW_VARIANTS = {
    "all rules (kept)": PulsePositioner(),
    "free policy under the slew limit (stop_rule=False)": PulsePositioner(stop_rule=False),
    "no slew priors (stop_rule=True: jump0, slope0 kept)": PulsePositioner(stop_rule=True),
    "no stopping rule (worth_firing)": PulsePositioner(policy=NoStoppingRule),
    "no max_worse": PulsePositioner(policy=NoMaxWorse),
    "no bracket interpolation in the plan": PulsePositioner(policy=NoBracketPlan),
    "no bracket interpolation in the expectation": PulsePositioner(policy=NoBracketExpectation),
    "no cold expectation from the search": PulsePositioner(policy=NoColdSearchExpectation),
    "no stand-in (the other side's jump seen here)": PulsePositioner(policy=NoStandIns),
    "with the other side's jump seen anywhere (dropped)": PulsePositioner(policy=WithJumpSeenAnywhere),
    "no precision check (cross_precision=0)": PulsePositioner(policy=NoPrecisionCheck),
    "cross_precision=0.5": PulsePositioner(cross_precision=0.5),
    "cross_precision=0.85": PulsePositioner(cross_precision=0.85),
    "cross_precision=1.0": PulsePositioner(cross_precision=1.0),
    "no lowered preload (negative excess)": PulsePositioner(policy=NoLoweredPreload),
    "no raised preload (slew cap)": PulsePositioner(policy=NoRaisedPreload),
    "no crossing on purpose": PulsePositioner(policy=NoCrossingSlew),
}

#: name -> the pulse settings of the paper DMC's variant (the free policy)
FREE_VARIANTS = {
    "all rules (kept)": PulsePositioner(),
    "no crossing on purpose": PulsePositioner(policy=NoCrossingFree),
}


def variants(sr, db):
    for name, pulse in SLEW_VARIANTS.items():
        comp = StickSlipCompensation(db, scale=0.5, pulse=pulse)
        yield "constrained DMC: " + name, comp.wrap(ConstrainedDMC(sr, 20, 20, 80.0, BENCH_CONSTRAINTS, u0=5.0))
    for name, pulse in FREE_VARIANTS.items():
        comp = StickSlipCompensation(db, scale=0.5, pulse=pulse)
        yield "paper DMC: " + name, comp.wrap(DMC(sr, 20, 20, 80.0, u0=5.0, u_min=0.0, u_max=10.0))


def ablation_table(seeds: int, first: int, make=None, columns: int = 10) -> Table:
    """Each bench's worst-plateau summary of every controller ``make(sr, band)`` yields (name,
    controller), on identification seeds ``first`` .. ``first + seeds - 1`` (default
    :func:`variants`), the first ``columns`` of :data:`SUMMARY_COLUMNS`."""
    make = variants if make is None else make
    rows = []
    for bench_name, prm in BENCHES:
        metrics: dict[str, list] = {}
        bands = []
        for _, sr, db in identified(prm, seeds, True, first):
            bands.append(db)
            for name, ctl in make(sr, db):
                m = run_closed_loop(ctl, PneumaticCylinder(prm, x0=0.1), paper_reference(), Ts=TS).metrics()
                metrics.setdefault(name, []).append(m)
        rows += [summary_row(bench_name, name, v, bands) for name, v in metrics.items()]
    return Table(SUMMARY_COLUMNS[:columns], [r[:columns] for r in rows])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=30)
    ap.add_argument("--first-seed", type=int, default=30)
    args = ap.parse_args()
    warnings.filterwarnings("ignore", category=OverrunWarning)     # timing is not what is measured here
    print(f"each rule of the pulse stage off in turn, identification seeds {args.first_seed}-"
          f"{args.first_seed + args.seeds - 1}, paper reference, worst plateau per run")
    print(ablation_table(args.seeds, args.first_seed).to_markdown())


if __name__ == "__main__":
    main()
