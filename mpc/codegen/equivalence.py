"""Recorded closed loops and their replay through a compiled controller: the evidence that
the generated C computes the Python controller's commands.

:func:`record_loop` runs a Python controller in closed loop (:func:`mpc.run_closed_loop`)
and keeps every step's measurement, setpoint, command and the chain's path;
:func:`replay` feeds the same measurements and setpoints to another controller (the
compiled one) and :func:`compare` says how far the commands are apart, leaving out the
steps where Python's chain took a path the C code does not have (:data:`PYTHON_ONLY_PATHS`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..loop.closed_loop import run_closed_loop

__all__ = ["PYTHON_ONLY_PATHS", "Comparison", "Recording", "compare", "record_loop", "replay"]

PYTHON_ONLY_PATHS = frozenset({"min_violation"})
"""Paths of :mod:`mpc.qp.chain` that need a solver the C code does not have: the phase-1 plan
of the minimum-violation LP, applied when neither QP solver solves the relaxation. (C widens
the stroke rows without an LP where that is provable, ``relaxed``, and has an exact second
solver of its own, ``exact_fallback``: those steps are compared.)"""


@dataclass(frozen=True)
class Recording:
    """One closed loop, step by step: measurement ``y`` [mm], setpoint ``w`` [mm] (as passed
    to ``step``), command ``u`` [V] and the path of the plan (``"closed_form"`` for a DMC)."""

    y: np.ndarray
    w: list
    u: np.ndarray
    path: tuple[str, ...]


class _Recorder:
    def __init__(self, ctl: Any) -> None:
        self.ctl, self.u0, self.p = ctl, ctl.u0, ctl.p
        self.log: list[tuple[float, Any, float, str]] = []

    @property
    def u_prev(self) -> float:
        return self.ctl.u_prev

    def step(self, y: float, w: Any) -> float:
        u = self.ctl.step(y, w)
        sol = getattr(self.ctl, "last_solution", None)
        self.log.append((y, w, u, "closed_form" if sol is None else sol.path))
        return u


def record_loop(controller: Any, plant: Any, reference: Any, Ts: float, **loop_options: Any) -> Recording:
    """Run ``controller`` in closed loop and record every step.

    Parameters
    ----------
    controller : DMC or ConstrainedDMC
        The Python controller (it is stepped, so its state changes).
    plant : object
        Anything with the plant protocol (``step(u, Ts) -> y``).
    reference : callable
        Setpoint ``w(t)`` [mm], as for :func:`mpc.run_closed_loop`.
    Ts : float
        Sampling period [s].
    **loop_options
        Passed on to :func:`mpc.run_closed_loop` (e.g. ``preview=True``).
    """
    rec = _Recorder(controller)
    run_closed_loop(rec, plant, reference, Ts, **loop_options)
    y, w, u, path = zip(*rec.log)
    return Recording(np.array(y), list(w), np.array(u), tuple(path))


def replay(controller: Any, recording: Recording) -> tuple[np.ndarray, tuple[str, ...]]:
    """The commands (and paths, if it reports them) of ``controller`` fed the recorded
    measurements and setpoints, from its current state.

    Parameters
    ----------
    controller : object
        A controller with ``step(y, w)``, e.g. :class:`~mpc.codegen.CompiledController`.
    recording : Recording
        What to feed it.
    """
    u = np.empty(recording.y.size)
    paths = []
    for k, (y, w) in enumerate(zip(recording.y, recording.w)):
        u[k] = controller.step(float(y), w)
        paths.append(getattr(controller, "last_path", ""))
    return u, tuple(paths)


@dataclass(frozen=True)
class Comparison:
    """How far two controllers' commands are apart on a recording.

    Attributes
    ----------
    max_diff : float
        Largest ``|u_compiled − u_python|`` [V] over the compared steps.
    compared : int
        Steps compared.
    python_only : int
        Steps left out: Python's chain took a path of :data:`PYTHON_ONLY_PATHS`.
    max_diff_python_only : float
        Largest difference on the left-out steps (NaN if none), for the record.
    """

    max_diff: float
    compared: int
    python_only: int
    max_diff_python_only: float


def compare(recording: Recording, u: np.ndarray) -> Comparison:
    """Compare replayed commands ``u`` with the recorded ones (:class:`Comparison`).

    Parameters
    ----------
    recording : Recording
        The Python controller's loop.
    u : numpy.ndarray
        The other controller's commands on it (:func:`replay`).
    """
    diff = np.abs(np.asarray(u, dtype=float) - recording.u)
    skip = np.array([p in PYTHON_ONLY_PATHS for p in recording.path], dtype=bool)
    kept = diff[~skip]
    return Comparison(float(kept.max()) if kept.size else 0.0, int(kept.size), int(skip.sum()),
                      float(diff[skip].max()) if skip.any() else float("nan"))
