"""Compiled (numba) fixed-step integrator of the bench.

The compiled functions are the equation and stepping code of :mod:`plant.physics` itself,
re-bound to numba primitives with :func:`plant.physics.bind` and compiled with
``njit(cache=True, error_model="numpy")`` (one source of truth). The compile cost, a few
seconds, is paid once per machine; later imports load the cache. All compiled code is
defined in ``plant/physics.py``, so numba's cache, keyed on that file, is invalidated
whenever it changes.

Scheme
------
Classical RK4 with a fixed internal step ``h = Ts/n``, ``n = ceil(Ts/h_max)``, Karnopp
stick-slip friction decided at the start of every internal step, inelastic end stops after
it (:func:`plant.physics.karnopp_substep`). The state is ``[x, v, P1, P2, R1, R2]``; the
valves' reference pressures R1, R2 are integrated only when ``valve_tau`` > 0 (valve lag),
with the same RK4 step (h <= valve_tau is enforced by :class:`~plant.cylinder.PneumaticCylinder`,
so h/τ <= 1, well inside RK4's stability limit of 2.78 for the linear lag).

Pressure bounds. The valve terms keep each chamber pressure in [0.9·P_atm, P_supply] by
construction: eq 10 gives P_atm <= P_ref <= P_supply (the latter is validated by
:class:`~plant.params.CylinderParams`), a valve fills only while P_i < P_ref and vents only
while P_i > P_ref, and venting flow vanishes at r = 1 (P_i = downstream_factor·P_atm).
Only the adiabatic compression/expansion term of eq 5 can push past the bounds, when a
full-range reversal (0 <-> 10 V) meets a piston moving at ~0.6 m/s next to a stop (the
venting flow, limited by S_max, cannot keep up with the shrinking dead volume). A final
clip, i.e. an ideal relief valve at P_supply and anti-vacuum check at 0.9·P_atm, handles
that case; the number of internal steps where it acted is returned and counted in
``PneumaticCylinder.pressure_clip_events``. Tests check it stays 0 for commands in
[1, 9] V and that the bounds hold for any command.

Step size. :class:`~plant.cylinder.PneumaticCylinder` takes the shorter of ``H_MAX`` and the
step the parameters' stiffness allows (:mod:`plant.stiffness`; figures over a grid of
parameters in ``docs/simulator-accuracy.md``). For the default bench the linearised pressure
rate near an end stop, ``f·k/x01``, times ``H_MAX`` stays well inside RK4's stability limit
(2.78); the error against a much finer reference is dominated by the O(h) timing of
stick/slip events and is checked by ``tests/plant/test_integrator.py``; its figures per step
size are in ``docs/simulator-accuracy.md``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import physics as _ph

__all__ = ["H_MAX", "NB", "n_substeps", "advance", "simulate_kernel", "initial_state"]

#: Default maximum internal step [s]: 40 RK4 steps per 10 ms sample.
H_MAX = 2.5e-4

#: Equations and stepping kernels of :mod:`plant.physics`, compiled by numba.
NB = _ph.bind(_ph.numba_primitives(), decorator=njit(cache=True, error_model="numpy"),
              kernels=True)

#: ``advance(s, u, h, n, p) -> clips``: hold u for n internal steps of h, s in place.
advance = NB.advance
#: ``simulate_kernel(s, u_seq, h, n, p, states) -> clips``: a whole command sequence.
simulate_kernel = NB.simulate_run


def n_substeps(Ts: float, h_max: float = H_MAX) -> int:
    """Number of equal internal steps for a sample of ``Ts`` seconds (each <= ``h_max``)."""
    return max(1, int(math.ceil(Ts / h_max - 1e-9)))


def initial_state(x0: float, P0: float) -> np.ndarray:
    """State array ``[x0, 0, P0, P0, P0, P0]``: at rest, both chambers and both valve
    references (the lag states of :func:`plant.physics.rhs_valve_lag`) at ``P0`` [Pa]."""
    return np.array([x0, 0.0, P0, P0, P0, P0], dtype=np.float64)
