"""The checks of :class:`identification.StepResponse`'s coefficients and integrating flags."""

from __future__ import annotations

from typing import Any, Iterable

import numpy as np

from .errors import IdentificationTypeError, IdentificationValueError

__all__ = ["G_MAX", "coefficients", "pair_flags", "pair_grid"]

#: Largest magnitude of a step-response coefficient: no plant in mm and V comes near it, and
#: beyond it the DMC's ``GᵀG`` (paper eq 21) overflows for long horizons.
G_MAX = 1e12


def coefficients(g_in: object) -> np.ndarray:
    """``g`` as a new float array, 1-D (SISO) or 3-D (multivariable), checked."""
    try:
        g = np.array(g_in, dtype=float)
    except (TypeError, ValueError):
        raise IdentificationTypeError(f"g must be an array of real numbers, got {g_in!r}") from None
    if g.ndim not in (0, 1, 3):
        raise IdentificationValueError(
            f"g must be 1-D [g1, ..., gN] (SISO) or 3-D (N, ny, nu) (multivariable), got an array "
            f"of shape {g.shape}; for scipy.signal.dstep output use StepResponse.from_dstep")
    if g.ndim == 0:
        g = g.reshape(-1)
    if g.size == 0:
        raise IdentificationValueError(
            f"g must be a non-empty array of step-response coefficients, got shape {g.shape}")
    if not np.all(np.isfinite(g)):
        raise IdentificationValueError("g must contain only finite values (no NaN or inf)")
    if not np.any(g != 0.0):
        raise IdentificationValueError("g must not be all zero: such a plant cannot be controlled")
    if np.max(np.abs(g)) > G_MAX:
        raise IdentificationValueError(
            f"g must have coefficients within ±{G_MAX:g} (output units per input unit), got "
            f"max |g| = {np.max(np.abs(g)):g}: a unit mistake? (the dynamic matrix would overflow)")
    return g


def pair_flags(integrating: object, shape: tuple[int, ...]) -> np.ndarray:
    """The integrating flags of a multivariable model as a new ``(ny, nu)`` bool array."""
    if isinstance(integrating, (bool, np.bool_)):
        return np.full(shape, bool(integrating))
    flags = np.array(integrating)
    if flags.dtype != bool or flags.shape != shape:
        raise IdentificationValueError(
            f"integrating must be a bool or a {shape} array of bools (one per (output, input) "
            f"pair), got {integrating!r}")
    return flags


def pair_grid(pairs: Iterable[Iterable[object]], kind: type) -> list[list[Any]]:
    """``pairs`` as a rectangular list of rows of SISO ``kind`` (StepResponse) models or None."""
    try:
        rows = [list(row) for row in pairs]
    except TypeError:
        raise IdentificationValueError("pairs must be a sequence of rows of StepResponse or None") from None
    if not rows or not rows[0] or any(len(row) != len(rows[0]) for row in rows):
        raise IdentificationValueError(
            f"pairs must be a non-empty rectangular grid (ny rows of nu pairs), got row lengths "
            f"{[len(row) for row in rows]}")
    for row in rows:
        for p in row:
            if p is not None and not (isinstance(p, kind) and not p.multivariable):
                raise IdentificationValueError(f"pairs must hold SISO StepResponses or None, got {p!r}")
    if all(p is None for row in rows for p in row):
        raise IdentificationValueError("pairs must hold at least one StepResponse (not all None)")
    return rows
