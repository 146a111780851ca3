"""Recursive ARX estimation for self-tuning DMC (the paper's future work, §6), in the
increment form of the batch pipeline (:func:`identification.arx` with ``integrating=True``).

The model is the one :func:`identification.arx` fits off-line::

    A*(q) z(t) = B(q) (u(t) − u_offset) + c + e(t),     z = Δy (increment form) or y

with ``θ = [a*_1..a*_na, b_1..b_nb, (c)]``. In increment form the returned model carries the
exact factor ``(1 − q^-1)`` in ``A`` (pole at z = 1, not estimated), as the batch fit does.
``θ`` is updated by recursive least squares with exponential forgetting ``λ``::

    e = z(t) − φᵀθ,   k = Pφ / (λ + φᵀPφ),   θ ← θ + k e,   P ← (P − k φᵀ P) / λ

In closed loop on the bench plain RLS goes wrong in three ways, and three safeguards keep it
sane:

* **Dead zones** (no update, no forgetting): when the commands did not move over the last
  ``excitation_window`` samples by more than ``du_dead`` (no information: forgetting would
  only wind the covariance up), when ``|e| <= e_dead`` (nothing to learn: the quantisation of
  the scale would make the estimate wander) and while the piston sticks (``|Δy| <=
  stick_tol`` anywhere in the regressor window: the stiction's dead band says "gain 0",
  which no linear model of the moving piston should learn).
* **A covariance bound**: ``trace P <= p_max`` (``P`` scaled down when it grows beyond), so
  forgetting cannot blow the gain up.
* **Projection** onto the admissible models: the poles of ``A*`` (the stable poles besides
  the integrator) inside ``|z| <= max_pole`` and a gain ``B(1)/A*(1) >= min_gain > 0``
  (the velocity per volt in increment form, the static gain otherwise). An update that
  leaves that set is shortened towards the current estimate (halving, up to 6 times); if
  none is admissible, the estimate and ``P`` are kept.

The current model is :attr:`RecursiveARX.model` (a :class:`PolynomialModel`) and its step
response :meth:`RecursiveARX.step_response` (paper eq 11), what DMC needs.
"""

from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass

import numpy as np

from ._checks import (
    MAX_HORIZON, MAX_ORDER, MAX_SAMPLES, check_int_at_most, check_nonneg, check_positive, check_positive_int,
    check_real,
)
from .data import IOData
from .errors import IdentificationTypeError, IdentificationValueError
from .excitation import prbs
from .models import PolynomialModel, arx
from .step_response import StepResponse

__all__ = ["RecursiveARX", "RLSSettings", "arx_from_step_response"]

_INTEGRATOR = np.array([1.0, -1.0])
_HALVINGS = 6


@dataclass(frozen=True)
class RLSSettings:
    """Forgetting and safeguards of :class:`RecursiveARX` (module docstring).

    Parameters
    ----------
    forgetting : float, default 0.995
        Forgetting factor λ in (0, 1] (memory of about ``1/(1 − λ)`` updating samples).
    p0 : float, default 10.0
        Initial covariance ``P = p0·I``, ``> 0`` (small: trust the initial model).
    p_max : float, default 1e3
        Bound on ``trace P``, ``>= p0·n_params``.
    du_dead : float, default 0.05
        Dead zone on the command moves [input units, V]: update only when some
        ``|Δu|`` over the last ``excitation_window`` samples exceeds it, ``>= 0``.
    excitation_window : int, default 50
        Samples of that look-back, ``>= 1``.
    e_dead : float, default 0.002
        Dead zone on the prediction error of ``z`` [output units per sample, mm], ``>= 0``.
    stick_tol : float, default 0.01
        The piston counts as stuck when some ``|Δy|`` in the regressor window is at most
        this [mm per sample; 0.01 mm at 10 ms is the bench's 1 mm/s stick window], ``>= 0``.
    max_pole : float, default 0.98
        Largest admissible modulus of a pole of ``A*``, in (0, 1).
    min_gain : float, default 1e-3
        Smallest admissible gain ``B(1)/A*(1)``, ``> 0``.
    """

    forgetting: float = 0.995
    p0: float = 10.0
    p_max: float = 1e3
    du_dead: float = 0.05
    excitation_window: int = 50
    e_dead: float = 0.002
    stick_tol: float = 0.01
    max_pole: float = 0.98
    min_gain: float = 1e-3

    def __post_init__(self) -> None:
        lam = check_positive("forgetting", self.forgetting)
        if lam > 1.0:
            raise IdentificationValueError(f"forgetting must lie in (0, 1], got {self.forgetting!r}")
        mp = check_positive("max_pole", self.max_pole)
        if mp >= 1.0:
            raise IdentificationValueError(f"max_pole must lie in (0, 1), got {self.max_pole!r}")
        vals = dict(
            forgetting=lam, max_pole=mp, p0=check_positive("p0", self.p0),
            p_max=check_positive("p_max", self.p_max), du_dead=check_nonneg("du_dead", self.du_dead),
            excitation_window=check_positive_int("excitation_window", self.excitation_window),
            e_dead=check_nonneg("e_dead", self.e_dead), stick_tol=check_nonneg("stick_tol", self.stick_tol),
            min_gain=check_positive("min_gain", self.min_gain),
        )
        for k, v in vals.items():
            object.__setattr__(self, k, v)


def arx_from_step_response(sr: StepResponse, na: int, nb: int, nk: int = 1, n: int = 2000,
                           seed: int = 0) -> PolynomialModel:
    """The ARX model (increment form for an integrating ``sr``) closest to a step response:
    least squares on a PRBS record simulated through ``sr``, the start of a
    :class:`RecursiveARX` whose controller was designed on ``sr``.

    Parameters
    ----------
    sr : StepResponse
        Step-response model (eq 11), e.g. from :func:`identification.identify_plant`.
    na, nb, nk : int
        ARX orders and delay as for :func:`identification.arx` (``na >= 0``, ``nb >= 1``,
        ``nk >= 0``).
    n : int, default 2000
        Length of the simulated record, ``> na + nb + nk + sr.N``.
    seed : int, default 0
        Seed of the PRBS.

    Returns
    -------
    PolynomialModel
        Fitted in deviation variables (offsets 0).
    """
    if not isinstance(sr, StepResponse):
        raise IdentificationTypeError(f"sr must be a StepResponse, got {type(sr).__name__}")
    n = check_int_at_most("n", n, MAX_SAMPLES)
    u = prbs(n, amplitude=1.0, clock_period=5, seed=seed, balanced=False)
    imp = np.diff(sr.increments if sr.integrating else sr.g, prepend=0.0)   # impulse response of z
    z = np.convolve(u, np.concatenate([[0.0], imp]))[:n]    # z(t) = sum_i imp_i u(t - i)
    y = np.cumsum(z) if sr.integrating else z
    return arx(IOData(u=u, y=y, Ts=sr.Ts), na, nb, nk, integrating=sr.integrating)


class RecursiveARX:
    """Recursive ARX estimator with the safeguards of the module docstring.

    Parameters
    ----------
    na : int
        Degree of ``A*`` (``>= 0``; in increment form the model's ``A`` has degree ``na + 1``).
    nb : int
        Number of ``B`` coefficients, ``>= 1``.
    nk : int, default 1
        Input delay in samples, ``>= 1`` (the command of a sample is chosen after its
        measurement, so it cannot act on it).
    forgetting : float, default 0.995
        Forgetting factor λ in (0, 1]; overrides ``settings.forgetting`` when given.
    settings : RLSSettings or None, optional
        The other safeguards (default :class:`RLSSettings`).
    Ts : float, default 0.01
        Sampling period [s], ``> 0``.
    integrating : bool, default True
        Increment form (exact pole at z = 1), as the bench's batch pipeline.
    offset : bool, default True
        Also estimate the constant ``c`` (the effective neutral input of the increment form).
    u_offset : float, default 0.0
        Operating point of the input [V]: the regression uses ``u − u_offset``
        (5.0 V, the neutral command, on the bench).
    y_offset : float, default 0.0
        Operating point of the output of a stable model [mm] (``y − y_offset``); unused in
        increment form.
    initial : PolynomialModel or None, optional
        Start value of ``θ`` (same ``na``, ``nb``, ``nk`` and form; e.g. from
        :func:`arx_from_step_response`). ``None`` starts from ``A* = 1``, ``B = [1, 0, …]``
        (give a large ``settings.p0`` then).

    Attributes
    ----------
    n_updates : int
        Samples that updated ``θ``.
    skipped : collections.Counter
        Samples without update by reason: ``"warmup"``, ``"excitation"``, ``"stick"``,
        ``"error"``, ``"projection"`` (projection: no admissible step at all),
        ``"untrusted"`` (a stand-in in the regressor or target, :meth:`update`).
    shortened : int
        Updates the projection shortened.
    """

    def __init__(self, na: int, nb: int, nk: int = 1, forgetting: float | None = None, *,
                 settings: RLSSettings | None = None, Ts: float = 0.01, integrating: bool = True,
                 offset: bool = True, u_offset: float = 0.0, y_offset: float = 0.0,
                 initial: PolynomialModel | None = None) -> None:
        self.na = check_int_at_most("na", na, MAX_ORDER, low=0)
        self.nb = check_int_at_most("nb", nb, MAX_ORDER)
        self.nk = check_int_at_most("nk", nk, MAX_HORIZON)
        if settings is None:
            settings = RLSSettings()
        if not isinstance(settings, RLSSettings):
            raise IdentificationTypeError(f"settings must be an RLSSettings, got {type(settings).__name__}")
        if forgetting is not None:
            settings = RLSSettings(**{**settings.__dict__, "forgetting": forgetting})
        for name, flag in (("integrating", integrating), ("offset", offset)):
            if not isinstance(flag, (bool, np.bool_)):
                raise IdentificationTypeError(f"{name} must be a bool, got {type(flag).__name__}")
        self.settings = settings
        self.Ts = check_positive("Ts", Ts, unit="s")
        self.integrating, self.offset = bool(integrating), bool(offset)
        self.u_offset = check_real("u_offset", u_offset)
        self.y_offset = check_real("y_offset", y_offset)
        self.n_params = self.na + self.nb + int(self.offset)
        if settings.p_max < settings.p0 * self.n_params:
            raise IdentificationValueError(
                f"settings.p_max = {settings.p_max} must be >= p0·n_params = {settings.p0 * self.n_params}")
        self._theta0 = self._initial_theta(initial)
        self.reset()

    def _initial_theta(self, initial: PolynomialModel | None) -> np.ndarray:
        th = np.zeros(self.n_params)
        if initial is None:
            th[self.na] = 1.0     # unit gain, A* = 1: a neutral start for a large p0
            return th
        if not isinstance(initial, PolynomialModel):
            raise IdentificationTypeError(f"initial must be a PolynomialModel, got {type(initial).__name__}")
        a = np.asarray(initial.a, dtype=float)
        if self.integrating:
            if not initial.integrating_factor:
                raise IdentificationValueError("initial must be an increment-form model (integrating_factor) "
                                               "for integrating=True")
            a = np.polydiv(a[::-1], _INTEGRATOR[::-1])[0][::-1]   # A = A*(1 − q^-1) -> A*
        if initial.nf != 0 or a.size - 1 != self.na or initial.nb != self.nb or initial.nk != self.nk:
            raise IdentificationValueError(
                f"initial must be an ARX model with na={self.na}, nb={self.nb}, nk={self.nk} in the same form, "
                f"got na*={a.size - 1}, nb={initial.nb}, nk={initial.nk}, nf={initial.nf}")
        th[: self.na] = a[1:]
        th[self.na : self.na + self.nb] = initial.b
        if not self._admissible(th):
            raise IdentificationValueError("initial is not admissible: it needs stable poles (|p| <= max_pole) "
                                           "besides the integrator and a gain >= min_gain")
        return th

    def reset(self) -> None:
        """Back to the initial estimate and covariance; forget the data and the counters."""
        s = self.settings
        self.theta = self._theta0.copy()
        self.P = s.p0 * np.eye(self.n_params)
        self._y_prev: float | None = None
        self._z: deque[float] = deque([0.0] * max(self.na, 1), maxlen=max(self.na, 1))
        self._dz: deque[float] = deque([0.0] * max(self.na, 1), maxlen=max(self.na, 1))   # |Δy| of the regressors
        hist = self.nk + self.nb
        self._u: deque[float] = deque([0.0] * hist, maxlen=hist)
        self._du: deque[float] = deque([0.0] * s.excitation_window, maxlen=s.excitation_window)
        self._n_seen = 0
        self._untrusted = 0     # samples to come whose regressor or target holds a stand-in
        self.n_updates = 0
        self.shortened = 0
        self.skipped: Counter[str] = Counter()
        self.last_error = math.nan

    # ------------------------------------------------------------------ the model
    @property
    def a_star(self) -> np.ndarray:
        """``[1, a*_1, ..., a*_na]`` (without the integrator factor)."""
        return np.concatenate([[1.0], self.theta[: self.na]])

    @property
    def b(self) -> np.ndarray:
        """``[b_1, ..., b_nb]``."""
        return self.theta[self.na : self.na + self.nb].copy()

    @property
    def gain(self) -> float:
        """``B(1)/A*(1)``: velocity per unit input per sample (increment form) or static gain."""
        return float(self.b.sum() / self.a_star.sum())

    @property
    def model(self) -> PolynomialModel:
        """The current estimate as a :class:`PolynomialModel` (``method="rarx"``), with the
        operating point (the constant ``c`` turned into ``u_offset`` in increment form,
        ``y_offset`` otherwise) and the covariance ``P``."""
        a = self.a_star
        c = float(self.theta[-1]) if self.offset else 0.0
        uo, yo = self.u_offset, self.y_offset
        if self.integrating:
            uo -= c / float(self.b.sum())
            a = np.convolve(a, _INTEGRATOR)
        else:
            yo += c / float(self.a_star.sum())
        return PolynomialModel(a=a, b=self.b, nk=self.nk, Ts=self.Ts, covariance=self.P.copy(),
                               n_params=self.n_params, n_samples=self.n_updates, method="rarx",
                               integrating_factor=self.integrating, u_offset=uo, y_offset=yo)

    def step_response(self, N: int = 100) -> StepResponse:
        """Step response of the current estimate (paper eq 11), for DMC.

        Parameters
        ----------
        N : int, default 100
            Number of coefficients, ``>= 1``.
        """
        return self.model.step_response(N)

    def _admissible(self, th: np.ndarray) -> bool:
        s = self.settings
        a = np.concatenate([[1.0], th[: self.na]])
        if self.na and np.max(np.abs(np.roots(a))) > s.max_pole:
            return False
        return float(th[self.na : self.na + self.nb].sum()) / float(a.sum()) >= s.min_gain

    # ------------------------------------------------------------------ the update
    def update(self, u: float, y: float, trusted: bool = True) -> bool:
        """Take one sample: ``y`` measured at sample t and ``u`` the command applied from t on
        (so ``y`` depends on the inputs up to ``u(t − nk)``, as in :class:`IOData`).

        Parameters
        ----------
        u : float
            Command of this sample [V], finite.
        y : float
            Measurement of this sample [mm], finite.
        trusted : bool, optional
            False for a stand-in (an estimate in place of a rejected measurement): the
            sample enters the history, so that the regressor stays aligned, but nothing is
            learnt from any sample whose regressor or target holds it (the next
            ``na + 1`` samples, ``na + 2`` in increment form; counted as ``untrusted`` in
            :attr:`skipped`). Default True.

        Returns
        -------
        bool
            Whether ``θ`` changed.
        """
        u = check_real("u", u)
        y = check_real("y", y)
        if not trusted:
            self._untrusted = self.na + (2 if self.integrating else 1)
        if self._y_prev is None and self.integrating:
            self._y_prev = y
            self._push(u, 0.0, y)
            return False
        z = y - self._y_prev if self.integrating else y - self.y_offset   # type: ignore[operator]
        why = self._skip_reason(z)
        changed = False
        if why is None:
            phi = self._regressor()
            e = z - float(phi @ self.theta)
            self.last_error = e
            why = "error" if abs(e) <= self.settings.e_dead else None
            if why is None:
                changed = self._rls(phi, e)
                why = None if changed else "projection"
        if why is not None:
            self.skipped[why] += 1
        self._push(u, z, y)
        return changed

    def replace_last_input(self, u: float) -> None:
        """Replace the command of the last :meth:`update` by the one the plant really got
        (a command lost on its way: the plant held the one before). ``θ`` is not
        re-estimated; the regressors of the coming updates use ``u``.

        Parameters
        ----------
        u : float
            The command really applied at the last sample [V], finite.
        """
        u = check_real("u", u)
        if not self._n_seen:
            return
        delta = (u - self.u_offset) - self._u[-1]
        self._u[-1] += delta
        if self._n_seen > 1:
            self._du[-1] += delta

    def _skip_reason(self, z: float) -> str | None:
        s = self.settings
        if self._untrusted > 0:
            return "untrusted"
        if self._n_seen < self.na + self.nk + self.nb:
            return "warmup"
        if max(map(abs, self._du)) <= s.du_dead:
            return "excitation"
        if self.integrating and min(abs(z), min(self._dz)) <= s.stick_tol:
            return "stick"
        return None

    def _regressor(self) -> np.ndarray:
        """``φ(t) = [−z(t−1..t−na), u(t−nk..t−nk−nb+1), (1)]`` (the deques hold the newest last)."""
        z, u = self._z, self._u
        phi = [-z[-i] for i in range(1, self.na + 1)] + [u[-(self.nk + j)] for j in range(self.nb)]
        if self.offset:
            phi.append(1.0)
        return np.array(phi)

    def _rls(self, phi: np.ndarray, e: float) -> bool:
        """One forgetting RLS step, projected and bounded (module docstring)."""
        s = self.settings
        Pphi = self.P @ phi
        k = Pphi / (s.forgetting + float(phi @ Pphi))
        for j in range(_HALVINGS + 1):
            cand = self.theta + (0.5 ** j) * e * k
            if self._admissible(cand):
                break
        else:
            return False
        self.theta = cand
        self.n_updates += 1
        if j > 0:       # a shortened step has not used the sample's information: P is kept
            self.shortened += 1
            return True
        P = (self.P - np.outer(k, Pphi)) / s.forgetting
        P = 0.5 * (P + P.T)
        tr = float(np.trace(P))
        if tr > s.p_max:
            P *= s.p_max / tr
        self.P = P
        return True

    def _push(self, u: float, z: float, y: float) -> None:
        du = u - self._u[-1] - self.u_offset if self._n_seen else 0.0
        self._u.append(u - self.u_offset)
        self._du.append(du)
        if self.na:
            self._z.append(z)
        self._dz.append(abs(z))
        self._y_prev = y
        self._n_seen += 1
        self._untrusted = max(0, self._untrusted - 1)

    def __repr__(self) -> str:
        form = "increment" if self.integrating else "position"
        return (f"RecursiveARX(na={self.na}, nb={self.nb}, nk={self.nk}, {form} form, "
                f"forgetting={self.settings.forgetting}, updates={self.n_updates}, gain={self.gain:.4g})")
