"""run_closed_loop and Trajectory: ordering, references, preview, real-time pacing, export."""

import csv
import dataclasses
import math

import matplotlib.figure
import numpy as np
import pytest
from _mpc_linear_plant import integrating_plant, stable_plant

from mpc import (
    BENCH_CONSTRAINTS, DMC, PD, BadMeasurementError, ClippedDMC, ConstrainedDMC, MPCTypeError,
    MPCValueError, OverrunWarning, Trajectory, paper_reference, run_closed_loop,
)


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
    with pytest.raises(MPCValueError, match=r"\bduration\b"):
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


class FakeClock:
    """Simulated time: ``sleep`` advances it, and so does the controller below."""

    def __init__(self):
        self.now = 0.0
        self.sleeps = []

    def __call__(self):
        return self.now

    def sleep(self, dt):
        self.sleeps.append(dt)
        self.now += dt


def test_realtime_pacing_reports_latency_and_misses():
    clock = FakeClock()

    class Slow(Recorder):
        # 1 ms per step, 30 ms at the third: it overruns three sample starts (0.03, 0.04, 0.05)
        def step(self, y, w):
            clock.now += 0.03 if len(self.calls) == 2 else 0.001
            return super().step(y, w)

    with pytest.warns(OverrunWarning, match=r"worst step took 30\.0 ms \(sample 2\)"):
        traj = run_closed_loop(Slow(), Echo(), 0.0, Ts=0.01, duration=0.1, y0=0.0, realtime=True,
                               clock=clock, sleep=clock.sleep)
    assert traj.realtime and traj.latency.shape == (10,)
    # latency = command ready − scheduled start: 1 ms, then 30 ms, then the backlog 21, 12, 3 ms
    np.testing.assert_allclose(traj.latency, [0.001, 0.001, 0.030, 0.021, 0.012, 0.003,
                                              0.001, 0.001, 0.001, 0.001], atol=1e-12)
    np.testing.assert_allclose(traj.solve_time, [0.001, 0.001, 0.030] + [0.001] * 7, atol=1e-12)
    assert traj.deadline_misses == 3
    # no sleep while behind schedule (samples 3-5), a sleep up to the start otherwise
    assert len(clock.sleeps) == 6 and clock.sleeps[0] == pytest.approx(0.009)
    m = traj.metrics()
    assert m.deadline_misses == 3
    assert m.latency_median == pytest.approx(0.001)
    assert m.latency_p99 == pytest.approx(np.percentile(traj.latency, 99))
    assert 0.021 < m.latency_p99 < 0.030
    fast = run_closed_loop(Recorder(), Echo(), 0.0, duration=0.05, y0=0.0)
    assert fast.latency is None and fast.deadline_misses == 0


class Glitchy:
    """Wraps a plant and returns ``value`` instead of the measurement at the given samples."""

    def __init__(self, plant, at, value=math.nan):
        self.plant, self.at, self.value, self.k = plant, set(at), value, 0
        self.true_y = []

    def measure(self):
        return self.plant.measure()

    def step(self, u, Ts):
        y = self.plant.step(u, Ts)
        self.true_y.append(y)
        self.k += 1
        return self.value if self.k in self.at else y


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, 1e9])
def test_a_bad_sample_is_counted_and_the_dmc_runs_on_its_own_prediction(value):
    ref = paper_reference(plateau=0.5)
    clean = integrating_plant(u_ref=5.0, y0=100.0)
    # N = 160: the lag 0.8^N has died out to rounding, so the model is exact
    dmc = DMC(clean.model(N=160), p=20, m=20, lam=80.0, u0=5.0, u_min=0.0, u_max=10.0)
    expected = run_closed_loop(dmc, clean, ref)
    plant = Glitchy(integrating_plant(u_ref=5.0, y0=100.0), at=[37, 120, 121])
    dmc.reset()
    traj = run_closed_loop(dmc, plant, ref)
    assert traj.bad_samples == 3 and traj.metrics().bad_samples == 3
    assert np.flatnonzero(traj.bad).tolist() == [37, 120, 121]
    # the model is exact, so its prediction equals the lost measurement and nothing changes
    np.testing.assert_allclose(traj.y, expected.y, atol=1e-9)
    np.testing.assert_allclose(traj.u, expected.u, atol=1e-9)
    assert expected.bad_samples == 0 and expected.metrics().bad_samples == 0


def test_a_bad_sample_holds_the_last_good_measurement_for_a_controller_without_a_prediction():
    plant = Glitchy(Echo(), at=[2])
    ctrl = Recorder()
    traj = run_closed_loop(ctrl, plant, 0.0, duration=0.05, y0=0.0)
    # y_1 = 100·u_0 = 100, y_2 is NaN -> held at 100, y_3 = 100·u_2 = 300
    assert [c[0] for c in ctrl.calls] == [0.0, 100.0, 100.0, 300.0, 400.0]
    assert traj.bad.tolist() == [False, False, True, False, False]


def test_bad_samples_can_raise_instead_and_an_implausible_range_is_configurable():
    with pytest.raises(BadMeasurementError, match=r"sample 2 is nan.*on_bad_sample='raise'"):
        run_closed_loop(Recorder(), Glitchy(Echo(), at=[2]), 0.0, duration=0.05, y0=0.0,
                        on_bad_sample="raise")
    traj = run_closed_loop(Recorder(), Echo(), 0.0, duration=0.05, y0=0.0, y_range=(-1.0, 250.0))
    assert traj.bad.tolist() == [False, False, False, True, True]    # 300 and 400 mm
    with pytest.raises(MPCValueError, match=r"^on_bad_sample must be one of"):
        run_closed_loop(Recorder(), Echo(), 0.0, duration=0.05, y0=0.0, on_bad_sample="skip")
    with pytest.raises(MPCValueError, match=r"^y_range must be a pair"):
        run_closed_loop(Recorder(), Echo(), 0.0, duration=0.05, y0=0.0, y_range=(5.0, 1.0))
    # a bad first measurement has nothing to hold (a bad y0 argument is an argument error)
    blind = Echo()
    blind.measure = lambda: math.nan
    with pytest.raises(BadMeasurementError, match=r"sample 0 .*no estimate"):
        run_closed_loop(Recorder(), blind, 0.0, duration=0.05)
    with pytest.raises(MPCValueError, match=r"^y0 must be a finite"):
        run_closed_loop(Recorder(), Echo(), 0.0, duration=0.05, y0=math.nan)


def test_bad_samples_are_exported_to_csv(tmp_path):
    traj = run_closed_loop(Recorder(), Glitchy(Echo(), at=[2]), 0.0, duration=0.04, y0=0.0)
    rows = list(csv.reader(traj.to_csv(tmp_path / "t.csv").open()))
    assert rows[0][-1] == "bad" and [r[-1] for r in rows[1:]] == ["0.0", "0.0", "1.0", "0.0"]


@pytest.mark.parametrize("make", [
    lambda sr: DMC(sr, p=10, m=3, lam=1.0),
    lambda sr: ClippedDMC(sr, p=10, m=3, lam=1.0, constraints=BENCH_CONSTRAINTS, u0=5.0),
    lambda sr: ConstrainedDMC(sr, p=10, m=3, lam=1.0, constraints=BENCH_CONSTRAINTS, u0=5.0),
])
def test_a_controller_refuses_a_loop_at_another_sampling_period_than_its_model(make):
    ctrl = make(integrating_plant().model(N=30))            # model at Ts = 0.01 s
    assert ctrl.model.Ts == 0.01
    with pytest.raises(MPCValueError, match=r"^Ts = 0\.02 s .*controller\.Ts = 0\.01 s"):
        run_closed_loop(ctrl, integrating_plant(), 100.0, Ts=0.02, duration=0.1)
    assert ctrl.u_prev == ctrl.u0                              # nothing ran
    traj = run_closed_loop(ctrl, integrating_plant(), 100.0, Ts=0.01, duration=0.1)
    assert traj.t.size == 10
    run_closed_loop(PD(kp=0.1, Ts=0.02), integrating_plant(), 100.0, Ts=0.02, duration=0.1)  # its own Ts


def test_trajectory_is_frozen_read_only_and_exports(tmp_path):
    traj = run_closed_loop(Recorder(), Echo(), [1.0, 2.0], y0=0.0, label="rec")
    with pytest.raises(dataclasses.FrozenInstanceError):
        traj.Ts = 1.0
    with pytest.raises(ValueError, match="read-only"):
        traj.y[0] = 3.0
    path = traj.to_csv(tmp_path / "t.csv")
    rows = list(csv.reader(path.open()))
    assert rows[0] == ["t_s", "y_mm", "u_V", "w_mm", "solve_time_s"]
    assert [float(x) for x in rows[2][:4]] == [0.01, 100.0, 2.0, 2.0]
    fig = traj.plot()
    assert isinstance(fig, matplotlib.figure.Figure) and len(fig.axes) == 2
    np.testing.assert_array_equal(traj.e, traj.w - traj.y)


def test_runner_validation():
    with pytest.raises(MPCTypeError, match=r"\bcontroller\b"):
        run_closed_loop(object(), Echo(), 0.0, duration=1.0)
    with pytest.raises(MPCTypeError, match=r"\bplant\b"):
        run_closed_loop(Recorder(), object(), 0.0, duration=1.0)
    with pytest.raises(MPCValueError, match=r"\bTs\b"):
        run_closed_loop(Recorder(), Echo(), 0.0, Ts=0.0, duration=1.0)
    with pytest.raises(MPCValueError, match=r"\bduration\b"):
        run_closed_loop(Recorder(), Echo(), 0.0, duration=-1.0)
    with pytest.raises(MPCValueError, match=r"\breference\b"):
        run_closed_loop(Recorder(), Echo(), [np.nan], y0=0.0)

    class NaNController:
        def step(self, y, w):
            return math.nan

    with pytest.raises(MPCValueError, match="non-finite"):
        run_closed_loop(NaNController(), Echo(), 0.0, duration=0.02, y0=0.0)
    with pytest.raises(MPCValueError, match="same length"):
        Trajectory(t=[0.0], y=[0.0, 1.0], u=[0.0], w=[0.0], solve_time=[0.0], Ts=0.01, u_init=0.0)
