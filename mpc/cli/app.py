"""The parser of ``pneumatic-mpc``, assembled from one module per subcommand group, and the
dispatch with its exit codes.

A new subcommand group is a module of this package with ``add_parser(sub)`` (a subcommand
that writes a report folder: :func:`mpc.cli.options.add_report_command`), listed in
:data:`SUBCOMMANDS`; its tables and pages go through :mod:`mpc.report`, its bars through
:mod:`mpc.cli.progress`."""

from __future__ import annotations

import argparse
import logging
import sys
from typing import Sequence

from . import adapt, bench, codegen, contour, demo, hil, identify, opcua, sweep, trials
from .common import PROG

__all__ = ["main", "build_parser", "SUBCOMMANDS"]

logger = logging.getLogger("mpc.cli")

#: The subcommand groups, in the order of ``pneumatic-mpc --help``: each module's
#: ``add_parser(sub)`` adds its subcommand(s), ``func`` being the command to run.
SUBCOMMANDS = (demo, identify, trials, bench, codegen, adapt, hil, opcua, sweep, contour)


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``pneumatic-mpc``."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Identification, DMC and constrained/nonlinear MPC of a simulated pneumatic "
                    "rodless cylinder, after Akyıldız, Karahan & Özsoy (2004).",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress at INFO level "
                        "and show tracebacks on failure")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for group in SUBCOMMANDS:
        group.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``pneumatic-mpc``; returns the process exit code.

    Bad options end in argparse's usage message and ``SystemExit(2)``; a ``ValueError`` or
    ``TypeError`` from the library (a rejected argument) prints its message and returns 2;
    any other failure prints its message and returns 1.

    Parameters
    ----------
    argv : sequence of str, optional
        Command-line arguments without the program name; default ``sys.argv[1:]``.

    Returns
    -------
    int
        0 on success, 1 on failure, 2 for an argument the library rejected.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(name)s: %(message)s")
    try:
        return int(args.func(args))
    except (ValueError, TypeError) as exc:
        if args.verbose:
            logger.exception("failed")
        print(f"{PROG} {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into e.g. `head`: stop quietly
        sys.stderr.close()
        return 1
    except KeyboardInterrupt:
        print(f"{PROG} {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - the CLI reports every failure and exits non-zero
        if args.verbose:
            logger.exception("failed")
        print(f"{PROG} {args.command}: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
