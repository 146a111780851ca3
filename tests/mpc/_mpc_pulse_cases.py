"""Short closed-loop cases of the pulse stage whose commands and positions were recorded with
the stage before it became the package :mod:`mpc.friction.pulse` (the module ``mpc/pulse.py`` at
commit aabb6ef): the old behaviour is the answer the package must reproduce bit for bit.

Re-recording is for a deliberate change of behaviour only, from the repository root::

    PYTHONPATH=$PWD python tests/mpc/_mpc_pulse_cases.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from identification import estimate_dead_band
from mpc import DMC, ConstrainedDMC, Constraints, PulsePositioner, StepResponse, StickSlipCompensation
from plant import HEAVY_BENCH, CylinderParams, PneumaticCylinder

TS = 0.01
RECORDING = Path(__file__).with_name("data") / "pulse_old_behaviour.npz"
SLEW = Constraints(u_min=0.0, u_max=10.0, du_max=0.5, y_min=0.0, y_max=500.0)   # the bench's slew limit

#: name -> (policy, bench, start mm, setpoint mm, samples)
CASES = {
    "free, default bench, 120 -> 119.3 mm": ("free", "default", 120.0, 119.3, 250),
    "tight, default bench, 100 -> 101.3 mm": ("tight", "default", 100.0, 101.3, 400),
    "tight, default bench, 380 -> 380.4 mm": ("tight", "default", 380.0, 380.4, 400),
    "tight, heavy bench, 150 -> 150.6 mm": ("tight", "heavy", 150.0, 150.6, 400),
}


def integrating_model(gain: float = 0.5, N: int = 60) -> StepResponse:
    k = np.arange(1, N + 1)
    return StepResponse(gain * (k - (1 - 0.8 ** k) / 0.2 * 0.8), Ts=TS, integrating=True)


def default_band():
    return estimate_dead_band(PneumaticCylinder(), Ts=TS, seed=0)


def run_case(name: str, band) -> tuple[np.ndarray, np.ndarray]:
    """``(u, y)`` of one case; ``band`` is :func:`default_band` (the heavy case uses a pair)."""
    policy, bench, x0, w, n = CASES[name]
    params = HEAVY_BENCH if bench == "heavy" else CylinderParams()
    comp = StickSlipCompensation(band if bench == "default" else (3.93, 6.07), scale=1.0, pulse=PulsePositioner())
    if policy == "free":
        ctl = comp.wrap(DMC(integrating_model(), 20, 20, 80.0, u0=5.0, u_min=0.0, u_max=10.0))
    else:
        ctl = comp.wrap(ConstrainedDMC(integrating_model(), 20, 5, 80.0, SLEW, solver="daqp", u0=5.0))
    cyl = PneumaticCylinder(params, x0=x0 / 1000.0)
    y, ys, us = x0, [], []
    for _ in range(n):
        u = ctl.step(y, w)
        y = cyl.step(u, TS)
        us.append(u)
        ys.append(y)
    return np.array(us), np.array(ys)


if __name__ == "__main__":
    band = default_band()
    arrays = {}
    for case in CASES:
        arrays[case + "/u"], arrays[case + "/y"] = run_case(case, band)
    np.savez_compressed(RECORDING, **arrays)
    print(f"recorded {len(CASES)} cases in {RECORDING}")
