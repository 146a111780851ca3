"""``pneumatic-mpc hil {serve,run,demo}``: hardware in the loop over UDP on loopback
(docs/hil.md): the bench as a real-time UDP server, a fault-injecting proxy and controllers
over the link."""

from __future__ import annotations

import argparse
import sys
import time
from functools import partial
from pathlib import Path
from typing import Any

from link.udp.key import default_key_path, fingerprint, load_or_create_key, read_key_file
from link.udp.protocol import MAX_SAMPLES
from link.udp.proxy import DELAY_MS_MAX, Faults
from link.udp.server import WATCHDOG_MAX
from link.udp.valve import DEFAULT_MISSING, MISSING_POLICIES

from ..experiments.hil import check_hil_duration, run_hil, run_over_link, serve_bench
from ..loop.actuation import check_offset
from ..loop.remote import MAX_LOSSES_MAX
from .common import PROG, out_dir, reference
from .link_run import CONTROLLERS, controller_factory, finish
from .options import (
    MAX_PORT, TS_RANGE, add_common, float_at_most, int_at_most, nonneg_float, nonneg_int, port, positive_float,
    rate, sampling_period,
)

__all__ = ["add_parser"]


def _hil_key(args: argparse.Namespace, create: bool = False) -> bytes | None:
    """The shared key (never from the command line, where `ps` would show it): None with
    --insecure (and a warning); else the key file (--key-file, default the user's
    link.udp.key.default_key_path()), generated there with mode 0600 if ``create`` and missing."""
    if args.insecure:
        if args.key_file is not None:
            raise ValueError("--key-file and --insecure contradict each other: pass one of them")
        print(f"{PROG} hil: warning: --insecure: the link is not authenticated; any local process that "
              "speaks first can drive the bench", file=sys.stderr)
        return None
    path = Path(args.key_file) if args.key_file is not None else default_key_path()
    if create:
        key, created = load_or_create_key(path)
        verb = "generated a new key into" if created else "key from"
        print(f"{verb} {path} (mode 0600, fingerprint {fingerprint(key)}); give the client this file "
              "(--key-file), or run it as this user", flush=True)
        return key
    return read_key_file(path)


def _demo_key(args: argparse.Namespace) -> tuple[bytes | None, bool]:
    """``(key, insecure)`` of `hil demo`: it starts both ends, so without --key-file a fresh key."""
    if args.insecure:
        return _hil_key(args), True
    return (None if args.key_file is None else read_key_file(args.key_file)), False


def _hil_faults(args: argparse.Namespace) -> tuple[Any, Any]:
    """The proxy's faults towards the server and towards the client."""
    link = dict(loss=args.loss, delay_ms=args.delay_ms, jitter_ms=args.jitter_ms, duplicate=args.duplicate,
                reorder=args.reorder, corrupt=args.corrupt)
    return Faults(**link), Faults(**link, nan=args.nan, stuck=args.stuck)


def _serve(args: argparse.Namespace) -> int:

    def ready(addr: tuple[str, int]) -> None:
        print(f"bench served on {addr[0]}:{addr[1]} (Ts = {args.Ts:g} s); waiting for a HELLO ...", flush=True)

    if args.duration is not None and args.duration / args.Ts > MAX_SAMPLES:
        raise ValueError(f"--duration must be at most {MAX_SAMPLES * args.Ts:g} s at --Ts {args.Ts:g}")
    key = _hil_key(args, create=True)
    rep = serve_bench(args.port, args.duration, Ts=args.Ts, key=key, watchdog=args.watchdog,
                      du_max=args.bench_slew, on_ready=ready, insecure=key is None,
                      actuation_offset=args.actuation_offset_ms / 1e3, missing=args.missing)
    print(f"served {rep.samples} samples, ended by {rep.ended_by}; peer {rep.peer}; drops {rep.drops}; "
          f"watchdog trips {rep.watchdog_trips}; late wake-ups {rep.late_wakeups}")
    return 0


def _run(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    check_hil_duration(args.duration, args.Ts)          # before the identification
    check_offset(args.actuation_offset_ms / 1e3, args.Ts)
    out_dir(args.out)                                   # a folder that cannot be written: before the run
    key = _hil_key(args)
    factory, offset = controller_factory(args), args.actuation_offset_ms / 1e3
    up, down = _hil_faults(args)
    res = run_over_link(partial(factory, offset), ("127.0.0.1", args.port), reference(args.duration), args.duration,
                        Ts=args.Ts, to_server=up, to_client=down, seed=args.fault_seed, key=key,
                        max_losses=args.max_losses, baseline=not args.no_baseline, cut_after=args.cut_after,
                        insecure=key is None, actuation_offset=offset, baseline_factory=factory)
    return finish(res, args, f"Hardware in the loop: {args.controller} over UDP to port {args.port}", t0)


def _demo(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    check_hil_duration(args.duration, args.Ts)          # before the identification
    check_offset(args.actuation_offset_ms / 1e3, args.Ts)
    out_dir(args.out)                                   # a folder that cannot be written: before the run
    key, insecure = _demo_key(args)
    factory, offset = controller_factory(args), args.actuation_offset_ms / 1e3
    up, down = _hil_faults(args)
    if not args.quiet:
        print(f"bench server, fault proxy and {args.controller} on 127.0.0.1 for {args.duration:g} s "
              "(real time), then the same controller in process ...", file=sys.stderr)
    res = run_hil(partial(factory, offset), reference(args.duration), args.duration, Ts=args.Ts, to_server=up,
                  to_client=down, seed=args.fault_seed, key=key, max_losses=args.max_losses, insecure=insecure,
                  baseline=not args.no_baseline, cut_after=args.cut_after, bench_du_max=args.bench_slew,
                  actuation_offset=offset, baseline_factory=factory, missing=args.missing)
    return finish(res, args, f"Hardware in the loop on loopback: {args.controller}", t0)


def _client_options(p: argparse.ArgumentParser, demo: bool) -> None:
    """The options of ``hil run`` and ``hil demo``: the run, the faults, the key."""
    add_common(p, "report/hil", None)
    p.add_argument("--duration", type=positive_float, default=15.0, metavar="SECONDS",
                   help="length of the run in s (real time); the paper's reference is scaled to it (default: 15)")
    p.add_argument("--controller", choices=CONTROLLERS, default="cdmc",
                   help="controller (default: cdmc); dmc/cdmc identify the bench first (--seed)")
    delay = float_at_most(DELAY_MS_MAX, "ms", "a delay in ms")
    faults = (("--loss", rate, 0.1 if demo else 0.0, "packet loss rate, both directions"),
              ("--delay-ms", delay, 0.0, "fixed delay in ms, both directions"),
              ("--jitter-ms", delay, 3.0 if demo else 0.0, "uniform extra delay bound in ms"),
              ("--duplicate", rate, 0.0, "duplication rate"), ("--reorder", rate, 0.0, "reordering rate"),
              ("--corrupt", rate, 0.0, "bit-flip rate"),
              ("--nan", rate, 0.01 if demo else 0.0, "NaN measurement rate"),
              ("--stuck", rate, 0.0, "stuck-sensor episode rate (5 samples each)"))
    for flag, kind, default, text in faults:
        p.add_argument(flag, type=kind, default=default, help=f"{text} (default: {default:g})")
    p.add_argument("--fault-seed", type=nonneg_int, default=0, help="seed of the fault proxy (default: 0)")
    p.add_argument("--max-losses", type=int_at_most(MAX_LOSSES_MAX, "a number of samples"), default=10,
                   help="consecutive bad samples before the safe stop at 5 V (default: 10)")
    key_help = ("shared key file for HMAC-SHA256 authentication (default: a fresh key for both ends)" if demo else
                f"the bench's shared key file (default: {default_key_path()}, written by `hil serve`)")
    p.add_argument("--key-file", default=None, metavar="PATH", help=key_help)
    p.add_argument("--insecure", action="store_true",
                   help="no authentication (CRC32 only): any local process that speaks first can drive the bench")
    p.add_argument("--no-baseline", action="store_true", help="skip the in-process comparison run")
    p.add_argument("--cut-after", type=nonneg_float, default=None, metavar="SECONDS",
                   help="cut the link this many seconds into the run (shows the safe stop; default: never)")
    p.add_argument("--jit", action=argparse.BooleanOptionalAction, default=None,
                   help="compile the NMPC with CasADi's JIT (default: when gcc is found)")
    _offset_option(p, "the bench's actuation offset the controller's model knows; give `hil serve` the same"
                   if not demo else "the bench's actuation offset, known to the controller's model")


def _offset_option(p: argparse.ArgumentParser, text: str) -> None:
    p.add_argument("--actuation-offset-ms", type=nonneg_float, default=0.0, metavar="MS",
                   help=f"{text}: a command answering measurement k acts at k*Ts + D when it arrives by then "
                        "(docs/hil.md; default: 0, a command acts at its arrival)")


def _missing_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--missing", choices=MISSING_POLICIES, default=DEFAULT_MISSING,
                   help="with an actuation offset, what the valve does when no command has come by k*Ts + D: "
                        f"hold the command in force or continue the last move once (default: {DEFAULT_MISSING})")


def add_parser(sub: Any) -> None:
    """Add ``hil {serve,run,demo}`` to the subcommands ``sub`` of the main parser."""
    hil = sub.add_parser("hil", help="hardware in the loop over UDP on loopback",
                         description="The bench as a real-time UDP server, a fault-injecting proxy and "
                                     "controllers over the link (docs/hil.md).",
                         epilog="run and demo write a report folder (--out DIR) and take --quiet; "
                                "see `pneumatic-mpc hil demo --help` for the fault options.")
    hsub = hil.add_subparsers(dest="hil_command", required=True, metavar="HIL_COMMAND")
    serve = hsub.add_parser("serve", help="serve the simulated bench on 127.0.0.1:PORT",
                            description="Serve the default bench in real time until --duration or the "
                                        "client's BYE.")
    serve.add_argument("--port", type=port, required=True, help="UDP port (0: chosen by the OS)")
    serve.add_argument("--duration", type=positive_float, default=None, metavar="SECONDS",
                       help="stop after this many seconds (default: at the client's BYE)")
    serve.add_argument("--Ts", type=sampling_period, default=0.01, metavar="SECONDS",
                       help=f"sampling period, {TS_RANGE[0]:g}-{TS_RANGE[1]:g} s (default: 0.01)")
    serve.add_argument("--watchdog", type=int_at_most(WATCHDOG_MAX, "a number of samples"), default=10,
                       help="samples without a command before commanding 5 V (default: 10)")
    serve.add_argument("--key-file", default=None, metavar="PATH",
                       help=f"shared key file, generated (mode 0600) if missing (default: {default_key_path()})")
    serve.add_argument("--insecure", action="store_true",
                       help="no authentication (CRC32 only): the first local HELLO owns the bench")
    serve.add_argument("--bench-slew", type=positive_float, default=None, metavar="VOLTS",
                       help="slew limit of the valve driver per sample (default: none)")
    _offset_option(serve, "actuation offset D of the bench; give `hil run` the same")
    _missing_option(serve)
    serve.set_defaults(func=_serve)
    run = hsub.add_parser("run", help="run a controller against a served bench, through the fault proxy",
                          description="Connect to a bench served on 127.0.0.1:PORT through a local fault "
                                      "proxy, run the controller in real time and write a report.")
    run.add_argument("--port", type=int_at_most(MAX_PORT, "a UDP port"), required=True,
                     help="the server's UDP port")
    _client_options(run, demo=False)
    run.set_defaults(func=_run)
    demo = hsub.add_parser("demo", help="server, fault proxy and controller on loopback in one command",
                           description="Serve the bench, relay through the fault proxy (defaults: 10 % loss, "
                                       "3 ms jitter, 1 % NaN samples), run the controller and compare with "
                                       "the same controller in process.")
    _client_options(demo, demo=True)
    _missing_option(demo)
    demo.add_argument("--bench-slew", type=positive_float, default=None, metavar="VOLTS",
                      help="slew limit of the bench's valve driver per sample, against jumps after a lost "
                           "command (default: none)")
    demo.set_defaults(func=_demo)
