"""How the NMPC's state estimator converges on the simulated bench: the
:class:`mpc.nmpc.ExtendedKalmanFilter` from the measured position only, started from a
wrong guess, against the simulator's true state."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from plant import CylinderParams, PneumaticCylinder

from .._validation import check_positive
from ..nmpc import ExtendedKalmanFilter
from ..report import figure_or_new

__all__ = ["EKFConvergence", "ekf_convergence"]


@dataclass(frozen=True)
class EKFConvergence:
    """True and estimated states of an EKF run on the simulated bench (SI units).

    Attributes
    ----------
    t : numpy.ndarray
        Sample times, s.
    true, estimate : numpy.ndarray
        (n, 4) states (x [m], v [m/s], P1 [Pa], P2 [Pa]).
    guess : tuple of float
        The EKF's initial guess.
    """

    t: np.ndarray
    true: np.ndarray
    estimate: np.ndarray
    guess: tuple[float, ...]

    def plot(self, fig: Any = None) -> Any:
        """Position, velocity and both pressures: true vs estimated.

        Parameters
        ----------
        fig : matplotlib.figure.Figure or None, optional
            Empty figure to draw on; ``None`` (default) creates a 9 x 7 inch one.

        Returns
        -------
        matplotlib.figure.Figure
        """
        fig = figure_or_new(fig, (9, 7))
        axes = fig.subplots(3, 1, sharex=True)
        axes[0].plot(self.t, self.true[:, 0] * 1e3, "k", lw=1.2, label="true")
        axes[0].plot(self.t, self.estimate[:, 0] * 1e3, "C1--", lw=1.2, label="EKF")
        axes[0].set_ylabel("x [mm]")
        axes[1].plot(self.t, self.true[:, 1], "k", lw=1.2)
        axes[1].plot(self.t, self.estimate[:, 1], "C1--", lw=1.2)
        axes[1].set_ylabel("v [m/s]")
        for i, col in ((2, "C0"), (3, "C2")):
            axes[2].plot(self.t, self.true[:, i] / 1e5, color="k", lw=1.2)
            axes[2].plot(self.t, self.estimate[:, i] / 1e5, "--", color=col, lw=1.2,
                         label=f"P{i - 1} EKF")
        axes[2].set_ylabel("pressure [bar]")
        axes[2].set_xlabel("time [s]")
        axes[0].legend(loc="best", fontsize="small")
        axes[2].legend(loc="best", fontsize="small")
        axes[0].set_title("EKF from the position only, wrong initial guess "
                          f"(x {self.guess[0] * 1e3:.0f} mm, P {self.guess[2] / 1e5:.1f} bar)")
        fig.tight_layout()
        return fig


def ekf_convergence(duration: float = 1.0, *, Ts: float = 0.01, x0: float = 0.2,
                    guess_offset_mm: float = 15.0, guess_pressure: float = 2.5e5,
                    params: Any = None) -> EKFConvergence:
    """Run the EKF on the simulator under a 1.5 Hz, ±1.5 V command from a wrong guess.

    Parameters
    ----------
    duration : float, optional
        Run length, s. Default 1.0.
    Ts : float, optional
        Sampling period, s. Default 0.01.
    x0 : float, optional
        True initial position, m. Default 0.2.
    guess_offset_mm : float, optional
        Error of the initial position guess, mm. Default 15.
    guess_pressure : float, optional
        Initial guess of both chamber pressures, Pa (the truth starts at the neutral
        ~4.3 bar). Default 2.5e5.
    params : plant.CylinderParams, optional
        Bench parameters.
    """
    duration = check_positive("duration", duration, unit="s")
    params = CylinderParams() if params is None else params
    cyl = PneumaticCylinder(params, x0=x0)
    s0 = cyl.state
    guess = (s0[0] + guess_offset_mm / 1000.0, 0.0, float(guess_pressure), float(guess_pressure))
    ekf = ExtendedKalmanFilter(params, Ts, x0_guess=guess)
    n = int(round(duration / Ts))
    t = np.arange(n) * Ts
    us = 5.0 + 1.5 * np.sin(2 * np.pi * 1.5 * t)
    est, true = [], []
    y, u_prev = s0[0] * 1000.0, None
    for u in us:
        est.append(ekf.update(y, u_prev))
        true.append(cyl.state)
        y = cyl.step(float(u), Ts)
        u_prev = float(u)
    return EKFConvergence(t=t, true=np.array(true), estimate=np.array(est), guess=guess)
