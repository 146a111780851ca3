"""Friction stages that wrap a controller: the stick-slip compensation (dead-band inverse,
hold band, Coulomb feed-forward) and its pulse stage. Each takes any
:class:`~mpc.protocol.Controller` and is itself one."""

from .compensation import CompensatedController, CompensationState, StickSlipCompensation

__all__ = ["StickSlipCompensation", "CompensatedController", "CompensationState"]
