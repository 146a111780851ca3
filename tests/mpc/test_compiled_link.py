"""The compiled controller told the applied command (``set_applied``, in C) as the Python one
is, and over the real UDP link. Needs gcc and make (skipped with the reason otherwise)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from link.udp.proxy import FaultProxy, Faults
from link.udp.server import BenchServer
from link.udp.virtual import VirtualLink
from mpc import BENCH_CONSTRAINTS, DMC, ConstrainedDMC, MPCValueError, StepResponse, run_closed_loop
from mpc.codegen import CompiledController, generate
from mpc.codegen.build import compiler_missing
from mpc.protocol import Controller
from mpc.step_response import delayed
from mpc.loop.remote import run_link, run_remote
from plant import CylinderParams, PneumaticCylinder

pytestmark = pytest.mark.skipif(compiler_missing() is not None,
                                reason=f"the generated C needs the system compiler: {compiler_missing()}")

TS = 0.01
KEY = b"c" * 32


def _model():
    i = np.arange(1, 61)
    return StepResponse(np.cumsum(2.0 * (1.0 - 0.8 ** i)), Ts=TS, integrating=True)


def _python(kind):
    if kind == "DMC":
        return DMC(_model(), p=20, m=5, lam=80.0, u0=5.0, u_min=0.0, u_max=10.0)
    return ConstrainedDMC(_model(), p=20, m=5, lam=80.0, constraints=BENCH_CONSTRAINTS, u0=5.0)


@pytest.fixture(scope="module", params=["DMC", "ConstrainedDMC"])
def twin(request, tmp_path_factory):
    kind = request.param
    cc = CompiledController(generate(_python(kind), tmp_path_factory.mktemp(kind)))
    return kind, cc


def _ref(t):
    return 100.0 if t < 0.3 else 180.0


def test_told_the_applied_commands_it_gives_the_python_controllers_commands(twin):
    """A plant that misses 30 % of the commands (holds the last one), both controllers told:
    the compiled commands equal the Python ones (to rounding; the C QP's tolerance for the
    constrained one, 1e-3 as for the codegen tests), and they differ from a run where neither is told."""
    kind, cc = twin
    tol = 1e-9 if kind == "DMC" else 1e-3        # (the C QP stops at its tolerance, as tests/mpc/test_codegen.py)
    for told in (True, False):
        cc.reset()
        py, rng = _python(kind), np.random.default_rng(5)
        plant = PneumaticCylinder(CylinderParams(), x0=0.1)
        y, applied, diffs, us = 100.0, 5.0, [], []
        for k in range(150):
            w = _ref(k * TS)
            u_c, u_p = cc.step(float(y), w), py.step(float(y), w)
            diffs.append(abs(u_c - u_p))
            if rng.random() >= 0.3:
                applied = u_c
            elif told:
                cc.set_applied(applied)
                py.set_applied(applied)
                assert cc.u_prev == py.u_prev == applied
            us.append(applied)
            y = plant.step(applied, TS)
        if told:
            assert max(diffs) <= tol
            told_us = us
        else:
            assert max(diffs) <= tol and not np.allclose(us, told_us)


def test_its_prediction_of_the_next_sample_is_the_python_controllers(twin):
    """The stand-in the loop's guards take for a lost sample (``predict_output``, in C) is the
    Python controller's, on the moving bench with commands lost and told, and a run of
    stand-ins fed back keeps the two together; None before the first step."""
    kind, cc = twin
    cc.reset()
    py, rng = _python(kind), np.random.default_rng(7)
    assert cc.predict_output() is None and py.predict_output() is None
    tol = 1e-9 if kind == "DMC" else 1e-2        # mm: the C QP's moves agree to 1e-3 V
    plant = PneumaticCylinder(CylinderParams(), x0=0.1)
    y, applied, diffs, moved = 100.0, 5.0, [], []
    for k in range(150):
        w = _ref(k * TS)
        if k and rng.random() < 0.2:          # a lost sample: both take the compiled stand-in
            y = cc.predict_output()
        u_c, u_p = cc.step(float(y), w), py.step(float(y), w)
        if rng.random() >= 0.2:
            applied = u_c
        else:
            cc.set_applied(applied)
            py.set_applied(applied)
        diffs.append(abs(cc.predict_output() - py.predict_output()))
        moved.append(abs(cc.predict_output() - y))
        y = plant.step(applied, TS)
    assert max(diffs) <= tol
    assert max(moved) > 1.0                   # the prediction moves with the piston


def test_set_applied_before_the_first_step_is_the_initial_command_and_bad_values_change_nothing(twin):
    kind, cc = twin
    cc.reset()
    cc.set_applied(6.0)
    assert cc.u_prev == 6.0
    cc.step(150.0, 150.0)
    before = cc.u_prev
    for bad in (math.nan, math.inf, -0.5, 10.5):
        with pytest.raises(MPCValueError, match="u must be"):
            cc.set_applied(bad)
        assert cc.u_prev == before
    assert cc.Ts == TS and isinstance(cc, Controller)            # the protocol every controller keeps


def test_the_compiled_controller_runs_over_the_real_link_with_lost_commands(twin):
    """Over UDP through a seeded proxy that loses 30 % of the commands (one copy each): the
    echo is fed back (``set_applied``), each move departs from the command the valve has,
    so the valve keeps the slew limit."""
    kind, cc = twin
    cc.reset()
    srv = BenchServer(PneumaticCylinder(CylinderParams(), x0=0.1), TS, key=KEY, copies=1)
    srv.start(max_samples=400)
    try:
        prx = FaultProxy(srv.address, Faults(loss=0.3), None, seed=3, key=KEY).start()
        try:
            tr = run_remote(cc, prx.address, _ref, duration=1.5, Ts=TS, key=KEY, copies=1)
        finally:
            prx.stop()
    finally:
        rep = srv.join()
        srv.stop()
    assert tr.t.size == 150 or tr.link.safe_stop          # (a host 10 samples behind: a safe stop)
    assert tr.link.echo_corrections >= 1 and tr.link.commands_not_applied >= 1
    echoed = np.isfinite(tr.applied) & ~tr.skipped
    assert np.array_equal(tr.basis[echoed], tr.applied[echoed])
    if kind == "ConstrainedDMC":       # (but where the bench's watchdog went neutral: a host too loaded)
        jumps = np.flatnonzero(np.abs(np.diff(rep.u)) > BENCH_CONSTRAINTS.du_max + 1e-9) + 1
        assert set(jumps.tolist()) <= set(rep.watchdog_at) | set(rep.safe_at)


class _Twin:
    """The compiled controller driving the loop, its Python twin told the same measurements
    and the same echoes; records how far their commands ever are apart."""

    def __init__(self, cc, py):
        self.cc, self.py, self.gap, self.told = cc, py, 0.0, 0

    @property
    def u_prev(self):
        return self.cc.u_prev

    def step(self, y, w):
        u = self.cc.step(y, w)
        self.gap = max(self.gap, abs(u - self.py.step(y, w)))
        return u

    def set_applied(self, u):
        self.cc.set_applied(u)
        self.py.set_applied(u)
        self.told += 1


def test_over_the_virtual_link_the_echo_reaches_it_as_it_reaches_the_python_controller(twin):
    """30 % of the commands lost, in virtual time (deterministic: no clock): the echoes the
    link feeds back keep the compiled controller on its Python twin's commands."""
    kind, cc = twin
    cc.reset()
    ctl = _Twin(cc, _python(kind))
    link = VirtualLink(PneumaticCylinder(CylinderParams(), x0=0.1), TS, to_server=Faults(loss=0.3), seed=3,
                       copies=1)
    tr = run_link(ctl, link, _ref, 1.5, Ts=TS)
    assert tr.link.echo_corrections == ctl.told >= 5
    assert ctl.gap <= (1e-9 if kind == "DMC" else 1e-3)


def test_generated_from_the_delayed_model_it_runs_the_offset_link_as_in_process_with_the_offset(tmp_path):
    """The compiled constrained DMC built from the delayed step response (D = 5 ms): over the
    virtual link with jittered packets, each command on time, the run equals the in-process
    loop with the same offset, bit for bit."""
    D = 0.005
    py = ConstrainedDMC(delayed(_model(), D), p=20, m=5, lam=80.0, constraints=BENCH_CONSTRAINTS, u0=5.0)
    lib = generate(py, tmp_path / "delayed")
    jitter = Faults(jitter_ms=1.5)
    link = VirtualLink(PneumaticCylinder(CylinderParams(), x0=0.1), TS, to_server=jitter, to_client=jitter, seed=1,
                       actuation_offset=D)
    tr = run_link(CompiledController(lib), link, _ref, 1.0, Ts=TS)
    assert link.report().late_actuations == 0
    same = run_closed_loop(CompiledController(lib), PneumaticCylinder(CylinderParams(), x0=0.1), _ref, Ts=TS,
                           duration=1.0, actuation_offset=D)
    assert np.array_equal(tr.y, same.y) and np.array_equal(tr.u, same.u)
