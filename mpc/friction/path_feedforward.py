"""Coulomb friction feed-forward from the previewed path, around a DMC-family controller.

On a path the piston of every axis reverses again and again, and at each reversal the dry
friction flips sign: the linear step-response model (paper eq 11) does not know it, so the
command must first cross the friction band (about ±0.5 V on the bench, ``F_c/(2·b·A)``)
before the axis follows, and the tracking error peaks there (the quadrant glitch of
contouring). The path says in advance when each axis reverses: this wrapper adds
``coulomb·tanh(v/speed_scale)`` to each axis's command, ``v`` the path's speed along the axis
``lead`` samples ahead (from the preview the controller gets), and tells the controller the
command its model stands for (:meth:`set_applied` with the applied command minus the
feed-forward), so the model history holds the command that the friction-free linear plant
answers, as :mod:`mpc.compensation` does for the measured direction.

The static friction exceeds the sliding one (``F_s > F_c``, eqs 1 and 4): at a reversal the
piston sticks until the pneumatic force has swung past ``F_s`` the other way, and the pressure
lag makes that swing slow. ``kick`` adds the breakaway excess as a short pulse, ``kick`` volts
in the new direction for ``kick_samples`` samples from the sample at which the previewed
velocity (read ``lead`` samples ahead) changes sign: the quadrant-glitch compensation of CNC
drives (Tung, Anwar & Tomizuka, 1993), timed by the preview instead of by the measured
reversal.

How sharply the Coulomb term flips is a matter of time, not of speed: a fixed
``speed_scale`` makes the flip last ``speed_scale/|a|`` around a reversal (``a`` the path's
acceleration there), so a slower path (smaller ``a``) spends longer with only part of the term
and its axis sticks before the reversal. ``time_scale`` instead scales the speed by the path's
previewed acceleration where that is sharper, ``tanh(v/min(|a|·time_scale, speed_scale))``:
near a reversal ``v ≈ a·(t − t_r)``, so the term flips within ``time_scale`` seconds at every
feed rate (a fast path keeps ``speed_scale``), and away from the reversals (where
``|a|·time_scale`` is small against ``v``) it is the full amplitude.

After the breakaway the pressure difference stored against the static friction makes the
piston slip faster than the path (the force exceeds the sliding friction by ``F_s − F_c``,
eqs 1 and 4, and the small moving mass turns the excess into speed within a sample). ``brake``
damps that slip from the measurement: for ``brake_samples`` samples from each previewed
reversal, an axis whose measured speed ``(y(t) − y(t−1))/Ts`` exceeds the path's previewed
speed in the new direction gets ``min(brake, brake_gain·excess)`` volts against the new
direction. The first slip after the breakaway is mostly over before a measured speed can act
on it (the pressure lag); what the brake removes is the overshoot it leaves and the smaller
stick-slip cycles after it.

Between the previewed reversal and the breakaway the piston stands, and the pressure force
must reach the static friction ``F_s`` in the new direction (eq 4); the kick is timed by the
path, not by the piston, so it may end before the force gets there, the Coulomb term alone
(sized for ``F_c``) then holds it short, and the piston stays stuck while the path moves
away. ``stick_hold`` keeps the feed-forward (Coulomb term and kick) at least ``stick_hold``
volts in the new direction from each previewed reversal for at most ``stick_samples``
samples, until the measured speed ``(y(t) − y(t−1))/Ts`` in the new direction first exceeds
``stick_speed``: the static level ``F_s/(2·b·A)`` of the dead band held while the piston is
stuck, and released from the measured breakaway on (the slip brake takes over there).

``lead_offset`` moves the instant at which the Coulomb term reads the path by a fraction of a
sample, ``lead·Ts + lead_offset`` ahead (the speed extrapolated with the previewed
acceleration, ``v + a·lead_offset``), to time the approach to each reversal finer than the
sample; the kick's reversal stays the one ``lead`` samples ahead.

The applied command goes through the hard voltage and slew limits (and joint limits) of the
controller's constraints last (:func:`mpc.constraints.clip_moves`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import check_horizon, check_in_range, check_positive
from ..constraints import Constraints, clip_moves
from ..errors import MPCTypeError, MPCValueError
from ..protocol import Controller, HasInputs, HasLimits, HasModel
from .dead_zone_inverse import per_axis_amplitudes

__all__ = ["PathFeedforward"]


class PathFeedforward:
    """A controller with Coulomb friction feed-forward from the previewed path (module
    docstring). One axis (a float command) or several (a vector).

    Parameters
    ----------
    controller : object
        A DMC-family controller with ``step``, ``set_applied``, ``u_prev``, ``p`` and
        ``constraints`` (:class:`~mpc.ConstrainedDMC` or its multivariable form).
    coulomb : float or array_like
        Feed-forward amplitude per axis (V, ``>= 0``): the command offset that balances the
        sliding friction.
    speed_scale : float, optional
        Path speed (mm/s, ``> 0``) at which the feed-forward reaches ``tanh(1)`` of its
        amplitude; a smooth sign. Default 5.
    lead : int, optional
        How many samples ahead the path's speed is read, ``1 <= lead < p`` (the pressure
        lag of the valves). Default 1.
    kick : float or array_like, optional
        Breakaway pulse per axis (V, ``>= 0``) at each previewed reversal: the static
        friction's excess over the sliding one in command units. Default 0 (none).
    kick_samples : int, optional
        Length of the pulse (samples, ``>= 1``). Default 4.
    time_scale : float or None, optional
        If given (s, ``> 0``), the Coulomb term is ``tanh(v/min(|a|·time_scale, speed_scale))``
        with ``a`` the path's acceleration read ``lead`` samples ahead (module docstring; the
        full amplitude where the path moves without accelerating). Default None: the fixed
        ``speed_scale``.
    brake : float or array_like, optional
        Largest slip brake per axis (V, ``>= 0``; module docstring). Default 0 (none).
    brake_gain : float, optional
        Brake per unit of measured speed beyond the path's in the new direction (V per mm/s,
        ``> 0``). Default 0.003.
    brake_samples : int, optional
        How long after a previewed reversal the brake may act (samples, ``>= 1``). Default 15.
    stick_hold : float or array_like, optional
        Least feed-forward per axis in the new direction while the piston stands after a
        previewed reversal (V, ``>= 0``; module docstring). Default 0 (none).
    stick_samples : int, optional
        How long after a previewed reversal the hold may act (samples, ``>= 1``). Default 12.
    stick_speed : float, optional
        Measured speed in the new direction (mm/s, ``> 0``) that counts as the breakaway and
        ends the hold until the next reversal. Default 1.
    lead_offset : float, optional
        Where the Coulomb term reads the path, in seconds beyond ``lead`` samples ahead,
        ``-Ts <= lead_offset <= Ts`` (module docstring; with a nonzero offset
        ``lead < p - 1``). Default 0.

    Attributes
    ----------
    p, model, nu
        The controller's.
    """

    def __init__(self, controller: Any, coulomb: float | ArrayLike, speed_scale: float = 5.0, lead: int = 1,
                 kick: float | ArrayLike = 0.0, kick_samples: int = 4, time_scale: float | None = None,
                 brake: float | ArrayLike = 0.0, brake_gain: float = 0.003, brake_samples: int = 15,
                 stick_hold: float | ArrayLike = 0.0, stick_samples: int = 12, stick_speed: float = 1.0,
                 lead_offset: float = 0.0) -> None:
        if not isinstance(controller, Controller):
            raise MPCTypeError("controller must satisfy mpc.Controller (step, reset, set_applied, Ts, u_prev), "
                               f"got {type(controller).__name__}")
        c = controller.constraints if isinstance(controller, HasLimits) else None
        if not isinstance(c, Constraints):
            raise MPCTypeError("controller must carry its limits as constraints (a Constraints)")
        self.controller, self.constraints = controller, c
        self.nu = int(controller.nu) if isinstance(controller, HasInputs) else 1
        self.coulomb = per_axis_amplitudes("coulomb", coulomb, self.nu)
        self.kick = per_axis_amplitudes("kick", kick, self.nu)
        self.kick_samples = check_horizon("kick_samples", kick_samples)
        self.brake = per_axis_amplitudes("brake", brake, self.nu)
        self.brake_gain = check_positive("brake_gain", brake_gain, unit="V per mm/s")
        self.brake_samples = check_horizon("brake_samples", brake_samples)
        self.stick_hold = per_axis_amplitudes("stick_hold", stick_hold, self.nu)
        self.stick_samples = check_horizon("stick_samples", stick_samples)
        self.stick_speed = check_positive("stick_speed", stick_speed, unit="mm/s")
        self.speed_scale = check_positive("speed_scale", speed_scale, unit="mm/s")
        self._fixed_scale = np.full(self.nu, self.speed_scale)      # every step's scale without time_scale
        self._fixed_scale.setflags(write=False)
        self.time_scale = None if time_scale is None else check_positive("time_scale", time_scale, unit="s")
        self.p = controller.p
        self.lead = check_horizon("lead", lead)
        self._Ts = float(controller.Ts)
        self.lead_offset = check_in_range("lead_offset", lead_offset, -self._Ts, self._Ts, unit="s")
        self._needs_acceleration = self.time_scale is not None or self.lead_offset != 0.0
        if self.lead >= self.p - self._needs_acceleration:
            raise MPCValueError(f"lead must be < p = {self.p} (< p - 1 with time_scale or lead_offset), "
                                f"got {self.lead}")
        self.model = controller.model if isinstance(controller, HasModel) else None
        self._clear_state()

    @property
    def Ts(self) -> float:
        """Sampling period of the controller's model (s)."""
        return self._Ts

    def reset(self) -> None:
        """Reset the controller; the applied command back to its ``u_prev``."""
        self.controller.reset()
        self._clear_state()

    def _clear_state(self) -> None:
        """The applied command from the controller's ``u_prev``, no feed-forward, no reversal seen."""
        self._u = np.atleast_1d(np.asarray(self.controller.u_prev, dtype=float)).copy()
        self._ff = np.zeros(self.nu)
        self._direction = np.zeros(self.nu)                 # sign of the previewed velocity
        # samples since each axis's last reversal, capped at the longest window that reads it
        self._window = max(self.kick_samples, self.brake_samples, self.stick_samples)
        self._since = np.full(self.nu, self._window)
        self._moved = np.ones(self.nu, dtype=bool)          # measured moving in the new direction since it
        self._y_prev: np.ndarray | None = None              # the last measurement, for the measured speed

    def set_applied(self, u: Any) -> None:
        """The command(s) the plant really has: the controller is told the model command
        they stand for (the feed-forward of the last step taken off).

        Parameters
        ----------
        u : float or array_like
            Commands in force (V).
        """
        v = np.atleast_1d(np.asarray(u, dtype=float))
        lo, hi = self.constraints.vector("u_min", self.nu), self.constraints.vector("u_max", self.nu)
        recorded = np.clip(v - self._ff, lo, hi)
        self.controller.set_applied(float(recorded[0]) if self.nu == 1 else recorded)
        self._u = v.copy()

    @property
    def u_prev(self) -> float | np.ndarray:
        """The last applied command(s) (V)."""
        return float(self._u[0]) if self.nu == 1 else self._u.copy()

    @property
    def last_feedforward(self) -> float | np.ndarray:
        """The feed-forward the last :meth:`step` added (V per axis): Coulomb term, kick, stick
        hold and slip brake."""
        return float(self._ff[0]) if self.nu == 1 else self._ff.copy()

    def feedforward(self, w: ArrayLike) -> np.ndarray:
        """The Coulomb term of each axis for the setpoints ``w`` (zero for a held setpoint).

        Parameters
        ----------
        w : float or array_like
            What the controller is given: the preview ``(p,)`` / ``(p, nu)``, or a held setpoint.
        """
        v, scale, v_coulomb = self._previewed_motion(w)
        return self._coulomb(v_coulomb, scale)

    def _coulomb(self, v: np.ndarray | None, scale: np.ndarray | None) -> np.ndarray:
        """The Coulomb term for the previewed speeds ``v`` and their scales (zero for a held
        setpoint, None; the full amplitude where the scale is zero)."""
        if v is None or scale is None:
            return np.zeros(self.nu)
        safe = np.where(scale > 0.0, scale, 1.0)
        return self.coulomb * np.where(scale > 0.0, np.tanh(v / safe), np.sign(v))

    def _previewed_motion(self, w: ArrayLike) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
        """Each axis's path speed ``lead`` samples ahead (mm/s), the speed scale of its Coulomb
        term (mm/s: ``speed_scale``, or ``|a|·time_scale``) and the speed the Coulomb term reads
        (``v + a·lead_offset``); None for all three for a held setpoint."""
        arr = np.asarray(w, dtype=float)
        if arr.ndim == 0 or arr.shape[0] != self.p:
            return None, None, None
        arr = arr.reshape(self.p, -1)
        v = (arr[self.lead] - arr[self.lead - 1]) / self._Ts
        if not self._needs_acceleration:
            return v, self._fixed_scale, v
        a = (arr[self.lead + 1] - 2.0 * arr[self.lead] + arr[self.lead - 1]) / self._Ts ** 2
        scale = self._fixed_scale if self.time_scale is None else np.minimum(np.abs(a) * self.time_scale,
                                                                              self.speed_scale)
        return v, scale, v + a * self.lead_offset if self.lead_offset != 0.0 else v

    def _breakaway(self, v: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The breakaway pulse of this sample (V per axis) for the previewed speeds ``v`` (None
        for a held setpoint), with the direction and the count of samples since a reversal it
        leaves (committed by :meth:`step` once the controller has stepped, so a refused
        measurement changes nothing), and which axes reversed at this sample.

        An axis whose previewed speed changes sign starts a pulse of ``kick`` in the new
        direction, held ``kick_samples`` samples; a zero speed or a held setpoint keeps the
        last direction (no reversal)."""
        new = self._direction.copy() if v is None else np.where(v != 0.0, np.sign(v), self._direction)
        reversed_ = (new != self._direction) & (self._direction != 0.0)
        since = np.where(reversed_, 0, np.minimum(self._since + 1, self._window))
        return np.where(since < self.kick_samples, self.kick * new, 0.0), new, since, reversed_

    def _slip_brake(self, y: np.ndarray, v: np.ndarray | None, direction: np.ndarray,
                    since: np.ndarray) -> np.ndarray:
        """The slip brake of this sample (V per axis, module docstring): against ``direction``
        where, within ``brake_samples`` of a previewed reversal, the measured speed exceeds the
        previewed one ``v`` in that direction; zero for a held setpoint (None) or at the first
        measurement."""
        if v is None or self._y_prev is None or not np.any(self.brake > 0.0):
            return np.zeros(self.nu)
        excess = ((y - self._y_prev) / self._Ts - v) * direction
        amount = np.minimum(self.brake, self.brake_gain * np.maximum(excess, 0.0))
        return np.where(since < self.brake_samples, -amount * direction, 0.0)

    def _stick(self, y: np.ndarray, v: np.ndarray | None, direction: np.ndarray, since: np.ndarray,
               reversed_: np.ndarray, base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The stick hold of this sample (V per axis, module docstring) on top of the
        feed-forward ``base`` (Coulomb term and kick), with the breakaway flags it leaves
        (committed by :meth:`step`; ``since``: samples since the last reversal): the shortfall
        of ``base`` below ``stick_hold`` along ``direction``, within ``stick_samples`` of a
        previewed reversal (``reversed_`` marks one this sample) while the measured speed in
        that direction has not exceeded ``stick_speed`` since; zero for a held setpoint (None)
        or at the first measurement."""
        if v is None or self._y_prev is None or not np.any(self.stick_hold > 0.0):
            return np.zeros(self.nu), self._moved
        moving = (y - self._y_prev) / self._Ts * direction > self.stick_speed
        moved = np.where(reversed_, moving, self._moved | moving)
        shortfall = np.maximum(self.stick_hold - base * direction, 0.0) * direction
        return np.where((since < self.stick_samples) & ~moved, shortfall, 0.0), moved

    def step(self, y: Any, w: Any) -> float | np.ndarray:
        """The controller's command plus the feed-forward, within the hard limits.

        Parameters
        ----------
        y : float or array_like
            Measurement(s) (mm).
        w : float or array_like
            Setpoints or the preview (mm).
        """
        v, scale, v_coulomb = self._previewed_motion(w)
        pulse, direction, since, reversed_ = self._breakaway(v)
        u_model = np.atleast_1d(np.asarray(self.controller.step(y, w), dtype=float))
        y_now = np.atleast_1d(np.asarray(y, dtype=float)).copy()   # the controller has accepted it
        base = self._coulomb(v_coulomb, scale) + pulse
        hold, moved = self._stick(y_now, v, direction, since, reversed_, base)
        ff = base + hold + self._slip_brake(y_now, v, direction, since)
        self._direction, self._since, self._y_prev, self._moved = direction, since, y_now, moved
        c = self.constraints
        if self.nu == 1:
            du = np.array([c.clip_move(float(u_model[0] + ff[0] - self._u[0]), float(self._u[0]))])
        else:
            du = clip_moves(c, u_model + ff - self._u, self._u)
        u_app = self._u + du
        lo, hi = c.vector("u_min", self.nu), c.vector("u_max", self.nu)
        recorded = np.clip(u_app - ff, lo, hi)
        self.controller.set_applied(float(recorded[0]) if self.nu == 1 else recorded)
        self._u, self._ff = u_app, ff
        return self.u_prev

    def __repr__(self) -> str:
        return (f"PathFeedforward({self.controller!r}, coulomb={self.coulomb.tolist()}, lead={self.lead}, "
                f"time_scale={self.time_scale}, kick={self.kick.tolist()}, kick_samples={self.kick_samples}, "
                f"brake={self.brake.tolist()}, brake_gain={self.brake_gain}, brake_samples={self.brake_samples}, "
                f"stick_hold={self.stick_hold.tolist()}, stick_samples={self.stick_samples}, "
                f"stick_speed={self.stick_speed}, lead_offset={self.lead_offset})")

