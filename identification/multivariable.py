"""Identification of a multi-axis plant in one call (issue 28): experiments with PRBS on the
inputs (all at once or one at a time), the FIR fit of the increments, the ``(N, ny, nu)``
step response with the cross terms and their uncertainty, and validation per output on
separate experiments. :func:`identification.identify_plant` dispatches here for a plant
with ``n_axes``; the SISO pipeline is unchanged.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._checks import MAX_HORIZON, MAX_SAMPLES, check_int_at_most, check_positive
from .errors import IdentificationValueError
from .multivariable_experiment import MultiIOData, excitation_records, run_multivariable_experiment
from .multivariable_fir import FIRModel, fir_fit
from .step_response import StepResponse
from .validation import _nrmse_fit

__all__ = ["MultivariableIdentification", "identify_multivariable", "output_fits"]

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class MultivariableIdentification:
    """Result of :func:`identify_multivariable`.

    Attributes
    ----------
    step_response : StepResponse
        ``g.shape == (N, ny, nu)``, integrating on the pairs of ``integrating``.
    g_std : numpy.ndarray
        ``(N, ny, nu)`` standard deviation of every coefficient (white-residual bound,
        :mod:`identification.multivariable_fir`).
    model : FIRModel
        The fitted FIR model of the increments.
    fit_percent : numpy.ndarray
        ``(ny,)`` validation fit per output, simulation mode (positions simulated from the
        validation inputs alone), % (:func:`output_fits`).
    fit_increments : numpy.ndarray
        ``(ny,)`` validation fit per output of the simulated increments Δy, %.
    estimation, validation : tuple of MultiIOData
        The records of each design's experiments (seeds ``seed`` and ``validation_seed``).
    design : str
        ``"simultaneous"`` or ``"one_at_a_time"``.
    """

    step_response: StepResponse
    g_std: np.ndarray
    model: FIRModel
    fit_percent: np.ndarray
    fit_increments: np.ndarray
    estimation: tuple
    validation: tuple
    design: str

    @property
    def cross_ratio(self) -> np.ndarray:
        """``(ny, nu)`` ``|g_N| / std(g_N)`` per pair: above about 3 a coupling the data
        resolve, below it one indistinguishable from zero."""
        g, s = self.step_response.g[-1], self.g_std[-1]
        return np.abs(g) / np.where(s > 0.0, s, np.inf)


def output_fits(model: FIRModel, records: tuple) -> tuple[np.ndarray, np.ndarray]:
    """NRMSE fits ``100·(1 − ‖y − ŷ‖/‖y − ȳ‖)`` per output on ``records`` (positions and
    increments, stacked over the records): ``(fit_percent, fit_increments)``, each ``(ny,)``.
    An output that never moved has no defined fit (an IdentificationValueError).

    Parameters
    ----------
    model : FIRModel
        The model.
    records : tuple of MultiIOData
        Validation experiments.
    """
    sims = [model.simulate(r) for r in records]
    y = np.vstack([r.y for r in records])
    yhat = np.vstack(sims)
    dy = np.vstack([np.diff(r.y, axis=0) for r in records])
    dyhat = np.vstack([np.diff(s, axis=0) for s in sims])
    ny = y.shape[1]
    return (np.array([_nrmse_fit(y[:, i], yhat[:, i], f"simulation, output {i}") for i in range(ny)]),
            np.array([_nrmse_fit(dy[:, i], dyhat[:, i], f"increments, output {i}") for i in range(ny)]))


def _run(plant: Any, design: str, seed: int, x0: Any, exp: dict) -> tuple:
    records = []
    for e in excitation_records(design, exp["n"], plant.n_axes, exp["amplitude"], exp["clock_period"], seed,
                                exp["balanced"]):
        plant.reset() if x0 is None else plant.reset(x0)
        records.append(run_multivariable_experiment(plant, e, exp["u0"], exp["kp"], exp["guard"],
                                                    description=f"{design}, seed={seed}"))
    return tuple(records)


def identify_multivariable(
    plant: Any, Ts: float = 0.01, seed: int = 0, *, design: str = "simultaneous", n: int = 3000,
    amplitude: float = 1.5, clock_period: int = 20, balanced: bool = True, u0: float = 5.0,
    kp: float | None = 0.003, guard: tuple[float, float] | None = (60.0, 440.0), x0: Any = 0.25,
    N: int = 100, n_taps: int = 60, nk: int = 1, integrating: object = "diagonal",
    validation_seed: int | None = None,
) -> MultivariableIdentification:
    """Identify a multi-axis plant: experiments, FIR fit, step response, validation per output.

    Parameters
    ----------
    plant : object
        A multi-axis plant: ``n_axes``, ``Ts`` [s], ``step(u) -> y`` (vectors), ``reset(x0)``
        (e.g. :class:`plant.PneumaticGantry`).
    Ts : float, optional
        Sampling period [s]; must equal ``plant.Ts``. Default 0.01.
    seed : int, optional
        Seed of the estimation excitation. Default 0.
    design : {"simultaneous", "one_at_a_time"}, optional
        Uncorrelated PRBS on every input at once (one experiment of ``n`` samples), or one
        input at a time (``n_axes`` experiments of ``n`` samples). Default simultaneous.
    n : int, optional
        Samples per experiment, in ``[2, 2·10⁶]``. Default 3000.
    amplitude, clock_period, balanced : optional
        The PRBS (see :func:`identification.prbs`): 1.5 V, 20 samples, Manchester coded.
    u0 : float, optional
        Neutral command [V]. Default 5.
    kp : float or None, optional
        Gain of each axis's stabilising loop [V/mm]. Default 0.003.
    guard : (float, float) or None, optional
        Stroke guard of every axis [mm]. Default (60, 440).
    x0 : object, optional
        Argument of ``plant.reset`` before each experiment (positions [m]); None: ``reset()``.
    N : int, optional
        Step-response length, in ``[1, 1000]``. Default 100.
    n_taps : int, optional
        FIR taps per pair (:func:`fir_fit`). Default 60.
    nk : int, optional
        Input delay [samples]. Default 1.
    integrating : "diagonal", bool or (ny, nu) bool array, optional
        Pairs flagged integrating. Default the diagonal (each axis integrates its own command).
    validation_seed : int or None, optional
        Seed of the validation experiments, different from ``seed``; default ``seed + 1``.

    Raises
    ------
    IdentificationValueError
        ``Ts`` differs from the plant's, or an argument is out of range.
    """
    Ts = check_positive("Ts", Ts, unit="s")
    if getattr(plant, "Ts", Ts) != Ts:
        raise IdentificationValueError(f"Ts = {Ts} s must equal the plant's own Ts = {plant.Ts} s")
    n = check_int_at_most("n", n, MAX_SAMPLES, low=2)
    N = check_int_at_most("N", N, MAX_HORIZON)
    vseed = seed + 1 if validation_seed is None else validation_seed
    if vseed == seed:
        raise IdentificationValueError(f"validation_seed must differ from seed={seed}")
    exp = dict(n=n, amplitude=amplitude, clock_period=clock_period, balanced=balanced, u0=u0, kp=kp, guard=guard)
    est = _run(plant, design, seed, x0, exp)
    val = _run(plant, design, vseed, x0, exp)
    model = fir_fit(est, n_taps=n_taps, nk=nk, u0=u0)
    fit, fit_inc = output_fits(model, val)
    log.info("identify_multivariable: %s, validation fits %s %% (increments %s %%)", design,
             np.round(fit, 1), np.round(fit_inc, 1))
    return MultivariableIdentification(
        step_response=model.step_response(N, integrating), g_std=model.step_response_std(N), model=model,
        fit_percent=fit, fit_increments=fit_inc, estimation=est, validation=val, design=design)
