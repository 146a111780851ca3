"""Write the generated tables of docs/pulse.md: the ablation of the pulse stage's rules (the
development seeds 30-59 and the tuning seeds 0-9), the held-out seeds 10-29, the compensation
configurations of issue 26, and issue 27's candidate changes (development seeds 30-49), pulse
shapes and the second pass's hunting variants (development seeds 30-49), and the third pass's
variants of the free policy's crossings (development seeds 30-59). Each table is the output of one
benchmark command, written between its ``<!-- BEGIN name -->`` / ``<!-- END name -->`` marks
together with the command.

Run: ``PYTHONPATH=$PWD python docs/make_pulse.py [--only NAME ...]`` (about 10 minutes in all
on a loaded 2-core machine).
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "pulse.md"

#: name -> the benchmark command (script under benchmarks/, its arguments)
TABLES = {
    "ablation-dev": ("pulse_ablation.py", ["--first-seed", "30", "--seeds", "30"]),
    "ablation-tuning": ("pulse_ablation.py", ["--first-seed", "0", "--seeds", "10"]),
    "heldout": ("precision.py", ["--first-seed", "10", "--seeds", "20"]),
    "compensation": ("precision.py", ["--compensation", "--seeds", "10"]),
    "candidates": ("pulse_candidates.py", ["--first-seed", "30", "--seeds", "20"]),
    "shapes": ("precision.py", ["--pulse-shapes"]),
    "hunting": ("pulse_hunting.py", ["--first-seed", "30", "--seeds", "20", "--jobs", "2"]),
    "chains": ("pulse_chains.py", ["--first-seed", "30", "--seeds", "30", "--jobs", "2"]),
    "chains-start": ("pulse_chains.py", ["--start", "--first-seed", "30", "--seeds", "30", "--jobs", "2"]),
}


def splice(text: str, name: str, body: str) -> str:
    """``text`` with the block between the marks of ``name`` replaced by ``body``."""
    pattern = re.compile(rf"(<!-- BEGIN {name} -->\n).*?(<!-- END {name} -->)", re.S)
    if not pattern.search(text):
        raise KeyError(f"no <!-- BEGIN {name} --> ... <!-- END {name} --> block in {DOC}")
    return pattern.sub(lambda m: m.group(1) + body + m.group(2), text)


def run(script: str, args: list[str]) -> str:
    cmd = [sys.executable, str(ROOT / "benchmarks" / script), *args]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=ROOT).stdout
    shown = " ".join(["PYTHONPATH=$PWD python", f"benchmarks/{script}", *args])
    return f"`{shown}`\n\n{out.strip()}\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", choices=sorted(TABLES), help="regenerate these tables only")
    ap.add_argument("--from-files", metavar="DIR",
                    help="take each table from DIR/NAME.md (a run's saved output) instead of running it")
    args = ap.parse_args()
    text = DOC.read_text()
    for name, (script, script_args) in TABLES.items():
        if args.only and name not in args.only:
            continue
        if args.from_files:
            shown = " ".join(["PYTHONPATH=$PWD python", f"benchmarks/{script}", *script_args])
            body = f"`{shown}`\n\n{(Path(args.from_files) / f'{name}.md').read_text().strip()}\n"
        else:
            body = run(script, script_args)
        text = splice(text, name, body)
    DOC.write_text(text)


if __name__ == "__main__":
    main()
