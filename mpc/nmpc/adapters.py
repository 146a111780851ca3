"""Controllers with the ``step(y, w) -> u`` protocol of :func:`mpc.run_closed_loop` around a
:class:`~mpc.nmpc.NonlinearMPC`, which needs the plant state rather than the measurement.

* :class:`StateFeedbackNMPC` reads the simulator's true state (``plant.state``): the upper
  bound of what the NMPC can do.
* :class:`EstimatedStateNMPC` runs an :class:`~mpc.nmpc.ExtendedKalmanFilter` on the
  measured position (mm) and the command applied over the last sample: what a bench that
  measures the position only can do.

Offset-free: when the filter has a disturbance state (``disturbance_std``), its estimate of
the force disturbance F_d is passed to :meth:`NonlinearMPC.step`, which holds it constant
over the horizon (DMC's constant-disturbance assumption, paper eq 13). For state feedback
the *same* augmented filter is run on the simulator's full state
(:meth:`ExtendedKalmanFilter.update_state`): the NMPC still gets the true state and takes
only F_d from the filter. (Chosen over a hand-tuned observer on the velocity mismatch: one
disturbance model and one tuning, ``disturbance_std``, for both rows, with the Kalman gain
weighting the velocity and pressure prediction errors.) Against the simulator's stiction
the integral action removes the bias but hunts (stick, ramp, slip by about 1 mm): see
:mod:`mpc.experiments.comparison` for the measured figures.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import MPCTypeError, MPCValueError
from ..plausibility import PLAUSIBLE_RANGE_MM, Plausibility, check_measurement
from .ekf import ExtendedKalmanFilter
from .nmpc import NonlinearMPC

__all__ = ["StateFeedbackNMPC", "EstimatedStateNMPC"]


class _Adapter:
    def __init__(self, nmpc: NonlinearMPC) -> None:
        if not isinstance(nmpc, NonlinearMPC):
            raise MPCTypeError(f"nmpc must be a NonlinearMPC, got {type(nmpc).__name__}")
        self.nmpc = nmpc
        self._rule: Plausibility | None = None

    @property
    def p(self) -> int:
        """Horizon, so that ``run_closed_loop(..., preview=True)`` passes a preview."""
        return self.nmpc.horizon

    @property
    def u_prev(self) -> float:
        return self.nmpc.u_prev

    def set_applied(self, u: float) -> None:
        """The command the plant really has (:meth:`NonlinearMPC.set_applied`); the
        estimator's next prediction (EKF, disturbance filter) then uses it too.

        Parameters
        ----------
        u : float
            The command in force at the plant (V).
        """
        self.nmpc.set_applied(u)

    @property
    def u0(self) -> float:
        return self.nmpc.u0

    @property
    def plausibility(self) -> Plausibility:
        """The rule the loop's guards judge the measurements by: the NMPC's bench
        (:meth:`mpc.plausibility.Plausibility.from_bench` of its parameters and ``Ts``)."""
        if self._rule is None:
            self._rule = Plausibility.from_bench(self.nmpc.params, self.nmpc.Ts)
        return self._rule

    @property
    def last_record(self) -> Any:
        return self.nmpc.last_record


class StateFeedbackNMPC(_Adapter):
    """NMPC fed with the true state of a simulated plant (``plant.state``, SI units).

    With ``disturbance_filter`` (an :class:`ExtendedKalmanFilter` with a disturbance state)
    it is offset-free: the filter is updated with the full state and the command of the
    last sample, and its F_d estimate goes to the NMPC (module docstring).

    Parameters
    ----------
    nmpc : NonlinearMPC
        The controller.
    plant : object
        Anything with a ``state`` attribute (x [m], v [m/s], P1 [Pa], P2 [Pa]), e.g.
        :class:`plant.PneumaticCylinder`; the measurement ``y`` passed to :meth:`step` is
        not used.
    disturbance_filter : ExtendedKalmanFilter, optional
        Filter with a disturbance state (``disturbance_std`` given); None (default): the
        nominal model (F_d = 0), which leaves a steady-state error.

    Attributes
    ----------
    disturbances : list of float
        The F_d estimate (N) passed at each step (empty without a filter).
    """

    def __init__(self, nmpc: NonlinearMPC, plant: Any,
                 disturbance_filter: ExtendedKalmanFilter | None = None) -> None:
        super().__init__(nmpc)
        if not hasattr(plant, "state"):
            raise MPCTypeError(f"plant must have a state attribute, got {type(plant).__name__}")
        if disturbance_filter is not None:
            if not isinstance(disturbance_filter, ExtendedKalmanFilter):
                raise MPCTypeError("disturbance_filter must be an ExtendedKalmanFilter, got "
                                   f"{type(disturbance_filter).__name__}")
            if not disturbance_filter.has_disturbance:
                raise MPCValueError("disturbance_filter must have a disturbance state "
                                    "(ExtendedKalmanFilter(..., disturbance_std=...))")
        self.plant = plant
        self.disturbance_filter = disturbance_filter
        self._started = False
        self.disturbances: list[float] = []

    def step(self, y: float, w: Any) -> float:
        """Return the NMPC move for the plant's current state.

        Parameters
        ----------
        y : float
            Measured position in mm; ignored, since the state is read from the simulator.
        w : float or array_like
            Setpoint in mm, scalar or a length-``horizon`` preview.

        Returns
        -------
        float
            The command in V, within the hard limits.
        """
        state = self.plant.state
        d = 0.0
        if self.disturbance_filter is not None:
            self.disturbance_filter.update_state(state, self.nmpc.u_prev if self._started else None)
            self._started = True
            d = self.disturbance_filter.disturbance
            self.disturbances.append(d)
        return self.nmpc.step(state, w, disturbance=d)

    def __repr__(self) -> str:
        extra = ", offset-free" if self.disturbance_filter is not None else ""
        return f"NMPC({self.nmpc.solver}, state feedback{extra})"


class EstimatedStateNMPC(_Adapter):
    """NMPC fed with an EKF estimate built from the measured position only.

    Parameters
    ----------
    nmpc : NonlinearMPC
        The controller.
    ekf : ExtendedKalmanFilter
        The estimator; its first update has no prediction (no command applied yet), the
        following ones predict with the command returned by the previous :meth:`step`.

    Attributes
    ----------
    estimates : list of numpy.ndarray
        The state estimate used at each step (SI units).
    disturbances : list of float
        The F_d estimate (N) passed at each step (0 when the filter has no disturbance
        state).
    rejected : int
        Measurements the EKF was not corrected with: rejected by :attr:`plausibility` (a
        jump the bench cannot make from the last good one) or stand-ins a guard announced
        (``note_bad_sample``); the filter only predicts on those.
    """

    def __init__(self, nmpc: NonlinearMPC, ekf: ExtendedKalmanFilter) -> None:
        super().__init__(nmpc)
        if not isinstance(ekf, ExtendedKalmanFilter):
            raise MPCTypeError(f"ekf must be an ExtendedKalmanFilter, got {type(ekf).__name__}")
        self.ekf = ekf
        self._started = False
        self.estimates: list[np.ndarray] = []
        self.disturbances: list[float] = []
        self.rejected = 0
        self._held_next = False
        self._last_good: float | None = None
        self._gap = 1

    def note_bad_sample(self) -> None:
        """The next measurement passed to :meth:`step` is a stand-in for a bad sample: the
        EKF only predicts on it."""
        self._held_next = True

    def _trusted(self, y: float) -> bool:
        """Whether to correct the EKF with ``y`` (the rule and the guard's notice)."""
        held, self._held_next = self._held_next, False
        if not held and self.plausibility.reason(y, self._last_good, self._gap) is None:
            self._last_good, self._gap = y, 1
            return True
        self._gap += 1
        return False

    def step(self, y: float, w: Any) -> float:
        """Update the EKF with the measurement and the last command, then solve the NMPC.

        Parameters
        ----------
        y : float
            Measured position in mm, within :data:`mpc.plausibility.PLAUSIBLE_RANGE_MM`
            (else :class:`~mpc.plausibility.BadMeasurementError`). One the rule
            :attr:`plausibility` rejects is not used: the EKF predicts only.
        w : float or array_like
            Setpoint in mm, scalar or a length-``horizon`` preview.

        Returns
        -------
        float
            The command in V, within the hard limits.
        """
        y = check_measurement("y", y, PLAUSIBLE_RANGE_MM)
        if self._trusted(y) or not self._started:
            est = self.ekf.update(y, self.nmpc.u_prev if self._started else None)
        else:
            self.rejected += 1
            est = self.ekf.predict(self.nmpc.u_prev)
        self._started = True
        self.estimates.append(est.copy())
        d = self.ekf.disturbance
        self.disturbances.append(d)
        return self.nmpc.step(est, w, disturbance=d)

    def __repr__(self) -> str:
        return f"NMPC({self.nmpc.solver}, EKF)"
