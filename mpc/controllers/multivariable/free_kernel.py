r"""The free response of the block model in one compiled pass.

:meth:`BlockModel.free_response <mpc.controllers.multivariable.model.BlockModel.free_response>`
computes, every sample, the contribution of the last N moves of every input to each output's
prediction, ``δ = D·vec(Δu_past)`` (``D``: ``ny·p × nu·N``, the coefficient differences of
:mod:`mpc.controllers.multivariable.model`), and from it

.. math::

    f_i(t+k) = y_i(t) + \sum_{r=1}^{k} \big(δ_{i,r} + dy_i(t)\big)\ \text{(increment form)},
    \qquad f_i(t+k) = y_i(t) + δ_{i,k}\ \text{(position form)}.

In numpy that is a matrix-vector product and half a dozen small array operations, each with
its call's fixed cost; here one call. The sums run column by column into independent
accumulators (``D`` in Fortran order is read down its columns).

The signature is explicit (read-only, any layout): one compiled version, loaded from numba's
cache at import.
"""

from __future__ import annotations

import numpy as np
from numba import boolean, float64, int64, njit, types

__all__ = ["free_response"]

_VEC = types.Array(float64, 1, "A", readonly=True)
_MAT = types.Array(float64, 2, "A", readonly=True)
_FLAGS = types.Array(boolean, 1, "A", readonly=True)
_OUT = types.Array(float64, 1, "C")


@njit(_OUT(_MAT, _MAT, _VEC, _VEC, _FLAGS, int64), cache=True)
def free_response(D, du_past, y, dy, integrating, p):  # pragma: no cover - compiled
    """``f`` stacked output by output, shape ``(ny·p,)`` (module docstring).

    Parameters
    ----------
    D : numpy.ndarray, shape (ny·p, nu·N)
        Coefficient differences; column ``j·N + l − 1`` multiplies ``Δu_j(t−l)``.
    du_past : numpy.ndarray, shape (nu, N)
        ``du_past[j, l−1] = Δu_j(t−l)``.
    y, dy : numpy.ndarray, shape (ny,)
        Measured outputs and ``y(t) − y(t−1)`` (mm).
    integrating : numpy.ndarray of bool, shape (ny,)
        Which outputs use the increment form.
    p : int
        Prediction horizon.
    """
    nf = D.shape[0]
    nu, N = du_past.shape
    delta = np.zeros(nf)
    for j in range(nu):
        for lag in range(N):
            v = du_past[j, lag]
            c = j * N + lag
            for r in range(nf):
                delta[r] += D[r, c] * v
    f = np.empty(nf)
    for i in range(y.size):
        yi = y[i]
        if integrating[i]:
            s = 0.0
            a = dy[i]
            for k in range(p):
                s += delta[i * p + k] + a
                f[i * p + k] = s + yi
        else:
            for k in range(p):
                f[i * p + k] = delta[i * p + k] + yi
    return f
