"""Speed-dependent stroke margins: how far the bench may run past the DMC's prediction,
per prediction step, in each direction, as a function of the speed it has now.

A constant margin per prediction step (:func:`identification.prediction_margins`) has to
cover the worst case everywhere: the large errors of a fast approach braked at the slew
limit (:mod:`identification.braking`) then tighten the limits by the same amount at rest,
where the prediction is good, and a setpoint near a limit becomes unreachable. The errors
depend on the state: at rest the bench stays put (or lags the model out of the dead band),
at full speed it decelerates later than the linear model says. :class:`SpeedMargins`
keeps, for each signed speed bin ``v`` (the last measured increment, mm per sample) and
each step ``k``, the ``quantile`` of the error above the prediction (``e_k > 0``: the upper
margin) and below it (the lower margin) seen on records; the controller looks the
margins up with the speed it measures at each step (``ConstrainedDMC(y_margin=...)``).

Only errors in the direction the prediction moves count: a sample enters the upper table
at step k when the predicted displacement ``ŷ(t+k|t) − y(t)`` is ``>= 0`` (the prediction
approaches or holds the upper side), the lower table when it is ``<= 0``. A bench that
lags a prediction moving away from a limit (a breakaway delayed by the dead band) does
not approach that limit, and counting those lags would tighten the limits at rest by
tens of millimetres for nothing; a bench that runs on past a prediction that brakes
towards a limit is exactly what the margin is for.

The errors are those of the predictor the controller uses: for an integrating model the
increment form (the measured slope held: ``ŷ(t+k|t) = y(t) + k·(Δy(t) − Δy_m(t)) +
y_m(t+k) − y_m(t)``, :mod:`mpc.dmc`), else the position form (eq 13-15, the offset held),
with ``y_m`` the model simulated over each record from its input.

Both tables are made non-decreasing in k and, on each side of rest, in ``|v|`` (a faster
speed never gets a smaller margin than a slower one in the same direction: the fastest bin
covers every faster speed), and bins with fewer than ``min_samples`` samples take the
values of their slower neighbour.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ._checks import check_fraction, check_positive_int
from .data import IOData
from .errors import IdentificationTypeError, IdentificationValueError
from .models import PolynomialModel

__all__ = ["SpeedMargins", "speed_margins", "predictor_errors"]

DEFAULT_SPEED_EDGES: tuple[float, ...] = (0.05, 1.0, 3.0, 6.0, 9.0)
"""Bin edges of |Δy| (mm per sample): rest below 0.05 (50 sensor counts of 1 µm), then
slow to full speed (~11.5 mm per sample at 10 V on the default bench)."""


def predictor_errors(model: PolynomialModel, data: IOData,
                     horizon: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Errors ``e_k(t) = y(t+k) − ŷ(t+k|t)`` of the controller's predictor (module
    docstring), the predicted displacements ``ŷ(t+k|t) − y(t)`` and the speed ``Δy(t)``
    they start from.

    Parameters
    ----------
    model : PolynomialModel
        Identified model; its ``integrating`` flag selects the predictor's form.
    data : IOData
        A record (not the estimation record, for honest margins).
    horizon : int
        Largest ``k``, ``>= 1``, at most ``n − 2``.

    Returns
    -------
    errors : numpy.ndarray, shape (horizon, n − horizon − 1)
        Row ``k − 1`` holds ``e_k(t)`` for ``t = 1 … n − horizon − 1`` (mm).
    displacement : numpy.ndarray, shape (horizon, n − horizon − 1)
        ``ŷ(t+k|t) − y(t)`` (mm), the same layout.
    speed : numpy.ndarray, shape (n − horizon − 1,)
        ``y(t) − y(t − 1)`` (mm per sample).
    """
    if not isinstance(model, PolynomialModel):
        raise IdentificationTypeError(f"model must be a PolynomialModel, got {type(model).__name__}")
    if not isinstance(data, IOData):
        raise IdentificationTypeError(f"data must be an IOData, got {type(data).__name__}")
    horizon = check_positive_int("horizon", horizon)
    if horizon > data.n - 2:
        raise IdentificationValueError(f"horizon must be at most n - 2 = {data.n - 2} for this record, got {horizon}")
    ym = model.simulate_record(data)
    y = data.y
    t = np.arange(1, data.n - horizon)
    speed = y[t] - y[t - 1]
    slip = speed - (ym[t] - ym[t - 1]) if model.integrating else np.zeros(t.size)
    disp = np.array([(ym[t + k] - ym[t]) + k * slip for k in range(1, horizon + 1)])
    e = np.array([y[t + k] - y[t] for k in range(1, horizon + 1)]) - disp
    return e, disp, speed


@dataclass(frozen=True, eq=False)
class SpeedMargins:
    """Stroke margins per prediction step as a function of the measured speed (module docstring).

    Attributes
    ----------
    edges : numpy.ndarray, shape (nb,)
        Increasing positive bin edges of ``|Δy|`` (mm per sample); the signed bins are
        ``(−∞, −e_nb), …, (−e_1, −e_0]``, rest ``(−e_0, e_0)``, ``[e_0, e_1), …, [e_nb, ∞)``.
    upper, lower : numpy.ndarray, shape (2·nb + 1, horizon)
        Margins (mm, ``>= 0``) of the upper and the lower stroke limit per signed bin
        (row ``nb`` is rest) and prediction step.
    quantile : float
        The quantile the tables were fitted at.
    samples : numpy.ndarray of int, shape (2·nb + 1,)
        Samples per bin in the records.
    """

    edges: np.ndarray
    upper: np.ndarray
    lower: np.ndarray
    quantile: float
    samples: np.ndarray

    def __post_init__(self) -> None:
        e = np.asarray(self.edges, dtype=float)
        up, lo = np.asarray(self.upper, dtype=float), np.asarray(self.lower, dtype=float)
        nbin = 2 * e.size + 1
        if e.ndim != 1 or e.size == 0 or not np.all(np.isfinite(e)) or e[0] <= 0 or np.any(np.diff(e) <= 0):
            raise IdentificationValueError(f"edges must be increasing positive speeds, got {self.edges!r}")
        for name, a in (("upper", up), ("lower", lo)):
            if a.ndim != 2 or a.shape[0] != nbin or a.shape[1] == 0:
                raise IdentificationValueError(f"{name} must have shape (2·len(edges) + 1, horizon) = ({nbin}, h), "
                                               f"got {a.shape}")
            if not np.all(np.isfinite(a)) or np.any(a < 0.0):
                raise IdentificationValueError(f"{name} must hold finite margins >= 0 mm")
        if up.shape != lo.shape:
            raise IdentificationValueError(f"upper and lower must have the same shape, got {up.shape} and {lo.shape}")
        for a in (e, up, lo):
            a.setflags(write=False)
        object.__setattr__(self, "edges", e)
        object.__setattr__(self, "upper", up)
        object.__setattr__(self, "lower", lo)

    @property
    def horizon(self) -> int:
        """Number of prediction steps in the tables."""
        return int(self.upper.shape[1])

    def bin(self, speed: float) -> int:
        """Row of the tables for a measured speed (mm per sample; NaN counts as rest).

        Parameters
        ----------
        speed : float
            ``y(t) − y(t − 1)``, mm per sample.
        """
        s = float(speed)
        if not np.isfinite(s):
            s = 0.0
        i = int(np.searchsorted(self.edges, abs(s), side="right"))
        nb = self.edges.size
        return nb + (i if s > 0 else -i)

    def at(self, speed: float, p: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The upper and lower margins ``δ_1..δ_p`` (mm) at a measured speed.

        Parameters
        ----------
        speed : float
            ``y(t) − y(t − 1)``, mm per sample.
        p : int or None, optional
            Steps wanted; beyond :attr:`horizon` the last value is held. Default
            :attr:`horizon`.
        """
        i = self.bin(speed)
        up, lo = self.upper[i], self.lower[i]
        if p is None or p == up.size:
            return up, lo
        p = check_positive_int("p", p)
        idx = np.minimum(np.arange(p), up.size - 1)
        return up[idx], lo[idx]

    def largest(self) -> float:
        """The largest margin in either table (mm)."""
        return float(max(self.upper.max(), self.lower.max()))


def _monotone(table: np.ndarray, counts: np.ndarray, min_samples: int) -> np.ndarray:
    """Fill thin cells (fewer than ``min_samples``, per bin and step) from the slower
    neighbour and make ``table`` non-decreasing outwards from rest (row ``nb``) on each
    side and in k. A thin cell at rest takes the largest value of its column."""
    t = table.copy()
    nb = (t.shape[0] - 1) // 2
    thin = counts < min_samples
    rest_thin = thin[nb]
    t[nb, rest_thin] = t[:, rest_thin].max(axis=0)
    for side in (range(nb + 1, 2 * nb + 1), range(nb - 1, -1, -1)):
        prev = nb
        for i in side:
            t[i] = np.where(thin[i], t[prev], np.maximum(t[i], t[prev]))
            prev = i
    return np.maximum.accumulate(t, axis=1)


def speed_margins(model: PolynomialModel, records: IOData | Sequence[IOData], horizon: int,
                  quantile: float = 0.99, *, edges: Sequence[float] = DEFAULT_SPEED_EDGES,
                  min_samples: int = 20) -> SpeedMargins:
    """Fit :class:`SpeedMargins` on records (e.g. the validation experiment and a
    :func:`identification.braking_experiment`).

    Parameters
    ----------
    model : PolynomialModel
        Identified model (its predictor: module docstring).
    records : IOData or sequence of IOData
        Records the model was not fitted on, each longer than ``horizon + 2`` samples.
    horizon : int
        Prediction horizon p, ``>= 1``.
    quantile : float, optional
        Quantile of the errors per bin and step, in ``(0, 1]``. Default 0.99.
    edges : sequence of float, optional
        Increasing positive bin edges of ``|Δy|``, mm per sample.
    min_samples : int, optional
        Fewest samples for a bin to have its own values, ``>= 1``. Default 20.

    Returns
    -------
    SpeedMargins

    Raises
    ------
    IdentificationValueError
        Bad arguments, or fewer than ``min_samples`` samples at rest in the records.
    """
    q = check_fraction("quantile", quantile, closed_high=True)
    min_samples = check_positive_int("min_samples", min_samples)
    recs = [records] if isinstance(records, IOData) else list(records)
    if not recs:
        raise IdentificationValueError("records must hold at least one IOData")
    e_all, d_all, v_all = zip(*(predictor_errors(model, r, horizon) for r in recs))
    e, disp, v = np.concatenate(e_all, axis=1), np.concatenate(d_all, axis=1), np.concatenate(v_all)
    proto = SpeedMargins(np.asarray(edges, dtype=float), np.zeros((2 * len(edges) + 1, 1)),
                         np.zeros((2 * len(edges) + 1, 1)), q, np.zeros(0))
    bins = np.array([proto.bin(s) for s in v])
    nbin = 2 * proto.edges.size + 1
    counts = np.bincount(bins, minlength=nbin)
    tables = []
    for sign in (1.0, -1.0):           # upper side: e where the prediction moves up; lower: −e, down
        table, cells = np.zeros((nbin, horizon)), np.zeros((nbin, horizon), dtype=int)
        for i in np.flatnonzero(counts):
            ei, di = sign * e[:, bins == i], sign * disp[:, bins == i]
            for k in range(horizon):
                sel = ei[k, di[k] >= 0.0]
                cells[i, k] = sel.size
                table[i, k] = max(float(np.quantile(sel, q)), 0.0) if sel.size else 0.0
        if cells[nbin // 2].max() < min_samples:
            raise IdentificationValueError(
                f"the records hold {counts[nbin // 2]} samples at rest, fewer than min_samples = {min_samples}")
        tables.append(_monotone(table, cells, min_samples))
    return SpeedMargins(proto.edges, tables[0], tables[1], q, counts)
