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

from ...errors import MPCTypeError, MPCValueError
from ...step_response import StepResponse
from .free_kernel import free_response

__all__ = ["BlockModel", "as_block", "check_weights"]


def as_block(model: Any) -> StepResponse:
    """A multivariable step response (``g`` of shape ``(N, ny, nu)``) from what a controller
    was given.

    Parameters
    ----------
    model : StepResponse or nested sequence
        A :class:`StepResponse` (a SISO one becomes ``1 × 1``), or a grid
        ``[[sr_11, …], …]`` of SISO ones (``None`` for an uncoupled pair), joined by
        :meth:`StepResponse.from_pairs`.

    Raises
    ------
    MPCTypeError
        Neither form.
    """
    if isinstance(model, StepResponse):
        return model.as_multivariable()
    if isinstance(model, Sequence) and model and all(isinstance(r, Sequence) for r in model):
        return StepResponse.from_pairs(model)
    raise MPCTypeError(f"model must be a StepResponse or a grid of them, got {type(model).__name__}")


class BlockModel:
    """Dynamic matrix and free response of a multivariable step-response model (module
    docstring), for horizons ``p``, ``m`` and model horizon ``N``.

    Parameters
    ----------
    model : StepResponse
        Multivariable step response, ``g`` of shape ``(N, ny, nu)`` (:func:`as_block`).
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

    def __init__(self, model: StepResponse, p: int, m: int, N: int) -> None:
        self.p, self.m, self.N = p, m, N
        self.ny, self.nu = int(model.ny), int(model.nu)
        self.Ts = float(model.Ts)
        self.integrating = np.asarray(model.integrating, dtype=bool).reshape(self.ny, self.nu).any(axis=1)
        G = np.zeros((self.ny * p, self.nu * m))
        D = np.zeros((self.ny * p, self.nu * N))
        g_all, h_all = model.extended(max(p, N + p)), model.extended_increments(N + p)
        for i in range(self.ny):
            for j in range(self.nu):
                g = g_all[:, i, j]
                for col in range(m):
                    G[i * p + col : (i + 1) * p, j * m + col] = g[: p - col]
                c = h_all[:, i, j] if self.integrating[i] else g[: N + p]
                k = np.arange(1, p + 1)[:, None]
                lag = np.arange(1, N + 1)[None, :]
                D[i * p : (i + 1) * p, j * N : (j + 1) * N] = c[k + lag - 1] - c[lag - 1]
        D = np.asfortranarray(D)       # read down its columns (free_kernel)
        for a in (G, D, self.integrating):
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
        return free_response(self._D, du_past, y, dy, self.integrating, self.p)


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
