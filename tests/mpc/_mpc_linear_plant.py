"""Exact linear plants with the plant protocol ``step(u, Ts) -> y`` (test helper)."""

from __future__ import annotations

import numpy as np
from scipy.signal import lfilter

from mpc import StepResponse


class LinearPlant:
    """``y = num(z)/den(z) (u - u_ref) + y0 + d_out`` with an optional input offset ``d_in``.

    The output at sample k+1 is returned by ``step(u_k, Ts)``.
    """

    def __init__(self, num, den, u_ref=0.0, y0=0.0):
        self.b = np.concatenate([[0.0] * (len(den) - len(num)), np.asarray(num, float)])
        self.a = np.asarray(den, float)
        self.u_ref, self.y0 = float(u_ref), float(y0)
        self.d_in = 0.0
        self.d_out = 0.0
        self.reset()

    def reset(self):
        self.zi = np.zeros(max(len(self.a), len(self.b)) - 1)
        self.y = self.y0

    def measure(self):
        return self.y

    def step(self, u, Ts):
        # b[0] = 0 (strictly proper), so after feeding u_k the filter state zi[0] is y_{k+1}
        _, self.zi = lfilter(self.b, self.a, [u - self.u_ref + self.d_in], zi=self.zi)
        self.y = float(self.zi[0]) + self.y0 + self.d_out
        return self.y

    def model(self, N=100):
        return StepResponse.from_tf(self.b, self.a, N=N)


def stable_plant(**kw):
    return LinearPlant([0.0, 0.2, 0.1], [1.0, -1.2, 0.36], **kw)          # double pole 0.6, gain 0.3/0.16


def integrating_plant(**kw):
    # 2 mm/sample per V at steady speed, a 0.8 lag: like the bench near neutral
    return LinearPlant([0.4, 0.0], np.convolve([1.0, -1.0], [1.0, -0.8]), **kw)
