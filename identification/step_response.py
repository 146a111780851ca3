"""Step-response model of a plant, the process model of DMC (paper eq 11): SISO or ny x nu.

``g = [g1, g2, ..., gN]`` holds the output at samples 1..N after a unit step of the input
applied at sample 0 (the project's convention: ``g`` starts at sample 1, so ``g[0] = 0``
means one sample of dead time). For an integrating plant
(type 1, such as the pneumatic bench) the step response is a ramp that never settles; the
increments ``h_i = g_i - g_{i-1}`` (``g_0 = 0``) do settle, and they are what the increment
form of the free response uses.

``scipy.signal.dstep`` returns the samples from sample 0 (``y0 = 0`` for a causal
discrete system): build from them with :meth:`StepResponse.from_dstep`, which drops ``y0``,
rather than passing them to the constructor, which would read ``y0`` as one more sample
of delay.

A multivariable plant with ``ny`` outputs and ``nu`` inputs has ``g`` of shape
``(N, ny, nu)``: ``g[k-1, i, j]`` is output ``i`` at sample ``k`` after a unit step of input
``j`` alone (Cutler & Ramaker's DMC, the blocks of the dynamic matrix). Each pair keeps its
own integrating flag (the pneumatic gantry integrates on its diagonal only) and is extended
beyond ``N`` as the SISO model of that pair would be; :meth:`StepResponse.siso` returns one
pair, :meth:`StepResponse.from_pairs` builds the model from SISO pairs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike

from ._checks import MAX_HORIZON, check_int_at_most, check_positive, check_positive_int
from ._step_response_checks import G_MAX, coefficients, pair_flags, pair_grid
from .errors import IdentificationValueError

__all__ = ["StepResponse"]

@dataclass(frozen=True)
class StepResponse:
    """Step-response coefficients of a SISO or a multivariable plant (paper eq 11).

    Parameters
    ----------
    g : array_like
        SISO: ``[g1, ..., gN]``, output at samples 1..N after a unit input step at sample 0,
        a scalar or a 1-D array. Multivariable: a 3-D array of shape ``(N, ny, nu)``,
        ``g[k-1, i, j]`` the output ``i`` at sample ``k`` after a unit step of input ``j``.
        Finite, non-empty, not all zero (a multivariable pair may be all zero: no coupling),
        within ``±G_MAX`` (1e12). A leading zero is a sample of dead time (``g1 = 0``: the
        step shows from sample 2 on); the output of ``scipy.signal.dstep``, which starts at
        sample 0, goes through :meth:`from_dstep`. A 2-D array is refused (is it ``(N, ny)``
        or ``(N, nu)``?): reshape to ``(N, ny, nu)``.
    Ts : float, optional
        Sampling period in seconds, ``> 0``. Default 0.01. One period for every pair.
    integrating : bool or array_like of bool, optional
        Whether the plant has a pole at z = 1, so that ``g`` ends in a ramp of slope
        ``g_N - g_{N-1}`` instead of a constant. Default False. A multivariable model takes
        one bool for every pair or a ``(ny, nu)`` array of bools, one per (output, input)
        pair, and stores it as a read-only ``(ny, nu)`` bool array.

    Raises
    ------
    IdentificationValueError
        ``g`` is not 1-D or 3-D, empty, not finite or all zero; ``Ts <= 0``; ``integrating``
        is not a bool (SISO) or neither a bool nor a ``(ny, nu)`` bool array (multivariable).
    IdentificationTypeError
        ``g`` is not numeric or ``Ts`` is not a real number.

    Notes
    -----
    ``g`` is stored as a read-only float array.
    """

    g: np.ndarray
    Ts: float = 0.01
    integrating: bool | np.ndarray = False
    _h: np.ndarray = field(init=False, repr=False, compare=False)
    _mask: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        g = coefficients(self.g)
        Ts = check_positive("Ts", self.Ts, unit="s")
        if g.ndim == 1:
            if not isinstance(self.integrating, (bool, np.bool_)):
                raise IdentificationValueError(f"integrating must be a bool, got {self.integrating!r}")
            integrating: bool | np.ndarray = bool(self.integrating)
            mask = np.array(integrating)
        else:
            mask = pair_flags(self.integrating, g.shape[1:])
            integrating = mask
        g.setflags(write=False)
        mask.setflags(write=False)
        h = np.diff(g, axis=0, prepend=np.zeros((1,) + g.shape[1:]))
        h.setflags(write=False)
        object.__setattr__(self, "g", g)
        object.__setattr__(self, "Ts", Ts)
        object.__setattr__(self, "integrating", integrating)
        object.__setattr__(self, "_h", h)
        object.__setattr__(self, "_mask", mask)

    @property
    def N(self) -> int:
        """Number of stored coefficients (samples) of each pair."""
        return int(self.g.shape[0])

    @property
    def multivariable(self) -> bool:
        """Whether ``g`` is ``(N, ny, nu)`` (True) or the SISO ``(N,)`` (False)."""
        return self.g.ndim == 3

    @property
    def ny(self) -> int:
        """Number of outputs (1 for a SISO model)."""
        return int(self.g.shape[1]) if self.multivariable else 1

    @property
    def nu(self) -> int:
        """Number of inputs (1 for a SISO model)."""
        return int(self.g.shape[2]) if self.multivariable else 1

    @property
    def integrating_pairs(self) -> np.ndarray:
        """The integrating flag of every (output, input) pair as a ``(ny, nu)`` bool array
        (``[[integrating]]`` for a SISO model)."""
        return self._mask.reshape(self.ny, self.nu).copy()

    @property
    def increments(self) -> np.ndarray:
        """``h_i = g_i - g_{i-1}`` for i = 1..N with ``g_0 = 0`` (read-only; the shape of
        ``g``)."""
        return self._h

    @property
    def steady_state_gain(self) -> float | np.ndarray:
        """``g_N`` for a stable model; the final slope ``g_N - g_{N-1}`` per sample for an
        integrating one. A float for a SISO model, a ``(ny, nu)`` array (per pair) for a
        multivariable one."""
        gain = np.where(self._mask, self._h[-1], self.g[-1])
        return gain if self.multivariable else float(gain)

    def extended(self, n: int) -> np.ndarray:
        """Return ``[g1, ..., gn]``, extrapolating beyond ``N`` when ``n > N``.

        Parameters
        ----------
        n : int
            Number of coefficients wanted, ``>= 1``.

        Returns
        -------
        numpy.ndarray
            A stable model (pair) holds ``g_N``; an integrating model (pair) continues the
            ramp with slope ``g_N - g_{N-1}`` (``g_1`` if ``N == 1``). Shape ``(n,)`` for a
            SISO model, ``(n, ny, nu)`` for a multivariable one.
        """
        n = check_positive_int("n", n)
        if n <= self.N:
            return self.g[:n].copy()
        k = np.arange(1, n - self.N + 1, dtype=float).reshape((-1,) + (1,) * (self.g.ndim - 1))
        tail = self.g[-1] + np.where(self._mask, self._h[-1] * k, 0.0 * k)
        return np.concatenate([self.g, tail])

    def extended_increments(self, n: int) -> np.ndarray:
        """Return ``[h1, ..., hn]``, holding ``h_N`` for an integrating model and 0 for a
        stable one beyond ``N`` (per pair for a multivariable model).

        Parameters
        ----------
        n : int
            Number of increments ``h_i = g_i - g_{i-1}`` wanted, ``>= 1``; it may exceed
            ``N`` (the model is then extended as by :meth:`extended`), and ``n <= N``
            returns the first ``n``.

        Returns
        -------
        numpy.ndarray
            A new array of length ``n`` (output units per input unit, mm/V on the bench);
            shape ``(n, ny, nu)`` for a multivariable model.
        """
        n = check_positive_int("n", n)
        if n <= self.N:
            return self._h[:n].copy()
        fill = np.where(self._mask, self._h[-1], 0.0)
        return np.concatenate([self._h, np.broadcast_to(fill, (n - self.N,) + fill.shape)])

    def siso(self, i: int, j: int) -> "StepResponse":
        """The SISO model from input ``j`` to output ``i`` (same ``Ts``, that pair's flag).

        Parameters
        ----------
        i : int
            Output index in ``[0, ny - 1]``.
        j : int
            Input index in ``[0, nu - 1]``.

        Returns
        -------
        StepResponse
            ``g[:, i, j]`` as a SISO model; a SISO model returns itself for ``(0, 0)``.

        Raises
        ------
        IdentificationValueError
            ``i`` or ``j`` out of range, or the pair is all zero (no coupling: a SISO model
            cannot be all zero; :meth:`extended` and :meth:`extended_increments` hold it).
        """
        i = check_int_at_most("i", i, self.ny - 1, low=0)
        j = check_int_at_most("j", j, self.nu - 1, low=0)
        if not self.multivariable:
            return self
        if not np.any(self.g[:, i, j] != 0.0):
            raise IdentificationValueError(
                f"pair (i={i}, j={j}) is all zero (input {j} does not move output {i}); "
                "a SISO StepResponse cannot be all zero")
        return StepResponse(self.g[:, i, j], Ts=self.Ts, integrating=bool(self._mask[i, j]))

    def as_multivariable(self) -> "StepResponse":
        """This model with ``g`` of shape ``(N, ny, nu)``: a SISO model becomes ``1 x 1``."""
        if self.multivariable:
            return self
        return StepResponse(self.g.reshape(-1, 1, 1), Ts=self.Ts, integrating=self.integrating)

    @classmethod
    def from_pairs(cls, pairs: Sequence[Sequence["StepResponse | None"]], N: int | None = None) -> "StepResponse":
        """Multivariable model from a grid of SISO models, ``pairs[i][j]`` from input ``j`` to
        output ``i``.

        Parameters
        ----------
        pairs : sequence of sequences of StepResponse or None
            ``ny`` rows of ``nu`` SISO models, all with the same ``Ts``; ``None`` is a pair
            with no coupling (all zero, stable). Not all ``None``.
        N : int or None, optional
            Number of coefficients, ``>= 1``; ``None`` (default) takes the longest pair.
            Shorter pairs are extended as by :meth:`extended`, longer ones truncated.

        Returns
        -------
        StepResponse
            ``g`` of shape ``(N, ny, nu)``, each pair's ``integrating`` flag kept.

        Raises
        ------
        IdentificationValueError
            ``pairs`` is not a non-empty rectangular grid of SISO StepResponses or None, or
            the pairs have different ``Ts``.
        """
        rows = pair_grid(pairs, cls)
        given = [p for row in rows for p in row if p is not None]
        N = max(p.N for p in given) if N is None else check_int_at_most("N", N, MAX_HORIZON)
        periods = sorted({p.Ts for p in given})
        if len(periods) > 1:
            raise IdentificationValueError(f"pairs must share one Ts, got {periods}")
        g = np.zeros((N, len(rows), len(rows[0])))
        flags = np.zeros(g.shape[1:], dtype=bool)
        for i, row in enumerate(rows):
            for j, p in enumerate(row):
                if p is not None:
                    g[:, i, j] = p.extended(N)
                    flags[i, j] = p.integrating
        return cls(g, Ts=periods[0], integrating=flags)

    @classmethod
    def from_tf(
        cls,
        num: Sequence[float] | ArrayLike,
        den: Sequence[float] | ArrayLike,
        Ts: float = 0.01,
        N: int = 100,
        integrating: bool | None = None,
        pole_tol: float = 1e-6,
    ) -> "StepResponse":
        """Step response of a discrete transfer function ``num(z)/den(z)``.

        Parameters
        ----------
        num, den : array_like
            Coefficients in descending powers of z (``scipy.signal`` convention);
            ``len(num) <= len(den)`` (causal).
        Ts : float, optional
            Sampling period in seconds.
        N : int, optional
            Number of coefficients, ``>= 1``.
        integrating : bool or None, optional
            Force the flag; ``None`` detects a pole at z = 1 within ``pole_tol``.
        pole_tol : float, optional
            Tolerance on ``|p - 1|`` for the detection.
        """
        from scipy.signal import lfilter

        N = check_positive_int("N", N)
        num = np.atleast_1d(np.asarray(num, dtype=float))
        den = np.atleast_1d(np.asarray(den, dtype=float))
        num = np.trim_zeros(num, "f") if np.any(num) else np.zeros(1)
        den = np.trim_zeros(den, "f")
        if den.size == 0:
            raise IdentificationValueError("den must have a non-zero coefficient")
        if num.size > den.size:
            raise IdentificationValueError(
                f"num has degree {num.size - 1} > den degree {den.size - 1}: the model is not causal"
            )
        if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
            raise IdentificationValueError("num and den must be finite")
        b = np.concatenate([np.zeros(den.size - num.size), num])
        y = lfilter(b, den, np.ones(N + 1))
        if integrating is None:
            poles = np.roots(den) if den.size > 1 else np.array([])
            integrating = bool(np.any(np.abs(poles - 1.0) < pole_tol))
        return cls(y[1 : N + 1], Ts=Ts, integrating=integrating)

    @classmethod
    def from_dlti(cls, system: object, N: int = 100, integrating: bool | None = None) -> "StepResponse":
        """Step response of a SISO :class:`scipy.signal.dlti` system (its ``dt`` is ``Ts``).

        Parameters
        ----------
        system : scipy.signal.dlti
            Discrete SISO system in any representation (transfer function, zeros-poles-gain
            or state space); its ``dt`` [s] becomes ``Ts`` (``dt=True``, unspecified,
            gives the default 0.01 s).
        N : int, default 100
            Number of coefficients ``g1..gN``, ``>= 1``.
        integrating : bool or None, optional
            Force the flag; ``None`` (default) detects a pole at z = 1 within 1e-6, as
            :meth:`from_tf` does.

        Raises
        ------
        IdentificationValueError
            ``system`` is not a :class:`scipy.signal.dlti` or not SISO (and the errors of
            :meth:`from_tf`).
        """
        from scipy.signal import dlti

        if not isinstance(system, dlti):
            raise IdentificationValueError(f"system must be a scipy.signal.dlti, got {type(system).__name__}")
        tf = system.to_tf()
        num = np.atleast_2d(tf.num)
        if num.shape[0] != 1:
            raise IdentificationValueError("system must be SISO")
        dt = 0.01 if system.dt is True else float(system.dt)
        return cls.from_tf(num[0], tf.den, Ts=dt, N=N, integrating=integrating)

    @classmethod
    def from_dstep(cls, result: object, integrating: bool = False) -> "StepResponse":
        """Step response from the output of :func:`scipy.signal.dstep` (samples from 0 on).

        ``dstep`` returns ``(t, (y,))`` with ``t = [0, Ts, 2 Ts, ...]`` and ``y[0]`` the output
        at sample 0, which is 0 for a strictly proper system. This constructor checks that,
        drops ``y[0]`` and keeps ``g = y[1:]`` (samples 1..N), so the model gets no extra
        sample of delay.

        Parameters
        ----------
        result : tuple
            ``(t, y)`` as returned by ``scipy.signal.dstep``: ``t`` of length ``N + 1 >= 2``,
            starting at 0 with a constant step ``Ts > 0``; ``y`` a tuple with one array of
            shape ``(N + 1,)`` or ``(N + 1, 1)`` (one input, one output), or such an array.
        integrating : bool, optional
            Whether the plant has a pole at z = 1 (``dstep`` cannot tell). Default False.

        Returns
        -------
        StepResponse
            ``g = y[1:]``, ``Ts`` the step of ``t``.

        Raises
        ------
        IdentificationValueError
            ``result`` is not a ``(t, y)`` pair of that shape, ``t`` does not start at 0 with
            a constant step, or ``y[0] != 0`` (a direct feed-through that the step-response
            model ``g1..gN`` of DMC cannot hold).
        """
        try:
            t, y = result  # type: ignore[misc]
        except (TypeError, ValueError):
            raise IdentificationValueError("result must be the (t, y) pair returned by scipy.signal.dstep") from None
        if isinstance(y, (tuple, list)):
            if len(y) != 1:
                raise IdentificationValueError(f"result must hold one output (SISO), got {len(y)}")
            y = y[0]
        t = np.asarray(t, dtype=float).reshape(-1)
        y = np.asarray(y, dtype=float)
        if y.ndim == 2 and y.shape[1] == 1:
            y = y[:, 0]
        if y.ndim != 1 or y.size != t.size or t.size < 2:
            raise IdentificationValueError(
                f"result must be (t, (y,)) with y of shape (n,) or (n, 1), n = len(t) >= 2; "
                f"got t of length {t.size} and y of shape {y.shape}")
        steps = np.diff(t)
        if t[0] != 0.0 or not np.allclose(steps, steps[0], rtol=1e-9, atol=0.0) or not steps[0] > 0.0:
            raise IdentificationValueError("result's t must start at 0 with a constant step Ts > 0")
        if y[0] != 0.0:
            raise IdentificationValueError(
                f"result's y[0] (the output at sample 0) must be 0, got {y[0]!r}: a direct "
                "feed-through cannot be held by the step-response model g1..gN")
        return cls(y[1:], Ts=float(steps[0]), integrating=integrating)

