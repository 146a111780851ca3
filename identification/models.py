"""Parametric SISO models and their estimation: ARX by least squares, output error (OE) by
prediction-error minimisation, each optionally in increment form for integrating plants
(paper §4: the 3rd-order model whose step response feeds DMC, eqs 11-21).

Model structure (MATLAB System Identification Toolbox conventions)::

    A(q) y(t) = B(q) / F(q) · u(t) + e(t)
    A(q) = 1 + a1 q^-1 + ... + a_na q^-na
    B(q) = b1 q^-nk + b2 q^-(nk+1) + ... + b_nb q^-(nk+nb-1)
    F(q) = 1 + f1 q^-1 + ... + f_nf q^-nf

ARX has ``F = 1``; OE has ``A = 1``. ``nk`` is the input delay in samples. The *increment
form* models ``Δy(t) = y(t) - y(t-1)`` instead of ``y``; the returned model carries the
exact factor ``(1 - q^-1)`` in ``A`` (ARX: ``A = A*(q)(1 - q^-1)``; OE: ``A = 1 - q^-1``,
i.e. white noise on the increments), so its pole at z = 1 is exact, not estimated.

All models work in deviation variables around ``(u_offset, y_offset)``; the estimators
take the data as given (offset 0) and the offsets can be set with
:func:`dataclasses.replace` (see :func:`identification.pipeline.identify_plant`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import dlti, lfilter, lfiltic

from .step_response import StepResponse

from ._checks import (
    MAX_HORIZON, MAX_ORDER, check_int_at_most, check_nonneg_int, check_positive, check_positive_int, check_real,
    check_signal,
)
from .data import IOData
from .errors import IdentificationTypeError, IdentificationValueError

__all__ = ["PolynomialModel", "arx", "oe", "stabilize"]

log = logging.getLogger(__name__)

_INTEGRATOR = np.array([1.0, -1.0])


def _monic(name: str, p: Any) -> np.ndarray:
    arr = np.atleast_1d(np.array(p, dtype=float))
    if arr.ndim != 1 or arr.size == 0 or not np.all(np.isfinite(arr)):
        raise IdentificationValueError(f"{name} must be a non-empty finite 1-D polynomial")
    if arr[0] != 1.0:
        raise IdentificationValueError(f"{name} must be monic (leading coefficient 1), got {arr[0]!r}")
    return arr


def stabilize(p: np.ndarray) -> np.ndarray:
    """Reflect the roots of the monic polynomial ``p`` (in q^-1, i.e. the poles in z)
    lying outside the unit circle to ``1 / conj(r)``; return the monic result.

    Parameters
    ----------
    p : array_like
        Monic coefficients ``[1, p1, ..., p_n]`` in ascending powers of q^-1 (e.g. an
        OE ``F`` polynomial). Roots on the unit circle (|r| = 1, such as the integrator
        pole at z = 1) are kept; a constant (length <= 1) is returned as a copy.

    Returns
    -------
    numpy.ndarray
        Monic polynomial of the same length with every root inside or on the unit circle
        (the same amplitude response up to a gain, a stable filter).
    """
    p = np.asarray(p, dtype=float)
    if p.size <= 1:
        return p.copy()
    r = np.roots(p)
    out = np.abs(r) > 1.0
    if not out.any():
        return p.copy()
    r[out] = 1.0 / np.conj(r[out])
    return np.real(np.poly(r))


@dataclass(frozen=True, eq=False)
class PolynomialModel:
    """Discrete SISO polynomial model ``A(q) y = B(q)/F(q) u + e`` (see module docstring).

    Parameters
    ----------
    a : array_like
        Monic ``[1, a1, ..., a_na]`` (includes the ``(1 - q^-1)`` factor of an increment
        model).
    b : array_like
        ``[b1, ..., b_nb]``, the coefficients of ``q^-nk ... q^-(nk+nb-1)``.
    nk : int
        Input delay in samples, ``>= 0``.
    Ts : float
        Sampling period in seconds, ``> 0``.
    f : array_like, optional
        Monic ``[1, f1, ..., f_nf]``; ``[1]`` for ARX.
    covariance : ndarray or None, optional
        Covariance of the estimated parameters, ordered ``[a*…, b…]`` (ARX, ``a*`` without
        the integrator factor) or ``[b…, f…]`` (OE).
    noise_variance : float, optional
        Estimated variance of ``e``.
    loss : float, optional
        Mean squared error minimised on the estimation data (one-step prediction error
        for ARX, simulation error for OE; of ``Δy`` in increment form).
    n_params : int, optional
        Number of estimated parameters.
    n_samples : int, optional
        Number of equations (samples) used in the estimation.
    method : str, optional
        ``"arx"``, ``"oe"`` or ``"user"``.
    integrating_factor : bool, optional
        True when ``a`` contains the exact ``(1 - q^-1)`` of the increment form.
    u_offset, y_offset : float, optional
        Operating point: the model maps ``u - u_offset`` to ``y - y_offset``.
    """

    a: np.ndarray
    b: np.ndarray
    nk: int
    Ts: float
    f: np.ndarray = field(default_factory=lambda: np.ones(1))
    covariance: np.ndarray | None = None
    noise_variance: float = float("nan")
    loss: float = float("nan")
    n_params: int = 0
    n_samples: int = 0
    method: str = "user"
    integrating_factor: bool = False
    u_offset: float = 0.0
    y_offset: float = 0.0

    def __post_init__(self) -> None:
        a = _monic("a", self.a)
        f = _monic("f", self.f)
        b = np.atleast_1d(np.array(self.b, dtype=float))
        if b.ndim != 1 or b.size == 0 or not np.all(np.isfinite(b)):
            raise IdentificationValueError("b must be a non-empty finite 1-D array")
        nk = check_nonneg_int("nk", self.nk)
        Ts = check_positive("Ts", self.Ts, unit="s")
        cov = self.covariance
        if cov is not None:
            cov = np.array(cov, dtype=float)
            cov.setflags(write=False)
        for arr in (a, b, f):
            arr.setflags(write=False)
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)
        object.__setattr__(self, "f", f)
        object.__setattr__(self, "nk", nk)
        object.__setattr__(self, "Ts", Ts)
        object.__setattr__(self, "covariance", cov)
        object.__setattr__(self, "u_offset", check_real("u_offset", self.u_offset))
        object.__setattr__(self, "y_offset", check_real("y_offset", self.y_offset))

    # ------------------------------------------------------------------ structure
    @property
    def na(self) -> int:
        """Degree of ``A`` (including an integrator factor)."""
        return self.a.size - 1

    @property
    def nb(self) -> int:
        """Number of ``B`` coefficients."""
        return self.b.size

    @property
    def nf(self) -> int:
        """Degree of ``F``."""
        return self.f.size - 1

    @property
    def b_full(self) -> np.ndarray:
        """``B`` in powers of q^-1 from q^0: ``[0]*nk + [b1, ..., b_nb]``."""
        return np.concatenate([np.zeros(self.nk), self.b])

    @property
    def denominator(self) -> np.ndarray:
        """``A(q)·F(q)``, the denominator of the input-output transfer function."""
        return np.convolve(self.a, self.f)

    @property
    def poles(self) -> np.ndarray:
        """Poles in z of ``B / (A F)``."""
        den = self.denominator
        return np.roots(den) if den.size > 1 else np.array([], dtype=complex)

    def is_integrating(self, tol: float = 1e-6) -> bool:
        """True when the model has a pole within ``tol`` of z = 1 (or the exact factor).

        Parameters
        ----------
        tol : float, default 1e-6
            Largest distance ``|p - 1|`` in the z-plane at which a pole ``p`` counts as the
            integrator, ``>= 0``; an increment-form model (exact ``(1 - q^-1)`` factor) is
            integrating for any ``tol``.
        """
        if self.integrating_factor:
            return True
        p = self.poles
        return bool(p.size and np.min(np.abs(p - 1.0)) < tol)

    @property
    def integrating(self) -> bool:
        """:meth:`is_integrating` with the default tolerance 1e-6."""
        return self.is_integrating()

    @property
    def parameter_std(self) -> np.ndarray | None:
        """Standard deviations of the estimated parameters (square roots of the covariance
        diagonal), or None."""
        if self.covariance is None:
            return None
        return np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))

    # ---------------------------------------------------------------- responses
    def simulate(self, u: Any, y0: float | None = None) -> np.ndarray:
        """Simulated output ``y_offset + B/(A F) (u - u_offset)`` (noise-free).

        Parameters
        ----------
        u : array_like
            1-D input sequence.
        y0 : float or None, optional
            Output before sample 0: past outputs are held at ``y0`` and past inputs at
            ``u_offset``. For an integrating model this is an equilibrium for any ``y0``
            (the simulation starts at rest at ``y0``); for a stable model it is one only
            when ``y0 == y_offset`` (the default, ``None``).

        Returns
        -------
        numpy.ndarray
            Same length as ``u``.
        """
        du = check_signal("u", u) - self.u_offset
        dy0 = 0.0 if y0 is None else check_real("y0", y0) - self.y_offset
        num, den = self.b_full, self.denominator
        zi = lfiltic(num, den, y=np.full(den.size - 1, dy0), x=np.zeros(max(num.size - 1, 1)))
        y = lfilter(num, den, du, zi=zi)[0] if max(num.size, den.size) > 1 else num[0] / den[0] * du
        return self.y_offset + y

    def simulate_record(self, data: IOData) -> np.ndarray:
        """Simulation driven by ``data.u`` to compare with ``data.y`` (used by
        :func:`identification.validation.fit_percent` and the plots).

        A stable model starts at its equilibrium ``y_offset``. An integrating model starts
        at rest at the level that makes the simulated first sample equal the measured
        ``data.y[0]`` (the input does not determine the position; with ``nk >= 1`` that
        level is ``y[0]`` itself).

        Parameters
        ----------
        data : IOData
            Record whose input ``data.u`` [V] drives the simulation and whose first
            measured output ``data.y[0]`` [mm] sets the start of an integrating model;
            same sampling period and operating point as the model.

        Returns
        -------
        numpy.ndarray
            Simulated output, same length as ``data.y``.

        Raises
        ------
        IdentificationTypeError
            ``data`` is not an :class:`IOData`.
        """
        if not isinstance(data, IOData):
            raise IdentificationTypeError(f"data must be an IOData, got {type(data).__name__}")
        if not self.integrating:
            return self.simulate(data.u)
        y = self.simulate(data.u, y0=float(data.y[0]))
        return y + (float(data.y[0]) - float(y[0]))

    def predict(self, data: IOData, k: int | float = 1) -> np.ndarray:
        """``k``-step-ahead prediction ``ŷ(t | t-k)`` of ``data.y`` (noise model ``1/A``).

        With ``A y = w + e`` and ``w = B/F u`` known from the inputs, the predictor
        iterates ``ŷ(t|t-j) = w(t) - Σ_i a_i ŷ(t-i|t-j)`` with measured outputs where
        ``t - i <= t - j``. ``k = 1`` is the one-step predictor (residuals of ARX); ``k``
        at least the record length (or ``inf``) is the simulation. An OE model (``A = 1``)
        predicts its simulation for every ``k``. Outputs before sample 0 are taken as
        ``y[0]``.

        Parameters
        ----------
        data : IOData
            Measured record.
        k : int or inf, optional
            Prediction horizon in samples, ``>= 1``.
        """
        if not isinstance(data, IOData):
            raise IdentificationTypeError(f"data must be an IOData, got {type(data).__name__}")
        if isinstance(k, float) and np.isinf(k) and k > 0:
            k = data.n
        k = check_positive_int("k", k)
        if k >= data.n:
            return self.simulate_record(data)
        n, na = data.n, self.na
        du = data.u - self.u_offset
        w = lfilter(self.b_full, self.f, du)
        dy = data.y - self.y_offset
        pad = np.full(na, dy[0])
        P = [np.concatenate([pad, dy])]  # P[j] = ŷ(·|·-j), padded with na past samples
        for j in range(1, k + 1):
            pj = w.copy()
            for i in range(1, na + 1):
                src = P[max(j - i, 0)]
                pj -= self.a[i] * src[na - i : na - i + n]
            P.append(np.concatenate([pad, pj]))
        return self.y_offset + P[k][na:]

    def step_response(self, N: int = 100, tol: float = 1e-6) -> StepResponse:
        """Unit-step response as :class:`mpc.StepResponse` (paper eq 11, Fig 5).

        ``g[i-1]`` is the output at sample ``i = 1..N`` after a unit step of the input at
        sample 0, from rest. ``integrating`` is set when the model has a pole at z = 1
        within ``tol`` (always for an increment-form model).

        Parameters
        ----------
        N : int, default 100
            Number of coefficients (model horizon), ``>= 1``; it must cover the DMC
            prediction horizon p (the paper's trials use p <= 20).
        tol : float, default 1e-6
            Pole-at-1 tolerance of :meth:`is_integrating`, ``>= 0``.

        Returns
        -------
        mpc.StepResponse
            Coefficients ``g1..gN`` with ``Ts`` of the model.

        Raises
        ------
        mpc.MPCValueError, mpc.MPCTypeError
            ``N`` not an integer ``>= 1`` (the shared check of :mod:`mpc._validation`).
        """
        N = check_int_at_most("N", N, MAX_HORIZON)
        g = lfilter(self.b_full, self.denominator, np.ones(N + 1))[1:]
        return StepResponse(g, Ts=self.Ts, integrating=self.is_integrating(tol))

    def to_dlti(self) -> dlti:
        """The input-output transfer function ``q^-nk B / (A F)`` as
        :class:`scipy.signal.dlti` (coefficients in descending powers of z, ``dt = Ts``)."""
        num, den = self.b_full, self.denominator
        m = max(num.size, den.size)
        num = np.concatenate([num, np.zeros(m - num.size)])
        den = np.concatenate([den, np.zeros(m - den.size)])
        num = np.trim_zeros(num, "f") if np.any(num) else np.zeros(1)
        return dlti(num, den, dt=self.Ts)


# ---------------------------------------------------------------------- estimation
def _target(data: IOData, integrating: bool) -> tuple[np.ndarray, np.ndarray]:
    """Output (``y`` or ``Δy``) and aligned input of the regression."""
    if integrating:
        return np.diff(data.y), data.u[1:]
    return data.y, data.u


def _check_data(data: object) -> IOData:
    if not isinstance(data, IOData):
        raise IdentificationTypeError(f"data must be an IOData, got {type(data).__name__}")
    return data


def _arx_fit(z: np.ndarray, u: np.ndarray, na: int, nb: int, nk: int, intercept: bool = False):
    n = z.size
    t0 = max(na, nk + nb - 1)
    d = na + nb + int(intercept)
    rows = n - t0
    if rows <= d:
        raise IdentificationValueError(
            f"data has too few samples ({n}) for na={na}, nb={nb}, nk={nk}: need more than "
            f"{t0 + d} (the {d} parameters plus {t0} initial samples)"
        )
    phi = np.empty((rows, d))
    for i in range(1, na + 1):
        phi[:, i - 1] = -z[t0 - i : n - i]
    for j in range(nb):
        phi[:, na + j] = u[t0 - nk - j : n - nk - j]
    if intercept:
        phi[:, -1] = 1.0
    target = z[t0:]
    q, r = np.linalg.qr(phi)
    diag = np.abs(np.diag(r))
    if diag.min() <= 1e-12 * max(diag.max(), 1e-300):
        raise IdentificationValueError(
            "data do not excite the requested orders: the regressor matrix is rank deficient "
            "(the input is not persistently exciting, the data are constant, or noise-free data of a "
            "lower order than the one requested)"
        )
    theta = np.linalg.solve(r, q.T @ target)
    resid = target - phi @ theta
    rss = float(resid @ resid)
    sigma2 = rss / (rows - d)
    rinv = np.linalg.solve(r, np.eye(d))
    cov = sigma2 * (rinv @ rinv.T)
    return theta, cov, rss / rows, sigma2, rows


def _offsets(c: float, num_gain: float, den_gain: float, integrating: bool) -> tuple[float, float]:
    """Turn a constant ``c`` in the equation (ARX: ``A* z = B u + c``, ``den_gain = A*(1)``;
    OE: ``z = B/F u + c``, ``den_gain = 1``) into the model's operating point: for an
    integrating model an input offset ``-c / num_gain`` (the input at which the output
    rests; ``num_gain`` is ``B(1)`` for ARX, ``B(1)/F(1)`` for OE), for a stable one an
    output offset ``c / den_gain``."""
    if integrating:
        if abs(num_gain) < 1e-12:
            raise IdentificationValueError("offset: B(1) = 0, the input offset is not identifiable")
        return -c / num_gain, 0.0
    if abs(den_gain) < 1e-12:
        raise IdentificationValueError("offset: A(1) = 0, the output offset is not identifiable")
    return 0.0, c / den_gain


def arx(
    data: IOData, na: int, nb: int, nk: int = 1, integrating: bool = False, offset: bool = False
) -> PolynomialModel:
    """ARX model ``A(q) y = B(q) u + e`` by linear least squares.

    Parameters
    ----------
    data : IOData
        Estimation record (in deviation variables around the operating point).
    na : int
        Degree of ``A`` (``>= 0``; 0 gives an FIR model). In increment form, the degree of
        ``A*`` in ``A*(q) Δy = B(q) u + e``; the returned ``a`` has degree ``na + 1``.
    nb : int
        Number of ``B`` coefficients, ``>= 1``.
    nk : int, optional
        Input delay in samples, ``>= 0``.
    integrating : bool, optional
        Fit the increment form (exact pole at z = 1).
    offset : bool, optional
        Also estimate a constant in the equation (one more parameter, last in the
        covariance). It becomes the model's operating point: ``u_offset`` for an
        increment-form model (the effective neutral input at which the output rests, e.g.
        the bench's valves are not exactly neutral at 5 V for every motion), ``y_offset``
        for a stable one.

    Returns
    -------
    PolynomialModel
        With parameter covariance ``σ² (ΦᵀΦ)⁻¹``.

    Notes
    -----
    ARX is consistent when the true system has the ARX structure (equation error white),
    in open loop and in closed loop alike, since the regressors contain only past outputs
    and inputs. With white *output* noise it is biased (the equation error ``A e`` is
    coloured); :func:`oe` is not.
    """
    data = _check_data(data)
    na = check_int_at_most("na", na, MAX_ORDER, low=0)
    nb = check_nonneg_int("nb", nb)
    if nb < 1:
        raise IdentificationValueError(f"nb must be an integer >= 1, got {nb}")
    nb = check_int_at_most("nb", nb, MAX_ORDER)
    nk = check_int_at_most("nk", nk, MAX_HORIZON, low=0)
    z, u = _target(data, bool(integrating))
    theta, cov, loss, sigma2, rows = _arx_fit(z, u, na, nb, nk, intercept=bool(offset))
    a = np.concatenate([[1.0], theta[:na]])
    b = theta[na : na + nb]
    uo = yo = 0.0
    if offset:
        uo, yo = _offsets(float(theta[-1]), float(b.sum()), float(a.sum()), bool(integrating))
    if integrating:
        a = np.convolve(a, _INTEGRATOR)
    return PolynomialModel(
        a=a, b=b, nk=nk, Ts=data.Ts, covariance=cov, noise_variance=sigma2,
        loss=loss, n_params=na + nb + int(bool(offset)), n_samples=rows, method="arx",
        integrating_factor=bool(integrating), u_offset=uo, y_offset=yo,
    )


def oe(
    data: IOData,
    nb: int,
    nf: int,
    nk: int = 1,
    integrating: bool = False,
    max_nfev: int | None = 200,
    offset: bool = False,
    nested: bool = True,
) -> PolynomialModel:
    """Output-error model ``y = B(q)/F(q) u + e`` by prediction-error minimisation.

    Minimises the sum of squared simulation errors ``Σ (y - B/F u)²`` (zero initial
    state) with :func:`scipy.optimize.least_squares` and the analytic Jacobian
    (``∂ŷ/∂b_i = q^-(nk+i-1) u/F``, ``∂ŷ/∂f_i = -q^-i ŷ/F``), started from
    ``arx(data, na=nf, nb, nk)`` and (``nested``) also from the padded optimum of
    ``oe(data, nb-1, nf-1, nk)``; the lower loss wins. ``F`` is kept stable: its unstable roots are reflected
    into the unit circle, in the start value, during the search and at the end.

    Parameters
    ----------
    data : IOData
        Estimation record (deviation variables; the plant should start at rest).
    nb : int
        Number of ``B`` coefficients, ``>= 1``.
    nf : int
        Degree of ``F``, ``>= 0``.
    nk : int, optional
        Input delay, ``>= 0``.
    integrating : bool, optional
        Fit ``Δy = B/F u + e``; the model is ``(1 - q^-1) y = B/F u + e``.
    max_nfev : int or None, optional
        Cap on residual evaluations of the search.
    nested : bool, optional
        Use the second, nested start (recursively; costs one fit per lower order).
    offset : bool, optional
        Also estimate the operating point (one more parameter, last): in increment form
        the input ``u_offset`` at which the output rests (``ŷ = B/F (u - u_offset)``),
        otherwise a constant ``y_offset`` added to the simulated output.

    Notes
    -----
    OE is consistent under white (or any) output noise *in open loop*, where the input is
    independent of the noise. Under feedback the input is correlated with the noise and OE
    is biased unless the noise is small; the bias is worst with large noise and a tight
    loop.
    """
    data = _check_data(data)
    nb = check_int_at_most("nb", nb, MAX_ORDER)
    nf = check_int_at_most("nf", nf, MAX_ORDER, low=0)
    nk = check_int_at_most("nk", nk, MAX_HORIZON, low=0)
    if integrating:
        # Δy(0) = 0: the record starts at rest, as the zero initial state of the
        # simulation assumes; keeping u(0) lets it drive Δy(nk).
        z, u = np.concatenate([[0.0], np.diff(data.y)]), data.u
    else:
        z, u = data.y, data.u
    prob = _OEProblem(z, u, nb, nf, nk, bool(integrating), bool(offset))
    x0, rows = prob.arx_start()
    if rows <= prob.n_params:
        raise IdentificationValueError(f"data has too few samples ({data.n}) for nb={nb}, nf={nf}, nk={nk}")
    sol = prob.fit(x0, max_nfev)
    if nested and nb >= 2 and nf >= 2:
        # second start: the optimum one order lower, padded (the same model with a zero
        # coefficient in B and in F), so the loss never exceeds the lower order's; the
        # prediction-error surface of OE is not convex and the ARX start can end in a
        # local minimum
        low = oe(data, nb - 1, nf - 1, nk, integrating=integrating, max_nfev=max_nfev, offset=offset)
        sol1 = prob.fit(prob.padded(low), max_nfev)
        if sol1.cost < sol.cost:
            sol = sol1
    if not sol.success:
        log.warning("oe: least_squares did not converge: %s", sol.message)
    return prob.model(sol.x, data.Ts)


@dataclass(frozen=True)
class _OEProblem:
    """The prediction-error problem of :func:`oe`: ``z = B/F u (+ c)`` with the parameters
    ``x = [b_1..b_nb, f_1..f_nf, (offset)]``; ``z`` is ``y`` or ``Δy`` (``integrating``)."""

    z: np.ndarray
    u: np.ndarray
    nb: int
    nf: int
    nk: int
    integrating: bool
    offset: bool

    @property
    def n_params(self) -> int:
        return self.nb + self.nf + int(self.offset)

    def arx_start(self) -> tuple[np.ndarray, int]:
        """The start value from ``arx(na=nf, nb, nk)`` (F stabilised) and the rows of that fit."""
        nb, nf = self.nb, self.nf
        # offset: increment form -> input offset δ (ŷ = B/F (u - δ), the plant rests at
        # u = δ from the start); stable -> output constant c (ŷ = B/F u + c)
        theta0, _, _, _, rows = _arx_fit(self.z, self.u, nf, nb, self.nk, intercept=self.offset)
        f0 = stabilize(np.concatenate([[1.0], theta0[:nf]]))
        c0: list[float] = []
        if self.offset:
            a_gain, b_gain = float(np.sum(theta0[:nf]) + 1.0), float(np.sum(theta0[nf : nf + nb]))
            try:
                uo0, yo0 = _offsets(float(theta0[-1]), b_gain, a_gain, self.integrating)
            except IdentificationValueError:
                uo0 = yo0 = 0.0
            c0 = [uo0 if self.integrating else yo0]
        return np.concatenate([theta0[nf : nf + nb], f0[1:], c0]), rows

    def padded(self, low: "PolynomialModel") -> np.ndarray:
        """Parameters of the one-order-lower model ``low`` padded with a zero in B and in F."""
        c = [low.u_offset if self.integrating else low.y_offset] * int(self.offset)
        return np.concatenate([low.b, [0.0], low.f[1:], [0.0], c])

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        bfull = np.concatenate([np.zeros(self.nk), x[: self.nb]])
        f = stabilize(np.concatenate([[1.0], x[self.nb : self.nb + self.nf]]))
        return bfull, f, float(x[-1]) if self.offset else 0.0

    def _shifted(self, c: float) -> tuple[np.ndarray, float]:
        return (self.u - c, 0.0) if self.integrating else (self.u, c)

    def resid(self, x: np.ndarray) -> np.ndarray:
        bfull, f, c = self.unpack(x)
        uu, yc = self._shifted(c)
        return self.z - lfilter(bfull, f, uu) - yc

    def jac(self, x: np.ndarray) -> np.ndarray:
        """``∂resid/∂x``: ``-q^-(nk+i-1) u/F`` for ``b_i``, ``q^-i ŷ/F`` for ``f_i``."""
        bfull, f, c = self.unpack(x)
        uu, _ = self._shifted(c)
        n, nb = self.z.size, self.nb
        yhat = lfilter(bfull, f, uu)
        uf = lfilter([1.0], f, uu)
        yf = lfilter([1.0], f, yhat)
        J = np.zeros((n, self.n_params))
        for i in range(nb):
            s = self.nk + i
            J[s:, i] = -uf[: n - s]
        for i in range(1, self.nf + 1):
            J[i:, nb + i - 1] = yf[: n - i]
        if self.offset:
            J[:, -1] = lfilter(bfull, f, np.ones(n)) if self.integrating else -1.0
        return J

    def fit(self, x0: np.ndarray, max_nfev: int | None) -> Any:
        return least_squares(self.resid, x0, jac=self.jac, method="trf", max_nfev=max_nfev, x_scale="jac")

    def model(self, x: np.ndarray, Ts: float) -> "PolynomialModel":
        """The :class:`PolynomialModel` at the optimum ``x`` (F stabilised), with the
        parameter covariance of the Gauss-Newton approximation."""
        bfull, f, c = self.unpack(x)
        oc = int(self.offset)
        x = np.concatenate([bfull[self.nk :], f[1:], [c] * oc])
        r = self.resid(x)
        n, d = self.z.size, self.n_params
        rss = float(r @ r)
        sigma2 = rss / (n - d)
        J = self.jac(x)
        try:
            cov = sigma2 * np.linalg.inv(J.T @ J)
        except np.linalg.LinAlgError:
            cov = None
        return PolynomialModel(
            a=_INTEGRATOR.copy() if self.integrating else np.ones(1), b=bfull[self.nk :], nk=self.nk, Ts=Ts, f=f,
            covariance=cov, noise_variance=sigma2, loss=rss / n, n_params=d, n_samples=n, method="oe",
            integrating_factor=self.integrating,
            u_offset=c if (self.offset and self.integrating) else 0.0,
            y_offset=c if (self.offset and not self.integrating) else 0.0,
        )
