"""Timing of the constrained DMC's QP backends in closed loop, against the unconstrained
closed form (the floor) and the same MPC built with do-mpc (CasADi + IPOPT, the peer).

Two scenarios with p = m = 20 and limits active part of the time (large setpoint jumps that
saturate the slew and voltage limits, a plateau just inside the stroke bound):

``bench``
    The simulated bench ``plant.PneumaticCylinder(CylinderParams(), x0=0.1)`` with the step
    response identified from it (``identification.identify_plant``; if that package is not
    importable, the linear lagged-integrator model below).
``linear``
    A linear lagged integrator (``h_i = k_v(1 − a^i)``, 2.1 mm per sample per V, lag
    exp(−1/6), like the bench near neutral) as both model and plant.

The row "osqp, QP at every step" is the OSQP controller with ``unconstrained_first=False``: it
calls the solver at every step. The plain rows use the default, where steps whose eq 21 plan
breaks no limit skip the solver (exactly the QP's solution then, :mod:`mpc.qp.chain`).

Every controller runs the same loop with :func:`mpc.run_closed_loop`; the time of each
``controller.step`` call (free response, QP build, solve, checks, history update) is what is
reported: median, p99 and max in µs, with the backend's iterations per step and the
fallback count. Figures are ratios measured in the same run (see :class:`TargetCheck`).
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any, Callable, Sequence

import numpy as np

from identification import identify_plant
from plant import CylinderParams, PneumaticCylinder

from ..loop.participants import preview_horizon
from ..protocol import Controller, ReportsSolutions
from .._validation import MAX_COUNT, check_int_in_range
from ..loop.closed_loop import run_closed_loop
from ..controllers.constrained_dmc import ConstrainedDMC
from ..constraints import Constraints
from ..controllers.dmc import DMC
from ..errors import MPCValueError
from ..loop.reference import StepReference
from ..qp import active_set, available_backends, make_backend
from ..step_response import StepResponse
from ._progress import ProgressCallback, progress_counter
from .solver_benchmark_result import BenchmarkRow, SolverBenchmarkResult, TargetCheck, iteration_histogram  # noqa: F401
from .margins import bench_speed_margins
from .dompc_peer import DoMPCController, LaggedIntegrator, dompc_available, fit_lagged_integrator

__all__ = [
    "BENCHMARK_CONSTRAINTS",
    "BENCHMARK_REFERENCE",
    "BenchmarkRow",
    "SolverBenchmarkResult",
    "TargetCheck",
    "run_solver_benchmark",
]

logger = logging.getLogger(__name__)

BENCHMARK_CONSTRAINTS = Constraints(u_min=0.0, u_max=10.0, du_max=0.5, y_min=50.0, y_max=480.0)
"""Bench DAQ range, 0.5 V per sample slew, stroke kept within 50-480 mm."""

BENCHMARK_REFERENCE: tuple[tuple[float, float], ...] = (
    (100.0, 0.5), (400.0, 2.0), (150.0, 2.0), (470.0, 2.0), (250.0, 1.5),
)
"""(level mm, duration s): jumps of 250-320 mm and a plateau 10 mm inside the stroke bound."""

LINEAR_MODEL = LaggedIntegrator(a=math.exp(-1.0 / 6.0), k_v=2.1)


class _LinearPlant:
    """Exact simulation of a :class:`LaggedIntegrator` (:class:`plant.protocol.Plant`; one
    sample per step whatever its period)."""

    def __init__(self, model: LaggedIntegrator, y0: float, u_ref: float = 5.0, Ts: float = 0.01) -> None:
        self.m, self.y0, self.u_ref, self.Ts = model, float(y0), float(u_ref), float(Ts)
        self.reset()

    def reset(self) -> None:
        self.y, self.v = self.y0, 0.0

    def measure(self) -> float:
        return self.y

    def step(self, u: float, Ts: float | None = None) -> float:
        self.v = self.m.a * self.v + (1.0 - self.m.a) * self.m.k_v * (u - self.u_ref)
        self.y += self.v
        return self.y


class _Recorder:
    """Wraps a controller; keeps what each step produced and its CPU time (thread time,
    which leaves out the time the process is preempted on a shared machine)."""

    def __init__(self, ctl: Controller) -> None:
        self.ctl = ctl
        self.u0 = ctl.u_prev
        self.records: list[Any] = []
        self.cpu: list[float] = []
        self.p = preview_horizon(ctl)

    @property
    def u_prev(self) -> float:
        return self.ctl.u_prev

    @property
    def Ts(self) -> float:
        return self.ctl.Ts

    def reset(self) -> None:
        self.ctl.reset()

    def set_applied(self, u: float) -> None:
        self.ctl.set_applied(u)

    def step(self, y: float, w: Any) -> float:
        c0 = time.thread_time()
        u = self.ctl.step(y, w)
        self.cpu.append(time.thread_time() - c0)
        ctl = self.ctl
        self.records.append((ctl.last_solution, ctl.last_problem) if isinstance(ctl, ReportsSolutions) else (None, None))
        return u


def _percentiles(a: np.ndarray) -> tuple[float, float, float]:
    if a.size == 0:
        return math.nan, math.nan, math.nan
    return float(np.median(a)), float(np.percentile(a, 99)), float(np.max(a))


def _active(records: list[Any]) -> float:
    """Fraction of steps whose QP had an active constraint."""
    n = 0
    hit = 0
    for sol, pr in records:
        if sol is None or pr is None or sol.x is None or sol.fallback:
            continue
        n += 1
        a = active_set(pr, sol.x, tol=1e-6 * max(1.0, float(np.abs(pr.structure.A_dense @ sol.x).max())))
        hit += bool(a.rows.size)
    return hit / n if n else math.nan


def _row(scenario: str, name: str, runs: list[tuple[Any, Any, Any]], c: Constraints) -> BenchmarkRow:
    """Pool the per-step figures of all rounds; tracking metrics of the first round."""
    t_us = np.concatenate([np.asarray(tr.solve_time, dtype=float) for tr, _, _ in runs]) * 1e6
    recs = [rec for _, rec, _ in runs if rec is not None]
    sols = [s for rec in recs for s, _ in rec.records if s is not None]
    its = np.array([s.iterations for s in sols], dtype=float)
    fb = sum(1 for s in sols if s.fallback)
    traj = runs[0][0]
    met = traj.metrics(u_limits=(c.u_min, c.u_max), y_limits=(c.y_min, c.y_max))
    med, p99, mx = _percentiles(t_us)
    valid = its[its >= 0]
    im, ip, ix = _percentiles(valid)
    cpu = np.concatenate([np.asarray(rec.cpu) for rec in recs]) * 1e6 if recs else np.zeros(0)
    cm, cp, cx = _percentiles(cpu)
    act = _active(recs[0].records) if recs and sols else math.nan
    return BenchmarkRow(scenario, name, int(t_us.size), med, p99, mx, im, ip, ix, int(fb), cm, cp, act,
                        float(met.iae), float(np.max(traj.y)), int(met.y_violations), int(met.u_violations),
                        t_us, its[: traj.t.size] if its.size else its, cx)


def _bench_model(seed: int, Ts: float, identify: bool, p: int,
                 du_max: float) -> tuple[StepResponse, str, Any]:
    """The DMCs' model of the bench, how it was had, and its stroke margins (speed margins
    for the slew limit ``du_max``, :func:`mpc.experiments.margins.bench_speed_margins`)."""
    if identify:
        ident = identify_plant(PneumaticCylinder(CylinderParams()), Ts=Ts, seed=seed)
        return (ident.step_response, f"identified (seed {seed}, fit {ident.fit_percent:.1f} %)",
                bench_speed_margins(ident, p, du_max, seed=seed))
    return LINEAR_MODEL.step_response(100, Ts), "linear lagged integrator", None


def run_solver_benchmark(
    backends: Sequence[str] | None = None,
    *,
    scenarios: Sequence[str] = ("bench", "linear"),
    p: int = 20,
    m: int = 20,
    lam: float = 80.0,
    Ts: float = 0.01,
    constraints: Constraints = BENCHMARK_CONSTRAINTS,
    reference: Sequence[tuple[float, float]] = BENCHMARK_REFERENCE,
    include_dompc: bool = True,
    identify: bool = True,
    seed: int = 0,
    solver_settings: dict | None = None,
    repeats: int = 3,
    progress: ProgressCallback | None = None,
) -> SolverBenchmarkResult:
    """Run every backend, the unconstrained closed form and do-mpc in the same loops.

    Parameters
    ----------
    backends : sequence of str, optional
        QP backends; default all available (:func:`mpc.qp.available_backends`).
    scenarios : sequence of {"bench", "linear"}
        Which loops to run (module docstring).
    p, m, lam, Ts : optional
        Horizons, move weight λ and sampling period of every controller.
    constraints : Constraints, optional
        Limits of the constrained controllers (and do-mpc's).
    reference : sequence of (level mm, duration s), optional
        Staircase setpoint.
    include_dompc : bool, optional
        Run do-mpc as the peer; skipped with a note if it is not installed.
    identify : bool, optional
        Identify the bench's model (else the linear model is used for it too).
    seed : int, optional
        Seed of the identification experiment.
    solver_settings : dict, optional
        Per-backend settings, ``{"osqp": {...}}``.
    repeats : int, optional
        Rounds; each round runs every controller once, in turn, and the per-step figures
        pool all rounds (steps = repeats × samples). Default 3.
    progress : callable, optional
        ``progress(done, total)`` after each closed loop (every controller, round and
        scenario; :mod:`mpc.experiments._progress`). Default None.

    Returns
    -------
    SolverBenchmarkResult
    """
    repeats = check_int_in_range("repeats", repeats, 1, MAX_COUNT)
    for scen in scenarios:
        if scen not in ("bench", "linear"):
            raise MPCValueError(f"scenarios must be drawn from ('bench', 'linear'), got {scen!r}")
    backends = tuple(available_backends() if backends is None else backends)
    for name in backends:   # an unknown name fails now, not after the identification
        make_backend(name)
    ref = StepReference(tuple(l for l, _ in reference), tuple(d for _, d in reference))
    notes: list[str] = []
    rows: list[BenchmarkRow] = []
    targets: list[TargetCheck] = []
    have_dompc = include_dompc and dompc_available()
    if include_dompc and not have_dompc:
        notes.append("do-mpc is not installed (pip install do-mpc, the `peers` extra): its row and ratios are skipped")
    y0 = float(reference[0][0])
    per_round = 1 + len(backends) + ("osqp" in backends) + bool(have_dompc)
    tick = progress_counter(progress, len(scenarios) * repeats * per_round)
    for scen in scenarios:
        model, peer_model, make_plant, note, margins = _scenario(scen, y0, seed, Ts, identify, p, constraints.du_max)
        notes += [note] if note else []
        make_plant()   # warm-up (numba compilation of the bench) outside the timed loops
        entries = _entries(model, peer_model, backends, have_dompc, p, m, lam, Ts, constraints, solver_settings,
                           margins)
        runs = _run_rounds(entries, make_plant, ref, Ts, y0, repeats, tick)
        scen_rows, scen_notes = _scenario_rows(scen, entries, runs, constraints)
        rows += scen_rows
        notes += scen_notes
        targets += _targets(scen, {r.controller: r for r in scen_rows}, backends, have_dompc, constraints, Ts)
    settings = dict(p=p, m=m, lam=lam, Ts=Ts, constraints=repr(constraints), reference=tuple(reference),
                    seed=seed, backends=backends, repeats=repeats, time=time.strftime("%Y-%m-%d %H:%M:%S"))
    return SolverBenchmarkResult(tuple(rows), tuple(targets), tuple(notes), settings)


def _scenario(scen: str, y0: float, seed: int, Ts: float, identify: bool,
              p: int, du_max: float) -> tuple[StepResponse, Any, Callable[[], Any], str, Any]:
    """The model of the DMCs, the model of do-mpc, a plant factory, a note and the stroke
    margins of the constrained DMCs for one loop (none on the linear plant: model = plant)."""
    if scen == "bench":
        model, how, margins = _bench_model(seed, Ts, identify, p, du_max)
        peer_model = fit_lagged_integrator(model)
        note = (f"bench: model {how}; do-mpc model: lagged integrator fitted to it "
                f"(a = {peer_model.a:.3f}, k_v = {peer_model.k_v:.3f} mm/sample/V); constrained DMCs with the "
                f"speed-dependent 99 % margins (validation + braking experiment)" if margins is not None else "")
        return model, peer_model, lambda: PneumaticCylinder(CylinderParams(), x0=y0 / 1000.0), note, margins
    return LINEAR_MODEL.step_response(100, Ts), LINEAR_MODEL, lambda: _LinearPlant(LINEAR_MODEL, y0, Ts=Ts), "", None


def _entries(model: StepResponse, peer_model: Any, backends: Sequence[str], have_dompc: bool, p: int, m: int,
             lam: float, Ts: float, c: Constraints, solver_settings: dict | None,
             y_margin: Any = None) -> list[tuple[str, Callable[[], Any], bool]]:
    """(row label, controller factory, whether to record its solves) for every controller timed."""
    settings = solver_settings or {}
    entries: list[tuple[str, Callable[[], Any], bool]] = [
        ("unconstrained (eq 21, clipped)",
         lambda: DMC(model, p, m, lam, u0=5.0, u_min=c.u_min, u_max=c.u_max), False),   # bare: the floor
    ]
    for name in backends:
        entries.append((name, lambda name=name, st=settings.get(name): ConstrainedDMC(
            model, p, m, lam, c, solver=name, u0=5.0, solver_settings=st, y_margin=y_margin), True))
    if "osqp" in backends:
        entries.append(("osqp, QP at every step", lambda st=settings.get("osqp"): ConstrainedDMC(
            model, p, m, lam, c, solver="osqp", u0=5.0, solver_settings=st, unconstrained_first=False,
            y_margin=y_margin), True))
    if have_dompc:
        entries.append(("do-mpc (IPOPT)", lambda: DoMPCController(peer_model, p, lam, c, Ts=Ts, u0=5.0), True))
    return entries


def _run_rounds(entries: list[tuple[str, Callable[[], Any], bool]], make_plant: Callable[[], Any], ref: Any,
                Ts: float, y0: float, repeats: int, tick: Callable[[], None] = lambda: None) -> dict[str, list[tuple[Any, Any, Any]]]:
    """``repeats`` rounds of every controller in turn: (trajectory, recorder, controller) per run."""
    runs: dict[str, list[tuple[Any, Any, Any]]] = {e[0]: [] for e in entries}
    for _ in range(repeats):   # rounds interleave the controllers, so drifts of the machine hit all alike
        for name, factory, wrap in entries:
            ctl = factory()
            if isinstance(ctl, ConstrainedDMC):
                ctl.step(y0, y0)   # one untimed step: first-call setup (OSQP factorisation)
                ctl.reset(5.0)
            rec = _Recorder(ctl) if wrap else None
            traj = run_closed_loop(rec if wrap else ctl, make_plant(), ref, Ts)
            tick()
            runs[name].append((traj, rec, ctl))
    return runs


def _scenario_rows(scen: str, entries: list[tuple[str, Callable[[], Any], bool]],
                   runs: dict[str, list[tuple[Any, Any, Any]]], c: Constraints) -> tuple[list[BenchmarkRow], list[str]]:
    """One row per controller of a loop, and the notes on OSQP's polish and on fallbacks."""
    rows, notes = [], []
    for name, _, _ in entries:
        row = _row(scen, name, runs[name], c)
        rows.append(row)
        if name.startswith("osqp"):
            notes.append(f"{scen}: {name}: {_polish_note(runs[name])}")
        reasons = sorted({sol.cause for _, rec, _ in runs[name] if rec is not None
                          for sol, _ in rec.records if sol is not None and sol.fallback})
        if reasons:
            notes.append(f"{scen}: {name} fallbacks: {'; '.join(reasons)}")
    return rows, notes


_POLISH = {1: "polished", -1: "polish failed", 2: "no active set (not polished)", 0: "polish off"}
"""OSQP's ``info.status_polish`` values, as the notes say them."""


def _polish_note(runs: list[tuple[Any, Any, Any]]) -> str:
    """How OSQP's own polish ended over the solves of all rounds (its ``polish_counts``)."""
    counts: dict[int, int] = {}
    for _, _, ctl in runs:
        for k, v in getattr(ctl.backend, "polish_counts", {}).items():
            counts[k] = counts.get(k, 0) + v
    total = sum(counts.values())
    if not total:
        return "OSQP was not called"
    parts = ", ".join(f"{_POLISH.get(k, f'status {k}')} {v}" for k, v in sorted(counts.items(), key=lambda kv: -kv[1]))
    return f"{total} OSQP solves: {parts}"


def _targets(scen: str, by: dict[str, BenchmarkRow], backends: Sequence[str], have_dompc: bool,
             c: Constraints, Ts: float) -> list[TargetCheck]:
    """The targets of one loop (issues 10 and 17), checked on its rows (keyed by controller
    label): the stroke bound kept within 1 mm by every constrained DMC; OSQP's max step
    within Ts/4; with do-mpc, OSQP's median at most 1/100 of do-mpc's and its p99 <= 10 % of
    do-mpc's median; diagnostics (no target of an issue) are marked so."""
    unc = by["unconstrained (eq 21, clipped)"]
    targets = [TargetCheck(scen, "unconstrained step median [µs]", unc.median_us, "<= 10 (diagnostic)",
                           unc.median_us <= 10.0)]
    qp = [r for name, r in by.items() if name in backends or name.startswith("osqp")]
    if qp and c.has_y_limits:
        worst = max(r.y_max for r in qp) - c.y_max
        targets.append(TargetCheck(scen, "constrained DMCs' highest position beyond y_max [mm]", worst, "<= 1",
                                   worst <= 1.0))
    if "osqp" in by:
        o = by["osqp"]
        targets.append(TargetCheck(scen, "OSQP max step [µs]", o.max_us, f"<= Ts/4 = {Ts / 4 * 1e6:.0f}",
                                   o.max_us <= Ts / 4 * 1e6))
        targets.append(TargetCheck(scen, "OSQP max step, CPU time (no preemption) [µs]", o.cpu_max_us,
                                   f"<= Ts/4 = {Ts / 4 * 1e6:.0f}", o.cpu_max_us <= Ts / 4 * 1e6))
        targets.append(TargetCheck(scen, "OSQP steps whose answer the chain refused", float(o.fallbacks), "0",
                                   o.fallbacks == 0))
        targets.append(TargetCheck(scen, "OSQP p99 / own median, CPU time (no preemption)",
                                   o.cpu_p99_us / o.cpu_median_us, "<= 5 (diagnostic)",
                                   o.cpu_p99_us / o.cpu_median_us <= 5.0))
    if not have_dompc:
        return targets
    d = by["do-mpc (IPOPT)"]
    if "osqp" in by:
        o = by["osqp"]
        r = d.median_us / o.median_us
        targets.append(TargetCheck(scen, "do-mpc median / OSQP median", r, ">= 100", r >= 100.0))
        f = o.p99_us / d.median_us
        targets.append(TargetCheck(scen, "OSQP p99 / do-mpc median", f, "<= 0.10", f <= 0.10))
    if "daqp" in by:
        f = by["daqp"].p99_us / d.median_us
        targets.append(TargetCheck(scen, "DAQP p99 / do-mpc median", f, "<= 0.05", f <= 0.05))
    qp_rows = [by[b] for b in backends if b in by]
    if qp_rows:
        fastest = min(qp_rows, key=lambda r: r.median_us)
        r = d.median_us / fastest.median_us
        targets.append(TargetCheck(scen, f"do-mpc median / fastest backend ({fastest.controller}) median",
                                   r, ">= 100 (diagnostic)", r >= 100.0))
    return targets
