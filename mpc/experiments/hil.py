"""Hardware in the loop on loopback: the bench server, the fault proxy and
:func:`mpc.loop.remote.run_remote` in one process, compared with the same controller in process.

:func:`run_hil` starts a :class:`link.udp.server.BenchServer` and a
:class:`link.udp.proxy.FaultProxy` in threads on 127.0.0.1 (ports from the OS unless
given), runs the controller over the link, stops both and runs a fresh controller of the
same kind against a fresh bench with :func:`mpc.run_closed_loop` (the in-process
baseline). The bench's own log gives the truth the controller could not see: the position
measured at each sample (``bench.y``, where the controller may have had an estimate) and
the command in force (``bench.u``, where a lost command was held).

The figures of the targets are in ``docs/hil.md``.
"""

from __future__ import annotations

import csv
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from plant import CylinderParams, PneumaticCylinder
from link.udp.protocol import DEFAULT_COPIES, MAX_SAMPLES, PacketCodec, check_link_period, new_key
from link.udp.proxy import FaultProxy
from link.udp.server import BenchServer
from link.udp.valve import DEFAULT_MISSING

from .._validation import check_real
from ..loop import presets
from ..loop.actuation import check_offset
from ..loop.closed_loop import Trajectory, run_closed_loop
from ..step_response import delayed
from ..constraints import BENCH_CONSTRAINTS, Constraints
from ..errors import MPCValueError
from ..report import ReportFolder, position_command_axes
from ..loop.remote import RemoteTrajectory, run_remote
from .comparison import ComparisonRow, _row
from .hil_process import BenchProcess

__all__ = ["CONTROLLERS", "MIN_SAMPLES", "check_hil_duration", "make_controller", "HILResult", "run_hil", "run_over_link",
           "serve_bench", "write_report", "in_process_baselines"]

CONTROLLERS = ("pd", "dmc", "cdmc", "nmpc")


def make_controller(name: str, model: Any = None, *, Ts: float = 0.01, jit: bool = False,
                    params: Any = None, actuation_offset: float = 0.0) -> Any:
    """A fresh controller of the project that works from the measured position.

    Parameters
    ----------
    name : {"pd", "dmc", "cdmc", "nmpc"}
        The presets of :func:`mpc.loop.presets.make_controller`: the PD baseline, the paper's
        DMC clipped to the bench's voltage range, the constrained DMC
        (:data:`mpc.BENCH_CONSTRAINTS`, OSQP) or the NMPC on an EKF estimate (position only:
        the link carries no state).
    model : StepResponse, optional
        Step response for ``dmc``/``cdmc`` (required for them).
    Ts : float, optional
        Sampling period (s). Default 0.01.
    jit : bool, optional
        JIT-compile the NMPC. Default False.
    params : plant.CylinderParams, optional
        Bench parameters of the NMPC and EKF; default ``CylinderParams()``.
    actuation_offset : float, optional
        The bench's actuation offset ``D`` (s) the controller's model must know
        (:mod:`mpc.loop.actuation`): the DMC family predicts with
        :func:`mpc.step_response.delayed` of ``model``, the NMPC advances its start by ``D``
        and its EKF splits each sample there (``NonlinearMPC(actuation_offset=D)``). Default 0.
        PD has no model.
    """
    if not isinstance(name, str) or name not in CONTROLLERS:
        raise MPCValueError(f"controller must be one of {', '.join(CONTROLLERS)}, got {name!r}")
    if actuation_offset and name in ("dmc", "cdmc") and model is not None:
        model = delayed(model, check_offset(actuation_offset, model.Ts))
    # the DMC family's period is its model's (its one owner); PD's and the NMPC's are given
    options = {"actuation_offset": actuation_offset} if name == "nmpc" and actuation_offset else {}
    return presets.make_controller(name, model, Ts=Ts if name in ("pd", "nmpc") else None, jit=jit, params=params,
                                   **options)


@dataclass(frozen=True)
class HILResult:
    """One remote run, the bench's log of it and the in-process baseline.

    Attributes
    ----------
    remote : RemoteTrajectory
        What the controller saw and sent.
    bench : Trajectory or None
        The same samples as the bench saw them: measured position and the command in force
        (None when the server ran in another process).
    baseline : Trajectory or None
        The same controller in process (:func:`mpc.run_closed_loop`).
    server : link.udp.server.ServerReport or None
        The server's counters and log (None when it ran in another process).
    proxy : dict
        Faults the proxy applied, per direction.
    constraints : Constraints
        Limits the violations are counted against.
    baseline_offset : Trajectory or None
        With an actuation offset ``D > 0``: the link's controller in process with the same
        offset (:func:`mpc.run_closed_loop` ``actuation_offset = D``), what a deterministic
        link reproduces; None otherwise.
    """

    remote: RemoteTrajectory
    bench: Trajectory | None
    baseline: Trajectory | None
    server: Any
    proxy: dict
    constraints: Constraints
    baseline_offset: Trajectory | None = None

    def rows(self) -> list[ComparisonRow]:
        """Tracking and violation figures: in process, remote (controller's view), bench."""
        c = self.constraints
        out = [] if self.baseline is None else [_row("in process", self.baseline, c, 0)]
        if self.baseline_offset is not None:
            out.append(_row("in process, same actuation offset", self.baseline_offset, c, 0))
        out.append(_row("remote (controller's view)", self.remote, c, 0))
        if self.bench is not None:
            out.append(_row("remote (bench: measured y, applied u)", self.bench, c, 0))
        return out

    def summary_lines(self) -> list[str]:
        """The link and timing figures as Markdown bullet lines."""
        r, lk = self.remote, self.remote.link
        m = r.metrics()
        lines = [
            f"- samples: {r.t.size} at Ts = {r.Ts * 1e3:g} ms; safe stop: "
            + (f"yes, at sample {lk.safe_stop_sample}" if lk.safe_stop else "no"),
            f"- NaN commands sent: {int(np.sum(~np.isfinite(r.u)))}; non-finite controller outputs "
            f"replaced: {lk.nonfinite_commands}",
            f"- samples replaced by the guard: {lk.substituted} ({dict(lk.bad_samples)})",
            f"- client drops: {lk.drops}",
            f"- echo of the applied command (protocol v2): {lk.echo_corrections} fed back to the controller "
            f"(it differed from its last command); {lk.commands_not_applied} commands shown not applied; "
            f"moves sent beyond du_max from their basis: {self._moves_beyond_limit()}",
            f"- proxy faults: {self.proxy}",
            f"- latency (expected arrival -> command sent): median {m.latency_median * 1e3:.2f} ms, "
            f"p99 {m.latency_p99 * 1e3:.2f} ms, max {float(np.max(r.latency)) * 1e3:.2f} ms; "
            f"deadline misses {r.deadline_misses}",
        ]
        if lk.safe_stop:
            ok = np.flatnonzero(~np.asarray(r.substituted) & ~np.asarray(r.skipped))
            lines.append(f"- safe stop {lk.safe_stop_sample - int(ok[-1])} samples after the last valid "
                         f"measurement (sample {int(ok[-1])})")
        if self.server is not None and self.server.applied_at and self.server.watchdog_trips:
            a = self.server.applied_at[-1]
            neutral = np.flatnonzero(np.asarray(self.server.u)[a:] == 5.0)
            if neutral.size:
                lines.append(f"- the bench went neutral by its watchdog {int(neutral[0])} samples after "
                             "the last command it received")
        if self.server is not None:
            s = self.server
            lines.append(f"- server: {s.samples} samples, drops {s.drops}, late wake-ups {s.late_wakeups}, "
                         f"watchdog trips {s.watchdog_trips}, commands slew-limited {s.slew_limited}, "
                         f"late commands applied {s.late_applied}, ended by {s.ended_by}")
            if s.actuation_offset:
                lines.append(f"- actuation offset {s.actuation_offset * 1e3:g} ms: {s.late_actuations} commands "
                             "arrived after their instant and acted at their arrival")
        for label, base in (("in process", self.baseline), ("in process, same offset", self.baseline_offset)):
            if base is not None:
                b, h = base.metrics(), (self.bench or self.remote).metrics()
                view = "bench truth" if self.bench is not None else "controller's view"
                ratio = f"x{h.iae / b.iae:.2f}" if b.iae > 0 else "no ratio: the in-process IAE is 0"
                lines.append(f"- degradation against {label} ({view}): IAE {h.iae:.1f} vs {b.iae:.1f} mm·s "
                             f"({ratio}), SSE {h.sse:.2f} vs {b.sse:.2f} mm")
        return lines

    def _moves_beyond_limit(self) -> int:
        """Commands sent more than ``du_max`` away from the command they departed from."""
        r = self.remote
        if r.basis is None:
            return 0
        move = np.abs(np.asarray(r.u) - np.asarray(r.basis))
        return int(np.sum(move > self.constraints.du_max + 1e-9))

    def to_markdown(self) -> str:
        """The rows as a GitHub Markdown table."""
        head = ("| run | IAE mm·s | SSE mm | overshoot mm | u viol. | Δu viol. | y viol. "
                "| step median ms | step p99 ms |")
        lines = [head, "|" + "---|" * 9]
        for r in self.rows():
            lines.append(f"| {r.name} | {r.iae:.1f} | {r.sse:.2f} | {r.overshoot:.1f} | {r.u_violations} | "
                         f"{r.du_violations} | {r.y_violations} | {r.step_median_ms:.3f} | {r.step_p99_ms:.3f} |")
        return "\n".join(lines)

    def plot_latency(self, fig: Any) -> Any:
        """Histogram of the per-sample latency and of the controller's step time.

        Parameters
        ----------
        fig : matplotlib.figure.Figure
            Empty figure to draw on.
        """
        ax = fig.subplots()
        lat = np.asarray(self.remote.latency) * 1e3
        ax.hist(lat, bins=50, alpha=0.8, label="expected arrival -> command sent")
        ax.hist(np.asarray(self.remote.solve_time) * 1e3, bins=50, alpha=0.6, label="controller step")
        ax.axvline(self.remote.Ts * 1e3, color="k", ls="--", lw=1, label="Ts (deadline)")
        ax.set_xlabel("time [ms]")
        ax.set_ylabel("samples")
        ax.set_title(f"HIL latency ({self.remote.deadline_misses} deadline misses)", fontsize="medium")
        ax.legend(fontsize="small")
        fig.tight_layout()
        return fig

    def plot_trajectory(self, fig: Any) -> Any:
        """Bench position and commands, remote against in process.

        Parameters
        ----------
        fig : matplotlib.figure.Figure
            Empty figure to draw on.
        """
        ax_y, ax_u = position_command_axes(fig)
        r = self.remote
        ax_y.plot(r.t, r.w, "k--", lw=1, label="reference")
        if self.baseline is not None:
            ax_y.plot(self.baseline.t, self.baseline.y, lw=1, label="in process")
            ax_u.plot(self.baseline.t, self.baseline.u, lw=0.8, label="in process")
        shown = self.bench if self.bench is not None else r
        ax_y.plot(shown.t, shown.y, lw=1, label="remote (bench)" if self.bench is not None else "remote")
        sub = np.asarray(r.substituted)
        ax_y.plot(r.t[sub], r.y[sub], "x", ms=3, color="tab:red", label="guard's estimate")
        ax_u.plot(shown.t, shown.u, lw=0.8, label="remote")
        ax_y.legend(fontsize="small", loc="best")
        fig.tight_layout()
        return fig

    def write_csv(self, path: str | Path) -> Path:
        """Columns ``t, y, u, w`` (the controller's view) then ``y_bench, u_applied,
        substituted, latency`` (the bench columns are NaN when the server ran elsewhere).

        Parameters
        ----------
        path : str or pathlib.Path
            Destination, overwritten.
        """
        path = Path(path)
        r = self.remote
        b = self.bench if self.bench is not None else Trajectory(
            t=r.t, y=np.full(r.t.size, np.nan), u=np.full(r.t.size, np.nan), w=r.w,
            solve_time=r.solve_time, Ts=r.Ts, u_init=r.u_init)
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["t", "y", "u", "w", "y_bench", "u_applied", "substituted", "latency"])
            for row in zip(r.t, r.y, r.u, r.w, b.y, b.u, np.asarray(r.substituted, dtype=int), r.latency):
                w.writerow([repr(float(v)) if isinstance(v, float) else int(v) for v in row])
        return path


def _bench_trajectory(remote: RemoteTrajectory, server: Any) -> Trajectory:
    """The remote samples as the bench logged them (see :class:`HILResult`)."""
    k0, n = remote.link.first_index, remote.t.size
    ys, us = np.asarray(server.y), np.asarray(server.u)
    idx = np.arange(n) + k0
    y = ys[np.clip(idx - 1, 0, ys.size - 1)]
    u = np.where(idx < us.size, us[np.clip(idx, 0, us.size - 1)], np.asarray(remote.u))
    return Trajectory(t=remote.t, y=y, u=u, w=remote.w, solve_time=remote.solve_time, Ts=remote.Ts,
                      u_init=remote.u_init, label="bench", realtime=True, latency=remote.latency,
                      deadline_misses=remote.deadline_misses)


#: Fewest samples a HIL run may have: fewer leave no plateau to compare and no room for the
#: link's own guards (``max_losses`` and the bench's watchdog default to 10 samples).
MIN_SAMPLES = 10


def check_hil_duration(duration: Any, Ts: Any) -> float:
    """``duration`` as a float covering at least :data:`MIN_SAMPLES` samples of ``Ts`` and, with
    the bench's margin of 1000 samples, at most :data:`link.udp.protocol.MAX_SAMPLES`, or raise.

    Parameters
    ----------
    duration : float
        Length of a HIL run (s).
    Ts : float
        Its sampling period (s).
    """
    duration, Ts = check_real("duration", duration), check_link_period(check_real("Ts", Ts), MPCValueError)
    longest = (MAX_SAMPLES - 1000) * Ts
    if not MIN_SAMPLES * Ts - 1e-12 <= duration <= longest:
        raise MPCValueError(f"duration must be in [{MIN_SAMPLES * Ts:g}, {longest:g}] s ({MIN_SAMPLES} samples "
                            f"at least, at Ts = {Ts:g} s), got {duration:g} s")
    return duration


def _link_key(key: bytes | None, insecure: bool) -> bytes | None:
    """The key both ends of a run started here share: ``key``, else a fresh one, unless
    ``insecure``."""
    if insecure:
        if key is not None:
            raise MPCValueError("key and insecure=True contradict each other: pass one of them")
        return None
    key = new_key() if key is None else key
    PacketCodec(key)                      # a bad key fails here, not in the child process
    return key


def run_over_link(controller_factory: Callable[[], Any], server: tuple[str, int], reference: Any,
                  duration: float, *, Ts: float = 0.01, to_server: Any = None, to_client: Any = None,
                  seed: int = 0, key: bytes | None = None, max_losses: int = 10, x0: float = 0.1,
                  baseline: bool = True, cut_after: float | None = None, insecure: bool = False,
                  actuation_offset: float = 0.0, baseline_factory: Callable[[], Any] | None = None) -> HILResult:
    """Relay through a fault proxy to a running server, run the controller remotely, then
    (optionally) in process.

    Parameters
    ----------
    controller_factory : callable
        ``() -> controller``; called once for the remote run and once for the baseline.
    server : tuple of (str, int)
        The bench server's address.
    reference : callable, float or array_like
        Setpoints (mm), as for :func:`mpc.run_closed_loop`.
    duration : float
        Length of the run (s), at least 10 samples.
    Ts : float, optional
        Sampling period (s). Default 0.01.
    to_server, to_client : link.udp.proxy.Faults, optional
        Faults on commands and on measurements. Default none.
    seed : int, optional
        Seed of the proxy's faults. Default 0.
    key : bytes or None, optional
        The bench's shared key (required unless ``insecure``).
    max_losses : int, optional
        Consecutive bad samples before the client's safe stop. Default 10.
    x0 : float, optional
        Initial position of the baseline's bench (m). Default 0.1.
    baseline : bool, optional
        Also run in process. Default True.
    cut_after : float or None, optional
        Cut the link this many seconds into the run (None: never). Default None.
    insecure : bool, optional
        The bench runs without authentication. Default False.
    actuation_offset : float, optional
        The served bench's actuation offset (s), which the controller's model knows: the
        in-process runs use it (:func:`in_process_baselines`). Default 0.
    baseline_factory : callable or None, optional
        As for :func:`run_hil`.
    """

    duration = check_hil_duration(duration, Ts)
    offset = check_offset(actuation_offset, check_link_period(Ts))
    ctl = controller_factory()
    proxy = FaultProxy(server, to_server, to_client, seed=seed, key=key, cut_after=cut_after).start()
    try:
        remote = run_remote(ctl, proxy.address, reference, duration, Ts=Ts, key=key,
                            max_losses=max_losses, label="remote", insecure=insecure)
    finally:
        proxy.stop()
    base, same = in_process_baselines(controller_factory, baseline_factory, reference, duration, Ts, x0, offset,
                                      baseline)
    return HILResult(remote=remote, bench=None, baseline=base, server=None, proxy=proxy.counts,
                     constraints=BENCH_CONSTRAINTS, baseline_offset=same)


def run_hil(controller_factory: Callable[[], Any], reference: Any, duration: float, *, Ts: float = 0.01,
            to_server: Any = None, to_client: Any = None, seed: int = 0, key: bytes | None = None,
            max_losses: int = 10, watchdog: int = 10, x0: float = 0.1, baseline: bool = True,
            cut_after: float | None = None, bench_du_max: float | None = None,
            isolate: bool = True, insecure: bool = False, copies: int = DEFAULT_COPIES,
            actuation_offset: float = 0.0, baseline_factory: Callable[[], Any] | None = None,
            missing: str = DEFAULT_MISSING) -> HILResult:
    """Serve a fresh bench behind the fault proxy, run the controller over the link, and
    add the bench's log (and, optionally, the in-process baseline).

    Parameters
    ----------
    controller_factory : callable
        ``() -> controller``; called once for the remote run and once for the baseline.
    reference : callable, float or array_like
        Setpoints (mm).
    duration : float
        Length of the run (s), at least 10 samples.
    Ts : float, optional
        Sampling period (s). Default 0.01.
    to_server, to_client : link.udp.proxy.Faults, optional
        Faults on commands and on measurements. Default none.
    seed : int, optional
        Seed of the proxy's faults. Default 0.
    key : bytes or None, optional
        Shared key of the link; default None: a fresh random key both ends get (this
        function starts both).
    max_losses : int, optional
        Consecutive bad samples before the client's safe stop. Default 10.
    watchdog : int, optional
        Samples without a command before the server goes neutral. Default 10.
    x0 : float, optional
        Initial position of both benches (m). Default 0.1.
    baseline : bool, optional
        Also run in process. Default True.
    cut_after : float or None, optional
        Cut the link this many seconds into the run (None: never). Default None.
    bench_du_max : float or None, optional
        The server's slew limit (``BenchServer(du_max=...)``). Default None.
    isolate : bool, optional
        Run server and proxy in a child process (:mod:`mpc.experiments.hil_process`), so
        that the controller does not share the interpreter lock with the bench. Default
        True; False runs them as threads of this process (faster to start).
    insecure : bool, optional
        Run the link without authentication (``key`` must then be None). Default False.
    copies : int, optional
        Copies of every datagram both ends send (redundant sending,
        :mod:`link.udp.protocol`). Default 2.
    actuation_offset : float, optional
        The bench's actuation offset ``D`` (s; :mod:`link.udp.session`). Default 0: a command
        acts at its arrival. With ``D > 0`` the result also holds the in-process run with the
        same offset (``baseline_offset``).
    baseline_factory : callable or None, optional
        ``() -> controller`` of the zero-offset in-process baseline (a model that knows no
        offset); default ``controller_factory``.
    missing : {"hold", "continue"}, optional
        What the bench's valve does when no command has come by ``k·Ts + D``
        (``BenchServer(missing=...)``). Default :data:`link.udp.valve.DEFAULT_MISSING`.
    """
    duration = check_hil_duration(duration, Ts)
    offset = check_offset(actuation_offset, check_link_period(Ts))
    key = _link_key(key, insecure)
    ctl = controller_factory()            # built before the bench's clock starts (NMPC: seconds)
    server_kw = dict(x0=x0, Ts=Ts, key=key, watchdog=watchdog, du_max=bench_du_max, insecure=insecure, copies=copies,
                     actuation_offset=offset, missing=missing)
    proxy_kw = dict(to_server=to_server, to_client=to_client, seed=seed, key=key, cut_after=cut_after)
    bench = (_ProcessBench if isolate else _ThreadBench)(server_kw, proxy_kw, int(round(duration / Ts)) + 1000)
    try:
        address = bench.start()
        remote = run_remote(ctl, address, reference, duration, Ts=Ts, key=key, max_losses=max_losses,
                            label="remote", insecure=insecure, copies=copies)
        if remote.link.safe_stop:        # let the bench's own watchdog show on its log
            threading.Event().wait((watchdog + 5) * Ts)
    finally:
        report, counts = bench.stop()
    base, same = in_process_baselines(controller_factory, baseline_factory, reference, duration, Ts, x0, offset,
                                      baseline)
    return HILResult(remote=remote, bench=_bench_trajectory(remote, report), baseline=base,
                     server=report, proxy=counts, constraints=BENCH_CONSTRAINTS, baseline_offset=same)


def in_process_baselines(controller_factory: Callable[[], Any], baseline_factory: Callable[[], Any] | None,
                         reference: Any, duration: float, Ts: float, x0: float, offset: float,
                         baseline: bool = True) -> tuple[Trajectory | None, Trajectory | None]:
    """The in-process runs a link run is judged against: ``baseline_factory``'s controller
    (default ``controller_factory``) without offset, and with an offset ``D > 0`` the link's
    controller with the same offset (None otherwise; both None without ``baseline``).

    Parameters
    ----------
    controller_factory, baseline_factory : callable
        ``() -> controller`` of the link run and of the zero-offset baseline (None: the first).
    reference, duration, Ts, x0
        As for :func:`run_hil`.
    offset : float
        The actuation offset (s).
    baseline : bool, optional
        Run them at all. Default True.
    """
    if not baseline:
        return None, None
    def run(factory: Callable[[], Any], D: float, label: str) -> Trajectory:
        return run_closed_loop(factory(), PneumaticCylinder(CylinderParams(), x0=x0), reference, Ts=Ts,
                               duration=duration, label=label, actuation_offset=D)
    base = run(baseline_factory or controller_factory, 0.0, "in process")
    return base, (run(controller_factory, offset, "in process, same offset") if offset else None)


class _ThreadBench:
    """Server and proxy as threads of this process."""

    def __init__(self, server_kw: dict, proxy_kw: dict, max_samples: int) -> None:
        kw = dict(server_kw)
        self.srv = BenchServer(PneumaticCylinder(CylinderParams(), x0=kw.pop("x0")), **kw)
        self.proxy = FaultProxy(self.srv.address, **proxy_kw)
        self.max_samples = max_samples

    def start(self) -> tuple[str, int]:
        self.srv.start(max_samples=self.max_samples)
        self.proxy.start()
        return self.proxy.address

    def stop(self) -> tuple[Any, dict]:
        try:
            self.proxy.stop()
        finally:
            report = self.srv.stop(timeout=5.0)
        return report, self.proxy.counts


class _ProcessBench:
    """Server and proxy in a child process (:class:`~mpc.experiments.hil_process.BenchProcess`)."""

    def __init__(self, server_kw: dict, proxy_kw: dict, max_samples: int) -> None:
        self.proc = BenchProcess(server_kw, proxy_kw, max_samples)

    def start(self) -> tuple[str, int]:
        return self.proc.wait_ready()

    def stop(self) -> tuple[Any, dict]:
        result = self.proc.stop()
        if result is None:
            raise RuntimeError("the bench process ended without a report")
        return result


def serve_bench(port: int, duration: float | None = None, *, Ts: float = 0.01, key: bytes | None = None,
                x0: float = 0.1, watchdog: int = 10, host: str = "127.0.0.1", du_max: float | None = None,
                on_ready: Callable[[tuple[str, int]], None] | None = None, insecure: bool = False,
                actuation_offset: float = 0.0, missing: str = DEFAULT_MISSING) -> Any:
    """Serve a fresh default bench until ``duration`` or the peer's ``BYE`` (blocking).

    Parameters
    ----------
    port : int
        UDP port (0: from the OS; ``on_ready`` learns it).
    duration : float or None, optional
        Seconds to serve; None until ``BYE``.
    Ts : float, optional
        Sampling period (s). Default 0.01.
    key : bytes or None, optional
        Shared key (required unless ``insecure``: the client must have it).
    x0 : float, optional
        Initial position (m). Default 0.1.
    watchdog : int, optional
        Samples without a command before going neutral. Default 10.
    host : str, optional
        Address to bind. Default ``"127.0.0.1"``.
    du_max : float or None, optional
        Slew limit of the valve driver (V per sample). Default None.
    on_ready : callable, optional
        Called with the bound address before serving.
    insecure : bool, optional
        Serve without authentication. Default False.
    actuation_offset : float, optional
        The bench's actuation offset (s; :class:`~link.udp.server.BenchServer`). Default 0.
    missing : {"hold", "continue"}, optional
        The valve's rule for a sample without a command by ``k·Ts + D``
        (:class:`~link.udp.server.BenchServer`). Default :data:`link.udp.valve.DEFAULT_MISSING`.

    Returns
    -------
    link.udp.server.ServerReport
    """
    if key is None and not insecure:
        raise MPCValueError("key is required (the client needs it: link.udp.key); insecure=True serves "
                            "without authentication")
    srv = BenchServer(PneumaticCylinder(CylinderParams(), x0=x0), Ts, host=host, port=port, key=key,
                      watchdog=watchdog, du_max=du_max, insecure=insecure, actuation_offset=actuation_offset,
                      missing=missing)
    try:
        if on_ready is not None:
            on_ready(srv.address)
        return srv.serve(duration=duration)
    finally:
        srv.stop()



def write_report(result: HILResult, out: str | Path, title: str = "Hardware in the loop") -> list[Path]:
    """Write ``trajectory.csv``, ``metrics.csv``, ``summary.md``, ``latency.png`` and
    ``trajectory.png`` into ``out`` (created if missing), published whole
    (:class:`mpc.report.ReportFolder`: staged, ``summary.md`` last; files an earlier report
    listed and this one does not write are removed; a failure leaves the old report).

    Parameters
    ----------
    result : HILResult
        A finished run.
    out : str or pathlib.Path
        Folder.
    title : str, optional
        Heading of ``summary.md``.

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    from dataclasses import asdict

    from matplotlib.figure import Figure

    with ReportFolder(out, "summary.md") as stage:   # published whole, summary last; stale files cleared
        result.write_csv(stage / "trajectory.csv")
        rows = result.rows()
        with (stage / "metrics.csv").open("w", newline="") as fh:
            w = csv.writer(fh)
            keys = [k for k in asdict(rows[0]) if k != "name"]
            w.writerow(["run"] + keys + ["latency_median_s", "latency_p99_s", "deadline_misses"])
            for r in rows:
                tr = result.baseline if r.name == "in process" else result.remote
                m = tr.metrics()
                w.writerow([r.name] + [asdict(r)[k] for k in keys] + [m.latency_median, m.latency_p99,
                                                                       m.deadline_misses])
        _save(result.plot_latency(Figure(figsize=(7, 4))), stage / "latency.png")
        _save(result.plot_trajectory(Figure(figsize=(10, 6))), stage / "trajectory.png")
        text = "\n".join([f"# {title}", "", result.to_markdown(), "", *result.summary_lines(), "",
                          "![trajectory](trajectory.png)", "", "![latency](latency.png)", ""])
        (stage / "summary.md").write_text(text, encoding="utf-8")
    return [Path(out) / name for name in ("trajectory.csv", "metrics.csv", "latency.png", "trajectory.png",
                                          "summary.md")]


def _save(fig: Any, path: Path) -> Path:
    fig.savefig(path, dpi=100)
    return path
