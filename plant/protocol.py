"""The plant protocol: what a runner needs of a bench, simulated or real.

A runner (:func:`mpc.run_closed_loop`, :func:`mpc.run_remote`), the identification
experiments and the guards reach a plant only through this protocol, so a hardware driver,
the UDP link or the OPC UA link can stand in for the simulator. The plant owns its sampling
period: ``step(u)`` holds ``u`` for ``Ts`` seconds (zero-order hold) and returns the
measurement after it.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

__all__ = ["Plant", "MeasuredPlant", "ExposesState"]


@runtime_checkable
class Plant(Protocol):
    """A bench stepped one sample at a time at its own sampling period.

    Attributes
    ----------
    Ts : float
        The sampling period (s) one :meth:`step` holds the command for.
    """

    @property
    def Ts(self) -> float:
        """Sampling period (s)."""
        ...

    def step(self, u: Any) -> Any:
        """Hold the command for one sample and return the measurement after it (mm).

        Parameters
        ----------
        u : float or array_like
            The command (V); one value per axis on a multi-axis bench.
        """
        ...

    def reset(self) -> None:
        """Back to the initial state."""
        ...


@runtime_checkable
class MeasuredPlant(Plant, Protocol):
    """A plant that can be read without stepping (the measurement of sample 0)."""

    def measure(self) -> Any:
        """The current measurement (mm), without advancing time."""
        ...


@runtime_checkable
class ExposesState(Protocol):
    """A simulated plant whose full state can be read (state feedback for the NMPC)."""

    @property
    def state(self) -> Any:
        """The state vector (SI units)."""
        ...
