"""run_closed_loop and Trajectory: ordering, references, preview, real-time pacing, export."""

import csv
import dataclasses
import math

import matplotlib.figure
import numpy as np
import pytest
from _mpc_linear_plant import integrating_plant, stable_plant

from mpc import DMC, PD, MPCTypeError, MPCValueError, Trajectory, paper_reference, run_closed_loop


class Recorder:
    """Controller that records its inputs and returns a fixed sequence."""

    def __init__(self, p=None):
        self.calls = []
        self.u0 = 1.0
        if p is not None:
            self.p = p

    def step(self, y, w):
        self.calls.append((y, np.copy(w)))
        return float(len(self.calls))


class Echo:
    """Plant whose measurement is 100 × the last command."""

    def __init__(self, y0=None):
        self.inputs = []
        if y0 is not None:
            self.y0 = y0

    def step(self, u, Ts):
        self.inputs.append(u)
        return 100.0 * u


def test_loop_order_measure_then_command_then_plant():
    ctrl, plant = Recorder(), Echo()
    traj = run_closed_loop(ctrl, plant, lambda t: 2.0 * t, Ts=0.5, duration=2.0, y0=7.0)
    np.testing.assert_allclose(traj.t, [0.0, 0.5, 1.0, 1.5])
    np.testing.assert_allclose(traj.w, [0.0, 1.0, 2.0, 3.0])
    np.testing.assert_allclose(traj.u, [1, 2, 3, 4])
    # y_k is what the plant returned after u_{k-1}; y_0 is the given y0
    np.testing.assert_allclose(traj.y, [7.0, 100.0, 200.0, 300.0])
    assert [c[0] for c in ctrl.calls] == list(traj.y)
    assert plant.inputs == [1, 2, 3, 4]
    assert traj.u_init == 1.0 and traj.solve_time.shape == (4,) and np.all(traj.solve_time >= 0)


def test_initial_measurement_from_measure_or_one_held_sample():
    plant = integrating_plant(u_ref=5.0, y0=42.0)
    traj = run_closed_loop(PD(kp=0.0), plant, 42.0, duration=0.02)
    assert traj.y[0] == 42.0                     # plant.measure()
    plant = Echo()
    traj = run_closed_loop(Recorder(), plant, 0.0, duration=0.02, u_init=0.3)
    assert plant.inputs[0] == 0.3 and traj.y[0] == pytest.approx(30.0)   # held u_init one sample


def test_array_and_scalar_references_and_durations():
    traj = run_closed_loop(Recorder(), Echo(), [1.0, 2.0, 3.0], y0=0.0)
    np.testing.assert_array_equal(traj.w, [1.0, 2.0, 3.0])
    traj = run_closed_loop(Recorder(), Echo(), [1.0, 2.0], duration=0.04, y0=0.0)
    np.testing.assert_array_equal(traj.w, [1.0, 2.0, 2.0, 2.0])
    ref = paper_reference(plateau=0.05)
    traj = run_closed_loop(Recorder(), Echo(), ref, y0=0.0)
    assert traj.t.size == round(ref.duration / 0.01)
    with pytest.raises(MPCValueError, match="duration"):
        run_closed_loop(Recorder(), Echo(), 5.0, y0=0.0)


def test_preview_passes_the_next_p_setpoints():
    ctrl = Recorder(p=3)
    run_closed_loop(ctrl, Echo(), lambda t: t, Ts=1.0, duration=2.0, y0=0.0, preview=True)
    np.testing.assert_allclose(ctrl.calls[0][1], [1.0, 2.0, 3.0])
    np.testing.assert_allclose(ctrl.calls[1][1], [2.0, 3.0, 4.0])
    ctrl = Recorder(p=3)
    run_closed_loop(ctrl, Echo(), lambda t: t, Ts=1.0, duration=2.0, y0=0.0, preview=False)
    assert ctrl.calls[1][1] == 1.0


def test_dmc_tracks_paper_reference_on_a_linear_integrating_plant_offset_free():
    plant = integrating_plant(u_ref=5.0, y0=100.0)
    dmc = DMC(plant.model(N=60), p=20, m=20, lam=80.0, u0=5.0, u_min=0.0, u_max=10.0)
    traj = run_closed_loop(dmc, plant, paper_reference(), Ts=0.01)
    m = traj.metrics()
    assert m.sse < 1e-3 and m.u_violations == 0 and m.y_violations == 0
    assert np.all((traj.u >= 0.0) & (traj.u <= 10.0))
    # preview anticipates the steps: lower IAE
    plant.reset()
    dmc.reset()
    m_prev = run_closed_loop(dmc, plant, paper_reference(), preview=True).metrics()
    assert m_prev.iae < m.iae


def test_dmc_is_offset_free_on_a_stable_plant():
    plant = stable_plant()
    dmc = DMC(plant.model(N=60), p=15, m=3, lam=0.1)
    traj = run_closed_loop(dmc, plant, paper_reference(levels=(0.5, 1.5, -1.0), plateau=1.0),
                           y0=0.0)
    m = traj.metrics(y_limits=(-10, 10), u_limits=(-100, 100))
    assert m.sse < 1e-6 and m.y_violations == 0


def test_realtime_pacing_reports_latency_and_misses():
    class Slow(Recorder):
        def step(self, y, w):
            if len(self.calls) == 2:
                import time
                time.sleep(0.03)
            return super().step(y, w)

    traj = run_closed_loop(Slow(), Echo(), 0.0, Ts=0.01, duration=0.1, y0=0.0, realtime=True)
    assert traj.realtime and traj.latency is not None and traj.latency.shape == (10,)
    assert traj.deadline_misses >= 1
    assert traj.latency[2] >= 0.03
    m = traj.metrics()
    assert m.deadline_misses == traj.deadline_misses
    assert m.latency_p99 == pytest.approx(np.percentile(traj.latency, 99)) and m.latency_p99 > m.latency_median
    fast = run_closed_loop(Recorder(), Echo(), 0.0, duration=0.05, y0=0.0)
    assert fast.latency is None and fast.deadline_misses == 0


def test_trajectory_is_frozen_read_only_and_exports(tmp_path):
    traj = run_closed_loop(Recorder(), Echo(), [1.0, 2.0], y0=0.0, label="rec")
    with pytest.raises(dataclasses.FrozenInstanceError):
        traj.Ts = 1.0
    with pytest.raises(ValueError):
        traj.y[0] = 3.0
    path = traj.to_csv(tmp_path / "t.csv")
    rows = list(csv.reader(path.open()))
    assert rows[0] == ["t_s", "y_mm", "u_V", "w_mm", "solve_time_s"]
    assert [float(x) for x in rows[2][:4]] == [0.01, 100.0, 2.0, 2.0]
    fig = traj.plot()
    assert isinstance(fig, matplotlib.figure.Figure) and len(fig.axes) == 2
    np.testing.assert_array_equal(traj.e, traj.w - traj.y)


def test_runner_validation():
    with pytest.raises(MPCTypeError, match="controller"):
        run_closed_loop(object(), Echo(), 0.0, duration=1.0)
    with pytest.raises(MPCTypeError, match="plant"):
        run_closed_loop(Recorder(), object(), 0.0, duration=1.0)
    with pytest.raises(MPCValueError, match="Ts"):
        run_closed_loop(Recorder(), Echo(), 0.0, Ts=0.0, duration=1.0)
    with pytest.raises(MPCValueError, match="duration"):
        run_closed_loop(Recorder(), Echo(), 0.0, duration=-1.0)
    with pytest.raises(MPCValueError, match="reference"):
        run_closed_loop(Recorder(), Echo(), [np.nan], y0=0.0)

    class NaNController:
        def step(self, y, w):
            return math.nan

    with pytest.raises(MPCValueError, match="non-finite"):
        run_closed_loop(NaNController(), Echo(), 0.0, duration=0.02, y0=0.0)
    with pytest.raises(MPCValueError, match="same length"):
        Trajectory(t=[0.0], y=[0.0, 1.0], u=[0.0], w=[0.0], solve_time=[0.0], Ts=0.01, u_init=0.0)
