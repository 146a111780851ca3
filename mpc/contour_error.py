r"""The contour weight: the error normal to the path weighted apart from the lag along it.

Shared by the multivariable DMC (:mod:`mpc.controllers.multivariable`) and the gantry NMPC
(:mod:`mpc.nmpc.gantry`), so it sits below both; its old home
``mpc.controllers.multivariable.contour`` still imports, with a ``DeprecationWarning``
(:mod:`mpc._moved`).

Two independent axis controllers weigh each axis's error alone; on a curve, a lag along the
path (a setpoint that runs ahead) and a deviation from it (the contour error, which shapes
the part) look the same to them. Contouring control (Koren 1980; Lam, Manzie & Good 2010)
weighs them apart. Here the path is linearised at each previewed setpoint ``w_k`` of the
horizon: with ``τ_k`` the unit tangent (central differences of the preview, one-sided at the
ends), the error ``e_k = ŷ_k − w_k`` is weighted by

.. math::

    W_k = S\,\big(I − (1 − 1/κ)\, τ_k τ_k^T\big)\,S,\qquad S = \operatorname{diag}(\sqrt{q}),

so the error normal to the path keeps the output weights ``q`` and the lag along it weighs
``1/κ`` of them: the contour weight ``κ >= 1`` is how much more a deviation from the path
counts than a lag along it. ``κ = 1`` is the plain block DMC. The weight normal to the path,
and with it the controller's aggressiveness against a deviation, is the same for every κ
(raising the normal weight instead makes the loop stiffer, which the friction of a
pneumatic axis punishes). A previewed setpoint that does not move (a held setpoint) has no
tangent: ``W_k = diag(q)``. The stacked ``W`` (output by output,
:mod:`mpc.controllers.multivariable.model`) enters the cost of :mod:`mpc.qp.block_dmc`; it changes with
the preview, so the controller forms the plan of each step anew.
"""

from __future__ import annotations

import numpy as np

__all__ = ["STILL_MM", "contour_weights", "path_tangents"]

STILL_MM = 1e-9
"""A previewed setpoint that moves less than this (mm per sample) has no tangent."""


def path_tangents(w: np.ndarray) -> np.ndarray:
    """Unit tangents of a previewed path, shape ``(p, ny)`` (zero rows where it stands still).

    Parameters
    ----------
    w : numpy.ndarray, shape (p, ny)
        Setpoints ``w(t+1) … w(t+p)`` (mm).
    """
    if w.shape[0] < 2:
        return np.zeros_like(w)
    d = np.gradient(w, axis=0)
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    return np.where(norm > STILL_MM, d / np.maximum(norm, STILL_MM), 0.0)


def contour_weights(w: np.ndarray, q: np.ndarray, kappa: float) -> np.ndarray:
    """The stacked weight matrix ``W`` (module docstring), shape ``(ny·p, ny·p)``.

    Parameters
    ----------
    w : numpy.ndarray, shape (p, ny)
        Previewed setpoints (mm).
    q : numpy.ndarray, shape (ny,)
        Output weights.
    kappa : float
        Contour weight ``κ >= 1``.
    """
    p, ny = w.shape
    tau = path_tangents(w)
    proj = np.eye(ny)[None, :, :] - (1.0 - 1.0 / kappa) * tau[:, :, None] * tau[:, None, :]
    sq = np.sqrt(q)
    Wk = sq[None, :, None] * proj * sq[None, None, :]
    W = np.zeros((ny, p, ny, p))
    idx = np.arange(p)
    W[:, idx, :, idx] = Wk            # W[i, k, i', k] = W_k[i, i']
    return W.reshape(ny * p, ny * p)
