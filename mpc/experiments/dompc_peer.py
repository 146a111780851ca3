"""The same constrained linear MPC built with do-mpc (CasADi + IPOPT), the tool a user would
otherwise pick; used as the timing peer of :mod:`mpc.experiments.solver_benchmark`.

The model is the two-state lagged-velocity form of an integrating step response,
``v(k+1) = a·v(k) + (1 − a)·k_v·(u(k) − u_ref)``, ``y(k+1) = y(k) + v(k+1)``, with a third
state holding the previous command so that the slew limit is a constraint on
``u − u_prev``. The cost is the paper's eq 20 (``(y − w)²`` over the horizon, do-mpc's
``rterm`` λ·Δu²), the voltage limits are bounds, the slew limits hard nonlinear constraints
and the stroke limits soft ones with do-mpc's slack (penalty ``slack_l1``, 1e4 by default: do-mpc
softens by a penalty, the project's DMC lexicographically). The state is
estimated from the measurement as ``v = y − y_prev``.

do-mpc is optional (the ``peers`` extra); :func:`dompc_available` tells whether it imports.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from ..constraints import Constraints
from ..step_response import StepResponse

__all__ = ["DoMPCController", "LaggedIntegrator", "dompc_available", "fit_lagged_integrator"]


def dompc_available() -> bool:
    """Whether ``do_mpc`` can be imported."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import do_mpc  # noqa: F401
    except Exception:  # noqa: BLE001 - any import failure means "not available"
        return False
    return True


@dataclass(frozen=True)
class LaggedIntegrator:
    """``h_i = k_v (1 − a^i)``: velocity gain ``k_v`` (mm per sample per V) and lag ``a``."""

    a: float
    k_v: float

    def step_response(self, N: int = 100, Ts: float = 0.01) -> StepResponse:
        """The integrating step response of this model (``g = cumsum(h)``)."""
        h = self.k_v * (1.0 - self.a ** np.arange(1, N + 1))
        return StepResponse(np.cumsum(h), Ts=Ts, integrating=True)


def fit_lagged_integrator(model: StepResponse) -> LaggedIntegrator:
    """Least-squares fit of ``h_i = k_v (1 − a^i)`` to the increments of ``model``."""
    h = model.increments
    best = None
    for a in np.linspace(0.0, 0.99, 199):
        basis = 1.0 - a ** np.arange(1, h.size + 1)
        k = float(basis @ h / (basis @ basis))
        err = float(np.sum((h - k * basis) ** 2))
        if best is None or err < best[0]:
            best = (err, a, k)
    assert best is not None
    return LaggedIntegrator(a=float(best[1]), k_v=float(best[2]))


class DoMPCController:
    """A do-mpc MPC with the plant protocol of the controllers: ``step(y, w) -> u``.

    Parameters
    ----------
    model : LaggedIntegrator
        Prediction model.
    horizon : int
        Prediction (= control) horizon.
    lam : float
        Move weight λ (eq 20).
    constraints : Constraints
        Limits, as for :class:`~mpc.constrained_dmc.ConstrainedDMC`.
    Ts : float
        Sampling period (s).
    u0, u_ref : float
        Command before the first step and the model's neutral command (V).
    """

    def __init__(self, model: LaggedIntegrator, horizon: int, lam: float, constraints: Constraints,
                 Ts: float = 0.01, u0: float = 5.0, u_ref: float = 5.0) -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import do_mpc
        c = constraints
        mdl = do_mpc.model.Model("discrete")
        y = mdl.set_variable("_x", "y")
        v = mdl.set_variable("_x", "v")
        up = mdl.set_variable("_x", "u_prev")
        u = mdl.set_variable("_u", "u")
        w = mdl.set_variable("_tvp", "w")
        v_next = model.a * v + (1.0 - model.a) * model.k_v * (u - u_ref)
        mdl.set_rhs("y", y + v_next)
        mdl.set_rhs("v", v_next)
        mdl.set_rhs("u_prev", u)
        mdl.setup()
        mpc = do_mpc.controller.MPC(mdl)
        mpc.settings.n_horizon = int(horizon)
        mpc.settings.n_robust = 0
        mpc.settings.t_step = float(Ts)
        mpc.settings.store_full_solution = False
        mpc.settings.nlpsol_opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": 0}
        mpc.set_objective(lterm=(y - w) ** 2, mterm=(y - w) ** 2)
        mpc.set_rterm(u=float(lam))
        if math.isfinite(c.u_min):
            mpc.bounds["lower", "_u", "u"] = c.u_min
        if math.isfinite(c.u_max):
            mpc.bounds["upper", "_u", "u"] = c.u_max
        if math.isfinite(c.du_max):
            mpc.set_nl_cons("du_up", u - up, ub=c.du_max)
        if math.isfinite(c.du_min):
            mpc.set_nl_cons("du_lo", up - u, ub=-c.du_min)
        if math.isfinite(c.y_max):
            mpc.set_nl_cons("y_up", y, ub=c.y_max, soft_constraint=c.soft_output, penalty_term_cons=c.slack_l1)
        if math.isfinite(c.y_min):
            mpc.set_nl_cons("y_lo", -y, ub=-c.y_min, soft_constraint=c.soft_output, penalty_term_cons=c.slack_l1)
        tvp = mpc.get_tvp_template()
        self._w = 0.0

        def tvp_fun(t_now: float) -> object:
            tvp["_tvp", :, "w"] = self._w
            return tvp

        mpc.set_tvp_fun(tvp_fun)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)   # casadi's numpy-interop notice
            mpc.setup()
        self._mpc = mpc
        self.p = int(horizon)
        self.u0 = float(u0)
        self.constraints = c
        self.reset()

    def reset(self, u0: float | None = None) -> None:
        """Forget the measurement history."""
        self._u = self.u0 if u0 is None else float(u0)
        self._y_prev: float | None = None
        self._started = False

    @property
    def u_prev(self) -> float:
        """Command applied at the previous sample (V)."""
        return self._u

    def step(self, y: float, w: float) -> float:
        """One sample: estimate ``v = y − y_prev``, solve with IPOPT, return ``u``."""
        v = 0.0 if self._y_prev is None else y - self._y_prev
        x0 = np.array([[y], [v], [self._u]])
        self._w = float(np.mean(w))
        if not self._started:
            self._mpc.x0 = x0
            self._mpc.u0 = np.array([[self._u]])
            self._mpc.set_initial_guess()
            self._started = True
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)
            u = float(np.asarray(self._mpc.make_step(x0)).ravel()[0])
        if not math.isfinite(u):
            u = self._u
        u = self._u + self.constraints.clip_move(u - self._u, self._u)
        self._y_prev = float(y)
        self._u = u
        return u
