"""Pulse by pulse: what the pulse stage did on one run, for the diagnosis of a seed that misses
a precision target (docs/pulse.md, "Held-out diagnosis"). For each plateau that misses its
target (or every plateau with ``--all``): its SSE and hunting, when the stage took over, each
pulse (start error, direction, excess, expected and observed jump, crossing on purpose, planned
from a local map, the error it left) and how the stage ended.

    PYTHONPATH=$PWD python benchmarks/pulse_trace.py --bench default --seed 21 --controller constrained
    PYTHONPATH=$PWD python benchmarks/pulse_trace.py --bench heavy --seed 27 --controller paper --all

The run is the one of ``benchmarks/precision.py`` (paper reference, the dead band estimated
with the same seed, ``StickSlipCompensation(band, scale=0.5, pulse=PulsePositioner())``).
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

from identification import estimate_dead_band, identify_plant
from mpc import (BENCH_CONSTRAINTS, DMC, ConstrainedDMC, OverrunWarning, PulsePositioner, StickSlipCompensation,
                 paper_reference, run_closed_loop)
from mpc.loop.metrics import plateau_segments
from mpc.report import Column, Table, number
from plant import PneumaticCylinder
from precision import BENCHES, FAST_SLEW, HUNTING_TARGET, TARGETS, TS

#: The settle window of the metrics' SSE and hunting (their default 0.5 s), in samples.
SETTLE_WINDOW = int(round(0.5 / TS))

CONTROLLERS = {
    "paper": lambda sr: DMC(sr, 20, 20, 80.0, u0=5.0, u_min=0.0, u_max=10.0),
    "constrained": lambda sr: ConstrainedDMC(sr, 20, 20, 80.0, BENCH_CONSTRAINTS, u0=5.0),
    "constrained-1V": lambda sr: ConstrainedDMC(sr, 20, 20, 80.0, FAST_SLEW, u0=5.0),
}


class PulseLog:
    """A controller wrapper that logs the pulse stage's events after each step: take-over,
    hand-back, each pulse when it is observed (the stage's pulse in flight is replaced), and
    the stop reason when it changes. ``events`` holds ``(sample, kind, fields)``."""

    def __init__(self, ctl):
        self.ctl, self.events, self.k = ctl, [], 0
        self._engaged, self._pulse, self._stopped = False, None, None

    def __getattr__(self, name):       # everything else is the wrapped controller's
        return getattr(self.ctl, name)

    def step(self, y, w):
        u = self.ctl.step(y, w)
        fine = self.ctl._comp.fine     # the stage's run-time state (diagnosis only)
        if fine.engaged != self._engaged:
            self.events.append((self.k, "take-over" if fine.engaged else "hand-back", {"error": w - y}))
        p = self._pulse
        if p is not None and fine.in_flight is not p:
            self.events.append((self.k, "pulse", {
                "error": w - p.start, "dir": p.direction, "excess": p.excess,
                "expected": p.expected, "jump": p.direction * (y - p.start), "crossing": p.crossing,
                "warm": p.warm, "left": w - y}))
        if fine.stopped != self._stopped and fine.stopped is not None:
            self.events.append((self.k, "stop", {"reason": str(fine.stopped), "error": w - y}))
        self._engaged, self._pulse, self._stopped = fine.engaged, fine.in_flight, fine.stopped
        self.k += 1
        return u


def trace(bench: str, seed: int, controller: str):
    """``(trajectory, metrics, log)`` of one run."""
    prm = dict(BENCHES)[bench]
    sr = identify_plant(PneumaticCylinder(prm), Ts=TS, seed=seed).step_response
    db = estimate_dead_band(PneumaticCylinder(prm), Ts=TS, seed=seed)
    comp = StickSlipCompensation(db, scale=0.5, pulse=PulsePositioner())
    log = PulseLog(comp.wrap(CONTROLLERS[controller](sr)))
    tr = run_closed_loop(log, PneumaticCylinder(prm, x0=0.1), paper_reference(), Ts=TS)
    return tr, tr.metrics(), log


_F3 = number(".3f")
COLUMNS = [Column("sample in plateau"), Column("event"), Column("error before mm", _F3), Column("dir"),
           Column("excess V", number(".4f")), Column("expected mm", _F3), Column("jump mm", _F3),
           Column("crossing"), Column("local map"), Column("error after mm", _F3)]


def plateau_table(log: PulseLog, a: int, b: int) -> Table:
    rows = []
    for k, kind, f in log.events:
        if not a <= k < b:
            continue
        if kind == "pulse":
            rows.append((k - a, kind, f["error"], f"{f['dir']:+.0f}", f["excess"], f["expected"], f["jump"],
                         "yes" if f["crossing"] else "", "yes" if f["warm"] else "", f["left"]))
        else:
            rows.append((k - a, f"{kind} ({f['reason']})" if kind == "stop" else kind, f["error"],
                         "", np.nan, np.nan, np.nan, "", "", np.nan))
    return Table(COLUMNS, rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bench", choices=[b for b, _ in BENCHES], default="default")
    ap.add_argument("--seed", type=int, default=10)
    ap.add_argument("--controller", choices=sorted(CONTROLLERS), default="constrained")
    ap.add_argument("--all", action="store_true", help="every plateau, not only those that miss a target")
    args = ap.parse_args()
    warnings.filterwarnings("ignore", category=OverrunWarning)     # timing is not what is measured here
    tr, m, log = trace(args.bench, args.seed, args.controller)
    print(f"{args.bench} bench, identification seed {args.seed}, {args.controller} DMC + comp. + pulse: "
          f"SSE {m.sse:.3f} mm, hunting {m.hunting:.3f} mm")
    for (a, b), sse in zip(plateau_segments(tr.w), m.sse_per_plateau):
        window = tr.y[b - SETTLE_WINDOW:b]
        hunting = float(np.ptp(window))
        if not args.all and sse <= TARGETS[args.bench] and hunting <= HUNTING_TARGET:
            continue
        print(f"\nplateau {tr.w[a]:.0f} mm (samples {a}-{b}): SSE {sse:.3f} mm, hunting {hunting:.3f} mm\n")
        print(plateau_table(log, a, b).to_markdown())


if __name__ == "__main__":
    main()
