"""Figures of the identification (paper Figs 3-5) with matplotlib. Each function returns a
:class:`matplotlib.figure.Figure` built without pyplot (no global state, any backend)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from .step_response import StepResponse

from .data import IOData
from .errors import IdentificationTypeError
from .models import PolynomialModel
from .validation import ResidualTest, fit_percent

__all__ = ["plot_io", "plot_validation", "plot_step_response", "plot_residuals"]


def plot_io(data: IOData, title: str = "Input and output signals") -> Figure:
    """Input ``u`` and output ``y`` over time (paper Fig 3)."""
    if not isinstance(data, IOData):
        raise IdentificationTypeError(f"data must be an IOData, got {type(data).__name__}")
    fig = Figure(figsize=(8, 5))
    ax_u, ax_y = fig.subplots(2, 1, sharex=True)
    ax_u.plot(data.t, data.u, lw=0.7)
    ax_u.set_ylabel(f"u [{data.u_unit}]")
    ax_y.plot(data.t, data.y, lw=0.9)
    ax_y.set_ylabel(f"y [{data.y_unit}]")
    ax_y.set_xlabel("t [s]")
    ax_u.set_title(title)
    fig.tight_layout()
    return fig


def plot_validation(model: PolynomialModel, data: IOData, title: str = "Validation") -> Figure:
    """Measured versus simulated output on validation data (paper Fig 4), with the fit."""
    if not isinstance(model, PolynomialModel):
        raise IdentificationTypeError(f"model must be a PolynomialModel, got {type(model).__name__}")
    yhat = model.simulate_record(data)
    fit = fit_percent(model, data, "simulation")
    fig = Figure(figsize=(8, 4))
    ax = fig.subplots()
    ax.plot(data.t, data.y, "k", lw=1.0, label="measured")
    ax.plot(data.t, yhat, "r--", lw=1.0, label=f"simulated ({model.method}, fit {fit:.1f} %)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"y [{data.y_unit}]")
    ax.set_title(title)
    ax.legend(loc="best")
    fig.tight_layout()
    return fig


def plot_step_response(sr: StepResponse | PolynomialModel, N: int = 100, title: str = "Unit step response") -> Figure:
    """Step-response coefficients ``g_1..g_N`` (paper Fig 5); for an integrating model also
    the increments ``h_i``, which settle."""
    if isinstance(sr, PolynomialModel):
        sr = sr.step_response(N)
    if not isinstance(sr, StepResponse):
        raise IdentificationTypeError(f"sr must be a StepResponse or PolynomialModel, got {type(sr).__name__}")
    k = np.arange(1, sr.N + 1)
    fig = Figure(figsize=(8, 4 if not sr.integrating else 6))
    axes = fig.subplots(2 if sr.integrating else 1, 1, sharex=True, squeeze=False)[:, 0]
    axes[0].step(k * sr.Ts, sr.g, where="post")
    axes[0].set_ylabel("g [mm/V]")
    axes[0].set_title(title)
    if sr.integrating:
        axes[1].step(k * sr.Ts, sr.increments, where="post", color="C1")
        axes[1].set_ylabel("h = Δg [mm/V per sample]")
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    return fig


def plot_residuals(test: ResidualTest, title: str = "Residual analysis") -> Figure:
    """Residual autocorrelation and input-residual cross-correlation with the 99 % band."""
    if not isinstance(test, ResidualTest):
        raise IdentificationTypeError(f"test must be a ResidualTest, got {type(test).__name__}")
    fig = Figure(figsize=(8, 5))
    ax_a, ax_c = fig.subplots(2, 1)
    for ax, lags, r, name, ok in (
        (ax_a, test.lags, test.autocorr, "autocorrelation of ε", test.whiteness_pass),
        (ax_c, test.cross_lags, test.cross_corr, "cross-correlation ε, u", test.independence_pass),
    ):
        ax.stem(lags, r, basefmt=" ")
        ax.axhline(test.band, color="r", ls="--", lw=0.8)
        ax.axhline(-test.band, color="r", ls="--", lw=0.8)
        ax.set_ylabel("r")
        ax.set_title(f"{name}: {'pass' if ok else 'fail'} (99 %)")
    ax_c.set_xlabel("lag [samples]")
    fig.suptitle(title)
    fig.tight_layout()
    return fig
