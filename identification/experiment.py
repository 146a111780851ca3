"""Identification experiments on a plant (paper §4, Figs 2-3: white noise sent to the
bench, position recorded).

The plant is anything with the plant protocol of ``shared/design.md``:
``step(u: float, Ts: float) -> float`` (one zero-order-hold sample, returns the measured
output) and optionally ``reset(...)``.

Open or closed loop, and what it means for the estimators
---------------------------------------------------------
The bench is integrating: open-loop noise makes the piston random-walk into an end stop.
:func:`run_experiment` therefore offers a stabilising proportional loop whose output the
excitation is added to, ``u(t) = u0 + kp·(r(t) - y(t)) + e(t)``, and a stroke guard.
Data recorded this way are *closed-loop* data: the input depends on past (and, through
``y(t)``, present) noise.

- ARX (least squares, :func:`identification.models.arx`) remains consistent in closed loop
  when the true noise model is ``1/A`` (white equation error): the regressors are past
  outputs and inputs, uncorrelated with the current equation error. With any other noise
  it is biased in open and closed loop alike. A pure proportional loop with no external
  excitation would make ``u`` a linear function of past ``y`` and the regression rank
  deficient; the added excitation ``e`` keeps the input persistently exciting.
- OE (:func:`identification.models.oe`) is consistent for any output noise in *open
  loop* only: in closed loop the input is correlated with the noise, so the simulation
  error is correlated with the regressors and OE is biased; the bias grows with the noise
  level and the loop gain ``kp`` (it vanishes for noise-free data).
- The independence test of :func:`identification.validation.residual_test` must skip lag
  0 (and look at positive lags only): under feedback ``u(t)`` depends on the residual at
  ``t`` and future inputs depend on past residuals.
- The increment form (Δy from u) is well suited: position offsets and slow drift do not
  enter the regression.

On the bench the valves' opposing command, stiction and the dead band of about ±0.7 V
around 5 V (``F_s / (2 b A)``, ``shared/plant-parameters.md``) mean the excitation must
clearly exceed 0.7 V to move the piston; smaller noise leaves it stuck and the data
describe only the stuck plant.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from ._checks import check_nonneg, check_positive, check_real, check_signal
from .data import IOData
from .errors import IdentificationTypeError, IdentificationValueError

__all__ = ["Plant", "ExperimentLog", "run_experiment"]

log = logging.getLogger(__name__)


class Plant(Protocol):
    """The plant protocol: one sample with the input held, returns the measured output."""

    def step(self, u: float, Ts: float) -> float:  # pragma: no cover - protocol
        ...


@dataclass(frozen=True)
class ExperimentLog:
    """Bookkeeping of :func:`run_experiment` (kept in ``IOData.description`` as text too).

    Attributes
    ----------
    n_guarded : int
        Samples (``>= 0``) where the stroke guard overrode the excitation and feedback
        with ``u0 ± guard_push`` because the output left ``guard = (lo, hi)`` [mm].
    n_clipped : int
        Samples (``>= 0``) where the command was clipped to ``u_limits`` [V].
    """

    n_guarded: int
    n_clipped: int


def run_experiment(
    plant: Any,
    excitation: Any,
    Ts: float = 0.01,
    u0: float = 5.0,
    kp: float | None = None,
    setpoint: float | Any | None = None,
    guard: tuple[float, float] | None = None,
    guard_push: float = 1.5,
    u_limits: tuple[float, float] = (0.0, 10.0),
    y_init: float | None = None,
    description: str = "",
    return_log: bool = False,
) -> IOData | tuple[IOData, ExperimentLog]:
    """Apply ``u0 + excitation`` (optionally inside a proportional loop) and record (u, y).

    At sample ``t`` the output ``y[t]`` is the measurement available before the command
    ``u[t]`` is computed and held for ``Ts``; ``plant.step(u[t], Ts)`` returns ``y[t+1]``.
    The command is::

        u[t] = clip(u0 + kp·(r[t] - y[t]) + excitation[t], *u_limits)

    (``kp = None``: open loop, no feedback term), and when ``guard = (lo, hi)`` is given
    and ``y[t] < lo`` (``> hi``), the excitation and feedback are replaced by
    ``u0 + guard_push`` (``u0 - guard_push``) until the output is back inside: the piston
    is kept off the end stops. The applied command is what is recorded.

    Parameters
    ----------
    plant : object
        Plant protocol (``step(u, Ts) -> float``). Its current state is the start; reset
        it beforehand for a reproducible run.
    excitation : array_like
        1-D, finite, ``n >= 2`` samples (e.g. :func:`white_noise` or :func:`prbs`).
    Ts : float, optional
        Sampling period in seconds, ``> 0``.
    u0 : float, optional
        Neutral command (5 V on the bench: both valves closed).
    kp : float or None, optional
        Proportional gain in input units per output unit (V/mm), ``>= 0``.
    setpoint : float or array_like or None, optional
        Reference ``r`` of the loop, scalar or length ``n``; default the first output.
    guard : (float, float) or None, optional
        Output range ``lo < hi`` outside which the guard acts.
    guard_push : float, optional
        Command offset of the guard, ``> 0`` (exceed the dead band).
    u_limits : (float, float), optional
        Command range (the DAQ's 0-10 V).
    y_init : float or None, optional
        Measured output at the start. ``None``: one extra sample at ``u0`` is run first
        and its output is taken (not recorded).
    description : str, optional
        Prepended to the generated description.
    return_log : bool, optional
        Also return an :class:`ExperimentLog`.

    Returns
    -------
    IOData or (IOData, ExperimentLog)
    """
    if not callable(getattr(plant, "step", None)):
        raise IdentificationTypeError(f"plant must have a step(u, Ts) method, got {type(plant).__name__}")
    e = check_signal("excitation", excitation, min_len=2)
    n = e.size
    Ts = check_positive("Ts", Ts, unit="s")
    u0 = check_real("u0", u0)
    lo_u, hi_u = (check_real("u_limits[0]", u_limits[0]), check_real("u_limits[1]", u_limits[1]))
    if not lo_u < hi_u:
        raise IdentificationValueError(f"u_limits must satisfy low < high, got {u_limits!r}")
    if not lo_u <= u0 <= hi_u:
        raise IdentificationValueError(f"u0 must lie in u_limits {u_limits!r}, got {u0}")
    if kp is not None:
        kp = check_nonneg("kp", kp)
    if guard is not None:
        g_lo, g_hi = check_real("guard[0]", guard[0]), check_real("guard[1]", guard[1])
        if not g_lo < g_hi:
            raise IdentificationValueError(f"guard must satisfy low < high, got {guard!r}")
    guard_push = check_positive("guard_push", guard_push)
    r_arr = None
    if setpoint is not None and np.ndim(setpoint) > 0:
        r_arr = check_signal("setpoint", setpoint)
        if r_arr.size != n:
            raise IdentificationValueError(f"setpoint must be a scalar or have len(excitation)={n} samples, got {r_arr.size}")

    y_now = float(plant.step(u0, Ts)) if y_init is None else check_real("y_init", y_init)
    r_const = y_now if setpoint is None else (None if r_arr is not None else check_real("setpoint", setpoint))
    u_rec = np.empty(n)
    y_rec = np.empty(n)
    n_guard = n_clip = 0
    for t in range(n):
        y_rec[t] = y_now
        if guard is not None and y_now < g_lo:
            cmd = u0 + guard_push
            n_guard += 1
        elif guard is not None and y_now > g_hi:
            cmd = u0 - guard_push
            n_guard += 1
        else:
            cmd = u0 + e[t]
            if kp is not None:
                r = r_arr[t] if r_arr is not None else r_const
                cmd += kp * (r - y_now)
        if cmd < lo_u or cmd > hi_u:
            n_clip += 1
            cmd = min(max(cmd, lo_u), hi_u)
        u_rec[t] = cmd
        y_now = float(plant.step(cmd, Ts))
        if not np.isfinite(y_now):
            raise IdentificationValueError(f"plant returned a non-finite output at sample {t + 1}")
    if n_guard:
        log.info("run_experiment: stroke guard active in %d of %d samples", n_guard, n)
    text = (
        f"{description}{'; ' if description else ''}u0={u0}, kp={kp}, guard={guard}, "
        f"n={n}, Ts={Ts}, guarded={n_guard}, clipped={n_clip}"
    )
    data = IOData(u_rec, y_rec, Ts, description=text)
    if return_log:
        return data, ExperimentLog(n_guard, n_clip)
    return data
