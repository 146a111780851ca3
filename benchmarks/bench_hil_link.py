"""What the UDP link costs: the same controller over the link and in process, five fault seeds.

For the constrained DMC (identified at Ts = 10 ms, seed 0), the compiled constrained DMC
(its generated C; skipped without gcc) and the NMPC on its EKF (CasADi's JIT when gcc is
found), on the paper's reference scaled to ``--duration`` seconds: one run without faults
and one per fault seed (``--seeds``) with the standard faults (10 % loss and 3 ms jitter
both ways, 1 % NaN measurements). Each run's figures are the bench's truth against the same
controller in process (:mod:`mpc.experiments.hil_cost`): the IAE ratio, the differences of
SSE and overshoot, the deadline misses, the largest distance between the trajectories.

``--links udp`` runs the real link on loopback in real time (the bench in a child process);
``--links virtual`` the same bench session and fault decisions in virtual time
(deterministic; no deadline figures). ``--copies 1 2`` compares sending every datagram once
and twice. ``--write-docs`` puts the tables between the markers of ``docs/hil.md`` for that set of links.

Run (quiet machine; about 3 min per controller on the real link):
``PYTHONPATH=. python benchmarks/bench_hil_link.py --write-docs`` (real link, copies 2) and
``PYTHONPATH=. python benchmarks/bench_hil_link.py --links virtual --copies 1 2 --write-docs``
(deterministic, seconds; the NMPC builds first). ``--offsets-ms 0 5`` compares the bench's
actuation offsets (:mod:`link.udp.session`; each DMC's model knows its offset) and judges
each run against the in-process loop without offset and with the same offset.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
from pathlib import Path

from identification import identify_plant
from mpc import paper_reference
from mpc.codegen import CompiledController, generate
from mpc.codegen.build import compiler_missing
from mpc.experiments.hil import make_controller
from link.udp.valve import DEFAULT_MISSING, MISSING_POLICIES
from mpc.experiments.hil_cost import link_cost, runs_table, summary_table
from plant import CylinderParams, PneumaticCylinder

DOCS = Path(__file__).resolve().parents[1] / "docs" / "hil.md"


def _markers(links: list[str], block: str | None = None) -> tuple[str, str]:
    """The block of ``docs/hil.md`` a run over ``links`` fills (one per set of links, or the
    one named ``block``)."""
    name = block or "+".join(links)
    how = f"--links {' '.join(links)}" + (f" --block {block}" if block else "")
    return (f"<!-- link-cost {name}: begin (benchmarks/bench_hil_link.py {how} --write-docs) -->",
            f"<!-- link-cost {name}: end -->")


def _controllers(names: list[str], folder: Path) -> dict:
    """Name -> ``(offset) -> controller`` whose model knows the bench's actuation offset."""
    sr = identify_plant(PneumaticCylinder(CylinderParams(), x0=0.25), Ts=0.01, seed=0).step_response
    jit = compiler_missing() is None
    out = {}
    libraries: dict[float, Path] = {}

    def compiled(offset: float) -> CompiledController:
        if offset not in libraries:
            libraries[offset] = generate(make_controller("cdmc", sr, actuation_offset=offset),
                                         folder / f"cdmc_{round(offset * 1e6)}us")
        return CompiledController(libraries[offset])

    for name in names:
        if name == "cdmc":
            out["constrained DMC"] = lambda D: make_controller("cdmc", sr, actuation_offset=D)
        elif name == "compiled":
            if compiler_missing() is not None:
                print(f"compiled: skipped ({compiler_missing()})", file=sys.stderr)
                continue
            out["compiled constrained DMC"] = compiled
        elif name == "nmpc":
            out["NMPC (EKF)"] = lambda D: make_controller("nmpc", jit=jit, actuation_offset=D)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controllers", nargs="+", default=["cdmc", "compiled", "nmpc"],
                    choices=["cdmc", "compiled", "nmpc"])
    ap.add_argument("--links", nargs="+", default=["udp"], choices=["udp", "virtual"])
    ap.add_argument("--copies", nargs="+", type=int, default=[2])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    ap.add_argument("--duration", type=float, default=15.0)
    ap.add_argument("--offsets-ms", nargs="+", type=float, default=[0.0],
                    help="the bench's actuation offsets D (ms; 0: a command acts at its arrival)")
    ap.add_argument("--faults", nargs="+", default=["standard", "none"], choices=["standard", "none"])
    ap.add_argument("--compute-ms", type=float, default=0.0,
                    help="virtual link: the controller's computing time per command in virtual time (ms)")
    ap.add_argument("--missing", choices=MISSING_POLICIES, default=DEFAULT_MISSING,
                    help="the bench valve's rule for a sample without a command by k·Ts + D "
                         "(link.udp.valve.CommandRule)")
    ap.add_argument("--block", default=None, help="the docs block to fill (default: the links' own)")
    ap.add_argument("--runs", action="store_true", help="also print every run")
    ap.add_argument("--write-docs", action="store_true", help=f"write the tables into {DOCS.name}")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench_hil_") as tmp:
        ctls = _controllers(args.controllers, Path(tmp))
        rows = link_cost(ctls, paper_reference(plateau=args.duration / 6), args.duration, seeds=args.seeds,
                         links=args.links, copies=args.copies, offsets=[D / 1e3 for D in args.offsets_ms],
                         faults=args.faults, compute=args.compute_ms / 1e3, missing=args.missing,
                         progress=lambda r: print(f"  {r.controller} {r.link} {r.faults} copies={r.copies} "
                                                  f"D={r.offset * 1e3:g} ms seed={r.seed}: IAE x{r.iae_ratio:.3f} "
                                                  f"(same offset x{r.iae_ratio_same:.3f})", file=sys.stderr))
    summary = summary_table(rows).to_markdown()
    print(summary)
    every = runs_table(rows).to_markdown()
    if args.runs:
        print("\n" + every)
    if args.write_docs:
        cmd = " ".join(["PYTHONPATH=. python benchmarks/bench_hil_link.py", *(argv or sys.argv[1:])])
        begin, end = _markers(args.links, args.block)
        load = f", load average {os.getloadavg()[0]:.1f} at the end" if "udp" in args.links else ""
        block = (f"{begin}\n`{cmd}`, {args.duration:g} s runs, the valve's rule `missing=\"{args.missing}\"`{load}:"
                 f"\n\n{summary}\n\nEvery run:\n\n{every}\n{end}")
        text = DOCS.read_text(encoding="utf-8")
        pattern = re.compile(re.escape(begin) + ".*?" + re.escape(end), re.S)
        if not pattern.search(text):
            raise SystemExit(f"{DOCS} has no {begin} ... {end} block")
        DOCS.write_text(pattern.sub(lambda _: block, text), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
