"""Rank statistics of a sweep: which DMC tuning is robust over the bench scatter.

All functions take the tidy frame of :meth:`~mpc.experiments.sweep.SweepResult.to_frame`
(one row per closed loop). Within each scenario (bench, seed) the settings are ranked by
IAE (1 = lowest; a failed run, NaN, ranks last) and compared by their *regret*, the IAE
relative to the scenario's best (1.0 = the best of that scenario). A tuning is called robust
here when its worst regret over the scenarios is the smallest: it is never far from the best,
whatever the bench; ties go to the lower median regret.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..errors import MPCValueError
from .trials import PAPER_BEST, PAPER_WORST, TrialSetting

__all__ = ["RobustAnswer", "ranked", "rank_distribution", "probability_beats", "iae_heatmaps",
           "robust_tuning", "setting_label"]

_SETTING = ["p", "m", "lam"]
_SCENARIO = ["bench", "seed"]


def setting_label(p: Any, m: Any, lam: Any) -> str:
    """``"(p, m, λ)"`` text of a setting, e.g. ``"(20, 20, 80)"``.

    Parameters
    ----------
    p, m : int
        Prediction and control horizon.
    lam : float
        Move-suppression weight λ.
    """
    return f"({int(p)}, {int(m)}, {float(lam):g})"


def _check(frame: Any) -> None:
    missing = [c for c in _SETTING + _SCENARIO + ["iae"] if c not in getattr(frame, "columns", ())]
    if missing:
        raise MPCValueError(f"frame must be a sweep frame (SweepResult.to_frame()); missing "
                            f"columns {missing}")
    if len(frame) == 0:
        raise MPCValueError("frame must hold at least one row")


def ranked(frame: Any) -> Any:
    """A copy of ``frame`` with ``rank`` (of IAE within its scenario, NaN last, ties share the
    lower rank) and ``regret`` (IAE / the scenario's lowest IAE; inf for a failed run).

    Parameters
    ----------
    frame : pandas.DataFrame
        A sweep frame.
    """
    _check(frame)
    out = frame.copy()
    groups = out.groupby(_SCENARIO)["iae"]
    out["rank"] = groups.rank(method="min", na_option="bottom").astype(int)
    best = groups.transform("min")
    out["regret"] = (out["iae"] / best).fillna(math.inf)
    return out


def rank_distribution(frame: Any) -> Any:
    """Share of scenarios in which each setting took each rank, with its mean rank.

    Parameters
    ----------
    frame : pandas.DataFrame
        A sweep frame.

    Returns
    -------
    pandas.DataFrame
        Index: setting label; columns ``1 .. n_settings`` (shares, each row sums to 1) and
        ``mean rank``; sorted by mean rank.
    """
    import pandas as pd

    r = ranked(frame)
    r["setting"] = [setting_label(p, m, lam) for p, m, lam in zip(r["p"], r["m"], r["lam"])]
    n = int(r.groupby(_SCENARIO).size().max())
    shares = pd.crosstab(r["setting"], r["rank"], normalize="index")
    shares = shares.reindex(columns=range(1, n + 1), fill_value=0.0)
    shares["mean rank"] = r.groupby("setting")["rank"].mean()
    return shares.sort_values("mean rank")


def _iae_by_scenario(frame: Any, setting: TrialSetting) -> Any:
    sel = frame[(frame["p"] == setting.p) & (frame["m"] == setting.m) & (frame["lam"] == setting.lam)]
    if len(sel) == 0:
        raise MPCValueError(f"setting {setting} is not in the sweep")
    return sel.set_index(_SCENARIO)["iae"]


def probability_beats(frame: Any, a: TrialSetting = PAPER_BEST,
                      b: TrialSetting = PAPER_WORST) -> tuple[float, int]:
    """Share of scenarios in which setting ``a`` has a lower IAE than ``b`` (a tie counts one
    half; a failed run loses), and the number of scenarios compared.

    Parameters
    ----------
    frame : pandas.DataFrame
        A sweep frame.
    a, b : TrialSetting, optional
        The settings compared; default the paper's best and worst.
    """
    _check(frame)
    ia, ib = _iae_by_scenario(frame, a), _iae_by_scenario(frame, b)
    ia, ib = ia.align(ib, join="inner")
    ia, ib = ia.fillna(math.inf), ib.fillna(math.inf)
    wins = (ia < ib).sum() + 0.5 * (ia == ib).sum()
    return float(wins / len(ia)), int(len(ia))


def iae_heatmaps(frame: Any) -> dict[int, Any]:
    """Median IAE [mm·s] over the scenarios, as an (m × λ) table for each prediction horizon p.

    Parameters
    ----------
    frame : pandas.DataFrame
        A sweep frame.

    Returns
    -------
    dict of int to pandas.DataFrame
        ``{p: table}``, index m, columns λ (NaN where a combination was not swept).
    """
    _check(frame)
    med = frame.groupby(_SETTING)["iae"].median().reset_index()
    return {int(p): g.pivot(index="m", columns="lam", values="iae").sort_index()
            for p, g in med.groupby("p")}


@dataclass(frozen=True)
class RobustAnswer:
    """The answer to "which tuning is robust" over a sweep's scenarios.

    Attributes
    ----------
    setting : str
        Label of the setting with the smallest worst-case regret.
    worst_regret, median_regret : float
        Its worst and median IAE relative to each scenario's best.
    mean_rank : float
        Its mean rank.
    best_mean_rank : str
        Label of the setting with the lowest mean rank (may differ from ``setting``).
    scenarios : int
        Number of scenarios (bench, seed) compared.
    p_best_beats_worst : float
        Share of scenarios where the paper's best beats the paper's worst (NaN if either
        was not swept).
    """

    setting: str
    worst_regret: float
    median_regret: float
    mean_rank: float
    best_mean_rank: str
    scenarios: int
    p_best_beats_worst: float

    def text(self) -> str:
        """The answer in two sentences."""
        s = (f"Most robust tuning over {self.scenarios} scenarios: {self.setting}, never more than "
             f"{100 * (self.worst_regret - 1):.1f} % above the best IAE of a scenario (median "
             f"{100 * (self.median_regret - 1):.1f} %, mean rank {self.mean_rank:.2f}); lowest "
             f"mean rank: {self.best_mean_rank}.")
        if not math.isnan(self.p_best_beats_worst):
            s += (f" The paper's best {setting_label(PAPER_BEST.p, PAPER_BEST.m, PAPER_BEST.lam)} "
                  f"beats its worst {setting_label(PAPER_WORST.p, PAPER_WORST.m, PAPER_WORST.lam)} "
                  f"in {100 * self.p_best_beats_worst:.0f} % of them.")
        return s


def robust_tuning(frame: Any) -> RobustAnswer:
    """Which tuning is robust: smallest worst-case regret, ties broken by median regret.

    Parameters
    ----------
    frame : pandas.DataFrame
        A sweep frame.
    """
    r = ranked(frame)
    g = r.groupby(_SETTING)
    table = g["regret"].max().to_frame("worst").join(g["regret"].median().rename("median"))
    table = table.join(g["rank"].mean().rename("rank")).sort_values(["worst", "median"])
    (p, m, lam), row = next(table.iterrows())
    best_rank = table["rank"].idxmin()
    try:
        p_bw = probability_beats(frame)[0]
    except MPCValueError:
        p_bw = math.nan
    return RobustAnswer(setting=setting_label(p, m, lam), worst_regret=float(row["worst"]),
                        median_regret=float(row["median"]), mean_rank=float(row["rank"]),
                        best_mean_rank=setting_label(*best_rank),
                        scenarios=int(r.groupby(_SCENARIO).ngroups), p_best_beats_worst=p_bw)
