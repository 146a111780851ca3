"""The benches the paper's twelve trials are reported on, and the verdict of a ranking.

The ideal bench is the paper's model (eqs 1-10). On it the twelve IAEs lie within a few per
cent and the ranking follows details the simulation cannot claim to match. The bench with
valve dynamics adds a first-order lag of τ = 20 ms to each valve
(:attr:`plant.CylinderParams.valve_tau`): the paper's servovalves are pressure servos with
their own response, and a lag of that size is what separates aggressive tunings from
moderate ones (issue 13).
"""

from __future__ import annotations

import math

from plant import CylinderParams

from .trials import PAPER_BEST, PAPER_WORST, TrialSetting, TrialsResult

__all__ = ["VALVE_TAU", "TRIAL_BENCHES", "trials_verdict"]

#: Valve time constant of the bench with valve dynamics [s].
VALVE_TAU = 0.02

#: ``(label, file suffix, parameters)`` of the benches ``pneumatic-mpc trials`` reports.
TRIAL_BENCHES = (
    ("ideal bench (the paper's model)", "", CylinderParams()),
    (f"bench with valve dynamics (τ = {VALVE_TAU * 1000:g} ms)", "_valve",
     CylinderParams(valve_tau=VALVE_TAU)),
)


def trials_verdict(result: TrialsResult, fit_percent: float = math.nan) -> list[str]:
    """Where the paper's best and worst settings rank, and the best and worst here.

    Tied settings share a rank and a tie never counts as reproduced; a run too short to
    rank (:attr:`TrialsResult.too_short`) says so and ranks nothing.

    Parameters
    ----------
    result : TrialsResult
        The ranked trials.
    fit_percent : float, optional
        Validation fit of the identified model [%] (omitted when NaN).

    Returns
    -------
    list of str
        One sentence per line.
    """
    n = len(result.rows)
    lines = [] if math.isnan(fit_percent) else [f"Identified model: validation fit {fit_percent:.1f} %."]
    if result.too_short:
        return lines + [f"The run is too short to rank the {n} settings: {result.too_short}. No ranking is "
                        "claimed."]
    placed = [_placed("best", PAPER_BEST, result), _placed("worst", PAPER_WORST, result)]
    if len(set(result.ranks)) == 1 and n > 1:
        return lines + placed + [f"All {n} settings tie: this run does not tell them apart."]
    return lines + placed + [
        f"Best here: {_group(result, result.ranks[0])}, worst here: {_group(result, result.ranks[-1])}."]


def _placed(which: str, setting: TrialSetting, result: TrialsResult) -> str:
    """Where the paper's ``which`` setting ranks; reproduced only when alone first (best) or
    alone last (worst)."""
    rank, ties, n = result.rank_of(setting), result.tied_with(setting), len(result.rows)
    text = f"Paper's {which} setting ({setting}) ranks {rank} of {n} here"
    if ties:
        return text + f", tied with {len(ties)} other setting{'s' if len(ties) > 1 else ''} (a tie: not reproduced)."
    alone_last = which == "worst" and rank == n
    return text + (" (reproduced)." if (which == "best" and rank == 1) or alone_last else ".")


def _group(result: TrialsResult, rank: int) -> str:
    """The setting of ``rank``, or the tie of settings that share it."""
    group = [r.setting for r, k in zip(result.rows, result.ranks) if k == rank]
    if len(group) == 1:
        return str(group[0])
    return f"a tie of {len(group)} settings ({'; '.join(str(g) for g in group)})"
