"""Deprecated alias of :mod:`mpc.cli.opcua` (the command line is a package, one module per
subcommand group); importing it warns, and it goes in the next release."""

from __future__ import annotations

import warnings

from .cli.opcua import CliHelpers, add_opcua_parser

__all__ = ["CliHelpers", "add_opcua_parser"]

warnings.warn("mpc.cli_opcua is deprecated; use mpc.cli.opcua", DeprecationWarning, stacklevel=2)
