"""The closed loop of several axes: a controller with ``step(y_vector, w) -> u_vector``
against a plant with ``step(u_vector, Ts) -> y_vector``, on a path or a setpoint per axis.

:func:`mpc.run_closed_loop` hands a run here when the controller or the reference has more
than one axis (:func:`is_multi_axis`), after its own checks of the arguments; the order of a
sample is the one of :mod:`mpc.loop.closed_loop` (measure, read the setpoints, with ``preview``
the window ``w(t_{k+1}) … w(t_{k+p})`` of shape ``(p, ny)``, step the controller, step the
plant). A measurement of an axis that is not finite is counted as a bad sample and
replaced by that axis's last good one.

The trajectory (:class:`MultiAxisTrajectory`) holds one column per axis; its
:meth:`~MultiAxisTrajectory.metrics` are each axis's figures combined
(:func:`mpc.loop.metrics.combine_axes`), with the tracking error after the path's first period
per axis and, for a path that measures it, the contour error.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from ..errors import MPCValueError
from ..protocol import HasInputs, HasOutputs
from .heap import frozen_heap
from .metrics import Metrics, combine_axes, compute_metrics

__all__ = ["MultiAxisTrajectory", "is_multi_axis", "readonly_array", "run_axes"]


def is_multi_axis(controller: Any, reference: Any) -> bool:
    """Whether a run has several axes: the reference's ``ny`` or the controller's ``nu`` /
    ``ny`` is more than 1.

    Parameters
    ----------
    controller, reference : object
        What :func:`mpc.run_closed_loop` was given.
    """
    sizes = (reference.ny if isinstance(reference, HasOutputs) else 1,
             controller.nu if isinstance(controller, HasInputs) else 1,
             controller.ny if isinstance(controller, HasOutputs) else 1)
    return any(int(n or 1) > 1 for n in sizes)


def readonly_array(a: Any) -> np.ndarray:
    """``a`` as a read-only float array (a copy): the arrays of the trajectories.

    Parameters
    ----------
    a : array_like
        Values.
    """
    arr = np.array(a, dtype=float)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class MultiAxisTrajectory:
    """Result of a multi-axis run (mm, V, s); arrays are read-only.

    Attributes
    ----------
    t : numpy.ndarray, shape (n,)
        Sample times.
    y, w : numpy.ndarray, shape (n, ny)
        Measurements and setpoints per axis.
    u : numpy.ndarray, shape (n, nu)
        Commands per input.
    solve_time : numpy.ndarray, shape (n,)
        Time of each ``controller.step`` (s).
    Ts : float
        Sampling period (s).
    u_init : numpy.ndarray, shape (nu,)
        Commands held before the first sample (V).
    label : str
        Name used in plots and tables.
    path : object or None
        The reference, when it measures a contour error (``contour_error(y)``).
    transient : float
        Start-up left out of ``tracking_max`` and the contour figures (the path's first
        period; 0 without one), s.
    bad : numpy.ndarray of bool, shape (n, ny)
        Measurements that were not finite (replaced by the axis's last good one).
    fallbacks, relaxed_steps : int
        The controller's ``fallback_count`` and ``relaxed_count`` at the end.
    relaxed_excursion : float
        Its ``relaxed_excursion_max`` (mm).
    """

    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    w: np.ndarray
    solve_time: np.ndarray
    Ts: float
    u_init: np.ndarray
    label: str = ""
    path: Any = None
    transient: float = 0.0
    bad: np.ndarray | None = None
    fallbacks: int = 0
    relaxed_steps: int = 0
    relaxed_excursion: float = 0.0

    def __post_init__(self) -> None:
        for name in ("t", "y", "u", "w", "solve_time", "u_init"):
            object.__setattr__(self, name, readonly_array(getattr(self, name)))
        n = self.t.size
        if self.y.shape[0] != n or self.u.shape[0] != n or self.w.shape != self.y.shape:
            raise MPCValueError(f"y, u and w must have one row per sample ({n}), w the shape of y")

    @property
    def e(self) -> np.ndarray:
        """Tracking error ``w − y`` per axis (mm)."""
        return self.w - self.y

    @property
    def contour(self) -> np.ndarray | None:
        """Distance of each measured position to the path (mm), or None without a path."""
        return None if self.path is None else np.asarray(self.path.contour_error(self.y), dtype=float)

    def axis_metrics(self, **kwargs: Any) -> list[Metrics]:
        """Each axis's figures (:func:`mpc.loop.metrics.compute_metrics`), axis j with input j.

        Parameters
        ----------
        **kwargs
            Options of :func:`~mpc.loop.metrics.compute_metrics` (``u_limits``, ``y_limits``,
            ``du_limits``, ``sse_window`` …), the same for every axis.
        """
        contour = self.contour
        kw: dict[str, Any] = {"after": self.transient, **kwargs}
        out = []
        for j in range(self.y.shape[1]):
            uj = self.u[:, min(j, self.u.shape[1] - 1)]
            u0 = float(self.u_init[min(j, self.u_init.size - 1)])
            out.append(compute_metrics(
                self.t, self.y[:, j], uj, self.w[:, j], Ts=self.Ts, u_init=u0, solve_time=self.solve_time,
                bad_samples=0 if self.bad is None else int(np.count_nonzero(self.bad[:, j])),
                fallbacks=self.fallbacks, relaxed_steps=self.relaxed_steps,
                relaxed_excursion=self.relaxed_excursion, contour=contour, **kw))
        return out

    def metrics(self, **kwargs: Any) -> Metrics:
        """The axes' figures combined (:func:`mpc.loop.metrics.combine_axes`): ``tracking_max``
        per axis, ``contour_rms`` / ``contour_max`` of the path.

        Parameters
        ----------
        **kwargs
            As :meth:`axis_metrics`.
        """
        return combine_axes(self.axis_metrics(**kwargs))


def run_axes(controller: Any, advance: Callable[[Any], Any], reference: Any, Ts: float, n: int, *, preview: bool,
             u_init: Any = None, y0: Any = None, label: str | None = None,
             clock: Callable[[], float] | None = None,
             measure: Callable[[], Any] | None = None) -> MultiAxisTrajectory:
    """Run a multi-axis loop of ``n`` samples (module docstring); the caller has checked
    ``Ts``, ``n`` and that the controller and the plant have a ``step``.

    Parameters
    ----------
    controller : object
        ``step(y, w) -> u`` with vectors; ``p`` (its horizon) for the preview.
    advance : callable
        ``u ↦ y`` for one sample of the plant, with vectors
        (:func:`mpc.loop.participants.plant_stepper`).
    reference : callable or array_like
        ``t ↦ w`` of shape ``(ny,)`` (a path), or fixed setpoints ``(ny,)``.
    Ts : float
        Sampling period (s).
    n : int
        Number of samples.
    preview : bool
        Pass ``w(t_{k+1}) … w(t_{k+p})``, shape ``(p, ny)``.
    u_init : array_like or None, optional
        Commands before the first sample; default ``controller.u_prev``.
    y0 : array_like or None, optional
        The first measurement (mm).
    label : str or None, optional
        Name for plots; default ``repr(controller)``.
    clock : callable or None, optional
        ``() -> seconds`` for ``solve_time``; default :func:`time.perf_counter`.
    measure : callable or None, optional
        ``() -> y``, the plant's first measurement; None: one sample holding ``u_init``.
    """
    ref = reference if callable(reference) else (lambda t, _w=np.asarray(reference, dtype=float): _w)
    u0 = np.asarray(getattr(controller, "u_prev", 5.0) if u_init is None else u_init, dtype=float).reshape(-1)
    horizon = getattr(controller, "p", None) if preview else None
    clock = time.perf_counter if clock is None else clock
    y = np.asarray(y0 if y0 is not None else (measure() if measure is not None else advance(u0)),
                   dtype=float).reshape(-1)
    ny = y.size
    ys, ws, bad, st = np.empty((n, ny)), np.empty((n, ny)), np.zeros((n, ny), dtype=bool), np.empty(n)
    us = np.empty((n, u0.size))
    good = np.where(np.isfinite(y), y, 0.0)
    with frozen_heap():
        for k in range(n):
            bad[k] = ~np.isfinite(y)
            good = np.where(bad[k], good, y)
            wk = np.broadcast_to(np.asarray(ref(k * Ts), dtype=float), (ny,))
            w_arg = wk if horizon is None else np.array([ref((k + j) * Ts) for j in range(1, horizon + 1)])
            c0 = clock()
            u = np.asarray(controller.step(good.copy(), w_arg), dtype=float).reshape(-1)
            st[k] = clock() - c0
            if u.shape != u0.shape or not np.all(np.isfinite(u)):
                raise MPCValueError(f"controller returned {u} at sample {k}: {u0.size} finite commands expected")
            ys[k], ws[k], us[k] = good, wk, u
            y = np.asarray(advance(u), dtype=float).reshape(-1)
    has_path = callable(getattr(reference, "contour_error", None))
    return MultiAxisTrajectory(
        t=np.arange(n) * Ts, y=ys, u=us, w=ws, solve_time=st, Ts=Ts, u_init=u0,
        label=repr(controller) if label is None else str(label), path=reference if has_path else None,
        transient=float(getattr(reference, "transient", 0.0) or 0.0), bad=bad,
        fallbacks=int(getattr(controller, "fallback_count", 0) or 0),
        relaxed_steps=int(getattr(controller, "relaxed_count", 0) or 0),
        relaxed_excursion=float(getattr(controller, "relaxed_excursion_max", 0.0) or 0.0),
    )

