"""Exceptions of the :mod:`link` package and its argument checks.

Every invalid argument raises a subclass of :class:`ValueError` or :class:`TypeError`
whose message names the argument and the allowed range (the project's checks,
:mod:`plant.checks`, bound to these classes).
"""

from __future__ import annotations

from plant.checks import ArgumentChecks

__all__ = ["LinkValueError", "LinkTypeError", "LinkTimeoutError", "CHECKS"]


class LinkValueError(ValueError):
    """An argument of a :mod:`link` function or setting has an invalid value."""


class LinkTypeError(TypeError):
    """An argument of a :mod:`link` function or setting has an invalid type."""


class LinkTimeoutError(TimeoutError):
    """The server did not answer in time (no connection, no measurement)."""


CHECKS = ArgumentChecks(LinkValueError, LinkTypeError)
