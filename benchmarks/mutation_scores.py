"""Mutation scores per file from a finished ``mutmut run`` (its ``mutants/*.meta`` files).

Run from the repository root after ``mutmut run --max-children 2`` (docs/mutation.md):
``python benchmarks/mutation_scores.py`` prints the table of docs/mutation.md (killed,
survived, timeouts, not run, score = killed / (killed + survived)) and the surviving mutants'
names, one per line, for ``mutmut show``.
"""

from __future__ import annotations

import json
import sys
from collections import Counter
from pathlib import Path


def scores(root: Path) -> tuple[list[tuple[str, Counter]], list[str]]:
    """Per file the verdict counts, and the names of the survivors."""
    rows, survivors = [], []
    for meta in sorted((root / "mutants").rglob("*.meta")):
        codes = json.loads(meta.read_text()).get("exit_code_by_key", {})
        c: Counter = Counter()
        for name, code in codes.items():
            kind = ("not run" if code is None else "survived" if code == 0 else
                    "timeout" if code in (-24, 24, 36, 152, 255) else "killed")
            c[kind] += 1
            if code == 0:
                survivors.append(name)
        rows.append((str(meta.relative_to(root / "mutants")).removesuffix(".meta"), c))
    return rows, sorted(survivors)


def main() -> None:
    rows, survivors = scores(Path.cwd())
    if not rows:
        sys.exit("no mutants/*.meta here: run mutmut first (docs/mutation.md)")
    print("| file | killed | survived | timeout | not run | total | score |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    tot: Counter = Counter()
    for name, c in rows + [("all", None)]:
        if c is None:
            c = tot
        else:
            tot.update(c)
        k, s = c["killed"], c["survived"]
        score = f"{100.0 * k / (k + s):.1f} %" if k + s else "–"
        print(f"| `{name}` | {k} | {s} | {c['timeout']} | {c['not run']} | {sum(c.values())} | {score} |")
    print()
    print("\n".join(survivors))


if __name__ == "__main__":
    main()
