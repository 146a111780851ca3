"""The controllers: the paper's DMC (eq 21, :mod:`.dmc`), the constrained DMC on the QP layer
(:mod:`.constrained_dmc`), the PD baseline (:mod:`.pd`) and the self-tuning DMC that wraps a
DMC-family controller (:mod:`.self_tuning`). The NMPC has its own folder, :mod:`mpc.nmpc`.
Every one satisfies :class:`mpc.protocol.Controller`."""

from .constrained_dmc import ClippedDMC, ConstrainedDMC
from .dmc import DMC
from .pd import PD
from .self_tuning import SelfTuningDMC

__all__ = ["DMC", "ClippedDMC", "ConstrainedDMC", "PD", "SelfTuningDMC"]
