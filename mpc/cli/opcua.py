"""``pneumatic-mpc opcua {serve,run,pki}``: the bench and a controller over OPC UA.

``serve`` serves the default bench at ``opc.tcp://127.0.0.1:PORT/`` (SignAndEncrypt; PKI
folder, one user who may write) and prints what a commissioning tool needs: the endpoint,
the security policies, the server certificate, the trusted folder and the node ids. It serves
until ``--duration`` or SIGINT (Ctrl-C) or SIGTERM, then closes the sessions, stops the server
within a bounded wait and prints what it served; exit status 0, or 1 if the server did not stop
within that bound (its connections were then aborted). ``run``
connects a controller to a served bench and writes the report of the UDP link's ``hil run``.
``pki`` creates a folder's own certificate and trusts peer certificates (copies them into
``trusted/``). ``docs/opcua.md`` walks through the setup.

The shared pieces of the command line (the report folder options, the controller factory,
the report) are those of ``hil`` (:mod:`mpc.cli.link_run`); :class:`CliHelpers` lets a caller
of :func:`add_opcua_parser` put others in their place.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable

from link.opcua import POLICIES, BenchSettings, ClientSettings, OpcUaBenchServer, Pki, ServerSettings
from link.opcua import read_password_file
from link.opcua.shutdown import STOP_TIMEOUT_S

from .._validation import check_duration
from ..experiments.opcua import credentials_from, run_over_opcua, serve_opcua
from ..loop.remote import CONNECT_TIMEOUT_MAX
from .common import reference
from .link_run import CONTROLLERS, controller_factory, finish
from .options import add_common, nonneg_int, option, positive_float, positive_int

__all__ = ["CliHelpers", "DEFAULT_HELPERS", "add_opcua_parser", "add_parser", "timeout"]

#: An argparse type for a timeout in s, in ``(0, CONNECT_TIMEOUT_MAX]`` (the runner's bound on
#: ``connect_timeout``, :func:`mpc.loop.remote.run_link`).
timeout = option(lambda n, v: check_duration(n, v, CONNECT_TIMEOUT_MAX), float, "a timeout in s")


@dataclass(frozen=True)
class CliHelpers:
    """The pieces of the command line the OPC UA commands reuse.

    Parameters
    ----------
    common : callable
        ``(parser, out_default, duration_help)``: the report options (``--out``, ``--seed``,
        ``--Ts``, ``-q``).
    controller_factory : callable
        ``(args) -> (() -> controller)``: identification and controller of ``--controller``.
    finish : callable
        ``(result, args, title, t0) -> int``: write and print the report.
    reference : callable
        ``(duration) -> reference``: the paper's reference scaled to the run.
    positive_float, positive_int, nonneg_int : callable
        The argument types (:mod:`mpc.cli.options`).
    timeout : callable, optional
        The type of ``--request-timeout`` and ``--connect-timeout``. Default :data:`timeout`.
    """

    common: Callable[..., None]
    controller_factory: Callable[[argparse.Namespace], Callable[[], Any]]
    finish: Callable[..., int]
    reference: Callable[[float | None], Any]
    positive_float: Callable[[str], float]
    positive_int: Callable[[str], int]
    nonneg_int: Callable[[str], int]
    timeout: Callable[[str], float] = timeout


def _print_ready(server: OpcUaBenchServer) -> None:
    print(f"bench served at {server.endpoint}", flush=True)
    print(f"security policies: {', '.join(server.security_policies)}")
    if server.settings.insecure:
        print("WARNING: the endpoint without security is offered (--insecure)")
    print(f"server certificate: {server.pki.certificate.resolve()}")
    print(f"trusted client certificates: {server.pki.trusted.resolve()}/ (files ending .der or .pem)")
    print(f"namespace: {server.namespace_index} = urn:pneumatic-mpc:bench")
    for name, nid in server.node_ids().items():
        print(f"  {name:<26} {nid}")
    print("serving until interrupted (Ctrl-C) ...", flush=True)


def _cmd_serve(args: argparse.Namespace) -> int:
    creds = credentials_from(args.user, args.password_file, allow_anonymous=not args.no_anonymous)
    settings = ServerSettings(args.pki, creds, port=args.port, host=args.host, insecure=args.insecure)
    bench = BenchSettings(Ts=args.Ts, watchdog=args.watchdog, du_max=args.bench_slew)
    rep = serve_opcua(settings, args.duration, bench=bench, on_ready=_print_ready)
    ended = f"; stopped by {rep.signal}" if rep.signal else ""
    print(f"served {rep.samples} samples; commands applied {rep.applied}; faults {rep.faults}; "
          f"refused certificates {rep.refused_certificates}, refused users {rep.refused_users}{ended}", flush=True)
    if not rep.clean_stop:
        print(f"pneumatic-mpc opcua serve: the server did not stop within {STOP_TIMEOUT_S:g} s; its client "
              "connections were aborted", file=sys.stderr)
        return 1
    return 0


def _cmd_pki(args: argparse.Namespace) -> int:
    pki = Pki(args.pki, args.role)
    cert, _ = asyncio.run(pki.ensure_own())
    for path in args.trust or ():
        print(f"trusted {pki.trust(path).resolve()}")
    print(f"own {args.role} certificate: {cert.resolve()} (give it to the peer, which trusts it)")
    print(f"trusted: {', '.join(p.name for p in pki.trusted_files()) or '(none)'}")
    return 0


def _run_factory(helpers: CliHelpers) -> Callable[[argparse.Namespace], int]:
    def run(args: argparse.Namespace) -> int:
        t0 = time.perf_counter()
        user, password = None, None
        if args.user is not None:
            user, password = args.user, read_password_file(args.password_file)
        settings = ClientSettings(args.endpoint, args.pki, user, password, policy=args.policy, Ts=args.Ts,
                                  request_timeout=args.request_timeout)
        factory = helpers.controller_factory(args)
        res = run_over_opcua(factory, settings, helpers.reference(args.duration), args.duration,
                             max_losses=args.max_losses, baseline=not args.no_baseline,
                             connect_timeout=args.connect_timeout)
        return helpers.finish(res, args, f"{args.controller} over OPC UA ({args.policy}) to {args.endpoint}", t0)
    return run


#: The pieces of ``hil`` (:mod:`mpc.cli.link_run`, :mod:`mpc.cli.options`).
DEFAULT_HELPERS = CliHelpers(common=add_common, controller_factory=controller_factory, finish=finish,
                             reference=reference, positive_float=positive_float, positive_int=positive_int,
                             nonneg_int=nonneg_int)


def add_parser(sub: Any) -> None:
    """Add ``opcua {serve,run,pki}`` to the subcommands ``sub`` of ``pneumatic-mpc``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the main parser.
    """
    add_opcua_parser(sub, DEFAULT_HELPERS)


def add_opcua_parser(sub: Any, helpers: CliHelpers = DEFAULT_HELPERS) -> None:
    """Add ``opcua {serve,run,pki}`` to the subcommands ``sub``, built from ``helpers``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the main parser.
    helpers : CliHelpers, optional
        The shared pieces; default :data:`DEFAULT_HELPERS`.
    """
    ua_parser = sub.add_parser("opcua", help="the bench and a controller over OPC UA, signed and encrypted",
                               description="The bench as an OPC UA server (asyncua; SignAndEncrypt, "
                                           "certificates in a PKI folder, one user who may write) and "
                                           "controllers over it (docs/opcua.md).")
    osub = ua_parser.add_subparsers(dest="opcua_command", required=True, metavar="OPCUA_COMMAND")
    serve = osub.add_parser("serve", help="serve the simulated bench at opc.tcp://127.0.0.1:PORT/",
                            description="Serve the default bench in real time; print the endpoint, the "
                                        "security policies and the node ids.")
    serve.add_argument("--port", type=helpers.nonneg_int, required=True, help="TCP port (0: chosen by the OS)")
    serve.add_argument("--host", default="127.0.0.1", help="address to bind and announce (default: 127.0.0.1)")
    _pki_and_user(serve, required=True)
    serve.add_argument("--duration", type=helpers.positive_float, default=None, metavar="SECONDS",
                       help="stop after this many seconds (default: until interrupted)")
    serve.add_argument("--Ts", type=helpers.positive_float, default=0.01, metavar="SECONDS",
                       help="sampling period (default: 0.01)")
    serve.add_argument("--watchdog", type=helpers.positive_int, default=10,
                       help="samples without a command before commanding 5 V (default: 10)")
    serve.add_argument("--bench-slew", type=helpers.positive_float, default=None, metavar="VOLTS",
                       help="slew limit of the valve driver per sample (default: none)")
    serve.add_argument("--no-anonymous", action="store_true",
                       help="refuse anonymous sessions (default: anonymous sessions may read)")
    serve.add_argument("--insecure", action="store_true",
                       help="ALSO offer an endpoint without security: commands and the password travel in "
                            "plain text (default: SignAndEncrypt only)")
    serve.set_defaults(func=_cmd_serve)

    run = osub.add_parser("run", help="run a controller against a served bench",
                          description="Connect to a bench served over OPC UA, run the controller in real "
                                      "time (the bench sets the clock) and write a report.")
    helpers.common(run, "report/opcua", None)
    run.add_argument("--endpoint", required=True, metavar="URL", help="opc.tcp://HOST:PORT/")
    _pki_and_user(run, required=False)
    run.add_argument("--duration", type=helpers.positive_float, default=15.0, metavar="SECONDS",
                     help="length of the run in s; the paper's reference is scaled to it (default: 15)")
    run.add_argument("--controller", choices=CONTROLLERS, default="cdmc",
                     help="controller (default: cdmc); dmc/cdmc identify the bench first (--seed)")
    run.add_argument("--policy", choices=[p for p in POLICIES], default="Basic256Sha256",
                     help="security policy, SignAndEncrypt (default: Basic256Sha256; None only against "
                          "an --insecure server)")
    run.add_argument("--max-losses", type=helpers.positive_int, default=10,
                     help="consecutive bad samples before the safe stop (default: 10)")
    run.add_argument("--request-timeout", type=helpers.timeout, default=4.0, metavar="SECONDS",
                     help="seconds an OPC UA request may take; opening the encrypted session may take four "
                          f"times as long (default: 4; at most {CONNECT_TIMEOUT_MAX:g})")
    run.add_argument("--connect-timeout", type=helpers.timeout, default=2.0, metavar="SECONDS",
                     help="seconds to wait for the bench's first measurement once connected "
                          f"(default: 2; at most {CONNECT_TIMEOUT_MAX:g})")
    run.add_argument("--no-baseline", action="store_true", help="skip the in-process comparison run")
    run.add_argument("--jit", action=argparse.BooleanOptionalAction, default=None,
                     help="compile the NMPC with CasADi's JIT (default: when gcc is found)")
    run.set_defaults(func=_run_factory(helpers))

    pki = osub.add_parser("pki", help="create a PKI folder's own certificate, trust peer certificates",
                          description="Create DIR/own/<role>_cert.der if missing and copy the given "
                                      "certificates into DIR/trusted/.")
    pki.add_argument("--pki", required=True, metavar="DIR", help="the PKI folder")
    pki.add_argument("--role", choices=("server", "client"), default="client", help="whose folder (default: client)")
    pki.add_argument("--trust", nargs="*", metavar="CERT", help="peer certificates (.der or .pem) to trust")
    pki.set_defaults(func=_cmd_pki)


def _pki_and_user(p: argparse.ArgumentParser, required: bool) -> None:
    p.add_argument("--pki", required=True, metavar="DIR",
                   help="PKI folder: own/ (certificate and key, generated at first start), trusted/ (peers)")
    p.add_argument("--user", required=required, default=None, metavar="NAME",
                   help="the user who may write the command" + ("" if required else " (default: anonymous)"))
    p.add_argument("--password-file", required=required, default=None, metavar="FILE",
                   help="file whose first line is the password (never on the command line)")

