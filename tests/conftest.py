"""Shared test configuration.

The suite runs in parallel (``pytest -n 2``, pytest-xdist): every test is independent of the
order and of the other worker. Shared state lives in per-test temporary folders; the one
folder the workers share on purpose is the NMPC's cache of compiled code, which is built for
concurrent builders (a lock per entry, ``mpc.nmpc.jit_cache``), so a problem compiled by one
worker is loaded by the other.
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
def _nmpc_cache_in_a_temporary_folder(tmp_path_factory):
    """The NMPC's compiled code goes to a folder of the session, not the user's cache."""
    folder = _session_folder(tmp_path_factory) / "nmpc_cache_shared"
    folder.mkdir(exist_ok=True)
    old = os.environ.get("PNEUMATIC_MPC_NMPC_CACHE")
    os.environ["PNEUMATIC_MPC_NMPC_CACHE"] = str(folder)
    yield
    if old is None:
        os.environ.pop("PNEUMATIC_MPC_NMPC_CACHE", None)
    else:
        os.environ["PNEUMATIC_MPC_NMPC_CACHE"] = old
