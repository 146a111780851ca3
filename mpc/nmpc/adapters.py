"""Deprecated: the adapters that made :class:`~mpc.nmpc.NonlinearMPC` a ``step(y, w)`` controller.

``NonlinearMPC`` now takes its estimator as a peer (``estimator=``, :mod:`.estimators`) and is
itself a :class:`mpc.Controller`. The two names stay for one release as factories that warn
(``DeprecationWarning``) and return the controller they were given, with the estimator the
adapter used to run:

* ``StateFeedbackNMPC(nmpc, plant, filt)`` is ``nmpc.estimator = StateFeedback(plant, filt)``;
* ``EstimatedStateNMPC(nmpc, ekf)`` is ``nmpc.estimator = EKFEstimator(ekf)``.
"""

from __future__ import annotations

import warnings
from typing import Any

from ..errors import MPCTypeError
from .ekf import ExtendedKalmanFilter
from .estimators import EKFEstimator, StateFeedback
from .nmpc import NonlinearMPC

__all__ = ["StateFeedbackNMPC", "EstimatedStateNMPC"]


def _with_estimator(old: str, new: str, nmpc: Any, estimator: Any) -> NonlinearMPC:
    warnings.warn(f"{old} is deprecated and goes in the next release: NonlinearMPC takes its estimator, "
                  f"NonlinearMPC(..., estimator={new}) (or nmpc.estimator = {new})",
                  DeprecationWarning, stacklevel=3)
    if not isinstance(nmpc, NonlinearMPC):
        raise MPCTypeError(f"nmpc must be a NonlinearMPC, got {type(nmpc).__name__}")
    nmpc.estimator = estimator
    return nmpc


def StateFeedbackNMPC(nmpc: NonlinearMPC, plant: Any,  # noqa: N802 - the deprecated class name
                      disturbance_filter: ExtendedKalmanFilter | None = None) -> NonlinearMPC:
    """Deprecated: ``nmpc`` with ``estimator=StateFeedback(plant, disturbance_filter)``.

    Parameters
    ----------
    nmpc : NonlinearMPC
        The controller (its estimator is replaced).
    plant : object
        Anything with a ``state`` attribute (:class:`~mpc.nmpc.estimators.StateFeedback`).
    disturbance_filter : ExtendedKalmanFilter, optional
        Filter with a disturbance state, for offset-free control.

    Returns
    -------
    NonlinearMPC
        ``nmpc`` itself.
    """
    return _with_estimator("StateFeedbackNMPC", "StateFeedback(plant, disturbance_filter)", nmpc,
                           StateFeedback(plant, disturbance_filter))


def EstimatedStateNMPC(nmpc: NonlinearMPC, ekf: ExtendedKalmanFilter) -> NonlinearMPC:  # noqa: N802
    """Deprecated: ``nmpc`` with ``estimator=EKFEstimator(ekf)``.

    Parameters
    ----------
    nmpc : NonlinearMPC
        The controller (its estimator is replaced).
    ekf : ExtendedKalmanFilter
        The filter (:class:`~mpc.nmpc.estimators.EKFEstimator`).

    Returns
    -------
    NonlinearMPC
        ``nmpc`` itself.
    """
    return _with_estimator("EstimatedStateNMPC", "ekf", nmpc, EKFEstimator(ekf))
