"""Deprecated alias of :mod:`link.udp.valve` (moved by issue 27); removed in the next release."""

from link.udp import valve as _new
from link.udp.valve import *  # noqa: F401,F403 (the moved names)

from ._moved import forward

__all__ = _new.__all__
__getattr__ = forward(__name__, _new)
