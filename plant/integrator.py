"""Compiled (numba) fixed-step integrator of the bench.

The compiled functions are the equation and stepping code of :mod:`plant.physics` itself,
re-bound to numba primitives with :func:`plant.physics.bind` and compiled with
``njit(cache=True, error_model="numpy")`` (one source of truth; the compile cost, a few
seconds, is paid once per machine, later imports load the cache). All compiled code is defined in
``plant/physics.py``, so numba's cache, keyed on that file, is invalidated when it changes.

Scheme
------
Classical RK4 with a fixed internal step ``h = Ts/n``, ``n = ceil(Ts/H_MAX)``, Karnopp
stick-slip friction decided at the start of every internal step, inelastic end stops after
it (:func:`plant.physics.karnopp_substep`).

Pressure bounds. By construction the valve terms keep each chamber pressure in
[0.9·P_atm, P_supply]: eq 10 gives P_atm <= P_ref <= P_supply (the latter is validated by
:class:`~plant.params.CylinderParams`), a valve fills only while P_i < P_ref and vents only
while P_i > P_ref, and venting flow vanishes at r = 1 (P_i = downstream_factor·P_atm).
Only the piston's compression/expansion term could push past the bounds; a final safety
clip keeps them, and the number of steps where it acted is returned (tests check it stays 0).

Step size. The linearised pressure rate near an end stop is f·k/x01 ≈ 1.4e3 1/s, so
h = 2.5e-4 s gives h·λ ≈ 0.35, well inside RK4's stability limit (2.78). Against a
5e-6 s reference over 3 s of random steps with end-stop hits (``tests/plant/
test_integrator.py``) the position error is ~0.02 mm and the pressure error ~300 Pa, and
it shrinks with h; the remaining error is the O(h) timing of stick/slip events.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import physics as _ph

__all__ = ["H_MAX", "NB", "n_substeps", "advance", "simulate_kernel", "initial_state"]

#: Default maximum internal step [s] (Ts = 10 ms -> 40 RK4 steps).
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
    """State array ``[x0, 0, P0, P0]``: at rest, both chambers at ``P0`` [Pa]."""
    return np.array([x0, 0.0, P0, P0], dtype=np.float64)
