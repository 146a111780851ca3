"""The figures of docs/gantry.md: the gantry's speed against real time, the sag of its
shared supply, and its multivariable identification over seeds (both designs) against the
SISO pipeline on cylinders of the axes' moving masses.

Run: ``PYTHONPATH=$PWD /work/main/.venv/bin/python docs/make_gantry.py [--repeats 200]
[--seeds 10 11 12 13 14]`` (about a minute on an idle machine); writes docs/gantry.md.
"""

from __future__ import annotations

import argparse
import importlib.util
import platform
from pathlib import Path

import numpy as np

from identification import identify_multivariable, identify_plant
from identification.multivariable_experiment import excitation_records, run_multivariable_experiment
from mpc.report import Column, Table
from plant import CylinderParams, PneumaticCylinder, PneumaticGantry, SupplyParams

HERE = Path(__file__).resolve().parent
AXES = [CylinderParams(), CylinderParams(M=1.0)]


def _bench_module():
    spec = importlib.util.spec_from_file_location("bench_gantry", HERE.parent / "benchmarks" / "bench_gantry.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    return mod


def gantry(supply: SupplyParams = SupplyParams(), x0: object = 0.25) -> PneumaticGantry:
    """The issue's XY gantry: Y (1 kg) rides on X (2 kg)."""
    return PneumaticGantry(AXES, carried_by=[None, 0], supply=supply, x0=x0)


class _Recorder:
    """A gantry whose step also records the receiver pressure."""

    def __init__(self, g: PneumaticGantry) -> None:
        self.g, self.Ts, self.P = g, g.Ts, []

    def step(self, u):
        y = self.g.step(u)
        self.P.append(self.g.supply_pressure)
        return y


def sag_table(seed: int) -> Table:
    """Receiver pressure under a joint 6.5 V move, one axis's, and PRBS on both axes."""
    rows = []
    for S in (2e-6, SupplyParams().S_line, 8e-6):
        supply = SupplyParams(S_line=S)
        both = gantry(supply, 0.05).simulate(np.tile([6.5, 6.5], (60, 1))).receiver.min()
        one = gantry(supply, 0.05).simulate(np.tile([6.5, 5.0], (60, 1))).receiver.min()
        rec = _Recorder(gantry(supply))
        run_multivariable_experiment(rec, excitation_records("simultaneous", 3000, 2, 1.5, 20, seed)[0])
        P_c = supply.P_compressor
        rows.append((S * 1e6, 100 * (1 - both / P_c), 100 * (1 - one / P_c), 100 * (1 - np.mean(rec.P) / P_c),
                     100 * (1 - np.min(rec.P) / P_c)))
    return Table([Column("S_line mm²", ".0f"), Column("joint 6.5 V move: max sag %", ".1f"),
                  Column("X alone: max sag %", ".1f"), Column("PRBS on both: mean sag %", ".1f"),
                  Column("PRBS on both: max sag %", ".1f")], rows)


def identification_table(seeds: list[int]) -> tuple[Table, dict]:
    """Per design, over ``seeds``: diagonal final slopes, cross terms (mean, spread over seeds,
    mean LS std) and the worst validation fits per output."""
    rows, slopes = [], {}
    for design in ("simultaneous", "one_at_a_time"):
        res = [identify_multivariable(gantry(), seed=s, design=design) for s in seeds]
        h = np.array([r.step_response.increments[-1] for r in res])
        gN = np.array([r.step_response.g[-1] for r in res])
        std = np.array([r.g_std[-1] for r in res])
        fit = np.array([r.fit_percent for r in res])
        fit_inc = np.array([r.fit_increments for r in res])
        slopes[design] = h.mean(axis=0)
        for (i, j), name in {(0, 0): "X←uX", (1, 1): "Y←uY", (0, 1): "X←uY", (1, 0): "Y←uX"}.items():
            rows.append((design, name, h[:, i, j].mean(), gN[:, i, j].mean(), gN[:, i, j].std(ddof=1),
                         std[:, i, j].mean(), fit[:, i].min(), fit_inc[:, i].min()))
    cols = [Column("design"), Column("pair (output←input)"), Column("final slope h_N mm/V/sample", ".4f"),
            Column("g_N mm/V (mean)", ".2f"), Column("g_N spread over seeds", ".2f"), Column("g_N LS std (mean)", ".2f"),
            Column("worst fit of the output %", ".1f"), Column("worst increment fit %", ".1f")]
    return Table(cols, rows), slopes


def siso_table(seed: int, slopes: dict) -> Table:
    """The SISO pipeline on a cylinder of each axis's moving mass, against the gantry's diagonal."""
    rows = []
    for k, M in enumerate((3.0, 1.0)):
        h = identify_plant(PneumaticCylinder(CylinderParams(M=M)), Ts=0.01, seed=seed).step_response.steady_state_gain
        rows.append((f"axis {k} (moving mass {M:g} kg)", h, slopes["simultaneous"][k, k], slopes["one_at_a_time"][k, k]))
    return Table([Column("axis"), Column("SISO pipeline on one cylinder h_N", ".4f"),
                  Column("gantry, simultaneous", ".4f"), Column("gantry, one at a time", ".4f")], rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--seeds", type=int, nargs="+", default=[10, 11, 12, 13, 14])
    ap.add_argument("--note", default="", help="how the machine was loaded, written under the speed table")
    args = ap.parse_args()
    bench = _bench_module()
    speed = bench.speed_table(bench.measure(args.repeats))
    ident, slopes = identification_table(args.seeds)
    text = f"""# The pneumatic gantry (issue 28)

Generated by `docs/make_gantry.py` (`PYTHONPATH=$PWD /work/main/.venv/bin/python docs/make_gantry.py`);
do not edit by hand. Simulation only: no figure here comes from hardware.

`PneumaticGantry([CylinderParams(), CylinderParams(M=1.0)], carried_by=[None, 0], supply=SupplyParams())`:
X (2 kg) carries Y (1 kg), so X moves 3 kg; both valves of both axes fill from one 1 L receiver,
fed from the 0.7 MPa gauge compressor through a {SupplyParams().S_line * 1e6:.0f} mm² line.

## Speed against real time

1 s of bench time (100 samples of 10 ms, the moving profile of `benchmarks/bench_plant.py` on both
axes), {args.repeats} runs, `benchmarks/bench_gantry.py`; {platform.processor() or platform.machine()}.
{args.note}

{speed.to_markdown()}

## Sag of the shared supply

Receiver pressure below the compressor's, % (60 samples of a 6.5 V move from x = 50 mm; PRBS: the
identification experiment's 3000 samples, ±1.5 V, seed {args.seeds[0]}).

{sag_table(args.seeds[0]).to_markdown()}

## Multivariable identification

`identify_multivariable(gantry, seed=s, design=...)` (3000 samples per experiment, validation on
seed s + 1), seeds {args.seeds}. The FIR fit of the increments; g_N is the step response at
sample 100. "LS std" is the least-squares standard deviation (white residuals); the spread over
seeds is the independent check of it.

{ident.to_markdown()}

Reading the table: in the one-at-a-time design the axis that is not excited stays at rest
at neutral, where its valves draw nothing and the supply's sag cannot reach it, so its cross
terms come out exactly zero: the coupling of this bench is not a linear cross term but a
loss of gain when both axes move together (the receiver sags, the table above), which only
the simultaneous design sees (its diagonal slopes against the one-at-a-time ones). The
carried mass barely changes the slope: the axes are viscous-dominated, so their speed per
volt is set by B, not M.

The SISO pipeline (`identify_plant(PneumaticCylinder(CylinderParams(M=...)), seed={args.seeds[0]})`)
on a single cylinder of each axis's moving mass, against the gantry's diagonal slopes (mean over the seeds):

{siso_table(args.seeds[0], slopes).to_markdown()}
"""
    (HERE / "gantry.md").write_text(text, encoding="utf-8")
    print(text)


if __name__ == "__main__":
    main()
