"""Deprecated alias of :mod:`link.udp.key` (moved by issue 27); removed in the next release."""

from link.udp import key as _new
from link.udp.key import *  # noqa: F401,F403 (the moved names)

from ._moved import forward

__all__ = _new.__all__
__getattr__ = forward(__name__, _new)
