"""Shared test configuration.

The suite runs in parallel (``pytest -n 2``, pytest-xdist): every test is independent of the
order and of the other worker. Files live in temporary folders (per test, or per worker for the
user's config folder); the one folder the workers share on purpose is the NMPC's cache of
compiled code, which is built for concurrent builders (a lock per entry, ``mpc.nmpc.jit_cache``),
so a problem compiled by one worker is loaded by the other.
"""

import os
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")


def _session_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The session's temporary folder, the one shared by the xdist workers (each worker's own
    folder is a subfolder of it; without xdist, the folder of this process)."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


@pytest.fixture(autouse=True, scope="session")
def _user_folders_in_temporary_folders(tmp_path_factory):
    """No test reads or writes the user's own folders: the config folder (where ``hil serve``
    keeps its key file) is one of this worker's, the NMPC's cache of compiled code one of the
    session (shared by the workers, see the module docstring)."""
    cache = _session_folder(tmp_path_factory) / "nmpc_cache_shared"
    cache.mkdir(exist_ok=True)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("XDG_CONFIG_HOME", str(tmp_path_factory.mktemp("config")))
        mp.setenv("PNEUMATIC_MPC_NMPC_CACHE", str(cache))
        yield


#: Modules with tests of many seconds, started first so that on two workers they overlap the
#: many short tests instead of ending the run alone (longest first; whole modules, so that a
#: module's fixtures are built once per worker). Only the order of starting changes: every test
#: is independent of the order, and xdist hands the tests out round-robin.
LONG_FIRST = (
    "tests/test_readme.py",            # its API block compiles the NMPC
    "tests/test_notebooks.py",
    "tests/mpc/test_nmpc.py",
    "tests/plant/test_stiffness.py",
    "tests/test_cli.py",
    "tests/mpc/test_sweep.py",
    "tests/test_cli_hil.py",
    "tests/mpc/test_constrained_dmc_fuzz.py",
)


def _rank(nodeid: str) -> int:
    return next((i for i, module in enumerate(LONG_FIRST) if nodeid.startswith(module + "::")), len(LONG_FIRST))


#: Modules whose tests share a costly module fixture (an identification, a served OPC UA bench,
#: a compiled cache, a Dask cluster): each runs on one worker (``--dist loadgroup`` in
#: pyproject's addopts), so the fixture is built once, not once per worker.
ONE_WORKER = (
    "tests/identification/test_multivariable.py",
    "tests/mpc/test_comparison.py",
    "tests/mpc/test_nmpc_cache.py",
    "tests/mpc/test_sweep.py",
    "tests/link/test_opcua_client.py",
    "tests/link/test_opcua_interop.py",
    "tests/link/test_opcua_security.py",
)


def pytest_collection_modifyitems(config, items):
    """Start the long modules first (a stable sort: every other test keeps its place); keep
    each module of :data:`ONE_WORKER` on one worker."""
    items.sort(key=lambda item: _rank(item.nodeid))
    for item in items:
        module = item.nodeid.split("::", 1)[0]
        if module in ONE_WORKER:
            item.add_marker(pytest.mark.xdist_group(module))
