"""The NMPC's estimators: where the state it starts its prediction from comes from.

:class:`~mpc.nmpc.NonlinearMPC` predicts from the plant's state (x, v, P1, P2); the bench
measures the position only. The estimator is the controller's peer, in the manner of
do-mpc's ``estimator`` (``StateFeedback``, ``EKF``): ``NonlinearMPC(..., estimator=...)``
turns each measurement ``y`` (mm) into the state and the force disturbance the OCP starts
from, so that ``NonlinearMPC.step(y, w) -> u`` is a :class:`mpc.Controller` like the others.

* :class:`StateFeedback` reads the state of a plant that exposes it (``plant.state``, the
  simulator): the upper bound of what the NMPC can do.
* :class:`EKFEstimator` runs an :class:`~mpc.nmpc.ExtendedKalmanFilter` on the measured
  position and the command applied over the last sample, and skips the correction on a
  measurement the bench's plausibility rule rejects (or a guard's stand-in): what a bench
  that measures the position only can do.

Offset-free: when a filter has a disturbance state (``disturbance_std``), its estimate of
the force disturbance F_d goes to the OCP, which holds it constant over the horizon (DMC's
constant-disturbance assumption, paper eq 13). For state feedback the *same* augmented
filter runs on the simulator's full state (:meth:`ExtendedKalmanFilter.update_state`): the
NMPC still gets the true state and takes only F_d from the filter (one disturbance model and
one tuning, ``disturbance_std``, for both estimators).

The sampling period has one owner, the NMPC: a filter built without ``Ts`` takes the
controller's when the controller is built (:meth:`ExtendedKalmanFilter.bind_period`); one
built with another ``Ts`` is refused with both periods named.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from plant.protocol import ExposesState

from ..errors import MPCTypeError, MPCValueError
from ..plausibility import PLAUSIBLE_RANGE_MM, Plausibility, check_measurement
from .ekf import ExtendedKalmanFilter

__all__ = ["Estimator", "StateFeedback", "EKFEstimator", "as_estimator"]


@runtime_checkable
class Estimator(Protocol):
    """What :class:`~mpc.nmpc.NonlinearMPC` asks of its estimator."""

    def bind(self, params: Any, Ts: float) -> None:
        """Adopt the controller's bench and sampling period (a filter's own ``Ts`` is checked).

        Parameters
        ----------
        params : plant.CylinderParams
            The controller's bench parameters.
        Ts : float
            The controller's sampling period in s.
        """

    def estimate(self, y: float, u_applied: float) -> tuple[np.ndarray, float]:
        """The state and the force disturbance the OCP starts from at this sample.

        Parameters
        ----------
        y : float
            Measured position in mm.
        u_applied : float
            Command held over the sample that just ended, V (the first call has none yet).

        Returns
        -------
        tuple of numpy.ndarray and float
            (x [m], v [m/s], P1 [Pa], P2 [Pa]) and F_d [N].
        """

    def reset(self) -> None:
        """Forget the history: the next :meth:`estimate` is the first."""

    def note_bad_sample(self) -> None:
        """The next measurement is a guard's stand-in for a bad sample."""


def _check_filter(name: str, f: Any, need_disturbance: bool) -> ExtendedKalmanFilter:
    if not isinstance(f, ExtendedKalmanFilter):
        raise MPCTypeError(f"{name} must be an ExtendedKalmanFilter, got {type(f).__name__}")
    if need_disturbance and not f.has_disturbance:
        raise MPCValueError(f"{name} must have a disturbance state (ExtendedKalmanFilter(..., disturbance_std=...))")
    return f


class StateFeedback:
    """The state of a plant that exposes it (``plant.state``, SI units), e.g. the simulator.

    With ``disturbance_filter`` (an :class:`ExtendedKalmanFilter` with a disturbance state)
    the NMPC is offset-free: the filter is corrected with the full state and predicted with
    the command of the last sample, and its F_d estimate goes to the OCP (module docstring).

    Parameters
    ----------
    plant : object
        Anything with a ``state`` attribute (x [m], v [m/s], P1 [Pa], P2 [Pa]), e.g.
        :class:`plant.PneumaticCylinder`; the measurement ``y`` is not used.
    disturbance_filter : ExtendedKalmanFilter, optional
        Filter with a disturbance state; None (default): the nominal model (F_d = 0), which
        leaves a steady-state error. Build it without ``Ts``: it takes the NMPC's.

    Attributes
    ----------
    disturbances : list of float
        The F_d estimate (N) at each step (empty without a filter).
    """

    def __init__(self, plant: Any, disturbance_filter: ExtendedKalmanFilter | None = None) -> None:
        if not isinstance(plant, ExposesState):
            raise MPCTypeError(f"plant must have a state attribute, got {type(plant).__name__}")
        if disturbance_filter is not None:
            _check_filter("disturbance_filter", disturbance_filter, need_disturbance=True)
        self.plant = plant
        self.disturbance_filter = disturbance_filter
        self.reset()

    def bind(self, params: Any, Ts: float) -> None:
        """Give the disturbance filter the controller's sampling period (see the module docstring).

        Parameters
        ----------
        params : plant.CylinderParams
            The controller's bench (unused: the state is read, not estimated).
        Ts : float
            The controller's sampling period in s.
        """
        if self.disturbance_filter is not None:
            self.disturbance_filter.bind_period(Ts, owner="NonlinearMPC")

    def bind_offset(self, offset: float) -> None:
        """The actuation offset ``D`` (s) of the loop: the state is read at the sample, so only
        the disturbance filter's prediction splits the sample at ``D``
        (:meth:`ExtendedKalmanFilter.bind_offset`).

        Parameters
        ----------
        offset : float
            ``D`` (s).
        """
        if self.disturbance_filter is not None:
            self.disturbance_filter.bind_offset(offset)

    def reset(self) -> None:
        """Forget the history (the filter restarts from its initial guess)."""
        self._started = False
        self._u_last: float | None = None
        self.disturbances: list[float] = []
        if self.disturbance_filter is not None:
            self.disturbance_filter.reset()

    def note_bad_sample(self) -> None:
        """Nothing to do: the measurement is not used."""

    def estimate(self, y: float, u_applied: float) -> tuple[np.ndarray, float]:
        """The plant's state, and F_d from the filter (0 without one).

        Parameters
        ----------
        y : float
            Measured position in mm (unused).
        u_applied : float
            Command held over the sample that just ended, V (unused on the first call).

        Returns
        -------
        tuple of numpy.ndarray and float
        """
        state = np.asarray(self.plant.state, dtype=float).copy()
        d = 0.0
        if self.disturbance_filter is not None:
            self.disturbance_filter.update_state(state, u_applied if self._started else None, self._u_last)
            d = self.disturbance_filter.disturbance
            self.disturbances.append(d)
        self._started = True
        self._u_last = float(u_applied)
        return state, d

    def __repr__(self) -> str:
        return "state feedback" + (", offset-free" if self.disturbance_filter is not None else "")


class EKFEstimator:
    """The state estimated by an :class:`ExtendedKalmanFilter` from the measured position.

    Parameters
    ----------
    ekf : ExtendedKalmanFilter
        The filter; its first update has no prediction (no command applied yet), the
        following ones predict with the command in force over the last sample. Build it
        without ``Ts``: it takes the NMPC's.

    Attributes
    ----------
    ekf : ExtendedKalmanFilter
    estimates : list of numpy.ndarray
        The state estimate at each step (SI units).
    disturbances : list of float
        The F_d estimate (N) at each step (0 when the filter has no disturbance state).
    rejected : int
        Measurements the EKF was not corrected with: rejected by the bench's plausibility
        rule (a jump the bench cannot make from the last good one) or stand-ins a guard
        announced (:meth:`note_bad_sample`); the filter only predicts on those.
    """

    def __init__(self, ekf: ExtendedKalmanFilter) -> None:
        self.ekf = _check_filter("ekf", ekf, need_disturbance=False)
        self._rule: Plausibility | None = None
        self.reset()

    def bind(self, params: Any, Ts: float) -> None:
        """Give the filter the controller's sampling period and take the bench's rule.

        Parameters
        ----------
        params : plant.CylinderParams
            The controller's bench (:meth:`mpc.plausibility.Plausibility.from_bench`).
        Ts : float
            The controller's sampling period in s.
        """
        self.ekf.bind_period(Ts, owner="NonlinearMPC")
        self._rule = Plausibility.from_bench(params, Ts)

    def bind_offset(self, offset: float) -> None:
        """The actuation offset ``D`` (s) of the loop: each sample is predicted with the
        command before the last one over its first ``D`` (the one this estimator was given
        at the previous sample) and the last one after (:meth:`ExtendedKalmanFilter.bind_offset`).

        Parameters
        ----------
        offset : float
            ``D`` (s).
        """
        self.ekf.bind_offset(offset)

    def reset(self) -> None:
        """Forget the history: the filter restarts from its initial guess."""
        self.ekf.reset()
        self._started = False
        self._u_last: float | None = None
        self.estimates: list[np.ndarray] = []
        self.disturbances: list[float] = []
        self.rejected = 0
        self._held_next = False
        self._last_good: float | None = None
        self._gap = 1

    def note_bad_sample(self) -> None:
        """The next measurement is a stand-in for a bad sample: the EKF only predicts on it."""
        self._held_next = True

    def _trusted(self, y: float) -> bool:
        """Whether to correct the EKF with ``y`` (the rule and the guard's notice)."""
        held, self._held_next = self._held_next, False
        if not held and (self._rule is None or self._rule.reason(y, self._last_good, self._gap) is None):
            self._last_good, self._gap = y, 1
            return True
        self._gap += 1
        return False

    def estimate(self, y: float, u_applied: float) -> tuple[np.ndarray, float]:
        """Update the EKF with the measurement and the last command.

        Parameters
        ----------
        y : float
            Measured position in mm, within :data:`mpc.plausibility.PLAUSIBLE_RANGE_MM`
            (else :class:`~mpc.plausibility.BadMeasurementError`).
        u_applied : float
            Command held over the sample that just ended, V (unused on the first call).

        Returns
        -------
        tuple of numpy.ndarray and float
        """
        y = check_measurement("y", y, PLAUSIBLE_RANGE_MM)
        if self._trusted(y) or not self._started:
            est = self.ekf.update(y, u_applied if self._started else None, self._u_last)
        else:
            self.rejected += 1
            est = self.ekf.predict(u_applied, self._u_last)
        self._started = True
        self._u_last = float(u_applied)
        self.estimates.append(est.copy())
        d = self.ekf.disturbance
        self.disturbances.append(d)
        return est, d

    def __repr__(self) -> str:
        return "EKF"


def as_estimator(estimator: Any) -> Estimator | None:
    """The ``estimator`` argument of :class:`~mpc.nmpc.NonlinearMPC` as an :class:`Estimator`.

    Parameters
    ----------
    estimator : Estimator, ExtendedKalmanFilter or None
        An estimator (:class:`StateFeedback`, :class:`EKFEstimator` or one of your own with
        the :class:`Estimator` methods), a bare filter (wrapped in :class:`EKFEstimator`),
        or None (no estimator: the controller is stepped with state vectors only).

    Returns
    -------
    Estimator or None

    Raises
    ------
    MPCTypeError
        Anything else.
    """
    if estimator is None or isinstance(estimator, Estimator):
        return estimator
    if isinstance(estimator, ExtendedKalmanFilter):
        return EKFEstimator(estimator)
    raise MPCTypeError("estimator must be 'ekf', an ExtendedKalmanFilter, StateFeedback(plant), an "
                       f"EKFEstimator, an object with the Estimator methods or None, got {type(estimator).__name__}")
