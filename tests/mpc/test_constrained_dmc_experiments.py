"""The "where limits matter" demo, the solver benchmark's library function, the do-mpc peer
and ClippedDMC (the projected closed form)."""

import math

import matplotlib
import numpy as np
import pytest

from mpc import Constraints
from mpc.controllers.constrained_dmc import ClippedDMC, projected_plan
from mpc.errors import MPCTypeError, MPCValueError
from mpc.experiments import dompc_peer
from mpc.experiments.dompc_peer import LaggedIntegrator, fit_lagged_integrator
from mpc.experiments.limits import run_limits_demo
from mpc.experiments.solver_benchmark import run_solver_benchmark

matplotlib.use("Agg")

BENCH_LIKE = LaggedIntegrator(a=0.78, k_v=2.7)   # the lagged integrator fitted to the bench


def test_clipped_dmc_applies_eq_21_projected_on_the_hard_limits():
    model = BENCH_LIKE.step_response(60)
    c = Constraints(u_min=0.0, u_max=10.0, du_max=0.2)
    ctl = ClippedDMC(model, 20, 5, 80.0, c, u0=5.0)
    # independent eq 18/21: G built by hand from the coefficients, K by a plain solve; at rest
    # with no past moves the free response is the measurement itself, f = 100 mm
    g = np.asarray(model.g)
    G = np.array([[g[i - j] if i >= j else 0.0 for j in range(5)] for i in range(20)])
    K = np.linalg.solve(G.T @ G + 80.0 * np.eye(5), G.T)
    raw = float(K[0] @ np.full(20, 400.0 - 100.0))
    assert raw > 1.0                                   # eq 21 asks for far more than the slew allows
    assert ctl.step(100.0, 400.0) == pytest.approx(5.2, abs=1e-12)   # 5 V + du_max
    assert ctl.step(101.0, 400.0) == pytest.approx(5.4, abs=1e-12)   # and again: slew-limited
    with pytest.raises(MPCTypeError, match="constraints"):
        ClippedDMC(model, 20, 5, 80.0, None)


def test_projected_plan_keeps_every_move_and_command_within_limits():
    c = Constraints(u_min=0.0, u_max=6.0, du_max=0.5)
    du = projected_plan(np.array([2.0, 2.0, -0.1, np.nan, 3.0]), 5.0, c)
    np.testing.assert_allclose(du, [0.5, 0.5, -0.1, 0.0, 0.1])


def test_limits_demo_constrained_dmc_stays_within_the_stroke_bound_where_clipped_dmc_hits_the_end():
    res = run_limits_demo(model=BENCH_LIKE.step_response(100), solvers=("daqp",))
    clipped, constrained, short = res.rows
    c = res.constraints
    assert clipped.y_violations > 0 and clipped.at_end_stop > 0          # runs into the end stop
    assert constrained.y_violations == 0 and constrained.overshoot < 5.0  # brakes in time
    assert constrained.fallbacks == 0
    assert short.y_max < clipped.y_max                                   # even p = 20 helps
    for r in res.rows:
        assert r.max_slew <= c.du_max + 1e-9 and c.u_min <= r.u_range[0] and r.u_range[1] <= c.u_max
    md = res.to_markdown()
    assert md.count("\n| ") == 4 and "samples > y_max" in md
    fig = res.plot()
    assert len(fig.axes) == 2


def test_solver_benchmark_reports_every_controller_and_every_target():
    res = run_solver_benchmark(("osqp", "daqp"), scenarios=("linear",), include_dompc=False,
                               reference=((100.0, 0.2), (400.0, 0.6)), repeats=2)
    names = [r.controller for r in res.rows]
    assert names == ["unconstrained (eq 21, clipped)", "osqp", "daqp", "osqp, QP at every step"]
    for r in res.rows:
        # the figures are those of the recorded per-step times (two rounds of 80 steps)
        assert r.steps == 160 == r.times_us.size
        assert r.median_us == np.median(r.times_us) and r.max_us == r.times_us.max()
        assert r.p99_us == np.percentile(r.times_us, 99)
        assert r.u_violations == 0
    # the same closed loop for every QP row: the plans are exact, so the IAEs agree
    qp_rows = [r for r in res.rows if r.controller != "unconstrained (eq 21, clipped)"]
    assert max(r.iae for r in qp_rows) - min(r.iae for r in qp_rows) < 1e-3
    # eq 21 first skips the solver on the steps without an active limit (0 iterations there);
    # every step runs OSQP's ADMM otherwise (>= 1 iteration per step)
    every = res.row("linear", "osqp, QP at every step").iterations
    first = res.row("linear", "osqp").iterations
    assert every.size == first.size == 80 and np.all(every >= 1) and 0 < np.sum(first >= 1) < 80   # first round
    assert res.row("linear", "daqp").active_frac > 0.2            # limits are active part of the time
    assert {t.name for t in res.targets} >= {"unconstrained step median [µs]", "OSQP max step [µs]",
                                             "constrained DMCs' highest position beyond y_max [mm]"}
    stroke = next(t for t in res.targets if t.name.startswith("constrained DMCs' highest"))
    assert stroke.value == pytest.approx(max(r.y_max for r in qp_rows) - 480.0)
    md = res.to_markdown()
    assert "| linear | osqp |" in md and "| met |" in md
    assert "linear, osqp: " in md and "OSQP solves: polished" in md
    assert len(res.plot().axes) == 2


def test_solver_benchmark_skips_do_mpc_with_a_note_when_absent(monkeypatch):
    import mpc.experiments.solver_benchmark as sb

    monkeypatch.setattr(sb, "dompc_available", lambda: False)
    res = sb.run_solver_benchmark(("daqp",), scenarios=("linear",), reference=((100.0, 0.1), (150.0, 0.1)),
                                  repeats=1)
    assert any("do-mpc is not installed" in n for n in res.notes)
    assert all("do-mpc" not in r.controller for r in res.rows)


def test_solver_benchmark_rejects_an_unknown_scenario():
    with pytest.raises(MPCValueError, match="scenarios"):
        run_solver_benchmark(("daqp",), scenarios=("moon",), include_dompc=False)


def test_lagged_integrator_fit_recovers_its_parameters():
    fit = fit_lagged_integrator(LaggedIntegrator(a=0.8, k_v=2.0).step_response(100))
    assert fit.a == pytest.approx(0.8, abs=0.005) and fit.k_v == pytest.approx(2.0, rel=0.01)


@pytest.mark.skipif(not dompc_peer.dompc_available(), reason="do-mpc (peers extra) not installed")
def test_do_mpc_peer_respects_the_limits():
    c = Constraints(u_min=0.0, u_max=10.0, du_max=0.5, y_min=0.0, y_max=480.0)
    ctl = dompc_peer.DoMPCController(BENCH_LIKE, 10, 80.0, c, u0=5.0)
    y, v, u_prev = 100.0, 0.0, 5.0
    for _ in range(8):
        u = ctl.step(y, 400.0)
        assert math.isfinite(u) and 0.0 <= u <= 10.0 and abs(u - u_prev) <= 0.5 + 1e-9
        v = BENCH_LIKE.a * v + (1 - BENCH_LIKE.a) * BENCH_LIKE.k_v * (u - 5.0)
        y += v
        u_prev = u
    assert u_prev > 5.0   # it drives towards the setpoint


def test_horizon_sweep_reports_each_horizon_and_its_growth():
    from mpc.experiments.horizon_sweep import run_horizon_sweep
    from mpc.experiments.solver_benchmark import iteration_histogram

    res = run_horizon_sweep(("daqp",), horizons=((10, 5), (30, 10)))
    assert [(p, m, r.controller) for p, m, r in res.rows] == [
        (10, 5, "unconstrained (eq 21, clipped)"), (10, 5, "daqp"),
        (30, 10, "unconstrained (eq 21, clipped)"), (30, 10, "daqp")]
    g = res.growth("daqp")
    assert g[10] == 1.0 and g[30] == res.rows[3][2].median_us / res.rows[1][2].median_us
    names = [t[0] for t in res.targets()]
    assert names[0].startswith("fallbacks") and res.targets()[0][3] == (sum(r.fallbacks for *_, r in res.rows) == 0)
    assert "p=30, m=10, daqp:" in res.to_markdown()
    assert iteration_histogram(np.array([0, 0, 3, 30, -1])) == "0: 2, 1-10: 1, 26-50: 1"
