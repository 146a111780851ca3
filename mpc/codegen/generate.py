"""Write a controller's C code: :func:`generate` for :class:`~mpc.dmc.DMC` (closed form,
pure C) and :class:`~mpc.constrained_dmc.ConstrainedDMC` (the chain in this project's C,
the QP solved by one of two C backends, :data:`QP_SOLVERS`):

``"osqp"`` (the default, for a controller with ``solver="osqp"``)
    OSQP's own generated code (``OSQP.codegen(parameters="matrices")`` in ``osqp/``: set up
    with the controller's matrices and the backend's settings, the vectors updated per
    step; embedded mode 2, so that ρ adapts as in the Python backend; no polish: embedded
    OSQP has none).
``"dual_active_set"`` (for a controller with ``solver="daqp"``)
    This project's C dual active-set method (Goldfarb-Idnani, hot-started from the previous
    step's active set, ``pmpc_dual.c`` and ``pmpc_polish.c``): exact in a bounded number of
    active-set steps. It exists in C only; its Python twin is the DAQP controller, the exact
    solver it is verified against. Kept because it measures faster than OSQP's generated
    code in the C loop (``benchmarks/bench_codegen.py``, ``docs/codegen.md``).

The folder holds the hand-written sources of ``mpc/codegen/c`` (the step, the chain, a
replay driver, the backend's sources), two generated files with this controller's
constants (``pmpc_config.h``, ``pmpc_data.c``), a ``Makefile`` for gcc alone, a
``README.md`` on calling it from C and ``pmpc.json`` (what
:class:`~mpc.codegen.CompiledController` reads).
"""

from __future__ import annotations

import json
import logging
import shutil
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..controllers.constrained_dmc import ConstrainedDMC
from ..controllers.dmc import DMC
from .._validation import check_positive_int
from ..friction import CompensatedController
from ..errors import MPCTypeError, MPCValueError
from ..qp.chain import HARD_TOL, STROKE_TOL
from ._emit import c_array, c_defines, c_double, c_int_array

__all__ = ["generate", "COMMON_SOURCES", "QP_SOLVERS", "QP_SOURCES"]

logger = logging.getLogger(__name__)

COMMON_SOURCES = ("pmpc.h", "pmpc_internal.h", "pmpc_dmc.c", "replay.c")
"""Hand-written sources copied into every folder."""

QP_SOURCES = ("pmpc_qp.c",)
"""Hand-written sources of the constrained step (the chain)."""

QP_SOLVERS: dict[str, str] = {"osqp": "osqp", "dual_active_set": "daqp"}
"""C QP backend -> the Python controller's ``solver`` it is generated from."""

DUAL_SOURCES = ("pmpc_dual.c", "pmpc_polish.c")
"""Hand-written sources of the ``dual_active_set`` backend."""

C_AS_STEPS_PER_ROW = 2
"""``dual_active_set``: budget of active-set steps per control step, this many per QP row
(at least :data:`C_AS_MIN_STEPS`), shared by all QPs of the step. A step is one Cholesky
factorisation of at most m x m."""

C_AS_MIN_STEPS = 100
"""``dual_active_set``: the least budget of active-set steps per control step."""

C_POLISH_ROUNDS = 2
"""``dual_active_set``: active-set correction rounds of the polish (it only confirms the
previous step's active set cheaply; the dual method after it corrects any active set)."""

OSQP_DEFAULT_RHO = 0.1
"""OSQP's own default step size ρ (``osqp.OSQP().settings``), restored at a reset of the C
controller when the backend's settings do not name one."""

C_KKT_TOL = 1e-7
"""``dual_active_set``: relative KKT tolerance an answer must meet
(:meth:`mpc.qp.problem.QPProblem.is_optimal`)."""


def generate(controller: DMC | ConstrainedDMC, folder: str | Path, max_iter: int | None = None,
             qp_solver: str = "osqp", exact_max_iter: int | None = None) -> Path:
    """Write the C code of ``controller`` (its settings as constructed) into ``folder``.

    Parameters
    ----------
    controller : DMC or ConstrainedDMC
        The controller to translate (exactly these classes: a subclass may override a step
        hook C does not know). A :class:`ConstrainedDMC` must use ``solver="osqp"`` and have
        at least one finite limit. Its history is not carried over: the C controller starts
        from ``pmpc_init()`` (``u0``).
    folder : str or pathlib.Path
        Output folder, created if needed; files of an earlier generation are overwritten.
    max_iter : int or None, optional
        The C backend's budget, ``>= 1``: OSQP's ADMM iterations per QP (default the
        controller's backend setting ``max_iter``, the Python controller's budget), or the
        active-set steps per control step of ``dual_active_set`` (default
        :data:`C_AS_STEPS_PER_ROW` per QP row, at least :data:`C_AS_MIN_STEPS`). A QP that
        exhausts it takes the chain's last link.
    qp_solver : {"osqp", "dual_active_set"}, optional
        The C QP backend (:data:`QP_SOLVERS`, module docstring); the controller's ``solver``
        must be the one it is generated from (``"osqp"``, resp. ``"daqp"``).
    exact_max_iter : int or None, optional
        With ``"osqp"``: the budget of the exact second solver (the dual active-set method,
        active-set steps per control step, ``>= 1``) that solves the QP again when OSQP's
        answer is refused, as Python's chain asks DAQP (default as ``max_iter`` of
        ``dual_active_set``). Not allowed with ``"dual_active_set"`` (it has no second solver).

    Returns
    -------
    pathlib.Path
        The folder; ``make`` in it builds ``libpmpc.a``, ``libpmpc.so`` and ``replay``.

    Raises
    ------
    MPCTypeError
        ``controller`` is not a DMC or ConstrainedDMC.
    MPCValueError
        An unknown ``qp_solver``, a constrained controller whose ``solver`` does not match
        it, or one without any limit, or
        with speed-dependent stroke margins (:class:`identification.SpeedMargins`: the C
        step keeps constant margins per prediction step only), or a controller with a
        stick-slip compensation (not in C).
    """
    if max_iter is not None:
        max_iter = check_positive_int("max_iter", max_iter)
    if not isinstance(qp_solver, str) or qp_solver not in QP_SOLVERS:
        raise MPCValueError(f"qp_solver must be one of {', '.join(map(repr, QP_SOLVERS))}, got {qp_solver!r}")
    if exact_max_iter is not None:
        exact_max_iter = check_positive_int("exact_max_iter", exact_max_iter)
        if qp_solver != "osqp":
            raise MPCValueError(f"exact_max_iter is the budget of the osqp backend's exact second solver; "
                                f"qp_solver={qp_solver!r} has none, got exact_max_iter={exact_max_iter}")
    if isinstance(controller, CompensatedController):
        raise MPCValueError("controller has a stick-slip compensation (a CompensatedController), which the C step "
                            "does not implement; generate the controller it wraps")
    kind = type(controller)
    if kind not in (DMC, ConstrainedDMC):
        raise MPCTypeError(f"controller must be a DMC or a ConstrainedDMC, got {kind.__name__}")
    if isinstance(controller, ConstrainedDMC) and controller.qp.speed_margins is not None:
        raise MPCValueError("controller has speed-dependent y_margin (SpeedMargins), which the C step does not "
                            "implement; generate it with constant margins (a number or an array per step)")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    _remove_build_products(folder)
    defines, data = _dmc_constants(controller)
    sources = ["pmpc_dmc.c", "pmpc_data.c"]
    includes = ["-I."]
    if isinstance(controller, ConstrainedDMC):
        qdef, qdata = _qp_constants(controller, qp_solver)
        defines.update(qdef)
        data += qdata
        if qp_solver == "osqp":
            max_iter = int(controller.backend.settings["max_iter"]) if max_iter is None else max_iter
            sources += list(QP_SOURCES + DUAL_SOURCES) + _osqp_codegen(controller, folder / "osqp", max_iter)
            defines["PMPC_OSQP_RHO"] = float(controller.backend.settings.get("rho", OSQP_DEFAULT_RHO))
            defines["PMPC_AS_MAX_ITER"] = (_active_set_budget(controller) if exact_max_iter is None
                                           else exact_max_iter)   # the exact second solver's
            includes += ["-Iosqp", "-Iosqp/inc/public", "-Iosqp/inc/private"]
        else:
            max_iter = _active_set_budget(controller) if max_iter is None else max_iter
            defines["PMPC_AS_MAX_ITER"] = max_iter
            sources += list(QP_SOURCES + DUAL_SOURCES)
            shutil.rmtree(folder / "osqp", ignore_errors=True)
    qp_names = QP_SOURCES + DUAL_SOURCES if isinstance(controller, ConstrainedDMC) else ()
    for stale in DUAL_SOURCES:
        (folder / stale).unlink(missing_ok=True)
    names = COMMON_SOURCES + qp_names
    src = resources.files("mpc.codegen").joinpath("c")
    for name in names:
        (folder / name).write_text(src.joinpath(name).read_text())
    (folder / "pmpc_config.h").write_text(
        "/* generated by mpc.codegen.generate: this controller's dimensions and settings */\n"
        "#ifndef PMPC_CONFIG_H\n#define PMPC_CONFIG_H\n" + c_defines(defines) + "#endif\n")
    (folder / "pmpc_data.c").write_text(
        "/* generated by mpc.codegen.generate: this controller's constants */\n"
        "#include <math.h>\n#include \"pmpc_internal.h\"\n\n" + data)
    makefile = src.joinpath("Makefile.in").read_text()
    (folder / "Makefile").write_text(makefile.replace("@SOURCES@", " ".join(sources))
                                     .replace("@INCLUDES@", " ".join(includes)))
    meta = _metadata(controller)
    if isinstance(controller, ConstrainedDMC):
        meta.update(qp_solver=qp_solver, qp_max_iter=max_iter,
                    exact_max_iter=defines["PMPC_AS_MAX_ITER"] if qp_solver == "osqp" else None)
    (folder / "pmpc.json").write_text(json.dumps(meta, indent=2))
    readme = src.joinpath("README.md.in").read_text()
    (folder / "README.md").write_text(readme.format(**{"qp_max_iter": "-", "qp_solver": "-", **meta},
                                                    limits=_limits_text(controller)))
    logger.info("generated %s C code into %s", kind.__name__, folder)
    return folder


BUILD_PRODUCTS = ("libpmpc.a", "libpmpc.so", "replay")
"""What ``make`` builds in a folder (with the object files)."""


def _remove_build_products(folder: Path) -> None:
    """Delete an earlier generation's build, so that a library compiled from other constants
    is never loaded with this generation's metadata (``make`` does not track the headers)."""
    for name in BUILD_PRODUCTS:
        (folder / name).unlink(missing_ok=True)
    for obj in folder.rglob("*.o"):
        obj.unlink()


def _dmc_constants(ctl: DMC) -> tuple[dict[str, Any], str]:
    """Defines and constants of the DMC part (free-response recursion, fused move)."""
    c_lim = getattr(ctl, "constraints", None)
    du_min = c_lim.du_min if c_lim is not None else -np.inf
    du_max = c_lim.du_max if c_lim is not None else np.inf
    coeffs = np.asarray(ctl._c, dtype=float)          # c_1..c_{L+1} of the recursion (DMC.__init__)
    defines = {"PMPC_P": ctl.p, "PMPC_M": ctl.m, "PMPC_L": ctl._L, "PMPC_N": ctl.N,
               "PMPC_INTEGRATING": bool(ctl.model.integrating),
               "PMPC_CONSTRAINED": isinstance(ctl, ConstrainedDMC)}
    data = (c_array("pmpc_c", coeffs, "PMPC_L + 1") + c_array("pmpc_k0", ctl._k0, "PMPC_P")
            + c_array("pmpc_r", ctl._r, "PMPC_P")
            + "".join(f"const double pmpc_{k} = {c_double(v)};\n" for k, v in (
                ("s0", ctl._s0), ("s1", ctl._s1), ("u0", ctl.u0), ("u_min", ctl.u_min),
                ("u_max", ctl.u_max), ("du_min", du_min), ("du_max", du_max))))
    return defines, data


def _qp_constants(ctl: ConstrainedDMC, qp_solver: str) -> tuple[dict[str, Any], str]:
    """Defines and constants of the QP (fixed matrices, constant bounds, row blocks; the
    products the ``dual_active_set`` backend needs)."""
    if ctl.solver != QP_SOLVERS[qp_solver]:
        raise MPCValueError(f"qp_solver={qp_solver!r} is generated from a controller with solver="
                            f"{QP_SOLVERS[qp_solver]!r}, got controller.solver = {ctl.solver!r}")
    st = ctl.qp.structure
    if not st.n_rows:
        raise MPCValueError("controller.constraints has no finite limit: generate a DMC instead")
    rows, c = st.rows, ctl.constraints
    zero = ctl.qp.problem(np.zeros(ctl.p), np.zeros(ctl.p), 0.0)   # l0, u0 before the per-step shift
    A, Pinv = st.A_dense, st.P_inv
    brake = min(abs(c.du_min), abs(c.du_max), 10.0) if c.has_du_limits else 1.0
    n_stroke = rows.stroke.stop - rows.stroke.start
    defines = {
        "PMPC_NR": st.n_rows, "PMPC_VOLT0": rows.voltage.start, "PMPC_NVOLT": rows.voltage.stop - rows.voltage.start,
        "PMPC_SLEW0": rows.slew.start, "PMPC_NSLEW": rows.slew.stop - rows.slew.start,
        "PMPC_STRK0": rows.stroke.start, "PMPC_NSTROKE": n_stroke, "PMPC_NSTROKE_ALLOC": max(1, n_stroke),
        "PMPC_STROKE_MONOTONE": _stroke_rows_monotone(A[rows.stroke]),
        "PMPC_VOLT_CUMSUM": bool(A[rows.voltage].shape == (ctl.m, ctl.m)
                                 and np.array_equal(A[rows.voltage], np.tril(np.ones((ctl.m, ctl.m))))),
        "PMPC_HAS_Y_LIMITS": c.has_y_limits, "PMPC_UNCONSTRAINED_FIRST": ctl.unconstrained_first,
        "PMPC_HARD_TOL": float(HARD_TOL), "PMPC_STROKE_TOL": float(STROKE_TOL),
        "PMPC_QP_DUAL": qp_solver == "dual_active_set",
        "PMPC_BRAKE_STEP": float(brake),
    }
    nz = A != 0.0
    j0 = [int(np.argmax(r)) if r.any() else 0 for r in nz]
    j1 = [int(r.size - np.argmax(r[::-1])) if r.any() else 0 for r in nz]
    data = (c_array("pmpc_Gt2", 2.0 * ctl.G.T, "PMPC_M * PMPC_P") + c_array("pmpc_Pd", st.P_dense, "PMPC_M * PMPC_M")
            + c_array("pmpc_Kt", (-Pinv @ (2.0 * ctl.G.T)).T, "PMPC_P * PMPC_M")
            + c_int_array("pmpc_A_j0", j0, "PMPC_NR") + c_int_array("pmpc_A_j1", j1, "PMPC_NR")
            + c_array("pmpc_Pinv", Pinv, "PMPC_M * PMPC_M") + c_array("pmpc_A", A, "PMPC_NR * PMPC_M")
            + c_array("pmpc_l0", zero.l, "PMPC_NR") + c_array("pmpc_h0", zero.u, "PMPC_NR")
            + c_int_array("pmpc_stroke_step", ctl.qp.stroke_steps, "PMPC_NSTROKE_ALLOC"))
    # the dual active-set method: the backend of "dual_active_set", the exact second solver of "osqp"
    AP = A @ Pinv
    dup = _identical_row_pairs(A)
    defines.update({"PMPC_NDUP": len(dup), "PMPC_NDUP_ALLOC": max(1, len(dup)), "PMPC_KKT_TOL": C_KKT_TOL,
                    "PMPC_ROUNDS": C_POLISH_ROUNDS})
    data += (c_array("pmpc_AP", AP, "PMPC_NR * PMPC_M") + c_array("pmpc_S", AP @ A.T, "PMPC_NR * PMPC_NR")
             + c_int_array("pmpc_dup", dup.ravel(), "PMPC_NDUP_ALLOC * 2"))
    return defines, data


def _active_set_budget(ctl: ConstrainedDMC) -> int:
    """The dual active-set method's default budget per control step: :data:`C_AS_STEPS_PER_ROW`
    per QP row, at least :data:`C_AS_MIN_STEPS`."""
    return max(C_AS_MIN_STEPS, C_AS_STEPS_PER_ROW * ctl.qp.structure.n_rows)


def _identical_row_pairs(A: np.ndarray) -> np.ndarray:
    """Pairs of identical rows of ``A`` (the first voltage row and the first slew row are
    both Δu(t)): the polish keeps one of each pair active."""
    _, group = np.unique(A, axis=0, return_inverse=True)
    group = np.asarray(group).ravel()
    pairs = [(int(r[0]), int(j)) for g in np.unique(group)
             if (r := np.flatnonzero(group == g)).size > 1 for j in r[1:]]
    return np.array(pairs, dtype=int).reshape(-1, 2)


def _stroke_rows_monotone(rows: np.ndarray) -> bool:
    """Whether each stroke row's coefficients are nonincreasing along the moves and end
    >= 0: a prediction is then a nonnegative combination of the planned commands (the C
    relaxation's condition, ``pmpc_qp.c``)."""
    if not rows.size:
        return False
    return bool(np.all(np.diff(rows, axis=1) <= 0.0) and np.all(rows[:, -1] >= 0.0))


def _osqp_codegen(ctl: ConstrainedDMC, folder: Path, max_iter: int) -> list[str]:
    """OSQP's embedded solver for the controller's QP in ``folder``, set up with the
    backend's settings (``max_iter`` as given; no wall-clock limit, no polish: embedded code
    has none); the C sources to compile, relative to the controller's folder."""
    import osqp

    problem = ctl.qp.problem(np.zeros(ctl.p), np.zeros(ctl.p), ctl.u0)
    settings = {k: v for k, v in ctl.backend.settings.items() if k not in ("time_limit", "polishing",
                                                                            "polish_refine_iter")}
    settings["max_iter"] = max_iter
    solver = osqp.OSQP()
    solver.setup(problem.P, problem.q, problem.A, problem.l, problem.u, **settings)
    if folder.exists():
        shutil.rmtree(folder)
    solver.codegen(str(folder), parameters="matrices", extension_name=None, prefix="pmpc_", force_rewrite=True)
    (folder / "emosqp.c").unlink(missing_ok=True)   # OSQP's sample main(); the folder has its own driver
    (folder / "Makefile").unlink(missing_ok=True)   # the controller's Makefile builds everything
    srcs = sorted(p.relative_to(folder.parent).as_posix() for p in (folder / "src").glob("*.c"))
    return srcs + ["osqp/pmpc_workspace.c"]


def _metadata(ctl: DMC | ConstrainedDMC) -> dict[str, Any]:
    """What the binding and the README need to know about the controller."""
    c = getattr(ctl, "constraints", None)
    return {"kind": type(ctl).__name__, "p": ctl.p, "m": ctl.m, "lam": ctl.lam, "N": ctl.N,
            "u0": ctl.u0, "integrating": bool(ctl.model.integrating), "Ts": ctl.model.Ts,
            "constraints": None if c is None else {k: getattr(c, k) for k in
                                                   ("u_min", "u_max", "du_min", "du_max", "y_min", "y_max")}}


def _limits_text(ctl: DMC | ConstrainedDMC) -> str:
    c = getattr(ctl, "constraints", None)
    if c is None:
        return f"command range [{ctl.u_min}, {ctl.u_max}] V (clipped)"
    return (f"command [{c.u_min}, {c.u_max}] V, slew [{c.du_min}, {c.du_max}] V per sample, "
            f"stroke [{c.y_min}, {c.y_max}] mm (predicted)")
