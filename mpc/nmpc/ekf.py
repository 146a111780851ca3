"""Extended Kalman filter of the bench: velocity and chamber pressures from the position.

The paper's bench measures the position only (the SR10 scale). The filter runs the
discretised smooth model of :mod:`mpc.nmpc.model` (eqs 1-10, RK4 over one sample, scaled
states) with its CasADi Jacobian::

    predict:  ẑ⁻ = F(ẑ, u),  P⁻ = A P Aᵀ + Q,   A = ∂F/∂z (ẑ, u)
    correct:  K = P⁻ Hᵀ (H P⁻ Hᵀ + R)⁻¹,  ẑ = ẑ⁻ + K (y − H ẑ⁻),  P = (I − K H) P⁻ (I − K H)ᵀ + K R Kᵀ

with y the position in mm (H = [1000·0.1, 0, 0, 0] on the scaled state). The covariance
update is the Joseph form (stays symmetric positive definite). Pressure estimates are kept
within the simulator's physical range [0.9·P_atm, P_supply].

Disturbance state (offset-free NMPC)
------------------------------------
With ``disturbance_std`` the state is augmented by the force disturbance F_d [N] of
:mod:`mpc.nmpc.model` (what the smooth model misses, above all stiction), a random walk
F_d(t+1) = F_d(t) + e, std(e) = ``disturbance_std``; it enters the prediction through the
model's dynamics, so the filter learns it from the mismatch between predicted and measured
motion. :attr:`disturbance` is the estimate the NMPC holds constant over its horizon
(DMC's constant-disturbance assumption, paper eq 13), which removes the steady-state error
the nominal model leaves. :meth:`update_state` corrects with a full-state measurement
(the simulator's state) instead of the position: the same filter then only estimates F_d
for a state-feedback NMPC.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from plant import physics as ph

from link.udp.protocol import check_actuation_offset

from .._validation import check_int_in_range, check_period, check_positive, check_real
from ..errors import MPCTypeError, MPCValueError
from .model import DISTURBANCE_SCALE, MAX_SUBSTEPS, STATE_SCALE, SmoothCylinderModel, Smoothing

__all__ = ["ExtendedKalmanFilter"]

_DEFAULT_Q_STD = (1e-5, 5e-3, 2e3, 2e3)       # m, m/s, Pa, Pa per sample
_DEFAULT_P0_STD = (1e-3, 0.05, 1e5, 1e5)      # m, m/s, Pa, Pa
_DEFAULT_STATE_R_STD = (1e-5, 1e-3, 200.0, 200.0)  # m, m/s, Pa, Pa (update_state)
_DEFAULT_TS = 0.01
"""Sampling period (s) of a filter used alone, built without ``Ts``."""


def _cov(name: str, value: Any, default_std: Sequence[float]) -> np.ndarray:
    if value is None:
        return np.diag(np.square(default_std))
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise MPCTypeError(f"{name} must be 4 variances or a 4x4 covariance matrix") from None
    if a.shape == (4,):
        a = np.diag(a)
    if a.shape != (4, 4) or not np.all(np.isfinite(a)):
        raise MPCValueError(f"{name} must be 4 finite variances or a 4x4 covariance matrix (SI units)")
    if not np.allclose(a, a.T) or np.min(np.linalg.eigvalsh(a)) < 0.0:
        raise MPCValueError(f"{name} must be symmetric positive semidefinite")
    return a


class ExtendedKalmanFilter:
    """EKF estimating (x, v, P1, P2) from the measured position (see module docstring).

    Parameters
    ----------
    params : plant.CylinderParams
        Bench parameters of the model.
    Ts : float or None, optional
        Sampling period in s, within :data:`mpc._validation.SAMPLING_PERIOD_RANGE`
        (0.002-0.05 s). Default None: the period of the :class:`~mpc.nmpc.NonlinearMPC` the
        filter is given to (its ``estimator``; :meth:`bind_period`), 0.01 s when used alone.
        Given and different from that controller's, the controller refuses it.
    Q : array_like, optional
        Process-noise covariance per sample in SI units: 4 variances
        (m², (m/s)², Pa², Pa²) or a 4×4 matrix. Default std (1e-5 m, 5e-3 m/s, 2 kPa, 2 kPa).
    R : float, optional
        Measurement-noise variance in mm², > 0. Default 2.5e-3 (0.05 mm std).
    x0_guess : sequence of 4 floats, optional
        Initial estimate (x [m], v [m/s], P1 [Pa], P2 [Pa]). Default: at rest at the first
        measured position with both chambers at the neutral pressure P_ref(u_max/2).
    P0 : array_like, optional
        Initial covariance in SI units (4 variances or 4×4). Default std
        (1 mm, 0.05 m/s, 1 bar, 1 bar).
    substeps : int, optional
        RK4 steps per sample of the model, in ``[1, MAX_SUBSTEPS]`` (100). Default 4.
    smoothing : Smoothing, optional
        Widths of the smooth model.
    model : SmoothCylinderModel, optional
        A prebuilt model of ``params`` (``smoothing`` is then ignored).
    disturbance_std : float or None, optional
        Random-walk std of the force disturbance state per sample, N, > 0; None (default)
        for no disturbance state (see the module docstring).
    disturbance_p0_std : float, optional
        Initial std of the disturbance estimate (which starts at 0), N, > 0. Default 50.
    state_R : array_like, optional
        Measurement-noise covariance of :meth:`update_state` in SI units (4 variances or
        4×4). Default std (1e-5 m, 1e-3 m/s, 200 Pa, 200 Pa).
    """

    def __init__(self, params: Any, Ts: float | None = None, Q: Any = None, R: float | None = None,
                 x0_guess: Sequence[float] | None = None, P0: Any = None, *, substeps: int = 4,
                 smoothing: Smoothing | None = None,
                 model: SmoothCylinderModel | None = None,
                 disturbance_std: float | None = None, disturbance_p0_std: float = 50.0,
                 state_R: Any = None) -> None:
        self._Ts_given = Ts is not None
        Ts = check_period("Ts", _DEFAULT_TS if Ts is None else Ts)
        substeps = check_int_in_range("substeps", substeps, 1, MAX_SUBSTEPS)
        Qsi = _cov("Q", Q, _DEFAULT_Q_STD)
        R = 2.5e-3 if R is None else check_positive("R", R, unit="mm² (a variance)")
        P0si = _cov("P0", P0, _DEFAULT_P0_STD)
        Rsi = _cov("state_R", state_R, _DEFAULT_STATE_R_STD)
        if np.min(np.linalg.eigvalsh(Rsi)) <= 0.0:
            raise MPCValueError("state_R must be positive definite")
        if disturbance_std is not None:
            disturbance_std = check_positive("disturbance_std", disturbance_std, unit="N")
        d0 = check_positive("disturbance_p0_std", disturbance_p0_std, unit="N")
        self.has_disturbance = disturbance_std is not None
        n = 5 if self.has_disturbance else 4
        self._n = n
        self.model = model if model is not None else SmoothCylinderModel(params, smoothing)
        self.params = params
        self.R = R
        self.substeps = substeps
        self._scale = np.concatenate([STATE_SCALE, [DISTURBANCE_SCALE]])[:n]
        D = np.diag(1.0 / STATE_SCALE)
        self._Q = np.zeros((n, n))
        self._P0 = np.zeros((n, n))
        self._Q[:4, :4] = D @ Qsi @ D
        self._P0[:4, :4] = D @ P0si @ D
        if self.has_disturbance:
            self._Q[4, 4] = (disturbance_std / DISTURBANCE_SCALE) ** 2
            self._P0[4, 4] = (d0 / DISTURBANCE_SCALE) ** 2
        self._H = np.zeros((1, n))
        self._H[0, 0] = STATE_SCALE[0] * 1000.0
        self._H_state = np.eye(4, n)
        self._R_state = D @ Rsi @ D
        self.actuation_offset = 0.0
        self._FA_split: Any = None
        self._discretize(Ts)
        pp = params.as_tuple()
        self._P_lo = 0.9 * params.P_atm / STATE_SCALE[2]
        self._P_hi = params.P_supply / STATE_SCALE[2]
        self._P_neutral = float(ph.reference_pressure(0.5 * params.u_max, pp))
        # |F_d| beyond the largest pneumatic force is not a model error but a diverged filter
        self._d_max = params.A * params.P_supply / DISTURBANCE_SCALE
        self._x0_guess = None if x0_guess is None else self._check_state("x0_guess", x0_guess)
        self.reset()

    def _transition(self, ca: Any, F: Any, z: Any, u: Any) -> Any:
        """``z`` advanced by ``F`` under ``u`` (the disturbance, a random walk, held)."""
        if self.has_disturbance:
            return ca.vertcat(F(z[:4], u, z[4] * DISTURBANCE_SCALE), z[4])
        return F(z, u, 0.0)

    def _discretize(self, Ts: float) -> None:
        """The one-sample transition and its Jacobian at the sampling period ``Ts`` (and, with
        an actuation offset, the split one)."""
        import casadi as ca

        F = self.model.discretize(Ts, self.substeps, disturbance=True)
        z = ca.SX.sym("z", self._n)
        u = ca.SX.sym("u")
        zn = self._transition(ca, F, z, u)
        self._FA = ca.Function("FA", [z, u], [zn, ca.jacobian(zn, z)])
        self.Ts = Ts
        self._FA_split = None
        D = self.actuation_offset
        if D > 0.0:
            ub = ca.SX.sym("u_before")
            zD = self._transition(ca, self.model.discretize(D, self.substeps, disturbance=True), z, ub)
            zn = self._transition(ca, self.model.discretize(Ts - D, self.substeps, disturbance=True), zD, u)
            self._FA_split = ca.Function("FA_split", [z, ub, u], [zn, ca.jacobian(zn, z)])

    def bind_offset(self, offset: float) -> None:
        """Predict each sample as the plant had it with an actuation offset ``D``: the command
        before ``u_applied`` (``u_before`` of :meth:`update` and :meth:`predict`) for the first
        ``D`` of the sample, ``u_applied`` for the rest (link.udp.session; the NMPC's
        ``actuation_offset``).

        Parameters
        ----------
        offset : float
            ``D`` (s): 0, or in ``(0.1 ms, Ts − 0.1 ms]``; else ``MPCValueError``.
        """
        D = check_actuation_offset(offset, self.Ts, MPCValueError)
        if D != self.actuation_offset:
            self.actuation_offset = D
            self._discretize(self.Ts)

    def bind_period(self, Ts: float, owner: str = "the controller") -> None:
        """Take the sampling period of the controller this filter serves.

        The controller owns the period: a filter built without ``Ts`` adopts it; one built
        with the same ``Ts`` is kept; one built with another is refused.

        Parameters
        ----------
        Ts : float
            The controller's sampling period in s.
        owner : str, optional
            The controller's name, for the error message.

        Raises
        ------
        MPCValueError
            The filter was built with another explicit ``Ts``; its state is unchanged.
        """
        Ts = check_period("Ts", Ts)
        if abs(Ts - self.Ts) <= 1e-12 * Ts:
            return
        if self._Ts_given:
            raise MPCValueError(f"ExtendedKalmanFilter Ts = {self.Ts:g} s differs from {owner} Ts = {Ts:g} s: "
                                f"build the filter without Ts (it takes {owner}'s) or with Ts = {Ts:g}")
        self._discretize(Ts)

    @staticmethod
    def _check_state(name: str, s: Any) -> np.ndarray:
        try:
            a = np.asarray(s, dtype=float).ravel()
        except (TypeError, ValueError):
            raise MPCTypeError(f"{name} must be 4 numbers (x [m], v [m/s], P1 [Pa], P2 [Pa])") from None
        if a.size != 4 or not np.all(np.isfinite(a)) or a[2] <= 0.0 or a[3] <= 0.0:
            raise MPCValueError(
                f"{name} must be 4 finite numbers (x [m], v [m/s], P1 > 0 [Pa], P2 > 0 [Pa]), got {s!r}")
        return a

    def reset(self, x0_guess: Sequence[float] | None = None) -> None:
        """Restart from an initial guess and the initial covariance.

        Parameters
        ----------
        x0_guess : sequence of 4 floats or None, optional
            ``(x [m], v [m/s], P1 [Pa], P2 [Pa])``; ``None`` keeps the constructor's guess.
        """
        if x0_guess is not None:
            self._x0_guess = self._check_state("x0_guess", x0_guess)
        self._z = None if self._x0_guess is None else self._augment(self._x0_guess / STATE_SCALE)
        self._P = self._P0.copy()
        self.n_updates = 0

    @property
    def state(self) -> np.ndarray:
        """Current estimate (x [m], v [m/s], P1 [Pa], P2 [Pa]) (NaN before the first update
        when no ``x0_guess`` was given)."""
        if self._z is None:
            return np.full(4, math.nan)
        return self._z[:4] * STATE_SCALE

    @property
    def disturbance(self) -> float:
        """Current estimate of the force disturbance F_d in N (0.0 without a disturbance
        state, or before the first update)."""
        if not self.has_disturbance or self._z is None:
            return 0.0
        return float(self._z[4] * DISTURBANCE_SCALE)

    @property
    def covariance(self) -> np.ndarray:
        """Current error covariance in SI units (4×4; 5×5 with the disturbance in N)."""
        S = np.diag(self._scale)
        return S @ self._P @ S

    def _augment(self, z4: np.ndarray) -> np.ndarray:
        return np.concatenate([z4, np.zeros(self._n - 4)])

    def _predict(self, u_applied: float | None, u_before: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        z, P = self._z, self._P
        if u_applied is not None:
            if self._FA_split is not None and u_before is not None:
                zn, A = self._FA_split(z, u_before, u_applied)
            else:
                zn, A = self._FA(z, u_applied)
            zn = np.asarray(zn).ravel()
            A = np.asarray(A)
            if np.all(np.isfinite(zn)) and np.all(np.isfinite(A)):
                z = zn
                P = A @ P @ A.T + self._Q
            else:  # keep the old estimate, inflate the covariance
                P = P + self._Q
        return z, P

    def _correct(self, z: np.ndarray, P: np.ndarray, H: np.ndarray, R: np.ndarray,
                 y: np.ndarray) -> np.ndarray:
        S = H @ P @ H.T + R
        K = np.linalg.solve(S, H @ P).T  # P Hᵀ S⁻¹ (S, P symmetric)
        z = z + K @ (y - H @ z)
        IKH = np.eye(self._n) - K @ H
        P = IKH @ P @ IKH.T + K @ R @ K.T
        z[2] = min(max(z[2], self._P_lo), self._P_hi)
        z[3] = min(max(z[3], self._P_lo), self._P_hi)
        if self._n == 5:
            z[4] = min(max(z[4], -self._d_max), self._d_max)
        self._z, self._P = z, 0.5 * (P + P.T)
        self.n_updates += 1
        return self._z[:4] * STATE_SCALE

    def update(self, y_mm: float, u_applied: float | None = None, u_before: float | None = None) -> np.ndarray:
        """Advance the estimate by one sample and correct it with a measurement.

        Parameters
        ----------
        y_mm : float
            Measured position at the current sample, mm.
        u_applied : float or None
            Command held over the sample that just ended, V. None skips the prediction
            (use it for the very first measurement).
        u_before : float or None, optional
            With an actuation offset (:meth:`bind_offset`): the command in force over the
            sample's first ``D``, V. None: ``u_applied`` over the whole sample.

        Returns
        -------
        numpy.ndarray
            The corrected estimate (x [m], v [m/s], P1 [Pa], P2 [Pa]).
        """
        y = check_real("y_mm", y_mm)
        if u_applied is not None:
            u_applied = check_real("u_applied", u_applied)
        if u_before is not None:
            u_before = check_real("u_before", u_before)
        if self._z is None:
            self._z = self._augment(
                np.array([y / 1000.0, 0.0, self._P_neutral, self._P_neutral]) / STATE_SCALE)
        z, P = self._predict(u_applied, u_before)
        return self._correct(z, P, self._H, np.array([[self.R]]), np.array([y]))

    def predict(self, u_applied: float, u_before: float | None = None) -> np.ndarray:
        """Advance the estimate by one sample without a measurement (a lost or rejected
        sample): the model's prediction, its covariance grown by ``Q``.

        Parameters
        ----------
        u_applied : float
            Command held over the sample that just ended, V.
        u_before : float or None, optional
            As for :meth:`update`.

        Returns
        -------
        numpy.ndarray
            The predicted estimate (x [m], v [m/s], P1 [Pa], P2 [Pa]).

        Raises
        ------
        MPCValueError
            No estimate yet (no ``x0_guess`` and no :meth:`update` before).
        """
        u_applied = check_real("u_applied", u_applied)
        if u_before is not None:
            u_before = check_real("u_before", u_before)
        if self._z is None:
            raise MPCValueError("predict needs an estimate: give x0_guess or call update first")
        self._z, self._P = self._predict(u_applied, u_before)
        return self._z[:4] * STATE_SCALE

    def update_state(self, state: Sequence[float], u_applied: float | None = None,
                     u_before: float | None = None) -> np.ndarray:
        """Like :meth:`update`, corrected with a measurement of the full state.

        For a state-feedback NMPC on the simulator, whose state is known: with a
        disturbance state the filter then estimates the force disturbance F_d
        (:attr:`disturbance`) from the model's prediction error.

        Parameters
        ----------
        state : sequence of 4 floats
            Measured (x [m], v [m/s], P1 [Pa], P2 [Pa]), noise covariance ``state_R``.
        u_applied : float or None
            Command held over the sample that just ended, V (None: no prediction).
        u_before : float or None, optional
            As for :meth:`update`.

        Returns
        -------
        numpy.ndarray
            The corrected state estimate (SI).
        """
        s = self._check_state("state", state)
        if u_applied is not None:
            u_applied = check_real("u_applied", u_applied)
        if u_before is not None:
            u_before = check_real("u_before", u_before)
        if self._z is None:
            self._z = self._augment(s / STATE_SCALE)
        z, P = self._predict(u_applied, u_before)
        return self._correct(z, P, self._H_state, self._R_state, s / STATE_SCALE)
