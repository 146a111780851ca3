"""The controller's end: every controller runs over the OPC UA link, with the UDP runner's
statistics and safe stop, and a restarted server is resumed only on a fresh measurement."""

from __future__ import annotations

import time

import numpy as np
import pytest

from _link_cases import PASSWORD, USER, serve
from link.opcua import BenchStatus, ClientSettings, Credentials, OpcUaBenchServer, OpcUaLink, ServerSettings
from mpc import PD, run_closed_loop
from mpc.loop.remote import RemoteTrajectory, run_link
from plant import CylinderParams, PneumaticCylinder


def _pd() -> PD:
    return PD(kp=0.1, kd=0.002, u0=5.0, u_min=0.0, u_max=10.0, Ts=0.01)


#: Bounds against a hang, not figures: a request (and the first measurement) may be slow on a loaded host.
HANG_GUARD_S = 60.0


def _link(served) -> OpcUaLink:
    return OpcUaLink(ClientSettings(served.endpoint, served.root / "client", USER, PASSWORD,
                                    request_timeout=HANG_GUARD_S))


def _until(condition, timeout: float) -> bool:
    """Poll ``condition`` (the promise is the condition, the timeout only bounds the test)."""
    end = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > end:
            return False
        time.sleep(0.01)
    return True


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    s = serve(tmp_path_factory.mktemp("opcua-client"))
    yield s
    s.server.stop()


def test_a_controller_runs_over_the_link_with_the_udp_runners_statistics(served):
    applied = served.server.bench.applied_count
    with _link(served) as link:
        # max_losses: a loaded host may miss samples; the promise here is the statistics, not the stop
        traj = run_link(_pd(), link, 150.0, 0.8, Ts=0.01, label="opcua", max_losses=100_000,
                        connect_timeout=HANG_GUARD_S)
    assert isinstance(traj, RemoteTrajectory) and traj.t.size == 80
    assert traj.latency is not None and np.all(np.isfinite(traj.latency))
    assert not traj.link.safe_stop and traj.link.first_index > 0
    assert served.server.bench.applied_count > applied
    m = traj.metrics()
    assert np.isfinite(m.latency_median) and np.isfinite(m.latency_p99)


def test_the_link_satisfies_the_plant_protocol(served):
    with _link(served) as link:
        y0 = link.measure()
        applied = served.server.bench.applied_count
        traj = run_closed_loop(_pd(), link, 150.0, Ts=0.01, duration=0.2)
    assert np.isfinite(y0) and traj.t.size == 20
    # step(u) answers the next sample's position, or NaN when none came within 2 Ts (a loaded host
    # may miss one): every answer is one or the other, and the commands reached the bench
    finite = np.isfinite(traj.y)
    assert finite.any() and np.isnan(traj.y[~finite]).all()
    assert np.all((traj.y[finite] >= 0.0) & (traj.y[finite] <= 500.0))
    assert served.server.bench.applied_count > applied


def test_a_silent_bench_ends_the_run_in_a_safe_stop(tmp_path):
    s = serve(tmp_path, max_samples=150)
    try:
        with _link(s) as link:
            traj = run_link(_pd(), link, 150.0, 5.0, Ts=0.01, max_losses=10, connect_timeout=HANG_GUARD_S)
            assert traj.link.safe_stop and traj.t.size < 500
            assert _until(lambda: s.server.bench.safe, 120.0)
            assert link.read("Status") == BenchStatus.SAFE_STOP.value
    finally:
        s.server.stop()


def test_after_a_server_restart_the_link_resumes_only_on_a_fresh_measurement(tmp_path):
    s = serve(tmp_path)
    port = s.server.port
    link = _link(s)
    try:
        link.connect(HANG_GUARD_S)
        s.server.stop()
        assert _until(lambda: link.reconnections == 1, 120.0)
        assert link.latest is None and not link.buffer
        restarted = time.monotonic_ns()
        settings = ServerSettings(tmp_path / "server", Credentials(USER, PASSWORD), port=port)
        s2 = OpcUaBenchServer(PneumaticCylinder(CylinderParams(), x0=0.1), settings).start(timeout=180.0)
        try:
            assert _until(lambda: link.latest is not None, 180.0)
            fresh = link.latest
            assert fresh.timestamp_ns > restarted and fresh.index <= s2.bench.k   # the new bench's sample
            assert link.reconnections == 1
        finally:
            s2.stop()
    finally:
        link.close()
