"""The generated controller in this process: :class:`CompiledController` builds the shared
library (``make``) and calls it through ``ctypes`` with the Python controllers' interface."""

from __future__ import annotations

import ctypes
import json
import math
import shutil
import tempfile
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import check_real
from ..errors import MPCValueError
from .build import build

__all__ = ["CompiledController", "PATHS"]

PATHS = {0: "none", 1: "closed_form", 2: "unconstrained", 3: "qp", 4: "brake", 5: "eq21_projected", 6: "relaxed",
         7: "exact_fallback"}
"""``pmpc_last_path()`` codes (``PMPC_PATH_*`` of ``pmpc.h``) -> the Python chain's path names."""

_OK = 0


def _load_private_copy(so: Path) -> ctypes.CDLL:
    """Load a private copy of the library: its static state is then this object's alone
    (the loader shares one image between loads of the same path)."""
    with tempfile.TemporaryDirectory(prefix="pmpc_") as tmp:
        copy = Path(tmp) / "libpmpc.so"
        shutil.copyfile(so, copy)
        lib = ctypes.CDLL(str(copy))   # mapped: the file may go
    d, pd, i = ctypes.c_double, ctypes.POINTER(ctypes.c_double), ctypes.c_int
    for name, res, args in (("pmpc_init", i, []), ("pmpc_reset", i, [d]), ("pmpc_step", i, [d, d, pd]),
                            ("pmpc_step_preview", i, [d, pd, pd]), ("pmpc_u_prev", d, []),
                            ("pmpc_horizon", i, []), ("pmpc_last_path", i, []), ("pmpc_last_iterations", i, []),
                            ("pmpc_step_value", d, [d, d]), ("pmpc_set_applied", i, [d]),
                            ("pmpc_path_count", ctypes.c_long, [i]), ("pmpc_predict_output", d, [])):
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = res, args
    return lib


class CompiledController:
    """A folder of :func:`mpc.codegen.generate`, compiled and loaded.

    Parameters
    ----------
    folder : str or pathlib.Path
        The generated folder.
    rebuild : bool, optional
        Run ``make`` even when ``libpmpc.so`` exists (default False: build only if absent).

    Attributes
    ----------
    p : int
        Prediction horizon (length of a setpoint vector ``w``).
    u0 : float
        The command the controller was generated with (``reset()`` default).
    Ts : float
        Sampling period of its model (s).
    kind : str
        ``"DMC"`` or ``"ConstrainedDMC"``.
    qp_solver : str or None
        The C QP backend the code was generated with (``"osqp"``, ``"dual_active_set"``;
        None for a DMC).
    qp_max_iter : int or None
        Its budget (OSQP's iterations per QP, resp. active-set steps per control step).
    exact_max_iter : int or None
        With ``"osqp"``: the budget of the exact second solver (the dual active-set method,
        active-set steps per control step) that solves a QP again when OSQP's answer is
        refused (path ``"exact_fallback"``); a step's :attr:`last_iterations` then adds its
        steps to OSQP's iterations. None otherwise.

    Raises
    ------
    mpc.codegen.CompilerNotFoundError
        The library must be built and gcc or make is missing.
    mpc.codegen.BuildError
        The build failed.
    """

    def __init__(self, folder: str | Path, rebuild: bool = False) -> None:
        folder = Path(folder)
        meta_file = folder / "pmpc.json"
        if not meta_file.is_file():
            raise MPCValueError(f"folder {folder} holds no generated controller (no pmpc.json)")
        so = folder / "libpmpc.so"
        if rebuild or not so.is_file():
            build(folder, "libpmpc.so")
        meta = json.loads(meta_file.read_text())
        self.folder = folder
        self.kind: str = meta["kind"]
        self.p: int = int(meta["p"])
        self.m: int = int(meta["m"])
        self.u0: float = float(meta["u0"])
        self.Ts: float = float(meta["Ts"])
        self.qp_solver: str | None = meta.get("qp_solver")
        self.qp_max_iter: int | None = meta.get("qp_max_iter")
        self.exact_max_iter: int | None = meta.get("exact_max_iter")
        self._lib = _load_private_copy(so)
        self._u = ctypes.c_double(0.0)
        self._step_value = self._lib.pmpc_step_value   # bound once: the per-step call is this alone
        self.reset()

    @property
    def path_counts(self) -> Counter[str]:
        """Steps since construction or :meth:`reset` by the way their plan was found
        (:data:`PATHS` names: ``"closed_form"``, ``"unconstrained"``, ``"qp"``, ``"brake"``,
        ``"eq21_projected"``, ``"relaxed"``, ``"exact_fallback"``), counted by the C code."""
        counts = {name: int(self._lib.pmpc_path_count(code)) for code, name in PATHS.items() if code}
        return Counter({k: v for k, v in counts.items() if v})

    @property
    def u_prev(self) -> float:
        """The last applied command [V] (``u0`` after :meth:`reset`)."""
        return float(self._lib.pmpc_u_prev())

    @property
    def last_path(self) -> str:
        """How the last step's plan was found (:data:`PATHS`)."""
        return PATHS.get(self._lib.pmpc_last_path(), "unknown")

    @property
    def last_iterations(self) -> int:
        """The C QP backend's iterations in the last step (OSQP's ADMM iterations, resp. the
        active-set steps of ``dual_active_set``; 0 without a solver call): the
        deterministic measure of the step's work."""
        return int(self._lib.pmpc_last_iterations())

    def reset(self, u0: float | None = None) -> None:
        """Forget the history; take ``u0`` (default: the generated one) as the last command.

        Parameters
        ----------
        u0 : float or None, optional
            Command [V] within the command limits, finite.

        Raises
        ------
        MPCValueError
            ``u0`` not finite or outside the command limits.
        """
        u = self.u0 if u0 is None else check_real("u0", u0)
        if self._lib.pmpc_reset(u) != _OK:
            raise MPCValueError(f"u0 must be finite and within the controller's command limits, got {u}")

    def set_applied(self, u: float) -> None:
        """Tell the controller the command the plant really has, when it is not the one the
        last :meth:`step` returned (a command lost over a link: the plant held the one
        before); :meth:`mpc.DMC.set_applied` in C (``pmpc_set_applied``).

        The last move of the history becomes the one that brings the command to ``u`` and
        the recursive free-response state is corrected by ``c·δ`` (eqs 15-16), so the next
        :meth:`step` predicts from what the plant received and departs from ``u`` (its slew
        limit included). Before the first step ``u`` becomes the initial command.

        Parameters
        ----------
        u : float
            The command in force at the plant (V), finite and within the command limits.

        Raises
        ------
        MPCValueError
            ``u`` not finite or outside the command limits; the state is unchanged.
        """
        u = check_real("u", u)
        if self._lib.pmpc_set_applied(u) != _OK:
            raise MPCValueError(f"u must be finite and within the controller's command limits, got {u}")

    def predict_output(self) -> float | None:
        """The model's prediction of the current measurement, or None before the first step
        (:meth:`mpc.DMC.predict_output` in C, ``pmpc_predict_output``): what the loop's guards
        put in place of a lost or implausible sample (:func:`mpc.loop.guards.stand_in`).

        Returns
        -------
        float or None
            Predicted ``y(t)`` in mm.
        """
        v = float(self._lib.pmpc_predict_output())
        return v if math.isfinite(v) else None

    def step(self, y: float, w: float | ArrayLike) -> float:
        """One sample: measurement ``y`` [mm], setpoint ``w`` (scalar or length ``p``) [mm];
        returns the absolute command ``u(t)`` [V].

        Parameters
        ----------
        y : float
            Measured output, finite.
        w : float or array_like
            Setpoint held over the horizon, or ``w(t+1..t+p)``.

        Raises
        ------
        MPCValueError
            A non-finite ``y`` or ``w``, a ``w`` of another length than ``p``, or a move that
            is not finite; the state is unchanged.
        """
        if isinstance(y, float) and isinstance(w, float):   # the common case: one C call
            u = self._step_value(y, w)
            if u == u:
                return u
            check_real("y", y)
            check_real("w", w)
            raise MPCValueError("the computed move is not finite (setpoint or measurement too large)")
        y = check_real("y", y)
        if np.isscalar(w) or (isinstance(w, np.ndarray) and w.ndim == 0):
            rc = self._lib.pmpc_step(y, check_real("w", float(w)), ctypes.byref(self._u))
        else:
            wv = np.ascontiguousarray(w, dtype=float)
            if wv.shape != (self.p,):
                raise MPCValueError(f"w must be a scalar or a length-p = {self.p} array, got shape {wv.shape}")
            if not np.all(np.isfinite(wv)):
                raise MPCValueError("w must contain only finite values")
            rc = self._lib.pmpc_step_preview(y, wv.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                                             ctypes.byref(self._u))
        if rc != _OK:
            raise MPCValueError("the computed move is not finite (setpoint or measurement too large)")
        return float(self._u.value)

    def step_raw(self, y: float, w: float) -> float:
        """:meth:`step` for a float ``y`` and a scalar float ``w`` without the Python-side
        checks (the C side still rejects non-finite values): the binding's floor for timing.

        Parameters
        ----------
        y : float
            Measured output [mm].
        w : float
            Setpoint held over the horizon [mm].
        """
        u = self._step_value(y, w)
        if u != u:
            raise MPCValueError(f"step rejected y = {y!r}, w = {w!r} (not finite)")
        return u

    def __repr__(self) -> str:
        return f"CompiledController({str(self.folder)!r}, kind={self.kind}, p={self.p}, u_prev={self.u_prev})"

    def __getstate__(self) -> Any:   # a loaded library cannot be pickled
        raise TypeError("CompiledController cannot be pickled; pickle its folder and load it again")
