"""The deprecated ``compensation=`` keyword of the controllers' constructors, in one place.

The friction stages wrap a controller (:mod:`mpc.friction`); a controller that still gets
``compensation=c`` builds itself and returns ``c.wrap(itself)``, with a
``DeprecationWarning``. Nothing here imports the friction package: ``c`` only has to
satisfy :class:`mpc.protocol.WrapsController`.
"""

from __future__ import annotations

import warnings
from typing import Any

from .errors import MPCTypeError
from .protocol import WrapsController

__all__ = ["AcceptsCompensation"]


class AcceptsCompensation:
    """Base of the controllers that took ``compensation=`` before the friction wrappers."""

    def __new__(cls, *args: Any, compensation: Any = None, **kwargs: Any) -> Any:
        """Build the controller; with the deprecated ``compensation=`` keyword, the
        controller wrapped by it (``compensation.wrap(controller)``)."""
        if compensation is None:
            return super().__new__(cls)
        if not isinstance(compensation, WrapsController):
            raise MPCTypeError("compensation must be a StickSlipCompensation or None, got "
                               f"{type(compensation).__name__}")
        warnings.warn(f"{cls.__name__}(..., compensation=c) is deprecated: build the controller and wrap it, "
                      "c.wrap(controller) (mpc.friction.CompensatedController)", DeprecationWarning, stacklevel=2)
        inner = super().__new__(cls)
        inner.__init__(*args, **kwargs)
        return compensation.wrap(inner)

    @staticmethod
    def _refuse_in_place(compensation: Any) -> None:
        """``__init__`` reached with a compensation: only a direct ``__init__`` call does that."""
        if compensation is not None:
            raise MPCTypeError("compensation= wraps the controller and cannot be applied in place; use "
                               "compensation.wrap(controller)")
