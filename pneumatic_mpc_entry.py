"""The ``pneumatic-mpc`` command's entry point.

A top-level module apart from the packages, so that Ctrl-C at any moment, also while numpy,
CasADi and the project's modules are still being imported (a second or more on a cold start),
ends the command with status 130 and "interrupted" instead of a traceback; once the command
runs, :func:`mpc.cli.main` handles Ctrl-C the same way.
"""

from __future__ import annotations

import sys
from typing import Sequence

__all__ = ["main"]


def main(argv: Sequence[str] | None = None) -> int:
    """Run :func:`mpc.cli.main`; 130 with "interrupted" on Ctrl-C, the import included.

    Parameters
    ----------
    argv : sequence of str, optional
        Command-line arguments; default ``sys.argv[1:]``.
    """
    try:
        from mpc.cli import main as cli_main

        return int(cli_main(None if argv is None else list(argv)))
    except KeyboardInterrupt:
        print("pneumatic-mpc: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
