"""Multivariable DMC (Cutler & Ramaker's DMC, the paper's eqs 11-21 in block form): the
block model, eq 21 with per-output and per-input weights, the constrained controller on the
QP layer, and the contour weight for paths.

:class:`~mpc.dmc.DMC` and :class:`~mpc.constrained_dmc.ConstrainedDMC` given a model of
more than one input or output construct these (:func:`multivariable_controller`), so
``ConstrainedDMC(sr, p=20, m=10, lam=80.0, constraints=c, u0=[5, 5])`` works for a gantry.
"""

from __future__ import annotations

from typing import Any

from ...errors import MPCTypeError
from .constrained import ConstrainedMultivariableDMC
from ...contour_error import contour_weights, path_tangents
from .dmc import MultivariableDMC
from .independent import IndependentAxes
from .model import BlockModel, as_block

__all__ = ["BlockModel", "ConstrainedMultivariableDMC", "IndependentAxes", "MultivariableDMC", "contour_weights", "is_multivariable",
           "multivariable_controller", "as_block", "path_tangents"]

_BY_NAME = {"DMC": MultivariableDMC, "ConstrainedDMC": ConstrainedMultivariableDMC}


def is_multivariable(model: Any) -> bool:
    """Whether ``model`` is a multivariable step response (``g`` of shape ``(N, ny, nu)``,
    a ``1 × 1`` one included) or a grid of SISO ones.

    Parameters
    ----------
    model : object
        What a controller was given as its model.
    """
    if isinstance(model, (list, tuple)):
        return True
    return bool(getattr(model, "multivariable", False))


def multivariable_controller(cls: type, model: Any, *args: Any, **kwargs: Any) -> Any:
    """The multivariable controller standing for ``cls(model, *args, **kwargs)``.

    Parameters
    ----------
    cls : type
        :class:`~mpc.dmc.DMC` or :class:`~mpc.constrained_dmc.ConstrainedDMC` (by name).
    model : object
        A multivariable model (:func:`is_multivariable`).
    *args, **kwargs
        The controller's other arguments.

    Raises
    ------
    MPCTypeError
        ``cls`` has no multivariable form (a subclass such as ``ClippedDMC``).
    """
    target = _BY_NAME.get(cls.__name__)
    if target is None:
        raise MPCTypeError(f"{cls.__name__} takes a single-input, single-output model; for several axes use "
                           "DMC or ConstrainedDMC")
    return target(model, *args, **kwargs)
