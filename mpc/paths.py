"""Time-parametrised paths with preview: references a controller sees over its horizon.

A path is a callable ``t ↦ w(t)`` (mm) like any reference of :func:`mpc.run_closed_loop`,
with what a tracking run needs besides: ``ny`` (the number of axes), ``preview = True`` (the
runner passes ``w(t+Ts) … w(t+p·Ts)``, not the setpoint held), ``duration`` (whole periods)
and ``transient`` (the first period, left out of the tracking and contour figures). A path
of two or more axes also measures the *contour error* of a trajectory, its distance to the
path (:meth:`CircleReference.contour_error`), which the error normal to the path is and the
error along it (a lag behind the moving setpoint) is not.

:func:`polyline_distance` measures the distance to any path sampled as a polyline, by
brute force; it is the independent answer the analytic distances are tested against, and
the contour error of paths without a closed form.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ._validation import check_positive, check_real
from .errors import MPCValueError

__all__ = ["SineReference", "CircleReference", "polyline_distance"]


class _Periodic:
    """What every periodic path shares: ``period`` and ``cycles`` checked, the run's
    ``duration`` and the ``transient`` (the first period) left out of the figures."""

    period: float
    cycles: int

    def _check_period(self) -> None:
        object.__setattr__(self, "period", check_positive("period", self.period, unit="s"))
        c = self.cycles
        if isinstance(c, bool) or not isinstance(c, (int, np.integer)) or not 1 <= c <= 10_000:
            raise MPCValueError(f"cycles must be an int in [1, 10000], got {c!r}")
        object.__setattr__(self, "cycles", int(c))

    @property
    def duration(self) -> float:
        """``cycles`` periods, s."""
        return self.cycles * self.period

    @property
    def transient(self) -> float:
        """The first period (s), left out of the tracking and contour figures."""
        return self.period


@dataclass(frozen=True)
class SineReference(_Periodic):
    """One axis following ``w(t) = center + amplitude·sin(2π t / period)``, with preview.

    Parameters
    ----------
    center : float
        Middle of the motion (mm), finite.
    amplitude : float
        Half the peak-to-peak motion (mm), ``> 0``.
    period : float
        Period (s), ``> 0``: the feed rate is ``2π·amplitude/period`` mm/s at the centre.
    cycles : int, optional
        Periods in :attr:`duration`, 1..10000. Default 3.

    Attributes
    ----------
    ny : int
        1.
    preview : bool
        True: the runner hands the controller the setpoints over its horizon.
    """

    center: float
    amplitude: float
    period: float
    cycles: int = 3
    ny = 1
    preview = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", check_real("center", self.center))
        object.__setattr__(self, "amplitude", check_positive("amplitude", self.amplitude, unit="mm"))
        self._check_period()

    @property
    def peak_speed(self) -> float:
        """The largest speed along the path, ``2π·amplitude/period`` (mm/s)."""
        return 2.0 * math.pi * self.amplitude / self.period

    def __call__(self, t: float | ArrayLike) -> float | np.ndarray:
        out = self.center + self.amplitude * np.sin(2.0 * math.pi * np.asarray(t, dtype=float) / self.period)
        return float(out) if np.ndim(out) == 0 else out


@dataclass(frozen=True)
class CircleReference(_Periodic):
    """Two axes following a circle at constant speed, with preview.

    ``w(t) = center + r·(cos θ, sin θ)``, ``θ = start_angle + 2π t / period`` (anticlockwise;
    ``r = diameter / 2``).

    Parameters
    ----------
    center : (float, float)
        Centre of the circle (mm), finite.
    diameter : float
        Diameter (mm), ``> 0``.
    period : float
        Time of one revolution (s), ``> 0``; the feed rate is ``π·diameter/period`` mm/s.
    cycles : int, optional
        Revolutions in :attr:`duration`, 1..10000. Default 3.
    start_angle : float, optional
        Angle of the start point (rad), finite. Default 0 (the point right of the centre).

    Attributes
    ----------
    ny : int
        2.
    preview : bool
        True: the runner hands the controller the setpoints over its horizon.
    """

    center: tuple[float, float]
    diameter: float
    period: float
    cycles: int = 3
    start_angle: float = 0.0
    ny = 2
    preview = True

    def __post_init__(self) -> None:
        c = tuple(np.asarray(self.center, dtype=float).ravel())
        if len(c) != 2:
            raise MPCValueError(f"center must be a pair (x, y) in mm, got {self.center!r}")
        object.__setattr__(self, "center", (check_real("center[0]", c[0]), check_real("center[1]", c[1])))
        object.__setattr__(self, "diameter", check_positive("diameter", self.diameter, unit="mm"))
        self._check_period()
        object.__setattr__(self, "start_angle", check_real("start_angle", self.start_angle))

    @property
    def radius(self) -> float:
        """``diameter / 2``, mm."""
        return 0.5 * self.diameter

    @property
    def feed_rate(self) -> float:
        """Speed along the path, ``π·diameter/period`` (mm/s)."""
        return math.pi * self.diameter / self.period

    def __call__(self, t: float | ArrayLike) -> np.ndarray:
        th = self.start_angle + 2.0 * math.pi * np.asarray(t, dtype=float) / self.period
        out = np.stack([self.center[0] + self.radius * np.cos(th), self.center[1] + self.radius * np.sin(th)], axis=-1)
        return out

    def contour_error(self, y: ArrayLike) -> np.ndarray:
        """Distance of each point to the circle, ``| ‖y − center‖ − r |`` (mm).

        Parameters
        ----------
        y : array_like, shape (n, 2) or (2,)
            Positions (mm).
        """
        pts = _points(y)
        return np.abs(np.hypot(pts[:, 0] - self.center[0], pts[:, 1] - self.center[1]) - self.radius)

    def sampled(self, n: int = 2000) -> np.ndarray:
        """The circle as a closed polyline of ``n`` segments, shape ``(n + 1, 2)``.

        Parameters
        ----------
        n : int, optional
            Number of segments, ``>= 3``. Default 2000.
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 3:
            raise MPCValueError(f"n must be an int >= 3, got {n!r}")
        return self(np.linspace(0.0, self.period, int(n) + 1))


def _points(y: ArrayLike) -> np.ndarray:
    pts = np.atleast_2d(np.asarray(y, dtype=float))
    if pts.ndim != 2 or pts.shape[1] != 2 or not np.all(np.isfinite(pts)):
        raise MPCValueError(f"y must be finite positions of shape (n, 2) (mm), got shape {np.shape(y)}")
    return pts


def polyline_distance(y: ArrayLike, path: ArrayLike) -> np.ndarray:
    """Distance of each point to a polyline, by brute force over all its segments (mm).

    Parameters
    ----------
    y : array_like, shape (n, d)
        Points.
    path : array_like, shape (k, d)
        Vertices of the polyline in order, ``k >= 2``.

    Returns
    -------
    numpy.ndarray, shape (n,)
        ``min`` over the segments of the distance to the nearest point of the segment.
    """
    P = np.asarray(path, dtype=float)
    pts = np.atleast_2d(np.asarray(y, dtype=float))
    if P.ndim != 2 or P.shape[0] < 2 or pts.shape[1] != P.shape[1]:
        raise MPCValueError(f"path must be (k >= 2, d) vertices matching y's d, got {P.shape} and {pts.shape}")
    a, b = P[:-1], P[1:]
    ab = b - a
    len2 = np.maximum(np.einsum("kd,kd->k", ab, ab), 1e-300)
    out = np.empty(pts.shape[0])
    for i, q in enumerate(pts):
        s = np.clip(np.einsum("kd,kd->k", q - a, ab) / len2, 0.0, 1.0)
        near = a + s[:, None] * ab
        out[i] = float(np.sqrt(np.min(np.einsum("kd,kd->k", q - near, q - near))))
    return out
