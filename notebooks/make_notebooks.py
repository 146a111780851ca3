"""Write the notebooks of this folder from the cell sources below (outputs stripped).

Run ``python notebooks/make_notebooks.py`` after editing a cell; ``tests/test_notebooks.py``
executes every notebook, so each must stay light (well under a minute).
"""

from __future__ import annotations

import sys
from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = Path(__file__).resolve().parent

SETUP = """\
%matplotlib inline
import numpy as np
import matplotlib.pyplot as plt
plt.rcParams["figure.dpi"] = 80
Ts = 0.01  # s, the controller's sampling period"""


def md(text: str) -> nbformat.NotebookNode:
    return new_markdown_cell(text.strip("\n"))


def code(text: str) -> nbformat.NotebookNode:
    return new_code_cell(text.strip("\n"))


NOTEBOOKS: dict[str, list[nbformat.NotebookNode]] = {}

# --------------------------------------------------------------------------------- 01
NOTEBOOKS["01_bench"] = [
    md("""
# 01 · The simulated bench: model, dead band, integrating nature

The paper (Akyıldız, Karahan & Özsoy, 2004) controls an SMC CY1HT32 rodless cylinder, 500 mm
stroke, with two proportional pressure valves driven in opposition by one command
`u ∈ [0, 10] V` (5 V is neutral). `plant` simulates its eqs 1-10: piston dynamics with
Karnopp stick-slip friction, the two chamber pressures, and the valves of Table I. The paper
gives no parameter values; `CylinderParams()` holds the project's documented defaults
(`shared/plant-parameters.md`).
"""),
    code(SETUP + """
from dataclasses import fields
from plant import CylinderParams, PneumaticCylinder
from plant.plotting import plot_bench

params = CylinderParams()
for f in fields(params):
    print(f"{f.name:>18} = {getattr(params, f.name)}")"""),
    md("""
## Open loop: a few commands

From x = 250 mm: neutral, +1.5 V, neutral, +0.5 V (inside the dead band), −1.5 V, neutral.
A command off neutral moves the piston at a roughly constant speed, neutral holds it. The
chamber pressures answer within some 50-70 ms.
"""),
    code("""
schedule = ((5.0, 0.3), (6.5, 0.5), (5.0, 0.4), (5.5, 0.5), (3.5, 0.6), (5.0, 0.4))
u = np.concatenate([np.full(int(round(d / Ts)), c) for c, d in schedule])
cyl = PneumaticCylinder(params, x0=0.25)
res = cyl.simulate(u, Ts)
fig = plot_bench(res.t, res.y, res.P1, res.P2, res.u, title="Open-loop commands from 250 mm")"""),
    md("""
## The dead band

With the piston at rest, static friction holds it until the pressure difference overcomes
`F_s`: commands within about ±0.7 V of neutral do not move it (`F_s / (2·b·A)`). Each point
below is a fresh bench at 250 mm held at one command for 0.5 s.
"""),
    code("""
commands = np.round(np.arange(3.8, 6.21, 0.1), 2)
moved = []
for c in commands:
    res = PneumaticCylinder(params, x0=0.25).simulate(np.full(50, c), Ts)
    moved.append(res.y[-1] - 250.0)
moved = np.array(moved)
still = commands[np.abs(moved) < 0.5]
print(f"no motion (< 0.5 mm in 0.5 s) for u in [{still.min():.1f}, {still.max():.1f}] V")
fig, ax = plt.subplots(figsize=(7, 3.5))
ax.plot(commands, moved, "o-")
ax.axvspan(still.min(), still.max(), color="0.9", label="dead band")
ax.set_xlabel("held command u [V]"); ax.set_ylabel("displacement after 0.5 s [mm]")
ax.legend(); ax.grid(alpha=0.3)"""),
    md("""
## An integrating plant

A constant command off neutral gives a constant *speed*, not a constant position: from the
command to the position the bench is of type 1. That is why the paper's truncated
step-response prediction (eq 15), valid for stable plants, is used here in increment form
(`StepResponse(..., integrating=True)`): the increments of the step response settle, the
response itself keeps rising.
"""),
    code("""
fig, (ax_x, ax_v) = plt.subplots(1, 2, figsize=(11, 3.5))
for c in (5.8, 6.0, 6.5, 7.0):
    res = PneumaticCylinder(params, x0=0.1).simulate(np.full(50, c), Ts)
    speed = (res.y[-1] - res.y[-21]) / (20 * Ts)
    ax_x.plot(res.t, res.y, label=f"{c} V")
    ax_v.plot(res.t, res.v * 1e3, label=f"{c} V: {speed:.0f} mm/s")
ax_x.set_xlabel("t [s]"); ax_x.set_ylabel("position [mm]"); ax_x.legend(); ax_x.grid(alpha=0.3)
ax_v.set_xlabel("t [s]"); ax_v.set_ylabel("speed [mm/s]"); ax_v.legend(); ax_v.grid(alpha=0.3)
fig.suptitle("Step commands from rest at 100 mm: the position ramps")"""),
]

# --------------------------------------------------------------------------------- 02
NOTEBOOKS["02_identification"] = [
    md("""
# 02 · Identification (paper §4, Figs 3-5)

The paper sends a white-noise signal to the plant, stores the displacement and fits a
parametric SISO model (MATLAB's System Identification Toolbox), whose step response is the
DMC model. The bench integrates, so an open-loop experiment would run into an end stop:
`identify_plant` excites it inside a weak proportional loop with a balanced PRBS, fits a
polynomial model (ARX or OE, its `method`) in increment form (an exact pole at 1), validates
it on a second experiment and returns the step response.
"""),
    code(SETUP + """
from plant import CylinderParams, PneumaticCylinder
from identification import identify_plant
from identification.plotting import plot_io, plot_validation, plot_step_response, plot_residuals

ident = identify_plant(PneumaticCylinder(CylinderParams()), Ts=Ts, seed=0, orders=[1, 2, 3, 4])
m = ident.model
print(f"{m.method.upper()}: a = {np.round(m.a, 4)}, b = {np.round(m.b, 4)}, f = {np.round(m.f, 4)}, nk = {m.nk}")
print(f"validation fit: positions {ident.fit_percent:.1f} %, increments {ident.fit_increments:.1f} %, "
      f"{ident.prediction_horizon}-step prediction {ident.fit_prediction:.1f} %")"""),
    md("## Fig 3: the excitation and the measured position"),
    code("""plot_io(ident.data.estimation, "Fig 3: input and output of the estimation experiment")"""),
    md("""
## Fig 4: validation on a second experiment

The model simulated from the validation input alone (no measurement feedback) against the
measured position. A free simulation of an integrating model drifts, so the position fit is
the strict test; the fit of the increments (speed per sample) is the one DMC relies on.
"""),
    code("""plot_validation(ident.model, ident.data.validation, "Fig 4: measured and simulated (validation)")"""),
    md("## Order selection: the fit on validation data against the model order"),
    code("""
sel = ident.selection
print(f"{sel.method.upper()} orders   params   validation fit [%]   AIC")
for row in sel.rows:
    print(f"{str(row.orders):>12} {row.n_params:8d} {row.fit:20.1f} {row.aic:9.0f}")
print(f"chosen by {sel.criterion}: {sel.chosen.orders}; the returned model has order {ident.model.nb}")"""),
    md("""
## Fig 5: the step response used by DMC

`g` keeps rising (the bench integrates); its increments `h = Δg` settle, which is what the
increment form of the free response needs.
"""),
    code("""
sr = ident.step_response
print(f"N = {sr.N}, integrating = {sr.integrating}, final slope h_N = {sr.increments[-1]:.4f} mm/V per sample")
plot_step_response(sr, title="Fig 5: unit step response")"""),
    md("## Residuals"),
    code("""plot_residuals(ident.residuals)"""),
]

# --------------------------------------------------------------------------------- 03
NOTEBOOKS["03_dmc_trials"] = [
    md("""
# 03 · DMC and the paper's trials (Figs 6-8)

The paper's earlier PD controller left a steady-state error; DMC (eqs 11-21) with the
identified step response removes it. The paper ran twelve (p, m, λ) trials on the bench and
shows the best, (20, 20, 80), and the worst, (20, 10, 20). Here the same on the simulated
bench, on a shortened reference (1.5 s plateaus instead of 2.5 s) to keep the notebook light.
"""),
    code(SETUP + """
from plant import CylinderParams, PneumaticCylinder
from identification import identify_plant
from mpc import make_controller, run_closed_loop, paper_reference
from mpc.experiments import run_paper_trials, plot_best_worst, PAPER_BEST, PAPER_WORST

ident = identify_plant(PneumaticCylinder(CylinderParams()), Ts=Ts, seed=0)
ref = paper_reference(plateau=1.5)
t = np.arange(0, ref.duration, Ts)
fig, ax = plt.subplots(figsize=(8, 2.5))
ax.step(t, ref(t), where="post"); ax.set_xlabel("t [s]"); ax.set_ylabel("w [mm]")
ax.set_title("Fig 6 shape: the reference")"""),
    md("## PD against the paper's DMC"),
    code("""
bench = lambda: PneumaticCylinder(CylinderParams(), x0=0.1)
pd = make_controller("pd", Ts=Ts)                          # the paper's PD baseline (mpc.PD_BASELINE)
dmc = make_controller("dmc", ident.step_response)          # eq 21, p = m = 20, λ = 80, clipped to 0-10 V
runs = {"PD": run_closed_loop(pd, bench(), ref, Ts=Ts), "DMC (20, 20, 80)": run_closed_loop(dmc, bench(), ref, Ts=Ts)}
fig, (ax_y, ax_e) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
ax_y.plot(t, ref(t), "k--", lw=1, label="reference")
for name, tr in runs.items():
    mt = tr.metrics()
    print(f"{name:>17}: IAE {mt.iae:6.1f} mm·s, steady-state error {mt.sse:5.2f} mm, overshoot {mt.overshoot:4.1f} mm")
    ax_y.plot(tr.t, tr.y, label=name)
    ax_e.plot(tr.t, tr.e, label=name)
ax_y.set_ylabel("position [mm]"); ax_y.legend()
ax_e.set_ylim(-10, 10); ax_e.set_ylabel("error [mm]"); ax_e.set_xlabel("t [s]"); ax_e.grid(alpha=0.3)"""),
    md("""
## The twelve trials, ranked by IAE

The paper names only its best and worst settings; `paper_trials()` fills the other ten with
a grid around them. Does the simulation agree with the bench's ranking?
"""),
    code("""
res = run_paper_trials(model=ident.step_response, reference=ref, Ts=Ts)
from IPython.display import Markdown, display
display(Markdown(res.to_markdown()))
print(f"paper's best {PAPER_BEST}: rank {res.rank_of(PAPER_BEST)} of {len(res.rows)}")
print(f"paper's worst {PAPER_WORST}: rank {res.rank_of(PAPER_WORST)} of {len(res.rows)}")"""),
    md("## Figs 7 and 8: the best and the worst response"),
    code("""fig = plot_best_worst(res)"""),
]

# --------------------------------------------------------------------------------- 04
NOTEBOOKS["04_constrained_vs_unconstrained"] = [
    md("""
# 04 · Constrained against unconstrained DMC

The paper's DMC move (eq 21) is the unconstrained minimiser of the tracking error plus
λ·Δu²; on the bench the DAQ clips it into 0-10 V, and nothing limits the slew or keeps the
predicted position inside the stroke. `ConstrainedDMC` solves the same cost as a dense QP
with the voltage, slew and stroke limits of `Constraints` at every sample (OSQP,
warm-started; other backends through qpsolvers). With no limit active it gives eq 21
exactly.
"""),
    code(SETUP + """
from plant import CylinderParams, PneumaticCylinder
from identification import identify_plant
from mpc import DMC, ConstrainedDMC, BENCH_CONSTRAINTS, PAPER_TUNING, Constraints, make_controller, run_closed_loop, paper_reference, available_backends

ident = identify_plant(PneumaticCylinder(CylinderParams()), Ts=Ts, seed=0)
sr = ident.step_response
C = BENCH_CONSTRAINTS
print(C)
print("QP backends installed:", available_backends())"""),
    md("""
## One QP

`solve(f, w, u_prev)` takes a free response, the setpoints and the previous command and
returns a `Solution`: the planned moves, status (with its `cause` and the `path` through the
controller's chain), iterations, solve time, and the stroke relaxation (`slack`, 0 when the
hard problem is feasible).
Far from the setpoint the unconstrained plan asks for more than the slew allows; the QP's
plan respects 0.5 V per sample.
"""),
    code("""
cdmc = make_controller("cdmc", sr, constraints=C)
dmc = DMC(sr, **PAPER_TUNING.as_kwargs())                  # unbounded: eq 21 as the paper writes it
f = np.full(20, 100.0)          # at rest at 100 mm
w = 250.0                       # a 150 mm step
sol = cdmc.solve(f, w, u_prev=5.0)
plan_eq21 = dmc.K @ (np.full(20, w) - f)
print(f"status {sol.status}, path {sol.path}, {sol.iterations} iterations, {sol.solve_time * 1e6:.0f} µs, slack {sol.slack:.3g} mm")
fig, ax = plt.subplots(figsize=(8, 3.5))
ax.step(np.arange(20), 5.0 + np.cumsum(plan_eq21), where="post", label="eq 21 plan (unconstrained)")
ax.step(np.arange(20), 5.0 + np.cumsum(sol.du), where="post", label="QP plan (0-10 V, 0.5 V/sample)")
ax.axhline(10.0, color="k", lw=0.6, ls=":")
ax.set_xlabel("move j"); ax.set_ylabel("planned command u(t+j) [V]"); ax.legend(); ax.grid(alpha=0.3)"""),
    md("""
## The backends agree

Every installed backend solves the same QP; the applied first move agrees to well under a
millivolt.
"""),
    code("""
plans = {name: make_controller("cdmc", sr, constraints=C, solver=name).solve(f, w, u_prev=5.0)
         for name in available_backends()}
ref_plan = plans["osqp"].du
for name, s in plans.items():
    print(f"{name:>9}: first move {s.du[0]:+.6f} V, whole plan within {np.abs(s.du - ref_plan).max() * 1e3:.3f} mV "
          f"of OSQP's, status {s.status}, {s.solve_time * 1e6:6.0f} µs (cold start)")"""),
    md("""
## Closed loop on the paper's reference

Clipped unconstrained DMC against the constrained DMC on the bench, shortened reference
(1.5 s plateaus). The clipped DMC jumps the command by several volts in one sample; the
constrained one never moves more than 0.5 V per sample.
"""),
    code("""
ref = paper_reference(plateau=1.5)
bench = lambda: PneumaticCylinder(CylinderParams(), x0=0.1)
runs = {
    "DMC, clipped to 0-10 V": run_closed_loop(make_controller("dmc", sr), bench(), ref),
    "constrained DMC (OSQP)": run_closed_loop(make_controller("cdmc", sr, constraints=C), bench(), ref),
}
fig, (ax_y, ax_u, ax_du) = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
ax_y.plot(runs["DMC, clipped to 0-10 V"].t, runs["DMC, clipped to 0-10 V"].w, "k--", lw=1, label="reference")
for name, tr in runs.items():
    m = tr.metrics(u_limits=(C.u_min, C.u_max), du_limits=(C.du_min, C.du_max), y_limits=(C.y_min, C.y_max))
    du = np.diff(np.concatenate([[tr.u_init], tr.u]))
    print(f"{name:>24}: IAE {m.iae:6.1f} mm·s, SSE {m.sse:.2f} mm, overshoot {m.overshoot:4.1f} mm, "
          f"max |Δu| {np.abs(du).max():.2f} V, slew violations {m.du_violations}, step median {m.solve_time_median * 1e6:.0f} µs")
    ax_y.plot(tr.t, tr.y, label=name)
    ax_u.plot(tr.t, tr.u, lw=0.9)
    ax_du.plot(tr.t, du, lw=0.9)
ax_du.axhline(C.du_max, color="k", ls=":", lw=0.8); ax_du.axhline(-C.du_max, color="k", ls=":", lw=0.8)
ax_y.set_ylabel("position [mm]"); ax_y.legend(fontsize="small")
ax_u.set_ylabel("u [V]"); ax_du.set_ylabel("Δu [V/sample]"); ax_du.set_xlabel("t [s]");"""),
    md("""
## Where limits matter

On the paper's reference the limits hardly bind. They do on a large jump (100 → 450 mm) with
a tight slew limit (0.2 V per sample) and a stroke bound at 460 mm, just beyond the target:
the clipped DMC plans as if it could brake at once, the slew limit stops it from braking in
time and it runs past the bound; the constrained DMC sees the slew limit over its control
horizon and the bound over its prediction horizon and brakes early, provided the horizon
covers the braking distance (`mpc.experiments.run_limits_demo`). Its stroke rows are
tightened by speed-dependent margins (`ident.speed_margins`, fitted on the validation record
and a braking experiment at the controller's slew limit): a fast approach from afar gets a
wide margin, a piston at rest beside the bound a small one.
"""),
    code("""
from mpc.experiments import run_limits_demo
from IPython.display import Markdown, display

lim = run_limits_demo(ident=ident)
display(Markdown(lim.to_markdown()))
fig = lim.plot(plt.figure(figsize=(9, 6)))"""),
    md("""
## A reference far beyond the stroke limit

A long horizon (p = 39) and a reference at 600 mm against a 341 mm limit. The stroke limits
are softened *lexicographically*: the QP is the hard problem, and only when no plan within
the voltage and slew limits keeps the prediction inside the limits does the controller use
the plan of least predicted violation (then the best tracking within it). So the plan is the
hard-constrained one whenever that exists, whatever the horizon or reference; a fixed
penalty weight (1e4, used before) was too small here and let the piston settle at 466.8 mm.
With speed-dependent margins (`mpc.experiments.margins.bench_speed_margins`: the validation
record and a braking experiment at this slew limit) the limit also holds against the
model's mismatch.
"""),
    code("""
far = Constraints(u_min=0.3, u_max=7.0, du_max=1.31, y_min=60, y_max=341)
fig, ax = plt.subplots(figsize=(9, 3.5))
from mpc.experiments.margins import bench_speed_margins
for label, margin in (("no margin", None), ("99 % speed margins", bench_speed_margins(ident, 39, far.du_max))):
    ctl = ConstrainedDMC(sr, p=39, m=13, lam=50.0, constraints=far, solver="daqp", u0=5.0, y_margin=margin)
    tr = run_closed_loop(ctl, PneumaticCylinder(CylinderParams(), x0=0.2), 600.0, Ts=Ts, duration=4.0)
    m = tr.metrics(y_limits=(far.y_min, far.y_max))
    print(f"{label:>24}: final {tr.y[-1]:.2f} mm, worst excess over 341 mm {m.y_excess_max:.2f} mm, "
          f"fallbacks {m.fallbacks}, paths {dict(ctl.path_counts)}")
    ax.plot(tr.t, tr.y, label=label)
ax.axhline(341.0, color="k", ls=":", lw=0.8, label="y_max")
ax.set_xlabel("t [s]"); ax.set_ylabel("position [mm]"); ax.legend(); ax.grid(alpha=0.3)"""),
]
# --------------------------------------------------------------------------------- 05
NOTEBOOKS["05_nmpc_vs_dmc"] = [
    md("""
# 05 · Nonlinear MPC against DMC

The yardstick for the DMC family: a CasADi nonlinear MPC (`NonlinearMPC`, multiple
shooting) whose prediction model is the bench's own physics (eqs 1-10, with documented smooth
approximations of friction, valve and flow switches), the same limits and the same cost
shape (tracking error plus λ·Δu²). It needs the state (x, v, P1, P2): from the simulator
(state feedback, the upper bound) or, since the bench measures position only, from an
extended Kalman filter. `mpc.experiments.compare_controllers` runs PD, the paper's DMC, the
constrained DMC and both NMPC variants on the same bench, reference and limits; a shortened
reference keeps this notebook light.
"""),
    code(SETUP + """
from IPython.display import Markdown, display
from plant import CylinderParams, PneumaticCylinder
from identification import identify_plant
from mpc import paper_reference
from mpc.experiments import compare_controllers
from mpc.experiments import ekf_convergence

sr = identify_plant(PneumaticCylinder(CylinderParams()), Ts=Ts, seed=0).step_response
ref = paper_reference(levels=(100.0, 250.0, 400.0, 150.0), plateau=1.0)
res = compare_controllers(model=sr, reference=ref, Ts=Ts)
display(Markdown(res.to_markdown()))"""),
    code("""fig = res.plot(plt.figure(figsize=(10, 7)))"""),
    md("""
## The estimator

The EKF sees the position only; velocity and the two chamber pressures come from the model.
From a wrong initial guess (15 mm off, both pressures at 2.5 bar instead of about 4.3 bar),
under a sinusoidal command:
"""),
    code("""
conv = ekf_convergence(duration=1.0)
err = np.abs(conv.estimate - conv.true)
half = len(conv.t) // 2
print(f"second half of the run: position error median {np.median(err[half:, 0]) * 1e3:.3f} mm, "
      f"pressure error median {np.median(err[half:, 2:]) / 1e3:.1f} kPa")
fig = conv.plot(plt.figure(figsize=(9, 7)))"""),
]


# --------------------------------------------------------------------------------- 06
NOTEBOOKS["08_precision"] = [
    md("""
# 07 · Precision positioning: stick-slip compensation

Every controller with integral action hunts on this bench: its static friction (80 N) exceeds the
Coulomb friction (60 N), so the command ramps through the dead band, the piston breaks away and
slips past the target. `identification.estimate_dead_band` measures the band by slow ramps from
rest; `mpc.StickSlipCompensation` wraps any controller (`comp.wrap(controller)`) with a dead-band
inverse, a hold band and (optionally) Coulomb feed-forward. Its smooth moves alone
(`pulse=None`) still end in slips of 0.4-1 mm, so by default it adds a fine-positioning stage,
`pulse=PulsePositioner()` (with the inverse at half the band, `scale=0.5`): once the
piston rests within 3 mm of the setpoint the controller stops choosing moves and short breakaway
pulses (preload, one-sample pulse, brake), sized from a jump map learnt online, walk it into the
0.04 mm hold band. One 100 → 250 mm step here (short, to stay fast); `benchmarks/precision.py`
and `docs/precision.md` have the paper's reference over ten seeds.
"""),
    code(SETUP + """
from identification import estimate_dead_band, identify_plant
from mpc import (StepReference, StickSlipCompensation, make_controller,
                 run_closed_loop)
from plant import CylinderParams, PneumaticCylinder

params = CylinderParams()
sr = identify_plant(PneumaticCylinder(params), Ts=Ts, seed=0).step_response
band = estimate_dead_band(PneumaticCylinder(params), Ts=Ts, seed=0)
print(f"dead band {band.lower:.3f} .. {band.upper:.3f} V (spread {band.upper_spread:.3f} V); "
      f"analytic F_s/(2bA) = {params.F_s / (2 * params.valve_gain * params.A):.3f} V")"""),
    code("""
comp = StickSlipCompensation(band, scale=1.0, pulse=None)     # the hold band alone
pulse = StickSlipCompensation(band)                            # the default: scale=0.5, pulse=PulsePositioner()
ref = StepReference(levels=(100.0, 250.0), durations=(0.3, 2.5))
runs = {
    "PD": make_controller("pd"), "PD + comp.": comp.wrap(make_controller("pd")),
    "DMC": make_controller("dmc", sr),
    "DMC + comp.": comp.wrap(make_controller("dmc", sr)),
    "DMC + comp. + pulse": pulse.wrap(make_controller("dmc", sr)),
    "constrained DMC + comp.": comp.wrap(make_controller("cdmc", sr)),
    "constrained DMC + pulse": pulse.wrap(make_controller("cdmc", sr)),
}
trajs = {k: run_closed_loop(c, PneumaticCylinder(params, x0=0.1), ref, Ts=Ts, label=k) for k, c in runs.items()}
for k, tr in trajs.items():
    m = tr.metrics()
    print(f"{k:>24}: SSE {m.sse:.3f} mm, hunting {m.hunting:.3f} mm, reversals {m.reversals}, "
          f"overshoot {m.overshoot:.1f} mm")"""),
    code("""
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 3.5))
for k, tr in trajs.items():
    ax1.plot(tr.t, tr.y, lw=1, label=k)
    ax2.plot(tr.t[-100:], tr.e[-100:], lw=1, label=k)
ax1.plot(tr.t, tr.w, "k--", lw=0.8)
ax1.set_xlabel("t [s]"); ax1.set_ylabel("y [mm]"); ax1.legend(fontsize="small")
ax2.set_ylim(-1, 1); ax2.axhline(0, color="k", lw=0.6)
ax2.axhspan(-0.05, 0.05, color="0.85", zorder=0)       # the 0.05 mm target
ax2.set_xlabel("t [s]"); ax2.set_ylabel("w − y [mm]"); ax2.set_title("last 1 s, zoomed", fontsize="small")
fig.tight_layout()"""),
]

NOTEBOOKS["06_solver_timing"] = [
    md("""
# 06 · Solver timing

The constrained DMC must choose its move well within the 10 ms sample. Here every installed
QP backend runs the same closed loop (p = m = 20, limits active part of the time) on a linear
integrating model, with the unconstrained closed form (eq 21) as the floor and, if the
`peers` extra is installed, the same MPC built with do-mpc (CasADi + IPOPT) as the tool a
user would otherwise pick. A short loop and one round keep this notebook light; the full
benchmark is `pneumatic-mpc bench` (or `benchmarks/bench_solvers.py`). Times are wall clock
on this machine, per controller step.

Each row is named for the solver that produced it: `osqp` is OSQP's ADMM through its public
API (set up once, `update` and `warm_start` per step, OSQP's own polish), `daqp` DAQP's dual
active-set method (its `Model` kept, hot-started from its working set), the others their
solvers through qpsolvers; "QP at every step" calls OSQP even where eq 21's plan breaks no
limit. A row's iterations are its solver's own (OSQP: ADMM iterations; DAQP: working-set
changes), and the notes under the table say how OSQP's polish ended.
"""),
    code(SETUP + """
from IPython.display import Markdown, display
from mpc.experiments import run_solver_benchmark

res = run_solver_benchmark(scenarios=("linear",), reference=((100.0, 0.3), (400.0, 1.0), (470.0, 1.0)), repeats=1)
display(Markdown(res.to_markdown()))"""),
    md("""
## Distribution of the step time

Box plots on a log scale (whiskers p1-p99), and OSQP's ADMM iterations per step over the
run: its slow steps are those with many iterations, at the setpoint jumps, where the limits
start or stop binding.
"""),
    code("""fig = res.plot(plt.figure(figsize=(7, 8)))"""),
    code("""
floor = res.row("linear", "unconstrained (eq 21, clipped)").median_us
for r in res.rows:
    print(f"{r.controller:>32}: median {r.median_us:8.1f} µs = {r.median_us / floor:6.1f} x the closed form, "
          f"p99 {r.p99_us:8.1f} µs, fallbacks {r.fallbacks}")"""),
]


# --------------------------------------------------------------------------------- 07
NOTEBOOKS["09_robustness_sweep"] = [
    md("""
# 08 · The paper's twelve trials as a robustness study

The paper ran twelve real-time trials on one bench and called (p, m, λ) = (20, 20, 80) the
best and (20, 10, 20) the worst. One run on one simulated bench cannot say which tuning is
*robust*: on the ideal bench the twelve IAEs lie within a few per cent and the ranking moves
with the seed. `mpc.experiments.run_sweep` runs every setting on every scenario, a bench
drawn from a scatter (friction, mass, supply, valve lag, transport delay, noise) and a seed,
identifying each bench once. It runs on Dask distributed (`client=None`: a local cluster, one
worker per core; a `Client` or a scheduler address: that cluster). This notebook keeps it
tiny and serial (`workers=0`, the same rows as on any cluster) with a short reference and
short identification experiments.
"""),
    code(SETUP + """
from IPython.display import Markdown, display
from mpc.experiments import PAPER_BEST, PAPER_WORST, Scatter, paper_trials, probability_beats, robust_tuning, run_sweep
from mpc.experiments.sweep_report import plot_heatmaps, plot_rank_distribution, rank_table
from mpc.loop.reference import paper_reference

fast = dict(reference=paper_reference(plateau=1.5), identify_kwargs={"n": 1000}, workers=0)
ideal = run_sweep(paper_trials(), None, seeds=3, **fast).to_frame()
print(robust_tuning(ideal).text())
ideal[["p", "m", "lam", "seed", "valve_tau", "fit_percent", "iae", "sse", "overshoot"]].head(6)"""),
    md("""
## Benches with valve dynamics, delay and noise

Four benches drawn around the default one: dry friction and mass ±25 %, supply ±5 %, a valve
lag τ of 10-50 ms, 0-2 samples of transport delay and up to 0.02 mm of noise. Each row of the
tidy frame is one closed loop, with the bench it ran on.
"""),
    code("""
scatter = Scatter(samples=4, seed=0)
result = run_sweep(paper_trials(), scatter, seeds=1, **fast)
frame = result.to_frame()
frame.groupby("bench")[["F_s", "M", "P_supply", "valve_tau", "delay_samples", "noise_std", "fit_percent"]].first()"""),
    code("""
answer = robust_tuning(frame)
p, n = probability_beats(frame, PAPER_BEST, PAPER_WORST)
display(Markdown(answer.text() + f"\\n\\nP(paper's best beats paper's worst) = {p:.2f} over {n} scenarios."))
display(Markdown(rank_table(frame).to_markdown()))"""),
    md("""
## Rank distribution and IAE heat maps

For each setting, the share of scenarios in which it took each rank (sorted by mean rank),
and the median IAE over (m, λ) for each prediction horizon p.
"""),
    code("""fig = plot_rank_distribution(frame, fig=plt.figure(figsize=(9, 4.5)))"""),
    code("""fig = plot_heatmaps(frame, fig=plt.figure(figsize=(12, 3.6)))"""),
]

# --------------------------------------------------------------------------------- 10
NOTEBOOKS["10_contour"] = [
    md("""
# 10 · Many axes and moving targets: contour tracking on a two-axis gantry

An XY gantry of two pneumatic cylinders (`plant.PneumaticGantry`: Y rides on X's carriage,
both fed by one receiver whose pressure sags when both valves open) follows a 100 mm circle at
0.5 Hz (about 157 mm/s). The multivariable DMC (the paper's eqs 11-21 in block form, with the
identified cross terms) weighs the error normal to the path `contour_weight` times more than
the lag along it; two independent single-axis DMCs cannot tell the two apart. All controllers
see the path over their horizon (preview) and get the same friction feed-forward from the
path (`mpc.PathFeedforward`: the Coulomb term from the previewed direction and a breakaway
kick at each previewed reversal). The models are identified through the inverse of the
friction band that `identification.estimate_dead_band` measures
(`mpc.friction.dead_zone_inverse.DeadZoneInverse`), so each is the model of the plant the
feed-forward compensates. Simulation figures, not hardware.
"""),
    code(SETUP + """
from mpc import CircleReference, SineReference
from mpc.experiments.contour import ContourSettings, identify_models, run_contour_comparison

models = identify_models(seed=1)          # the gantry's (N, 2, 2) step response and one cylinder's
print(f"dead-zone inverse {models.band:.3f} V (the measured band's half-width)")
print("gantry model", models.gantry.g.shape, "integrating pairs:", models.gantry.integrating.tolist())
res = run_contour_comparison(ContourSettings(cycles=2), circle_frequencies=(0.5,), sine_frequencies=(0.5,),
                             models=models)
print(res.table().to_text())
print(f"max contour error {100 * res.reduction(0.5):.0f} % lower than the independent DMCs")"""),
    md("""
## The path, the contour error along it and the axes' commands

Top: the circle (dashed) and the measured positions after the first revolution. Middle: the
distance to the circle (the first revolution, left of the grey line, is not counted). Bottom:
the two commands.
"""),
    code("""fig = res.plot(plt.figure(figsize=(12, 10)), 0.5)"""),
    md("""
## The CasADi NMPC of the gantry

`mpc.nmpc.gantry.GantryNMPC`: the NMPC of one axis (eqs 1-10 in CasADi, real-time iterations,
move blocking, the limits) on the gantry's own physics (the carried mass on X, the shared
receiver), the same preview and contour weight, state feedback. Its solver's C is compiled
on first use (then loaded from the on-disk cache, `python -m mpc.nmpc cache --where`); a
notebook the test suite executes must stay well under a minute, so this one shows the figures
`pneumatic-mpc contour --nmpc` wrote
(`docs/figures/contour_nmpc/`, regenerated by that command, docs/contour.md) rather than running it.
"""),
    code("""
import csv
from pathlib import Path
from IPython.display import Image, display

folder = Path("..") / "docs" / "figures" / "contour_nmpc"
with open(folder / "contour.csv") as fh:
    rows = [r for r in csv.DictReader(fh) if r["bench"] == "gantry"]
for r in rows:
    print(f"{r['controller']:42s} {float(r['frequency_hz']):.2f} Hz  contour RMS {float(r['contour_rms_mm']):.3f} mm, "
          f"max {float(r['contour_max_mm']):.3f} mm, violations {r['violations']}, fallbacks {r['fallbacks']}")
display(Image(filename=str(folder / "contour_0.5hz.png"), width=900))"""),
    md("""
## One axis on a 60 mm sine with preview

The DMC on one cylinder: on the compensated model with the Coulomb feed-forward and the kick,
on the plain model with the Coulomb feed-forward alone, and without feed-forward. The
tracking error peaks where the piston reverses and dry friction flips sign.
"""),
    code("""
fig, ax = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
for r in res.runs:
    if r.bench == "one axis":
        tr = r.trajectory
        ax[0].plot(tr.t, tr.e, lw=0.8, label=r.controller)
        ax[1].plot(tr.t, tr.u, lw=0.8)
ax[0].axvline(2.0, color="0.6", lw=0.6); ax[0].set_ylabel("w − y [mm]"); ax[0].legend(fontsize="small")
ax[1].set_ylabel("command [V]"); ax[1].set_xlabel("time [s]")"""),
    md("""
## Where the contour error comes from: the axes or their coupling

The gantry's only coupling is its shared receiver (the axes are orthogonal: the carried axis
only adds its mass to the carrier's). `pneumatic-mpc contour --coupling` runs both gantry
controllers on the gantry and on its twin with an ideal supply, for the nominal and a small
supply (`mpc.experiments.contour_coupling`, docs/contour.md); its table, read from
`docs/figures/contour_coupling/coupling.csv`: on the nominal gantry the coupling costs the
independent DMCs about 0.002 mm of their 0.95 mm, so there is little for the contour term to win.
"""),
    code("""
with open(Path("..") / "docs" / "figures" / "contour_coupling" / "coupling.csv") as fh:
    for r in csv.DictReader(fh):
        print(f"{r['model identified on']:24s} {r['bench run']:24s} {r['controller']:34s} "
              f"contour max {float(r['contour_max_mm']):.3f} mm, receiver min {float(r['p_min_bar']):.2f} bar")"""),
]


def build(names: list[str] | None = None) -> list[Path]:
    """Write the notebooks (all, or those named) and return their paths."""
    written = []
    for name, cells in NOTEBOOKS.items():
        if names and name not in names:
            continue
        for i, cell in enumerate(cells):  # stable ids: regenerating gives no spurious diff
            cell["id"] = f"{name.split('_')[0]}-{i:02d}"
        nb = new_notebook(cells=cells, metadata={
            "kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"},
            "language_info": {"name": "python"},
        })
        path = HERE / f"{name}.ipynb"
        nbformat.validate(nb)
        nbformat.write(nb, path)
        written.append(path)
    return written


# --------------------------------------------------------------------------------- 07
NOTEBOOKS["07_self_tuning"] = [
    md("""
# 07 · Self-tuning DMC: adaptation in pictures

The paper computes its step response off-line and names self-tuning DMC as its future work.
`SelfTuningDMC` runs a recursive least-squares estimator (`identification.RecursiveARX`, in
the increment form with the exact pole at 1, updated only when the data excite) beside the
DMC, and swaps in a new step response when it predicts the recent data better than the
current one. Here the bench changes mid-run (`PneumaticCylinder.set_params`): the payload
grows from 2 to 12 kg and the supply drops from 7 to 4 bar gauge. A short reference keeps
the notebook light; `pneumatic-mpc adapt` runs the full experiment.
"""),
    code(SETUP + """
from plant import CylinderParams, PneumaticCylinder
from identification import identify_plant
from mpc import SelfTuningDMC, make_controller, paper_reference
from mpc.experiments.adaptation import changed_params

nominal = identify_plant(PneumaticCylinder(CylinderParams()), Ts=Ts, seed=0).step_response
after = changed_params()
print(f"payload {CylinderParams().M} -> {after.M} kg, supply {CylinderParams().P_supply / 1e5:.2f} -> "
      f"{after.P_supply / 1e5:.2f} bar abs")"""),
    md("""
## One run through the change

The reference is stepped twice before the change and four times after it (1.5 s plateaus).
The estimator's parameters and the controller's model are recorded at every sample.
"""),
    code("""
ref = paper_reference(plateau=1.5)
levels = list(ref.levels) * 2
n_per = int(round(1.5 / Ts))
w = np.repeat(levels, n_per)
change_at = 2 * n_per
runs = {}
for name, make in (("fixed DMC", lambda: make_controller("dmc", nominal)),
                   ("self-tuning DMC", lambda: SelfTuningDMC(make_controller("dmc", nominal)))):
    ctl = make()
    cyl = PneumaticCylinder(CylinderParams(), x0=0.1)
    y = cyl.step(5.0, Ts)
    ys, thetas, gains = [], [], []
    for k, wk in enumerate(w):
        if k == change_at:
            cyl.set_params(after)
        u = ctl.step(y, wk)
        y = cyl.step(u, Ts)
        ys.append(y)
        if isinstance(ctl, SelfTuningDMC):
            thetas.append(ctl.estimator.theta.copy())
            gains.append(ctl.controller.model.extended_increments(100)[-1])
    runs[name] = (np.array(ys), ctl, np.array(thetas), np.array(gains))
t = np.arange(len(w)) * Ts
fig, ax = plt.subplots(figsize=(9, 4))
ax.plot(t, w, "k--", lw=1, label="reference")
for name, (ys, ctl, _, _) in runs.items():
    ax.plot(t, ys, label=name)
ax.axvline(change_at * Ts, color="r", lw=0.8, label="12 kg, 4 bar")
ax.set_xlabel("t [s]"); ax.set_ylabel("position [mm]"); ax.legend(fontsize="small"); ax.grid(alpha=0.3)
st = runs["self-tuning DMC"][1]
print(f"swaps: {st.swaps}; swap log (sample, current cost, candidate cost): {st.swap_log[:5]}")"""),
    md("""
## What the estimator learnt

Left: the estimator's parameters over time (the A and B coefficients of the increment
model). Right: the steady speed per volt (the settled increment of the step response, mm
per sample per V) of the model the DMC is running, which changes only at a swap.
"""),
    code("""
_, st, thetas, gains = runs["self-tuning DMC"]
fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.5))
a1.plot(t, thetas)
a1.axvline(change_at * Ts, color="r", lw=0.8)
a1.set_xlabel("t [s]"); a1.set_ylabel("estimator parameters"); a1.grid(alpha=0.3)
a2.plot(t, gains)
a2.axvline(change_at * Ts, color="r", lw=0.8)
a2.set_xlabel("t [s]"); a2.set_ylabel("model speed per volt [mm/sample/V]"); a2.grid(alpha=0.3)
fig, ax = plt.subplots(figsize=(6, 3.5))
ax.plot(nominal.g[:60], label="nominal model")
ax.plot(st.controller.model.g[:60], label="self-tuning model at the end")
ax.set_xlabel("sample"); ax.set_ylabel("step response [mm/V]"); ax.legend(); ax.grid(alpha=0.3)"""),
]


if __name__ == "__main__":
    for p in build(sys.argv[1:] or None):
        print(p)
