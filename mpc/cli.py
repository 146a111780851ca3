"""Command line of the project: ``pneumatic-mpc`` (also ``python -m mpc``).

Subcommands, each a thin wrapper over library functions (the library never prints; this
module does):

``demo``
    The main job: identify the default bench (paper §4), run PD, the paper's DMC
    (p = m = 20, λ = 80, eq 21), constrained DMC and NMPC on :func:`mpc.paper_reference`,
    print a metrics table and write a report folder (PNG figures, CSV data, ``summary.md``).
``identify``
    The identification alone (Figs 3-5): fit, order, figures and the step response as CSV.
``trials``
    The paper's twelve DMC trials ranked by IAE, with the best/worst plot (Figs 7-8).
``bench``
    The QP solver timing benchmark.
``codegen``
    C code of a DMC / constrained DMC for a target (:mod:`mpc.codegen`).

Exit codes: 0 on success, 2 for bad options or arguments rejected by the library
(``ValueError``/``TypeError``), 1 for any other failure.
"""

from __future__ import annotations

import argparse
import inspect
import logging
import shutil
import sys
import time
from pathlib import Path
from typing import Any, Callable, Sequence

from tqdm import tqdm

from identification import identify_plant
from plant import CylinderParams, PneumaticCylinder
from link.udp.key import default_key_path, fingerprint, load_or_create_key, read_key_file
from link.udp.protocol import MAX_SAMPLES
from link.udp.proxy import DELAY_MS_MAX, Faults
from link.udp.server import WATCHDOG_MAX

from .experiments import compare_controllers, paper_trials, plot_best_worst
from .experiments import run_limits_demo, run_paper_trials
from .experiments.adaptation import run_adaptation_demo
from .experiments.margins import bench_speed_margins
from .experiments.hil import check_hil_duration, make_controller, run_hil, run_over_link, serve_bench, write_report
from .remote import MAX_LOSSES_MAX
from .cli_opcua import CliHelpers, add_opcua_parser
from .experiments.demo import (
    identification_summary,
    model_name,
    new_figure,
    save_figure,
    step_response_table,
    write_demo_report,
    write_identification_figures,
)
from .codegen.controller import CONSTRAINT_PRESETS, generate_controller
from .experiments.solver_benchmark import BENCHMARK_REFERENCE, LINEAR_MODEL, run_solver_benchmark
from .experiments.sweep import MAX_WORKERS, run_sweep
from .experiments.sweep_grid import Scatter
from .experiments.sweep_report import write_sweep_report
from .experiments.sweep_stats import robust_tuning
from .experiments.trial_benches import TRIAL_BENCHES, trials_verdict
from ._validation import (
    MAX_COUNT, MAX_ORDER, SAMPLING_PERIOD_RANGE, check_duration, check_horizon, check_in_range, check_int_in_range,
    check_nonneg, check_nonneg_int, check_period, check_positive, check_positive_int,
)
from .constraints import BENCH_CONSTRAINTS
from .qp import make_backend
from .reference import PAPER_LEVELS_MM, paper_reference
from .report import ReportFolder, writable_folder

__all__ = ["main", "build_parser"]

logger = logging.getLogger(__name__)

PROG = "pneumatic-mpc"


# --------------------------------------------------------------------------- option types
# Built on the library's checks (mpc._validation): one message and one range per kind of
# argument; argparse names the option ("argument --Ts: ...").

#: Sampling periods the commands accept (s): the bench's physics (:mod:`mpc._validation`).
TS_RANGE = SAMPLING_PERIOD_RANGE

#: Longest run or experiment a command accepts (s): an hour of simulated bench.
MAX_DURATION = 3600.0


def _option(check: Callable[[str, Any], Any], convert: Callable[[str], Any], expected: str) -> Callable[[str], Any]:
    """An argparse type: ``convert`` the text, then ``check("the value", value)``."""

    def parse(text: str) -> Any:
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


_positive_float = _option(check_positive, float, "a number > 0")
_nonneg_float = _option(check_nonneg, float, "a number >= 0")
_rate = _option(lambda n, v: check_in_range(n, v, 0.0, 1.0), float, "a rate in [0, 1]")
_nonneg_int = _option(check_nonneg_int, int, "an integer >= 0")
_positive_int = _option(check_positive_int, int, "an integer >= 1")
_count = _option(lambda n, v: check_int_in_range(n, v, 1, MAX_COUNT), int, "a count, an integer >= 1")
_workers = _option(lambda n, v: check_int_in_range(n, v, 0, MAX_WORKERS), int, "a number of workers")
_order = _option(lambda n, v: check_int_in_range(n, v, 1, MAX_ORDER), int, "a model order")
_horizon = _option(check_horizon, int, "a horizon in samples")
_sampling_period = _option(check_period, float, "a sampling period in s")
_duration = _option(lambda n, v: check_duration(n, v, MAX_DURATION), float, "a duration in s")
_seed = _option(lambda n, v: check_int_in_range(n, v, 0, 2**32 - 1), int, "a seed, an integer >= 0")


# --------------------------------------------------------------------------- progress


class _Progress:
    """A tqdm bar on stderr counting plant samples (disabled by ``--quiet``)."""

    def __init__(self, total: int, desc: str, quiet: bool) -> None:
        self.bar = tqdm(total=total, desc=desc, unit="step", file=sys.stderr, disable=quiet,
                        leave=False, dynamic_ncols=True, mininterval=0.25)

    def callback(self, done: int, total: int) -> None:
        """``progress(done, total)`` of the experiment runners (:mod:`mpc.experiments._progress`)."""
        if self.bar.total != total:
            self.bar.total = total
        self.bar.n = done
        self.bar.refresh()

    def plant(self, plant: Any) -> "_ProgressPlant":
        return _ProgressPlant(plant, self.bar)

    def factory(self, make: Callable[[], Any]) -> Callable[[], Any]:
        return lambda: self.plant(make())

    def close(self) -> None:
        self.bar.close()

    def __enter__(self) -> "_Progress":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class _ProgressPlant:
    """Plant protocol proxy: forwards everything to ``plant`` and ticks the bar on ``step``."""

    def __init__(self, plant: Any, bar: Any) -> None:
        self._plant = plant
        self._bar = bar

    def step(self, u: float, Ts: float) -> float:
        y = self._plant.step(u, Ts)
        if self._bar.n == 0:
            # the first sample includes numba's compilation (or cache load): restart the clock
            # so that the rate, and the ETA, come from the samples that follow
            self._bar.reset(total=self._bar.total)
        self._bar.update(1)
        return y

    def __getattr__(self, name: str) -> Any:  # reset, measure, state, params, ...
        return getattr(self._plant, name)


# --------------------------------------------------------------------------- helpers


def _bench(x0: float = 0.1) -> Any:
    return PneumaticCylinder(CylinderParams(), x0=x0)


def _reference(duration: float | None) -> Any:
    """The paper's reference (Fig 6 shape); ``duration`` rescales its plateaus."""
    if duration is None:
        return paper_reference()
    return paper_reference(plateau=duration / len(PAPER_LEVELS_MM))


def _out_dir(path: str) -> Path:
    """The output folder, created and checked for writing before any work."""
    return writable_folder(path)


# --------------------------------------------------------------------------- identification


def _ident_steps(n: int | None = None) -> int:
    """Plant samples of ``identify_plant``'s two experiments (for the progress bar)."""
    if n is None:
        n = int(inspect.signature(identify_plant).parameters["n"].default)
    return 2 * n + 2


def _identify(seed: int, Ts: float, order: int | None = None, n: int | None = None,
              method: str | None = None, progress: _Progress | None = None) -> Any:
    """``identify_plant`` on a fresh default bench; unset options keep the library's defaults."""
    kw: dict[str, Any] = {}
    for key, value in (("order", order), ("n", n), ("method", method)):
        if value is not None:
            kw[key] = value
    plant = _bench(0.25)
    if progress is not None:
        plant = progress.plant(plant)
    return identify_plant(plant, Ts=Ts, seed=seed, **kw)


def _cmd_identify(args: argparse.Namespace) -> int:
    out = _out_dir(args.out)
    n = None if args.duration is None else max(1, int(round(args.duration / args.Ts)))
    total = _ident_steps(n)
    t0 = time.perf_counter()
    with _Progress(total, "identification experiments", args.quiet) as prog:
        ident = _identify(args.seed, args.Ts, order=args.order, n=n, method=args.method, progress=prog)
    lines = identification_summary(ident)
    folder = ReportFolder(out, "identification.md")
    with folder as stage:
        write_identification_figures(ident, stage)
        step_response_table(ident.step_response).to_csv(stage / "step_response.csv")
        (stage / "identification.md").write_text(
            "# Identification of the simulated bench\n\n" + "\n".join(lines) + "\n", encoding="utf-8")
    print("Identification of the default bench (paper §4)")
    print("\n".join(lines))
    print(f"wrote {len(folder.published)} files to {out.resolve()} ({time.perf_counter() - t0:.1f} s)")
    return 0


# --------------------------------------------------------------------------- trials


def _trials_on(label: str, params: CylinderParams, args: argparse.Namespace, ref: Any) -> tuple[Any, list[str]]:
    """Identify ``params`` and run the twelve trials + PD on fresh copies of that bench."""
    steps = int(round(ref.duration / args.Ts)) + 1
    with _Progress(_ident_steps(), f"identification, {label}", args.quiet) as prog:
        ident = identify_plant(prog.plant(PneumaticCylinder(params, x0=0.25)), Ts=args.Ts, seed=args.seed)
    with _Progress((len(paper_trials()) + 1) * steps, f"twelve trials + PD, {label}", args.quiet) as prog:
        res = run_paper_trials(seed=args.seed, model=ident.step_response, reference=ref, Ts=args.Ts,
                               plant_factory=prog.factory(lambda: PneumaticCylinder(params, x0=0.1)))
    return res, trials_verdict(res, ident.fit_percent)


def _cmd_trials(args: argparse.Namespace) -> int:
    out = _out_dir(args.out)
    ref = _reference(args.duration)
    t0 = time.perf_counter()
    sections = []
    with ReportFolder(out, "trials.md") as stage:
        for k, (label, suffix, params) in enumerate(TRIAL_BENCHES):
            res, verdict = _trials_on(label, params, args, ref)
            if k:  # README's verdict (docs/make_figures.py) quotes the ideal bench's lines alone
                verdict = [f"{label[0].upper()}{label[1:]}: {line}" for line in verdict]
            table = res.to_markdown()
            sections.append(f"## {label[0].upper()}{label[1:]}\n\n{table}\n\n" + "\n".join(verdict)
                            + f"\n\n![best and worst](trials{suffix}_best_worst.png)\n")
            res.metrics_table().to_csv(stage / f"trials{suffix}_metrics.csv")
            save_figure(plot_best_worst(res, fig=new_figure(figsize=(11, 4.5))),
                        stage / f"trials{suffix}_best_worst.png")
            print(f"{label}:\n{table}\n\n" + "\n".join(verdict) + "\n")
        (stage / "trials.md").write_text("# The paper's twelve DMC trials (ranked by IAE)\n\n"
                                         + "\n".join(sections), encoding="utf-8")
    print(f"report written to {out.resolve()} (trials.md, trials[_valve]_metrics.csv, "
          f"trials[_valve]_best_worst.png; {time.perf_counter() - t0:.1f} s)")
    return 0


# --------------------------------------------------------------------------- sweep


def _cmd_sweep(args: argparse.Namespace) -> int:
    out = _out_dir(args.out)
    if args.scheduler is not None and args.workers is not None:
        raise ValueError("--workers sets up a local cluster; it cannot be combined with --scheduler")
    if not args.verbose:  # distributed logs its cluster's life at INFO on its own loggers
        logging.getLogger("distributed").setLevel(logging.WARNING)
    t0 = time.perf_counter()
    with _Progress(0, "closed loops", args.quiet) as prog:
        res = run_sweep(paper_trials(), Scatter(samples=args.samples, seed=args.seed), seeds=args.seeds,
                        client=args.scheduler, workers=args.workers, root_seed=args.seed,
                        reference=_reference(args.duration), Ts=args.Ts, progress=prog.callback)
    files = write_sweep_report(res, out, title="The paper's twelve trials as a robustness study")
    print(robust_tuning(res.to_frame()).text())
    print(f"wrote {len(files)} files to {out.resolve()} ({', '.join(f.name for f in files)}; "
          f"{time.perf_counter() - t0:.1f} s)")
    return 0


def _add_sweep_parser(sub: Any) -> None:
    sweep = sub.add_parser("sweep", help="the twelve trials over a scatter of benches, on Dask",
                           description="Run the paper's twelve DMC settings on K benches drawn "
                                       "around the default one (friction, mass, supply, valve lag, "
                                       "delay, noise) and S seeds each, on a local Dask cluster or "
                                       "a running scheduler; write the table, rank statistics, "
                                       "heat maps and the robust tuning.")
    _common(sweep, "report/sweep", "length of the paper's reference in s (default: 15)")
    sweep.add_argument("--workers", type=_workers, default=None, metavar="N",
                       help="worker processes of the local cluster (default: one per core; 0: "
                            "serial, in this process)")
    sweep.add_argument("--samples", type=_count, default=8, metavar="K",
                       help="benches drawn from the scatter (default: 8)")
    sweep.add_argument("--seeds", type=_count, default=1, metavar="S",
                       help="seeds per bench (default: 1)")
    sweep.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="address of a running Dask scheduler, e.g. tcp://127.0.0.1:8786 "
                            "(default: start a local cluster)")
    sweep.set_defaults(func=_cmd_sweep)


# --------------------------------------------------------------------------- demo


def _use_jit(requested: bool | None) -> bool:
    """``--jit``/``--no-jit`` as given, else JIT whenever CasADi's shell compiler (gcc) is found."""
    if requested is not None:
        return requested
    return shutil.which("gcc") is not None


def _cmd_demo(args: argparse.Namespace) -> int:
    out = _out_dir(args.out)
    ref = _reference(args.duration)
    t0 = time.perf_counter()
    with _Progress(_ident_steps(), "identification", args.quiet) as prog:
        ident = _identify(args.seed, args.Ts, progress=prog)
    if not args.quiet:
        print("running PD, paper DMC, constrained DMC and NMPC (state feedback, EKF) on the bench ...",
              file=sys.stderr)
    with _Progress(8, "closed loops (PD, DMCs, NMPCs, compensated)", args.quiet) as prog:
        comparison = compare_controllers(seed=args.seed, Ts=args.Ts, model=ident.step_response, reference=ref,
                                         y_margin=bench_speed_margins(ident, 20, BENCH_CONSTRAINTS.du_max,
                                                                      seed=args.seed),
                                         compensation=True,
                                         jit=_use_jit(args.jit), progress=prog.callback)
    limits = None
    if not args.no_limits:
        with _Progress(4, "limits demo", args.quiet) as prog:
            limits = run_limits_demo(ident=ident, Ts=args.Ts, seed=args.seed, progress=prog.callback)
    report = write_demo_report(out, ident, comparison, limits, seed=args.seed, Ts=args.Ts, reference=ref,
                               elapsed=time.perf_counter() - t0, bench_plot=not args.no_bench_plot)
    print(f"Identified the bench: {model_name(ident.model)}, validation fit {ident.fit_percent:.1f} %")
    print()
    print(comparison.to_text())
    print()
    for line in report.claim:
        print(line)
    print(f"report written to {out.resolve()}/ ({len(report.files)} files, summary in "
          f"{report.summary.resolve()}; {time.perf_counter() - t0:.1f} s)")
    return 0


# --------------------------------------------------------------------------- bench


def _cmd_bench(args: argparse.Namespace) -> int:
    out = _out_dir(args.out)

    for name in args.backends or ():   # an unknown backend fails before any work or output
        make_backend(name)
    reference = BENCHMARK_REFERENCE
    if args.duration is not None:
        total = sum(d for _, d in reference)
        reference = tuple((level, d * args.duration / total) for level, d in reference)
    if not args.quiet:
        print(f"timing {', '.join(args.backends) if args.backends else 'every installed backend'} "
              f"on {', '.join(args.scenarios)} ({sum(d for _, d in reference):g} s each)"
              f"{'' if args.no_dompc else ' and the do-mpc peer'} ...", file=sys.stderr)
    t0 = time.perf_counter()
    kw: dict[str, Any] = {} if args.repeats is None else {"repeats": args.repeats}
    with _Progress(1, "closed loops", args.quiet) as prog:
        res = run_solver_benchmark(args.backends, scenarios=tuple(args.scenarios), include_dompc=not args.no_dompc,
                                   reference=reference, seed=args.seed, Ts=args.Ts, progress=prog.callback, **kw)
    table = res.to_markdown()
    with ReportFolder(out, "solver_benchmark.md") as stage:
        (stage / "solver_benchmark.md").write_text("# QP solver timing in closed loop (p = m = 20)\n\n" + table
                                                   + "\n", encoding="utf-8")
        res.data_table().to_csv(stage / "solver_benchmark.csv")
        n_scen = len(set(r.scenario for r in res.rows))
        save_figure(res.plot(fig=new_figure(figsize=(6 * n_scen, 8))), stage / "solver_benchmark.png")
    print(table)
    print(f"report written to {out.resolve()} (solver_benchmark.md, .csv, .png; "
          f"{time.perf_counter() - t0:.1f} s)")
    return 0


def _cmd_codegen(args: argparse.Namespace) -> int:
    if args.m > args.p:   # before the identification
        raise ValueError(f"--m must be <= --p (the control horizon within the prediction horizon), "
                         f"got --m {args.m} and --p {args.p}")
    _out_dir(args.out)
    if args.model == "linear":
        model = LINEAR_MODEL.step_response(100, args.Ts)
    else:
        model = identify_plant(PneumaticCylinder(CylinderParams()), Ts=args.Ts, seed=args.seed).step_response
    folder = generate_controller(model, args.out, p=args.p, m=args.m, lam=args.lam, constraints=args.constraints,
                                 qp_solver=args.qp_solver)
    print(f"C code written to {Path(folder).resolve()}: `make` there builds it; README.md says how to call it")
    return 0


# --------------------------------------------------------------------------- hil


def _at_most(kind: Callable[[str], Any], hi: float, unit: str) -> Callable[[str], Any]:
    """``kind`` with an upper bound, named in the message."""
    def parse(text: str) -> Any:
        value = kind(text)
        if value > hi:
            raise argparse.ArgumentTypeError(f"expected at most {hi:g} {unit}, got {text!r}")
        return value
    parse.__name__ = kind.__name__
    return parse


def _port(text: str) -> int:
    value = _nonneg_int(text)
    if value > 65535:
        raise argparse.ArgumentTypeError(f"expected a UDP port in [0, 65535], got {text!r}")
    return value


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

    link = dict(loss=args.loss, delay_ms=args.delay_ms, jitter_ms=args.jitter_ms, duplicate=args.duplicate,
                reorder=args.reorder, corrupt=args.corrupt)
    return Faults(**link), Faults(**link, nan=args.nan, stuck=args.stuck)


def _hil_factory(args: argparse.Namespace) -> Callable[[], Any]:

    model = None
    if args.controller in ("dmc", "cdmc"):
        with _Progress(_ident_steps(), "identification", args.quiet) as prog:
            model = _identify(args.seed, args.Ts, progress=prog).step_response
    jit = _use_jit(args.jit) if args.controller == "nmpc" else False
    return lambda: make_controller(args.controller, model, Ts=args.Ts, jit=jit)


def _hil_finish(result: Any, args: argparse.Namespace, title: str, t0: float) -> int:

    files = write_report(result, _out_dir(args.out), title=title)
    print(result.to_markdown())
    print("\n".join(result.summary_lines()))
    print(f"report written to {Path(args.out).resolve()}/ ({len(files)} files; {time.perf_counter() - t0:.1f} s)")
    return 0


def _cmd_hil_serve(args: argparse.Namespace) -> int:

    def ready(addr: tuple[str, int]) -> None:
        print(f"bench served on {addr[0]}:{addr[1]} (Ts = {args.Ts:g} s); waiting for a HELLO ...", flush=True)

    if args.duration is not None and args.duration / args.Ts > MAX_SAMPLES:
        raise ValueError(f"--duration must be at most {MAX_SAMPLES * args.Ts:g} s at --Ts {args.Ts:g}")
    key = _hil_key(args, create=True)
    rep = serve_bench(args.port, args.duration, Ts=args.Ts, key=key, watchdog=args.watchdog,
                      du_max=args.bench_slew, on_ready=ready, insecure=key is None)
    print(f"served {rep.samples} samples, ended by {rep.ended_by}; peer {rep.peer}; drops {rep.drops}; "
          f"watchdog trips {rep.watchdog_trips}; late wake-ups {rep.late_wakeups}")
    return 0


def _cmd_hil_run(args: argparse.Namespace) -> int:

    t0 = time.perf_counter()
    check_hil_duration(args.duration, args.Ts)          # before the identification
    _out_dir(args.out)                                  # a folder that cannot be written: before the run
    key = _hil_key(args)
    factory = _hil_factory(args)
    up, down = _hil_faults(args)
    res = run_over_link(factory, ("127.0.0.1", args.port), _reference(args.duration), args.duration, Ts=args.Ts,
                        to_server=up, to_client=down, seed=args.fault_seed, key=key,
                        max_losses=args.max_losses, baseline=not args.no_baseline, cut_after=args.cut_after,
                        insecure=key is None)
    return _hil_finish(res, args, f"Hardware in the loop: {args.controller} over UDP to port {args.port}", t0)


def _cmd_hil_demo(args: argparse.Namespace) -> int:

    t0 = time.perf_counter()
    check_hil_duration(args.duration, args.Ts)          # before the identification
    _out_dir(args.out)                                  # a folder that cannot be written: before the run
    key, insecure = _demo_key(args)
    factory = _hil_factory(args)
    up, down = _hil_faults(args)
    if not args.quiet:
        print(f"bench server, fault proxy and {args.controller} on 127.0.0.1 for {args.duration:g} s "
              "(real time), then the same controller in process ...", file=sys.stderr)
    res = run_hil(factory, _reference(args.duration), args.duration, Ts=args.Ts, to_server=up, to_client=down,
                  seed=args.fault_seed, key=key, max_losses=args.max_losses, insecure=insecure,
                  baseline=not args.no_baseline, cut_after=args.cut_after, bench_du_max=args.bench_slew)
    return _hil_finish(res, args, f"Hardware in the loop on loopback: {args.controller}", t0)


def _hil_client_options(p: argparse.ArgumentParser, demo: bool) -> None:
    _common(p, "report/hil", None)
    p.add_argument("--duration", type=_positive_float, default=15.0, metavar="SECONDS",
                   help="length of the run in s (real time); the paper's reference is scaled to it (default: 15)")
    p.add_argument("--controller", choices=("pd", "dmc", "cdmc", "nmpc"), default="cdmc",
                   help="controller (default: cdmc); dmc/cdmc identify the bench first (--seed)")
    delay = _at_most(_nonneg_float, DELAY_MS_MAX, "ms")
    faults = (("--loss", _rate, 0.1 if demo else 0.0, "packet loss rate, both directions"),
              ("--delay-ms", delay, 0.0, "fixed delay in ms, both directions"),
              ("--jitter-ms", delay, 3.0 if demo else 0.0, "uniform extra delay bound in ms"),
              ("--duplicate", _rate, 0.0, "duplication rate"), ("--reorder", _rate, 0.0, "reordering rate"),
              ("--corrupt", _rate, 0.0, "bit-flip rate"),
              ("--nan", _rate, 0.01 if demo else 0.0, "NaN measurement rate"),
              ("--stuck", _rate, 0.0, "stuck-sensor episode rate (5 samples each)"))
    for flag, kind, default, text in faults:
        p.add_argument(flag, type=kind, default=default, help=f"{text} (default: {default:g})")
    p.add_argument("--fault-seed", type=_nonneg_int, default=0, help="seed of the fault proxy (default: 0)")
    p.add_argument("--max-losses", type=_at_most(_positive_int, MAX_LOSSES_MAX, "samples"), default=10,
                   help="consecutive bad samples before the safe stop at 5 V (default: 10)")
    key_help = ("shared key file for HMAC-SHA256 authentication (default: a fresh key for both ends)" if demo else
                f"the bench's shared key file (default: {default_key_path()}, written by `hil serve`)")
    p.add_argument("--key-file", default=None, metavar="PATH", help=key_help)
    p.add_argument("--insecure", action="store_true",
                   help="no authentication (CRC32 only): any local process that speaks first can drive the bench")
    p.add_argument("--no-baseline", action="store_true", help="skip the in-process comparison run")
    p.add_argument("--cut-after", type=_nonneg_float, default=None, metavar="SECONDS",
                   help="cut the link this many seconds into the run (shows the safe stop; default: never)")
    p.add_argument("--jit", action=argparse.BooleanOptionalAction, default=None,
                   help="compile the NMPC with CasADi's JIT (default: when gcc is found)")


def _add_hil_parser(sub: Any) -> None:
    """``pneumatic-mpc hil {serve,run,demo}``."""
    hil = sub.add_parser("hil", help="hardware in the loop over UDP on loopback",
                         description="The bench as a real-time UDP server, a fault-injecting proxy and "
                                     "controllers over the link (docs/hil.md).",
                         epilog="run and demo write a report folder (--out DIR) and take --quiet; "
                                "see `pneumatic-mpc hil demo --help` for the fault options.")
    hsub = hil.add_subparsers(dest="hil_command", required=True, metavar="HIL_COMMAND")
    serve = hsub.add_parser("serve", help="serve the simulated bench on 127.0.0.1:PORT",
                            description="Serve the default bench in real time until --duration or the "
                                        "client's BYE.")
    serve.add_argument("--port", type=_port, required=True, help="UDP port (0: chosen by the OS)")
    serve.add_argument("--duration", type=_positive_float, default=None, metavar="SECONDS",
                       help="stop after this many seconds (default: at the client's BYE)")
    serve.add_argument("--Ts", type=_sampling_period, default=0.01, metavar="SECONDS",
                       help=f"sampling period, {TS_RANGE[0]:g}-{TS_RANGE[1]:g} s (default: 0.01)")
    serve.add_argument("--watchdog", type=_at_most(_positive_int, WATCHDOG_MAX, "samples"), default=10,
                       help="samples without a command before commanding 5 V (default: 10)")
    serve.add_argument("--key-file", default=None, metavar="PATH",
                       help=f"shared key file, generated (mode 0600) if missing (default: {default_key_path()})")
    serve.add_argument("--insecure", action="store_true",
                       help="no authentication (CRC32 only): the first local HELLO owns the bench")
    serve.add_argument("--bench-slew", type=_positive_float, default=None, metavar="VOLTS",
                       help="slew limit of the valve driver per sample (default: none)")
    serve.set_defaults(func=_cmd_hil_serve)
    run = hsub.add_parser("run", help="run a controller against a served bench, through the fault proxy",
                          description="Connect to a bench served on 127.0.0.1:PORT through a local fault "
                                      "proxy, run the controller in real time and write a report.")
    run.add_argument("--port", type=_at_most(_positive_int, 65535, "(a UDP port)"), required=True,
                     help="the server's UDP port")
    _hil_client_options(run, demo=False)
    run.set_defaults(func=_cmd_hil_run)
    demo = hsub.add_parser("demo", help="server, fault proxy and controller on loopback in one command",
                           description="Serve the bench, relay through the fault proxy (defaults: 10 % loss, "
                                       "3 ms jitter, 1 % NaN samples), run the controller and compare with "
                                       "the same controller in process.")
    _hil_client_options(demo, demo=True)
    demo.add_argument("--bench-slew", type=_positive_float, default=None, metavar="VOLTS",
                      help="slew limit of the bench's valve driver per sample, against jumps after a lost "
                           "command (default: none)")
    demo.set_defaults(func=_cmd_hil_demo)


def _cmd_adapt(args: argparse.Namespace) -> int:
    """``pneumatic-mpc adapt``: :func:`mpc.experiments.run_adaptation_demo`, a report folder."""
    out = _out_dir(args.out)
    res = run_adaptation_demo(seed=args.seed, Ts=args.Ts, include_nmpc=not args.no_nmpc)
    table = res.table()
    with ReportFolder(out, "adaptation.md") as stage:
        (stage / "adaptation.md").write_text(
            "# Self-tuning DMC on a bench that changes\n\n" + table.to_markdown()
            + "\n\n![runs](adaptation.png)\n", encoding="utf-8")
        table.to_csv(stage / "adaptation.csv")
        save_figure(res.plot(fig=new_figure(figsize=(11, 4.5))), stage / "adaptation.png")
    print(table.to_text())
    return 0


# --------------------------------------------------------------------------- parser


def _common(p: argparse.ArgumentParser, out_default: str, duration_help: str | None) -> None:
    p.add_argument("--out", default=out_default, metavar="DIR",
                   help=f"output folder, created if missing (default: {out_default})")
    p.add_argument("--seed", type=_seed, default=0,
                   help="seed of the identification experiment (default: 0)")
    if duration_help is not None:
        p.add_argument("--duration", type=_duration, default=None, metavar="SECONDS",
                       help=f"{duration_help}; at most {MAX_DURATION:g} s")
    p.add_argument("--Ts", type=_sampling_period, default=0.01, metavar="SECONDS",
                   help=f"sampling period, {TS_RANGE[0]:g}-{TS_RANGE[1]:g} s (default: 0.01)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    p.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS,
                   help="log progress at INFO level and show tracebacks on failure")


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
    ref_help = ("length of the paper's reference in s; its six plateaus are scaled to fit "
                "(default: 15, i.e. 2.5 s plateaus)")

    demo = sub.add_parser("demo", help="the main job: identify, control, write a report folder",
                          description="Identify the default bench, run PD, the paper's DMC "
                                      "(p=20, m=20, λ=80), constrained DMC and NMPC on the paper's "
                                      "reference, print a metrics table and write a report folder "
                                      "(PNG figures, CSV data, summary.md).")
    _common(demo, "report", ref_help)
    demo.add_argument("--no-bench-plot", action="store_true", help="skip the open-loop bench figure")
    demo.add_argument("--no-limits", action="store_true",
                      help="skip the where-limits-matter jump (clipped against constrained DMC)")
    demo.add_argument("--jit", action=argparse.BooleanOptionalAction, default=None,
                      help="compile the NMPC with CasADi's JIT so that its step fits well within the "
                           "10 ms sample (default: on when gcc is found; ~10 s of build per NMPC)")
    demo.set_defaults(func=_cmd_demo)

    ident = sub.add_parser("identify", help="identify the bench (paper Figs 3-5)",
                           description="Run the paper's identification on the default bench: two "
                                       "PRBS experiments, an ARX/OE fit in increment form, "
                                       "validation, and the step response for DMC.")
    _common(ident, "report/identify", "length of each experiment in s (default: 60)")
    ident.add_argument("--order", type=_order, default=None,
                       help="model order (default: identify_plant's, 3 as in the paper)")
    ident.add_argument("--method", choices=("arx", "oe"), default=None,
                       help="estimator (default: identify_plant's)")
    ident.set_defaults(func=_cmd_identify)

    trials = sub.add_parser("trials", help="the paper's twelve DMC trials, ranked (Figs 7-8)",
                            description="Identify the bench, run the paper's twelve (p, m, λ) DMC "
                                        "trials and a PD baseline on the paper's reference, rank "
                                        "them by IAE and plot the best and the worst.")
    _common(trials, "report/trials", ref_help)
    trials.set_defaults(func=_cmd_trials)

    bench = sub.add_parser("bench", help="time the QP backends in closed loop",
                           description="Closed loops with p = m = 20 and limits active part of the "
                                       "time: per controller step median, p99 and max (µs), "
                                       "iterations and fallbacks for every QP backend, the "
                                       "unconstrained closed form (the floor) and do-mpc (the peer).")
    _common(bench, "report/bench", "length of each closed loop in s; the benchmark's staircase is "
                                   "scaled to fit (default: 8)")
    bench.add_argument("--backends", nargs="+", default=None, metavar="NAME",
                       help="QP backends to time (default: every installed one)")
    bench.add_argument("--scenarios", nargs="+", choices=("bench", "linear"), default=["bench", "linear"],
                       help="loops to run (default: bench linear)")
    bench.add_argument("--no-dompc", action="store_true", help="skip the do-mpc peer")
    bench.add_argument("--repeats", type=_count, default=None,
                       help="interleaved rounds per controller (default: the benchmark's, 3)")
    bench.set_defaults(func=_cmd_bench)
    cg = sub.add_parser("codegen", help="write the C code of a DMC controller",
                        description="Write a folder of C sources (make + gcc) of the paper's DMC or the "
                                    "constrained DMC, with a README on calling it from C.")
    cg.add_argument("--out", required=True, help="output folder")
    cg.add_argument("--p", type=_horizon, default=20, help="prediction horizon (default 20)")
    cg.add_argument("--m", type=_horizon, default=20, help="control horizon (default 20)")
    cg.add_argument("--lam", type=_nonneg_float, default=80.0, help="move weight lambda (default 80)")
    cg.add_argument("--constraints", choices=sorted(CONSTRAINT_PRESETS), default="bench",
                    help="none: DMC (eq 21, clipped to 0-10 V); bench: constrained DMC with the bench limits")
    cg.add_argument("--qp-solver", choices=("osqp", "dual_active_set"), default="osqp",
                    help="the constrained step's QP in C: osqp (OSQP's generated code, default) or "
                         "dual_active_set (this project's C dual active-set method, exact; its Python twin is DAQP)")
    cg.add_argument("--model", choices=("bench", "linear"), default="bench",
                    help="bench: identify the simulated bench (default); linear: the lagged integrator")
    cg.add_argument("--Ts", type=_sampling_period, default=0.01,
                    help=f"sampling period, {TS_RANGE[0]:g}-{TS_RANGE[1]:g} s (default 0.01)")
    cg.add_argument("--seed", type=_seed, default=0, help="seed of the identification experiment (default 0)")
    cg.add_argument("-q", "--quiet", action="store_true", help="print only where the folder is")
    cg.set_defaults(func=_cmd_codegen)
    adapt = sub.add_parser("adapt", help="self-tuning DMC when payload and supply change",
                           description="One pass of the paper's reference on the default bench, then "
                                       "12 kg and 4 bar gauge, then two passes: fixed, self-tuning and "
                                       "oracle DMC and the nominal NMPC.")
    _common(adapt, "report/adapt", None)
    adapt.add_argument("--no-nmpc", action="store_true", help="skip the NMPC row")
    adapt.set_defaults(func=_cmd_adapt)
    _add_hil_parser(sub)
    add_opcua_parser(sub, CliHelpers(common=_common, controller_factory=_hil_factory, finish=_hil_finish,
                                     reference=_reference, positive_float=_positive_float,
                                     positive_int=_positive_int, nonneg_int=_nonneg_int))
    _add_sweep_parser(sub)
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


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
