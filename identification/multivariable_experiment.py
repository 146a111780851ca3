"""Multivariable identification experiments (issue 28): PRBS on every input of a multi-axis
plant at once, or on one input at a time, each axis inside its own weak proportional loop
and stroke guard, as :func:`identification.run_experiment` does for one axis.

The plant has the plant protocol of :mod:`plant.protocol` with vectors: ``step(u) -> y``
with one command [V] and one measurement [mm] per axis at its own ``Ts``, and ``reset``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ._checks import check_nonneg, check_positive, check_positive_int, check_real
from .errors import IdentificationTypeError, IdentificationValueError
from .excitation import prbs

__all__ = ["MultiIOData", "DESIGNS", "excitation_records", "run_multivariable_experiment"]

#: The experiment designs of :func:`excitation_records`.
DESIGNS = ("simultaneous", "one_at_a_time")


@dataclass(frozen=True, eq=False)
class MultiIOData:
    """One multivariable experiment: inputs ``u`` (n, nu) and outputs ``y`` (n, ny).

    Sample ``t`` pairs the commands ``u[t]`` held over ``[t·Ts, (t+1)·Ts)`` with the outputs
    ``y[t]`` measured at ``t·Ts``, before ``u[t]`` acts (as :class:`IOData`).

    Parameters
    ----------
    u : array_like
        ``(n, nu)`` finite commands [V], ``n >= 2``.
    y : array_like
        ``(n, ny)`` finite outputs [mm].
    Ts : float
        Sampling period [s], ``> 0``.
    description : str, optional
        Free text (design, seeds).
    """

    u: np.ndarray
    y: np.ndarray
    Ts: float
    description: str = ""

    def __post_init__(self) -> None:
        arrays = {}
        for name in ("u", "y"):
            try:
                a = np.array(getattr(self, name), dtype=float)
            except (TypeError, ValueError):
                raise IdentificationTypeError(f"{name} must be a 2-D array of real numbers") from None
            if a.ndim != 2 or a.shape[0] < 2 or a.shape[1] < 1:
                raise IdentificationValueError(f"{name} must have shape (n >= 2, channels >= 1), got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise IdentificationValueError(f"{name} must be finite (no NaN or inf)")
            a.setflags(write=False)
            arrays[name] = a
        if arrays["u"].shape[0] != arrays["y"].shape[0]:
            raise IdentificationValueError(
                f"u and y must have the same number of samples, got {arrays['u'].shape[0]} and {arrays['y'].shape[0]}")
        object.__setattr__(self, "u", arrays["u"])
        object.__setattr__(self, "y", arrays["y"])
        object.__setattr__(self, "Ts", check_positive("Ts", self.Ts, unit="s"))

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.u.shape[0])


def excitation_records(design: str, n: int, nu: int, amplitude: float, clock_period: int, seed: int,
                       balanced: bool = True) -> list[np.ndarray]:
    """The excitation of each experiment of a design, ``(n, nu)`` arrays [V].

    Parameters
    ----------
    design : {"simultaneous", "one_at_a_time"}
        ``"simultaneous"``: one experiment, a PRBS on every input at once, the inputs' seeds
        ``seed·nu + j`` (different windows of the sequence: uncorrelated). ``"one_at_a_time"``:
        ``nu`` experiments, experiment ``j`` excites input ``j`` alone with that PRBS.
    n : int
        Samples per experiment, ``>= 2``.
    nu : int
        Number of inputs, ``>= 1``.
    amplitude : float
        PRBS amplitude [V], ``> 0`` (beyond the stiction dead band).
    clock_period : int
        Samples per PRBS bit, ``>= 1``.
    seed : int
        Seed of the design; ``seed + 1`` gives disjoint seeds.
    balanced : bool, optional
        Manchester-coded PRBS (see :func:`prbs`). Default True.
    """
    if design not in DESIGNS:
        raise IdentificationValueError(f"design must be one of {DESIGNS}, got {design!r}")
    n = check_positive_int("n", n, minimum=2)
    nu = check_positive_int("nu", nu)
    amplitude = check_positive("amplitude", amplitude, unit="V")
    cols = [prbs(n, amplitude, clock_period, seed=seed * nu + j, balanced=balanced) for j in range(nu)]
    if design == "simultaneous":
        return [np.column_stack(cols)]
    records = []
    for j in range(nu):
        e = np.zeros((n, nu))
        e[:, j] = cols[j]
        records.append(e)
    return records


def _loop_command(y: np.ndarray, r: np.ndarray, e: np.ndarray, u0: float, kp: float | None,
                  guard: tuple[float, float] | None, guard_push: float) -> tuple[np.ndarray, int]:
    """``u0 + kp·(r − y) + e`` per axis, replaced by ``u0 ± guard_push`` outside the guard."""
    cmd = u0 + e + (0.0 if kp is None else kp * (r - y))
    if guard is None:
        return cmd, 0
    low, high = y < guard[0], y > guard[1]
    cmd = np.where(low, u0 + guard_push, np.where(high, u0 - guard_push, cmd))
    return cmd, int(np.count_nonzero(low | high))


def run_multivariable_experiment(plant: Any, excitation: np.ndarray, u0: float = 5.0, kp: float | None = 0.003,
                                 guard: tuple[float, float] | None = (60.0, 440.0), guard_push: float = 1.5,
                                 u_limits: tuple[float, float] = (0.0, 10.0), description: str = "") -> MultiIOData:
    """Apply ``u0 + excitation`` to every axis, each inside its proportional loop around its
    starting output and its stroke guard, and record ``(u, y)``.

    Per axis and sample, ``u[t] = clip(u0 + kp·(r − y[t]) + e[t], *u_limits)``, or
    ``u0 ± guard_push`` while ``y[t]`` is outside ``guard``; ``r`` is the output after one
    sample at ``u0`` (run first, not recorded). The law of :func:`run_experiment`, per axis.

    Parameters
    ----------
    plant : object
        ``step(u) -> y`` with one value per axis and a ``Ts`` attribute [s]; its current
        state is the start (reset it for a reproducible run).
    excitation : numpy.ndarray
        ``(n, nu)`` finite excitation [V] (:func:`excitation_records`).
    u0 : float, optional
        Neutral command [V]. Default 5.
    kp : float or None, optional
        Loop gain [V/mm], ``>= 0``; None for open loop. Default 0.003.
    guard : (float, float) or None, optional
        Stroke guard [mm], ``low < high``. Default (60, 440).
    guard_push : float, optional
        Command offset of the guard [V], ``> 0``. Default 1.5.
    u_limits : (float, float), optional
        Command range [V]. Default (0, 10).
    description : str, optional
        Prepended to the record's description.
    """
    if not callable(getattr(plant, "step", None)):
        raise IdentificationTypeError(f"plant must have a step(u) method, got {type(plant).__name__}")
    e = np.asarray(excitation, dtype=float)
    u0 = check_real("u0", u0)
    kp = None if kp is None else check_nonneg("kp", kp)
    guard_push = check_positive("guard_push", guard_push, unit="V")
    if guard is not None and not check_real("guard[0]", guard[0]) < check_real("guard[1]", guard[1]):
        raise IdentificationValueError(f"guard must satisfy low < high, got {guard!r}")
    lo, hi = check_real("u_limits[0]", u_limits[0]), check_real("u_limits[1]", u_limits[1])
    if not lo <= u0 <= hi:
        raise IdentificationValueError(f"u0 must lie in u_limits {u_limits!r}, got {u0}")
    y_now = np.asarray(plant.step(np.full(e.shape[1], u0)), dtype=float)
    if y_now.shape != (e.shape[1],):
        raise IdentificationValueError(
            f"the plant answered {y_now.shape} outputs to {e.shape[1]} inputs: one excitation column per axis")
    r = y_now.copy()
    u_rec, y_rec = np.empty_like(e), np.empty_like(e)
    guarded = 0
    for t in range(e.shape[0]):
        y_rec[t] = y_now
        cmd, g = _loop_command(y_now, r, e[t], u0, kp, guard, guard_push)
        guarded += g
        u_rec[t] = np.clip(cmd, lo, hi)
        y_now = np.asarray(plant.step(u_rec[t]), dtype=float)
    text = (f"{description}{'; ' if description else ''}u0={u0}, kp={kp}, guard={guard}, "
            f"n={e.shape[0]}, guarded axis-samples={guarded}")
    return MultiIOData(u_rec, y_rec, float(plant.Ts), description=text)
