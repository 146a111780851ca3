"""Exceptions of the :mod:`identification` package.

They subclass :class:`ValueError` / :class:`TypeError` (not the :mod:`mpc` errors:
:mod:`identification` sits below :mod:`mpc` and imports nothing of it), so one
``except ValueError`` still catches invalid arguments anywhere in the project.
"""

from __future__ import annotations

__all__ = ["IdentificationValueError", "IdentificationTypeError"]


class IdentificationValueError(ValueError):
    """An argument of an :mod:`identification` function has an invalid value."""


class IdentificationTypeError(TypeError):
    """An argument of an :mod:`identification` function has an invalid type."""
