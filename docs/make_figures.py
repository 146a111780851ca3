"""Refresh the README's results from real runs of the main job and of the trials.

Runs ``pneumatic-mpc demo`` and ``pneumatic-mpc trials`` into a temporary folder, copies a
few of the demo's figures into ``docs/figures/`` (re-encoded as 64-colour palette PNGs to keep
the repository small) and replaces the text between these README markers with the runs'
own output: ``results-table`` and ``limits-table`` (tables of the demo's ``summary.md``),
``identification`` (its identification bullets) and ``trials-verdict`` (the ranking verdict
of ``trials.md``). Usage: ``python docs/make_figures.py``.
"""

from __future__ import annotations

import re
import sys
import tempfile
from pathlib import Path

from PIL import Image

from mpc.cli import main

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ("comparison.png", "tracking_error.png", "limits.png", "identification_validation.png",
           "step_response.png")


def _section(text: str, heading: str) -> str:
    return text.split(heading, 1)[1].split("\n## ", 1)[0]


def _fill(text: str, marker: str, body: str) -> str:
    new, n = re.subn(rf"(<!-- {marker} -->\n).*?(\n[ ]*<!-- /{marker} -->)",
                     lambda m: m.group(1) + body.strip("\n") + m.group(2), text, flags=re.S)
    if n != 1:
        raise SystemExit(f"README.md: marker pair {marker!r} not found exactly once")
    return new


def refresh() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "report"
        code = main(["demo", "--out", str(out), "--quiet", "--no-bench-plot"])
        if code != 0:
            return code
        code = main(["trials", "--out", str(out / "trials"), "--quiet"])
        if code != 0:
            return code
        dest = ROOT / "docs" / "figures"
        dest.mkdir(parents=True, exist_ok=True)
        for name in FIGURES:
            img = Image.open(out / name).convert("RGB").quantize(colors=64, method=Image.Quantize.MEDIANCUT)
            img.save(dest / name, optimize=True)
        summary = (out / "summary.md").read_text(encoding="utf-8")
        trials = (out / "trials" / "trials.md").read_text(encoding="utf-8")
    readme = ROOT / "README.md"
    text = readme.read_text(encoding="utf-8")
    for marker, heading in (("results-table", "## Closed loop"), ("limits-table", "## Where limits matter")):
        body = _section(summary, heading)
        text = _fill(text, marker, "\n".join(line for line in body.splitlines() if line.startswith("|")))
    ident = _section(summary, "## Identification")
    text = _fill(text, "identification", "\n".join(line for line in ident.splitlines() if line.startswith("- ")))
    verdict = [line for line in trials.splitlines() if line.startswith(("Paper's", "Best here"))]
    text = _fill(text, "trials-verdict", "\n".join(f"  > {line}  " for line in verdict))
    readme.write_text(text, encoding="utf-8")
    total = sum((dest / n).stat().st_size for n in FIGURES)
    print(f"docs/figures: {len(FIGURES)} files, {total / 1024:.0f} KB; README results updated")
    return 0


if __name__ == "__main__":
    sys.exit(refresh())
