"""A plant seen through the inverse of its friction dead band: the bench a tracking model is
identified on.

The linear step-response model of paper eqs 11-13 is fitted to experiments on the bench as
it is, dry friction included: the excitation's ±1.5 V spend part of their swing crossing the
friction band (about ±0.7 V around neutral, :func:`identification.estimate_dead_band`), so
the identified velocity gain is that of the band-laden plant, well below the gain of the
plant whose friction is compensated. A controller that adds the friction compensation
itself (:class:`mpc.PathFeedforward`) drives the compensated plant, so its model should be
that plant's: this wrapper adds ``band·tanh((u − neutral)/width)`` to every command before
the bench receives it (the classical dead-zone inverse, Tao & Kokotović 1994), clipped to the
command range, and :func:`identification.identify_plant` run on it identifies the
compensated plant.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import check_positive, check_real
from ..errors import MPCTypeError, MPCValueError
from ..protocol import Plant

__all__ = ["DeadZoneInverse", "band_half_width", "per_axis_amplitudes"]


def per_axis_amplitudes(name: str, value: float | ArrayLike, n: int) -> np.ndarray:
    """One amplitude per axis (V): a number for every axis or ``n`` numbers, finite, ``>= 0``.

    Parameters
    ----------
    name : str
        The argument's name, for the error message.
    value : float or array_like
        The amplitude(s).
    n : int
        Number of axes.
    """
    try:
        amp = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    except (TypeError, ValueError) as exc:
        raise MPCValueError(f"{name} must be one amplitude or one per axis ({n}) in V, got {value!r}") from exc
    if not np.all(np.isfinite(amp)) or np.any(amp < 0.0):
        raise MPCValueError(f"{name} must be finite and >= 0 V per axis, got {value!r}")
    return amp


def band_half_width(lower: float, upper: float, neutral: float = 5.0) -> float:
    """Half the width of a dead band around ``neutral`` (V): the amplitude its inverse adds.

    Parameters
    ----------
    lower, upper : float
        The band's sides (V), ``lower < neutral < upper`` (a
        :class:`identification.DeadBand`'s ``lower`` and ``upper``).
    neutral : float, optional
        The neutral command (V). Default 5.
    """
    lo, hi, n = check_real("lower", lower), check_real("upper", upper), check_real("neutral", neutral)
    if not lo < n < hi:
        raise MPCValueError(f"the band must surround neutral = {n!r} V: lower < neutral < upper, got "
                            f"lower = {lo!r}, upper = {hi!r}")
    return 0.5 * (hi - lo)


class DeadZoneInverse:
    """A plant whose commands get the dead-zone inverse added (module docstring).

    One axis (``step(u, Ts)``, a float) or a multi-axis bench (``step(u)``, a vector; the
    wrapper then has the bench's ``n_axes``).

    Parameters
    ----------
    plant : object
        The bench (:class:`plant.Plant` protocol).
    band : float or array_like
        Amplitude per axis (V, ``>= 0``): the half-width of the friction band.
    neutral : float, optional
        The command of no motion (V). Default 5.
    width : float, optional
        Command offset from neutral (V, ``> 0``) at which the inverse reaches ``tanh(1)`` of
        its amplitude (a smooth sign). Default 0.05.
    u_min, u_max : float, optional
        The command range the result is clipped to (V). Default 0 and 10.
    """

    def __init__(self, plant: Any, band: float | ArrayLike, neutral: float = 5.0, width: float = 0.05,
                 u_min: float = 0.0, u_max: float = 10.0) -> None:
        if not isinstance(plant, Plant):
            raise MPCTypeError(f"plant must satisfy the plant protocol (Ts, step, reset), got {type(plant).__name__}")
        self.plant = plant
        n = int(getattr(plant, "n_axes", 1))
        if hasattr(plant, "n_axes"):
            self.n_axes = n
        self.band = per_axis_amplitudes("band", band, n)
        self.neutral = check_real("neutral", neutral)
        self.width = check_positive("width", width, unit="V")
        self.u_min, self.u_max = check_real("u_min", u_min), check_real("u_max", u_max)
        if not self.u_min < self.u_max:
            raise MPCValueError(f"u_min must be < u_max, got {u_min!r} and {u_max!r}")

    @property
    def Ts(self) -> float:
        """The bench's sampling period (s)."""
        return float(self.plant.Ts)

    def command(self, u: ArrayLike) -> np.ndarray:
        """What the bench receives for the commands ``u`` (V), one per axis.

        Parameters
        ----------
        u : float or array_like
            Commands (V), finite.
        """
        v = np.atleast_1d(np.asarray(u, dtype=float))
        if v.shape != self.band.shape or not np.all(np.isfinite(v)):
            raise MPCValueError(f"u must be {self.band.size} finite command(s) (V), got {u!r}")
        return np.clip(v + self.band * np.tanh((v - self.neutral) / self.width), self.u_min, self.u_max)

    def step(self, u: Any, Ts: float | None = None) -> Any:
        """One sample of the bench with the inverse added to ``u``.

        Parameters
        ----------
        u : float or array_like
            Command(s) (V).
        Ts : float or None, optional
            Passed on to a one-axis bench's ``step(u, Ts)`` (default: its own).
        """
        cmd = self.command(u)
        if hasattr(self, "n_axes"):
            return self.plant.step(cmd)
        return self.plant.step(float(cmd[0]), self.Ts if Ts is None else Ts)

    def reset(self, *args: Any, **kwargs: Any) -> Any:
        """Reset the bench (its own arguments)."""
        return self.plant.reset(*args, **kwargs)

    def measure(self) -> Any:
        """The bench's measurement without stepping (mm)."""
        return self.plant.measure()

    def __repr__(self) -> str:
        return f"DeadZoneInverse({self.plant!r}, band={self.band.tolist()})"
