"""What the link costs the control: the same controller over the UDP link and in process,
over several fault seeds (:func:`link_cost`), and the table of ``docs/hil.md``.

A run is one controller over one link (``"udp"``: the real one on loopback,
:func:`mpc.experiments.hil.run_hil`, in real time; ``"virtual"``: the bench's session and the
proxy's fault decisions in virtual time, :class:`link.udp.virtual.VirtualLink`,
deterministic) against the same controller with :func:`mpc.run_closed_loop`. Its figures
are the bench's truth (measured position, the command the valve had) against the in-process
run: the IAE ratio, the differences of the steady-state error and of the overshoot, the
deadline misses (real link only), and the largest distance between the two trajectories.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from link.udp.protocol import DEFAULT_COPIES
from link.udp.proxy import Faults
from link.udp.virtual import VirtualLink
from plant import CylinderParams, PneumaticCylinder

from ..loop.closed_loop import run_closed_loop
from ..constraints import BENCH_CONSTRAINTS
from ..loop.remote import run_link
from ..report import Column, Table, number
from .hil import HILResult, _bench_trajectory, check_hil_duration, run_hil

__all__ = ["STANDARD_FAULTS", "LinkCost", "run_virtual", "link_cost", "summary_table", "runs_table"]

#: The standard faults of issue 30 (and of ``pneumatic-mpc hil demo``): 10 % loss and 3 ms
#: jitter both ways, 1 % NaN measurements.
STANDARD_FAULTS = (Faults(loss=0.1, jitter_ms=3.0), Faults(loss=0.1, jitter_ms=3.0, nan=0.01))


def run_virtual(controller_factory: Callable[[], Any], reference: Any, duration: float, *, Ts: float = 0.01,
                to_server: Faults | None = None, to_client: Faults | None = None, seed: int = 0,
                copies: int = DEFAULT_COPIES, transport: float = 0.0, x0: float = 0.1,
                baseline: bool = True) -> HILResult:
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
    """
    duration = check_hil_duration(duration, Ts)
    link = VirtualLink(PneumaticCylinder(CylinderParams(), x0=x0), Ts, to_server=to_server, to_client=to_client,
                       seed=seed, copies=copies, transport=transport)
    remote = run_link(controller_factory(), link, reference, duration, Ts=Ts, label="virtual link")
    report = link.report()
    base = None
    if baseline:
        base = run_closed_loop(controller_factory(), PneumaticCylinder(CylinderParams(), x0=x0), reference,
                               Ts=Ts, duration=duration, label="in process")
    return HILResult(remote=remote, bench=_bench_trajectory(remote, report), baseline=base, server=report,
                     proxy={}, constraints=BENCH_CONSTRAINTS)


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
        IAE over the link (bench truth) / IAE in process.
    sse_delta, overshoot_delta : float
        Steady-state error and overshoot over the link minus in process (mm).
    deadline_miss_pct : float
        Deadline misses in % of the samples (NaN on the virtual link: no clock).
    max_distance : float
        Largest ``|y_link − y_in_process|`` over the run (mm).
    latency_median : float
        Median latency, expected arrival to command sent (s; 0 on the virtual link).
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

    @classmethod
    def of(cls, result: HILResult, controller: str, link: str, faults: str, copies: int, seed: int) -> "LinkCost":
        """The figures of one :class:`~mpc.experiments.hil.HILResult` with a baseline.

        Parameters
        ----------
        result : HILResult
            The run (with ``bench`` and ``baseline``).
        controller, link, faults : str
            Its labels (class docstring).
        copies, seed : int
            Its copies and fault seed.
        """
        b, h = result.baseline.metrics(), result.bench.metrics()
        n = min(result.bench.t.size, result.baseline.t.size)
        dist = float(np.max(np.abs(np.asarray(result.bench.y[:n]) - np.asarray(result.baseline.y[:n]))))
        r = result.remote
        misses = np.nan if link == "virtual" else 100.0 * r.deadline_misses / max(r.t.size, 1)
        return cls(controller, link, faults, copies, seed, h.iae / b.iae if b.iae > 0 else np.nan, h.sse - b.sse,
                   h.overshoot - b.overshoot, misses, dist, float(np.median(r.latency)))


def link_cost(controllers: dict[str, Callable[[], Any]], reference: Any, duration: float, *,
              seeds: Sequence[int] = (0, 1, 2, 3, 4), links: Sequence[str] = ("udp",),
              copies: Sequence[int] = (DEFAULT_COPIES,), faults: Sequence[str] = ("standard", "none"),
              Ts: float = 0.01, progress: Callable[[LinkCost], None] | None = None) -> list[LinkCost]:
    """Run every combination and return one :class:`LinkCost` each (module docstring).

    Parameters
    ----------
    controllers : dict
        Name -> ``() -> controller``.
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
    progress : callable, optional
        Called with each finished row.
    """
    rows = []
    for name, factory in controllers.items():
        for link in links:
            for c in copies:
                for fault in faults:
                    up, down = STANDARD_FAULTS if fault == "standard" else (None, None)
                    for seed in (seeds if fault == "standard" else seeds[:1]):
                        run = run_virtual if link == "virtual" else run_hil
                        res = run(factory, reference, duration, Ts=Ts, to_server=up, to_client=down, seed=seed,
                                  copies=c)
                        rows.append(LinkCost.of(res, name, link, fault, c, seed))
                        if progress is not None:
                            progress(rows[-1])
    return rows


def _worst(values: np.ndarray, larger_is_worse: bool = True) -> float:
    finite = values[np.isfinite(values)]
    return float(np.max(finite) if larger_is_worse else np.min(finite)) if finite.size else np.nan


def summary_table(rows: Sequence[LinkCost]) -> Table:
    """Median and worst over the seeds of each (controller, link, faults, copies) group.

    Parameters
    ----------
    rows : sequence of LinkCost
        The runs (:func:`link_cost`).
    """
    groups: dict[tuple, list[LinkCost]] = {}
    for r in rows:
        groups.setdefault((r.controller, r.link, r.faults, r.copies), []).append(r)
    f2, f3 = number(".2f"), number(".3f")
    cols = [Column("controller"), Column("link"), Column("faults"), Column("copies"), Column("seeds"),
            Column("IAE ratio median / worst", csv_header="iae_ratio"),
            Column("ΔSSE mm median / worst", csv_header="sse_delta"),
            Column("Δovershoot mm median / worst", csv_header="overshoot_delta"),
            Column("deadline misses % worst", f2, csv_header="deadline_miss_pct"),
            Column("max |y − y_in process| mm", f3, csv_header="max_distance"),
            Column("latency median ms", f2, csv_header="latency_median_ms")]
    body = []
    for (ctl, link, faults, copies), g in groups.items():
        def pair(attr: str) -> str:
            v = np.array([getattr(r, attr) for r in g], dtype=float)
            return f"{np.median(v):.2f} / {_worst(v):.2f}"
        body.append((ctl, link, faults, copies, len(g), pair("iae_ratio"), pair("sse_delta"), pair("overshoot_delta"),
                     _worst(np.array([r.deadline_miss_pct for r in g], dtype=float)),
                     max(r.max_distance for r in g), 1e3 * float(np.median([r.latency_median for r in g]))))
    return Table(cols, body)


def runs_table(rows: Sequence[LinkCost]) -> Table:
    """Every run, one row each.

    Parameters
    ----------
    rows : sequence of LinkCost
        The runs (:func:`link_cost`).
    """
    f2, f3 = number(".2f"), number(".3f")
    cols = [Column("controller"), Column("link"), Column("faults"), Column("copies"), Column("seed"),
            Column("IAE ratio", f3, csv_header="iae_ratio"), Column("ΔSSE mm", f3, csv_header="sse_delta"),
            Column("Δovershoot mm", f2, csv_header="overshoot_delta"),
            Column("deadline misses %", f2, csv_header="deadline_miss_pct"),
            Column("max |Δy| mm", f3, csv_header="max_distance")]
    return Table(cols, [(r.controller, r.link, r.faults, r.copies, r.seed, r.iae_ratio, r.sse_delta,
                         r.overshoot_delta, r.deadline_miss_pct, r.max_distance) for r in rows])
