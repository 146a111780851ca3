"""Command line of the project: ``pneumatic-mpc`` (also ``python -m mpc``).

Subcommands are added as the work lands; each one is a thin wrapper over a library function.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Sequence

__all__ = ["main", "build_parser"]


def _cmd_demo(args: argparse.Namespace) -> int:
    from plant.demo import run_bench_demo

    path = run_bench_demo(Path(args.out))
    print(f"bench demo written to {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``pneumatic-mpc``."""
    parser = argparse.ArgumentParser(
        prog="pneumatic-mpc",
        description="Identification and DMC/MPC of a pneumatic rodless cylinder.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress at INFO level")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="run the main job and write a report folder")
    demo.add_argument("--out", default="report", help="output folder (default: report)")
    demo.set_defaults(func=_cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``pneumatic-mpc``; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING)
    try:
        return int(args.func(args))
    except (ValueError, TypeError, OSError) as exc:
        print(f"pneumatic-mpc: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
