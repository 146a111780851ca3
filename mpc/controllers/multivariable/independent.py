"""Independent axis controllers as one multi-axis controller: the baseline the multivariable
DMC is compared with (each axis sees only its own error; no cross terms, no contour)."""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike

from ...errors import MPCTypeError, MPCValueError
from ...protocol import Controller, CountsFallbacks, Previews

__all__ = ["IndependentAxes"]



def _horizon(controller: Any, default: int) -> int:
    """The controller's prediction horizon (:class:`mpc.protocol.Previews`), else ``default``."""
    return int(controller.p) if isinstance(controller, Previews) else default

class IndependentAxes:
    """One single-axis controller per axis behind the multi-axis controller interface.

    Parameters
    ----------
    controllers : sequence of object
        One controller per axis (``step(y, w) -> u``, ``u_prev``, ``Ts``, ``reset``,
        ``set_applied``), all of one ``Ts``; axis j gets output j and drives input j.

    Attributes
    ----------
    nu, ny : int
        Number of axes.
    p : int
        The longest horizon: the preview handed to the runner's controllers; each axis
        gets its own column, cut to its own horizon.
    """

    def __init__(self, controllers: Sequence[Any]) -> None:
        ctls = tuple(controllers)
        if len(ctls) < 2:
            raise MPCValueError(f"controllers must hold one controller per axis (>= 2), got {len(ctls)}")
        for c in ctls:
            if not isinstance(c, Controller):
                raise MPCTypeError(f"each controller must satisfy mpc.Controller, got {type(c).__name__}")
        periods = {float(c.Ts) for c in ctls}
        if len(periods) != 1:
            raise MPCValueError(f"the controllers must share one Ts, got {sorted(periods)}")
        self.controllers = ctls
        self.nu = self.ny = len(ctls)
        self._Ts = periods.pop()
        self.p = max(_horizon(c, 1) for c in ctls)

    @property
    def Ts(self) -> float:
        """Sampling period (s)."""
        return self._Ts

    @property
    def u_prev(self) -> np.ndarray:
        """Every axis's command in force (V)."""
        return np.array([float(c.u_prev) for c in self.controllers])

    @property
    def fallback_count(self) -> int:
        """Fallback steps summed over the axes."""
        return sum(int(c.fallback_count or 0) for c in self._counting())

    @property
    def relaxed_count(self) -> int:
        """Relaxed steps summed over the axes."""
        return sum(int(c.relaxed_count or 0) for c in self._counting())

    @property
    def relaxed_excursion_max(self) -> float:
        """The worst predicted excursion of the axes' relaxed plans (mm)."""
        return max((float(c.relaxed_excursion_max or 0.0) for c in self._counting()), default=0.0)

    def _counting(self) -> list[Any]:
        return [c for c in self.controllers if isinstance(c, CountsFallbacks)]

    def step(self, y: ArrayLike, w: Any) -> np.ndarray:
        """Each axis's command from its own measurement and setpoints.

        Parameters
        ----------
        y : array_like, shape (ny,)
            Measurements (mm).
        w : array_like
            Setpoints ``(ny,)`` or the preview ``(p, ny)`` (mm).
        """
        yv = np.asarray(y, dtype=float).reshape(-1)
        wv = np.asarray(w, dtype=float)
        if yv.shape != (self.ny,) or wv.shape not in ((self.ny,), (self.p, self.ny)):
            raise MPCValueError(f"y must have {self.ny} values and w shape ({self.ny},) or ({self.p}, {self.ny}), "
                                f"got {yv.shape} and {wv.shape}")
        out = np.empty(self.nu)
        for j, c in enumerate(self.controllers):
            wj = float(wv[j]) if wv.ndim == 1 else wv[: _horizon(c, self.p), j]
            out[j] = float(c.step(float(yv[j]), wj))
        return out

    def reset(self) -> None:
        """Reset every axis's controller."""
        for c in self.controllers:
            c.reset()

    def set_applied(self, u: ArrayLike) -> None:
        """Tell each axis's controller its command in force.

        Parameters
        ----------
        u : array_like, shape (nu,)
            Commands (V).
        """
        for c, v in zip(self.controllers, np.asarray(u, dtype=float).reshape(-1)):
            c.set_applied(float(v))

    def __repr__(self) -> str:
        return f"IndependentAxes({', '.join(repr(c) for c in self.controllers)})"
