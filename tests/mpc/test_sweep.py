"""Sweeps (issue 13): the grid, serial against a 2-worker Dask LocalCluster, the tidy frame."""

import math

import numpy as np
import pandas as pd
import pytest

from mpc.errors import MPCTypeError, MPCValueError
from mpc.experiments import PAPER_BEST, PAPER_WORST, Scatter, TrialSetting, run_sweep
from mpc.experiments.sweep import KEY_COLUMNS, METRIC_COLUMNS, TIMING_COLUMNS
from mpc.experiments.sweep_grid import BENCH_COLUMNS, draw_benches, scenario_seeds
from mpc.loop.reference import paper_reference
from plant import CylinderParams

SETTINGS = (PAPER_BEST, PAPER_WORST)
SMALL = dict(reference=paper_reference(levels=(100.0, 250.0, 150.0), plateau=0.6),
             identify_kwargs={"n": 600})
SCATTER = Scatter(samples=2, seed=3)


@pytest.fixture(scope="module")
def cluster():
    from distributed import LocalCluster

    c = LocalCluster(processes=True, n_workers=2, threads_per_worker=1, dashboard_address=None)
    try:
        yield c
    finally:
        c.close()


@pytest.fixture(scope="module")
def serial():
    return run_sweep(SETTINGS, SCATTER, seeds=2, workers=0, **SMALL)


def _deterministic(frame):
    return frame.drop(columns=list(TIMING_COLUMNS))


def test_distributed_rows_equal_serial_rows_on_a_two_worker_cluster(cluster, serial):
    from distributed import Client

    seen = []
    with Client(cluster) as client:
        dist = run_sweep(SETTINGS, SCATTER, seeds=2, client=client,
                         progress=lambda d, t: seen.append((d, t)), **SMALL)
        assert client.status == "running"  # a given client is left open
    pd.testing.assert_frame_equal(_deterministic(dist.to_frame()), _deterministic(serial.to_frame()),
                                  check_exact=True)
    assert seen[0] == (0, 8) and seen[-1] == (8, 8) and len(seen) == 9
    # a scheduler address reaches the same cluster, with the same rows
    by_address = run_sweep(SETTINGS[:1], SCATTER, seeds=2, client=cluster.scheduler_address, **SMALL)
    expected = serial.to_frame()
    expected = expected[expected["lam"] == PAPER_BEST.lam].reset_index(drop=True)
    pd.testing.assert_frame_equal(_deterministic(by_address.to_frame()), _deterministic(expected),
                                  check_exact=True)


def test_frame_is_tidy_one_row_per_loop_with_bench_and_metric_columns(serial, tmp_path):
    f = serial.to_frame()
    assert list(f.columns) == list(KEY_COLUMNS + BENCH_COLUMNS + ("fit_percent", "error")
                                   + METRIC_COLUMNS)
    assert len(f) == 2 * 2 * 2 and not f.duplicated(list(KEY_COLUMNS)).any()
    assert (f["error"] == "").all() and f["iae"].gt(0).all() and f["fit_percent"].gt(50).all()
    # the bench columns are those of the bench each row ran on
    for _, row in f.iterrows():
        bench = serial.benches[row["bench"]]
        assert row["M"] == bench.M and row["valve_tau"] == bench.valve_tau
    back = pd.read_csv(serial.to_csv(tmp_path / "s.csv"), keep_default_na=False,
                       na_values=[""])
    np.testing.assert_allclose(back["iae"], f["iae"], rtol=1e-12)
    assert list(back.columns) == list(f.columns)


def test_same_identification_for_every_setting_of_a_scenario_and_seeds_matter(serial):
    f = serial.to_frame()
    fits = f.groupby(["bench", "seed"])["fit_percent"].nunique()
    assert (fits == 1).all()  # one identification per scenario, shared by the settings
    assert f.groupby(["bench"])["fit_percent"].nunique().gt(1).all()  # seeds change it


def test_benches_are_drawn_deterministically_inside_the_scatter():
    base = CylinderParams()
    sc = Scatter(samples=20, friction=0.2, mass=0.3, supply=0.05, valve_tau=(0.01, 0.04),
                 delay_samples=(1, 2), noise_std=(0.0, 0.01), seed=9)
    a, b = draw_benches(sc, base), draw_benches(sc, base)
    assert a == b and len(a) == 20 and len(set(a)) == 20
    for p in a:
        assert 0.8 * base.F_s <= p.F_s <= 1.2 * base.F_s
        assert p.F_c / p.F_s == pytest.approx(base.F_c / base.F_s)
        assert 0.7 * base.M <= p.M <= 1.3 * base.M
        assert 0.01 <= p.valve_tau <= 0.04 and p.delay_samples in (1, 2)
        assert 0.95 * base.P_supply <= p.P_supply <= 1.05 * base.P_supply
        assert p.valve_gain == base.valve_gain  # eq 10 saturates at the supply instead
    assert {p.delay_samples for p in a} == {1, 2}
    assert draw_benches(None, base) == (base,)
    assert draw_benches(Scatter(samples=3, seed=10), base) != draw_benches(Scatter(samples=3), base)


def test_scenario_seeds_are_the_spawned_seed_sequence_children():
    seeds = scenario_seeds(3, 42)
    children = np.random.SeedSequence(42).spawn(3)
    for s, c in zip(seeds, children):
        assert (s.identification, s.ident_noise, s.loop_noise) == tuple(
            int(v) for v in c.generate_state(3, dtype=np.uint32))
    assert scenario_seeds(3, 42) == seeds and scenario_seeds(3, 43) != seeds
    assert scenario_seeds(2, 42) == seeds[:2]  # more seeds extend a sweep, never reshuffle it


def test_a_bench_that_cannot_be_identified_is_recorded_not_fatal():
    res = run_sweep(SETTINGS[:1], None, seeds=1, workers=0, reference=SMALL["reference"],
                    identify_kwargs={"n": 3})
    row = res.to_frame().iloc[0]
    assert row["error"].startswith("identification failed") and math.isnan(row["iae"])


@pytest.mark.parametrize("kwargs, err, match", [
    (dict(settings=[]), MPCValueError, "at least one"),
    (dict(settings=[(20, 20, 80.0)]), MPCTypeError, "TrialSetting"),
    (dict(settings=[PAPER_BEST, PAPER_BEST]), MPCValueError, "repeat"),
    (dict(settings=[TrialSetting(10, 20, 1.0)]), MPCValueError, "m <= p"),
    (dict(seeds=0), MPCValueError, "seeds"),
    (dict(seeds=1.5), MPCTypeError, "seeds"),
    (dict(root_seed=-1), MPCValueError, "root_seed"),
    (dict(workers=-1), MPCValueError, "workers"),
    (dict(client=3, workers=None), MPCTypeError, "client"),
    (dict(identify_kwargs={"nn": 3}), MPCValueError, "identify_kwargs"),
    (dict(x0=0.7), MPCValueError, "x0"),
    (dict(Ts=0.0), MPCValueError, "Ts"),
    (dict(scatter=object()), MPCTypeError, "scatter"),
    (dict(bench=object()), MPCTypeError, "bench"),
])
def test_bad_arguments_are_refused_before_any_task_runs(kwargs, err, match):
    args = dict(settings=SETTINGS, workers=0)
    args.update(kwargs)
    with pytest.raises(err, match=match):
        run_sweep(**args)


@pytest.mark.parametrize("kwargs, match", [
    (dict(samples=0), "samples"), (dict(friction=1.0), "friction"), (dict(mass=-0.1), "mass"),
    (dict(valve_tau=(0.0, 0.02)), "valve_tau"), (dict(valve_tau=(0.03, 0.02)), "valve_tau"),
    (dict(delay_samples=(0.5, 1)), "delay_samples"), (dict(noise_std=(0, 2)), "noise_std"),
])
def test_bad_scatter_is_refused(kwargs, match):
    with pytest.raises(MPCValueError, match=match):
        Scatter(**kwargs)
