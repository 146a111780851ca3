"""Whole experiments that combine packages (identify the bench, then control it).

Imports of :mod:`identification` and :mod:`plant` happen inside the functions, so importing
:mod:`mpc` never requires them.
"""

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
    "PAPER_BEST",
    "PAPER_WORST",
    "TrialRow",
    "TrialSetting",
    "TrialsResult",
    "paper_trials",
    "plot_best_worst",
    "run_paper_trials",
]
