"""The simulator's internal step adapts to the stiffness of the parameters (plant.stiffness):
every accepted CylinderParams is integrated within 1 % of a converged reference, or refused
at construction with the stiffest rate named (issue 31)."""

from __future__ import annotations

import itertools
import logging

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from plant import CylinderParams, HEAVY_BENCH, PlantValueError, PneumaticCylinder
from plant import integrator as ig
from plant import physics as ph
from plant.convergence import convergence_error
from plant.stiffness import H_MIN

TS = 0.01
#: 7 V, then 3 V, then neutral from mid-stroke: breakaway, motion, reversal, stop hits.
PROFILE = np.concatenate([np.full(30, 7.0), np.full(30, 3.0), np.full(20, 5.0)])
X0 = 0.25


def _kernel_run(p: CylinderParams, n: int, u: np.ndarray = PROFILE) -> np.ndarray:
    """States after each sample with ``n`` equal internal steps per sample (the compiled
    kernel itself, so that a reference may take steps shorter than the bench allows)."""
    s = ig.initial_state(X0, PneumaticCylinder(p).neutral_pressure)
    states = np.empty((u.size, 4))
    ig.simulate_kernel(s, u, TS / n, n, p.as_array(), states)
    return states


def test_the_stiff_viscous_bench_of_the_issue_ends_where_the_converged_answer_does():
    # issue 31: B = 1e5, 7 V for 1 s from 250 mm ended at 345 mm (converged: ~252 mm)
    p = CylinderParams(B=1e5)
    bench = PneumaticCylinder(p, x0=X0)
    for _ in range(100):
        y = bench.step(7.0, TS)
    ref = _kernel_run(p, 16 * ig.n_substeps(TS, bench.h_max), np.full(100, 7.0))[-1, 0] * 1e3
    assert 250.0 < ref < 255.0
    assert abs(y - ref) <= 0.01 * (ref - 250.0) + 1e-3
    # B = 1e6 used to run into the end stop: it now creeps as the physics says
    stiff = PneumaticCylinder(CylinderParams(B=1e6), x0=X0)
    for _ in range(100):
        y = stiff.step(7.0, TS)
    assert 250.0 < y < 251.0


def test_the_stiff_viscous_bench_agrees_with_an_independent_stiff_solver():
    # friction-free, so that eqs 1-10 are an ODE scipy's Radau can integrate on its own
    p = CylinderParams(B=1e5, F_s=0.0, F_c=0.0, friction_bumps=())
    bench = PneumaticCylinder(p, x0=X0)
    y = bench.simulate(np.full(100, 7.0), TS).x
    arr = p.as_array()

    def f(_t, s):
        return ph.rhs(s[0], s[1], s[2], s[3], 7.0, 0.0, arr)

    P0 = bench.neutral_pressure
    sol = solve_ivp(f, (0.0, 1.0), [X0, 0.0, P0, P0], method="Radau", rtol=1e-10, atol=[1e-12, 1e-12, 1e-3, 1e-3],
                    t_eval=TS * np.arange(1, 101))
    assert sol.success
    travel = sol.y[0, -1] - X0
    assert travel > 1e-3
    assert np.max(np.abs(y - sol.y[0])) <= 0.01 * travel


@pytest.mark.parametrize("B", [1e9, 1e7])
def test_parameters_no_affordable_step_resolves_are_refused_with_the_rate_named(B):
    # B = 1e9 used to drive the piston the wrong way to 0 mm
    with pytest.raises(PlantValueError, match=r"H_MIN.*viscous B/M"):
        CylinderParams(B=B)
    with pytest.raises(PlantValueError, match="air spring"):
        CylinderParams(M=1e-7, B=0.0)


GRID = dict(M=(0.02, 2.0, 200.0), B=(0.0, 200.0, 2e4), F_c=(0.0, 60.0, 600.0),
            P_supply=(2e5, 8.013e5, 3e6), valve_gain=(7e3, 7e4, 7e5))


def test_over_a_grid_of_several_decades_every_accepted_bench_is_within_one_percent():
    """Mass, viscous and Coulomb friction (F_s = F_c/0.75), supply and valve gain over 2-4
    decades each: refused, or within 1 % of the same integrator at a 16 times shorter step."""
    accepted, refused, worst = 0, 0, 0.0
    for combo in itertools.product(*GRID.values()):
        kw = dict(zip(GRID, combo))
        kw["F_s"] = kw["F_c"] / 0.75
        try:
            p = CylinderParams(**kw)
        except PlantValueError as exc:
            assert "H_MIN" in str(exc)
            refused += 1
            continue
        accepted += 1
        err = convergence_error(p, PROFILE, TS, X0).position
        assert err <= 0.01, (kw, err)
        worst = max(worst, err)
    assert accepted >= 200 and refused >= 1


@pytest.mark.parametrize("M", [0.02, 2.0])
@pytest.mark.parametrize("k_valve", [1e-12, 1e-11, 1e-10, 1e-9])
def test_the_valve_coefficient_over_four_decades_is_within_one_percent(k_valve, M):
    p = CylinderParams(k_valve=k_valve, S_max=k_valve * 5e4, M=M)
    assert convergence_error(p, PROFILE, TS, X0).position <= 0.01


def test_the_default_benches_keep_the_default_step_and_so_their_trajectories():
    for p in (CylinderParams(), HEAVY_BENCH, CylinderParams(M=1.0)):
        assert PneumaticCylinder(p).h_max == ig.H_MAX


def test_a_given_h_max_longer_than_the_stiffness_allows_is_taken_with_a_warning(caplog):
    with caplog.at_level(logging.WARNING, logger="plant.cylinder"):
        bench = PneumaticCylinder(CylinderParams(B=1e5), h_max=1e-3)
    assert bench.h_max == 1e-3 and "stiffness" in caplog.text


def test_set_params_adapts_the_step_to_the_new_parameters():
    bench = PneumaticCylinder(x0=X0)
    bench.step(5.0, TS)
    bench.set_params(CylinderParams(B=1e5))
    assert bench.h_max == pytest.approx(CylinderParams(B=1e5).stiffness.step)
    for _ in range(50):
        y = bench.step(7.0, TS)
    assert 250.0 < y < 253.0


@pytest.mark.parametrize("h_max", [1e-12, H_MIN / 2, 2.0])
def test_internal_steps_outside_their_range_are_refused_before_any_work(h_max):
    # h_max = 1e-12 used to make step(6, 0.01) run for ever
    with pytest.raises(PlantValueError, match=r"h_max must be in \[1e-06, 1\] s"):
        PneumaticCylinder(h_max=h_max)


@pytest.mark.parametrize("Ts", [1e4, 1.5])
def test_a_sample_longer_than_a_second_is_refused_before_any_work(Ts):
    # step(u, 1e4) used to take 18 s
    bench = PneumaticCylinder()
    with pytest.raises(PlantValueError, match=r"Ts must be in \(0, 1\] s"):
        bench.step(6.0, Ts)
    with pytest.raises(PlantValueError, match=r"Ts must be in \(0, 1\] s"):
        bench.simulate([6.0], Ts)
    assert bench.time == 0.0


def test_counts_that_size_the_simulator_are_bounded():
    # delay_samples = 10**9 used to end in a bare MemoryError
    with pytest.raises(PlantValueError, match=r"delay_samples must be an integer in \[0, 1000\]"):
        CylinderParams(delay_samples=10**9)
    with pytest.raises(PlantValueError, match="at most 16 bumps"):
        CylinderParams(friction_bumps=((0.1, 0.02, 0.1),) * 17)
    assert len(PneumaticCylinder(CylinderParams(delay_samples=1000)).pending_commands) == 1000


@pytest.mark.parametrize("Ts", [1e-9, 0.5])
def test_the_bench_demo_refuses_a_sampling_period_that_would_exhaust_memory_or_show_nothing(Ts, tmp_path):
    from plant.demo import run_bench_demo

    with pytest.raises(PlantValueError, match=r"Ts must be in \[0.0001, 0.1\] s"):
        run_bench_demo(tmp_path, Ts=Ts)
    assert not any(tmp_path.iterdir())
