"""Run-time state of the stick-slip compensation for one controller: hold flag, last applied
command, last measurement, the pulse stage's state (:mod:`mpc.friction.compensation`)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Callable

from ..constraints import Constraints
from .pulse import PulseState

if TYPE_CHECKING:
    from .compensation import StickSlipCompensation

__all__ = ["CompensationState"]


class CompensationState:
    """Run-time state of :class:`StickSlipCompensation` for one controller (hold flag,
    last applied command, last measurement).

    Parameters
    ----------
    settings : StickSlipCompensation
        The compensation.
    limits : Constraints
        The hard command and slew limits of the applied command.
    u0 : float
        The command applied before the first step (V).
    fine : PulseState or None, optional
        The pulse stage's state, when the settings have one.
    """

    def __init__(self, settings: StickSlipCompensation, limits: Constraints, u0: float,
                 fine: PulseState | None = None) -> None:
        self.settings = settings
        self.limits = limits
        self.u_applied = u0
        self.holding = False
        self.hold_setpoint = math.nan
        self.y_prev: float | None = None
        self.holds = 0
        self.fine = fine

    def _motion(self, y: float) -> float:
        """Direction of motion since the last sample (``±1``), 0 at rest or at the first."""
        dy = 0.0 if self.y_prev is None else y - self.y_prev
        return 0.0 if abs(dy) <= self.settings.rest_mm else math.copysign(1.0, dy)

    def _update_hold(self, y: float, w: float, moving: float) -> bool:
        """Hysteresis of the hold band; returns whether the controller is held."""
        s = self.settings
        e = abs(w - y)
        if self.holding and (w != self.hold_setpoint or e > s.release):
            self.holding = False
        elif not self.holding and e <= s.hold and not moving and self.y_prev is not None:
            self.holding, self.hold_setpoint = True, w
            self.holds += 1
        return self.holding

    def _target(self, y: float, w: float, moving: float, propose: Callable[[], float]) -> float:
        """The applied command wanted before the hard limits: the pulse stage's, the hold's
        neutral, or the dead-band inverse of the controller's proposal."""
        s = self.settings
        u_n = s.neutral
        if self.fine is not None:
            offset = self.fine.target(y, w, moving if self.y_prev is not None else 1.0, s.band_widths)
            if offset is not None:
                return u_n + offset
        elif self._update_hold(y, w, moving):
            return u_n
        return u_n + s.inverse(propose() - u_n, y, moving)

    def command(self, y: float, w: float, propose: Callable[[], float]) -> tuple[float, float]:
        """One sample: the applied command and the model command it stands for (V).

        Parameters
        ----------
        y : float
            Measured position (mm).
        w : float
            The setpoint of this sample (mm).
        propose : callable
            ``() -> u_c``: the controller's own command for this sample (called only
            outside the hold, so a held controller chooses no move).

        Returns
        -------
        (float, float)
            ``(u_a, u_c)``: the applied command, inside the hard limits, and the model
            command it corresponds to (:meth:`StickSlipCompensation.forward`).
        """
        s = self.settings
        moving = self._motion(y)
        u_n = s.neutral
        target = self._target(y, w, moving, propose)
        u_a = self.u_applied + self.limits.clip_move(target - self.u_applied, self.u_applied)
        u_c = u_n + s.forward(u_a - u_n, y, moving)
        self.u_applied, self.y_prev = u_a, y
        return u_a, u_c
