"""Refresh the README's results from a real run of the main job.

Runs ``pneumatic-mpc demo`` into a temporary folder, copies a few of its figures into
``docs/figures/`` (re-encoded as 64-colour palette PNGs to keep the repository small) and
replaces the tables between the ``<!-- results-table -->`` and ``<!-- limits-table -->``
markers in README.md with those of the run's ``summary.md``. Usage: ``python docs/make_figures.py``.
"""

from __future__ import annotations

import re
import sys
import tempfile
from pathlib import Path

from PIL import Image

from mpc.cli import main

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ("comparison.png", "tracking_error.png", "limits.png", "identification_validation.png", "step_response.png")


def refresh() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "report"
        code = main(["demo", "--out", str(out), "--quiet", "--no-bench-plot"])
        if code != 0:
            return code
        dest = ROOT / "docs" / "figures"
        dest.mkdir(parents=True, exist_ok=True)
        for name in FIGURES:
            img = Image.open(out / name).convert("RGB").quantize(colors=64, method=Image.Quantize.MEDIANCUT)
            img.save(dest / name, optimize=True)
        summary = (out / "summary.md").read_text(encoding="utf-8")
    readme = ROOT / "README.md"
    text = readme.read_text(encoding="utf-8")
    for marker, section in (("results-table", "## Closed loop"), ("limits-table", "## Where limits matter")):
        body = summary.split(section, 1)[1].split("\n## ", 1)[0]
        table = "\n".join(line for line in body.splitlines() if line.startswith("|"))
        text = re.sub(rf"(<!-- {marker} -->\n).*?(\n<!-- /{marker} -->)",
                      lambda m: m.group(1) + table + m.group(2), text, flags=re.S)
    readme.write_text(text, encoding="utf-8")
    total = sum((dest / n).stat().st_size for n in FIGURES)
    print(f"docs/figures: {len(FIGURES)} files, {total / 1024:.0f} KB; README table updated")
    return 0


if __name__ == "__main__":
    sys.exit(refresh())
