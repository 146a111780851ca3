"""The actuation offset of the in-process loop: a command that acts ``D`` into its sample
(logical execution time), as the UDP bench applies it with ``actuation_offset = D``
(:mod:`link.udp.session`).

With an offset ``D`` the command ``u_k`` computed from measurement ``y_k`` acts from
``t_k + D`` to ``t_{k+1} + D``: sample ``k`` holds ``u_{k-1}`` for ``D`` and ``u_k`` for
``Ts - D`` (two plant steps, the bench's own split). A controller whose model knows the
offset (:func:`mpc.step_response.delayed`) predicts it.
"""

from __future__ import annotations

import inspect
from typing import Any, Callable

from link.udp.protocol import check_actuation_offset

from ..errors import MPCTypeError, MPCValueError

__all__ = ["check_offset", "offset_stepper"]


def check_offset(offset: object, Ts: float) -> float:
    """Return the actuation offset (s), 0 or in ``(0.1 ms, Ts − 0.1 ms]``, or raise
    :class:`~mpc.errors.MPCValueError` naming it.

    Parameters
    ----------
    offset : object
        The actuation offset ``D`` (s).
    Ts : float
        Sampling period (s).
    """
    return check_actuation_offset(offset, Ts, MPCValueError)


def offset_stepper(plant: Any, Ts: float, offset: float, u_init: float) -> Callable[[float], Any]:
    """``u ↦ y`` for one sample whose command acts ``offset`` into it (module docstring).

    Parameters
    ----------
    plant : object
        A plant whose ``step(u, dt)`` takes the duration (the simulator,
        :class:`plant.PneumaticCylinder`).
    Ts : float
        Sampling period (s).
    offset : float
        The actuation offset ``D`` (s), in ``(0.1 ms, Ts − 0.1 ms]``.
    u_init : float
        The command in force before the first one (V).

    Raises
    ------
    MPCTypeError
        The plant's ``step`` takes no duration.
    """
    step = getattr(plant, "step", None)
    try:
        takes_duration = callable(step) and len(inspect.signature(step).parameters) >= 2
    except (TypeError, ValueError):
        takes_duration = False
    if not takes_duration:
        raise MPCTypeError(f"an actuation offset needs a plant whose step(u, dt) takes the duration, "
                           f"got {type(plant).__name__}")
    held = [float(u_init)]
    rest = Ts - offset

    def advance(u: float) -> Any:
        plant.step(held[0], offset)
        held[0] = u
        return plant.step(u, rest)

    return advance
