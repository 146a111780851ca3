"""Whole experiments that combine packages (identify the bench, then control it).

They sit above the :mod:`mpc` core and below :mod:`mpc.cli` (import contracts in
``pyproject.toml``), and import :mod:`identification` and :mod:`plant` like any other module.
"""

from .adaptation import AdaptationResult, StudyResult, changed_params, run_adaptation_demo, run_adaptation_study
from .comparison import ComparisonResult, ComparisonRow, compare_controllers
from .estimation import EKFConvergence, ekf_convergence
from .horizon_sweep import HorizonSweepResult, run_horizon_sweep
from .limits import LimitsDemoResult, run_limits_demo
from .solver_benchmark import SolverBenchmarkResult, run_solver_benchmark
from .sweep import SweepResult, run_sweep
from .sweep_grid import Scatter
from .sweep_stats import RobustAnswer, probability_beats, rank_distribution, robust_tuning
from .trials import (
    PAPER_BEST,
    PAPER_WORST,
    TrialRow,
    TrialSetting,
    TrialsResult,
    paper_trials,
    plot_best_worst,
    run_paper_trials,
)

__all__ = [
    "AdaptationResult",
    "StudyResult",
    "changed_params",
    "run_adaptation_demo",
    "run_adaptation_study",
    "ComparisonResult",
    "ComparisonRow",
    "compare_controllers",
    "EKFConvergence",
    "ekf_convergence",
    "HorizonSweepResult",
    "LimitsDemoResult",
    "SolverBenchmarkResult",
    "run_horizon_sweep",
    "run_limits_demo",
    "run_solver_benchmark",
    "Scatter",
    "SweepResult",
    "run_sweep",
    "RobustAnswer",
    "probability_beats",
    "rank_distribution",
    "robust_tuning",
    "PAPER_BEST",
    "PAPER_WORST",
    "TrialRow",
    "TrialSetting",
    "TrialsResult",
    "paper_trials",
    "plot_best_worst",
    "run_paper_trials",
]
