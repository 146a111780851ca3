"""Multivariable step responses from experiment data (issue 28): a finite-impulse-response
least-squares fit of every output's increments on all inputs, the step response of each
(output, input) pair and its standard deviation.

Model, per output ``i`` (increment form, as the SISO pipeline fits the integrating bench)::

    Δy_i(t) = Σ_j Σ_{k = nk}^{nk + n_taps − 1} c_ij(k)·(u_j(t − k) − u0) + e_i(t)

``c_ij`` is the impulse response from ``u_j`` to ``Δy_i``, so the step response's increments
are ``h_ij(k) = Σ_{l <= k} c_ij(l)`` and the step response (paper eq 11) is
``g_ij(k) = Σ_{m <= k} h_ij(m)``. A pair integrates when ``h_ij`` settles away from zero
(the gantry's diagonal) and is stable when it settles at zero. The inputs before a record's
first sample are ``u0`` (every experiment starts at rest at ``u0``).

The standard deviation of ``g`` is that of the least-squares estimate, ``σ_i²(ΦᵀΦ)⁻¹``
mapped through the two sums. It assumes white residuals; the bench's are coloured by
stiction and the supply's sag, so ``docs/gantry.md`` compares it with the spread of the
estimates over seeds (and ``tests/identification/test_multivariable.py`` on a linear plant
with white disturbances, where it holds).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ._checks import MAX_HORIZON, check_int_at_most, check_nonneg_int, check_real
from .errors import IdentificationValueError
from .multivariable_experiment import MultiIOData
from .step_response import StepResponse

__all__ = ["FIRModel", "fir_fit", "MAX_TAPS"]

#: Most FIR taps per pair: the regression has ``nu·n_taps`` unknowns per output.
MAX_TAPS = 400


@dataclass(frozen=True, eq=False)
class FIRModel:
    """A fitted multivariable FIR model of the increments.

    Attributes
    ----------
    c : numpy.ndarray
        ``(n_taps, ny, nu)`` impulse responses from each input to each output's increments,
        tap ``k`` acting at delay ``nk + k`` samples.
    c_cov : numpy.ndarray
        ``(ny, nu·n_taps, nu·n_taps)`` covariance of each output's taps (input-major).
    nk : int
        Input delay [samples].
    u0 : float
        Operating point of the inputs [V].
    Ts : float
        Sampling period [s].
    residual_std : numpy.ndarray
        ``(ny,)`` standard deviation of each output's increment residuals [mm].
    """

    c: np.ndarray
    c_cov: np.ndarray
    nk: int
    u0: float
    Ts: float
    residual_std: np.ndarray

    @property
    def n_taps(self) -> int:
        """Taps per pair."""
        return int(self.c.shape[0])

    def _sums(self, N: int) -> np.ndarray:
        """``(N, n_taps)`` map of the taps to ``g_1..g_N``: ``g_k = Σ_l (k − d_l + 1)_+ c_l``."""
        delay = self.nk + np.arange(self.n_taps)
        k = np.arange(1, N + 1)[:, None]
        return np.maximum(k - delay[None, :] + 1, 0).astype(float)

    def step_response(self, N: int = 100, integrating: object = "diagonal") -> StepResponse:
        """The ``(N, ny, nu)`` step response (paper eq 11) of the fitted model.

        Parameters
        ----------
        N : int, optional
            Coefficients per pair, in ``[1, 1000]``. Default 100.
        integrating : "diagonal", bool or (ny, nu) array of bool, optional
            The pairs that integrate: ``"diagonal"`` (default) the pairs ``(i, i)``, as on the
            gantry, where each axis's own command drives its velocity.
        """
        N = check_int_at_most("N", N, MAX_HORIZON)
        g = np.einsum("kl,lij->kij", self._sums(N), self.c)
        ny, nu = self.c.shape[1:]
        flags = integrating
        if isinstance(integrating, str):
            if integrating != "diagonal":
                raise IdentificationValueError(
                    f"integrating must be 'diagonal', a bool or a (ny, nu) bool array, got {integrating!r}")
            flags = np.eye(ny, nu, dtype=bool)
        return StepResponse(g, Ts=self.Ts, integrating=flags)

    def step_response_std(self, N: int = 100) -> np.ndarray:
        """``(N, ny, nu)`` standard deviation of :meth:`step_response`'s coefficients.

        Parameters
        ----------
        N : int, optional
            Coefficients per pair, in ``[1, 1000]``. Default 100.
        """
        N = check_int_at_most("N", N, MAX_HORIZON)
        T = self._sums(N)
        ny, nu = self.c.shape[1:]
        n = self.n_taps
        std = np.empty((N, ny, nu))
        for i in range(ny):
            for j in range(nu):
                C = self.c_cov[i, j * n:(j + 1) * n, j * n:(j + 1) * n]
                std[:, i, j] = np.sqrt(np.maximum(np.einsum("kl,lm,km->k", T, C, T), 0.0))
        return std

    def simulate(self, data: MultiIOData) -> np.ndarray:
        """The outputs ``(n, ny)`` [mm] the model simulates from ``data.u`` alone, started at
        ``data.y[0]`` (simulation mode, as :func:`fit_percent`).

        Parameters
        ----------
        data : MultiIOData
            A record with ``nu`` inputs and ``ny`` outputs.
        """
        theta = self.c.transpose(0, 2, 1).reshape(-1, self.c.shape[1])
        dy = _regressors(data.u, self.u0, self.nk, self.n_taps) @ theta
        return data.y[0] + np.vstack([np.zeros((1, dy.shape[1])), np.cumsum(dy[1:], axis=0)])


def _regressors(u: np.ndarray, u0: float, nk: int, n_taps: int) -> np.ndarray:
    """``(n, n_taps·nu)`` rows ``[u_j(t − nk − k) − u0]`` (tap-major, then input), inputs
    before the record at ``u0``."""
    n, nu = u.shape
    pad = np.vstack([np.full((nk + n_taps, nu), u0), u])
    cols = [pad[n_taps - k:n_taps - k + n] - u0 for k in range(n_taps)]    # u(t - nk - k)
    return np.stack(cols, axis=1).reshape(n, n_taps * nu)


def fir_fit(records: Sequence[MultiIOData], n_taps: int = 60, nk: int = 1, u0: float = 5.0) -> FIRModel:
    """Least-squares fit of the FIR increment model (module docstring) on one or more records.

    Parameters
    ----------
    records : sequence of MultiIOData
        Experiments with the same inputs, outputs and ``Ts`` (e.g. the ``nu`` experiments
        of the one-at-a-time design), stacked in one regression.
    n_taps : int, optional
        Taps per pair, in ``[1, 400]``; they must cover the settling of the increments
        (pressure lags of 50-70 ms on the bench). Default 60.
    nk : int, optional
        Input delay [samples], ``>= 0``. Default 1 (zero-order hold).
    u0 : float, optional
        Operating point of the inputs [V]. Default 5.

    Raises
    ------
    IdentificationValueError
        No records, records that disagree in shape or ``Ts``, or too few samples for the
        ``nu·n_taps`` unknowns per output.
    """
    records = list(records)
    if not records or not all(isinstance(r, MultiIOData) for r in records):
        raise IdentificationValueError("records must be a non-empty sequence of MultiIOData")
    shapes = {(r.u.shape[1], r.y.shape[1], r.Ts) for r in records}
    if len(shapes) != 1:
        raise IdentificationValueError(f"records must share (nu, ny, Ts), got {sorted(shapes)}")
    n_taps = check_int_at_most("n_taps", n_taps, MAX_TAPS)
    nk = check_nonneg_int("nk", nk)
    u0 = check_real("u0", u0)
    nu, ny, Ts = shapes.pop()
    Phi = np.vstack([_regressors(r.u, u0, nk, n_taps)[1:] for r in records])
    dY = np.vstack([np.diff(r.y, axis=0) for r in records])
    if Phi.shape[0] < 2 * Phi.shape[1]:
        raise IdentificationValueError(
            f"the records hold {Phi.shape[0]} increments for {Phi.shape[1]} taps per output: "
            f"need at least twice as many (more samples or fewer taps)")
    theta, *_ = np.linalg.lstsq(Phi, dY, rcond=None)
    resid = dY - Phi @ theta
    dof = Phi.shape[0] - Phi.shape[1]
    sigma2 = np.sum(resid ** 2, axis=0) / dof
    inv = np.linalg.pinv(Phi.T @ Phi)
    perm = np.arange(n_taps * nu).reshape(n_taps, nu).T.reshape(-1)      # tap-major -> input-major
    cov = np.stack([s * inv[np.ix_(perm, perm)] for s in sigma2])
    c = theta.reshape(n_taps, nu, ny).transpose(0, 2, 1)
    return FIRModel(c=c, c_cov=cov, nk=nk, u0=u0, Ts=Ts, residual_std=np.sqrt(sigma2))
