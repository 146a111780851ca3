"""Argument types and the options most subcommands share.

Every type is built on the library's checks (:mod:`mpc._validation`, bound from
:class:`plant.checks.ArgumentChecks`): one message and one range per kind of argument, and
argparse names the option ("argument --Ts: ...").
"""

from __future__ import annotations

import argparse
from typing import Any, Callable

from ..experiments.sweep import MAX_WORKERS
from .._validation import (
    MAX_COUNT, MAX_ORDER, SAMPLING_PERIOD_RANGE, check_duration, check_horizon, check_in_range, check_int_in_range,
    check_nonneg, check_nonneg_int, check_period, check_positive, check_positive_int,
)

__all__ = [
    "TS_RANGE", "MAX_DURATION", "option", "int_at_most", "float_at_most", "positive_float", "nonneg_float", "rate",
    "nonneg_int", "positive_int", "count", "workers", "order", "horizon", "sampling_period", "duration", "seed",
    "port", "add_common", "add_report_command", "REFERENCE_HELP", "MAX_PORT",
]

#: Sampling periods the commands accept (s): the bench's physics (:mod:`mpc._validation`).
TS_RANGE = SAMPLING_PERIOD_RANGE

#: Longest run or experiment a command accepts (s): an hour of simulated bench.
MAX_DURATION = 3600.0

#: Largest UDP/TCP port number.
MAX_PORT = 65535


def option(check: Callable[[str, Any], Any], convert: Callable[[str], Any], expected: str) -> Callable[[str], Any]:
    """An argparse type: ``convert`` the text, then ``check("the value", value)``.

    Parameters
    ----------
    check : callable
        ``check(name, value) -> value``, one of the library's checks; its ``ValueError`` or
        ``TypeError`` becomes argparse's message.
    convert : callable
        ``convert(text) -> value`` (``int``, ``float``).
    expected : str
        What the option takes, for a text that does not convert ("a number > 0").
    """

    def parse(text: str) -> Any:
        """The option's value, converted and checked, or argparse's error.

        Parameters
        ----------
        text : str
            The text given on the command line.
        """
        try:
            value = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
        try:
            return check("the value", value)
        except (ValueError, TypeError) as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = expected       # argparse's "invalid <name> value" for a failed conversion
    return parse


def int_at_most(high: int, expected: str, low: int = 1) -> Callable[[str], int]:
    """An integer option in ``[low, high]`` (default low 1).

    Parameters
    ----------
    high : int
        Largest value.
    expected : str
        What the option takes ("a number of samples").
    low : int, optional
        Smallest value. Default 1.
    """
    return option(lambda n, v: check_int_in_range(n, v, low, high), int, expected)


def float_at_most(high: float, unit: str, expected: str) -> Callable[[str], float]:
    """A number option in ``[0, high]``, ``unit`` named in the message.

    Parameters
    ----------
    high : float
        Largest value.
    unit : str
        Unit of the value ("ms").
    expected : str
        What the option takes ("a delay in ms").
    """
    return option(lambda n, v: check_in_range(n, v, 0.0, high, unit=unit), float, expected)


positive_float = option(check_positive, float, "a number > 0")
nonneg_float = option(check_nonneg, float, "a number >= 0")
rate = option(lambda n, v: check_in_range(n, v, 0.0, 1.0), float, "a rate in [0, 1]")
nonneg_int = option(check_nonneg_int, int, "an integer >= 0")
positive_int = option(check_positive_int, int, "an integer >= 1")
count = int_at_most(MAX_COUNT, "a count, an integer >= 1")
workers = int_at_most(MAX_WORKERS, "a number of workers", low=0)
order = int_at_most(MAX_ORDER, "a model order")
horizon = option(check_horizon, int, "a horizon in samples")
sampling_period = option(check_period, float, "a sampling period in s")
duration = option(lambda n, v: check_duration(n, v, MAX_DURATION), float, "a duration in s")
seed = int_at_most(2**32 - 1, "a seed, an integer >= 0", low=0)
port = int_at_most(MAX_PORT, "a port in [0, 65535]", low=0)


def add_common(p: argparse.ArgumentParser, out_default: str, duration_help: str | None) -> None:
    """Add the report options: ``--out``, ``--seed``, ``--duration`` (if ``duration_help``),
    ``--Ts``, ``-q`` and ``-v``.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand's parser.
    out_default : str
        Default output folder.
    duration_help : str or None
        Help of ``--duration``; None: no ``--duration`` option.
    """
    p.add_argument("--out", default=out_default, metavar="DIR",
                   help=f"output folder, created if missing (default: {out_default})")
    p.add_argument("--seed", type=seed, default=0,
                   help="seed of the identification experiment (default: 0)")
    if duration_help is not None:
        p.add_argument("--duration", type=duration, default=None, metavar="SECONDS",
                       help=f"{duration_help}; at most {MAX_DURATION:g} s")
    p.add_argument("--Ts", type=sampling_period, default=0.01, metavar="SECONDS",
                   help=f"sampling period, {TS_RANGE[0]:g}-{TS_RANGE[1]:g} s (default: 0.01)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    p.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS,
                   help="log progress at INFO level and show tracebacks on failure")

#: Help of ``--duration`` where it scales the paper's reference (demo, trials).
REFERENCE_HELP = ("length of the paper's reference in s; its six plateaus are scaled to fit "
                  "(default: 15, i.e. 2.5 s plateaus)")


def add_report_command(sub: Any, name: str, run: Callable[[argparse.Namespace], int], *, help: str,
                       description: str, out: str, duration_help: str | None) -> argparse.ArgumentParser:
    """Add a subcommand that writes a report folder: its parser, with the report options
    (:func:`add_common`), run by ``run``; the caller adds its own options.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the main parser.
    name : str
        The subcommand.
    run : callable
        ``run(args) -> exit code``.
    help, description : str
        One line for the command list; a paragraph for the subcommand's ``--help``.
    out : str
        Default output folder.
    duration_help : str or None
        Help of ``--duration``; None: no ``--duration`` option.
    """
    parser = sub.add_parser(name, help=help, description=description)
    add_common(parser, out, duration_help)
    parser.set_defaults(func=run)
    return parser
