"""Unconstrained multivariable DMC: eq 21 in block form, with per-output weights, per-input
move weights and an optional contour weight (:mod:`mpc.contour_error`).

One call of :meth:`MultivariableDMC.step`: the setpoints over the horizon (a number, one per
output, or the preview ``(p, ny)``), the free response of :mod:`mpc.controllers.multivariable.model`,
the first move of every input from :meth:`MultivariableDMC._choose_move`, the history
advanced. The unconstrained plan is

    Δu = (GᵀWG + R)⁻¹ GᵀW (w − f)        (eq 21, block form; R = λ·diag(r) per move)

with ``W = diag(q)`` over the horizon (``K`` fixed, its first-move rows kept), or the
contour-weighted ``W`` of this step's preview (solved each step).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import LinAlgError, cho_factor, cho_solve

from ..._validation import check_horizon, check_nonneg
from ...constraints import Constraints, initial_command
from ...errors import MPCTypeError, MPCValueError
from ...plausibility import PLAUSIBLE_RANGE_MM
from ...contour_error import contour_weights
from .model import BlockModel, as_block, check_weights

__all__ = ["MultivariableDMC"]


def _command_limits(constraints: Constraints | None, u_min: ArrayLike | None, u_max: ArrayLike | None) -> Constraints:
    """The voltage limits from ``constraints=`` or the ``u_min``/``u_max`` shorthand (given once)."""
    if constraints is None:
        return Constraints(u_min=-math.inf if u_min is None else u_min, u_max=math.inf if u_max is None else u_max)
    if not isinstance(constraints, Constraints):
        raise MPCTypeError(f"constraints must be a Constraints or None, got {type(constraints).__name__}")
    if u_min is not None or u_max is not None:
        raise MPCValueError("give the voltage limits once: constraints=, or the u_min/u_max shorthand")
    return constraints


def _vector(name: str, value: Any, n: int, *, allow_inf: bool = False) -> np.ndarray:
    """A number or ``n`` numbers as a length-``n`` float array, checked."""
    arr = np.asarray(value, dtype=float) if not isinstance(value, (str, bytes)) else None
    if arr is None or arr.ndim > 1 or (arr.ndim == 1 and arr.size != n):
        raise MPCValueError(f"{name} must be a number or {n} numbers, got {value!r}")
    out = np.broadcast_to(arr, (n,)).astype(float)
    bad = np.isnan(out) if allow_inf else ~np.isfinite(out)
    if bad.any():
        raise MPCValueError(f"{name} must hold {'real' if allow_inf else 'finite'} numbers, got {out}")
    return out


class MultivariableDMC:
    """DMC of ``ny`` outputs and ``nu`` inputs (eqs 11-21 in block form).

    Parameters
    ----------
    model : StepResponse or grid of StepResponse
        Multivariable step response (``g`` of shape ``(N, ny, nu)``) or ``[[sr_11, …], …]``
        (:func:`~mpc.controllers.multivariable.model.as_block`).
    p : int
        Prediction horizon, ``>= 1``.
    m : int
        Control horizon per input, ``1 <= m <= p``.
    lam : float
        Move weight λ, ``>= 0``.
    u0 : float, array_like or None, optional
        Commands before the first step (V), one per input or one for all, within
        ``[u_min, u_max]``. Default None: neutral (5 V) where the range holds it, else the
        range's middle (:func:`mpc.constraints.initial_command`, per input).
    u_min, u_max : float, array_like or None, optional
        Saturation of each command (V); the move is clipped into it. Default unbounded;
        a shorthand for ``constraints``.
    N : int or None, optional
        Model horizon (past moves kept per input), ``>= 1``; default the model's N.
    output_weights : float, array_like or None, optional
        ``q_i > 0`` per output (default 1).
    move_weights : float, array_like or None, optional
        ``r_j > 0`` per input; the move weight of input j is ``λ·r_j`` (default 1).
    contour_weight : float, optional
        κ ``>= 1``: how much more the error normal to the previewed path weighs than the lag
        along it (:mod:`mpc.contour_error`); ``κ > 1`` needs ``ny >= 2``. Default
        1 (the plain block DMC).
    constraints : Constraints or None, optional
        The voltage limits (per input or for all; the others are the constrained
        controller's), in place of ``u_min``/``u_max``.

    Attributes
    ----------
    ny, nu : int
        Outputs and inputs.
    G : numpy.ndarray
        ``(ny·p, nu·m)`` block dynamic matrix.
    K : numpy.ndarray
        ``(nu·m, ny·p)`` gain ``(GᵀQG + R)⁻¹GᵀQ`` of eq 21 (contour weight left out).
    """

    def __init__(self, model: Any, p: int, m: int, lam: float, u0: ArrayLike | None = None,
                 u_min: ArrayLike | None = None, u_max: ArrayLike | None = None, N: int | None = None,
                 output_weights: ArrayLike | None = None, move_weights: ArrayLike | None = None,
                 contour_weight: float = 1.0, *, constraints: Constraints | None = None) -> None:
        block = as_block(model)
        p, m = check_horizon("p", p), check_horizon("m", m)
        if m > p:
            raise MPCValueError(f"m (control horizon) must satisfy 1 <= m <= p = {p}, got m = {m}")
        self.lam = check_nonneg("lam", lam)
        N = check_horizon("N", block.N if N is None else N)
        self.block = BlockModel(block, p, m, N)
        self.model, self.p, self.m, self.N = model, p, m, N
        self.ny, self.nu = self.block.ny, self.block.nu
        self.q = check_weights("output_weights", output_weights, self.ny)
        self.r = check_weights("move_weights", move_weights, self.nu)
        self.contour_weight = check_nonneg("contour_weight", contour_weight)
        if not self.contour_weight >= 1.0:
            raise MPCValueError(f"contour_weight must be >= 1 (1: no contour term), got {contour_weight}")
        if self.contour_weight > 1.0 and self.ny < 2:
            raise MPCValueError(f"contour_weight needs a path of ny >= 2 outputs, the model has ny = {self.ny}")
        limits = _command_limits(constraints, u_min, u_max)
        self.u_min, self.u_max = limits.vector("u_min", self.nu), limits.vector("u_max", self.nu)
        self._R = self.lam * np.repeat(self.r, m)
        self._K = self._gain(np.repeat(self.q, p))
        self._first = np.arange(self.nu) * m
        self._K0 = self._K[self._first].copy()
        neutral = np.array([initial_command(None, limits.axis(j)) for j in range(self.nu)])
        self.u0 = neutral if u0 is None else self._check_u(u0, "u0")
        self.reset()

    # ------------------------------------------------------------------ set-up
    def _gain(self, wdiag: np.ndarray) -> np.ndarray:
        """``(GᵀWG + R)⁻¹GᵀW`` for a diagonal ``W`` (eq 21 in block form), read-only."""
        G = self.block.G
        GW = G.T * wdiag
        try:
            K = cho_solve(cho_factor(GW @ G + np.diag(self._R), lower=True), GW)
        except LinAlgError:
            raise MPCValueError(f"GᵀQG + R is not positive definite (lam = {self.lam}): use lam > 0 or a smaller m") from None
        if not np.all(np.isfinite(K)):
            raise MPCValueError(f"GᵀQG + R is numerically singular (lam = {self.lam}); use lam > 0")
        K.setflags(write=False)
        return K

    def _check_u(self, u: ArrayLike, name: str) -> np.ndarray:
        """Commands within the command range (V), one per input."""
        v = _vector(name, u, self.nu)
        if np.any(v < self.u_min) or np.any(v > self.u_max):
            raise MPCValueError(f"{name} must lie in [u_min, u_max] = [{self.u_min}, {self.u_max}], got {v}")
        return v

    @property
    def Ts(self) -> float:
        """Sampling period of the model (s)."""
        return self.block.Ts

    @property
    def G(self) -> np.ndarray:
        """Block dynamic matrix ``(ny·p, nu·m)``, read-only."""
        return self.block.G

    @property
    def K(self) -> np.ndarray:
        """Gain of eq 21 in block form ``(nu·m, ny·p)``, read-only."""
        return self._K

    @property
    def u_prev(self) -> np.ndarray:
        """The last applied commands (``u0`` before the first step), a copy."""
        return self._u.copy()

    @property
    def du_past(self) -> np.ndarray:
        """The last N moves of each input, ``(nu, N)``: ``[j, l−1] = Δu_j(t−l)``, a copy."""
        return self._du.copy()

    def reset(self, u0: ArrayLike | None = None) -> None:
        """Forget the history: no past moves or measurement, commands ``u0`` (default the
        constructor's).

        Parameters
        ----------
        u0 : float, array_like or None, optional
            Commands before the next step (V), within ``[u_min, u_max]``.
        """
        self._u = self.u0.copy() if u0 is None else self._check_u(u0, "u0")
        self._du = np.zeros((self.nu, self.N))
        self._y_prev: np.ndarray | None = None

    def set_applied(self, u: ArrayLike) -> None:
        """Tell the controller the commands the plant really has (a wrapper that adds a
        feed-forward, a lost command): the last recorded move of each input becomes the one
        that brings it to ``u`` (before the first step ``u`` becomes the initial command).

        Parameters
        ----------
        u : float or array_like
            Commands in force (V), within ``[u_min, u_max]``.
        """
        v = MultivariableDMC._check_u(self, u, "u")
        if self._y_prev is not None:
            self._du[:, 0] += v - self._u
        self._u = v

    # ------------------------------------------------------------------ one step
    def setpoints(self, w: float | ArrayLike) -> np.ndarray:
        """The ``(p, ny)`` setpoints over the horizon from a number, one per output
        (``(ny,)``, held) or the preview ``(p, ny)`` (``(p,)`` for one output).

        Parameters
        ----------
        w : float or array_like
            Setpoints (mm), finite.

        Returns
        -------
        numpy.ndarray, shape (p, ny)
            A new array, the transpose of one stacked output by output (``.T.reshape(-1)``
            is the QP's setpoint vector without a copy).
        """
        arr = np.asarray(w, dtype=float)
        p, ny = self.p, self.ny
        if arr.ndim == 0 or arr.shape == (ny,):
            finite = all(math.isfinite(v) for v in (arr.tolist() if arr.ndim else [float(arr)]))
            stacked = np.repeat(arr, p) if arr.ndim else np.full(ny * p, float(arr))
        elif arr.shape == (p, ny) or (ny == 1 and arr.shape == (p,)):
            stacked = arr.reshape(p, ny).T.flatten()        # a copy, output by output
            finite = bool(np.isfinite(stacked).all())
        else:
            raise MPCValueError(f"w must be a number, {ny} setpoints or a ({p}, {ny}) preview, got shape {arr.shape}")
        if not finite:
            raise MPCValueError("w must contain only finite values")
        return stacked.reshape(ny, p).T

    def free_response(self, y: np.ndarray) -> np.ndarray:
        """Free response ``f`` stacked output by output ``(ny·p,)`` at this sample from the
        stored history (module docstring of :mod:`mpc.controllers.multivariable.model`); ``dy = 0`` at
        the first step.

        Parameters
        ----------
        y : numpy.ndarray, shape (ny,)
            Measured outputs (mm).
        """
        y = np.asarray(y, dtype=float)
        dy = y - (y if self._y_prev is None else self._y_prev)
        return self.block.free_response(y, dy, self._du)

    def step(self, y: ArrayLike, w: float | ArrayLike) -> np.ndarray:
        """One sample of the receding-horizon loop; returns the commands ``u(t)`` (V).

        Parameters
        ----------
        y : array_like, shape (ny,)
            Measured outputs (mm), finite and within
            :data:`mpc.plausibility.PLAUSIBLE_RANGE_MM`; otherwise
            :class:`~mpc.errors.MPCValueError` and the state is unchanged.
        w : float or array_like
            Setpoints (:meth:`setpoints`).
        """
        yv = np.array(y, dtype=float).reshape(-1)     # a copy: kept as y(t-1)
        lo, hi = PLAUSIBLE_RANGE_MM
        if yv.shape != (self.ny,) or not all(lo <= v <= hi for v in yv.tolist()):   # False for NaN
            raise MPCValueError(f"y must be {self.ny} finite measurements within [{lo}, {hi}] mm, got {y!r}")
        wv = self.setpoints(w)
        f = self.free_response(yv)
        du = np.asarray(self._choose_move(f, wv), dtype=float)
        if du.shape != (self.nu,) or not math.isfinite(du.sum()):
            raise MPCValueError("the computed move is not finite (setpoint or measurement too large)")
        self._commit(yv, du)
        return self._u.copy()

    def _weights(self, w: np.ndarray) -> np.ndarray | None:
        """This step's stacked output weight matrix, or None for the fixed ``diag(q)``."""
        if self.contour_weight == 1.0:
            return None
        return contour_weights(w, self.q, self.contour_weight)

    def unconstrained_plan(self, f: np.ndarray, w: np.ndarray) -> np.ndarray:
        """The plan of eq 21 in block form for this step, ``(nu·m,)``, input by input.

        Parameters
        ----------
        f : numpy.ndarray, shape (ny·p,)
            Free response, output by output (mm).
        w : numpy.ndarray, shape (p, ny)
            Setpoints over the horizon (mm).
        """
        e = w.T.reshape(-1) - f
        W = self._weights(w)
        if W is None:
            return self._K @ e
        G = self.block.G
        GW = G.T @ W
        return np.linalg.solve(GW @ G + np.diag(self._R), GW @ e)

    def _choose_move(self, f: np.ndarray, w: np.ndarray) -> np.ndarray:
        """The first move of every input, clipped into the command range."""
        if self.contour_weight == 1.0:
            du = self._K0 @ (w.T.reshape(-1) - f)
        else:
            du = self.unconstrained_plan(f, w)[self._first]
        return np.clip(self._u + du, self.u_min, self.u_max) - self._u

    def _commit(self, y: np.ndarray, du: np.ndarray) -> None:
        """Record the applied moves and the measurement."""
        u_new = np.minimum(np.maximum(self._u + du, self.u_min), self.u_max)
        self._du[:, 1:] = self._du[:, :-1]
        self._du[:, 0] = u_new - self._u
        self._u = u_new
        self._y_prev = y          # step's own copy of the measurement

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(ny={self.ny}, nu={self.nu}, p={self.p}, m={self.m}, lam={self.lam}, "
                f"contour_weight={self.contour_weight})")
