"""Adaptation: the bench changes under load and the self-tuning DMC follows.

:func:`run_adaptation_demo` runs one pass of :func:`mpc.paper_reference` on the default
bench, then changes the bench in the middle of the run (:meth:`PneumaticCylinder.set_params`,
the state kept): by default the payload grows from 2 to 12 kg and the supply drops from 7 to
4 bar gauge, the valve span scaled to the supply (:func:`changed_params`). Two more passes
follow. Rows, each on its own copy of that run:

* **fixed DMC** — the paper's DMC (p = m = 20, λ = 80) on the step response identified on
  the default bench (:func:`identification.identify_plant`), throughout;
* **self-tuning DMC** — :class:`mpc.SelfTuningDMC` started from the same model;
* **oracle DMC** — the same DMC, whose model is replaced at the change by the one
  identified off-line on the changed bench (:meth:`DMC.replace_model`);
* **NMPC (nominal)** — :class:`mpc.NonlinearMPC` with the default bench's parameters on the
  true state (offset-free, as in :mod:`mpc.experiments.comparison`), optional.

:func:`run_adaptation_study` draws random changes (payload, supply, static and Coulomb
friction) and compares the fixed and the self-tuning DMC on each. Figures: docs/self-tuning.md.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Callable

import numpy as np

from identification import identify_plant
from plant import CylinderParams, PneumaticCylinder

from .._validation import MAX_COUNT, check_int_in_range
from ..loop.closed_loop import Trajectory, run_closed_loop
from ..constraints import BENCH_CONSTRAINTS
from ..errors import MPCTypeError
from ..loop.metrics import Metrics, compute_metrics
from ..nmpc import ExtendedKalmanFilter, NonlinearMPC, StateFeedback
from ..nmpc.model import SmoothCylinderModel
from ..loop.presets import make_controller
from ..loop.reference import StepReference, paper_reference
from ..report import Column, Table, figure_or_new
from ..controllers.self_tuning import SelfTuningDMC
from ..step_response import StepResponse
from ._progress import ProgressCallback, progress_counter

__all__ = ["AdaptationResult", "AdaptationRow", "StudyResult", "changed_params", "random_change",
           "run_adaptation_demo", "run_adaptation_study"]

BAR = 1e5


def changed_params(base: CylinderParams | None = None, *, payload: float = 12.0, supply_gauge: float = 4.0,
                   friction_scale: tuple[float, float] = (1.0, 1.0)) -> CylinderParams:
    """The bench after a change: moving mass ``payload`` [kg], supply ``supply_gauge`` [bar
    gauge] with the valve span scaled to it (``valve_gain`` times the ratio of the gauge
    pressures, so ``u_max`` still reaches the supply), static and Coulomb friction scaled
    (Coulomb capped at the static level).

    Parameters
    ----------
    base : CylinderParams or None
        The bench before the change (default ``CylinderParams()``, 7 bar gauge, 2 kg).
    payload : float, default 12.0
        New moving mass [kg], ``> 0``.
    supply_gauge : float, default 4.0
        New supply pressure above atmosphere [bar], ``> 0``.
    friction_scale : (float, float), default (1, 1)
        Factors on ``F_s`` and ``F_c``, ``>= 0``.
    """
    b = CylinderParams() if base is None else base
    if not isinstance(b, CylinderParams):
        raise MPCTypeError(f"base must be a CylinderParams or None, got {type(b).__name__}")
    p_sup = b.P_atm + float(supply_gauge) * BAR
    span = (p_sup - b.P_atm) / (b.P_supply - b.P_atm)
    f_s = b.F_s * float(friction_scale[0])
    f_c = min(b.F_c * float(friction_scale[1]), f_s)
    return replace(b, M=float(payload), P_supply=p_sup, valve_gain=b.valve_gain * span, F_s=f_s, F_c=f_c)


def random_change(rng: np.random.Generator, base: CylinderParams | None = None) -> CylinderParams:
    """One random change of the study: payload U(1, 15) kg, supply U(4, 8) bar gauge, static
    and Coulomb friction each times U(0.7, 1.3).

    Parameters
    ----------
    rng : numpy.random.Generator
        The seeded generator.
    base : CylinderParams or None
        The bench before the change (default ``CylinderParams()``).
    """
    return changed_params(base, payload=rng.uniform(1.0, 15.0), supply_gauge=rng.uniform(4.0, 8.0),
                          friction_scale=(rng.uniform(0.7, 1.3), rng.uniform(0.7, 1.3)))


class _ChangingBench:
    """The bench whose parameters change before sample ``at`` (``on_change`` called then)."""

    def __init__(self, before: CylinderParams, after: CylinderParams, at: int, x0: float,
                 on_change: Callable[[], None] | None = None, Ts: float = 0.01) -> None:
        self.cyl = PneumaticCylinder(before, x0=x0, Ts=Ts)
        self.before, self.after, self.at, self.on_change, self.k = before, after, at, on_change, 0

    @property
    def Ts(self) -> float:
        return self.cyl.Ts

    def reset(self) -> None:
        self.cyl.set_params(self.before)
        self.cyl.reset()
        self.k = 0

    def step(self, u: float, Ts: float | None = None) -> float:
        self.k += 1
        if self.k == self.at:
            self.cyl.set_params(self.after)
            if self.on_change is not None:
                self.on_change()
        return self.cyl.step(u, Ts)


@dataclass(frozen=True)
class AdaptationRow:
    """One controller over the whole run.

    Attributes
    ----------
    controller : str
        Row label.
    passes : tuple of Metrics
        The metrics of each pass of the reference (the first on the default bench).
    swaps : int
        Models swapped in (the self-tuning DMC; 1 for the oracle, 0 otherwise).
    u_violations, y_violations : int
        Samples of the whole run with the command outside 0-10 V / the position outside
        0-500 mm.
    trajectory : Trajectory
        The whole run.
    """

    controller: str
    passes: tuple[Metrics, ...]
    swaps: int
    u_violations: int
    y_violations: int
    trajectory: Trajectory


@dataclass(frozen=True)
class AdaptationResult:
    """Result of :func:`run_adaptation_demo`.

    Attributes
    ----------
    rows : tuple of AdaptationRow
        Fixed, self-tuning, oracle DMC and (optionally) NMPC.
    before, after : CylinderParams
        The bench before and after the change.
    n_passes : int
        Passes of the reference (1 before the change).
    models : tuple of StepResponse
        The nominal, the oracle and the self-tuning DMC's final step responses.
    """

    rows: tuple[AdaptationRow, ...]
    before: CylinderParams
    after: CylinderParams
    n_passes: int
    models: tuple[StepResponse, ...]

    def row(self, prefix: str) -> AdaptationRow:
        """The first row whose label starts with ``prefix``.

        Parameters
        ----------
        prefix : str
            Start of the label, e.g. ``"self-tuning"``.
        """
        for r in self.rows:
            if r.controller.startswith(prefix):
                return r
        raise KeyError(prefix)

    def table(self) -> Table:
        """IAE [mm·s], overshoot [mm] and SSE [mm] per pass, swaps and violations."""
        cols = [Column("controller", csv_header="controller")]
        for i in range(self.n_passes):
            tag = "before" if i == 0 else f"after {i}"
            cols += [Column(f"IAE {tag}", ".1f", csv_header=f"iae_{i + 1}"),
                     Column(f"OS {tag}", ".1f", csv_header=f"overshoot_{i + 1}"),
                     Column(f"SSE {tag}", ".2f", csv_header=f"sse_{i + 1}")]
        cols += [Column("swaps", csv_header="swaps"), Column("u/y viol.", csv_header="violations")]
        rows = [(r.controller, *[v for m in r.passes for v in (m.iae, m.overshoot, m.sse)], r.swaps,
                 f"{r.u_violations}/{r.y_violations}") for r in self.rows]
        return Table(cols, rows)

    def plot(self, fig: Any = None) -> Any:
        """Positions of every row over the run, the change marked.

        Parameters
        ----------
        fig : matplotlib.figure.Figure or None
            Figure to draw into (default a new 10 x 4 in figure).

        Returns
        -------
        matplotlib.figure.Figure
        """
        fig = figure_or_new(fig, (10, 4))
        ax = fig.add_subplot(1, 1, 1)
        tr0 = self.rows[0].trajectory
        ax.plot(tr0.t, tr0.w, "k--", lw=1, label="setpoint")
        for r in self.rows:
            ax.plot(r.trajectory.t, r.trajectory.y, lw=1, label=r.controller)
        t_change = tr0.t[tr0.t.size // self.n_passes]
        ax.axvline(t_change, color="grey", lw=1)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("position [mm]")
        ax.legend(fontsize=8)
        return fig


def _pass_metrics(tr: Trajectory, n_passes: int) -> tuple[Metrics, ...]:
    n = tr.t.size // n_passes
    out = []
    for i in range(n_passes):
        s = slice(i * n, (i + 1) * n)
        u_init = tr.u_init if i == 0 else float(tr.u[i * n - 1])
        out.append(compute_metrics(tr.t[s] - tr.t[i * n], tr.y[s], tr.u[s], tr.w[s], Ts=tr.Ts, u_init=u_init))
    return tuple(out)


def _row(name: str, tr: Trajectory, n_passes: int, swaps: int) -> AdaptationRow:
    whole = tr.metrics()
    return AdaptationRow(name, _pass_metrics(tr, n_passes), int(swaps), whole.u_violations,
                         whole.y_violations, tr)


def _repeated(reference: StepReference, n: int) -> StepReference:
    return StepReference(reference.levels * n, reference.durations * n)


def _run(make: Callable[[Any], Any], before: CylinderParams, after: CylinderParams, ref: StepReference,
         n_per: int, Ts: float, x0: float, on_change: Callable[[Any], None] | None = None) -> tuple[Any, Trajectory]:
    """One run: ``make(cylinder)`` builds the controller, ``on_change(controller)`` is
    called at the change."""
    holder: list[Any] = []
    hook = None if on_change is None else (lambda: on_change(holder[0]))
    bench = _ChangingBench(before, after, n_per, x0, hook, Ts=Ts)
    holder.append(make(bench.cyl))
    return holder[0], run_closed_loop(holder[0], bench, ref, Ts=Ts)


def _nmpc(params: CylinderParams, cyl: PneumaticCylinder, Ts: float) -> Any:
    """The offset-free NMPC on the true state with the nominal parameters."""
    smooth = SmoothCylinderModel(params)
    filt = ExtendedKalmanFilter(params, model=smooth, disturbance_std=10.0)
    return NonlinearMPC(params, horizon=20, Ts=Ts, constraints=BENCH_CONSTRAINTS, solver="rti", jit=False,
                        model=smooth, estimator=StateFeedback(cyl, filt))


def run_adaptation_demo(seed: int = 0, *, after: CylinderParams | None = None, n_passes: int = 3,
                        Ts: float = 0.01, x0: float = 0.1, reference: StepReference | None = None,
                        nominal: StepResponse | None = None, oracle: StepResponse | None = None,
                        include_nmpc: bool = True, self_tuning: dict[str, Any] | None = None,
                        progress: ProgressCallback | None = None) -> AdaptationResult:
    """The adaptation experiment of the module docstring.

    Parameters
    ----------
    seed : int, default 0
        Seed of the identification experiments (nominal and oracle models).
    after : CylinderParams or None
        The bench after the change; default :func:`changed_params` (12 kg, 4 bar gauge).
    n_passes : int, default 3
        Passes of the reference, ``>= 2``; the change comes after the first.
    Ts : float, default 0.01
        Sampling period [s].
    x0 : float, default 0.1
        Start position [m] (the reference starts at 100 mm).
    reference : StepReference or None
        One pass; default :func:`mpc.paper_reference` (15 s).
    nominal, oracle : StepResponse or None
        The models identified on the default and on the changed bench; default by
        :func:`identification.identify_plant` with ``seed`` (a few seconds each).
    include_nmpc : bool, default True
        Add the NMPC row (the slowest of the runs).
    self_tuning : dict or None
        Keyword arguments of :class:`mpc.SelfTuningDMC` over the defaults.
    progress : callable or None
        ``progress(done, total)`` after each run.

    Returns
    -------
    AdaptationResult
    """
    n_passes = check_int_in_range("n_passes", n_passes, 2, MAX_COUNT)
    before = CylinderParams()
    after = changed_params(before) if after is None else after
    ref1 = paper_reference() if reference is None else reference
    ref, n_per = _repeated(ref1, n_passes), int(round(ref1.duration / Ts))
    if nominal is None:
        nominal = identify_plant(PneumaticCylinder(before), Ts=Ts, seed=seed).step_response
    if oracle is None:
        oracle = identify_plant(PneumaticCylinder(after), Ts=Ts, seed=seed).step_response
    tick = progress_counter(progress, 4 if include_nmpc else 3)
    rows = []
    _, tr = _run(lambda cyl: make_controller("dmc", nominal), before, after, ref, n_per, Ts, x0)
    rows.append(_row("fixed DMC (nominal model)", tr, n_passes, 0))
    tick()
    st, tr = _run(lambda cyl: SelfTuningDMC(make_controller("dmc", nominal), **(self_tuning or {})), before, after, ref,
                  n_per, Ts, x0)
    rows.append(_row("self-tuning DMC", tr, n_passes, st.swaps))
    tick()
    _, tr = _run(lambda cyl: make_controller("dmc", nominal), before, after, ref, n_per, Ts, x0,
                 on_change=lambda ctl: ctl.replace_model(oracle))
    rows.append(_row("oracle DMC (re-identified off-line)", tr, n_passes, 1))
    tick()
    if include_nmpc:
        _, tr = _run(lambda cyl: _nmpc(before, cyl, Ts), before, after, ref, n_per, Ts, x0)
        rows.append(_row("NMPC (nominal parameters)", tr, n_passes, 0))
        tick()
    return AdaptationResult(tuple(rows), before, after, n_passes, (nominal, oracle, st.model))


@dataclass(frozen=True)
class StudyResult:
    """Result of :func:`run_adaptation_study`: one row per random change.

    Attributes
    ----------
    changes : tuple of CylinderParams
        The benches after each change.
    fixed, self_tuning : tuple of AdaptationRow
        The two controllers on each.
    """

    changes: tuple[CylinderParams, ...]
    fixed: tuple[AdaptationRow, ...]
    self_tuning: tuple[AdaptationRow, ...]

    def ratios(self) -> np.ndarray:
        """IAE of the self-tuning over the fixed DMC after the change (all passes after it)."""
        return np.array([_after_iae(s) / _after_iae(f) for f, s in zip(self.fixed, self.self_tuning)])

    def table(self) -> Table:
        """Change, IAE after it (both), ratio, swaps, overshoot and violations."""
        cols = [Column("#"), Column("payload kg", ".1f"), Column("supply bar g", ".2f"),
                Column("F_s N", ".0f"), Column("F_c N", ".0f"), Column("IAE fixed", ".1f"),
                Column("IAE self-tuning", ".1f"), Column("ratio", ".3f"), Column("swaps"),
                Column("OS last fixed/st", csv_header="overshoot"), Column("u/y viol. st", csv_header="violations")]
        rows = []
        for i, (c, f, s, r) in enumerate(zip(self.changes, self.fixed, self.self_tuning, self.ratios())):
            rows.append((i, c.M, (c.P_supply - c.P_atm) / BAR, c.F_s, c.F_c, _after_iae(f), _after_iae(s), r,
                         s.swaps, f"{f.passes[-1].overshoot:.1f}/{s.passes[-1].overshoot:.1f}",
                         f"{s.u_violations}/{s.y_violations}"))
        return Table(cols, rows)


def _after_iae(row: AdaptationRow) -> float:
    return float(sum(m.iae for m in row.passes[1:]))


def run_adaptation_study(n: int = 20, seed: int = 0, *, nominal: StepResponse | None = None,
                         n_passes: int = 3, Ts: float = 0.01, x0: float = 0.1,
                         reference: StepReference | None = None, self_tuning: dict[str, Any] | None = None,
                         progress: ProgressCallback | None = None) -> StudyResult:
    """Fixed against self-tuning DMC on ``n`` random changes (:func:`random_change`).

    Parameters
    ----------
    n : int, default 20
        Number of changes, ``>= 1``.
    seed : int, default 0
        Seed of the changes (and of the nominal identification).
    nominal : StepResponse or None
        The model of the default bench; default identified with ``seed``.
    n_passes : int, default 3
        Passes of the reference, ``>= 2`` (the change after the first).
    Ts : float, default 0.01
        Sampling period [s].
    x0 : float, default 0.1
        Start position [m].
    reference : StepReference or None
        One pass; default :func:`mpc.paper_reference`.
    self_tuning : dict or None
        Keyword arguments of :class:`mpc.SelfTuningDMC` over the defaults.
    progress : callable or None
        ``progress(done, total)`` after each change.
    """
    n = check_int_in_range("n", n, 1, MAX_COUNT)
    n_passes = check_int_in_range("n_passes", n_passes, 2, MAX_COUNT)
    before = CylinderParams()
    ref1 = paper_reference() if reference is None else reference
    ref, n_per = _repeated(ref1, n_passes), int(round(ref1.duration / Ts))
    if nominal is None:
        nominal = identify_plant(PneumaticCylinder(before), Ts=Ts, seed=seed).step_response
    rng = np.random.default_rng(seed)
    tick = progress_counter(progress, n)
    changes, fixed, tuned = [], [], []
    for _ in range(n):
        after = random_change(rng, before)
        _, tr = _run(lambda cyl: make_controller("dmc", nominal), before, after, ref, n_per, Ts, x0)
        fixed.append(_row("fixed DMC", tr, n_passes, 0))
        st, tr = _run(lambda cyl: SelfTuningDMC(make_controller("dmc", nominal), **(self_tuning or {})), before, after,
                      ref, n_per, Ts, x0)
        tuned.append(_row("self-tuning DMC", tr, n_passes, st.swaps))
        changes.append(after)
        tick()
    return StudyResult(tuple(changes), tuple(fixed), tuple(tuned))
