"""What a controller run over a link shares, the UDP link (``hil``) and OPC UA (``opcua``)
alike: the controller factory of ``--controller`` and the report at the end."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any, Callable

from ..experiments.hil import make_controller, write_report
from .common import identify_bench, out_dir, use_jit
from .progress import Progress, identification_steps

__all__ = ["CONTROLLERS", "controller_factory", "finish"]

#: The controllers ``--controller`` offers.
CONTROLLERS = ("pd", "dmc", "cdmc", "nmpc")


def controller_factory(args: argparse.Namespace) -> Callable[..., Any]:
    """``(offset=0.0) -> controller`` of ``--controller`` whose model knows the bench's
    actuation offset (s; :func:`mpc.experiments.hil.make_controller`); dmc/cdmc identify the
    bench first (``--seed``).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options (``controller``, ``seed``, ``Ts``, ``jit``, ``quiet``).
    """
    model = None
    if args.controller in ("dmc", "cdmc"):
        with Progress(identification_steps(), "identification", args.quiet) as prog:
            model = identify_bench(args.seed, args.Ts, progress=prog).step_response
    jit = use_jit(args.jit) if args.controller == "nmpc" else False
    return lambda offset=0.0: make_controller(args.controller, model, Ts=args.Ts, jit=jit, actuation_offset=offset)


def finish(result: Any, args: argparse.Namespace, title: str, t0: float) -> int:
    """Write the run's report folder (``--out``) and print its table and summary.

    Parameters
    ----------
    result : HILResult
        The run.
    args : argparse.Namespace
        The parsed options (``out``).
    title : str
        Title of the report.
    t0 : float
        ``time.perf_counter()`` at the start of the command.
    """
    files = write_report(result, out_dir(args.out), title=title)
    print(result.to_markdown())
    print("\n".join(result.summary_lines()))
    print(f"report written to {Path(args.out).resolve()}/ ({len(files)} files; {time.perf_counter() - t0:.1f} s)")
    return 0
