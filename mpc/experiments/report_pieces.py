"""The pieces the experiments' reports share: figures without pyplot and their files, file
names from labels, and the identification's summary lines, figures (paper Figs 3-5) and
step-response table."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure  # no pyplot: no backend or global state

from identification.plotting import plot_io, plot_residuals, plot_step_response, plot_validation

from ..report import Column, Table
from ..step_response import StepResponse

__all__ = [
    "new_figure", "save_figure", "slug", "step_response_table", "model_name", "identification_summary",
    "write_identification_figures",
]


def new_figure(**kw: Any) -> Figure:
    """A matplotlib Figure without pyplot (no backend or global state); ``kw`` go to Figure.

    Parameters
    ----------
    **kw
        Keyword arguments of :class:`matplotlib.figure.Figure` (``figsize``, ``dpi``...).
    """
    return Figure(**kw)


def save_figure(fig: Any, path: Path, dpi: int = 100) -> Path:
    """Write ``fig`` to ``path`` (format from the suffix) and return the path.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : pathlib.Path
        Destination file.
    dpi : int, optional
        Resolution. Default 100.
    """
    fig.savefig(path, dpi=dpi)
    return path


def slug(label: str) -> str:
    """``label`` as a file-name part: lower-case letters and digits joined by ``_``.

    Parameters
    ----------
    label : str
        A controller label such as ``"paper DMC (p=m=20, λ=80)"``.
    """
    keep = "".join(c.lower() if c.isalnum() else "_" for c in label)
    while "__" in keep:
        keep = keep.replace("__", "_")
    return keep.strip("_") or "run"


def step_response_table(sr: StepResponse) -> Table:
    """The coefficients of ``sr`` (paper eq 11) with their increments, one row per sample.

    Parameters
    ----------
    sr : StepResponse
        The model.
    """
    k = np.arange(1, sr.N + 1)
    cols = (Column("k"), Column("t_s", csv_fmt=".6g"), Column("g_mm_per_V", csv_fmt=lambda v: repr(float(v))),
            Column("h_mm_per_V", csv_fmt=lambda v: repr(float(v))))
    return Table(cols, zip((int(i) for i in k), k * sr.Ts, sr.g, sr.increments))


def model_name(model: Any) -> str:
    """``"OE(nb=3, nf=3)"`` or ``"ARX(na=3, nb=3)"`` for a polynomial model (``na`` without
    the integrator of the increment form).

    Parameters
    ----------
    model : identification.PolynomialModel
        The identified model.
    """
    na = model.na - 1 if model.integrating_factor else model.na
    if model.method == "oe":
        return f"OE(nb={model.nb}, nf={model.nf})"
    return f"{model.method.upper()}(na={na}, nb={model.nb})"


def identification_summary(ident: Any) -> list[str]:
    """Markdown bullet lines describing an :class:`identification.IdentificationResult`.

    Parameters
    ----------
    ident : identification.IdentificationResult
        Result of :func:`identification.identify_plant`.
    """
    m = ident.model
    return [
        f"- model: {model_name(m)}, delay nk = {m.nk}"
        f"{', increment form (exact pole at 1: the bench integrates)' if m.integrating_factor else ''}",
        f"- validation fit (simulation, Fig 4): {ident.fit_percent:.1f} %",
        f"- validation fit of the increments Δy: {ident.fit_increments:.1f} %",
        f"- {ident.prediction_horizon}-step prediction fit: {ident.fit_prediction:.1f} %",
        f"- residual whiteness test: {'pass' if ident.residuals.whiteness_pass else 'fail'}, "
        f"input independence: {'pass' if ident.residuals.independence_pass else 'fail'}",
        f"- step response: N = {ident.step_response.N} coefficients, Ts = {ident.step_response.Ts:g} s",
    ]


def write_identification_figures(ident: Any, out: Path) -> list[Path]:
    """Figs 3-5 of the paper and the residual tests of ``ident`` as PNG files in ``out``.

    Parameters
    ----------
    ident : identification.IdentificationResult
        Result of :func:`identification.identify_plant`.
    out : pathlib.Path
        Existing output folder.
    """
    return [
        save_figure(plot_io(ident.data.estimation, "Fig 3: excitation and response (estimation experiment)"),
                    out / "identification_io.png"),
        save_figure(plot_validation(ident.model, ident.data.validation,
                                    "Fig 4: measured and simulated position (validation experiment)"),
                    out / "identification_validation.png"),
        save_figure(plot_step_response(ident.step_response, title="Fig 5: unit step response of the model"),
                    out / "step_response.png"),
        save_figure(plot_residuals(ident.residuals), out / "identification_residuals.png"),
    ]
