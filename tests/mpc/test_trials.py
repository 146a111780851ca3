"""The paper's trial runner on a cheap linear plant, and one short run on the bench."""

import math

import matplotlib.figure
import numpy as np
import pytest
from _mpc_linear_plant import integrating_plant

from mpc import MPCTypeError, MPCValueError, StepResponse, paper_reference
from mpc.experiments import (
    PAPER_BEST,
    PAPER_WORST,
    TrialSetting,
    paper_trials,
    plot_best_worst,
    run_paper_trials,
)


def test_paper_trials_are_twelve_distinct_valid_settings_with_best_and_worst():
    s = paper_trials()
    assert len(s) == 12 and len(set(s)) == 12
    assert TrialSetting(20, 20, 80.0) in s and TrialSetting(20, 10, 20.0) in s
    assert PAPER_BEST == (TrialSetting(20, 20, 80.0)) and PAPER_WORST == TrialSetting(20, 10, 20.0)
    assert all(1 <= t.m <= t.p and t.lam >= 0 for t in s)


@pytest.fixture(scope="module")
def linear_result():
    plant = integrating_plant(u_ref=5.0, y0=100.0)
    model = plant.model(N=60)

    def factory():
        return integrating_plant(u_ref=5.0, y0=100.0)

    ref = paper_reference(plateau=1.5)
    return run_paper_trials(model=model, plant_factory=factory, reference=ref)


def test_trials_are_ranked_by_iae_and_keep_every_setting(linear_result):
    res = linear_result
    iae = [r.metrics.iae for r in res.rows]
    assert iae == sorted(iae)
    assert {r.setting for r in res.rows} == set(paper_trials())
    assert res.best is res.rows[0] and res.worst is res.rows[-1]
    assert 1 <= res.rank_of(PAPER_BEST) <= 12
    with pytest.raises(MPCValueError, match="not among"):
        res.rank_of(TrialSetting(3, 1, 1.0))
    assert math.isnan(res.fit_percent)


def test_every_dmc_trial_is_offset_free_on_the_linear_plant(linear_result):
    for row in linear_result.rows:
        assert row.metrics.sse < 1e-3, row.label
        assert row.metrics.u_violations == 0
        assert np.all((row.trajectory.u >= 0.0) & (row.trajectory.u <= 10.0))
    assert linear_result.baseline is not None and linear_result.baseline.setting is None


def test_table_and_plot(linear_result):
    md = linear_result.to_markdown()
    lines = md.splitlines()
    assert lines[0].startswith("| rank | p | m | λ | IAE")
    assert sum(line.startswith("| ") and line[2].isdigit() for line in lines) == 12
    assert "paper's best" in md and "paper's worst" in md and "| - | PD |" in md
    fig = plot_best_worst(linear_result)
    assert isinstance(fig, matplotlib.figure.Figure) and len(fig.axes) == 2
    with pytest.raises(MPCTypeError, match=r"^result must be a TrialsResult, got str"):
        plot_best_worst("not a result")


def test_runner_validation():
    model = StepResponse(np.cumsum(np.ones(10)), integrating=True)
    with pytest.raises(MPCTypeError, match=r"\bmodel\b"):
        run_paper_trials(model=[1.0])
    with pytest.raises(MPCValueError, match=r"\bsettings\b"):
        run_paper_trials(model=model, plant_factory=integrating_plant, settings=[])
    with pytest.raises(MPCTypeError, match=r"\bTrialSetting\b"):
        run_paper_trials(model=model, plant_factory=integrating_plant, settings=[(20, 20, 80)])
    with pytest.raises(MPCTypeError, match=r"\bpd\b"):
        run_paper_trials(model=model, plant_factory=integrating_plant, settings=[PAPER_BEST], pd="yes")



def test_on_the_bench_dmc_reduces_the_pd_steady_state_error():
    """The paper's claim on the nonlinear bench, identified model, two trials, 6 s."""
    ref = paper_reference(levels=(100.0, 250.0, 150.0), plateau=2.0)
    res = run_paper_trials(seed=0, reference=ref, settings=[PAPER_BEST, PAPER_WORST])
    assert res.model.integrating
    pd = res.baseline.metrics
    assert pd.sse > 3.0                         # PD stuck in the stiction dead band
    for row in res.rows:
        m = row.metrics
        assert m.u_violations == 0 and m.y_violations == 0
        assert m.sse < 0.3 * pd.sse, row.label


def _linear_trials(reference):
    def factory():
        return integrating_plant(u_ref=5.0, y0=100.0)
    return run_paper_trials(model=integrating_plant(u_ref=5.0, y0=100.0).model(N=60), plant_factory=factory,
                            reference=reference, pd=False)


def test_a_tie_is_a_tie_not_a_reproduced_ranking():
    from mpc.experiments.trial_benches import trials_verdict

    res = _linear_trials(paper_reference(levels=(100.0,) * 6, plateau=0.5))   # nothing to do: all IAE 0
    assert res.ranks == (1,) * 12 and not res.too_short
    assert len(res.tied_with(PAPER_BEST)) == 11
    verdict = " ".join(trials_verdict(res))
    assert "(reproduced)" not in verdict
    assert "ranks 1 of 12 here, tied with 11 other settings (a tie: not reproduced)" in verdict
    assert verdict.endswith("All 12 settings tie: this run does not tell them apart.")
    assert set(res.table().cells()[i][0] for i in range(12)) == {"1"}


def test_a_run_too_short_for_the_horizons_says_it_cannot_rank():
    from mpc.experiments.trial_benches import trials_verdict

    res = _linear_trials(paper_reference(plateau=0.01))           # a 0.06 s run
    assert "shorter than the longest prediction horizon (40 samples, 0.4 s" in res.too_short
    verdict = trials_verdict(res)
    assert verdict == [f"The run is too short to rank the 12 settings: {res.too_short}. No ranking is claimed."]
