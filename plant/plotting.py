"""Plot of a bench run: position, chamber pressures and command over time."""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from .errors import PlantValueError

__all__ = ["plot_bench"]


def plot_bench(t: Sequence[float], x_mm: Sequence[float], P1: Sequence[float],
               P2: Sequence[float], u: Sequence[float], ax: Optional[Sequence] = None,
               title: Optional[str] = None):
    """Plot position [mm], chamber pressures [MPa abs] and command [V] against time [s].

    Parameters
    ----------
    t, x_mm, P1, P2, u : array_like, shape (N,)
        Time [s], position [mm], chamber pressures [Pa], command [V].
    ax : sequence of three matplotlib Axes, optional
        Axes to draw into (position, pressures, command); a new figure if omitted.
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    arrays = [np.asarray(a, dtype=float).reshape(-1) for a in (t, x_mm, P1, P2, u)]
    n = arrays[0].size
    for name, a in zip(("t", "x_mm", "P1", "P2", "u"), arrays):
        if a.size != n:
            raise PlantValueError(f"{name} must have the length of t ({n}), got {a.size}")
    t_, x_, p1, p2, u_ = arrays
    if ax is None:
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(3, 1, sharex=True, figsize=(8, 7))
    else:
        if len(ax) != 3:
            raise PlantValueError(f"ax must hold 3 Axes (position, pressures, command), "
                                  f"got {len(ax)}")
        fig = ax[0].figure
    ax[0].plot(t_, x_, color="C0")
    ax[0].set_ylabel("position x [mm]")
    ax[1].plot(t_, p1 / 1e6, label="P1", color="C1")
    ax[1].plot(t_, p2 / 1e6, label="P2", color="C2")
    ax[1].set_ylabel("pressure [MPa abs]")
    ax[1].legend(loc="best")
    ax[2].step(t_, u_, where="post", color="C3")
    ax[2].set_ylabel("command u [V]")
    ax[2].set_xlabel("time t [s]")
    for a in ax:
        a.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig
