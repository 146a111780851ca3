"""The CasADi NMPC of the gantry in the contour comparison (issue 28): its settings and its
construction on a bench.

Unlike the DMCs, the NMPC is not identified: its model is the gantry's own physics
(:class:`mpc.nmpc.gantry.GantryNMPC` on the bench's parameters, mounting and supply), smooth, and
it reads the bench's state (state feedback, no estimator of the gantry). It sees the path over
its horizon as the DMCs do, weighs the error normal to the path with the DMC's contour weight
(:func:`mpc.contour_error.contour_weights`) and keeps the same limits.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..constraints import Constraints
from ..nmpc.gantry import GantryNMPC
from ..nmpc.gantry_model import SmoothGantryModel

__all__ = ["NMPC_ROW", "NMPCSettings", "gantry_nmpc", "gantry_nmpc_model"]

NMPC_ROW = "gantry NMPC (CasADi), contour weight"
"""Name of the NMPC in the comparison's table."""


@dataclass(frozen=True)
class NMPCSettings:
    """The gantry NMPC's settings (chosen on the tuning circle, ``docs/contour.md``).

    Attributes
    ----------
    horizon : int
        Prediction horizon N (samples), the DMCs' p.
    lam : float
        Move weight λ of both axes (V⁻²; the tracking weight is 1 per mm²).
    contour_weight : float
        κ >= 1 (:mod:`mpc.contour_error`).
    jit : bool or None
        Compile the solver (None: whenever gcc is found; the first run compiles, for minutes).
    """

    horizon: int = 20
    lam: float = 1.0
    contour_weight: float = 3.0
    jit: bool | None = None


def gantry_nmpc_model(bench: Any) -> SmoothGantryModel:
    """The NMPC's model of ``bench`` (a :class:`plant.PneumaticGantry`): its axes, mounting and supply.

    Parameters
    ----------
    bench : plant.PneumaticGantry
        The bench.
    """
    return SmoothGantryModel(bench.params, bench.carried_by, bench.supply)


def gantry_nmpc(bench: Any, model: SmoothGantryModel, constraints: Constraints, settings: NMPCSettings) -> GantryNMPC:
    """The NMPC of the comparison on ``bench``, reading its state.

    Parameters
    ----------
    bench : plant.PneumaticGantry
        The bench it controls (state feedback).
    model : SmoothGantryModel
        Its model (:func:`gantry_nmpc_model`, shared between runs).
    constraints : Constraints
        The bench's limits.
    settings : NMPCSettings
        Horizon and weights.
    """
    return GantryNMPC(model=model, horizon=settings.horizon, constraints=constraints, lam=settings.lam,
                      contour_weight=settings.contour_weight, u0=[5.0, 5.0], estimator=bench, jit=settings.jit)
