"""An exact linear plant of several inputs and outputs with the plant protocol
``step(u_vector, Ts) -> y_vector`` (test helper), and its step response."""

from __future__ import annotations

import numpy as np

from mpc import StepResponse

from _mpc_linear_plant import LinearPlant, integrating_plant


class LinearMultiPlant:
    """``y_i = Σ_j pair[i][j](u_j − u_ref) + y0_i``; a ``None`` pair is no coupling."""

    Ts = 0.01

    def __init__(self, pairs, u_ref=5.0, y0=(0.0, 0.0)):
        self.pairs = pairs
        self.u_ref = float(u_ref)
        self.y0 = np.asarray(y0, dtype=float)
        self.reset()

    def reset(self):
        for row in self.pairs:
            for pl in row:
                if pl is not None:
                    pl.reset()
        self.y = self.y0.copy()

    def measure(self):
        return self.y.copy()

    def step(self, u, Ts=0.01):
        u = np.asarray(u, dtype=float)
        y = self.y0.copy()
        for i, row in enumerate(self.pairs):
            for j, pl in enumerate(row):
                if pl is not None:
                    y[i] += pl.step(u[j] - self.u_ref, Ts)
        self.y = y
        return y.copy()

    def model(self, N=100):
        return StepResponse.from_pairs([[None if pl is None else pl.model(N) for pl in row] for row in self.pairs])


def two_axis_plant(coupling=0.05, y0=(250.0, 250.0)):
    """Two integrating axes (like the bench near neutral) with a small stable cross term
    from each input to the other output (a carried axis's reaction on its carrier)."""
    def cross():
        return None if coupling == 0.0 else LinearPlant([0.0, coupling], [1.0, -0.7])
    return LinearMultiPlant([[integrating_plant(), cross()], [cross(), integrating_plant()]], y0=y0)
