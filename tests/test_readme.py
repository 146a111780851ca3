"""The README stays true: its Python blocks run, its file templates compile, the Quick start
is the two documented commands and the results table has the columns the demo writes."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
TEXT = README.read_text(encoding="utf-8")
#: The README's test command, run by CI (.ci/run) as written.
TEST_COMMAND = ".venv/bin/python -m pytest -q -n 2"


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"^```{lang}\n(.*?)^```$", TEXT, flags=re.S | re.M)


def test_the_quick_start_is_install_plus_demo_and_the_tests():
    section = TEXT.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"^```bash\n(.*?)^```$", section, flags=re.S | re.M)
    assert len(blocks) == 1
    assert blocks[0].splitlines() == [
        'python3 -m venv .venv && .venv/bin/pip install -e ".[all]" && .venv/bin/pneumatic-mpc demo',
        TEST_COMMAND,
    ]


def test_ci_runs_the_readmes_test_command():
    ci = (README.parent / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    assert TEST_COMMAND in ci
    assert [ln for ln in ci if "pytest" in ln and not ln.lstrip().startswith("#")] == [TEST_COMMAND]


def _check_api_block(lines: list[str]) -> None:
    """The API block: PD, DMC, ConstrainedDMC and the compensated constrained DMC on the paper's
    reference, then one NMPC move."""
    rows = [re.fullmatch(r"\s*(\w+): IAE\s+([\d.]+) mm·s, SSE ([\d.]+) mm, violations (\d+)", ln)
            for ln in lines[:4]]
    assert all(rows), lines[:4]
    names = [r.group(1) for r in rows]
    iae, sse, viol = ([float(r.group(k)) for r in rows] for k in (2, 3, 4))
    assert names == ["PD", "DMC", "ConstrainedDMC", "CompensatedController"]
    assert viol == [0.0, 0.0, 0.0, 0.0]              # no command outside 0-10 V
    assert sse[1] < 0.5 * sse[0] and sse[2] < 0.5 * sse[0]   # the paper's claim: DMC removes PD's SSE
    assert sse[3] < 0.5 * sse[2]                     # the stick-slip compensation removes most of the rest
    assert all(50.0 < v < 400.0 for v in iae)        # tracked the 15 s reference (no blow-up)
    nmpc = re.match(r"NMPC first move: u = ([\d.]+) V", lines[-1])
    assert nmpc, lines[-1]
    assert 5.0 < float(nmpc.group(1)) <= 10.0       # below a 250 mm setpoint: drive towards +x


def _check_protocol_block(lines: list[str]) -> None:
    """The plant-protocol block: a DMC brings the stand-in integrator to 200 mm."""
    m = re.fullmatch(r"final position ([\d.]+) mm for a 200 mm setpoint", lines[0])
    assert m and len(lines) == 1, lines
    assert abs(float(m.group(1)) - 200.0) <= 0.5


def _check_gantry_block(lines: list[str]) -> None:
    """The gantry block: a 2 x 2 model, integrating diagonal, fits per output."""
    m = re.fullmatch(r"g \(100, 2, 2\), integrating \[\[True, False\], \[False, True\]\], X<-uY (-?[\d.]+) "
                     r"± ([\d.]+) mm/V, fits \[([\d.]+), ([\d.]+)\] %", lines[0])
    assert m and len(lines) == 1, lines
    assert abs(float(m.group(1))) < 3 * float(m.group(2)) and min(float(m.group(3)), float(m.group(4))) > 80.0


@pytest.mark.parametrize("index", range(len(_blocks("python"))))
def test_python_block_runs_and_prints_what_the_readme_says(index, capsys):
    code = _blocks("python")[index]
    exec(compile(code, f"README.md python block {index}", "exec"), {"__name__": "__readme__"})
    out = capsys.readouterr().out
    lines = out.strip().splitlines()
    if "NonlinearMPC(" in code:
        # 150 mm below the setpoint, from rest at u0 = 5 V: the converged first move climbs at
        # BENCH_CONSTRAINTS' slew limit, 5 + 0.5 V (the printed value must be that move)
        moves = re.findall(r"NMPC first move: u = ([0-9.]+) V", out)
        assert moves == ["5.50"], out
    if "PneumaticGantry(" in code:
        _check_gantry_block(lines)
    elif "identify_plant" in code:
        _check_api_block(lines)
    elif "class IntegratorBench" in code:
        _check_protocol_block(lines)
    else:
        pytest.fail(f"README python block {index} has no check of its output: add one here")


def test_there_is_an_api_block_and_a_plant_protocol_block():
    blocks = _blocks("python")
    assert any("identify_plant" in b and "ConstrainedDMC" in b for b in blocks)
    assert any("def step(self, u: float) -> float" in b and "Ts = " in b for b in blocks)


@pytest.mark.parametrize("index", range(len(_blocks("py"))))
def test_file_templates_compile(index):
    compile(_blocks("py")[index], f"README.md py block {index}", "exec")


def test_the_backend_template_works_as_a_module_of_the_registry():
    """Load the README's backend module into mpc.qp.backends under an installed qpsolvers
    solver's name and check it solves a constrained-DMC QP as OSQP does."""
    import types

    import numpy as np
    import qpsolvers

    from mpc import BENCH_CONSTRAINTS, ConstrainedDMC, StepResponse

    template = next(b for b in _blocks("py") if "class Backend(QpsolversBackend)" in b)
    name = next(n for n in ("quadprog", "daqp", "piqp", "clarabel") if n in qpsolvers.available_solvers)
    module = types.ModuleType("mpc.qp.backends._readme_template")
    module.__package__ = "mpc.qp.backends"
    exec(compile(template.replace('NAME = "highs"', f'NAME = "{name}"'), "README backend", "exec"),
         module.__dict__)
    assert module.is_available() is True
    sr = StepResponse(np.cumsum(np.full(100, 2.0)), Ts=0.01, integrating=True)
    cdmc = ConstrainedDMC(sr, p=20, m=20, lam=80.0, constraints=BENCH_CONSTRAINTS, u0=5.0,
                          solver_settings={"time_limit": 10.0})  # iteration budget only: deterministic
    problem = cdmc.qp.problem(np.full(20, 100.0), np.full(20, 250.0), 5.0)
    ours = module.Backend().solve(problem)
    ref = cdmc.solve(np.full(20, 100.0), 250.0, 5.0)
    assert ours.status == "solved" and ref.status == "solved"
    np.testing.assert_allclose(ours.du, ref.du, atol=1e-4)
    assert abs(ours.du[0]) <= BENCH_CONSTRAINTS.du_max + 1e-9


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
