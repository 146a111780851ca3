"""The bench over OPC UA: serve it (:func:`serve_opcua`) and run a controller against a served
bench (:func:`run_over_opcua`), with the report of the UDP link (:class:`HILResult`,
:func:`mpc.experiments.hil.write_report`).

The link itself is :mod:`link.opcua`; the loop, guard, safe stop and statistics are those of
the UDP runner (:func:`mpc.loop.remote.run_link`). ``docs/opcua.md`` has the information model,
the security setup and the figures.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

from link.opcua import (BenchSettings, ClientSettings, Credentials, OpcUaBenchServer, OpcUaLink, ServerReport,
                        ServerSettings, read_password_file)
from plant import CylinderParams, PneumaticCylinder

from .._validation import check_real
from ..loop.closed_loop import run_closed_loop
from ..constraints import BENCH_CONSTRAINTS
from ..errors import MPCValueError
from ..loop.remote import run_link
from .hil import HILResult

__all__ = ["serve_opcua", "run_over_opcua", "credentials_from"]


def serve_opcua(settings: ServerSettings, duration: float | None = None, *, bench: BenchSettings | None = None,
                x0: float = 0.1, on_ready: Callable[[OpcUaBenchServer], None] | None = None) -> ServerReport:
    """Serve a fresh default bench over OPC UA until ``duration`` or an interrupt (blocking).

    Parameters
    ----------
    settings : link.opcua.ServerSettings
        PKI folder, credentials, port.
    duration : float or None, optional
        Seconds to serve; None: until interrupted.
    bench : link.opcua.BenchSettings, optional
        Sampling period, watchdog, slew limit. Default ``BenchSettings()``.
    x0 : float, optional
        Initial position (m). Default 0.1.
    on_ready : callable, optional
        Called with the server once it listens.

    Returns
    -------
    link.opcua.ServerReport
    """
    server = OpcUaBenchServer(PneumaticCylinder(CylinderParams(), x0=x0), settings, bench)
    return server.serve(duration, on_ready=on_ready)


def run_over_opcua(controller_factory: Callable[[], Any], settings: ClientSettings, reference: Any,
                   duration: float, *, max_losses: int = 10, x0: float = 0.1, baseline: bool = True,
                   label: str = "remote (OPC UA)", connect_timeout: float = 2.0) -> HILResult:
    """Run a controller against a served bench over OPC UA, then (optionally) in process.

    Parameters
    ----------
    controller_factory : callable
        ``() -> controller``; called once for the remote run and once for the baseline.
    settings : link.opcua.ClientSettings
        Endpoint, PKI folder, credentials, security policy, ``Ts``.
    reference : callable, float or array_like
        Setpoints (mm), as for :func:`mpc.run_closed_loop`.
    duration : float
        Length of the run (s), ``> 0``.
    max_losses : int, optional
        Consecutive bad samples before the client's safe stop. Default 10.
    x0 : float, optional
        Initial position of the baseline's bench (m). Default 0.1.
    baseline : bool, optional
        Also run in process. Default True.
    label : str, optional
        Name of the remote run. Default ``"remote (OPC UA)"``.
    connect_timeout : float, optional
        Seconds to wait for the first measurement once connected, in ``(0, 600]``
        (:func:`mpc.loop.remote.run_link`). Default 2.

    Returns
    -------
    HILResult
        ``bench`` and ``server`` are None (the server may run anywhere); ``proxy`` is empty.
    """
    duration = check_real("duration", duration)
    if duration <= 0:
        raise MPCValueError(f"duration must be > 0 s, got {duration}")
    ctl = controller_factory()            # built before connecting (the NMPC takes seconds)
    with OpcUaLink(settings) as link:
        remote = run_link(ctl, link, reference, duration, Ts=settings.Ts, max_losses=max_losses, label=label,
                          connect_timeout=connect_timeout)
    base = None
    if baseline:
        base = run_closed_loop(controller_factory(), PneumaticCylinder(CylinderParams(), x0=x0), reference,
                               Ts=settings.Ts, duration=duration, label="in process")
    return HILResult(remote=remote, bench=None, baseline=base, server=None, proxy={}, constraints=BENCH_CONSTRAINTS)


def credentials_from(user: str, password_file: str | Path, allow_anonymous: bool = True) -> Credentials:
    """:class:`link.opcua.Credentials` with the password read from a file.

    Parameters
    ----------
    user : str
        User name.
    password_file : str or pathlib.Path
        File whose first line is the password.
    allow_anonymous : bool, optional
        Accept anonymous read-only sessions. Default True.
    """
    return Credentials(user, read_password_file(password_file), allow_anonymous=allow_anonymous)
