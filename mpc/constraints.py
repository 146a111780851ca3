"""Hard and soft limits of the controllers: voltage, slew and stroke.

The command limits ``u_min <= u <= u_max`` and the slew limits ``du_min <= Δu <= du_max`` are
**hard**: no controller returns a move that breaks them. The stroke limits
``y_min <= ŷ <= y_max`` apply to the predicted output over the prediction horizon and are
**softened** by default, lexicographically: met exactly whenever some admissible plan meets
them, violated as little as possible otherwise (:mod:`mpc.qp.min_violation`).

A multi-axis controller takes one limit per axis: any of the six limits may be a sequence
(``Constraints(u_min=[0, 0], u_max=[10, 10], ...)``), stored as a tuple, a scalar standing for
every axis; :meth:`Constraints.axis` gives the scalar limits of one axis. Limits that tie the
inputs together (the total valve opening one supply can feed) are :class:`JointLimits`, hard
like the voltage limits, at every sample of the control horizon.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, replace
from typing import Sequence, Union

import numpy as np
from numpy.typing import ArrayLike

from ._validation import check_real
from .errors import MPCTypeError, MPCValueError

__all__ = ["Constraints", "BENCH_CONSTRAINTS", "NEUTRAL_COMMAND", "JointLimits", "clip_moves", "command_limits",
           "initial_command", "supply_limit"]

Limit = Union[float, tuple[float, ...]]
"""One limit: a number (every axis) or one number per axis."""

_AXIS_FIELDS = ("u_min", "u_max", "du_max", "du_min", "y_min", "y_max")


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Hard linear limits on the commands of several axes: ``lower <= A u <= upper`` at every
    sample of the control horizon (``u`` the vector of commands, V).

    Parameters
    ----------
    A : array_like, shape (k, nu)
        One row per limit, finite, no zero row.
    lower, upper : array_like, shape (k,)
        Bounds (V), ``lower < upper`` row by row; ``±inf`` for an absent side.
    """

    A: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        A = np.array(self.A, dtype=float, ndmin=2)
        if A.ndim != 2 or A.shape[0] == 0 or not np.all(np.isfinite(A)) or np.any(~A.any(axis=1)):
            raise MPCValueError(f"JointLimits.A must be a finite (k, nu) array without zero rows, got {self.A!r}")
        k = A.shape[0]
        bounds = []
        for name in ("lower", "upper"):
            b = np.broadcast_to(np.asarray(getattr(self, name), dtype=float), (k,)).copy()
            if np.any(np.isnan(b)):
                raise MPCValueError(f"JointLimits.{name} must not hold NaN, got {b}")
            bounds.append(b)
        lo, up = bounds
        if not np.all(lo < up) or np.any(lo == math.inf) or np.any(up == -math.inf):
            raise MPCValueError(f"JointLimits needs lower < upper on every row (finite or the outer inf), got {lo} and {up}")
        for name, arr in (("A", A), ("lower", lo), ("upper", up)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def nu(self) -> int:
        """Number of inputs the rows act on."""
        return int(self.A.shape[1])

    def violation(self, u: ArrayLike) -> float:
        """Largest excess of ``A u`` over its bounds (V), 0 when within.

        Parameters
        ----------
        u : array_like, shape (nu,) or (n, nu)
            Commands (V).
        """
        Au = np.asarray(u, dtype=float) @ self.A.T
        return float(max(np.max(self.lower - Au), np.max(Au - self.upper), 0.0))


def supply_limit(total_opening: float, nu: int = 2, neutral: float = 5.0) -> JointLimits:
    """The total valve opening one supply can feed, ``Σ_j |u_j − neutral| <= total_opening``.

    The absolute values make it an L1 ball, which is exactly the ``2**nu`` linear rows
    ``±(u_1 − neutral) ± … ± (u_nu − neutral) <= total_opening``.

    Parameters
    ----------
    total_opening : float
        Largest sum of the axes' offsets from neutral (V), ``> 0``.
    nu : int, optional
        Number of axes, 1..6. Default 2.
    neutral : float, optional
        The command of a closed valve pair (V). Default 5.0 (the bench).
    """
    total = check_real("total_opening", total_opening)
    if total <= 0.0:
        raise MPCValueError(f"total_opening must be > 0 V, got {total}")
    if isinstance(nu, bool) or not isinstance(nu, (int, np.integer)) or not 1 <= nu <= 6:
        raise MPCValueError(f"nu must be an int in [1, 6], got {nu!r}")
    neutral = check_real("neutral", neutral)
    signs = np.array(np.meshgrid(*([[1.0, -1.0]] * int(nu)), indexing="ij")).reshape(int(nu), -1).T
    return JointLimits(A=signs, lower=np.full(len(signs), -math.inf), upper=total + signs.sum(axis=1) * neutral)


def _slacks(slack_l1: object, slack_l2: object) -> tuple[float, float]:
    """The kept-for-compatibility slack weights, checked; a value other than the default
    warns (``DeprecationWarning``, pointing at the caller of :class:`Constraints`)."""
    l1 = check_real("slack_l1", slack_l1)
    if l1 <= 0.0:
        raise MPCValueError(f"slack_l1 must be > 0, got {l1}")
    l2 = check_real("slack_l2", slack_l2)
    if l2 < 0.0:
        raise MPCValueError(f"slack_l2 must be >= 0, got {l2}")
    if l1 != 1e4 or l2 != 1.0:
        warnings.warn("Constraints: slack_l1 and slack_l2 have no effect; the stroke limits are softened "
                      "lexicographically (mpc.qp.min_violation)", DeprecationWarning, stacklevel=5)
    return l1, l2


def _limit(name: str, value: object) -> Limit:
    """A limit as a float, or a tuple of floats for a per-axis sequence (each checked)."""
    if isinstance(value, (str, bytes)):
        raise MPCTypeError(f"{name} must be a real number or a sequence of them, got {value!r}")
    if isinstance(value, (Sequence, np.ndarray)):
        vals = tuple(check_real(f"{name}[{i}]", v, allow_inf=True) for i, v in enumerate(np.asarray(value).ravel()))
        if not vals:
            raise MPCValueError(f"{name} must hold one limit per axis, got an empty sequence")
        return vals
    return check_real(name, value, allow_inf=True)


@dataclass(frozen=True)
class Constraints:
    """Limits of a constrained controller (units at the controller boundary: V and mm).

    Each of the six limits is a number, or a sequence with one number per axis (a
    multi-axis controller; stored as a tuple; the sequences must agree in length, a number
    stands for every axis, and each axis is checked as below, its index in the message).

    Parameters
    ----------
    u_min, u_max : float or sequence of float, optional
        Command limits in V, ``u_min < u_max``; ``±inf`` for absent. Default unbounded.
    du_max : float or sequence of float, optional
        Largest increase of the command per sample in V, ``> 0``; ``inf`` for absent.
    du_min : float, sequence of float or None, optional
        Largest decrease per sample (a negative number); ``None`` means ``-du_max``.
    y_min, y_max : float or sequence of float, optional
        Stroke limits on the predicted output in mm, ``y_min < y_max``; ``±inf`` for absent.
    soft_output : bool, optional
        Soften the stroke limits (default True): the plan is the hard-constrained one
        whenever that exists, and the minimum-violation plan otherwise. With False the
        same minimum-violation plan is used when the limits cannot be met, but each such
        step is counted and logged as a fallback with cause ``infeasible``.
    slack_l1 : float, optional
        Kept so that existing code still constructs: the lexicographic softening needs no
        penalty weight (none could be large enough for every horizon and reference).
        ``> 0``; a value other than the default 1e4 warns (``DeprecationWarning``).
    slack_l2 : float, optional
        Likewise kept, ``>= 0``; a value other than the default 1.0 warns.
    joint : JointLimits or None, optional
        Hard linear limits tying the axes' commands together (e.g. :func:`supply_limit`);
        its number of columns is the number of axes. Default None.
    """

    u_min: Limit = -math.inf
    u_max: Limit = math.inf
    du_max: Limit = math.inf
    du_min: Limit | None = None
    y_min: Limit = -math.inf
    y_max: Limit = math.inf
    soft_output: bool = True
    slack_l1: float = 1e4
    slack_l2: float = 1.0
    joint: JointLimits | None = None

    def __post_init__(self) -> None:
        if self.joint is not None and not isinstance(self.joint, JointLimits):
            raise MPCTypeError(f"joint must be a JointLimits or None, got {type(self.joint).__name__}")
        given = {f: getattr(self, f) for f in _AXIS_FIELDS if getattr(self, f) is not None}
        limits = {f: _limit(f, v) for f, v in given.items()}
        sizes = {len(v) for v in limits.values() if isinstance(v, tuple)}
        if self.joint is not None:
            sizes.add(self.joint.nu)
        if len(sizes) > 1:
            raise MPCValueError(f"per-axis limits (and joint's columns) must agree on the number of axes, got {sorted(sizes)}")
        if sizes:
            self._check_axes(limits, sizes.pop())
        else:
            self._check_scalars()

    def _check_axes(self, limits: dict[str, Limit], n: int) -> None:
        """Check each axis's limits as a scalar :class:`Constraints` would (named by axis) and
        store every per-axis limit as a tuple of ``n``."""
        full = {f: (v if isinstance(v, tuple) else (v,) * n) for f, v in limits.items()}
        per_axis = []
        for i in range(n):
            try:
                per_axis.append(Constraints(**{f: v[i] for f, v in full.items()}, soft_output=self.soft_output))
            except MPCValueError as exc:
                raise MPCValueError(f"axis {i}: {exc}") from None
        slack_l1, slack_l2 = _slacks(self.slack_l1, self.slack_l2)
        for f in _AXIS_FIELDS:
            object.__setattr__(self, f, tuple(getattr(a, f) for a in per_axis))
        object.__setattr__(self, "slack_l1", slack_l1)
        object.__setattr__(self, "slack_l2", slack_l2)
        object.__setattr__(self, "_per_axis", tuple(per_axis))

    def _check_scalars(self) -> None:
        """The checks of one axis's limits (every limit a number)."""
        u_min = check_real("u_min", self.u_min, allow_inf=True)
        u_max = check_real("u_max", self.u_max, allow_inf=True)
        if not u_min < u_max:
            raise MPCValueError(f"u_min must be < u_max, got u_min={u_min}, u_max={u_max}")
        if u_min == math.inf or u_max == -math.inf:
            raise MPCValueError("u_min may not be +inf and u_max may not be -inf")
        du_max = check_real("du_max", self.du_max, allow_inf=True)
        if not du_max > 0.0:
            raise MPCValueError(f"du_max must be > 0 (V per sample) or inf, got {du_max}")
        du_min = -du_max if self.du_min is None else check_real("du_min", self.du_min, allow_inf=True)
        if not du_min < 0.0:
            raise MPCValueError(f"du_min must be < 0 (V per sample) or -inf, got {du_min}")
        y_min = check_real("y_min", self.y_min, allow_inf=True)
        y_max = check_real("y_max", self.y_max, allow_inf=True)
        if not y_min < y_max:
            raise MPCValueError(f"y_min must be < y_max, got y_min={y_min}, y_max={y_max}")
        if y_min == math.inf or y_max == -math.inf:
            raise MPCValueError("y_min may not be +inf and y_max may not be -inf")
        if not isinstance(self.soft_output, bool):
            raise MPCValueError(f"soft_output must be a bool, got {self.soft_output!r}")
        slack_l1, slack_l2 = _slacks(self.slack_l1, self.slack_l2)
        for name, value in (
            ("u_min", u_min), ("u_max", u_max), ("du_max", du_max), ("du_min", du_min),
            ("y_min", y_min), ("y_max", y_max), ("slack_l1", slack_l1), ("slack_l2", slack_l2),
        ):
            object.__setattr__(self, name, value)

    @property
    def n_axes(self) -> int | None:
        """Number of axes of per-axis limits, None for scalar limits (any number of axes)."""
        return len(self.u_min) if isinstance(self.u_min, tuple) else None

    def axis(self, i: int) -> "Constraints":
        """The scalar limits of axis ``i`` (the joint limits left out); scalar limits are
        every axis's.

        Parameters
        ----------
        i : int
            Axis index, ``0 <= i < n_axes``.
        """
        n = self.n_axes
        if n is None:
            return replace(self, joint=None) if self.joint is not None else self
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < n:
            raise MPCValueError(f"axis must be an int in [0, {n}), got {i!r}")
        return self._per_axis[i]

    def vector(self, name: str, n: int) -> np.ndarray:
        """One of the six per-axis limits as a length-``n`` array (a scalar broadcast).

        Parameters
        ----------
        name : {"u_min", "u_max", "du_min", "du_max", "y_min", "y_max"}
            The limit.
        n : int
            Number of axes; must equal :attr:`n_axes` when that is set.
        """
        if name not in _AXIS_FIELDS:
            raise MPCValueError(f"name must be one of {_AXIS_FIELDS}, got {name!r}")
        if self.n_axes is not None and self.n_axes != n:
            raise MPCValueError(f"these limits are for {self.n_axes} axes, asked for {n}")
        return np.broadcast_to(np.asarray(getattr(self, name), dtype=float), (n,)).copy()

    @property
    def has_u_limits(self) -> bool:
        """Whether any command limit is finite."""
        return _any_finite(self.u_min, self.u_max)

    @property
    def has_du_limits(self) -> bool:
        """Whether any slew limit is finite."""
        return _any_finite(self.du_min, self.du_max)

    @property
    def has_y_limits(self) -> bool:
        """Whether any stroke limit is finite."""
        return _any_finite(self.y_min, self.y_max)

    def clip_move(self, du: float, u_prev: float) -> float:
        """Project a move onto the hard limits: slew first, then the command range.

        Parameters
        ----------
        du : float
            Proposed increment in V.
        u_prev : float
            Command applied at the previous sample in V.

        Returns
        -------
        float
            The increment closest to ``du`` with ``du_min <= Δu <= du_max`` and
            ``u_min <= u_prev + Δu <= u_max`` where both can hold; if ``u_prev`` is itself
            outside the command range the command limits win.
        """
        d = min(max(float(du), self.du_min), self.du_max)
        u = min(max(u_prev + d, self.u_min), self.u_max)
        return u - u_prev


def _any_finite(*limits: Limit) -> bool:
    """Whether any of the limits (numbers or per-axis tuples) is finite."""
    return any(math.isfinite(v) for lim in limits for v in (lim if isinstance(lim, tuple) else (lim,)))


def clip_moves(constraints: Constraints, du: ArrayLike, u_prev: ArrayLike) -> np.ndarray:
    """Project one move of several axes onto the hard limits: each axis by
    :meth:`Constraints.clip_move` (slew, then the command range), then, if the joint limits
    are broken, the move shortened towards ``u_prev`` just enough to meet them.

    Parameters
    ----------
    constraints : Constraints
        The limits (per axis or scalar, and the joint ones).
    du : array_like, shape (nu,)
        Proposed increments (V); a non-finite one counts as 0.
    u_prev : array_like, shape (nu,)
        Commands applied at the previous sample (V), within the joint limits.

    Returns
    -------
    numpy.ndarray, shape (nu,)
        The increments. Shortening keeps the per-axis limits (both ``u_prev`` and the
        clipped move lie in the boxes, which are convex) and meets the joint rows exactly
        when ``u_prev`` does.
    """
    up = np.asarray(u_prev, dtype=float)
    d = np.where(np.isfinite(du), np.asarray(du, dtype=float), 0.0)
    out = np.array([constraints.axis(j).clip_move(float(d[j]), float(up[j])) for j in range(up.size)])
    jl = constraints.joint
    if jl is None:
        return out
    Ad, Au = jl.A @ out, jl.A @ up
    with np.errstate(divide="ignore", invalid="ignore"):
        room = np.where(Ad > 0.0, (jl.upper - Au) / Ad, np.where(Ad < 0.0, (jl.lower - Au) / Ad, np.inf))
    alpha = float(np.clip(np.min(room), 0.0, 1.0))
    return out * alpha


BENCH_CONSTRAINTS = Constraints(u_min=0.0, u_max=10.0, du_max=0.5, y_min=0.0, y_max=500.0)
"""The default bench's limits: DAQ range 0-10 V, 0.5 V per sample slew, 0-500 mm stroke."""

#: The command (V) that leaves both valves half open, u₁ = u₂ = 5 V (design.md): every
#: controller's default ``u0`` (:func:`initial_command`).
NEUTRAL_COMMAND = 5.0


def command_limits(constraints: Constraints | None, u_min: float | None = None, u_max: float | None = None, *,
                   default: tuple[float, float] = (-math.inf, math.inf)) -> Constraints:
    """One :class:`Constraints` from a controller's ``constraints=`` and its ``u_min``/``u_max``
    shorthand.

    Parameters
    ----------
    constraints : Constraints or None
        The limits, whole.
    u_min, u_max : float or None, optional
        The documented shorthand for the voltage limits; with ``constraints`` they must be
        left None or equal its limits.
    default : (float, float), optional
        The voltage limits when neither is given (unbounded unless the controller has a
        range of its own: PD's 0-10 V).

    Raises
    ------
    MPCTypeError
        ``constraints`` is not a Constraints or None.
    MPCValueError
        The shorthand disagrees with ``constraints``, or bad limits.
    """
    if constraints is None:
        lo = default[0] if u_min is None else u_min
        hi = default[1] if u_max is None else u_max
        return Constraints(u_min=lo, u_max=hi)
    if not isinstance(constraints, Constraints):
        raise MPCTypeError(f"constraints must be a Constraints or None, got {type(constraints).__name__}")
    for name, given, own in (("u_min", u_min, constraints.u_min), ("u_max", u_max, constraints.u_max)):
        if given is not None and check_real(name, given, allow_inf=True) != own:
            raise MPCValueError(f"{name} = {given} disagrees with constraints.{name} = {own}: give the limits "
                                "once (constraints=, or the u_min/u_max shorthand)")
    return constraints


def initial_command(u0: float | None, constraints: Constraints) -> float:
    """The command before the first step: ``u0``, or by default :data:`NEUTRAL_COMMAND` when
    the voltage range holds it and the range's midpoint otherwise (the one default of every
    controller).

    Raises
    ------
    MPCValueError
        ``u0`` not finite or outside the voltage range.
    """
    lo, hi = constraints.u_min, constraints.u_max
    if u0 is None:
        return NEUTRAL_COMMAND if lo <= NEUTRAL_COMMAND <= hi else 0.5 * (lo + hi)
    u = check_real("u0", u0)
    if not lo <= u <= hi:
        raise MPCValueError(f"u0 must lie in [u_min, u_max] = [{lo}, {hi}], got {u}")
    return u
