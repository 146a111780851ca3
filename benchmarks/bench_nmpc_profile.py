"""Where the one-axis NMPC's step spends its time: CPU time of the controller's thread by part.

The default configuration (``NonlinearMPC(CylinderParams(), horizon=20, Ts=0.01,
constraints=BENCH_CONSTRAINTS)``, compiled through the on-disk cache) on the paper's reference
(15 s, previewed setpoints), with the default EKF and with state feedback, for each real-time
iteration given (``rti``: the condensed step, the default; ``rti-sqp``: ``sqpmethod``'s).
Every part is timed with ``time.thread_time`` (the CPU time of the calling thread, which a
descheduled process does not accumulate, so the shares hold on a loaded machine):

* the estimator (EKF or the state read), the warm start (shift and simulation), the solver
  call, the use of its solution, and the rest of ``step`` (checks, parameter vector);
* inside the solver call, for ``rti``: the linearisation (one evaluation of the compiled
  ``nlp_jac_fg``), the QP solves (dense, and the uncondensed one on ill-conditioned steps) and
  the rest (condensing, expansion, NumPy); for ``rti-sqp``: ``sqpmethod``'s own statistics
  (``t_proc_nlp_jac_fg``: its two evaluations of the linearisation, ``t_proc_QP``) and the rest
  (its internals and the conversions of the call).

The first step (the cold start) is left out. Medians per step in ms and as a share of the
step's median.

Usage::

    PYTHONPATH=. .venv/bin/python benchmarks/bench_nmpc_profile.py --solvers rti rti-sqp
"""

from __future__ import annotations

import argparse
import time
import warnings
from collections import defaultdict
from typing import Any, Callable

import numpy as np

from mpc import BENCH_CONSTRAINTS, OverrunWarning, paper_reference, run_closed_loop
from mpc.nmpc import NonlinearMPC, SmoothCylinderModel, StateFeedback
from plant import CylinderParams, PneumaticCylinder

TS = 0.01


class _Parts:
    """CPU time of the calling thread per named part, one list entry per step."""

    def __init__(self) -> None:
        self.times: dict[str, list[float]] = defaultdict(list)
        self._open: dict[str, float] = defaultdict(float)

    def timed(self, name: str, f: Callable[..., Any]) -> Callable[..., Any]:
        def call(*args: Any, **kwargs: Any) -> Any:
            c0 = time.thread_time()
            try:
                return f(*args, **kwargs)
            finally:
                self._open[name] += time.thread_time() - c0
        return call

    def proxy(self, name: str, call: Any) -> Any:
        """``call`` (a :class:`mpc.nmpc.condensed_rti.DenseCall`) timed, its ``stats`` kept."""
        parts = self

        class Timed:
            __call__ = staticmethod(parts.timed(name, call))
            stats = staticmethod(call.stats)

        return Timed()

    def close_step(self) -> None:
        for name, t in self._open.items():
            self.times[name].append(t)
        self._open = defaultdict(float)


def _instrument(ctl: NonlinearMPC, parts: _Parts) -> None:
    """Wrap the parts of ``ctl``'s step (instance attributes; the class is untouched)."""
    for attr, name in (("_initial_guess", "warm start"), ("_use_solution", "use of the solution")):
        setattr(ctl, attr, parts.timed(name, getattr(ctl, attr)))
    call = ctl._call

    def solver_call(nlp: Any, *args: Any, **kwargs: Any) -> Any:
        c0 = time.thread_time()
        sol, stats = call(nlp, *args, **kwargs)
        parts._open["solver call"] += time.thread_time() - c0
        if nlp is ctl._nlp_solver and ctl.solver == "rti-sqp":
            parts._open["  sqpmethod: linearisation (2 evaluations)"] += stats.get("t_proc_nlp_jac_fg", 0.0)
            parts._open["  sqpmethod: QP"] += stats.get("t_proc_QP", 0.0)
        return sol, stats

    ctl._call = solver_call
    rti = ctl._nlp_solver
    if ctl.solver == "rti":
        rti._lin = parts.proxy("  condensed: linearisation", rti._lin)
        rti._qps = [parts.proxy("  condensed: QP", q) for q in rti._qps]
        rti._sparse_qp = parts.proxy("  condensed: QP", rti._sparse_qp)
    step = ctl.step

    def whole(y: Any, w: Any) -> float:
        c0 = time.thread_time()
        u = step(y, w)
        parts._open["step"] += time.thread_time() - c0
        parts.close_step()
        return u

    ctl.step = whole


def profile(solver: str, feedback: str, model: SmoothCylinderModel, cache_dir: str | None) -> dict[str, float]:
    """Median CPU ms per part over the paper's reference (the cold start left out)."""
    params = CylinderParams()
    cyl = PneumaticCylinder(params, x0=0.1)
    ctl = NonlinearMPC(params, horizon=20, Ts=TS, constraints=BENCH_CONSTRAINTS, model=model, solver=solver,
                       cache_dir=cache_dir, estimator=StateFeedback(cyl) if feedback == "state feedback" else "ekf")
    parts = _Parts()
    ctl._estimator.estimate = parts.timed("estimator", ctl._estimator.estimate)
    _instrument(ctl, parts)
    run_closed_loop(ctl, cyl, paper_reference(), Ts=TS, preview=True)
    med = {name: float(np.median(v[1:])) * 1e3 for name, v in parts.times.items()}
    listed = ("estimator", "warm start", "solver call", "use of the solution")
    med["rest of step"] = med["step"] - sum(med.get(k, 0.0) for k in listed)
    inner = [k for k in med if k.startswith("  ")]
    med["  rest of the solver call"] = med["solver call"] - sum(med[k] for k in inner)
    return med


def markdown(results: dict[tuple[str, str], dict[str, float]]) -> str:
    keys = list(results)
    order = ["step", "estimator", "warm start", "solver call", "  condensed: linearisation", "  condensed: QP",
             "  sqpmethod: linearisation (2 evaluations)", "  sqpmethod: QP", "  rest of the solver call",
             "use of the solution", "rest of step"]
    head = "| part | " + " | ".join(f"{s}, {f}" for s, f in keys) + " |"
    lines = [head, "|---" * (len(keys) + 1) + "|"]
    for name in order:
        if not any(name in r for r in results.values()):
            continue
        cells = []
        for k in keys:
            r = results[k]
            cells.append(f"{r[name]:.3f} ms ({r[name] / r['step']:.0%})" if name in r else "")
        label = name.strip() if not name.startswith("  ") else "&nbsp;&nbsp;" + name.strip()
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--solvers", nargs="+", default=["rti", "rti-sqp"], choices=["rti", "rti-sqp"])
    ap.add_argument("--feedback", nargs="+", default=["EKF", "state feedback"], choices=["EKF", "state feedback"])
    ap.add_argument("--cache-dir", default=None, help="cache folder (default: the user's)")
    args = ap.parse_args()
    warnings.simplefilter("ignore", OverrunWarning)
    model = SmoothCylinderModel(CylinderParams())
    results = {(s, f): profile(s, f, model, args.cache_dir) for s in args.solvers for f in args.feedback}
    print("Median CPU time of the controller's thread per step (time.thread_time), the paper's reference:\n")
    print(markdown(results))


if __name__ == "__main__":
    main()
