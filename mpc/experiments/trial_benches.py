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

from .trials import PAPER_BEST, PAPER_WORST, TrialsResult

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
    best, worst, n = result.rank_of(PAPER_BEST), result.rank_of(PAPER_WORST), len(result.rows)
    lines = [] if math.isnan(fit_percent) else [f"Identified model: validation fit {fit_percent:.1f} %."]
    return lines + [
        f"Paper's best setting ({PAPER_BEST}) ranks {best} of {n} here"
        + (" (reproduced)." if best == 1 else "."),
        f"Paper's worst setting ({PAPER_WORST}) ranks {worst} of {n} here"
        + (" (reproduced)." if worst == n else "."),
        f"Best here: {result.best.setting}, worst here: {result.worst.setting}.",
    ]
