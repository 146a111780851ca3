"""Model validation and order selection (paper §4, Fig 4: "the validation results indicate
a 3rd order system model").

- :func:`fit_percent`: normalised root-mean-square fit ``100·(1 - ‖y - ŷ‖ / ‖y - ȳ‖)``,
  the figure MATLAB's ``compare`` reports, in simulation or k-step prediction mode.
- :func:`residual_test`: whiteness of the one-step residuals and their independence from
  past inputs, against 99 % bands.
- :func:`select_order`: loss, AIC, FPE and validation fit per candidate order.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np
from scipy.stats import chi2, norm

from ._checks import check_fraction, check_nonneg, check_nonneg_int, check_positive_int
from .data import IOData
from .errors import IdentificationTypeError, IdentificationValueError
from .models import PolynomialModel, arx, oe

__all__ = [
    "dmc_prediction_errors",
    "prediction_margins",
    "FIT_MODES",
    "fit_percent",
    "ResidualTest",
    "residual_test",
    "OrderRow",
    "OrderSelection",
    "select_order",
]

FIT_MODES = ("simulation", "prediction", "increments")


def _check_model_data(model: object, data: object) -> None:
    if not isinstance(model, PolynomialModel):
        raise IdentificationTypeError(f"model must be a PolynomialModel, got {type(model).__name__}")
    if not isinstance(data, IOData):
        raise IdentificationTypeError(f"data must be an IOData, got {type(data).__name__}")


def _nrmse_fit(y: np.ndarray, yhat: np.ndarray, what: str) -> float:
    den = float(np.linalg.norm(y - y.mean()))
    if den == 0.0:
        raise IdentificationValueError(f"data.y is constant ({what}): the fit is undefined")
    return 100.0 * (1.0 - float(np.linalg.norm(y - yhat)) / den)


def dmc_prediction_errors(model: PolynomialModel, data: IOData, horizon: int) -> np.ndarray:
    """Errors of the DMC predictor ``k = 1..horizon`` steps ahead on a record, mm.

    DMC predicts ``ŷ(t+k|t) = y(t) + [y_m(t+k) − y_m(t)]``: the measured output now plus the
    model's own change driven by the inputs (eqs 13-15: the disturbance ``y − y_m`` held
    constant over the horizon). The error is ``e_k(t) = y(t+k) − ŷ(t+k|t)`` with ``y_m``
    the model simulated over the whole record.

    Parameters
    ----------
    model : PolynomialModel
        Identified model.
    data : IOData
        A record the model was not fitted on (e.g. the validation experiment).
    horizon : int
        Largest ``k``, ``>= 1`` and shorter than the record.

    Returns
    -------
    numpy.ndarray, shape (horizon, n − horizon)
        Row ``k − 1`` holds ``e_k(t)`` for ``t = 0 … n − horizon − 1``.
    """
    _check_model_data(model, data)
    horizon = check_positive_int("horizon", horizon)
    n = data.n
    if horizon >= n:
        raise IdentificationValueError(f"horizon must be shorter than the record ({n} samples), got {horizon}")
    ym = model.simulate_record(data)
    y = data.y
    t = np.arange(n - horizon)
    return np.array([(y[t + k] - y[t]) - (ym[t + k] - ym[t]) for k in range(1, horizon + 1)])


def prediction_margins(model: PolynomialModel, data: IOData, horizon: int, quantile: float = 0.99) -> np.ndarray:
    """Per-step stroke margins from the DMC predictor's errors: the ``quantile`` of
    ``|e_k|`` for ``k = 1..horizon`` (mm), non-decreasing in k.

    Tightening the stroke limits by these margins (``ConstrainedDMC(..., y_margin=...)``)
    keeps the true position inside them whenever the prediction errors stay within the
    quantile seen on the record.

    Parameters
    ----------
    model : PolynomialModel
        Identified model.
    data : IOData
        A record the model was not fitted on.
    horizon : int
        Prediction horizon p, ``>= 1``.
    quantile : float, default 0.99
        In ``(0, 1]``.
    """
    q = check_fraction("quantile", quantile, closed_high=True)
    if q <= 0.0:
        raise IdentificationValueError(f"quantile must be in (0, 1], got {quantile}")
    e = dmc_prediction_errors(model, data, horizon)
    return np.maximum.accumulate(np.quantile(np.abs(e), q, axis=1))


def fit_percent(model: PolynomialModel, data: IOData, mode: str = "simulation", k: int = 1) -> float:
    """NRMSE fit in percent, ``100·(1 - ‖y - ŷ‖ / ‖y - ȳ‖)`` (100 = perfect, can be < 0).

    Parameters
    ----------
    model : PolynomialModel
    data : IOData
        Validation record (same operating point as the model's offsets).
    mode : {"simulation", "prediction", "increments"}
        ``"simulation"``: ``ŷ`` is the model driven by ``data.u`` alone (MATLAB
        ``compare`` with ``Inf`` horizon, :meth:`PolynomialModel.simulate_record`). A
        stable model starts at its equilibrium ``y_offset``; an integrating model starts
        at rest at the measured first position, since the input does not determine the
        position, so the fit measures how well the integrated model tracks the
        *positions* over the whole record.
        ``"prediction"``: ``ŷ(t|t-k)`` from :meth:`PolynomialModel.predict`.
        ``"increments"``: the simulated versus measured ``Δy(t) = y(t) - y(t-1)`` (the
        velocity per sample of an integrating plant), independent of position drift.
    k : int, optional
        Horizon of ``"prediction"``, ``>= 1``.

    Returns
    -------
    float
    """
    _check_model_data(model, data)
    if mode not in FIT_MODES:
        raise IdentificationValueError(f"mode must be one of {FIT_MODES}, got {mode!r}")
    if mode == "prediction":
        k = check_positive_int("k", k)
        return _nrmse_fit(data.y, model.predict(data, k), "prediction")
    yhat = model.simulate_record(data)
    if mode == "simulation":
        return _nrmse_fit(data.y, yhat, "simulation")
    return _nrmse_fit(np.diff(data.y), np.diff(yhat), "increments")


@dataclass(frozen=True, eq=False)
class ResidualTest:
    """Result of :func:`residual_test`.

    Attributes
    ----------
    residuals : ndarray
        One-step prediction errors ``ε(t) = y(t) - ŷ(t|t-1)`` after the initial transient.
    lags : ndarray
        ``0..max_lag`` for ``autocorr``.
    autocorr : ndarray
        Normalised autocorrelation ``r_ε(τ)``, ``r_ε(0) = 1``.
    cross_lags : ndarray
        ``-max_lag..max_lag`` for ``cross_corr``.
    cross_corr : ndarray
        Normalised cross-correlation ``r_εu(τ) = Σ ε(t) u(t-τ) / √(Σε² Σu²)``; positive
        lags are past inputs, negative lags future inputs (non-zero under feedback).
    band : float
        99 % band ``±2.576/√N`` of a single correlation of white, independent sequences.
    whiteness_stat, whiteness_threshold : float
        Portmanteau statistic ``N Σ_{τ=1}^{M} r_ε(τ)²`` and the 99 % quantile of
        ``χ²(M)``.
    independence_stat, independence_threshold : float
        ``N Σ r_εu(τ)²`` over ``τ = min_cross_lag..M`` and the 99 % quantile of ``χ²``
        with as many degrees of freedom.
    whiteness_pass, independence_pass : bool
        Statistic below its threshold.
    n_outside_auto, n_outside_cross : int
        Number of tested lags whose correlation lies outside ``±band``.
    min_cross_lag : int
        Smallest input lag tested for independence.
    """

    residuals: np.ndarray
    lags: np.ndarray
    autocorr: np.ndarray
    cross_lags: np.ndarray
    cross_corr: np.ndarray
    band: float
    whiteness_stat: float
    whiteness_threshold: float
    whiteness_pass: bool
    independence_stat: float
    independence_threshold: float
    independence_pass: bool
    n_outside_auto: int
    n_outside_cross: int
    min_cross_lag: int

    @property
    def passed(self) -> bool:
        """Both tests passed."""
        return self.whiteness_pass and self.independence_pass


def residual_test(
    model: PolynomialModel, data: IOData, max_lag: int = 25, min_cross_lag: int = 0
) -> ResidualTest:
    """Whiteness and independence tests of the one-step residuals at the 99 % level.

    Whiteness: the residual autocorrelation at lags ``1..max_lag`` should be that of white
    noise; the test is the portmanteau (Box-Pierce) statistic ``N Σ r_ε(τ)²`` against the
    99 % quantile of ``χ²(max_lag)``, which controls the false-alarm rate of the whole
    test at 1 % (checking every lag against its own 99 % band would reject a correct model
    in about 22 % of the cases with 25 lags). Independence: the same on the cross-correlation
    with the inputs ``u(t-τ)``, ``τ = min_cross_lag..max_lag``. Under feedback (the
    stabilising loop of :func:`identification.experiment.run_experiment`) ``u(t)`` depends
    on ``y(t)`` and so on ``ε(t)``: test from ``min_cross_lag = 1`` (the model's ``nk``)
    there; negative lags are always reported but never tested.

    Parameters
    ----------
    model : PolynomialModel
    data : IOData
        Validation (or estimation) record.
    max_lag : int, optional
        ``M >= 1``; must leave at least ``2 M`` residuals.
    min_cross_lag : int, optional
        ``0 <= min_cross_lag <= max_lag``.
    """
    _check_model_data(model, data)
    M = check_positive_int("max_lag", max_lag)
    m0 = check_nonneg_int("min_cross_lag", min_cross_lag)
    if m0 > M:
        raise IdentificationValueError(f"min_cross_lag must be <= max_lag={M}, got {m0}")
    skip = max(model.denominator.size, model.nk + model.nb)
    e_full = data.y - model.predict(data, 1)
    e = e_full[skip:]
    u = (data.u - model.u_offset)[skip:]
    N = e.size
    if N < 2 * M + 2:
        raise IdentificationValueError(
            f"data has too few samples ({data.n}) for max_lag={M}: need at least {2 * M + 2 + skip}"
        )
    e = e - e.mean()
    u = u - u.mean()
    ee, uu = float(e @ e), float(u @ u)
    if ee == 0.0:
        raise IdentificationValueError("the residuals are identically zero: nothing to test")
    if uu == 0.0:
        raise IdentificationValueError("data.u is constant: the independence test is undefined")
    lags = np.arange(M + 1)
    r_e = np.array([e[: N - t] @ e[t:] for t in lags]) / ee
    cl = np.arange(-M, M + 1)
    # r_eu(τ) = Σ_t e(t) u(t-τ)
    r_eu = np.array([(e[t:] @ u[: N - t]) if t >= 0 else (e[: N + t] @ u[-t:]) for t in cl]) / np.sqrt(ee * uu)
    band = float(norm.ppf(0.995) / np.sqrt(N))
    q_w = float(N * np.sum(r_e[1:] ** 2))
    thr_w = float(chi2.ppf(0.99, M))
    tested = r_eu[cl >= m0]
    q_i = float(N * np.sum(tested**2))
    thr_i = float(chi2.ppf(0.99, tested.size))
    return ResidualTest(
        residuals=e_full[skip:],
        lags=lags,
        autocorr=r_e,
        cross_lags=cl,
        cross_corr=r_eu,
        band=band,
        whiteness_stat=q_w,
        whiteness_threshold=thr_w,
        whiteness_pass=q_w < thr_w,
        independence_stat=q_i,
        independence_threshold=thr_i,
        independence_pass=q_i < thr_i,
        n_outside_auto=int(np.sum(np.abs(r_e[1:]) > band)),
        n_outside_cross=int(np.sum(np.abs(tested) > band)),
        min_cross_lag=m0,
    )


@dataclass(frozen=True, eq=False)
class OrderRow:
    """One candidate of :func:`select_order`.

    Attributes
    ----------
    orders : (int, int, int)
        ``(na, nb, nk)`` for ARX, ``(nb, nf, nk)`` for OE: polynomial orders and input
        delay in samples, all ``>= 0``.
    n_params : int
        Number ``d`` of estimated parameters (the offset included when estimated).
    loss : float
        Estimation loss ``V``: the mean squared equation error (ARX) or output error (OE)
        minimised on the estimation record, in squared output units (mm²).
    aic : float
        Akaike's information criterion ``N ln V + 2 d`` over the ``N`` equations of the
        fit (smaller is better).
    fpe : float
        Akaike's final prediction error ``V (1 + d/N) / (1 - d/N)``; ``inf`` when
        ``d >= N``.
    fit : float
        Validation :func:`fit_percent` [%] in the selection's ``fit_mode`` (100 is a
        perfect fit; it can be negative).
    model : PolynomialModel
        The fitted candidate, with the selection's ``offsets`` added to its own.
    """

    orders: tuple[int, int, int]
    n_params: int
    loss: float
    aic: float
    fpe: float
    fit: float
    model: PolynomialModel


@dataclass(frozen=True, eq=False)
class OrderSelection:
    """Result of :func:`select_order`: ``rows`` in the given order, the ``chosen`` row.

    Attributes
    ----------
    rows : tuple of OrderRow
        One row per candidate, in the order the candidates were given.
    chosen : OrderRow
        The selected row (one of ``rows``): under ``criterion="fit"`` the fewest
        parameters whose fit is within ``tol`` percentage points of the best, else the
        minimum AIC / FPE.
    criterion : {"fit", "aic", "fpe"}
        The rule ``chosen`` was picked by.
    method : {"arx", "oe"}
        Estimator of every candidate; sets how ``orders`` is read.
    fit_mode : str
        Mode of :func:`fit_percent` behind the ``fit`` column, one of :data:`FIT_MODES`.
    """

    rows: tuple[OrderRow, ...]
    chosen: OrderRow
    criterion: str
    method: str
    fit_mode: str

    @property
    def order(self) -> tuple[int, int, int]:
        """``chosen.orders``."""
        return self.chosen.orders

    def table(self) -> str:
        """Plain-text table of the rows; the chosen one marked with ``*``."""
        names = "na nb nk" if self.method == "arx" else "nb nf nk"
        lines = [f"  {names:>10} {'d':>3} {'loss':>12} {'AIC':>12} {'FPE':>12} {'fit %':>9}"]
        for r in self.rows:
            mark = "*" if r is self.chosen else " "
            o = " ".join(f"{v:2d}" for v in r.orders)
            lines.append(f"{mark} {o:>10} {r.n_params:3d} {r.loss:12.4e} {r.aic:12.1f} {r.fpe:12.4e} {r.fit:9.3f}")
        return "\n".join(lines)


_CRITERIA = ("fit", "aic", "fpe")


def select_order(
    estimation: IOData,
    validation: IOData,
    orders: Iterable[int | Sequence[int]],
    method: str = "arx",
    nk: int = 1,
    integrating: bool = False,
    criterion: str = "fit",
    tol: float = 0.5,
    fit_mode: str = "simulation",
    offsets: tuple[float, float] = (0.0, 0.0),
    offset: bool = False,
) -> OrderSelection:
    """Fit every candidate order on ``estimation`` and rank it on ``validation``.

    Parameters
    ----------
    estimation, validation : IOData
        Two separate experiments (in the same deviation variables).
    orders : iterable
        Each an int ``n`` (ARX ``na = nb = n``, OE ``nb = nf = n``, delay ``nk``) or a
        triple ``(na, nb, nk)`` (ARX) / ``(nb, nf, nk)`` (OE).
    method : {"arx", "oe"}
    nk : int, optional
        Delay for int entries.
    integrating : bool, optional
        Increment form.
    criterion : {"fit", "aic", "fpe"}, optional
        ``"fit"``: the fewest parameters whose validation fit is within ``tol`` percentage
        points of the best (parsimony, the paper's choice of 3rd order); ``"aic"`` /
        ``"fpe"``: the minimum of that column.
    tol : float, optional
        Tolerance of the ``"fit"`` criterion, ``>= 0``.
    fit_mode : str, optional
        Mode of :func:`fit_percent` for the ``fit`` column.
    offsets : (float, float), optional
        ``(u_offset, y_offset)`` added to each model's own before validation.
    offset : bool, optional
        Estimate the operating point too (see :func:`identification.models.arx`).
    """
    from dataclasses import replace

    if method not in ("arx", "oe"):
        raise IdentificationValueError(f"method must be 'arx' or 'oe', got {method!r}")
    if criterion not in _CRITERIA:
        raise IdentificationValueError(f"criterion must be one of {_CRITERIA}, got {criterion!r}")
    if fit_mode not in FIT_MODES:
        raise IdentificationValueError(f"fit_mode must be one of {FIT_MODES}, got {fit_mode!r}")
    tol = check_nonneg("tol", tol)
    nk = check_nonneg_int("nk", nk)
    cands: list[tuple[int, int, int]] = []
    for o in orders:
        if isinstance(o, (int, np.integer)) and not isinstance(o, bool):
            n = check_nonneg_int("orders[i]", o)
            cands.append((n, max(n, 1), nk) if method == "arx" else (max(n, 1), n, nk))
        else:
            t = tuple(o)
            if len(t) != 3:
                raise IdentificationValueError(f"orders entries must be an int or a triple, got {o!r}")
            cands.append(tuple(check_nonneg_int(f"orders entry {o!r}", v) for v in t))  # type: ignore[misc]
    if not cands:
        raise IdentificationValueError("orders must contain at least one candidate")
    rows = []
    for c in cands:
        fitter = arx if method == "arx" else oe
        m = fitter(estimation, *c, integrating=integrating, offset=offset)
        m = replace(m, u_offset=m.u_offset + offsets[0], y_offset=m.y_offset + offsets[1])
        N, d = m.n_samples, m.n_params
        V = max(m.loss, np.finfo(float).tiny)
        aic = N * np.log(V) + 2 * d
        fpe = V * (1 + d / N) / (1 - d / N) if d < N else np.inf
        rows.append(OrderRow(c, d, m.loss, float(aic), float(fpe), fit_percent(m, validation, fit_mode), m))
    if criterion == "fit":
        best = max(r.fit for r in rows)
        ok = [r for r in rows if r.fit >= best - tol]
        chosen = min(ok, key=lambda r: (r.n_params, -r.fit))
    elif criterion == "aic":
        chosen = min(rows, key=lambda r: r.aic)
    else:
        chosen = min(rows, key=lambda r: r.fpe)
    return OrderSelection(tuple(rows), chosen, criterion, method, fit_mode)
