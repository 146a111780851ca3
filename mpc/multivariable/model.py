r"""The multivariable step-response model in block form (paper eqs 11-19 for ny outputs and
nu inputs, Cutler & Ramaker's DMC).

Ordering: the moves are stacked input by input, ``x = [Δu_1(t..t+m−1), …, Δu_nu(t..t+m−1)]``,
the predictions output by output, ``ŷ = [ŷ_1(t+1..t+p), …, ŷ_ny(t+1..t+p)]``. The dynamic
matrix is then the ``ny × nu`` array of the SISO dynamic matrices of eq 18,
``G = [G_ij]``, ``G_ij[k, l] = g_ij(k − l + 1)``, and ``ŷ = G x + f`` (eq 19).

Free response, output by output, from the last N moves of every input (each pair's model is
a :class:`~identification.step_response.StepResponse`). An output whose pairs include an
integrating one uses the increment form of :mod:`mpc.dmc` for all its pairs (a stable
pair's increments settle at 0, so the form holds for it too), the others the position form
of eq 15:

.. math::

    f_i(t+k) = y_i(t) + \sum_j \sum_{l=1}^{N} (c_{ij,k+l} − c_{ij,l})\, Δu_j(t−l)
    \quad\text{(position, } c = g\text{)},

    f_i(t+k) = y_i(t) + \sum_{r=1}^{k} \Big[dy_i(t) + \sum_j \sum_{l=1}^{N}
    (h_{ij,r+l} − h_{ij,l})\, Δu_j(t−l)\Big] \quad\text{(increment, } c = h\text{)}.

Moves older than N samples do not enter either (their coefficient differences vanish once
the responses have settled), so the history is the last N moves of each input.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from ..errors import MPCTypeError, MPCValueError
from ..step_response import StepResponse

__all__ = ["BlockModel", "check_weights", "pairs_of"]


def pairs_of(model: Any) -> tuple[tuple[StepResponse, ...], ...]:
    """The ``ny × nu`` grid of SISO step responses of a multivariable model.

    Parameters
    ----------
    model : object
        A multivariable step response with ``ny``, ``nu`` and ``siso(i, j)`` (the
        ``StepResponse`` of :mod:`identification`), or a nested sequence ``[[sr_11, …], …]``
        of SISO :class:`StepResponse` of one ``Ts``.

    Raises
    ------
    MPCTypeError
        Neither form.
    MPCValueError
        Ragged rows or another sampling period in a pair.
    """
    if callable(getattr(model, "siso", None)) and hasattr(model, "ny") and hasattr(model, "nu"):
        grid = tuple(tuple(model.siso(i, j) for j in range(int(model.nu))) for i in range(int(model.ny)))
    elif isinstance(model, Sequence) and model and all(isinstance(r, Sequence) for r in model):
        grid = tuple(tuple(r) for r in model)
    else:
        raise MPCTypeError(f"model must be a multivariable StepResponse (ny, nu, siso) or a grid of StepResponse, "
                           f"got {type(model).__name__}")
    if len({len(r) for r in grid}) != 1 or not grid[0]:
        raise MPCValueError("model's grid must have one StepResponse per (output, input) pair, rows of equal length")
    for row in grid:
        for sr in row:
            if not isinstance(sr, StepResponse):
                raise MPCTypeError(f"each pair of model must be a StepResponse, got {type(sr).__name__}")
    Ts = {sr.Ts for row in grid for sr in row}
    if len(Ts) != 1:
        raise MPCValueError(f"every pair of model must have the same Ts, got {sorted(Ts)}")
    return grid


class BlockModel:
    """Dynamic matrix and free response of a multivariable step-response model (module
    docstring), for horizons ``p``, ``m`` and model horizon ``N``.

    Parameters
    ----------
    grid : tuple of tuple of StepResponse
        ``grid[i][j]``: the response of output i to input j (:func:`pairs_of`).
    p, m, N : int
        Prediction, control and model horizons (checked by the controller).

    Attributes
    ----------
    ny, nu : int
        Outputs and inputs.
    Ts : float
        Sampling period (s).
    integrating : numpy.ndarray of bool, shape (ny,)
        Whether each output uses the increment form.
    G : numpy.ndarray, shape (ny·p, nu·m)
        The block dynamic matrix (read-only).
    """

    def __init__(self, grid: tuple[tuple[StepResponse, ...], ...], p: int, m: int, N: int) -> None:
        self.grid, self.p, self.m, self.N = grid, p, m, N
        self.ny, self.nu = len(grid), len(grid[0])
        self.Ts = float(grid[0][0].Ts)
        self.integrating = np.array([any(sr.integrating for sr in row) for row in grid])
        G = np.zeros((self.ny * p, self.nu * m))
        D = np.zeros((self.ny * p, self.nu * N))
        for i, row in enumerate(grid):
            for j, sr in enumerate(row):
                g = sr.extended(p)
                for col in range(m):
                    G[i * p + col : (i + 1) * p, j * m + col] = g[: p - col]
                c = sr.extended_increments(N + p) if self.integrating[i] else sr.extended(N + p)
                k = np.arange(1, p + 1)[:, None]
                lag = np.arange(1, N + 1)[None, :]
                D[i * p : (i + 1) * p, j * N : (j + 1) * N] = c[k + lag - 1] - c[lag - 1]
        for a in (G, D):
            a.setflags(write=False)
        self.G, self._D = G, D

    def free_response(self, y: np.ndarray, dy: np.ndarray, du_past: np.ndarray) -> np.ndarray:
        """``f`` stacked output by output, shape ``(ny·p,)`` (module docstring).

        Parameters
        ----------
        y : numpy.ndarray, shape (ny,)
            Measured outputs ``y(t)`` (mm).
        dy : numpy.ndarray, shape (ny,)
            Measured ``y(t) − y(t−1)`` (used by the integrating outputs only).
        du_past : numpy.ndarray, shape (nu, N)
            ``du_past[j, l−1] = Δu_j(t−l)``.
        """
        delta = (self._D @ du_past.reshape(-1)).reshape(self.ny, self.p)
        f = np.empty((self.ny, self.p))
        for i in range(self.ny):
            if self.integrating[i]:
                f[i] = y[i] + np.cumsum(dy[i] + delta[i])
            else:
                f[i] = y[i] + delta[i]
        return f.reshape(-1)


def check_weights(name: str, weights: object, n: int) -> np.ndarray:
    """Per-output or per-input weights: None (all 1), a number or ``n`` numbers, finite and
    ``> 0``.

    Parameters
    ----------
    name : str
        The argument's name, for the message.
    weights : object
        The value given.
    n : int
        How many there must be.
    """
    if weights is None:
        return np.ones(n)
    try:
        w = np.broadcast_to(np.asarray(weights, dtype=float), (n,)).copy()
    except (TypeError, ValueError):
        raise MPCValueError(f"{name} must be a number or {n} numbers > 0, got {weights!r}") from None
    if not np.all(np.isfinite(w)) or np.any(w <= 0.0):
        raise MPCValueError(f"{name} must hold finite numbers > 0, got {w}")
    return w
