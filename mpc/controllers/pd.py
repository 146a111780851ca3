"""PD position controller, the baseline of the paper's earlier study (§1, §7).

The paper reports that a PD controller on the same bench leaves a steady-state error; the
reason on a pneumatic cylinder is stiction: near the target the proportional command
``kp·e`` no longer breaks the piston away (|u − 5 V| below the dead band), and a PD has no
integral action to accumulate it.
"""

from __future__ import annotations

from typing import Any

from plant.params import CylinderParams

from .._compat import AcceptsCompensation
from .._validation import LOOP_PERIOD_RANGE, check_applied, check_nonneg, check_period, check_real, first_setpoint
from ..constraints import Constraints, command_limits, initial_command
from ..errors import MPCTypeError, MPCValueError
from ..plausibility import PLAUSIBLE_RANGE_MM, Plausibility, check_measurement

__all__ = ["PD"]


class PD(AcceptsCompensation):
    """Discrete PD controller ``u = u0 + kp·e − kd·dy/dt``, clipped to ``[u_min, u_max]``.

    Parameters
    ----------
    kp : float
        Proportional gain in V/mm, finite, ``>= 0``.
    kd : float
        Derivative gain in V·s/mm, finite, ``>= 0``.
    u0 : float or None, optional
        Bias command in V, in ``[u_min, u_max]``; default 5.0 V (neutral on the bench) when
        the range holds it, else the range's midpoint (:func:`mpc.constraints.initial_command`).
    u_min, u_max : float or None, optional
        Shorthand for ``constraints=Constraints(u_min=..., u_max=...)``, the command range
        (default the bench's 0-10 V).
    Ts : float, optional
        Sampling period in s, within :data:`mpc._validation.LOOP_PERIOD_RANGE` (10 µs to
        60 s), for the backward difference of the derivative.
    derivative : {"measurement", "error"}, optional
        Differentiate the measurement (default: no derivative kick at setpoint steps) or the
        error ``e = w − y``. With a constant setpoint both are the same.
    compensation : StickSlipCompensation or None, optional
        Deprecated (``DeprecationWarning``): construction then returns
        ``compensation.wrap(PD(...))`` (:class:`mpc.friction.CompensatedController`: the PD's
        offset ``u − u0`` from its bias is the model offset of the dead-band inverse).
    plausibility : Plausibility or None, optional
        The rule the loop's guards judge the measurements by
        (:class:`mpc.plausibility.Plausibility`); default None: the default bench's,
        ``Plausibility.from_bench(CylinderParams(), Ts)`` (its stroke and top speed). Give
        ``Plausibility.from_bench(params, Ts)`` for another bench.
    constraints : Constraints or None, optional
        The command range as a :class:`~mpc.constraints.Constraints` (voltage limits only:
        slew and stroke limits raise, a PD cannot keep them); the ``u_min``/``u_max``
        shorthand must then be left out or agree.

    Notes
    -----
    :meth:`step` has the same interface as :meth:`mpc.DMC.step`. At the first step (and after
    :meth:`reset`) there is no previous sample and the derivative term is zero. ``w`` may be a
    scalar or a setpoint window, whose first element is used.
    """

    def __init__(
        self,
        kp: float,
        kd: float = 0.0,
        u0: float | None = None,
        u_min: float | None = None,
        u_max: float | None = None,
        Ts: float = 0.01,
        derivative: str = "measurement",
        compensation: Any = None,
        plausibility: Plausibility | None = None,
        *,
        constraints: Constraints | None = None,
    ) -> None:
        self._refuse_in_place(compensation)
        kp = check_nonneg("kp", kp, unit="V/mm")
        kd = check_nonneg("kd", kd, unit="V·s/mm")
        limits = command_limits(constraints, u_min, u_max, default=(0.0, 10.0))
        if limits.has_du_limits or limits.has_y_limits:
            raise MPCValueError("PD keeps only the voltage limits of constraints: give Constraints without "
                                "du_max/du_min and y_min/y_max")
        u0 = initial_command(u0, limits)
        self.constraints = limits
        u_min, u_max = limits.u_min, limits.u_max
        Ts = check_period("Ts", Ts, LOOP_PERIOD_RANGE)
        if derivative not in ("measurement", "error"):
            raise MPCValueError(f"derivative must be 'measurement' or 'error', got {derivative!r}")
        self.kp, self.kd, self.u0, self.u_min, self.u_max, self.Ts = kp, kd, u0, u_min, u_max, Ts
        self.derivative = derivative
        if plausibility is not None and not isinstance(plausibility, Plausibility):
            raise MPCTypeError(f"plausibility must be a Plausibility or None, got {type(plausibility).__name__}")
        self.plausibility = Plausibility.from_bench(CylinderParams(), Ts) if plausibility is None else plausibility
        self.reset()

    @property
    def u_prev(self) -> float:
        """The last command returned (``u0`` before the first step)."""
        return self._u

    def reset(self, u0: float | None = None) -> None:
        """Forget the previous sample; optionally set a new bias ``u0``.

        Parameters
        ----------
        u0 : float or None, optional
            New bias command [V], finite and in ``[u_min, u_max]``; it replaces the
            constructor's for later steps and resets too. ``None`` (default) keeps it.

        Raises
        ------
        MPCValueError
            ``u0`` outside ``[u_min, u_max]`` or not finite (the controller is unchanged).
        """
        if u0 is not None:
            u0 = check_real("u0", u0)
            if not self.u_min <= u0 <= self.u_max:
                raise MPCValueError(f"u0 must lie in [u_min, u_max] = [{self.u_min}, {self.u_max}], got {u0}")
            self.u0 = u0
        self._u = self.u0
        self._prev: float | None = None     # previous y or e, per ``derivative``

    def set_applied(self, u: float) -> None:
        """Tell the controller the command the plant really has (a lost command over a
        link, or a friction wrapper that applied another); PD's command does not depend on
        its last one, so only :attr:`u_prev` changes.

        Parameters
        ----------
        u : float
            The command in force at the plant (V), finite and in ``[u_min, u_max]``.

        Raises
        ------
        MPCValueError, MPCTypeError
            ``u`` not a finite real in ``[u_min, u_max]``; the state is unchanged.
        """
        self._u = check_applied(u, self.u_min, self.u_max)

    def step(self, y: float, w: Any) -> float:
        """Return the clipped command for measurement ``y`` (mm) and setpoint ``w`` (mm).

        A non-finite ``y`` or ``w`` raises ``ValueError`` and leaves the state unchanged.

        Parameters
        ----------
        y : float
            Measured position [mm], finite and within
            :data:`mpc.plausibility.PLAUSIBLE_RANGE_MM` (±1e5 mm); otherwise
            :class:`~mpc.plausibility.BadMeasurementError` (a ``ValueError``), as
            :meth:`mpc.DMC.step`.
        w : float or array_like
            Setpoint [mm]: a finite scalar, or a non-empty setpoint window (as passed to
            :meth:`mpc.DMC.step`) of which the first element ``w(t+1)`` is used.

        Returns
        -------
        float
            Command [V] in ``[u_min, u_max]``.
        """
        y = check_measurement("y", y, PLAUSIBLE_RANGE_MM)
        w = first_setpoint(w)
        e = w - y
        track = y if self.derivative == "measurement" else e
        rate = 0.0 if self._prev is None else (track - self._prev) / self.Ts
        if self.derivative == "measurement":
            rate = -rate
        u = self.u0 + self.kp * e + self.kd * rate
        u = min(max(u, self.u_min), self.u_max)
        self._prev = track
        self._u = u
        return u

    def __repr__(self) -> str:
        return f"PD(kp={self.kp}, kd={self.kd}, u0={self.u0}, derivative={self.derivative!r})"
