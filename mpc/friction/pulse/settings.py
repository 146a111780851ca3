"""Settings of the pulse stage: one frozen, validated dataclass; :meth:`PulsePositioner.new_state`
resolves the policy the controller's slew limit calls for and builds the run-time state."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from ..._validation import check_nonneg, check_positive, check_positive_int, check_real
from ...errors import MPCTypeError, MPCValueError
from .constants import BRAKE_SAMPLES, REST_MM, SLEW_JUMP0, SLEW_SLOPE0
from .policies import FreePolicy
from .state import PulseState

__all__ = ["PulsePositioner"]


@dataclass(frozen=True)
class PulsePositioner:
    """Settings of the pulse stage (docs/pulse.md); given to :class:`mpc.StickSlipCompensation`
    as ``pulse=``.

    Parameters
    ----------
    capture : float, optional
        Take over when the piston rests within this distance of the setpoint (mm, ``> 0``);
        hand back to the controller beyond ``1.5·capture`` or on a new setpoint. Default 3.
    tolerance : float or None, optional
        Stop pulsing within this error (mm, ``> 0``); None (default) uses the
        compensation's ``hold``.
    preload : float, optional
        Command offset before a pulse as a fraction of the band's half-width (``0 <= preload
        < 1``). Default 0.9.
    brake : float, optional
        Counter-command after a pulse as a fraction of the band's half-width (``0 <= brake
        < 1``: inside the band, it cannot start a slip the other way). Default 0.7.
    width : int, optional
        Samples of the pulse (``>= 1``). Default 1.
    rest : int, optional
        Samples at rest before the next cycle (``>= 1``). Default 6.
    preload_samples : int, optional
        Samples at the preload before the pulse (``>= 1``). Default 6.
    threshold0 : float, optional
        Initial excess over the band's edge at which a pulse breaks away (V, ``>= 0``).
        Default 0.1.
    slope0 : float, optional
        Initial slope of the map (mm per V of excess, ``> 0``). Default 3.
    jump0 : float, optional
        The jump at the threshold in the map (mm, ``>= 0``). Default 0.05.
    max_excess : float, optional
        Largest excess a pulse uses (V, ``> 0``). Default 1.0.
    step_up : float, optional
        Raise of the threshold after a pulse that did not break away (V, ``> 0``), doubled
        per failure in a row. Default 0.02.
    k_min, k_max : float, optional
        Bounds of the slope (mm/V, ``0 < k_min < k_max``). Defaults 0.3 and 30.
    max_pulses : int, optional
        Pulses per setpoint at most (``>= 1``); then the stage holds. Default 20.
    margin : float, optional
        The stopping rule (:meth:`SlewLimitedPolicy.worth_firing
        <mpc.friction.pulse.slew_limited.SlewLimitedPolicy.worth_firing>`): a pulse fires only when
        its expected landing error is below the current error by at least this (mm, ``>= 0``).
        Default 0.01.
    max_worse : int, optional
        Under the stopping rule, hold for good after this many breakaways per setpoint that
        ended farther from it than they started (unplanned; ``>= 1``). Default 2.
    stop_rule : bool or None, optional
        Use the stopping rule (the :class:`~mpc.friction.pulse.slew_limited.SlewLimitedPolicy`);
        None (default) uses it only under a tight slew limit (:meth:`tight`), with the priors
        :data:`~mpc.friction.pulse.constants.SLEW_JUMP0` and
        :data:`~mpc.friction.pulse.constants.SLEW_SLOPE0` in place of ``jump0`` and ``slope0``
        unless those were changed.
    cross_precision : float, optional
        A crossing on purpose fires only when the error exceeds this multiple of the landing
        precision the stage has shown (``>= 0``; 0 turns the check off); when it does not, the
        stopping rule judges a direct pulse instead, and without the stopping rule the stage
        holds. Default 0.7 (docs/pulse.md measures other values).
    policy : type or None, optional
        A policy class (a subclass of :class:`~mpc.friction.pulse.policies.FreePolicy`) to use
        instead of the one ``stop_rule`` selects, e.g. to measure a rule turned off; the
        priors still follow the slew limit. None (default): selected.
    """

    capture: float = 3.0
    tolerance: float | None = None
    preload: float = 0.9
    brake: float = 0.7
    width: int = 1
    rest: int = 6
    preload_samples: int = 6
    threshold0: float = 0.1
    slope0: float = 3.0
    jump0: float = 0.05
    max_excess: float = 1.0
    step_up: float = 0.02
    k_min: float = 0.3
    k_max: float = 30.0
    max_pulses: int = 20
    margin: float = 0.01
    max_worse: int = 2
    stop_rule: bool | None = None
    cross_precision: float = 0.7
    policy: type[FreePolicy] | None = None

    def __post_init__(self) -> None:
        for name in ("capture", "slope0", "max_excess", "step_up", "k_min", "k_max"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        if self.tolerance is not None:
            object.__setattr__(self, "tolerance", check_positive("tolerance", self.tolerance, unit="mm"))
        for name in ("preload", "brake"):
            v = check_real(name, getattr(self, name))
            if not 0.0 <= v < 1.0:
                raise MPCValueError(f"{name} must be in [0, 1) (a fraction of the band's half-width), got {v}")
            object.__setattr__(self, name, v)
        for name in ("threshold0", "jump0", "margin", "cross_precision"):
            object.__setattr__(self, name, check_nonneg(name, getattr(self, name)))
        for name in ("width", "rest", "preload_samples", "max_pulses", "max_worse"):
            object.__setattr__(self, name, check_positive_int(name, getattr(self, name)))
        if self.stop_rule is not None and not isinstance(self.stop_rule, bool):
            raise MPCTypeError(f"stop_rule must be a bool or None, got {type(self.stop_rule).__name__}")
        if self.policy is not None and not (isinstance(self.policy, type) and issubclass(self.policy, FreePolicy)):
            raise MPCTypeError(f"policy must be None or a subclass of FreePolicy, got {self.policy!r}")
        if not self.k_min < self.k_max:
            raise MPCValueError(f"k_min must be < k_max, got {self.k_min} and {self.k_max}")
        if not self.k_min <= self.slope0 <= self.k_max:
            raise MPCValueError(f"slope0 must lie in [k_min, k_max] = [{self.k_min}, {self.k_max}], got {self.slope0}")
        if self.threshold0 > self.max_excess:
            raise MPCValueError(f"threshold0 must be <= max_excess = {self.max_excess} V, got {self.threshold0}")

    def tight(self, du: float, w: float) -> bool:
        """Whether the slew limit ``du`` (V per sample) is tight for a band of half-width
        ``w`` (V): the brake from the band's edge to ``−brake·w`` takes more than
        :data:`~mpc.friction.pulse.constants.BRAKE_SAMPLES` samples, so the smallest jump is
        several times larger than without the limit (docs/pulse.md).

        Parameters
        ----------
        du : float
            The smaller of the slew limits' magnitudes (V per sample; ``inf`` for none).
        w : float
            The band's half-width (V).
        """
        return (1.0 + self.brake) * w > BRAKE_SAMPLES * du

    def resolved(self, du: float = math.inf, w: float = 0.0) -> "PulsePositioner":
        """These settings with ``stop_rule`` decided by the slew limit (:meth:`tight`) and, under
        a tight one, the slew priors in place of the default ``jump0`` and ``slope0``.

        Parameters
        ----------
        du : float, optional
            The smaller magnitude of the slew limits (V per sample). Default none.
        w : float, optional
            The band's half-width (V). Default 0.
        """
        if self.stop_rule is not None:
            return self
        if not self.tight(du, w):
            return replace(self, stop_rule=False)
        changed = {}
        if self.jump0 == PulsePositioner.jump0:
            changed["jump0"] = SLEW_JUMP0
        if self.slope0 == PulsePositioner.slope0:
            changed["slope0"] = min(max(SLEW_SLOPE0, self.k_min), self.k_max)
        return replace(self, stop_rule=True, **changed)

    def new_state(self, tolerance: float, y_min: float = -math.inf, y_max: float = math.inf,
                  du: float = math.inf, w: float = 0.0, rest_mm: float = REST_MM) -> PulseState:
        """A fresh run-time state (learnt maps at their initial values).

        Parameters
        ----------
        tolerance : float
            The tolerance to use when ``tolerance`` is None here (the hold band, mm).
        y_min, y_max : float, optional
            Stroke limits a pulse must not cross (mm). Default unbounded.
        du : float, optional
            The smaller magnitude of the controller's slew limits (V per sample). Default none.
        w : float, optional
            The band's half-width (V), for :meth:`tight`. Default 0.
        rest_mm : float, optional
            A pulse whose displacement exceeds this broke away (mm; the compensation's
            ``rest_mm``). Default :data:`~mpc.friction.pulse.constants.REST_MM`.
        """
        tol = self.tolerance if self.tolerance is not None else tolerance
        return PulseState(self.resolved(du, w), tol, y_min, y_max, du, rest_mm)
