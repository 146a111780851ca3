"""The README stays true: its Python blocks run, its file templates compile, the Quick start
is the two documented commands and the results table has the columns the demo writes."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
TEXT = README.read_text(encoding="utf-8")


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"^```{lang}\n(.*?)^```$", TEXT, flags=re.S | re.M)


def test_the_quick_start_is_install_plus_demo_and_the_tests():
    section = TEXT.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"^```bash\n(.*?)^```$", section, flags=re.S | re.M)
    assert len(blocks) == 1
    assert blocks[0].splitlines() == [
        'python3 -m venv .venv && .venv/bin/pip install -e ".[all]" && .venv/bin/pneumatic-mpc demo',
        ".venv/bin/python -m pytest -q",
    ]


@pytest.mark.parametrize("index", range(len(_blocks("python"))))
def test_python_block_runs(index, capsys):
    code = _blocks("python")[index]
    exec(compile(code, f"README.md python block {index}", "exec"), {"__name__": "__readme__"})
    assert capsys.readouterr().out.strip(), "the block prints its result"


def test_there_is_an_api_block_and_a_plant_protocol_block():
    blocks = _blocks("python")
    assert any("identify_plant" in b and "ConstrainedDMC" in b for b in blocks)
    assert any("def step(self, u: float, Ts: float)" in b for b in blocks)


@pytest.mark.parametrize("index", range(len(_blocks("py"))))
def test_file_templates_compile(index):
    compile(_blocks("py")[index], f"README.md py block {index}", "exec")


def test_the_results_table_has_the_columns_of_the_demo_summary():
    from mpc import BENCH_CONSTRAINTS
    from mpc.experiments import ComparisonResult

    empty = ComparisonResult(rows=(), trajectories=(), constraints=BENCH_CONSTRAINTS, fit_percent=0.0,
                             seed=0, duration=1.0)
    table = TEXT.split("<!-- results-table -->", 1)[1].split("<!-- /results-table -->", 1)[0]
    lines = table.strip().splitlines()
    assert lines[0] == empty.to_markdown().splitlines()[0]
    names = [row.split("|")[1].strip() for row in lines[2:]]
    assert names[0].startswith("PD") and any("DMC" in n for n in names) and any("NMPC" in n for n in names)


def test_the_figures_the_readme_shows_are_committed():
    for rel in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", TEXT):
        assert (README.parent / rel).is_file(), rel
