"""Deprecated module paths that moved out of :mod:`plant` (issue 27), kept one release.

The UDP link moved to :mod:`link.udp`; ``plant/hil_*.py`` are aliases that warn once on
import and forward every name, private ones included, to the module's new home.
"""

from __future__ import annotations

import warnings
from types import ModuleType
from typing import Any, Callable

__all__ = ["forward"]


def forward(old: str, new: ModuleType) -> Callable[[str], Any]:
    """Warn that module ``old`` moved to ``new`` and return a module ``__getattr__`` into it.

    Parameters
    ----------
    old : str
        The deprecated dotted path (``"plant.hil_protocol"``).
    new : module
        The module it moved to.

    Returns
    -------
    callable
        ``__getattr__(name)`` for the alias module: the attribute of ``new``.
    """
    warnings.warn(f"{old} moved to {new.__name__}; the old path is removed in the next release",
                  DeprecationWarning, stacklevel=3)

    def __getattr__(name: str) -> Any:
        return getattr(new, name)

    return __getattr__
