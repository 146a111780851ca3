"""Speed-dependent stroke margins: how far the bench may run past the DMC's prediction,
per prediction step, in each direction, as a function of the speed it has now.

A constant margin per prediction step (:func:`identification.prediction_margins`) has to
cover the worst case everywhere: the large errors of a fast approach braked at the slew
limit (:mod:`identification.braking`) then tighten the limits by the same amount at rest,
where the prediction is good, and a setpoint near a limit becomes unreachable. The errors
depend on the state: at rest the bench stays put (or lags the model out of the dead band),
at full speed it decelerates later than the linear model says, and the error grows with
how far the prediction travels. :class:`SpeedMargins` models the error ``e_k`` beyond a
prediction that moves by ``D_k = ŷ(t+k|t) − y(t)`` towards a side as
``e_k <= max(a_k, c_k·D_k)``: an offset ``a_k`` (mm) for plans that barely move and a
relative overrun ``c_k`` for plans that travel, both per signed speed bin ``v`` (the last
measured increment, mm per sample) and step, the ``quantile`` of what records show
(``a_k`` over samples with ``D_k`` below ``small_mm``, ``c_k`` of ``e_k / D_k`` over the
others). The constraint ``ŷ + max(a, c·(ŷ − y)) <= y_max`` is two linear bounds on the same
prediction, so it stays one stroke row with the bound ``min(y_max − a, y + (y_max − y) /
(1 + c))``: the margin :meth:`SpeedMargins.margins` returns is ``max(a, c/(1+c)·(y_max −
y))``, small near the limit at rest (so a setpoint next to a limit stays reachable) and
wide on a fast approach from afar. The controller looks it up at each step with the
speed and position it measures (``ConstrainedDMC(y_margin=...)``).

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

The offsets are made non-decreasing in k; offsets and gains are made non-decreasing in
``|v|`` on the side they guard (the upper tables for upward speeds, the lower for
downward: a faster approach never gets a smaller margin than a slower one, and the
fastest bin covers every faster speed); cells (bin and step) with fewer than
``min_samples`` samples take the values of their slower neighbour.
"""

from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from ._checks import check_fraction, check_positive, check_positive_int
from .data import IOData
from .errors import IdentificationTypeError, IdentificationValueError
from .models import PolynomialModel

__all__ = ["SpeedMargins", "speed_margins", "predictor_errors"]

DEFAULT_SPEED_EDGES: tuple[float, ...] = (0.05, 1.0, 3.0, 6.0, 9.0)
"""Bin edges of |Δy| (mm per sample): rest below 0.05 (50 sensor counts of 1 µm), then
slow to the bench's full speed."""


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
        Offsets ``a`` (mm, ``>= 0``) of the upper and the lower stroke limit per signed bin
        (row ``nb`` is rest) and prediction step.
    upper_gain, lower_gain : numpy.ndarray, shape (2·nb + 1, horizon)
        Relative overruns ``c`` (``>= 0``), same layout.
    quantile : float
        The quantile the tables were fitted at.
    samples : numpy.ndarray of int, shape (2·nb + 1,)
        Samples per bin in the records.
    """

    edges: np.ndarray
    upper: np.ndarray
    lower: np.ndarray
    upper_gain: np.ndarray
    lower_gain: np.ndarray
    quantile: float
    samples: np.ndarray
    _edge_list: tuple = field(init=False, repr=False, compare=False)
    _k_upper: np.ndarray = field(init=False, repr=False, compare=False)
    _k_lower: np.ndarray = field(init=False, repr=False, compare=False)
    _a2: np.ndarray = field(init=False, repr=False, compare=False)
    _k2: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        e = np.asarray(self.edges, dtype=float)
        nbin = 2 * e.size + 1
        if e.ndim != 1 or e.size == 0 or not np.all(np.isfinite(e)) or e[0] <= 0 or np.any(np.diff(e) <= 0):
            raise IdentificationValueError(f"edges must be increasing positive speeds, got {self.edges!r}")
        object.__setattr__(self, "edges", e)
        e.setflags(write=False)
        shape = None
        for name in ("upper", "lower", "upper_gain", "lower_gain"):
            a = np.array(getattr(self, name), dtype=float)
            if a.ndim != 2 or a.shape[0] != nbin or a.shape[1] == 0:
                raise IdentificationValueError(f"{name} must have shape (2·len(edges) + 1, horizon) = ({nbin}, h), "
                                               f"got {a.shape}")
            if not np.all(np.isfinite(a)) or np.any(a < 0.0):
                raise IdentificationValueError(f"{name} must hold finite values >= 0")
            if shape is not None and a.shape != shape:
                raise IdentificationValueError(f"upper, lower and the gains must have the same shape, got {a.shape} "
                                               f"and {shape}")
            shape = a.shape
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        # derived, for the per-step lookup: the edges as a tuple (bisect), c/(1+c)
        object.__setattr__(self, "_edge_list", tuple(float(v) for v in e))
        for name, gain in (("_k_upper", self.upper_gain), ("_k_lower", self.lower_gain)):
            k = gain / (1.0 + gain)
            k.setflags(write=False)
            object.__setattr__(self, name, k)
        # both sides stacked per bin, (nbin, 2, horizon): one multiply and one maximum a step
        object.__setattr__(self, "_a2", np.stack([self.upper, self.lower], axis=1))
        object.__setattr__(self, "_k2", np.stack([self._k_upper, self._k_lower], axis=1))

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
        if s != s or s in (np.inf, -np.inf):
            s = 0.0
        i = bisect_right(self._edge_list, abs(s))
        nb = len(self._edge_list)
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
        return self._rows(self.bin(speed), p, self.upper, self.lower)

    def gains(self, speed: float, p: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The upper and lower relative overruns ``c_1..c_p`` at a measured speed.

        Parameters
        ----------
        speed : float
            ``y(t) − y(t − 1)``, mm per sample.
        p : int or None, optional
            Steps wanted, as for :meth:`at`.
        """
        return self._rows(self.bin(speed), p, self.upper_gain, self.lower_gain)

    def _rows(self, i: int, p: int | None, up: np.ndarray, lo: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if p is None or p == up.shape[1]:
            return up[i], lo[i]
        p = check_positive_int("p", p)
        idx = np.minimum(np.arange(p), up.shape[1] - 1)
        return up[i, idx], lo[i, idx]

    def margins(self, speed: float, y: float, y_min: float, y_max: float,
                p: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The margins ``δ_1..δ_p`` (mm) of the upper and the lower limit at a measured
        speed and position: ``max(a, c/(1+c)·d)`` with ``d`` the distance to that limit
        (``>= 0``, at most ``y_max − y_min``; 0 for an infinite limit's margin, module
        docstring). A relative overrun
    needs the prediction to travel at least ``small_mm``: where the records never saw
    that from rest within k steps, ``c_k`` at rest is 0.

        Parameters
        ----------
        speed : float
            ``y(t) − y(t − 1)``, mm per sample.
        y : float
            Measured position ``y(t)``, mm.
        y_min, y_max : float
            The stroke limits, mm (``±inf`` when absent).
        p : int or None, optional
            Steps wanted, as for :meth:`at`.
        """
        i = self.bin(speed)
        finite = abs(y_max - y_min) != np.inf
        band = y_max - y_min if finite else np.inf
        d_up = min(max(y_max - y, 0.0), band) if abs(y_max) != np.inf else 0.0
        d_lo = min(max(y - y_min, 0.0), band) if abs(y_min) != np.inf else 0.0
        if p is None or p == self.horizon:
            both = self._k2[i] * np.array(((d_up,), (d_lo,)))
            np.maximum(both, self._a2[i], out=both)
            return both[0], both[1]
        a_up, a_lo = self._rows(i, p, self.upper, self.lower)
        k_up, k_lo = self._rows(i, p, self._k_upper, self._k_lower)
        return np.maximum(a_up, k_up * d_up), np.maximum(a_lo, k_lo * d_lo)

    def columns(self, steps: Sequence[int] | np.ndarray) -> "SpeedMargins":
        """The margins of the prediction steps ``steps`` only (0-based; beyond
        :attr:`horizon` the last step's), so that :meth:`margins` with ``p=None`` returns
        exactly the values a QP's stroke rows need (computed once, not per step).

        Parameters
        ----------
        steps : sequence of int
            Prediction steps (0-based), ``>= 0``.
        """
        idx = np.minimum(np.asarray(steps, dtype=int), self.horizon - 1)
        if idx.size == 0 or idx.min() < 0:
            raise IdentificationValueError(f"steps must be a non-empty sequence of steps >= 0, got {steps!r}")
        return SpeedMargins(self.edges, self.upper[:, idx], self.lower[:, idx], self.upper_gain[:, idx],
                            self.lower_gain[:, idx], self.quantile, self.samples)

    def largest(self) -> float:
        """The largest offset ``a`` in either table (mm)."""
        return float(max(self.upper.max(), self.lower.max()))


def _monotone(table: np.ndarray, counts: np.ndarray, min_samples: int, ahead: int,
              in_k: bool = True, fill_rest: bool = True) -> np.ndarray:
    """Fill thin cells (fewer than ``min_samples``, per bin and step) from the slower
    neighbour, make ``table`` non-decreasing outwards from rest (row ``nb``) on the side
    ``ahead`` (+1: moving up, the upper table; −1: the lower) and, with ``in_k``, in k.
    With ``fill_rest`` a thin cell at rest takes the largest value of its column; without,
    it keeps its own value (0 when empty)."""
    t = table.copy()
    nb = (t.shape[0] - 1) // 2
    thin = counts < min_samples
    if fill_rest:
        rest_thin = thin[nb]
        t[nb, rest_thin] = t[:, rest_thin].max(axis=0)
    for direction, side in ((1, range(nb + 1, 2 * nb + 1)), (-1, range(nb - 1, -1, -1))):
        prev = nb
        for i in side:
            grown = np.maximum(t[i], t[prev]) if direction == ahead else t[i]
            t[i] = np.where(thin[i], t[prev], grown)
            prev = i
    return np.maximum.accumulate(t, axis=1) if in_k else t


def _cells(e: np.ndarray, disp: np.ndarray, bins: np.ndarray, nbin: int, q: float,
           small: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per bin and step: the ``q``-quantile offset over samples whose displacement towards
    the side is in ``[0, small)``, the ``q``-quantile of ``e / D`` over those with ``D >=
    small``, and the sample counts of each (errors and displacements already signed
    towards the side)."""
    horizon = e.shape[0]
    a, c = np.zeros((nbin, horizon)), np.zeros((nbin, horizon))
    na, nc = np.zeros((nbin, horizon), dtype=int), np.zeros((nbin, horizon), dtype=int)
    for i in np.unique(bins):
        ei, di = e[:, bins == i], disp[:, bins == i]
        for k in range(horizon):
            near = (di[k] >= 0.0) & (di[k] < small)
            far = di[k] >= small
            na[i, k], nc[i, k] = int(near.sum()), int(far.sum())
            if na[i, k]:
                a[i, k] = max(float(np.quantile(ei[k, near], q)), 0.0)
            if nc[i, k]:
                c[i, k] = max(float(np.quantile(ei[k, far] / di[k, far], q)), 0.0)
    return a, c, na, nc


def speed_margins(model: PolynomialModel, records: IOData | Sequence[IOData], horizon: int,
                  quantile: float = 0.99, *, edges: Sequence[float] = DEFAULT_SPEED_EDGES,
                  min_samples: int = 20, small_mm: float = 20.0) -> SpeedMargins:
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
        Fewest samples for a cell to have its own values, ``>= 1``. Default 20.
    small_mm : float, optional
        Predicted displacement (mm, ``> 0``) below which a sample counts towards the
        offset ``a`` rather than the relative overrun ``c``. Default 20: the relative
        error of short predicted travels is large (a 2 mm plan overrun by 2 mm is 100 %),
        and multiplied by the distance to a limit it would tighten the limits by tens of
        millimetres far from them; too large a threshold leaves fast approaches to the
        offset alone.

    Returns
    -------
    SpeedMargins

    Raises
    ------
    IdentificationValueError
        Bad arguments, or fewer than ``min_samples`` near-still samples at rest.
    """
    q = check_fraction("quantile", quantile, closed_high=True)
    min_samples = check_positive_int("min_samples", min_samples)
    small = check_positive("small_mm", small_mm, unit="mm")
    recs = [records] if isinstance(records, IOData) else list(records)
    if not recs:
        raise IdentificationValueError("records must hold at least one IOData")
    e_all, d_all, v_all = zip(*(predictor_errors(model, r, horizon) for r in recs))
    e, disp, v = np.concatenate(e_all, axis=1), np.concatenate(d_all, axis=1), np.concatenate(v_all)
    nbin = 2 * len(edges) + 1
    zeros = np.zeros((nbin, 1))
    proto = SpeedMargins(np.asarray(edges, dtype=float), zeros, zeros, zeros, zeros, q, np.zeros(0))
    bins = np.array([proto.bin(s) for s in v])
    out = []
    for sign in (1.0, -1.0):           # upper side: e where the prediction moves up; lower: −e, down
        a, c, na, nc = _cells(sign * e, sign * disp, bins, nbin, q, small)
        if na[nbin // 2].max() < min_samples:
            raise IdentificationValueError(f"the records hold {int(na[nbin // 2].max())} near-still samples at rest, "
                                           f"fewer than min_samples = {min_samples}")
        out.append((_monotone(a, na, min_samples, int(sign)),
                    _monotone(c, nc, min_samples, int(sign), in_k=False, fill_rest=False)))
    return SpeedMargins(proto.edges, out[0][0], out[1][0], out[0][1], out[1][1], q,
                        np.bincount(bins, minlength=nbin))
