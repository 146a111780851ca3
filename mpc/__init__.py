"""Controllers and the closed loop: step-response model, DMC (paper eqs 11-21), the dense QP
with voltage, slew and stroke limits and its solver backends, nonlinear MPC, the PD baseline,
the closed-loop runner and its metrics.

The step-response model type belongs to :mod:`identification` (the models' package, which
imports nothing of ``mpc``) and is re-exported here. The orchestration of whole experiments
(identify, then control) lives in :mod:`mpc.experiments` and the command line in
:mod:`mpc.cli`; the core never imports either (contracts in ``pyproject.toml``).
"""

from . import _moved
from .friction import CompensatedController, StickSlipCompensation
from .friction.pulse import PulsePositioner
from .closed_loop import OverrunWarning, Trajectory, run_closed_loop
from .controllers.constrained_dmc import ClippedDMC, ConstrainedDMC
from .constraints import BENCH_CONSTRAINTS, NEUTRAL_COMMAND, Constraints, JointLimits, supply_limit
from .controllers.dmc import DMC
from .errors import MPCTypeError, MPCValueError, SolverNotAvailableError
from .measurement import BadMeasurementError, MeasurementGuard, Plausibility
from .measurement_guard import LinkGuard
from .metrics import Metrics, compute_metrics
from .nmpc import EstimatedStateNMPC, ExtendedKalmanFilter, NonlinearMPC, StateFeedbackNMPC
from .multi_axis_loop import MultiAxisTrajectory
from .multivariable import ConstrainedMultivariableDMC, MultivariableDMC
from .path_feedforward import PathFeedforward
from .paths import CircleReference, SineReference
from .controllers.pd import PD
from .presets import PAPER_TUNING, DMCTuning, make_controller
from .protocol import Controller, MeasuredPlant, Plant
from .qp import QPProblem, Solution, available_backends
from .reference import StepReference, paper_reference
from .remote import LinkReport, LinkTimeoutError, RemoteTrajectory, run_remote
from .controllers.self_tuning import SelfTuningDMC
from .step_response import StepResponse

_moved.install()

__all__ = [
    "Controller",
    "Plant",
    "MeasuredPlant",
    "make_controller",
    "DMCTuning",
    "PAPER_TUNING",
    "NEUTRAL_COMMAND",
    "CompensatedController",
    "StickSlipCompensation",
    "PulsePositioner",
    "NonlinearMPC",
    "ExtendedKalmanFilter",
    "StateFeedbackNMPC",
    "EstimatedStateNMPC",
    "run_closed_loop",
    "MeasurementGuard",
    "Plausibility",
    "OverrunWarning",
    "BadMeasurementError",
    "LinkGuard",
    "run_remote",
    "RemoteTrajectory",
    "LinkReport",
    "LinkTimeoutError",
    "paper_reference",
    "compute_metrics",
    "Trajectory",
    "StepReference",
    "PD",
    "Metrics",
    "BENCH_CONSTRAINTS",
    "Constraints",
    "ClippedDMC",
    "ConstrainedDMC",
    "QPProblem",
    "Solution",
    "available_backends",
    "DMC",
    "SelfTuningDMC",
    "MPCTypeError",
    "MPCValueError",
    "SolverNotAvailableError",
    "StepResponse",
    "CircleReference",
    "SineReference",
    "MultiAxisTrajectory",
    "MultivariableDMC",
    "ConstrainedMultivariableDMC",
    "JointLimits",
    "PathFeedforward",
    "supply_limit",
]
