"""How far the simulator's answer is from a converged one: the bench at its own internal
step against the same compiled integrator at a much shorter step (issue 31; the figures
over a grid of parameters are in ``docs/simulator-accuracy.md``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from . import integrator as _ig
from ._validation import check_positive_int
from .cylinder import PneumaticCylinder
from .params import CylinderParams

__all__ = ["ConvergenceError", "convergence_error"]


@dataclass(frozen=True)
class ConvergenceError:
    """Largest differences between the bench and its refined reference over a run.

    Attributes
    ----------
    position : float
        Largest position difference relative to the reference's travel (its largest
        distance from the start, at least 1 mm).
    pressure : float
        Largest chamber-pressure difference relative to ``P_supply − 0.9·P_atm``.
    step : float
        The bench's internal step [s].
    travel_mm : float
        The reference's travel [mm].
    """

    position: float
    pressure: float
    step: float
    travel_mm: float


def convergence_error(params: CylinderParams, u_sequence: Sequence[float], Ts: float = 0.01, x0: float = 0.25,
                      refine: int = 16) -> ConvergenceError:
    """Run ``u_sequence`` on a fresh bench and on the same integrator with a ``refine``
    times shorter internal step; return the largest differences.

    Parameters
    ----------
    params : CylinderParams
        The bench.
    u_sequence : array_like
        Commands [V], one per sample.
    Ts : float, optional
        Sampling period [s]. Default 0.01.
    x0 : float, optional
        Start position [m]. Default 0.25.
    refine : int, optional
        How many times shorter the reference's step is, ``>= 2``. Default 16.

    Returns
    -------
    ConvergenceError
    """
    refine = check_positive_int("refine", refine, minimum=2)
    bench = PneumaticCylinder(params, x0=x0)
    run = bench.simulate(u_sequence, Ts)
    n = refine * _ig.n_substeps(Ts, bench.h_max)
    s = _ig.initial_state(x0, bench.neutral_pressure)
    ref = np.empty((run.u.size, 4))
    _ig.simulate_kernel(s, run.u, Ts / n, n, params.as_array(), ref)
    travel = max(float(np.max(np.abs(ref[:, 0] - x0), initial=0.0)), 1e-3)
    dP = max(float(np.max(np.abs(run.P1 - ref[:, 2]), initial=0.0)),
             float(np.max(np.abs(run.P2 - ref[:, 3]), initial=0.0)))
    return ConvergenceError(position=float(np.max(np.abs(run.x - ref[:, 0]), initial=0.0)) / travel,
                            pressure=dP / (params.P_supply - 0.9 * params.P_atm), step=bench.h_max,
                            travel_mm=travel * 1e3)
