"""Linear test plants with the plant protocol (``step(u, Ts) -> y``, ``reset(x0)``)."""

from __future__ import annotations

import numpy as np

# A bench-like integrating plant in increment form: Δy = q^-1 (b1 + b2 q^-1)/(A*(q)) (u - 5),
# A* with two real poles (pressure lag ~60 ms at Ts = 10 ms); velocity gain
# B(1)/A*(1) = 2 mm per sample per volt.
A_STAR = np.convolve([1.0, -0.85], [1.0, -0.5])
B_INC = np.array([0.09, 0.06])
A_INT = np.convolve(A_STAR, [1.0, -1.0])
# A stable 2nd-order plant.
A_STABLE = np.array([1.0, -1.5, 0.7])
B_STABLE = np.array([1.0, 0.5])


class LinearPlant:
    """``A(q) y = q^-nk B(q) (u - u0) + v`` with equation noise ``v`` (ARX noise,
    std ``eq_noise``) and white measurement noise (std ``out_noise``) on the returned
    output; ``reset(x0)`` starts at rest at ``y = 1000 x0`` (x0 in m, y in mm, like the
    bench)."""

    def __init__(self, a, b, nk=1, u0=5.0, x0=0.25, eq_noise=0.0, out_noise=0.0, seed=0):
        self.a = np.asarray(a, float)
        self.b_full = np.concatenate([np.zeros(nk), np.asarray(b, float)])
        if self.b_full[0] != 0.0:
            raise ValueError("test plant must be strictly proper (nk >= 1)")
        self.u0, self.eq_noise, self.out_noise, self.seed = u0, eq_noise, out_noise, seed
        self.reset(x0)

    def reset(self, x0=0.25):
        self.y_eq = 1000.0 * x0
        self._yh = np.zeros(self.a.size - 1)  # past deviation outputs, newest first
        self._uh = np.zeros(self.b_full.size - 1)  # past deviation inputs, newest first
        self._rng = np.random.default_rng(self.seed)
        self.n_steps = 0

    def step(self, u, Ts):
        du = float(u) - self.u0
        self._uh = np.concatenate([[du], self._uh[:-1]]) if self._uh.size else self._uh
        y = -self.a[1:] @ self._yh + self.b_full[1:] @ self._uh
        if self.eq_noise:
            y += self.eq_noise * self._rng.standard_normal()
        if self._yh.size:
            self._yh = np.concatenate([[y], self._yh[:-1]])
        self.n_steps += 1
        meas = self.y_eq + y
        if self.out_noise:
            meas += self.out_noise * self._rng.standard_normal()
        return meas
