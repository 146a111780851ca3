"""Named configurations of the bench and the paper, and one factory of controllers by name.

The numbers the paper and the default bench fix are written once, here: the DMC tuning of
the paper's best trial (p = m = 20, λ = 80 for mm and V), the bench's limits
(:data:`mpc.constraints.BENCH_CONSTRAINTS`), the PD baseline's gains and the neutral command.
The CLI, the experiments and the notebooks build their controllers with
:func:`make_controller` instead of typing them out.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from plant.params import CylinderParams

from .._validation import check_horizon, check_nonneg
from ..controllers.constrained_dmc import ConstrainedDMC
from ..constraints import BENCH_CONSTRAINTS, Constraints
from ..controllers.dmc import DMC
from ..errors import MPCTypeError, MPCValueError
from ..nmpc import ExtendedKalmanFilter, NonlinearMPC
from ..nmpc.model import SmoothCylinderModel
from ..controllers.pd import PD
from ..controllers.self_tuning import SelfTuningDMC
from ..step_response import StepResponse

__all__ = ["DMCTuning", "PAPER_TUNING", "PDTuning", "PD_BASELINE", "NEUTRAL_COMMAND", "BENCH_CONSTRAINTS",
           "CONTROLLERS", "make_controller"]

#: The command (V) that leaves both valves half open: u₁ = u₂ = 5 V (design.md); every
#: controller's default ``u0``.
NEUTRAL_COMMAND = 5.0


@dataclass(frozen=True)
class DMCTuning:
    """Horizons and move weight of a DMC-family controller (paper eqs 18-21).

    Parameters
    ----------
    p : int
        Prediction horizon, ``>= 1``.
    m : int
        Control horizon, ``1 <= m <= p``.
    lam : float
        Move-suppression weight λ of eq 20, ``>= 0`` (for mm and V).
    """

    p: int = 20
    m: int = 20
    lam: float = 80.0

    def __post_init__(self) -> None:
        p = check_horizon("p", self.p)
        m = check_horizon("m", self.m)
        if m > p:
            raise MPCValueError(f"m (control horizon) must satisfy 1 <= m <= p = {p}, got m = {m}")
        object.__setattr__(self, "p", p)
        object.__setattr__(self, "m", m)
        object.__setattr__(self, "lam", check_nonneg("lam", self.lam))

    def as_kwargs(self) -> dict[str, Any]:
        """``{"p": ..., "m": ..., "lam": ...}`` for a DMC-family constructor."""
        return {"p": self.p, "m": self.m, "lam": self.lam}


#: The paper's best trial (§5): p = m = 20, λ = 80.
PAPER_TUNING = DMCTuning()


@dataclass(frozen=True)
class PDTuning:
    """Gains of the paper's PD baseline: ``u = u0 + kp·e − kd·dy/dt``.

    Parameters
    ----------
    kp : float
        Proportional gain (V/mm), ``>= 0``.
    kd : float
        Derivative gain (V·s/mm), ``>= 0``.
    """

    kp: float = 0.1
    kd: float = 0.002

    def __post_init__(self) -> None:
        object.__setattr__(self, "kp", check_nonneg("kp", self.kp, unit="V/mm"))
        object.__setattr__(self, "kd", check_nonneg("kd", self.kd, unit="V·s/mm"))


#: The PD baseline of the paper's comparison.
PD_BASELINE = PDTuning()

#: The names :func:`make_controller` knows.
CONTROLLERS = ("pd", "dmc", "cdmc", "stdmc", "nmpc")


def make_controller(name: str, model: StepResponse | None = None, *,
                    constraints: Constraints = BENCH_CONSTRAINTS, tuning: DMCTuning = PAPER_TUNING,
                    solver: str = "osqp", u0: float = NEUTRAL_COMMAND, Ts: float | None = None,
                    params: CylinderParams | None = None, jit: bool = False, **options: Any) -> Any:
    """A fresh controller of the project by name, with the paper's tuning and the bench's limits.

    Parameters
    ----------
    name : {"pd", "dmc", "cdmc", "stdmc", "nmpc"}
        ``"pd"``: the paper's PD baseline (:data:`PD_BASELINE`); ``"dmc"``: the paper's DMC
        (eq 21) clipped to the voltage limits of ``constraints``; ``"cdmc"``: the constrained
        DMC (the dense QP with every limit of ``constraints``); ``"stdmc"``: the self-tuning
        DMC around the constrained one; ``"nmpc"``: the CasADi NMPC (RTI) on an EKF estimate
        of the state from the measured position.
    model : StepResponse, optional
        The step response of the DMC family (required for ``dmc``, ``cdmc``, ``stdmc``).
    constraints : Constraints, optional
        Limits; default :data:`BENCH_CONSTRAINTS`.
    tuning : DMCTuning, optional
        Horizons and move weight of the DMC family; default :data:`PAPER_TUNING`.
    solver : str, optional
        QP backend of ``cdmc``/``stdmc`` (default ``"osqp"``).
    u0 : float, optional
        Command before the first step (V), default :data:`NEUTRAL_COMMAND`.
    Ts : float or None, optional
        Sampling period (s) of ``pd`` and ``nmpc`` (the DMC family takes the model's);
        default the model's, else 0.01.
    params : plant.CylinderParams, optional
        Bench parameters of the NMPC and its EKF; default ``CylinderParams()``.
    jit : bool, optional
        JIT-compile the NMPC (default False).
    **options
        Passed on to the controller's constructor (e.g. ``y_margin`` of the constrained DMC).

    Raises
    ------
    MPCValueError
        An unknown name, or a DMC-family name without a model.
    """
    if not isinstance(name, str) or name not in CONTROLLERS:
        raise MPCValueError(f"name must be one of {', '.join(CONTROLLERS)}, got {name!r}")
    if not isinstance(constraints, Constraints):
        raise MPCTypeError(f"constraints must be a Constraints, got {type(constraints).__name__}")
    if not isinstance(tuning, DMCTuning):
        raise MPCTypeError(f"tuning must be a DMCTuning, got {type(tuning).__name__}")
    if Ts is None:
        Ts = model.Ts if isinstance(model, StepResponse) else 0.01
    if name == "pd":
        return PD(kp=PD_BASELINE.kp, kd=PD_BASELINE.kd, u0=u0, u_min=constraints.u_min, u_max=constraints.u_max,
                  Ts=Ts, **options)
    if name == "nmpc":
        params = CylinderParams() if params is None else params
        smooth = SmoothCylinderModel(params)
        ekf = ExtendedKalmanFilter(params, model=smooth, disturbance_std=10.0)   # takes the NMPC's Ts
        return NonlinearMPC(params, horizon=tuning.p, Ts=Ts, constraints=constraints, solver="rti", jit=jit,
                            model=smooth, u0=u0, estimator=ekf, **options)
    if not isinstance(model, StepResponse):
        raise MPCValueError(f"controller {name!r} needs a step-response model (a StepResponse), got "
                            f"{type(model).__name__}")
    if name == "dmc":
        return DMC(model, **tuning.as_kwargs(), u0=u0, u_min=constraints.u_min, u_max=constraints.u_max, **options)
    cdmc = ConstrainedDMC(model, **tuning.as_kwargs(), constraints=constraints, solver=solver, u0=u0, **options)
    return cdmc if name == "cdmc" else SelfTuningDMC(cdmc)
