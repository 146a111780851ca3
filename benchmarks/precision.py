"""Precision positioning figures of docs/precision.md: SSE, hunting, reversals and
overshoot of the paper's DMC and the constrained DMC, plain, with the stick-slip
compensation (hold band) and with its pulse stage, over identification seeds, on the
default bench and on a heavier, stickier bench with a lower supply. The dead band is always
estimated (estimate_dead_band, same seed).

    PYTHONPATH=$PWD python benchmarks/precision.py [--seeds 10]
    PYTHONPATH=$PWD python benchmarks/precision.py --jump-map     # open-loop pulse jumps
    PYTHONPATH=$PWD python benchmarks/precision.py --plateaus     # where the constrained DMC's worst cases are
    PYTHONPATH=$PWD python benchmarks/precision.py --stalled      # the band with estimate_dead_band(unstick=False)
    PYTHONPATH=$PWD python benchmarks/precision.py --first-seed 10 --seeds 20   # held-out seeds 10-29
    PYTHONPATH=$PWD python benchmarks/precision.py --compensation   # which compensation meets the targets
    PYTHONPATH=$PWD python benchmarks/precision.py --pulse-shapes   # the smallest jump per pulse shape

``--jump-map`` measures, open loop from rest, the displacement of one pulse of the pulse
stage's shape (preload, one-sample pulse, one-sample brake, neutral) against the pulse's
excess over the estimated band's edge, at several positions, without and with the
constrained DMC's slew limit: the numbers the pulse stage's design rests on.

Targets: worst-plateau SSE <= 0.05 mm on the default bench and <= 0.2 mm on the heavy one, no
hunting above 0.05 mm; the pulse stage was tuned on seeds 0-9 (and its rules judged on the
development seeds 30-59, ``benchmarks/pulse_ablation.py``), so seeds 10-29 are held out.

``--compensation`` compares the compensation's configurations (issue 26: which should be the
default) on the paper DMC and the constrained DMC.

``--plateaus`` diagnoses the constrained DMC + comp. + pulse per plateau over the seeds:
SSE, pulses fired and how the pulse stage ended (``PulseState.stopped`` at the plateau's
end: within the tolerance, no pulse expected to land closer, max_worse, ...).
"""

from __future__ import annotations

import argparse
import warnings
from collections import Counter

import numpy as np

from identification import estimate_dead_band, identify_plant
from mpc import (BENCH_CONSTRAINTS, DMC, ConstrainedDMC, Constraints, OverrunWarning, PulsePositioner, StickSlipCompensation, paper_reference,
                 run_closed_loop)
from mpc.loop.metrics import plateau_segments
from mpc.report import Column, Table, number
from plant import HEAVY_BENCH as HEAVY, CylinderParams, PneumaticCylinder

TS = 0.01
BENCHES = (("default", CylinderParams()), ("heavy", HEAVY))
FAST_SLEW = Constraints(u_min=0.0, u_max=10.0, du_max=1.0, y_min=0.0, y_max=500.0)
#: The precision targets (issues 11, 26, 27): worst-plateau SSE per bench (mm), and hunting.
TARGETS = {"default": 0.05, "heavy": 0.2}
HUNTING_TARGET = 0.05


def wrapped(comp, controller):
    """``controller`` inside the compensation ``comp`` (None: as it is)."""
    return controller if comp is None else comp.wrap(controller)


def controllers(sr, db):
    hold = StickSlipCompensation(db, scale=1.0, pulse=None)
    pulse = StickSlipCompensation(db, scale=0.5, pulse=PulsePositioner())
    for name, comp in (("", None), (" + comp.", hold), (" + comp. + pulse", pulse)):
        yield "paper DMC" + name, wrapped(comp, DMC(sr, 20, 20, 80.0, u0=5.0, u_min=0.0, u_max=10.0))
    for name, comp in (("", None), (" + comp.", hold), (" + comp. + pulse", pulse)):
        yield "constrained DMC" + name, wrapped(comp, ConstrainedDMC(sr, 20, 20, 80.0, BENCH_CONSTRAINTS, u0=5.0))
    # the same with a faster slew limit: what the bench's 0.5 V per sample costs the pulse stage
    for name, comp in (("", None), (" + comp. + pulse", pulse)):
        yield ("constrained DMC, 1 V/sample" + name,
               wrapped(comp, ConstrainedDMC(sr, 20, 20, 80.0, FAST_SLEW, u0=5.0)))


def identified(prm: CylinderParams, seeds: int, unstick: bool, first: int):
    """``(seed, step response, dead band)`` for the seeds ``first, ..., first + seeds - 1``."""
    for seed in range(first, first + seeds):
        sr = identify_plant(PneumaticCylinder(prm), Ts=TS, seed=seed).step_response
        yield seed, sr, estimate_dead_band(PneumaticCylinder(prm), Ts=TS, seed=seed, unstick=unstick)


def summary_row(bench: str, name: str, metrics: list, bands: list) -> tuple:
    """One row of :data:`SUMMARY_COLUMNS`: ``metrics`` of the runs (one per seed) of one
    controller on one bench, ``bands`` their estimated dead bands."""
    sse = np.array([m.sse for m in metrics])
    hunt = np.array([m.hunting for m in metrics])
    rev = np.array([m.reversals for m in metrics])
    over = np.array([m.overshoot for m in metrics])
    lo, hi = np.array([b.lower for b in bands]), np.array([b.upper for b in bands])
    n = len(metrics)
    return (bench, name, np.median(sse), sse.max(), f"{int(np.sum(sse <= TARGETS[bench]))} / {n}",
            np.median(hunt), hunt.max(), f"{int(np.sum(hunt > HUNTING_TARGET))} / {n}",
            int(np.median(rev)), int(rev.max()), np.median(over), over.max(),
            max(m.du_violations for m in metrics),
            f"{lo.min():.3f}-{lo.max():.3f} / {hi.min():.3f}-{hi.max():.3f}")


_F3 = number(".3f")
SUMMARY_COLUMNS = [Column("bench"), Column("controller"), Column("SSE median mm", _F3), Column("SSE worst mm", _F3),
                   Column("seeds within target"), Column("hunting median mm", _F3), Column("hunting worst mm", _F3),
                   Column("seeds hunting > 0.05 mm"), Column("reversals median"), Column("reversals worst"),
                   Column("overshoot median mm", number(".1f")), Column("overshoot worst mm", number(".1f")),
                   Column("Δu viol. worst"), Column("estimated band lower / upper V")]


def summary_table(runs, unstick: bool, seeds: int, first: int) -> Table:
    """The summary over seeds of ``runs(sr, db) -> [(name, controller), ...]`` on both benches."""
    rows = []
    for bench_name, prm in BENCHES:
        metrics: dict[str, list] = {}
        bands = []
        for _, sr, db in identified(prm, seeds, unstick, first):
            bands.append(db)
            for name, ctl in runs(sr, db):
                m = run_closed_loop(ctl, PneumaticCylinder(prm, x0=0.1), paper_reference(), Ts=TS).metrics()
                metrics.setdefault(name, []).append(m)
        rows += [summary_row(bench_name, name, v, bands) for name, v in metrics.items()]
    return Table(SUMMARY_COLUMNS, rows)


def closed_loop_table(seeds: int, unstick: bool = True, first: int = 0) -> Table:
    return summary_table(controllers, unstick, seeds, first)


#: The compensations compared for issue 26 (which one should be the default).
COMPENSATIONS = (("StickSlipCompensation(band, scale=1.0, pulse=None)", dict(scale=1.0, pulse=None)),
                 ("StickSlipCompensation(band, scale=0.5, pulse=None)", dict(scale=0.5, pulse=None)),
                 ("StickSlipCompensation(band, scale=1.0, pulse=PulsePositioner())",
                  dict(scale=1.0, pulse=PulsePositioner())),
                 ("StickSlipCompensation(band, scale=0.75, pulse=PulsePositioner())",
                  dict(scale=0.75, pulse=PulsePositioner())),
                 ("StickSlipCompensation(band) (the default: scale=0.5, pulse=PulsePositioner())", {}))


def compensated(sr, db):
    """The paper DMC and the constrained DMC with each of :data:`COMPENSATIONS`."""
    for label, kwargs in COMPENSATIONS:
        comp = StickSlipCompensation(db, **kwargs)
        yield "paper DMC + " + label, wrapped(comp, DMC(sr, 20, 20, 80.0, u0=5.0, u_min=0.0, u_max=10.0))
        yield ("constrained DMC + " + label,
               wrapped(comp, ConstrainedDMC(sr, 20, 20, 80.0, BENCH_CONSTRAINTS, u0=5.0)))


def compensation_table(seeds: int, unstick: bool = True, first: int = 0) -> Table:
    return summary_table(compensated, unstick, seeds, first)


class _Recorder:
    """A controller wrapper that records the pulse stage's count and state after each step."""

    def __init__(self, ctl):
        self.ctl, self.log = ctl, []

    def step(self, y, w):
        u = self.ctl.step(y, w)
        fine = self.ctl._comp.fine     # the stage's run-time state (diagnosis only)
        self.log.append((fine.total_pulses, fine.stopped if fine.engaged else "not engaged"))
        return u


def plateau_table(seeds: int, unstick: bool = True, first: int = 0) -> Table:
    rows = []
    for bench_name, prm in BENCHES:
        per_level: dict[float, list] = {}
        for seed, sr, db in identified(prm, seeds, unstick, first):
            comp = StickSlipCompensation(db, scale=0.5, pulse=PulsePositioner())
            rec = _Recorder(wrapped(comp, ConstrainedDMC(sr, 20, 20, 80.0, BENCH_CONSTRAINTS, u0=5.0)))
            tr = run_closed_loop(rec, PneumaticCylinder(prm, x0=0.1), paper_reference(), Ts=TS)
            for a, b in plateau_segments(tr.w):
                sse = float(np.mean(np.abs(tr.w[b - 50:b] - tr.y[b - 50:b])))
                pulses = rec.log[b - 1][0] - (rec.log[a - 1][0] if a else 0)
                per_level.setdefault(float(tr.w[a]), []).append((sse, pulses, rec.log[b - 1][1] or "pulsing", seed))
        for level, v in per_level.items():
            sse = np.array([x[0] for x in v])
            ends = Counter(x[2] for x in v)
            rows.append((bench_name, level, np.median(sse), sse.max(), v[int(np.argmax(sse))][3],
                         int(np.sum(sse <= 0.05)), int(np.median([x[1] for x in v])),
                         ", ".join(f"{k} {n}" for k, n in ends.most_common()),
                         ", ".join(f"{x[3]}: {x[0]:.3f} ({x[2]})" for x in v if x[0] > 0.05) or "-"))
    f3 = number(".3f")
    cols = [Column("bench"), Column("plateau mm", number(".0f")), Column("SSE median mm", f3),
            Column("SSE worst mm", f3), Column("worst seed"), Column("seeds <= 0.05 mm"), Column("pulses median"),
            Column("how the stage ended (seeds)"), Column("seeds above 0.05 mm: SSE (end)")]
    return Table(cols, rows)


def pulse_jump(prm: CylinderParams, x0_mm: float, w: float, excess: float, du_max: float | None,
               st: PulsePositioner) -> float:
    """Displacement (mm) of one upward pulse of the stage's shape from rest at ``x0_mm``."""
    cyl = PneumaticCylinder(prm, x0=x0_mm / 1000.0)
    u = 5.0
    for _ in range(30):
        y0 = cyl.step(u, TS)
    targets = ([5.0 + st.preload * w] * st.preload_samples + [5.0 + max(w + excess, st.preload * w)] * st.width
               + [5.0 - st.brake * w] + [5.0] * 60)
    for target in targets:
        d = target - u
        if du_max is not None:
            d = min(max(d, -du_max), du_max)
        u += d
        y = cyl.step(u, TS)
    return y - y0


def jump_map_table() -> Table:
    st = PulsePositioner()
    prm = CylinderParams()
    db = estimate_dead_band(PneumaticCylinder(prm), Ts=TS, seed=0)
    offsets = (0.0, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2)
    rows = []
    for x0 in (100.0, 120.0, 250.0, 380.0, 400.0):
        w = db.at(x0)[1]
        for du_max in (None, BENCH_CONSTRAINTS.du_max):
            grid = np.arange(-0.2, 0.8, 0.0025)
            jumps = np.array([pulse_jump(prm, x0, w, e, du_max, st) for e in grid])
            moved = np.flatnonzero(jumps > 0.002)
            thr = grid[moved[0]] if moved.size else np.nan      # nan: no pulse in the grid breaks away
            at = [pulse_jump(prm, x0, w, thr + o, du_max, st) if moved.size else np.nan for o in offsets]
            rows.append((x0, w, "none" if du_max is None else f"{du_max} V", thr, *at))
    f3 = number(".3f")
    cols = ([Column("position mm", number(".0f")), Column("band half-width est. V", f3), Column("slew limit"),
             Column("threshold excess V", f3)]
            + [Column(f"jump at +{o * 1000:.0f} mV mm", f3) for o in offsets])
    return Table(cols, rows)


#: (preload, brake, preload samples) of the pulse shapes ``--pulse-shapes`` compares; the first
#: is the stage's default.
SHAPES = ((0.9, 0.7, 6), (0.95, 0.7, 6), (0.98, 0.7, 6), (0.9, 0.95, 6), (0.9, 0.7, 12))


def pulse_shape_table() -> Table:
    """The smallest jump of one pulse under the bench's slew limit for each of :data:`SHAPES`:
    the first excess on a 2.5 mV grid that breaks away, and the jump it makes, per bench and
    position (band from ``estimate_dead_band(seed=0)``)."""
    rows = []
    for bench_name, prm in BENCHES:
        db = estimate_dead_band(PneumaticCylinder(prm), Ts=TS, seed=0)
        for x0 in (150.0, 250.0, 400.0):
            w = db.at(x0)[1]
            for preload, brake, samples in SHAPES:
                st = PulsePositioner(preload=preload, brake=brake, preload_samples=samples)
                grid = np.arange(-0.2, 0.6, 0.0025)
                jumps = np.array([pulse_jump(prm, x0, w, e, BENCH_CONSTRAINTS.du_max, st) for e in grid])
                moved = np.flatnonzero(jumps > 0.002)
                first = moved[0] if moved.size else None
                rows.append((bench_name, x0, preload, brake, samples, grid[first] if moved.size else np.nan,
                             jumps[first] if moved.size else np.nan))
    f3 = number(".3f")
    cols = [Column("bench"), Column("position mm", number(".0f")), Column("preload"), Column("brake"),
            Column("preload samples"), Column("threshold excess V", number(".4f")), Column("smallest jump mm", f3)]
    return Table(cols, rows)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--jump-map", action="store_true", help="open-loop pulse jumps instead of the closed loops")
    ap.add_argument("--plateaus", action="store_true",
                    help="per-plateau diagnosis of the constrained DMC + comp. + pulse instead")
    ap.add_argument("--stalled", action="store_true",
                    help="estimate the dead band with estimate_dead_band(..., unstick=False) (closed loops, plateaus)")
    ap.add_argument("--first-seed", type=int, default=0,
                    help="first identification seed (default 0; --first-seed 10 --seeds 20: the held-out seeds)")
    ap.add_argument("--compensation", action="store_true",
                    help="the compensations of issue 26 (which should be the default) instead")
    ap.add_argument("--pulse-shapes", action="store_true",
                    help="the smallest jump of one pulse under the slew limit for several pulse shapes instead")
    args = ap.parse_args()
    warnings.filterwarnings("ignore", category=OverrunWarning)     # timing is not what is measured here
    unstick, first = not args.stalled, args.first_seed
    seeds = f"{first}-{first + args.seeds - 1}"
    note = "; dead band estimated with unstick=False" if args.stalled else ""
    if args.plateaus:
        print(f"constrained DMC + comp. + pulse (BENCH_CONSTRAINTS), seeds {seeds}, per plateau{note}")
        print(plateau_table(args.seeds, unstick, first).to_markdown())
        return
    if args.compensation:
        print(f"{args.seeds} identification seeds ({seeds}), paper reference, worst plateau per run, "
              f"compensation configurations{note}")
        print(compensation_table(args.seeds, unstick, first).to_markdown())
        return
    if args.pulse_shapes:
        print(f"one upward pulse from rest under the bench's slew limit ({BENCH_CONSTRAINTS.du_max} V per sample), "
              "band from estimate_dead_band(seed=0), threshold on a 2.5 mV grid; the first shape is the default")
        print(pulse_shape_table().to_markdown())
        return
    if args.jump_map:
        print("one pulse of the stage's shape (PulsePositioner defaults), upwards, from rest; band from "
              "estimate_dead_band(seed=0); threshold on a 2.5 mV grid")
        print(jump_map_table().to_markdown())
        return
    print(f"{args.seeds} identification seeds ({seeds}), paper reference, worst plateau per run{note}")
    print(closed_loop_table(args.seeds, unstick, first).to_markdown())


if __name__ == "__main__":
    main()
