"""The paper's identification pipeline in one call (§4, Figs 3-5): excite the plant with
white noise, fit a parametric SISO model, validate it on a second experiment and take its
step response for DMC (eqs 11-21)."""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from typing import Any, Iterable, Sequence

import numpy as np

from ._checks import MAX_HORIZON, MAX_ORDER, MAX_SAMPLES, check_int_at_most, check_nonneg_int, check_positive
from .data import IOData
from .errors import IdentificationValueError
from .excitation import prbs, white_noise
from .experiment import run_experiment
from .models import PolynomialModel, arx, oe
from .step_response import StepResponse
from .margins import SpeedMargins, speed_margins
from .multivariable import MultivariableIdentification, identify_multivariable
from .validation import OrderSelection, ResidualTest, fit_percent, prediction_margins, residual_test, select_order

__all__ = ["ExperimentPair", "IdentificationResult", "identify_plant"]

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class ExperimentPair:
    """The two separate experiments of :func:`identify_plant` (raw, not detrended).

    Attributes
    ----------
    estimation : IOData
        Record the model was fitted on (excitation seed ``seed``): command ``u`` [V] and
        measured position ``y`` [mm], sampled at ``Ts`` [s].
    validation : IOData
        Independent record (excitation seed ``validation_seed``, default ``seed + 1``)
        the fits ``fit_percent`` / ``fit_increments`` / ``fit_prediction`` and the residual
        tests are computed on; never used for estimation.
    """

    estimation: IOData
    validation: IOData


@dataclass(frozen=True, eq=False)
class IdentificationResult:
    """Result of :func:`identify_plant`.

    Attributes
    ----------
    model : PolynomialModel
        Identified model with the operating point in ``u_offset`` / ``y_offset``.
    step_response : mpc.StepResponse
        ``model.step_response(N)``: the DMC process model (eq 11, Fig 5).
    fit_percent : float
        Validation fit in ``fit_mode`` (simulation: positions simulated from the validation
        input over the whole validation experiment, Fig 4).
    fit_increments : float
        Validation fit of the simulated increments ``Δy`` (velocity per sample).
    fit_prediction : float
        Validation fit of the ``prediction_horizon``-step prediction.
    prediction_horizon : int
        Steps ``k >= 1`` ahead of the prediction behind ``fit_prediction`` (default 20,
        the DMC prediction horizon p of the paper's trials).
    residuals : ResidualTest
        Residual tests on the validation experiment.
    data : ExperimentPair
        Estimation and validation records.
    selection : OrderSelection or None
        Order-selection table when ``orders`` was given.
    fit_mode : str, default "simulation"
        The mode of :func:`fit_percent` behind ``fit_percent``, one of
        :data:`FIT_MODES`; :func:`identify_plant` reports simulation mode (positions
        simulated from the input alone over the whole validation record, Fig 4).
    """

    model: PolynomialModel
    step_response: StepResponse
    fit_percent: float
    fit_increments: float
    fit_prediction: float
    prediction_horizon: int
    residuals: ResidualTest
    data: ExperimentPair
    selection: OrderSelection | None
    fit_mode: str = "simulation"

    def prediction_margins(self, horizon: int, quantile: float = 0.99) -> np.ndarray:
        """Stroke margins (mm per prediction step 1..horizon) from the DMC predictor's
        errors on the validation experiment (:func:`identification.prediction_margins`),
        for ``ConstrainedDMC(..., y_margin=...)``.

        Parameters
        ----------
        horizon : int
            Prediction horizon p, ``>= 1``.
        quantile : float, default 0.99
            Quantile of the absolute errors, in ``(0, 1]``.
        """
        return prediction_margins(self.model, self.data.validation, horizon, quantile)

    def speed_margins(self, horizon: int, records: IOData | Sequence[IOData] = (),
                      quantile: float = 0.99) -> SpeedMargins:
        """Speed-dependent stroke margins (:func:`identification.speed_margins`) fitted on
        the validation experiment and ``records``, for ``ConstrainedDMC(y_margin=...)``.

        The validation experiment moves at PRBS speeds only; pass a
        :func:`identification.braking_experiment` record made with the controller's slew
        limit so that the margins know how the plant brakes from full speed.

        Parameters
        ----------
        horizon : int
            Prediction horizon p, ``>= 1``.
        records : IOData or sequence of IOData, optional
            Further records the model was not fitted on. Default none.
        quantile : float, default 0.99
            Quantile of the errors per speed bin and step, in ``(0, 1]``.
        """
        extra = [records] if isinstance(records, IOData) else list(records)
        return speed_margins(self.model, [self.data.validation, *extra], horizon, quantile)


def _reset(plant: Any, x0: Any) -> None:
    reset = getattr(plant, "reset", None)
    if callable(reset):
        reset() if x0 is None else reset(x0)


#: Growth of the output's magnitude over an experiment (last tenth against first tenth) that
#: no stable or integrating plant under a bounded excitation shows: an unstable plant.
RUNAWAY_GROWTH = 1e6


def _check_not_runaway(data: IOData, n_guarded: int, guard: tuple[float, float] | None, which: str) -> None:
    """Raise when the ``which`` experiment's output ran away (an unstable plant): it ended
    outside the stroke guard after the guard held the command for most of the record, or
    its magnitude grew by :data:`RUNAWAY_GROWTH`. The fit would otherwise fail later as a
    rank-deficient regression, which blames the excitation."""
    y = np.abs(data.y)
    n = y.size
    k = max(1, n // 10)
    first, last = float(y[:k].max()), float(y[-k:].max())
    why = None
    if guard is not None and 2 * n_guarded > n and not guard[0] <= data.y[-1] <= guard[1]:
        why = (f"its output left the guard range [{guard[0]:g}, {guard[1]:g}] and kept going under the guard's "
               f"push (guard active in {n_guarded} of {n} samples, last output {data.y[-1]:.3g})")
    elif last > RUNAWAY_GROWTH * max(first, 1e-300):
        why = f"its output grew from {first:.3g} to {last:.3g} over the record"
    if why is not None:
        raise IdentificationValueError(
            f"the plant is unstable in the {which} experiment: {why}; identify_plant needs a stable or "
            "integrating plant (or a stabilising loop, kp and guard, that holds it)")


def identify_plant(
    plant: Any,
    Ts: float = 0.01,
    seed: int = 0,
    order: int = 3,
    *,
    n: int = 3000,
    method: str = "oe",
    integrating: bool = True,
    nk: int = 1,
    offset: bool = False,
    excitation: str = "prbs",
    amplitude: float = 1.5,
    clock_period: int = 20,
    balanced: bool = True,
    band: float | None = None,
    u0: float = 5.0,
    kp: float | None = 0.003,
    setpoint: float | Sequence[float] | None = None,
    guard: tuple[float, float] | None = (60.0, 440.0),
    x0: Any = 0.25,
    N: int = 100,
    validation_seed: int | None = None,
    orders: Iterable[int | Sequence[int]] | None = None,
    prediction_horizon: int = 20,
) -> IdentificationResult | MultivariableIdentification:
    """Identify a SISO plant as in the paper's §4 and return its step response for DMC.

    A multi-axis plant (one with ``n_axes``, such as :class:`plant.PneumaticGantry`) goes to
    :func:`identification.multivariable.identify_multivariable` with ``Ts``, ``seed``,
    ``n``, ``amplitude``, ``clock_period``, ``balanced``, ``u0``, ``kp``, ``guard``, ``x0``,
    ``N``, ``nk`` and ``validation_seed``; its result's ``step_response.g`` has shape
    ``(N, ny, nu)``. The other arguments are the SISO model's: given another value than their
    default for such a plant, they raise an :class:`IdentificationValueError`.

    Fit definition: ``.fit_percent`` is :func:`fit_percent` in simulation mode on the
    validation record, i.e. for the integrating bench the *positions* simulated by the
    model from the validation input alone over the whole record, started at the measured
    first position; ``.fit_increments`` compares the simulated and measured position
    increments (velocity per sample), ``.fit_prediction`` the ``prediction_horizon``-step
    predictions (the DMC horizon p = 20).

    Two experiments of ``n`` samples are run with :func:`run_experiment` (the plant is
    reset with ``plant.reset(x0)`` before each, when it has ``reset``): one for estimation
    (excitation seed ``seed``) and one for validation (``validation_seed``, default
    ``seed + 1``). The model ``method(order)`` (ARX ``na = nb = order`` or OE
    ``nb = nf = order``, delay ``nk``) is fitted in deviation variables around
    ``(u0, y_offset)``; for an integrating plant (``integrating=True``, the bench's
    default) in increment form, so the step response is a ramp with an exact pole at 1,
    ``integrating=True`` in :class:`mpc.StepResponse`, whose increments settle.

    Parameters
    ----------
    plant : object
        Plant protocol ``step(u, Ts) -> float`` (simulated or real), or a multi-axis plant
        (above).
    Ts : float
        Sampling period, s.
    seed : int
        Seed of the estimation excitation.
    order : int
        Model order, in ``[1, MAX_ORDER]`` (10; the paper: 3).
    n : int
        Samples per experiment, in ``[1, MAX_SAMPLES]`` (2·10⁶).
    method : {"arx", "oe"}
        Estimator, default OE. On the simulated bench the output is noise-free (1 µm
        quantisation) and the loop weak (``kp`` = 0.003 V/mm), so OE's closed-loop bias
        (it needs the input independent of the noise, see
        :mod:`identification.experiment`) does not arise, and OE fits the nonlinear bench
        better than ARX on the validation increments. With measurement noise and a stiffer loop prefer ``"arx"``, which stays
        consistent under feedback when its noise model holds.
    integrating : bool
        Increment-form fit.
    nk : int
        Input delay in samples (1 for a zero-order-hold plant measured before the command).
    offset : bool
        Estimate the operating point as well (see :func:`arx`): for the integrating bench
        the effective neutral command, which differs from ``u0`` by the asymmetry of the
        motion; without it a small velocity bias integrates into a position drift over
        the validation record.
    excitation : {"prbs", "white"}
        ``"white"``: :func:`white_noise` with std ``amplitude`` (optionally ``band``);
        ``"prbs"``: :func:`prbs` ``±amplitude`` held ``clock_period`` samples (the
        default: 100 ms bits exceed the valves' 50-70 ms pressure lag and the stiction
        dead band ±0.7 V, so the piston really moves).
    amplitude : float
        Excitation size in input units (V), ``> 0``.
    clock_period : int
        PRBS bit length in samples.
    balanced : bool
        Manchester-coded PRBS (each bit followed by its complement, see :func:`prbs`), so
        the integrating bench oscillates around the setpoint instead of random-walking.
    band : float or None
        Band limit of the white noise as a fraction of Nyquist.
    u0 : float
        Neutral command (V).
    kp : float or None
        Gain of the stabilising proportional loop (V/mm), ``None`` for open loop.
    setpoint : float or array_like or None
        Reference of the loop (default: the starting output).
    guard : (float, float) or None
        Stroke guard in output units (mm).
    x0 : object
        Argument of ``plant.reset`` (the bench: piston position in m); ``None`` calls
        ``reset()``.
    N : int
        Step-response length, in ``[1, MAX_HORIZON]`` (1000; 100 covers the DMC horizons
        p = m = 20 with room).
    validation_seed : int or None
        Seed of the validation excitation, must differ from ``seed``.
    orders : iterable or None
        Candidates for :func:`select_order` (criterion ``"fit"``), reported in
        ``.selection``; the returned model is still of order ``order``. For an integrating
        plant the candidates are ranked on the validation fit of the increments, which the
        position drift of a whole-record simulation does not dominate.
    prediction_horizon : int
        ``k`` of ``fit_prediction``.
    """
    if hasattr(plant, "n_axes"):
        siso_only = dict(order=(order, 3), method=(method, "oe"), integrating=(integrating, True),
                         offset=(offset, False), excitation=(excitation, "prbs"), band=(band, None),
                         setpoint=(setpoint, None), orders=(orders, None),
                         prediction_horizon=(prediction_horizon, 20))
        given = sorted(k for k, (v, default) in siso_only.items() if v is not default and v != default)
        if given:
            raise IdentificationValueError(
                f"{', '.join(given)} belong to the SISO model and are not used for a multi-axis plant "
                "(see identification.identify_multivariable for its arguments)")
        return identify_multivariable(
            plant, Ts, seed, n=n, amplitude=amplitude, clock_period=clock_period, balanced=balanced, u0=u0,
            kp=kp, guard=guard, x0=x0, N=N, nk=nk, validation_seed=validation_seed)
    Ts = check_positive("Ts", Ts, unit="s")
    order = check_int_at_most("order", order, MAX_ORDER)
    n = check_int_at_most("n", n, MAX_SAMPLES)
    nk = check_nonneg_int("nk", nk)
    N = check_int_at_most("N", N, MAX_HORIZON)
    k_pred = check_int_at_most("prediction_horizon", prediction_horizon, MAX_HORIZON)
    if method not in ("arx", "oe"):
        raise IdentificationValueError(f"method must be 'arx' or 'oe', got {method!r}")
    if excitation not in ("prbs", "white"):
        raise IdentificationValueError(f"excitation must be 'prbs' or 'white', got {excitation!r}")
    amplitude = check_positive("amplitude", amplitude)
    vseed = seed + 1 if validation_seed is None else validation_seed
    if vseed == seed:
        raise IdentificationValueError(f"validation_seed must differ from seed={seed}")

    def signal(s: int):
        if excitation == "prbs":
            return prbs(n, amplitude, clock_period, seed=s, balanced=balanced)
        return white_noise(n, amplitude, seed=s, band=band)

    exp_kw = dict(Ts=Ts, u0=u0, kp=kp, setpoint=setpoint, guard=guard)
    _reset(plant, x0)
    est, est_log = run_experiment(plant, signal(seed), description=f"estimation, {excitation} seed={seed}",
                                  return_log=True, **exp_kw)
    _check_not_runaway(est, est_log.n_guarded, guard, "estimation")
    _reset(plant, x0)
    val, val_log = run_experiment(plant, signal(vseed), description=f"validation, {excitation} seed={vseed}",
                                  return_log=True, **exp_kw)
    _check_not_runaway(val, val_log.n_guarded, guard, "validation")

    y_off = 0.0 if integrating else float(est.y[0])
    est_dev, _ = est.detrend(u_offset=u0, y_offset=y_off)
    val_dev, _ = val.detrend(u_offset=u0, y_offset=y_off)
    if method == "arx":
        model = arx(est_dev, order, order, nk, integrating=integrating, offset=offset)
    else:
        model = oe(est_dev, order, order, nk, integrating=integrating, offset=offset)
    model = replace(model, u_offset=u0 + model.u_offset, y_offset=y_off + model.y_offset)
    fit = fit_percent(model, val, "simulation")
    fit_inc = fit_percent(model, val, "increments")
    fit_pred = fit_percent(model, val, "prediction", k=k_pred)
    res = residual_test(model, val, min_cross_lag=1 if kp is not None else 0)
    selection = None
    if orders is not None:
        selection = select_order(
            est_dev, val_dev, orders, method=method, nk=nk, integrating=integrating, offset=offset,
            fit_mode="increments" if integrating else "simulation",
        )
    sr = model.step_response(N)
    log.info("identify_plant: %s(%d), validation fit %.2f %% (increments %.2f %%)", method, order, fit, fit_inc)
    return IdentificationResult(
        model=model, step_response=sr, fit_percent=fit, fit_increments=fit_inc, fit_prediction=fit_pred,
        prediction_horizon=k_pred, residuals=res, data=ExperimentPair(est, val), selection=selection,
    )
