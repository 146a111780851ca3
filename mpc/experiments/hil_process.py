"""The bench server and the fault proxy in a child process, as a real bench would be.

In one process the server, the proxy and the controller share one interpreter lock: a
controller step that holds it (a CasADi solve) delays the bench's clock and the link. The
child (``python -m mpc.experiments.hil_process``, a plain subprocess: nothing of the
parent's ``__main__`` is re-imported) runs the server on its main thread and the proxy on a
second one. Parent and child talk over the child's stdin/stdout in length-prefixed pickles
(trusted: the parent wrote the child): settings in; the addresses out; ``stop`` in (or the
parent's stdin closing); the server's report and the proxy's counts out.
"""

from __future__ import annotations

import os
import pickle
import select
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, BinaryIO

from plant import CylinderParams, PneumaticCylinder
from link.udp.proxy import FaultProxy
from link.udp.server import BenchServer

__all__ = ["BenchProcess"]

_LEN = struct.Struct("!I")


def _send(stream: BinaryIO, obj: Any) -> None:
    data = pickle.dumps(obj)
    stream.write(_LEN.pack(len(data)) + data)
    stream.flush()


def _recv(stream: BinaryIO) -> Any:
    head = stream.read(_LEN.size)
    if len(head) < _LEN.size:
        raise EOFError("the other side closed the pipe")
    return pickle.loads(stream.read(_LEN.unpack(head)[0]))


def _child() -> None:
    cfg = _recv(sys.stdin.buffer)
    server_kw = dict(cfg["server_kw"])
    srv = BenchServer(PneumaticCylinder(CylinderParams(), x0=server_kw.pop("x0")), **server_kw)
    proxy = FaultProxy(srv.address, **cfg["proxy_kw"]).start()
    out = sys.stdout.buffer
    try:
        _send(out, (srv.address, proxy.address))

        def watch() -> None:                 # "stop" (any bytes) or EOF from the parent ends the run
            try:                             # (unbuffered: a run ended by the client's BYE leaves this
                os.read(stdin_fd, 4096)      # thread blocked, which a buffered read's lock would turn
            except OSError:                  # into a fatal error at interpreter shutdown)
                pass
            srv._stop.set()

        stdin_fd = sys.stdin.buffer.fileno()

        threading.Thread(target=watch, daemon=True).start()
        report = srv.serve(max_samples=cfg["max_samples"])
    finally:
        proxy.stop()
        srv.stop()
    _send(out, (report, proxy.counts))


class BenchProcess:
    """Server and proxy in a child process (module docstring).

    Parameters
    ----------
    server_kw : dict
        ``x0`` (m) and the keyword arguments of :class:`link.udp.server.BenchServer`
        (``Ts``, ``key``, ``watchdog``, ``du_max``).
    proxy_kw : dict
        Keyword arguments of :class:`link.udp.proxy.FaultProxy` but ``upstream``.
    max_samples : int
        Upper bound of the server's run (samples).
    """

    def __init__(self, server_kw: dict, proxy_kw: dict, max_samples: int) -> None:
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parents[2])       # the folder holding plant/ and mpc/
        env["PYTHONPATH"] = os.pathsep.join([root] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
        self._proc = subprocess.Popen([sys.executable, "-m", "mpc.experiments.hil_process"],
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)
        _send(self._proc.stdin, {"server_kw": dict(server_kw), "proxy_kw": dict(proxy_kw),
                                 "max_samples": int(max_samples)})

    def _wait_readable(self, timeout: float) -> bool:
        ready, _, _ = select.select([self._proc.stdout], [], [], timeout)
        return bool(ready)

    def wait_ready(self, timeout: float = 60.0) -> tuple[str, int]:
        """Wait for the child's addresses; return the proxy's (where the client sends).

        Parameters
        ----------
        timeout : float, optional
            Seconds to wait (interpreter start, imports, loading the compiled plant).
            Default 60.
        """
        if not self._wait_readable(timeout):
            self.stop(timeout=1.0)
            raise TimeoutError(f"the bench process did not start within {timeout} s")
        self.server_address, self.proxy_address = _recv(self._proc.stdout)
        return self.proxy_address

    def stop(self, timeout: float = 10.0) -> tuple[Any, dict] | None:
        """Ask the child to stop, collect ``(ServerReport, proxy counts)`` and reap it.

        Parameters
        ----------
        timeout : float, optional
            Seconds to wait for the report before the child is killed. Default 10.
        """
        result = None
        try:
            try:
                _send(self._proc.stdin, "stop")
                self._proc.stdin.close()
            except (OSError, ValueError):
                pass
            end = time.monotonic() + timeout
            while result is None and time.monotonic() < end and self._wait_readable(end - time.monotonic()):
                try:
                    result = _recv(self._proc.stdout)
                except EOFError:
                    break
        finally:
            try:
                self._proc.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait(timeout=2.0)
            self._proc.stdout.close()
        return result


if __name__ == "__main__":
    _child()
