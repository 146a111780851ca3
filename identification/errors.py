"""Exceptions of the :mod:`identification` package.

They subclass the :mod:`mpc` errors (themselves :class:`ValueError` / :class:`TypeError`),
so one ``except ValueError`` catches invalid arguments anywhere in the project, and the
shared checks of :mod:`mpc._validation` can be reused unchanged.
"""

from __future__ import annotations

from mpc.errors import MPCTypeError, MPCValueError

__all__ = ["IdentificationValueError", "IdentificationTypeError"]


class IdentificationValueError(MPCValueError):
    """An argument of an :mod:`identification` function has an invalid value."""


class IdentificationTypeError(MPCTypeError):
    """An argument of an :mod:`identification` function has an invalid type."""
