"""Old import paths of modules that moved into the concept folders (issue 27), kept one
release: importing one warns (``DeprecationWarning``) and gives the module at its new home,
the same module object, so its names are the same objects too.

A finder on :data:`sys.meta_path` answers for the old names only; nothing is imported until
an old name is asked for.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
import warnings
from types import ModuleType
from typing import Sequence

__all__ = ["MOVED", "install"]

#: old module path -> new module path (a tuple: a module split in several; the old path then
#: gets a module holding the public names, ``__all__``, of each)
MOVED: dict[str, str | tuple[str, ...]] = {
    "mpc.compensation": "mpc.friction.compensation",
    "mpc.dmc": "mpc.controllers.dmc",
    "mpc.constrained_dmc": "mpc.controllers.constrained_dmc",
    "mpc.pd": "mpc.controllers.pd",
    "mpc.self_tuning": "mpc.controllers.self_tuning",
    "mpc.pulse": "mpc.friction.pulse",
    "mpc.cli_opcua": "mpc.cli.opcua",
    "mpc.closed_loop": "mpc.loop.closed_loop",
    "mpc.multi_axis_loop": "mpc.loop.multi_axis",
    "mpc.participants": "mpc.loop.participants",
    "mpc.metrics": "mpc.loop.metrics",
    "mpc.reference": "mpc.loop.reference",
    "mpc.paths": "mpc.loop.paths",
    "mpc.heap": "mpc.loop.heap",
    "mpc.presets": "mpc.loop.presets",
    "mpc.path_feedforward": "mpc.friction.path_feedforward",
    "mpc.multivariable": "mpc.controllers.multivariable",
    "mpc.measurement": ("mpc.plausibility", "mpc.loop.guards"),
    "mpc.remote": "mpc.loop.remote",
    "mpc.measurement_guard": "mpc.loop.guards",
    "mpc.controllers.multivariable.contour": "mpc.contour_error",
    "mpc.nmpc.gantry_rti": "mpc.nmpc.condensed_rti",
}


class _Alias(importlib.abc.Loader):
    """Loads an old name as the module at its new home (``sys.modules`` gets the new module
    object, which the import system returns)."""

    def __init__(self, new: str | tuple[str, ...]) -> None:
        self.new = new

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> None:
        """The default placeholder; :meth:`exec_module` swaps in the new module."""
        return None

    def exec_module(self, module: ModuleType) -> None:
        """Warn, import the new module and put it in the old name's place (a split module:
        fill the placeholder with the public names of its parts)."""
        where = self.new if isinstance(self.new, str) else " and ".join(self.new)
        warnings.warn(f"{module.__name__} moved to {where}; the old path is kept one release",
                      DeprecationWarning, stacklevel=2)
        if isinstance(self.new, str):
            sys.modules[module.__name__] = importlib.import_module(self.new)
            return
        names: list[str] = []
        for part in self.new:
            new = importlib.import_module(part)
            for name in new.__all__:
                setattr(module, name, getattr(new, name))
            names.extend(new.__all__)
        module.__all__ = names


class _MovedFinder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname: str, path: Sequence[str] | None, target: ModuleType | None = None
                  ) -> importlib.machinery.ModuleSpec | None:
        new = MOVED.get(fullname)
        if new is None:
            return None
        return importlib.util.spec_from_loader(fullname, _Alias(new))


def install() -> None:
    """Put the finder on :data:`sys.meta_path` once."""
    if not any(isinstance(f, _MovedFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, _MovedFinder())
