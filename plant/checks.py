"""Argument checks shared by every package of the project, the bottom of its dependency graph.

:mod:`plant` imports nothing of the project, so the one implementation of "a real number",
"a real number > 0", "an integer >= 1", ... lives here, and each package binds it to its own
error classes (:class:`plant.PlantValueError`, :class:`identification.IdentificationValueError`,
:class:`mpc.MPCValueError` and their ``TypeError`` twins) with :class:`ArgumentChecks`. The
messages name the argument and what is allowed, as the project's errors must.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Integral, Real

import numpy as np

__all__ = ["ArgumentChecks"]


def _units(unit: str) -> str:
    return f" {unit}" if unit else ""


@dataclass(frozen=True)
class ArgumentChecks:
    """The project's argument checks, raising one package's error classes.

    Parameters
    ----------
    value_error : type
        Subclass of :class:`ValueError` raised for a value out of range (NaN, ``<= 0``...).
    type_error : type
        Subclass of :class:`TypeError` raised for a value of the wrong type.

    Examples
    --------
    >>> class MyValueError(ValueError): ...
    >>> class MyTypeError(TypeError): ...
    >>> checks = ArgumentChecks(MyValueError, MyTypeError)
    >>> checks.positive("Ts", 0.01, unit="s")
    0.01
    """

    value_error: type
    type_error: type

    def __post_init__(self) -> None:
        if not (isinstance(self.value_error, type) and issubclass(self.value_error, ValueError)):
            raise TypeError(f"value_error must be a ValueError subclass, got {self.value_error!r}")
        if not (isinstance(self.type_error, type) and issubclass(self.type_error, TypeError)):
            raise TypeError(f"type_error must be a TypeError subclass, got {self.type_error!r}")

    def real(self, name: str, value: object, *, allow_inf: bool = False) -> float:
        """Return ``value`` as a float, or raise naming ``name``.

        Parameters
        ----------
        name : str
            Argument name used in the error message.
        value : object
            Value to check: a real number (not a bool, not a string), never NaN.
        allow_inf : bool, optional
            Whether ``±inf`` is acceptable. Default False.
        """
        if isinstance(value, bool) or not isinstance(value, Real):
            raise self.type_error(f"{name} must be a real number, got {type(value).__name__}")
        v = float(value)
        if math.isnan(v) or (not allow_inf and math.isinf(v)):
            allowed = "a real number or ±inf" if allow_inf else "a finite real number"
            raise self.value_error(f"{name} must be {allowed}, got {value!r}")
        return v

    def positive(self, name: str, value: object, *, unit: str = "", allow_inf: bool = False) -> float:
        """Return ``value`` as a float ``> 0``, or raise naming ``name``.

        Parameters
        ----------
        name : str
            Argument name used in the error message.
        value : object
            Value to check (see :meth:`real`).
        unit : str, optional
            Unit shown in the message (``"s"``, ``"N"``...). Default none.
        allow_inf : bool, optional
            Whether ``+inf`` is acceptable. Default False.
        """
        v = self.real(name, value, allow_inf=allow_inf)
        if not v > 0.0:
            raise self.value_error(f"{name} must be > 0{_units(unit)}, got {value!r}")
        return v

    def nonneg(self, name: str, value: object, *, unit: str = "") -> float:
        """Return ``value`` as a finite float ``>= 0``, or raise naming ``name``.

        Parameters
        ----------
        name : str
            Argument name used in the error message.
        value : object
            Value to check (see :meth:`real`).
        unit : str, optional
            Unit shown in the message. Default none.
        """
        v = self.real(name, value)
        if v < 0.0:
            raise self.value_error(f"{name} must be >= 0{_units(unit)}, got {value!r}")
        return v

    def integer(self, name: str, value: object, *, minimum: int) -> int:
        """Return ``value`` as an int ``>= minimum`` (Python or numpy integer, not a bool).

        Parameters
        ----------
        name : str
            Argument name used in the error message.
        value : object
            Value to check.
        minimum : int
            Smallest allowed value.
        """
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, Integral):
            raise self.type_error(f"{name} must be an integer >= {minimum}, got {type(value).__name__}")
        if int(value) < minimum:
            raise self.value_error(f"{name} must be an integer >= {minimum}, got {value}")
        return int(value)

    def int_in_range(self, name: str, value: object, low: int, high: int) -> int:
        """Return ``value`` as an int in ``[low, high]``, or raise naming ``name`` and the range.

        Parameters
        ----------
        name : str
            Argument name used in the error message.
        value : object
            Value to check (see :meth:`integer`).
        low, high : int
            The range.
        """
        v = self.integer(name, value, minimum=low)
        if v > high:
            raise self.value_error(f"{name} must be an integer in [{low}, {high}], got {value}")
        return v

    def positive_int(self, name: str, value: object, *, minimum: int = 1) -> int:
        """Return ``value`` as an int ``>= minimum`` (default 1), or raise naming ``name``.

        Parameters
        ----------
        name : str
            Argument name used in the error message.
        value : object
            Value to check.
        minimum : int, optional
            Smallest allowed value. Default 1.
        """
        return self.integer(name, value, minimum=minimum)

    def nonneg_int(self, name: str, value: object) -> int:
        """Return ``value`` as an int ``>= 0`` (orders, delays, seeds), or raise naming ``name``.

        Parameters
        ----------
        name : str
            Argument name used in the error message.
        value : object
            Value to check.
        """
        return self.integer(name, value, minimum=0)

    def fraction(self, name: str, value: object, *, closed_high: bool = False) -> float:
        """Return ``value`` as a float in (0, 1), or (0, 1] with ``closed_high``.

        Parameters
        ----------
        name : str
            Argument name used in the error message.
        value : object
            Value to check (see :meth:`real`).
        closed_high : bool, optional
            Whether 1 itself is allowed. Default False.
        """
        v = self.real(name, value)
        if not (0.0 < v < 1.0 or (closed_high and v == 1.0)):
            rng = "(0, 1]" if closed_high else "(0, 1)"
            raise self.value_error(f"{name} must lie in {rng}, got {value!r}")
        return v

    def signal(self, name: str, value: object, *, min_len: int = 1) -> np.ndarray:
        """Return ``value`` as a finite 1-D float array of at least ``min_len`` samples.

        Parameters
        ----------
        name : str
            Argument name used in the error message.
        value : object
            Array-like of real numbers.
        min_len : int, optional
            Fewest samples allowed. Default 1.
        """
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError):
            raise self.type_error(f"{name} must be a 1-D array of real numbers") from None
        if arr.ndim != 1:
            raise self.value_error(f"{name} must be 1-D, got an array of shape {arr.shape}")
        if arr.size < min_len:
            raise self.value_error(f"{name} must have at least {min_len} samples, got {arr.size}")
        if not np.all(np.isfinite(arr)):
            bad = int(np.flatnonzero(~np.isfinite(arr))[0])
            raise self.value_error(f"{name} must be finite (no NaN or inf); sample {bad} is {arr[bad]}")
        return arr
