"""Scale of a sweep: serial against 2 local Dask workers, in the same run.

The sweep is the paper's twelve settings × 2 scattered benches × 2 seeds = 48 closed loops
(and 4 identifications, one per scenario), on the paper's full 15 s reference. Rounds
alternate serial (``workers=0``) and distributed (a 2-worker ``LocalCluster`` started once,
outside the timing, its workers warmed by one small sweep) so that load on the machine hits
both alike; the median and worst round of each are reported, and the speed-up is the ratio
of the medians (and, less sensitive to load that drifts, the median of the per-round ratios). The rows of every round are checked equal (wall-clock columns aside).

The machine's own parallel ceiling is measured in every round too (two CPU-bound spinning
processes against one; 2.0 on an idle 2-core machine), so the speed-up can be read against
what the load left available.

Per-task overhead, three ways:

* round trip of an empty task on the same cluster (``submit`` + result, 200 tasks at once,
  total time / 200 × workers: the scheduler's and the transport's cost per task);
* the sweep's own: (2 × distributed time − serial time) / tasks, i.e. worker time per task
  not spent computing (transfers, scheduling, waiting for the last task, and, on a loaded
  machine, CPU the workers waited for);
* CPU time: the CPU seconds of every process involved (this one, which hosts the scheduler
  and the client, plus the workers, by ``getrusage``) minus the serial run's, per task; it
  is the work the distribution adds, whatever the load.

Run: ``PYTHONPATH=. /work/venv/bin/python benchmarks/bench_sweep.py [--rounds 3]``
"""

from __future__ import annotations

import os

# One BLAS/OpenMP thread in this process, as Dask's nanny sets for its workers
# (distributed.nanny.pre-spawn-environ): a serial baseline that spins extra BLAS threads on
# the same cores would use more than one core and hide part of the speed-up.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import multiprocessing as mp  # noqa: E402
import resource  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from typing import Any  # noqa: E402

from mpc.experiments import Scatter, paper_trials, run_sweep  # noqa: E402
from mpc.experiments.sweep import TIMING_COLUMNS  # noqa: E402

GRID = dict(scatter=Scatter(samples=2, seed=1), seeds=2)
WORKERS = 2


def _noop() -> None:
    return None


def _noop_arg(_: int) -> None:
    return None


def _spin(n: int = 20_000_000) -> None:
    x = 0
    for i in range(n):
        x += i


def _parallel_ceiling(pool: Any) -> float:
    """What 2 processes can get on this machine now: 2 × (time of one CPU-bound spin here) /
    (time of two spins in the 2 started processes of ``pool`` at once). 2.0 on an idle
    2-core machine."""
    t0 = time.perf_counter()
    _spin()
    one = time.perf_counter() - t0
    t0 = time.perf_counter()
    pool.map(_spin, [20_000_000] * WORKERS, chunksize=1)
    return WORKERS * one / (time.perf_counter() - t0)


def _cpu_seconds() -> float:
    """CPU time (user + system) of the calling process [s]."""
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


def _timed(client=None, **kw):
    """Wall time, CPU time of every process involved (this one, which also hosts the
    scheduler, and the workers) and the deterministic rows of one sweep."""
    cpu0 = _cpu_seconds() + (sum(client.run(_cpu_seconds).values()) if client else 0.0)
    t0 = time.perf_counter()
    res = run_sweep(paper_trials(), **GRID, client=client, **kw)
    wall = time.perf_counter() - t0
    cpu = _cpu_seconds() + (sum(client.run(_cpu_seconds).values()) if client else 0.0) - cpu0
    return wall, cpu, res.to_frame().drop(columns=list(TIMING_COLUMNS))


def _task_round_trip(client, n: int = 200) -> float:
    t0 = time.perf_counter()
    client.gather(client.map(lambda i: _noop(), range(n), pure=False))
    return (time.perf_counter() - t0) / n


def main() -> None:
    from distributed import Client, LocalCluster

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    rounds = ap.parse_args().rounds
    t0 = time.perf_counter()
    cluster = LocalCluster(n_workers=WORKERS, threads_per_worker=1, processes=True,
                           dashboard_address=None)
    client = Client(cluster)
    startup = time.perf_counter() - t0
    pool = mp.get_context("spawn").Pool(WORKERS)
    pool.map(_noop_arg, range(WORKERS))  # started and imported before any timing
    try:
        t0 = time.perf_counter()
        run_sweep(paper_trials()[:2], scatter=Scatter(samples=2), seeds=1, client=client,
                  identify_kwargs={"n": 300})  # imports and numba cache load on each worker
        warm = time.perf_counter() - t0
        serial, dist, cpu_s, cpu_d, frames, ceiling = [], [], [], [], [], []
        for _ in range(rounds):
            ceiling.append(_parallel_ceiling(pool))
            ts, cs, fs = _timed(workers=0)
            td, cd, fd = _timed(client=client)
            serial.append(ts)
            dist.append(td)
            cpu_s.append(cs)
            cpu_d.append(cd)
            frames += [fs, fd]
        rt = _task_round_trip(client)
    finally:
        pool.close()
        pool.join()
        client.close()
        cluster.close()
    n = len(frames[0])
    same = all(f.equals(frames[0]) for f in frames)
    ms, md = statistics.median(serial), statistics.median(dist)
    print(f"sweep: {n} closed loops + 4 identifications; {rounds} rounds, alternating")
    print(f"serial (workers=0):      median {ms:6.2f} s, worst {max(serial):6.2f} s")
    print(f"LocalCluster, {WORKERS} workers: median {md:6.2f} s, worst {max(dist):6.2f} s")
    print(f"speed-up (median serial / median distributed): {ms / md:.2f}")
    pairs = sorted(a / b for a, b in zip(serial, dist))
    print(f"speed-up per round (serial / the distributed round after it): median "
          f"{statistics.median(pairs):.2f}, range {pairs[0]:.2f}-{pairs[-1]:.2f}")
    cmed = statistics.median(ceiling)
    print(f"parallel ceiling of the machine in the same rounds (2 spinning processes vs 1): "
          f"median {cmed:.2f}, range {min(ceiling):.2f}-{max(ceiling):.2f}; sweep speed-up / "
          f"ceiling = {ms / md / cmed:.2f}")
    print(f"rows identical serial/distributed in every round: {same}")
    print(f"per-task overhead, empty task round trip: {rt * WORKERS * 1e3:.2f} ms of worker time")
    print(f"per-task overhead, sweep: ({WORKERS} x {md:.2f} - {ms:.2f}) / {n} = "
          f"{(WORKERS * md - ms) / n * 1e3:.1f} ms")
    cs, cd = statistics.median(cpu_s), statistics.median(cpu_d)
    print(f"CPU time (all processes): serial {cs:.2f} s, distributed {cd:.2f} s; per-task CPU "
          f"overhead ({cd:.2f} - {cs:.2f}) / {n} = {(cd - cs) / n * 1e3:.1f} ms")
    print(f"load average at the end: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"one-off: cluster start {startup:.1f} s, worker warm-up sweep {warm:.1f} s")


if __name__ == "__main__":
    main()
