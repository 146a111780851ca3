"""Alias of :mod:`identification.step_response`: the step-response model type belongs with the
models (identification), and ``from mpc.step_response import StepResponse`` keeps working.

:func:`delayed` is the step response of a move that acts ``D`` into its sample (the actuation
offset of :mod:`mpc.loop.actuation` and of the UDP bench)."""

import numpy as np

from identification.step_response import StepResponse

from ._validation import check_real
from .errors import MPCValueError

__all__ = ["StepResponse", "delayed"]


def delayed(model: StepResponse, offset: float) -> StepResponse:
    """The step response of a move applied ``offset`` seconds into its sample.

    The output at sample ``i`` after a step at ``D = offset`` is the continuous step response
    at ``i·Ts − D``; between the samples it is interpolated linearly (paper eq 11 at the
    shifted instants): ``g_D[i] = (1 − D/Ts)·g[i] + (D/Ts)·g[i−1]`` with ``g[0] = 0``. The
    integrating flag is kept (the ramp's slope is that of ``g_D``'s last two coefficients).

    Parameters
    ----------
    model : StepResponse
        A SISO step response (eq 11).
    offset : float
        The actuation offset ``D`` (s), in ``[0, Ts)``.

    Returns
    -------
    StepResponse
        The delayed model; ``model`` itself when ``offset`` is 0.

    Raises
    ------
    MPCValueError
        ``offset`` outside ``[0, Ts)`` or a multivariable model.
    """
    D = check_real("offset", offset)
    if not 0.0 <= D < model.Ts:
        raise MPCValueError(f"offset must be in [0, Ts) = [0, {model.Ts:g}) s, got {offset!r}")
    if model.multivariable:
        raise MPCValueError("delayed takes a SISO step response")
    if D == 0.0:
        return model
    a = D / model.Ts
    g = np.asarray(model.g, dtype=float)
    return StepResponse((1.0 - a) * g + a * np.concatenate(([0.0], g[:-1])), Ts=model.Ts,
                        integrating=model.integrating)
