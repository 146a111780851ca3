"""What the link costs the control: the same controller over the UDP link and in process,
over several fault seeds (:func:`link_cost`), and the table of ``docs/hil.md``.

A run is one controller over one link (``"udp"``: the real one on loopback,
:func:`mpc.experiments.hil.run_hil`, in real time; ``"virtual"``: the bench's session and the
proxy's fault decisions in virtual time, :class:`link.udp.virtual.VirtualLink`,
deterministic) against the same controller with :func:`mpc.run_closed_loop`. Its figures
are the bench's truth (measured position, the command the valve had) against the in-process
run: the IAE ratio, the differences of the steady-state error and of the overshoot, the
deadline misses (real link only), and the largest distance between the two trajectories.

With an actuation offset ``D > 0`` (:mod:`link.udp.session`: a command acts at exactly
``k·Ts + D``) each run is judged twice: against the in-process loop without offset (the
controller with its plain model: what the link costs a user, the issue's comparison) and
against the in-process loop with the same offset (the link's controller, whose model knows
``D``: what the link's faults cost beyond the offset). Each controller is then a factory of
the offset its model must know.
"""

from __future__ import annotations

import inspect
import itertools
import warnings
from dataclasses import dataclass
from functools import partial
from typing import Any, Callable, Sequence

import numpy as np

from link.udp.protocol import DEFAULT_COPIES
from link.udp.proxy import Faults
from link.udp.valve import DEFAULT_MISSING, MISSING_POLICIES
from link.udp.virtual import VirtualLink
from plant import CylinderParams, PneumaticCylinder

from ..constraints import BENCH_CONSTRAINTS
from ..loop.remote import run_link
from ..report import Column, Table, number
from ..errors import MPCValueError
from ..loop.actuation import check_offset
from .hil import HILResult, _bench_trajectory, check_hil_duration, in_process_baselines, run_hil

__all__ = ["STANDARD_FAULTS", "LinkCost", "run_virtual", "link_cost", "summary_table", "runs_table"]

#: The standard faults of issue 30 (and of ``pneumatic-mpc hil demo``): 10 % loss and 3 ms
#: jitter both ways, 1 % NaN measurements.
STANDARD_FAULTS = (Faults(loss=0.1, jitter_ms=3.0), Faults(loss=0.1, jitter_ms=3.0, nan=0.01))


def run_virtual(controller_factory: Callable[[], Any], reference: Any, duration: float, *, Ts: float = 0.01,
                to_server: Faults | None = None, to_client: Faults | None = None, seed: int = 0,
                copies: int = DEFAULT_COPIES, transport: float = 0.0, x0: float = 0.1,
                baseline: bool = True, actuation_offset: float = 0.0,
                baseline_factory: Callable[[], Any] | None = None, compute: float = 0.0,
                missing: str = DEFAULT_MISSING) -> HILResult:
    """:func:`~mpc.experiments.hil.run_hil` on the virtual link (deterministic, no clock).

    Parameters
    ----------
    controller_factory : callable
        ``() -> controller``; called once for the link and once for the baseline.
    reference : callable, float or array_like
        Setpoints (mm).
    duration : float
        Length of the run (s), at least 10 samples.
    Ts : float, optional
        Sampling period (s). Default 0.01.
    to_server, to_client : Faults or None, optional
        Faults on commands and on measurements. Default none.
    seed : int, optional
        Seed of the faults. Default 0.
    copies : int, optional
        Copies of every datagram (redundant sending). Default 2.
    transport : float, optional
        Delay of every datagram on top of the faults' (s). Default 0.
    x0 : float, optional
        Initial position of both benches (m). Default 0.1.
    baseline : bool, optional
        Also run in process. Default True.
    actuation_offset : float, optional
        The bench's actuation offset (s). Default 0.
    baseline_factory : callable or None, optional
        As for :func:`~mpc.experiments.hil.run_hil`.
    compute : float, optional
        The controller's computing time per command in virtual time (s;
        :class:`~link.udp.virtual.VirtualLink`). Default 0.
    missing : {"hold", "continue"}, optional
        The bench valve's rule for a sample without a command in time
        (:class:`~link.udp.valve.CommandRule`). Default :data:`~link.udp.valve.DEFAULT_MISSING`.
    """
    duration = check_hil_duration(duration, Ts)
    link = VirtualLink(PneumaticCylinder(CylinderParams(), x0=x0), Ts, to_server=to_server, to_client=to_client,
                       seed=seed, copies=copies, transport=transport, actuation_offset=actuation_offset,
                       compute=compute, missing=missing)
    remote = run_link(controller_factory(), link, reference, duration, Ts=Ts, label="virtual link")
    report = link.report()
    base, same = in_process_baselines(controller_factory, baseline_factory, reference, duration, Ts, x0,
                                      link.session.offset, baseline)
    return HILResult(remote=remote, bench=_bench_trajectory(remote, report), baseline=base, server=report,
                     proxy={}, constraints=BENCH_CONSTRAINTS, baseline_offset=same)


@dataclass(frozen=True)
class LinkCost:
    """One run's cost against the same controller in process.

    Attributes
    ----------
    controller, link, faults : str
        What ran: the controller's name, ``"udp"`` or ``"virtual"``, ``"standard"`` or
        ``"none"``.
    copies, seed : int
        Redundant copies of every datagram; the fault seed.
    iae_ratio : float
        IAE over the link (bench truth) / IAE in process without offset.
    sse_delta, overshoot_delta : float
        Steady-state error and overshoot over the link minus in process without offset (mm).
    deadline_miss_pct : float
        Deadline misses in % of the samples (NaN on the virtual link: no clock).
    max_distance : float
        Largest ``|y_link − y_in_process|`` over the run (mm), without offset in process.
    latency_median : float
        Median latency, expected arrival to command sent (s; 0 on the virtual link).
    offset : float, optional
        The bench's actuation offset ``D`` (s). Default 0.
    iae_ratio_same, sse_delta_same, overshoot_delta_same, max_distance_same : float, optional
        The same figures against the in-process loop with the same offset (NaN without
        offset).
    late_pct : float, optional
        Commands that acted after their instant ``k·Ts + D``, in % of the samples (NaN
        without offset).
    safe_stop : bool, optional
        The client stopped the run early (``max_losses`` bad samples in a row): its figures
        cover a shorter run and do not compare. Default False.
    """

    controller: str
    link: str
    faults: str
    copies: int
    seed: int
    iae_ratio: float
    sse_delta: float
    overshoot_delta: float
    deadline_miss_pct: float
    max_distance: float
    latency_median: float
    offset: float = 0.0
    iae_ratio_same: float = np.nan
    sse_delta_same: float = np.nan
    overshoot_delta_same: float = np.nan
    max_distance_same: float = np.nan
    late_pct: float = np.nan
    safe_stop: bool = False

    @classmethod
    def of(cls, result: HILResult, controller: str, link: str, faults: str, copies: int, seed: int) -> "LinkCost":
        """The figures of one :class:`~mpc.experiments.hil.HILResult` with a baseline.

        Parameters
        ----------
        result : HILResult
            The run (with ``bench`` and ``baseline``; ``baseline_offset`` with an offset).
        controller, link, faults : str
            Its labels (class docstring).
        copies, seed : int
            Its copies and fault seed.
        """
        r = result.remote
        misses = np.nan if link == "virtual" else 100.0 * r.deadline_misses / max(r.t.size, 1)
        offset = float(getattr(result.server, "actuation_offset", 0.0) or 0.0)
        same = (np.nan,) * 4 if result.baseline_offset is None else _against(result.bench, result.baseline_offset)
        late = np.nan
        if offset and result.server is not None:
            late = 100.0 * result.server.late_actuations / max(r.t.size, 1)
        iae, sse, over, dist = _against(result.bench, result.baseline)
        return cls(controller, link, faults, copies, seed, iae, sse, over, misses, dist, float(np.median(r.latency)),
                   offset, *same, late, bool(r.link.safe_stop))


def _against(link: Any, base: Any) -> tuple[float, float, float, float]:
    """IAE ratio, ΔSSE, Δovershoot and the largest distance of ``link`` against ``base``."""
    b, h = base.metrics(), link.metrics()
    n = min(link.t.size, base.t.size)
    dist = float(np.max(np.abs(np.asarray(link.y[:n]) - np.asarray(base.y[:n]))))
    return h.iae / b.iae if b.iae > 0 else np.nan, h.sse - b.sse, h.overshoot - b.overshoot, dist


def link_cost(controllers: dict[str, Callable[[float], Any]], reference: Any, duration: float, *,
              seeds: Sequence[int] = (0, 1, 2, 3, 4), links: Sequence[str] = ("udp",),
              copies: Sequence[int] = (DEFAULT_COPIES,), faults: Sequence[str] = ("standard", "none"),
              Ts: float = 0.01, offsets: Sequence[float] = (0.0,), compute: float = 0.0,
              progress: Callable[[LinkCost], None] | None = None, missing: str = DEFAULT_MISSING) -> list[LinkCost]:
    """Run every combination and return one :class:`LinkCost` each (module docstring).

    Parameters
    ----------
    controllers : dict
        Name -> ``(offset) -> controller``: a fresh controller whose model knows the bench's
        actuation offset (s; 0: none).
    reference : callable, float or array_like
        Setpoints (mm).
    duration : float
        Length of each run (s).
    seeds : sequence of int, optional
        Fault seeds of the ``"standard"`` faults (one run without faults). Default 0-4.
    links : sequence of {"udp", "virtual"}, optional
        The links. Default ``("udp",)``.
    copies : sequence of int, optional
        Redundant copies to compare. Default ``(2,)``.
    faults : sequence of {"standard", "none"}, optional
        Fault sets. Default both.
    Ts : float, optional
        Sampling period (s). Default 0.01.
    offsets : sequence of float, optional
        The bench's actuation offsets to compare (s). Default ``(0.0,)``.
    compute : float, optional
        Virtual link only: the controller's computing time per command (s). Default 0.
    progress : callable, optional
        Called with each finished row.
    missing : {"hold", "continue"}, optional
        The bench valve's rule for a sample without a command in time, on every link
        (:class:`~link.udp.valve.CommandRule`). Default :data:`~link.udp.valve.DEFAULT_MISSING`.
    """
    if missing not in MISSING_POLICIES:
        raise MPCValueError(f"missing must be one of {MISSING_POLICIES}, got {missing!r}")
    for D in offsets:
        check_offset(D, Ts)
    rows = []
    for name, given in controllers.items():
        factory = _offset_factory(name, given, offsets)
        for link in links:
            for c, fault, D in itertools.product(copies, faults, offsets):
                up, down = STANDARD_FAULTS if fault == "standard" else (None, None)
                for seed in (seeds if fault == "standard" else seeds[:1]):
                    run = partial(run_virtual, compute=compute) if link == "virtual" else run_hil
                    res = run(partial(factory, D), reference, duration, Ts=Ts, to_server=up, to_client=down,
                              seed=seed, copies=c, actuation_offset=D, baseline_factory=partial(factory, 0.0),
                              missing=missing)
                    rows.append(LinkCost.of(res, name, link, fault, c, seed))
                    if progress is not None:
                        progress(rows[-1])
    return rows


def _offset_factory(name: str, factory: Callable[..., Any], offsets: Sequence[float]) -> Callable[[float], Any]:
    """``factory`` as a factory of the offset; a factory without arguments (the earlier form of
    :func:`link_cost`'s ``controllers``) still serves zero offsets, with a ``DeprecationWarning``."""
    try:
        takes_offset = len(inspect.signature(factory).parameters) >= 1
    except (TypeError, ValueError):
        takes_offset = True
    if takes_offset:
        return factory
    if any(offsets):
        raise MPCValueError(f"controllers[{name!r}] takes no offset: with actuation offsets give (offset) -> controller")
    warnings.warn("link_cost's controllers take the actuation offset: (offset) -> controller; a factory without "
                  "arguments is deprecated", DeprecationWarning, stacklevel=3)
    return lambda _offset: factory()


def _worst(values: np.ndarray, larger_is_worse: bool = True) -> float:
    finite = values[np.isfinite(values)]
    return float(np.max(finite) if larger_is_worse else np.min(finite)) if finite.size else np.nan


def summary_table(rows: Sequence[LinkCost]) -> Table:
    """Median and worst over the seeds of each (controller, link, faults, copies, offset)
    group, against the in-process loop without offset and with the same offset.

    Parameters
    ----------
    rows : sequence of LinkCost
        The runs (:func:`link_cost`).
    """
    groups: dict[tuple, list[LinkCost]] = {}
    for r in rows:
        groups.setdefault((r.controller, r.link, r.faults, r.copies, r.offset), []).append(r)
    f2, f3 = number(".2f"), number(".3f")
    cols = [Column("controller"), Column("link"), Column("faults"), Column("copies"),
            Column("offset ms", f2, csv_header="offset_ms"), Column("seeds"),
            Column("IAE ratio median / worst", csv_header="iae_ratio"),
            Column("ΔSSE mm median / worst", csv_header="sse_delta"),
            Column("Δovershoot mm median / worst", csv_header="overshoot_delta"),
            Column("same offset: IAE ratio", csv_header="iae_ratio_same"),
            Column("same offset: ΔSSE mm", csv_header="sse_delta_same"),
            Column("same offset: Δovershoot mm", csv_header="overshoot_delta_same"),
            Column("late % worst", f2, csv_header="late_pct"),
            Column("deadline misses % worst", f2, csv_header="deadline_miss_pct"),
            Column("safe stops", csv_header="safe_stops"),
            Column("max |y − y_in process| mm (same offset)", csv_header="max_distance"),
            Column("latency median ms", f2, csv_header="latency_median_ms")]
    body = []
    for (ctl, link, faults, copies, offset), g in groups.items():
        def col(attr: str) -> np.ndarray:
            return np.array([getattr(r, attr) for r in g], dtype=float)

        def pair(attr: str) -> str:
            v = col(attr)
            return "n/a" if not np.isfinite(v).any() else f"{np.nanmedian(v):.2f} / {_worst(v):.2f}"
        dist = f"{_worst(col('max_distance')):.3f}"
        if np.isfinite(col("max_distance_same")).any():
            dist += f" ({_worst(col('max_distance_same')):.3f})"
        body.append((ctl, link, faults, copies, 1e3 * offset, len(g), pair("iae_ratio"), pair("sse_delta"),
                     pair("overshoot_delta"), pair("iae_ratio_same"), pair("sse_delta_same"),
                     pair("overshoot_delta_same"), _worst(col("late_pct")), _worst(col("deadline_miss_pct")),
                     sum(r.safe_stop for r in g), dist,
                     1e3 * float(np.median(col("latency_median")))))
    return Table(cols, body)


def runs_table(rows: Sequence[LinkCost]) -> Table:
    """Every run, one row each.

    Parameters
    ----------
    rows : sequence of LinkCost
        The runs (:func:`link_cost`).
    """
    f2, f3 = number(".2f"), number(".3f")
    cols = [Column("controller"), Column("link"), Column("faults"), Column("copies"),
            Column("offset ms", f2, csv_header="offset_ms"), Column("seed"),
            Column("IAE ratio", f3, csv_header="iae_ratio"), Column("ΔSSE mm", f3, csv_header="sse_delta"),
            Column("Δovershoot mm", f2, csv_header="overshoot_delta"),
            Column("same offset: IAE ratio", f3, csv_header="iae_ratio_same"),
            Column("same offset: ΔSSE mm", f3, csv_header="sse_delta_same"),
            Column("same offset: Δovershoot mm", f2, csv_header="overshoot_delta_same"),
            Column("late %", f2, csv_header="late_pct"),
            Column("deadline misses %", f2, csv_header="deadline_miss_pct"),
            Column("safe stop", csv_header="safe_stop"),
            Column("max |Δy| mm", f3, csv_header="max_distance"),
            Column("max |Δy| mm, same offset", f3, csv_header="max_distance_same")]
    return Table(cols, [(r.controller, r.link, r.faults, r.copies, 1e3 * r.offset, r.seed, r.iae_ratio, r.sse_delta,
                         r.overshoot_delta, r.iae_ratio_same, r.sse_delta_same, r.overshoot_delta_same, r.late_pct,
                         r.deadline_miss_pct, "yes" if r.safe_stop else "no", r.max_distance, r.max_distance_same)
                        for r in rows])
