"""Hard and soft limits of the controllers: voltage, slew and stroke.

The command limits ``u_min <= u <= u_max`` and the slew limits ``du_min <= Δu <= du_max`` are
**hard**: no controller returns a move that breaks them. The stroke limits
``y_min <= ŷ <= y_max`` apply to the predicted output over the prediction horizon and are
**softened** by default, lexicographically: met exactly whenever some admissible plan meets
them, violated as little as possible otherwise (:mod:`mpc.qp.min_violation`).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

from ._validation import check_real
from .errors import MPCTypeError, MPCValueError

__all__ = ["Constraints", "BENCH_CONSTRAINTS", "NEUTRAL_COMMAND", "command_limits", "initial_command"]


@dataclass(frozen=True)
class Constraints:
    """Limits of a constrained controller (units at the controller boundary: V and mm).

    Parameters
    ----------
    u_min, u_max : float, optional
        Command limits in V, ``u_min < u_max``; ``±inf`` for absent. Default unbounded.
    du_max : float, optional
        Largest increase of the command per sample in V, ``> 0``; ``inf`` for absent.
    du_min : float or None, optional
        Largest decrease per sample (a negative number); ``None`` means ``-du_max``.
    y_min, y_max : float, optional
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
    """

    u_min: float = -math.inf
    u_max: float = math.inf
    du_max: float = math.inf
    du_min: float | None = None
    y_min: float = -math.inf
    y_max: float = math.inf
    soft_output: bool = True
    slack_l1: float = 1e4
    slack_l2: float = 1.0

    def __post_init__(self) -> None:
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
        slack_l1 = check_real("slack_l1", self.slack_l1)
        if slack_l1 <= 0.0:
            raise MPCValueError(f"slack_l1 must be > 0, got {slack_l1}")
        slack_l2 = check_real("slack_l2", self.slack_l2)
        if slack_l2 < 0.0:
            raise MPCValueError(f"slack_l2 must be >= 0, got {slack_l2}")
        if slack_l1 != 1e4 or slack_l2 != 1.0:
            warnings.warn("Constraints: slack_l1 and slack_l2 have no effect; the stroke limits are softened "
                          "lexicographically (mpc.qp.min_violation)", DeprecationWarning, stacklevel=3)
        for name, value in (
            ("u_min", u_min), ("u_max", u_max), ("du_max", du_max), ("du_min", du_min),
            ("y_min", y_min), ("y_max", y_max), ("slack_l1", slack_l1), ("slack_l2", slack_l2),
        ):
            object.__setattr__(self, name, value)

    @property
    def has_u_limits(self) -> bool:
        """Whether any command limit is finite."""
        return math.isfinite(self.u_min) or math.isfinite(self.u_max)

    @property
    def has_du_limits(self) -> bool:
        """Whether any slew limit is finite."""
        return math.isfinite(self.du_min) or math.isfinite(self.du_max)

    @property
    def has_y_limits(self) -> bool:
        """Whether any stroke limit is finite."""
        return math.isfinite(self.y_min) or math.isfinite(self.y_max)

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
