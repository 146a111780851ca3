"""Controllers with the ``step(y, w) -> u`` protocol of :func:`mpc.run_closed_loop` around a
:class:`~mpc.nmpc.NonlinearMPC`, which needs the plant state rather than the measurement.

* :class:`StateFeedbackNMPC` reads the simulator's true state (``plant.state``): the upper
  bound of what the NMPC can do.
* :class:`EstimatedStateNMPC` runs an :class:`~mpc.nmpc.ExtendedKalmanFilter` on the
  measured position (mm) and the command applied over the last sample: what a bench that
  measures the position only can do.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import MPCTypeError
from .ekf import ExtendedKalmanFilter
from .nmpc import NonlinearMPC

__all__ = ["StateFeedbackNMPC", "EstimatedStateNMPC"]


class _Adapter:
    def __init__(self, nmpc: NonlinearMPC) -> None:
        if not isinstance(nmpc, NonlinearMPC):
            raise MPCTypeError(f"nmpc must be a NonlinearMPC, got {type(nmpc).__name__}")
        self.nmpc = nmpc

    @property
    def p(self) -> int:
        """Horizon, so that ``run_closed_loop(..., preview=True)`` passes a preview."""
        return self.nmpc.horizon

    @property
    def u_prev(self) -> float:
        return self.nmpc.u_prev

    @property
    def u0(self) -> float:
        return self.nmpc.u0

    @property
    def last_record(self) -> Any:
        return self.nmpc.last_record


class StateFeedbackNMPC(_Adapter):
    """NMPC fed with the true state of a simulated plant (``plant.state``, SI units).

    Parameters
    ----------
    nmpc : NonlinearMPC
        The controller.
    plant : object
        Anything with a ``state`` attribute (x [m], v [m/s], P1 [Pa], P2 [Pa]), e.g.
        :class:`plant.PneumaticCylinder`; the measurement ``y`` passed to :meth:`step` is
        not used.
    """

    def __init__(self, nmpc: NonlinearMPC, plant: Any) -> None:
        super().__init__(nmpc)
        if not hasattr(plant, "state"):
            raise MPCTypeError(f"plant must have a state attribute, got {type(plant).__name__}")
        self.plant = plant

    def step(self, y: float, w: Any) -> float:
        """Return the NMPC move for the plant's current state (``y`` is ignored)."""
        return self.nmpc.step(self.plant.state, w)

    def __repr__(self) -> str:
        return f"NMPC({self.nmpc.solver}, state feedback)"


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
    """

    def __init__(self, nmpc: NonlinearMPC, ekf: ExtendedKalmanFilter) -> None:
        super().__init__(nmpc)
        if not isinstance(ekf, ExtendedKalmanFilter):
            raise MPCTypeError(f"ekf must be an ExtendedKalmanFilter, got {type(ekf).__name__}")
        self.ekf = ekf
        self._started = False
        self.estimates: list[np.ndarray] = []

    def step(self, y: float, w: Any) -> float:
        """Update the EKF with ``y`` (mm) and the last command, then solve the NMPC."""
        est = self.ekf.update(y, self.nmpc.u_prev if self._started else None)
        self._started = True
        self.estimates.append(est.copy())
        return self.nmpc.step(est, w)

    def __repr__(self) -> str:
        return f"NMPC({self.nmpc.solver}, EKF)"
