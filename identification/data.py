"""Input-output records of identification experiments (paper §4, Fig 3)."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ._checks import check_fraction, check_positive, check_real, check_signal
from .errors import IdentificationTypeError, IdentificationValueError

__all__ = ["IOData"]

_FORMAT = "identification.IOData/1"


@dataclass(frozen=True, eq=False)
class IOData:
    """One SISO experiment: input ``u`` and output ``y`` sampled every ``Ts`` seconds.

    Sample ``t`` pairs the command ``u[t]`` applied over ``[t·Ts, (t+1)·Ts)`` with the
    output ``y[t]`` measured at ``t·Ts`` (before ``u[t]`` acts), so a plant with a
    zero-order hold shows up with an input delay ``nk >= 1``.

    Parameters
    ----------
    u, y : array_like
        1-D, finite, equal lengths, at least 2 samples. Stored as read-only float arrays.
    Ts : float
        Sampling period in seconds, ``> 0``.
    description : str, optional
        Free text (experiment settings, seed, ...).
    u_unit, y_unit : str, optional
        Units, default ``"V"`` and ``"mm"`` (the controller boundary of the bench).
    """

    u: np.ndarray
    y: np.ndarray
    Ts: float
    description: str = ""
    u_unit: str = "V"
    y_unit: str = "mm"
    _n: int = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        u = check_signal("u", self.u, min_len=2)
        y = check_signal("y", self.y, min_len=2)
        if u.size != y.size:
            raise IdentificationValueError(
                f"u and y must have equal lengths, got len(u)={u.size} and len(y)={y.size}"
            )
        Ts = check_positive("Ts", self.Ts, unit="s")
        for name in ("description", "u_unit", "y_unit"):
            if not isinstance(getattr(self, name), str):
                raise IdentificationTypeError(f"{name} must be a str, got {type(getattr(self, name)).__name__}")
        u.setflags(write=False)
        y.setflags(write=False)
        object.__setattr__(self, "u", u)
        object.__setattr__(self, "y", y)
        object.__setattr__(self, "Ts", Ts)
        object.__setattr__(self, "_n", int(u.size))

    def __len__(self) -> int:
        return self._n

    @property
    def n(self) -> int:
        """Number of samples."""
        return self._n

    @property
    def t(self) -> np.ndarray:
        """Sample times ``t·Ts`` in seconds."""
        return np.arange(self._n) * self.Ts

    def detrend(
        self, u_offset: float | None = None, y_offset: float | None = None
    ) -> tuple["IOData", tuple[float, float]]:
        """Remove constant offsets (operating point) from input and output.

        Parameters
        ----------
        u_offset, y_offset : float or None, optional
            Offsets to subtract; ``None`` uses the mean of the signal. On the bench the
            natural input offset is the neutral command 5 V.

        Returns
        -------
        (IOData, (float, float))
            The detrended record and the offsets ``(u_offset, y_offset)`` removed, so that
            ``u = detrended.u + u_offset``.
        """
        uo = float(np.mean(self.u)) if u_offset is None else check_real("u_offset", u_offset)
        yo = float(np.mean(self.y)) if y_offset is None else check_real("y_offset", y_offset)
        return replace(self, u=self.u - uo, y=self.y - yo), (uo, yo)

    def split(self, fraction: float = 0.5) -> tuple["IOData", "IOData"]:
        """Split into a first part of ``round(fraction·n)`` samples and the rest.

        Parameters
        ----------
        fraction : float
            In (0, 1); both parts must keep at least 2 samples.
        """
        fraction = check_fraction("fraction", fraction)
        k = int(round(fraction * self._n))
        if k < 2 or self._n - k < 2:
            raise IdentificationValueError(
                f"fraction={fraction} leaves fewer than 2 samples in one part of {self._n} samples"
            )
        return self[:k], self[k:]

    def __getitem__(self, index: slice) -> "IOData":
        if not isinstance(index, slice):
            raise IdentificationTypeError(f"IOData can only be sliced with a slice, got {type(index).__name__}")
        return replace(self, u=self.u[index], y=self.y[index])

    def metadata(self) -> dict[str, Any]:
        """Metadata stored alongside the samples by :meth:`save`."""
        return {
            "format": _FORMAT,
            "Ts": self.Ts,
            "description": self.description,
            "u_unit": self.u_unit,
            "y_unit": self.y_unit,
            "n": self._n,
        }

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write an NPZ file with arrays ``u``, ``y`` and a JSON ``metadata`` string
        (``Ts``, units, description).

        Parameters
        ----------
        path : str or os.PathLike
            Destination file; an existing file is overwritten. As with
            :func:`numpy.savez`, ``.npz`` is appended to a name without it.
        """
        np.savez(path, u=self.u, y=self.y, metadata=np.array(json.dumps(self.metadata())))

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> "IOData":
        """Read a file written by :meth:`save`.

        Parameters
        ----------
        path : str or os.PathLike
            NPZ file holding the arrays ``u``, ``y`` and the ``metadata`` of this format
            (read without unpickling).

        Returns
        -------
        IOData
            The record, validated as by the constructor.

        Raises
        ------
        IdentificationValueError
            The file lacks ``u``, ``y`` or ``metadata``, or has another format tag.
        """
        with np.load(path, allow_pickle=False) as f:
            if not {"u", "y", "metadata"} <= set(f.files):
                raise IdentificationValueError(f"path {os.fspath(path)!r} is not an IOData NPZ file")
            meta = json.loads(str(f["metadata"]))
            if meta.get("format") != _FORMAT:
                raise IdentificationValueError(
                    f"path {os.fspath(path)!r} has format {meta.get('format')!r}, expected {_FORMAT!r}"
                )
            return cls(
                u=f["u"],
                y=f["y"],
                Ts=float(meta["Ts"]),
                description=str(meta.get("description", "")),
                u_unit=str(meta.get("u_unit", "V")),
                y_unit=str(meta.get("y_unit", "mm")),
            )
