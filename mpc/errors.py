"""Exceptions of the :mod:`mpc` package.

Every invalid argument raises a subclass of :class:`ValueError` or :class:`TypeError`
whose message names the argument and the allowed range, in the manner of python-control.
"""

from __future__ import annotations

__all__ = ["MPCValueError", "MPCTypeError", "SolverNotAvailableError"]


class MPCValueError(ValueError):
    """An argument of an :mod:`mpc` function has an invalid value."""


class MPCTypeError(TypeError):
    """An argument of an :mod:`mpc` function has an invalid type."""


class SolverNotAvailableError(MPCValueError):
    """A QP backend was requested that is unknown or not installed."""
