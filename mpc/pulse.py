"""Deprecated alias of :mod:`mpc.friction.pulse` (the pulse stage became a package); importing
it warns. Import from :mod:`mpc.friction.pulse` or use :class:`mpc.PulsePositioner`."""

import warnings

from .friction.pulse import (LOCAL_MM, MEMORY, PRECISION_MEMORY, PRELOAD_MAX, RESOLVED, SLEW_JUMP0, SLEW_SLOPE0,
                             JumpMap, PulsePositioner, PulseState)

__all__ = ["PulsePositioner", "PulseState", "JumpMap", "SLEW_JUMP0", "SLEW_SLOPE0", "PRELOAD_MAX", "LOCAL_MM",
           "MEMORY", "PRECISION_MEMORY", "RESOLVED"]

warnings.warn("mpc.pulse is deprecated; import from mpc.friction.pulse (or mpc.PulsePositioner)",
              DeprecationWarning, stacklevel=2)
