"""Rank statistics of a sweep against frames whose answers are worked out by hand."""

import math

import pandas as pd
import pytest

from mpc.errors import MPCValueError
from mpc.experiments import PAPER_BEST, PAPER_WORST, TrialSetting
from mpc.experiments.sweep_stats import (iae_heatmaps, probability_beats, rank_distribution,
                                         ranked, robust_tuning)

A, B, C = PAPER_BEST, PAPER_WORST, TrialSetting(10, 5, 20.0)


def _frame(iae_by_scenario):
    """{scenario index: (iae of A, iae of B, iae of C)} -> a sweep-shaped frame."""
    rows = []
    for k, values in iae_by_scenario.items():
        for s, v in zip((A, B, C), values):
            rows.append({"p": s.p, "m": s.m, "lam": s.lam, "bench": k, "seed": 0, "iae": v})
    return pd.DataFrame(rows)


# A: steady, never best by much nor far behind; B: wins twice, collapses once; C: mediocre
FRAME = _frame({0: (102.0, 100.0, 110.0), 1: (100.0, 100.0, 108.0), 2: (100.0, 150.0, 105.0),
                3: (100.0, 101.0, math.nan)})


def test_ranks_and_regrets_within_each_scenario():
    r = ranked(FRAME).set_index(["bench", "lam", "m"])
    assert r.loc[(0, B.lam, B.m), "rank"] == 1 and r.loc[(0, A.lam, A.m), "rank"] == 2
    assert r.loc[(1, A.lam, A.m), "rank"] == 1 == r.loc[(1, B.lam, B.m), "rank"]  # a tie
    assert r.loc[(3, C.lam, C.m), "rank"] == 3 and r.loc[(3, C.lam, C.m), "regret"] == math.inf
    assert r.loc[(2, B.lam, B.m), "regret"] == pytest.approx(1.5)


def test_rank_distribution_shares_sum_to_one_and_sort_by_mean_rank():
    d = rank_distribution(FRAME)
    assert list(d.index) == ["(20, 20, 80)", "(20, 10, 20)", "(10, 5, 20)"]
    assert d.loc["(20, 20, 80)", "mean rank"] == pytest.approx((2 + 1 + 1 + 1) / 4)
    assert d.loc["(20, 10, 20)", "mean rank"] == pytest.approx((1 + 1 + 3 + 2) / 4)
    assert d.loc["(20, 10, 20)", 1] == pytest.approx(0.5)
    assert d.loc["(10, 5, 20)", 3] == pytest.approx(0.75)
    assert d.drop(columns="mean rank").sum(axis=1).tolist() == pytest.approx([1, 1, 1])


def test_probability_best_beats_worst_counts_ties_half_and_failures_as_losses():
    p, n = probability_beats(FRAME)
    assert n == 4 and p == pytest.approx((0 + 0.5 + 1 + 1) / 4)
    q, _ = probability_beats(FRAME, C, A)
    assert q == 0.0  # C never beats A, its NaN loses
    with pytest.raises(MPCValueError, match="not in the sweep"):
        probability_beats(FRAME, TrialSetting(40, 20, 80.0), A)


def test_heatmap_holds_the_median_iae_per_p_over_m_and_lambda():
    maps = iae_heatmaps(FRAME)
    assert sorted(maps) == [10, 20]
    assert maps[20].loc[20, 80.0] == pytest.approx(100.0)  # median of 102, 100, 100, 100
    assert maps[20].loc[10, 20.0] == pytest.approx(100.5)  # median of 100, 100, 150, 101
    assert math.isnan(maps[20].loc[10, 80.0])  # not swept
    assert maps[10].loc[5, 20.0] == pytest.approx(108.0)  # NaN skipped by the median


def test_robust_tuning_is_the_smallest_worst_regret():
    ans = robust_tuning(FRAME)
    assert ans.setting == "(20, 20, 80)" and ans.worst_regret == pytest.approx(1.02)
    assert ans.best_mean_rank == "(20, 20, 80)" and ans.scenarios == 4
    assert ans.p_best_beats_worst == pytest.approx(0.625)
    assert "(20, 20, 80)" in ans.text() and "62 %" in ans.text()


def test_robust_answer_without_the_paper_settings_says_nothing_about_them():
    f = FRAME[FRAME["lam"] != B.lam].reset_index(drop=True)
    ans = robust_tuning(f)
    assert math.isnan(ans.p_best_beats_worst) and "paper" not in ans.text()


def test_a_frame_that_is_not_a_sweep_is_refused():
    with pytest.raises(MPCValueError, match="missing columns"):
        ranked(pd.DataFrame({"iae": [1.0]}))
    with pytest.raises(MPCValueError, match="at least one row"):
        ranked(FRAME.iloc[:0])
