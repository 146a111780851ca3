"""Nonlinear MPC of the pneumatic bench with CasADi.

* :mod:`.model` — the smooth CasADi model built from :mod:`plant.physics` (one source of
  truth for eqs 1-10) and its RK4 discretisation;
* :mod:`.nmpc` — :class:`NonlinearMPC`, multiple shooting with real-time iterations
  (default, condensed; or ``sqpmethod``'s) or IPOPT, a cold start solved to convergence,
  warm starts and a counted fallback;
* :mod:`.ocp` — the optimal control problem as a CasADi NLP, its bounds and shifts;
* :mod:`.solvers` — the CasADi solver options and the compiler lookup;
* :mod:`.jit_cache`, :mod:`.compiled` — the compiled code cached on disk by the hash of its
  generated C source, and the solvers loaded from it;
* :mod:`.ekf` — :class:`ExtendedKalmanFilter`, velocity and pressures from the position;
* :mod:`.estimators` — the NMPC's estimator, its peer (``NonlinearMPC(..., estimator=...)``):
  :class:`StateFeedback` from a plant that exposes its state, :class:`EKFEstimator`;
* :mod:`.condensed_rti` — the real-time iteration of both NMPCs, the shooting states
  condensed out (``mpc.nmpc.gantry_rti``, its old path, is an alias);
* :mod:`.gantry_model`, :mod:`.gantry_ocp`, :mod:`.gantry` — :class:`GantryNMPC`, the same
  machinery on the multi-axis gantry (carried masses, shared receiver, the contour weight);
* :mod:`.adapters` — the deprecated ``StateFeedbackNMPC``/``EstimatedStateNMPC`` factories;
* :mod:`.records` — per-solve records and counters.

CasADi is imported only when a model, controller or filter is constructed, so importing
this package (and :mod:`mpc`) stays cheap.
"""

from .adapters import EstimatedStateNMPC, StateFeedbackNMPC
from .ekf import ExtendedKalmanFilter
from .estimators import EKFEstimator, StateFeedback
from .gantry import GantryNMPC, GantryStateFeedback
from .gantry_model import SmoothGantryModel
from .jit_cache import NMPCCompileError, clear_cache, default_cache_dir
from .model import DISTURBANCE_SCALE, STATE_SCALE, SmoothCylinderModel, Smoothing, smooth_primitives
from .nmpc import SOLVERS, NonlinearMPC
from .records import NMPCCounters, SolveRecord

__all__ = [
    "NonlinearMPC",
    "GantryNMPC",
    "GantryStateFeedback",
    "SmoothGantryModel",
    "SOLVERS",
    "ExtendedKalmanFilter",
    "SmoothCylinderModel",
    "Smoothing",
    "STATE_SCALE",
    "DISTURBANCE_SCALE",
    "smooth_primitives",
    "StateFeedback",
    "EKFEstimator",
    "StateFeedbackNMPC",
    "EstimatedStateNMPC",
    "SolveRecord",
    "NMPCCounters",
    "clear_cache",
    "NMPCCompileError",
    "default_cache_dir",
]
