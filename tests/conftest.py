"""Shared test configuration."""

import os

import matplotlib
import pytest

matplotlib.use("Agg")


@pytest.fixture(autouse=True, scope="session")
def _nmpc_cache_in_a_temporary_folder(tmp_path_factory):
    """The NMPC's compiled code goes to a folder of the session, not the user's cache."""
    old = os.environ.get("PNEUMATIC_MPC_NMPC_CACHE")
    os.environ["PNEUMATIC_MPC_NMPC_CACHE"] = str(tmp_path_factory.mktemp("nmpc_cache"))
    yield
    if old is None:
        os.environ.pop("PNEUMATIC_MPC_NMPC_CACHE", None)
    else:
        os.environ["PNEUMATIC_MPC_NMPC_CACHE"] = old
