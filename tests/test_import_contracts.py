"""The layering contracts of pyproject.toml ([tool.importlinter]) hold, and they bite.

``lint-imports`` runs in a subprocess so that it resolves the packages from the folder it is
given, not from modules this test session has already imported.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("plant", "identification", "link", "mpc")
LINT = "from importlinter.cli import lint_imports; raise SystemExit(lint_imports(no_cache=True, no_logo=True))"


def _lint(folder: Path) -> subprocess.CompletedProcess:
    env = {"PYTHONPATH": str(folder), "PATH": "", "PYTHONDONTWRITEBYTECODE": "1"}
    return subprocess.run([sys.executable, "-c", LINT], cwd=folder, env=env, capture_output=True,
                          text=True, timeout=300)


def test_the_repository_keeps_every_import_contract():
    res = _lint(ROOT)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "0 broken" in res.stdout and "4 kept" in res.stdout


@pytest.fixture(scope="module")
def copy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    dst = tmp_path_factory.mktemp("layout")
    shutil.copy(ROOT / "pyproject.toml", dst / "pyproject.toml")
    for pkg in PACKAGES:
        shutil.copytree(ROOT / pkg, dst / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    return dst


@pytest.mark.parametrize(
    "module, line, broken",
    [
        ("plant/physics.py", "def _hidden():\n    from mpc import DMC  # an import inside a function is an import\n",
         "Packages are layered"),
        ("identification/models.py", "from mpc.errors import MPCValueError\n", "Packages are layered"),
        ("mpc/controllers/dmc.py", "from ..experiments import compare_controllers\n", "Inside mpc"),
        ("mpc/experiments/trials.py", "from .. import cli\n", "Inside mpc"),
        ("mpc/closed_loop.py", "from plant.cylinder import PneumaticCylinder\n", "plant protocol"),
        ("plant/hil_valve.py", "from link.opcua import model\n", "Packages are layered"),
        ("link/opcua/bench.py", "from mpc.remote import run_link\n", "link package imports only plant"),
        ("link/opcua/model.py", "import identification\n", "link package imports only plant"),
    ],
)
def test_a_wrong_way_import_breaks_a_contract(copy, module, line, broken):
    path = copy / module
    original = path.read_text(encoding="utf-8")
    try:
        path.write_text(original + "\n\n" + line, encoding="utf-8")
        res = _lint(copy)
    finally:
        path.write_text(original, encoding="utf-8")
    assert res.returncode != 0
    assert f"{broken}" in res.stdout and "BROKEN" in res.stdout, res.stdout


def test_a_new_mpc_module_must_be_placed_in_a_layer(copy):
    path = copy / "mpc" / "undeclared.py"
    path.write_text('"""A module no contract places."""\n', encoding="utf-8")
    try:
        res = _lint(copy)
    finally:
        path.unlink()
    assert res.returncode != 0 and "undeclared" in res.stdout, res.stdout
