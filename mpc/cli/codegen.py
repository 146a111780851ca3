"""``pneumatic-mpc codegen``: the C code of a DMC or constrained DMC (:mod:`mpc.codegen`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from identification import identify_plant

from ..codegen.controller import CONSTRAINT_PRESETS, generate_controller
from ..experiments.solver_benchmark import LINEAR_MODEL
from .common import bench, out_dir
from .options import TS_RANGE, horizon, nonneg_float, sampling_period, seed

__all__ = ["add_parser"]


def _run(args: argparse.Namespace) -> int:
    """Identify (or take the linear model) and write the C folder."""
    if args.m > args.p:   # before the identification
        raise ValueError(f"--m must be <= --p (the control horizon within the prediction horizon), "
                         f"got --m {args.m} and --p {args.p}")
    out_dir(args.out)
    if args.model == "linear":
        model = LINEAR_MODEL.step_response(100, args.Ts)
    else:
        model = identify_plant(bench(0.25), Ts=args.Ts, seed=args.seed).step_response
    folder = generate_controller(model, args.out, p=args.p, m=args.m, lam=args.lam, constraints=args.constraints,
                                 qp_solver=args.qp_solver)
    print(f"C code written to {Path(folder).resolve()}: `make` there builds it; README.md says how to call it")
    return 0


def add_parser(sub: Any) -> None:
    """Add ``codegen`` to the subcommands ``sub`` of the main parser."""
    cg = sub.add_parser("codegen", help="write the C code of a DMC controller",
                        description="Write a folder of C sources (make + gcc) of the paper's DMC or the "
                                    "constrained DMC, with a README on calling it from C.")
    cg.add_argument("--out", required=True, help="output folder")
    cg.add_argument("--p", type=horizon, default=20, help="prediction horizon (default 20)")
    cg.add_argument("--m", type=horizon, default=20, help="control horizon (default 20)")
    cg.add_argument("--lam", type=nonneg_float, default=80.0, help="move weight lambda (default 80)")
    cg.add_argument("--constraints", choices=sorted(CONSTRAINT_PRESETS), default="bench",
                    help="none: DMC (eq 21, clipped to 0-10 V); bench: constrained DMC with the bench limits")
    cg.add_argument("--qp-solver", choices=("osqp", "dual_active_set"), default="osqp",
                    help="the constrained step's QP in C: osqp (OSQP's generated code, default) or "
                         "dual_active_set (this project's C dual active-set method, exact; its Python twin is DAQP)")
    cg.add_argument("--model", choices=("bench", "linear"), default="bench",
                    help="bench: identify the simulated bench (default); linear: the lagged integrator")
    cg.add_argument("--Ts", type=sampling_period, default=0.01,
                    help=f"sampling period, {TS_RANGE[0]:g}-{TS_RANGE[1]:g} s (default 0.01)")
    cg.add_argument("--seed", type=seed, default=0, help="seed of the identification experiment (default 0)")
    cg.add_argument("-q", "--quiet", action="store_true", help="print only where the folder is")
    cg.set_defaults(func=_run)
