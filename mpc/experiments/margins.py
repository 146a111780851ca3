"""Stroke margins of the default bench for the experiments: the identified model's
speed-dependent margins (:func:`identification.speed_margins`) fitted on its validation
experiment and on a braking experiment made with the controller's slew limit
(:func:`identification.braking_experiment`) on a fresh default bench."""

from __future__ import annotations

from identification import IdentificationResult, SpeedMargins, braking_experiment
from plant import CylinderParams, PneumaticCylinder

__all__ = ["bench_speed_margins"]


def bench_speed_margins(ident: IdentificationResult, horizon: int, du_max: float, *, seed: int = 0,
                        quantile: float = 0.99, params: CylinderParams | None = None) -> SpeedMargins:
    """Speed margins of ``ident``'s model for a controller with slew limit ``du_max``.

    Parameters
    ----------
    ident : IdentificationResult
        The identification of the bench (its model and validation record).
    horizon : int
        Prediction horizon p of the controller, ``>= 1``.
    du_max : float
        The controller's slew limit (V per sample), ``> 0``; the braking experiment brakes
        at it. An infinite limit brakes at 1 V per sample.
    seed : int, optional
        Seed of the braking experiment's levels and targets. Default 0.
    quantile : float, optional
        Quantile of the errors, in ``(0, 1]``. Default 0.99.
    params : CylinderParams or None, optional
        The bench; default :class:`plant.CylinderParams()`.
    """
    bench = PneumaticCylinder(params or CylinderParams(), x0=0.25)
    rate = du_max if du_max < float("inf") else 1.0
    record = braking_experiment(bench, Ts=ident.model.Ts, seed=seed, du_max=rate)
    return ident.speed_margins(horizon, record, quantile)
