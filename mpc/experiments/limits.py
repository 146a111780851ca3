"""Where limits matter: a large setpoint jump on the default bench with a tight slew limit and
a stroke bound just beyond the target.

The clipped unconstrained DMC (eq 21, then :meth:`Constraints.clip_move`) plans as if it could
brake at once; the slew limit then stops it from braking in time and it runs past the
stroke bound. The constrained DMC (:class:`~mpc.constrained_dmc.ConstrainedDMC`) knows the
slew limit over its control horizon and the stroke bound over its prediction horizon and
starts braking early enough, provided the horizon covers the braking distance (hence the
demo's longer prediction horizon, ``p = 40``). The stroke rows are tightened by
the identified model's speed-dependent margins (:func:`mpc.experiments.margins.bench_speed_margins`):
wide on the fast approach, small at rest beside the bound, so the target stays reachable. When the bound cannot be kept the controller uses the plan of
least predicted violation (:mod:`mpc.qp.min_violation`); solver trouble goes down the
fallback chain of :mod:`mpc.qp.chain`, and the table counts those steps. :func:`run_limits_demo` returns the metrics table
and draws the figure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from identification import IdentificationResult, identify_plant
from plant import CylinderParams, PneumaticCylinder

from .._validation import check_period
from ..loop.participants import solver_counts
from ..loop.closed_loop import Trajectory, run_closed_loop
from ..controllers.constrained_dmc import ConstrainedDMC
from ..constraints import Constraints
from ..controllers.dmc import DMC
from ..errors import MPCTypeError, MPCValueError
from ..loop.reference import StepReference
from ..report import Column, Table, figure_or_new, position_command_axes
from ..step_response import StepResponse
from ._progress import ProgressCallback, progress_counter
from .margins import bench_speed_margins

__all__ = ["LimitsDemoResult", "LimitsRow", "run_limits_demo"]


@dataclass(frozen=True)
class LimitsRow:
    """Figures of one controller (mm, V, s).

    Attributes
    ----------
    controller : str
        Row label (controller, backend and horizons).
    y_max : float
        Largest measured position [mm].
    overshoot : float
        Largest travel past the target in the direction of the jump [mm], ``>= 0``.
    y_violations : int
        Samples with the position outside the stroke bounds ``[y_min, y_max]``.
    worst_violation : float
        Largest excess over the stroke bounds [mm], ``>= 0``.
    at_end_stop : int
        Samples within 0.5 mm of the mechanical stroke end.
    max_slew : float
        Largest applied ``|Δu|`` [V per sample], the first move from ``u_init`` included.
    u_range : (float, float)
        Smallest and largest applied command [V].
    iae : float
        Integral of the absolute tracking error [mm·s].
    settling_time : float
        Settling time of :func:`mpc.loop.metrics.compute_metrics` [s].
    fallbacks : int
        Steps where the QP backend failed and the clipped eq 21 move was applied (0 for
        the clipped DMC).
    """

    controller: str
    y_max: float
    overshoot: float
    y_violations: int
    worst_violation: float
    at_end_stop: int
    max_slew: float
    u_range: tuple[float, float]
    iae: float
    settling_time: float
    fallbacks: int


_COLUMNS = tuple(Column(h, f) for h, f in (
    ("controller", None), ("max y mm", ".1f"), ("overshoot mm", ".1f"), ("samples > y_max", "d"),
    ("worst excess mm", ".1f"), ("samples at end stop", "d"), ("max abs Δu V", ".3f"), ("u range V", None),
    ("IAE mm·s", ".1f"), ("settling s", ".2f"), ("fallbacks", "d")))


@dataclass(frozen=True)
class LimitsDemoResult:
    """Rows, trajectories and settings of :func:`run_limits_demo`.

    Attributes
    ----------
    rows : tuple of LimitsRow
        One row of figures per controller, in the order of ``trajectories``: the clipped
        DMC, the constrained DMC per solver, then the constrained DMC with p = m = 20.
    trajectories : tuple of Trajectory
        The closed-loop runs (labels as in ``rows``), all with the same reference.
    constraints : Constraints
        The limits of the run: u in [0, 10] V, ``|Δu| <= du_max`` V per sample and the
        stroke bounds ``[0, y_max]`` mm, softened lexicographically in the constrained DMC
        (:mod:`mpc.qp.min_violation`) and unknown to the clipped DMC.
    target : float
        Setpoint after the jump [mm].
    stroke_end : float
        Mechanical end of the stroke, ``L`` of the bench in mm (500 mm by default).
    """

    rows: tuple[LimitsRow, ...]
    trajectories: tuple[Trajectory, ...]
    constraints: Constraints
    target: float
    stroke_end: float

    def table(self) -> Table:
        """The metrics as a :class:`~mpc.report.Table`, one row per controller."""
        rows = [(r.controller, r.y_max, r.overshoot, r.y_violations, r.worst_violation, r.at_end_stop,
                 r.max_slew, f"{r.u_range[0]:.2f}-{r.u_range[1]:.2f}", r.iae, r.settling_time, r.fallbacks)
                for r in self.rows]
        return Table(_COLUMNS, rows)

    def to_markdown(self) -> str:
        """The limits of the run in one sentence, then the metrics table."""
        c = self.constraints
        return (f"Jump to {self.target:.0f} mm; stroke bound y_max = {c.y_max:.0f} mm, slew "
                f"|Δu| ≤ {c.du_max:g} V/sample, u in [{c.u_min:g}, {c.u_max:g}] V; stroke end "
                f"{self.stroke_end:.0f} mm.\n\n" + self.table().to_markdown())

    def plot(self, fig: Any = None) -> Any:
        """Position (with target, stroke bound and end) and command of every controller.

        Parameters
        ----------
        fig : matplotlib.figure.Figure or None, optional
            Empty figure to draw two stacked axes on (position [mm] above command [V]);
            ``None`` (default) creates a 9 x 6 inch figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        fig = figure_or_new(fig, (9, 6))
        ax_y, ax_u = position_command_axes(fig, command_label="command u [V]")
        t = self.trajectories[0].t
        ax_y.plot(t, self.trajectories[0].w, "k--", lw=1, label="setpoint")
        ax_y.axhline(self.constraints.y_max, color="tab:red", lw=1, ls=":", label="stroke bound y_max")
        ax_y.axhline(self.stroke_end, color="0.4", lw=1.5, label="stroke end")
        styles = ("-", "--", "-.", ":")     # identical runs (e.g. two exact QP backends) stay visible
        for i, tr in enumerate(self.trajectories):
            same = [o.label for o in self.trajectories[:i]
                    if o.y.shape == tr.y.shape and np.allclose(o.y, tr.y, atol=1e-6) and np.allclose(o.u, tr.u, atol=1e-6)]
            label = tr.label + (f" (coincides with {same[0]})" if same else "")
            ls = styles[i % len(styles)]
            ax_y.plot(tr.t, tr.y, lw=1.3 if i == 0 else 1.6, ls=ls, label=label)
            ax_u.plot(tr.t, tr.u, lw=1.0 if i == 0 else 1.3, ls=ls, label=label)
        ax_y.legend(fontsize="small", loc="lower right")
        ax_y.set_title("Where limits matter: large jump, tight slew limit, stroke bound beyond the target")
        fig.tight_layout()
        return fig


def _row(name: str, tr: Trajectory, c: Constraints, target: float, y0: float, end: float, fb: int) -> LimitsRow:
    m = tr.metrics(u_limits=(c.u_min, c.u_max), y_limits=(c.y_min, c.y_max))
    y = np.asarray(tr.y)
    du = np.diff(np.r_[tr.u_init, tr.u])
    sign = 1.0 if target >= y0 else -1.0
    return LimitsRow(
        controller=name,
        y_max=float(y.max()),
        overshoot=float(max(0.0, np.max(sign * (y - target)))),
        y_violations=int(m.y_violations),
        worst_violation=float(max(0.0, y.max() - c.y_max, c.y_min - y.min())),
        at_end_stop=int(np.sum(y >= end - 0.5)),
        max_slew=float(np.abs(du).max()),
        u_range=(float(np.min(tr.u)), float(np.max(tr.u))),
        iae=float(m.iae),
        settling_time=float(m.settling_time),
        fallbacks=fb,
    )


def run_limits_demo(
    model: StepResponse | None = None,
    *,
    ident: IdentificationResult | None = None,
    start: float = 100.0,
    target: float = 450.0,
    y_max: float = 460.0,
    du_max: float = 0.2,
    p: int = 40,
    m: int = 10,
    lam: float = 80.0,
    duration: float = 3.0,
    solvers: tuple[str, ...] = ("daqp", "osqp"),
    seed: int = 0,
    Ts: float = 0.01,
    progress: ProgressCallback | None = None,
    y_margin: Any = "identified",
) -> LimitsDemoResult:
    """Run the clipped unconstrained DMC and the constrained DMC on the same jump.

    Parameters
    ----------
    model : StepResponse, optional
        Step-response model; default that of ``ident``, else identified from the bench
        (``identification.identify_plant``, ``seed``).
    ident : IdentificationResult or None, optional
        An identification of the default bench to take the model and the ``"identified"``
        margins from when ``model`` is None (the demo's, to identify once). Default None.
    start, target : float, optional
        Initial position and setpoint after 0.3 s (mm).
    y_max, du_max : float, optional
        Stroke bound (mm, just beyond the target) and slew limit (V per sample).
    p, m, lam : optional
        Horizons and move weight of both controllers. A constrained DMC with p = m = 20 is
        run as well, to show the effect of a horizon shorter than the braking distance.
    duration : float, optional
        Length of the run (s).
    solvers : tuple of str, optional
        QP backends of the constrained DMC, one row each; the first one also runs the
        p = m = 20 row. daqp (exact active set) shows the formulation; OSQP shows the same
        with its iteration budget (a counted fallback when it exceeds it).
    seed : int, optional
        Seed of the identification experiment behind the default ``model`` (default 0);
        unused when ``model`` is given (the plant is noise-free, so the runs themselves
        are deterministic).
    Ts : float, optional
        Sampling period [s], within :data:`mpc._validation.SAMPLING_PERIOD_RANGE`, of the
        identification and of the closed loops
        (default 0.01 s, the paper's); a given ``model`` must have the same ``Ts``.
    progress : callable, optional
        ``progress(done, total)`` after each closed loop (``len(solvers) + 2`` of them;
        :mod:`mpc.experiments._progress`). Default None.
    y_margin : float, array_like, None or "identified", optional
        Stroke margins of the constrained rows against model mismatch (mm per prediction
        step, ``ConstrainedDMC(y_margin=...)``), or :class:`identification.SpeedMargins`.
        ``"identified"`` (default): the identified model's speed-dependent 99 % margins,
        fitted on its validation experiment and a braking experiment at ``du_max``
        (:func:`mpc.experiments.margins.bench_speed_margins`), when ``model`` is identified
        here; none when a ``model`` is given; None: no margin.

    Returns
    -------
    LimitsDemoResult
    """
    Ts = check_period("Ts", Ts)
    if model is None:
        if ident is None:
            ident = identify_plant(PneumaticCylinder(CylinderParams()), Ts=Ts, seed=seed)
        elif not isinstance(ident, IdentificationResult):
            raise MPCTypeError(f"ident must be an IdentificationResult or None, got {type(ident).__name__}")
        model = ident.step_response
        if isinstance(y_margin, str) and y_margin == "identified":
            y_margin = bench_speed_margins(ident, max(p, 20), du_max, seed=seed)
    if isinstance(y_margin, str):
        if y_margin != "identified":
            raise MPCValueError(f"y_margin must be a number, an array, None or 'identified', got {y_margin!r}")
        y_margin = None
    params = CylinderParams()
    end = params.L * 1000.0
    c = Constraints(u_min=0.0, u_max=10.0, du_max=du_max, y_min=0.0, y_max=y_max)
    ref = StepReference((start, target), (0.3, duration - 0.3))
    ctls: list[tuple[str, Any]] = [(f"clipped DMC (eq 21 + clip, p={p}, m={m})", DMC(model, p, m, lam, u0=5.0, constraints=replace(c, y_min=-math.inf, y_max=math.inf)))]
    for s in solvers:
        ctls.append((f"constrained DMC ({s}, p={p}, m={m})",
                     ConstrainedDMC(model, p, m, lam, c, solver=s, u0=5.0, y_margin=y_margin)))
    ctls.append((f"constrained DMC ({solvers[0]}, p=20, m=20)",
                 ConstrainedDMC(model, 20, 20, lam, c, solver=solvers[0], u0=5.0, y_margin=y_margin)))
    rows, trajs = [], []
    tick = progress_counter(progress, len(ctls))
    for name, ctl in ctls:
        tr = run_closed_loop(ctl, PneumaticCylinder(params, x0=start / 1000.0), ref, Ts, label=name)
        rows.append(_row(name, tr, c, target, start, end, solver_counts(ctl)["fallbacks"]))
        trajs.append(tr)
        tick()
    return LimitsDemoResult(tuple(rows), tuple(trajs), c, float(target), float(end))
