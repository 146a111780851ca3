"""Exceptions of the :mod:`plant` package.

Every invalid argument raises a subclass of :class:`ValueError` or :class:`TypeError`
whose message names the argument and the allowed range.
"""

from __future__ import annotations

__all__ = ["PlantValueError", "PlantTypeError"]


class PlantValueError(ValueError):
    """An argument of a :mod:`plant` function or a :class:`CylinderParams` field has an
    invalid value."""


class PlantTypeError(TypeError):
    """An argument of a :mod:`plant` function has an invalid type."""
