"""The UDP link's old paths ``plant.hil_*`` (before issue 27) still work one release, with a warning."""

from __future__ import annotations

import importlib
import sys

import pytest

import link.udp

MOVED = ["key", "protocol", "proxy", "server", "session", "valve"]


@pytest.mark.parametrize("name", MOVED)
def test_an_old_path_warns_and_gives_the_same_objects(name, monkeypatch):
    monkeypatch.delitem(sys.modules, f"plant.hil_{name}", raising=False)
    with pytest.warns(DeprecationWarning, match=f"plant.hil_{name} moved to link.udp.{name}"):
        old = importlib.import_module(f"plant.hil_{name}")
    new = importlib.import_module(f"link.udp.{name}")
    assert old.__all__ == new.__all__
    for public in new.__all__:
        assert getattr(old, public) is getattr(new, public)


def test_private_names_are_forwarded_too(monkeypatch):
    monkeypatch.delitem(sys.modules, "plant.hil_proxy", raising=False)
    with pytest.warns(DeprecationWarning):
        old = importlib.import_module("plant.hil_proxy")
    assert old._Direction is link.udp.proxy._Direction
    with pytest.raises(AttributeError):
        old.no_such_name


def test_the_new_package_exports_both_ends_of_the_bench():
    assert link.udp.BenchServer.__module__ == "link.udp.server"
    assert link.udp.FaultProxy.__module__ == "link.udp.proxy"
    assert link.udp.PacketCodec.__module__ == "link.udp.protocol"
