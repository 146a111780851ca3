"""Bench demo: the cylinder under a few commands, plotted to a PNG file."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Optional

import numpy as np

from ._validation import check_positive
from .cylinder import PneumaticCylinder
from .errors import PlantValueError
from .params import CylinderParams

__all__ = ["run_bench_demo", "DEMO_SCHEDULE"]

log = logging.getLogger(__name__)

#: (command [V], duration [s]) segments: neutral, +1.5 V, neutral, dead band, -1.5 V, neutral.
DEMO_SCHEDULE = ((5.0, 0.3), (6.5, 0.5), (5.0, 0.4), (5.5, 0.5), (3.5, 0.6), (5.0, 0.4))


def run_bench_demo(outdir: Path, params: Optional[CylinderParams] = None,
                   Ts: float = 0.01) -> Path:
    """Simulate the bench under :data:`DEMO_SCHEDULE` from x0 = 0.25 m and write
    ``bench_demo.png`` (position, pressures, command) into ``outdir``.

    Parameters
    ----------
    outdir : pathlib.Path
        Output folder (created if missing).
    params : CylinderParams, optional
        Bench parameters (defaults of ``shared/plant-parameters.md``).
    Ts : float, optional
        Sampling period [s], in [1e-4, 0.1] (the schedule is 2.7 s long). Default 0.01.

    Returns
    -------
    pathlib.Path
        The PNG file written.
    """
    from matplotlib.figure import Figure  # no pyplot: no backend/global state touched

    from .plotting import plot_bench

    Ts = check_positive("Ts", Ts, unit="s")
    if not 1e-4 <= Ts <= 0.1:
        raise PlantValueError(f"Ts must be in [0.0001, 0.1] s, got {Ts!r}")
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    u = np.concatenate([np.full(int(round(d / Ts)), c) for c, d in DEMO_SCHEDULE])
    cyl = PneumaticCylinder(params, x0=0.25)
    res = cyl.simulate(u, Ts)
    t = np.concatenate([[0.0], res.t])
    x_mm = np.concatenate([[250.0], res.y])
    P0 = cyl.neutral_pressure
    P1 = np.concatenate([[P0], res.P1])
    P2 = np.concatenate([[P0], res.P2])
    uu = np.concatenate([res.u[:1], res.u])
    fig = Figure(figsize=(8, 7))
    axes = fig.subplots(3, 1, sharex=True)
    plot_bench(t, x_mm, P1, P2, uu, ax=axes,
               title="Simulated pneumatic bench (paper eqs 1-10) under open-loop commands")
    path = outdir / "bench_demo.png"
    fig.savefig(path, dpi=110)
    log.info("bench demo written to %s", path)
    return path
