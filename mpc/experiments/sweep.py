"""Sweeps on Dask distributed: DMC settings × bench scatter × seeds, one closed loop a task.

The paper's twelve trials are one sweep on one bench. :func:`run_sweep` runs every setting
on every scenario (bench, seed) of :mod:`~mpc.experiments.sweep_grid`: one identification
task per scenario (the model the DMC uses, identified on that bench with that seed, so each
is computed once and shared by the loops that need it: Dask passes the future), and one
closed-loop task per (setting, scenario). Every task is a pure function of its arguments,
whose seeds come from ``SeedSequence.spawn`` before anything runs, so a serial run
(``workers=0``) and a run on any cluster give identical rows (the wall-clock columns of
:data:`TIMING_COLUMNS` aside).

Where it runs: ``client=None`` starts a :class:`distributed.LocalCluster` with one worker
process per core (``workers`` of them if given) and closes it at the end; a
:class:`distributed.Client` or a scheduler address (``"tcp://host:8786"``) uses that
cluster as it is, so outgrowing one machine is a change of one argument.
"""

from __future__ import annotations

import dataclasses
import inspect
import logging
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

from identification import identify_plant
from plant import CylinderParams, PneumaticCylinder

from .._validation import check_int_in_range, check_period, check_real
from ..closed_loop import run_closed_loop
from ..controllers.dmc import DMC
from ..errors import MPCTypeError, MPCValueError
from ..metrics import Metrics
from ..reference import StepReference, paper_reference
from ._progress import ProgressCallback, progress_counter
from .sweep_grid import BENCH_COLUMNS, Scatter, ScenarioSeeds, bench_row, draw_benches, scenario_seeds
from .trials import TrialSetting, paper_trials

__all__ = ["SweepResult", "run_sweep", "METRIC_COLUMNS", "TIMING_COLUMNS", "KEY_COLUMNS"]

logger = logging.getLogger(__name__)

#: The scalar fields of :class:`~mpc.metrics.Metrics`, one column each.
METRIC_COLUMNS = tuple(f.name for f in dataclasses.fields(Metrics)
                       if f.name != "sse_per_plateau")  # its worst plateau is ``sse``
#: Columns measured on the wall clock (they differ from run to run, nothing else does).
TIMING_COLUMNS = ("solve_time_median", "solve_time_p99", "latency_median", "latency_p99",
                  "deadline_misses")
#: Columns that identify a row: the setting and the scenario.
KEY_COLUMNS = ("p", "m", "lam", "bench", "seed")


# --------------------------------------------------------------------------- tasks
def identify_task(params: CylinderParams, seeds: ScenarioSeeds, Ts: float,
                  identify_kwargs: Mapping[str, Any]) -> tuple[Any, float, str]:
    """Identify one bench (one task): ``(step_response or None, fit_percent, error)``.

    Parameters
    ----------
    params : CylinderParams
        The bench.
    seeds : ScenarioSeeds
        Seeds of the experiment and of the bench's noise.
    Ts : float
        Sampling period [s].
    identify_kwargs : mapping
        Further arguments of :func:`identification.identify_plant`.

    Returns
    -------
    tuple
        The step response and validation fit, or ``(None, NaN, message)`` when the
        identification rejects the bench (the loops of that scenario then record the
        message instead of figures: a failure is part of a robustness study).
    """
    plant = PneumaticCylinder(params, seed=seeds.ident_noise)
    try:
        ident = identify_plant(plant, Ts=Ts, seed=seeds.identification, **dict(identify_kwargs))
    except (ValueError, ArithmeticError, RuntimeError) as exc:
        return None, math.nan, f"identification failed: {type(exc).__name__}: {exc}"
    return ident.step_response, float(ident.fit_percent), ""


def loop_task(identified: tuple[Any, float, str], setting: TrialSetting, params: CylinderParams,
              seeds: ScenarioSeeds, reference: Any, Ts: float, x0: float) -> dict[str, Any]:
    """One closed loop (one task): the DMC of ``setting`` on the model, on a fresh bench.

    Parameters
    ----------
    identified : tuple
        Output of :func:`identify_task` for this scenario.
    setting : TrialSetting
        The DMC tuning (p, m, λ).
    params : CylinderParams
        The bench.
    seeds : ScenarioSeeds
        Its ``loop_noise`` seeds the bench's measurement noise.
    reference : StepReference or callable
        The setpoint ``t ↦ w`` [mm].
    Ts : float
        Sampling period [s].
    x0 : float
        Start position [m].

    Returns
    -------
    dict
        The metrics (:data:`METRIC_COLUMNS`; NaN when the identification failed), the fit
        and ``error`` (empty when the loop ran).
    """
    model, fit, error = identified
    row: dict[str, Any] = {"fit_percent": fit, "error": error}
    if model is None:
        row.update({k: math.nan for k in METRIC_COLUMNS})
        return row
    # the bench's command range, neutral (u_max/2) at the start, as in the paper's trials
    dmc = DMC(model, p=setting.p, m=setting.m, lam=setting.lam, u0=0.5 * params.u_max,
              u_min=0.0, u_max=params.u_max)
    plant = PneumaticCylinder(params, x0=x0, seed=seeds.loop_noise)
    metrics = run_closed_loop(dmc, plant, reference, Ts=Ts).metrics()
    row.update({k: getattr(metrics, k) for k in METRIC_COLUMNS})
    return row


# --------------------------------------------------------------------------- result
@dataclass(frozen=True)
class SweepResult:
    """Rows of a sweep, one per closed loop, in grid order (setting-major).

    Attributes
    ----------
    rows : tuple of dict
        Columns :data:`KEY_COLUMNS`, the bench's :data:`~mpc.experiments.sweep_grid.BENCH_COLUMNS`,
        ``fit_percent``, ``error`` and :data:`METRIC_COLUMNS`.
    settings : tuple of TrialSetting
        The settings swept.
    benches : tuple of CylinderParams
        The benches (index = the ``bench`` column).
    seeds : tuple of ScenarioSeeds
        The seeds (index = the ``seed`` column).
    """

    rows: tuple[dict[str, Any], ...] = field(repr=False)
    settings: tuple[TrialSetting, ...]
    benches: tuple[CylinderParams, ...] = field(repr=False)
    seeds: tuple[ScenarioSeeds, ...] = field(repr=False)

    def to_frame(self) -> Any:
        """The tidy :class:`pandas.DataFrame`: one row per closed loop, one column per
        variable (setting, scenario, bench parameters, identification fit, metrics)."""
        import pandas as pd

        return pd.DataFrame(list(self.rows), columns=list(_COLUMNS))

    def to_csv(self, path: str | Path) -> Path:
        """Write :meth:`to_frame` as CSV (no index column) and return the path.

        Parameters
        ----------
        path : str or Path
            File to write.
        """
        path = Path(path)
        self.to_frame().to_csv(path, index=False)
        return path


_COLUMNS = KEY_COLUMNS + BENCH_COLUMNS + ("fit_percent", "error") + METRIC_COLUMNS


# --------------------------------------------------------------------------- running
@dataclass(frozen=True)
class _Grid:
    settings: tuple[TrialSetting, ...]
    benches: tuple[CylinderParams, ...]
    seeds: tuple[ScenarioSeeds, ...]

    def scenarios(self) -> list[tuple[int, int]]:
        return [(b, j) for b in range(len(self.benches)) for j in range(len(self.seeds))]

    def tasks(self) -> list[tuple[int, int, int]]:
        return [(i, b, j) for i in range(len(self.settings)) for b, j in self.scenarios()]

    def row(self, i: int, b: int, j: int, result: Mapping[str, Any]) -> dict[str, Any]:
        s = self.settings[i]
        return {"p": s.p, "m": s.m, "lam": s.lam, "bench": b, "seed": j,
                **bench_row(self.benches[b]), **result}


def _run_serial(grid: _Grid, args: tuple, tick: Any) -> list[dict[str, Any]]:
    Ts, ident_kw, reference, x0 = args
    ident = {(b, j): identify_task(grid.benches[b], grid.seeds[j], Ts, ident_kw)
             for b, j in grid.scenarios()}
    rows = []
    for i, b, j in grid.tasks():
        rows.append(grid.row(i, b, j, loop_task(ident[b, j], grid.settings[i], grid.benches[b],
                                                grid.seeds[j], reference, Ts, x0)))
        tick()
    return rows


def _run_dask(grid: _Grid, args: tuple, tick: Any, client: Any) -> list[dict[str, Any]]:
    from distributed import as_completed

    Ts, ident_kw, reference, x0 = args
    # two client.map calls: one graph update each, not one per task (submit per task costs
    # the scheduler a message per closed loop)
    scen = grid.scenarios()
    ident = dict(zip(scen, client.map(identify_task, [grid.benches[b] for b, _ in scen],
                                      [grid.seeds[j] for _, j in scen], [Ts] * len(scen),
                                      [ident_kw] * len(scen), pure=False)))
    tasks = grid.tasks()
    n = len(tasks)
    futures = client.map(loop_task, [ident[b, j] for _, b, j in tasks],
                         [grid.settings[i] for i, _, _ in tasks],
                         [grid.benches[b] for _, b, _ in tasks], [grid.seeds[j] for _, _, j in tasks],
                         [reference] * n, [Ts] * n, [x0] * n, pure=False)
    index = {f.key: k for k, f in enumerate(futures)}
    results: list[Any] = [None] * n
    for fut in as_completed(futures):
        results[index[fut.key]] = fut.result()
        tick()
    return [grid.row(i, b, j, results[k]) for k, (i, b, j) in enumerate(tasks)]


def _local_cluster(workers: int | None) -> tuple[Any, Any]:
    from distributed import Client, LocalCluster

    n = workers if workers is not None else (os.cpu_count() or 1)
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=None)
    return cluster, Client(cluster)


def _connect(client: Any, workers: int | None) -> tuple[Any, Any, bool]:
    """``(client, cluster_or_None, owned)`` for the ``client`` argument of :func:`run_sweep`."""
    from distributed import Client

    if client is None:
        cluster, c = _local_cluster(workers)
        return c, cluster, True
    if isinstance(client, str):
        return Client(client), None, True
    if isinstance(client, Client):
        return client, None, False
    raise MPCTypeError("client must be None (a LocalCluster), a distributed.Client or a "
                       f"scheduler address string, got {type(client).__name__}")


def _checked_settings(settings: Sequence[TrialSetting] | None) -> tuple[TrialSetting, ...]:
    settings = paper_trials() if settings is None else tuple(settings)
    if not settings:
        raise MPCValueError("settings must hold at least one TrialSetting")
    for s in settings:
        if not isinstance(s, TrialSetting):
            raise MPCTypeError(f"settings must hold TrialSetting items, got {type(s).__name__}")
        if not (isinstance(s.p, int) and isinstance(s.m, int) and 1 <= s.m <= s.p
                and isinstance(s.lam, (int, float)) and s.lam >= 0):
            raise MPCValueError(f"settings must have integers 1 <= m <= p and λ >= 0, got {s}")
    if len(set(settings)) != len(settings):
        raise MPCValueError("settings must not repeat a setting (rows are keyed by p, m, λ)")
    return settings


def _checked_identify_kwargs(kwargs: Mapping[str, Any] | None) -> dict[str, Any]:
    kwargs = dict(kwargs or {})
    allowed = set(inspect.signature(identify_plant).parameters) - {"plant", "Ts", "seed"}
    unknown = sorted(set(kwargs) - allowed)
    if unknown:
        raise MPCValueError(f"identify_kwargs has unknown names {unknown}; allowed: {sorted(allowed)}")
    return kwargs


def _checked_x0(x0: object, benches: Sequence[CylinderParams]) -> float:
    x = check_real("x0", x0)
    L = min(b.L for b in benches)
    if not 0.0 <= x <= L:
        raise MPCValueError(f"x0 must be in [0, L = {L!r}] m, got {x0!r}")
    return x


#: Largest number of worker processes of the local cluster.
MAX_WORKERS = 256


def run_sweep(
    settings: Sequence[TrialSetting] | None = None,
    scatter: Scatter | None = None,
    seeds: int = 1,
    client: Any = None,
    *,
    workers: int | None = None,
    bench: CylinderParams | None = None,
    root_seed: int = 0,
    reference: StepReference | None = None,
    Ts: float = 0.01,
    x0: float = 0.1,
    identify_kwargs: Mapping[str, Any] | None = None,
    progress: ProgressCallback | None = None,
) -> SweepResult:
    """Run every DMC setting on every (bench, seed) scenario; one closed loop per task.

    Parameters
    ----------
    settings : sequence of TrialSetting, optional
        The (p, m, λ) settings; default the paper's twelve (:func:`paper_trials`).
    scatter : Scatter or None, optional
        Bench parameter scatter (friction, mass, supply, valve lag, delay, noise); None
        (default): the base bench alone.
    seeds : int, optional
        Seed indices per bench, >= 1 (identification and noise seeds of each are spawned
        from ``SeedSequence(root_seed)``).
    client : None, distributed.Client or str, optional
        None: a :class:`distributed.LocalCluster` with one worker process per core (or
        ``workers``), closed at the end; a Client: that cluster; a string: the address
        of a running scheduler.
    workers : int or None, optional
        Worker processes of the local cluster (``client=None``); 0 runs every task in
        this process, serially, without Dask.
    bench : CylinderParams, optional
        The base bench (default ``CylinderParams()``, the paper's ideal bench).
    root_seed : int, optional
        Entropy of the root ``SeedSequence``, >= 0.
    reference : StepReference, optional
        The setpoint; default :func:`~mpc.reference.paper_reference`.
    Ts : float, optional
        Sampling period [s], > 0.
    x0 : float, optional
        Start position of each closed loop [m].
    identify_kwargs : mapping, optional
        Further arguments of :func:`identification.identify_plant` (e.g. ``{"n": 1000}``).
    progress : callable, optional
        ``progress(done, total)`` over completed closed-loop tasks
        (:mod:`mpc.experiments._progress`).

    Returns
    -------
    SweepResult
    """
    settings = _checked_settings(settings)
    grid = _Grid(settings, draw_benches(scatter, CylinderParams() if bench is None else bench),
                 scenario_seeds(seeds, root_seed))
    if workers is not None:
        workers = check_int_in_range("workers", workers, 0, MAX_WORKERS)
    args = (check_period("Ts", Ts), _checked_identify_kwargs(identify_kwargs),
            paper_reference() if reference is None else reference, _checked_x0(x0, grid.benches))
    tick = progress_counter(progress, len(grid.tasks()))
    if workers == 0 and client is None:
        rows = _run_serial(grid, args, tick)
    else:
        c, cluster, owned = _connect(client, workers)
        try:
            rows = _run_dask(grid, args, tick, c)
        finally:
            if owned:
                c.close()
            if cluster is not None:
                cluster.close()
    logger.info("sweep: %d closed loops on %d scenarios", len(rows), len(grid.scenarios()))
    return SweepResult(tuple(rows), settings, grid.benches, grid.seeds)
