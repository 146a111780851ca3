"""Moved to :mod:`mpc.friction.compensation`; this alias is kept one release."""

import warnings

from .friction.compensation import CompensatedController, CompensationState, StickSlipCompensation

__all__ = ["StickSlipCompensation", "CompensatedController", "CompensationState"]

warnings.warn("mpc.compensation moved to mpc.friction (import StickSlipCompensation from mpc or mpc.friction)",
              DeprecationWarning, stacklevel=2)
