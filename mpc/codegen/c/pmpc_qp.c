/* pmpc_qp.c - the constrained DMC's step after the free response: the QP vectors, the
 * chain from QP to applicable plan, the acceptance checks and the fallbacks. The QP is
 * solved by the backend the code was generated with (PMPC_QP_DUAL):
 *   0 "osqp": OSQP's own generated code (OSQP.codegen, osqp/), warm-started from the
 *     previous plan shifted, as the Python backend solves it
 *     (mpc/qp/backends/osqp_backend.py);
 *   1 "dual_active_set": this project's C dual active-set method (pmpc_dual.c, with the
 *     polish of pmpc_polish.c trying the previous active set first), exact in bounded
 *     work; C only, verified against DAQP (the Python twin's solver).
 *
 * Mirrors mpc/qp/dense_dmc.py (DenseQP.problem, shift, hard_violation, relaxed) and
 * mpc/qp/chain.py (links 1-4 and the last link). With "osqp" the exact second solver of
 * link 4 (Python's DAQP) is the dual active-set method: an OSQP answer refused by the
 * acceptance checks (ADMM's iteration limit, a hard limit missed by more than HARD_TOL) is
 * solved again exactly, as Python does, instead of braking. Differs from Python where
 * Python has a solver C does not: OSQP's embedded code has no polish (its answer is ADMM's,
 * at the controller's tolerances), and the minimum-violation relaxation of infeasible
 * stroke limits needs no LP where its answer is provable (relaxed() below); where neither
 * solver gives an acceptable plan the chain's last link brakes with stroke limits (Python:
 * its LP's least-violation plan first) and projects eq 21 without. */
#include <math.h>
#include <string.h>
#include "pmpc.h"
#include "pmpc_internal.h"
#if !PMPC_QP_DUAL
#include "osqp.h"
#include "pmpc_workspace.h"
#endif

#define M PMPC_M
#define P PMPC_P
#define NR PMPC_NR

static double e[P], q[M], lo[NR], hi[NR], lo_c[NR], hi_c[NR];
static double wx[M], wy[NR];   /* warm start: the previous plan shifted */
static int warm;               /* 0 none, 1 primal only, 2 primal and dual */
static double xs[M], ys[NR];   /* this step's plan and multipliers */

/* forget the warm start; with OSQP also the step size rho it adapted, so that a reset
 * controller answers as a freshly generated one (the Python twin is a fresh controller) */
void pmpc_qp_reset(void)
{
    warm = 0;
#if !PMPC_QP_DUAL
    osqp_update_rho(&pmpc_solver, PMPC_OSQP_RHO);
#endif
}

double pmpc_dot(const double *a, const double *b, int n)
{
    double s = 0.0;
    int i;
    for (i = 0; i < n; ++i)
        s += a[i] * b[i];
    return s;
}

void pmpc_matvec(const double *A, const double *x, double *out, int rows, int cols)
{
    int i;
    for (i = 0; i < rows; ++i)
        out[i] = pmpc_dot(A + i * cols, x, cols);
}

/* DenseQP.problem: e = f - w, l = l0 - d, u = u0 - d (d: f on the stroke rows, u(t-1) on
 * the voltage rows); q = 2 G^T e only when a QP is solved (gradient) */
static void build(const double *f, const double *w, double u_prev)
{
    int k, r;
    for (k = 0; k < P; ++k)
        e[k] = f[k] - w[k];
    for (r = 0; r < NR; ++r) {   /* d = 0: the slew rows */
        lo[r] = pmpc_l0[r];
        hi[r] = pmpc_h0[r];
    }
    for (r = PMPC_VOLT0; r < PMPC_VOLT0 + PMPC_NVOLT; ++r) {
        lo[r] = pmpc_l0[r] - u_prev;
        hi[r] = pmpc_h0[r] - u_prev;
    }
    for (k = 0; k < PMPC_NSTROKE; ++k) {
        const double d = f[pmpc_stroke_step[k]];
        lo[PMPC_STRK0 + k] = pmpc_l0[PMPC_STRK0 + k] - d;
        hi[PMPC_STRK0 + k] = pmpc_h0[PMPC_STRK0 + k] - d;
    }
}

static void gradient(void) { pmpc_matvec(pmpc_Gt2, e, q, M, P); }

/* DenseQP.unconstrained_solution's test: the plan breaks no row (NaN breaks one). With
 * PMPC_VOLT_CUMSUM the voltage rows are the running sums of the moves (A's lower triangle
 * of ones, checked at generation): the same sums, in the same order, as pmpc_arow */
static int breaks_no_row(const double *x)
{
    double ax = 0.0;
    int r;
    for (r = 0; r < NR; ++r) {
        if (PMPC_VOLT_CUMSUM && r >= PMPC_VOLT0 && r < PMPC_VOLT0 + PMPC_NVOLT)
            ax += x[r - PMPC_VOLT0];
        else
            ax = pmpc_arow(r, x);
        if (!(ax >= lo[r] && ax <= hi[r]))
            return 0;
    }
    return 1;
}

/* QPProblem.violation on rows [r0, r1): max(l - Ax, Ax - u, 0), inf for NaN */
static double violation(const double *x, int r0, int r1)
{
    double v = 0.0;
    int r;
    for (r = r0; r < r1; ++r) {
        const double ax = pmpc_arow(r, x);
        if (isnan(ax))
            return INFINITY;
        v = fmax(v, fmax(lo[r] - ax, ax - hi[r]));
    }
    return v;
}

/* DenseQP.hard_violation: excess over the voltage and slew limits of a plan [V] */
static double hard_violation(const double *du, double u_prev)
{
    double v = 0.0, u = u_prev;
    int j;
    for (j = 0; j < M; ++j) {
        if (!isfinite(du[j]))
            return INFINITY;
        u += du[j];
        v = fmax(v, fmax(pmpc_du_min - du[j], du[j] - pmpc_du_max));
        v = fmax(v, fmax(pmpc_u_min - u, u - pmpc_u_max));
    }
    return v;
}

/* eq 21's plan, -P^-1 q = K (f - w), column by column (K stored transposed): each x_i
 * sums K_ik e_k in the order of a row's dot product, and the loop over i vectorises */
static void unconstrained_plan(double *x)
{
    int i, k;
    for (i = 0; i < M; ++i)
        x[i] = 0.0;
    for (k = 0; k < P; ++k)
        for (i = 0; i < M; ++i)
            x[i] += pmpc_Kt[k * M + i] * e[k];
}


/* which solver solve_qp() runs: the backend (0) or, with "osqp", the exact second solver (1) */
static int exact_second;

#if !PMPC_QP_DUAL
/* OSQP's representation of an absent side, and the step's vectors into the generated
 * solver; the warm start as the Python backend gives it: the previous plan shifted, with
 * its multipliers when it had them, else zero multipliers; zeros after a reset */
static double zx[M], zy[NR];

static void osqp_from_warm(void)
{
    int r;
    for (r = 0; r < NR; ++r) {
        lo_c[r] = fmax(lo[r], -OSQP_INFTY);
        hi_c[r] = fmin(hi[r], OSQP_INFTY);
    }
    osqp_update_data_vec(&pmpc_solver, q, lo_c, hi_c);
    osqp_warm_start(&pmpc_solver, warm ? wx : zx, warm == 2 ? wy : zy);
}

/* OSQP on this step's QP (q, lo, hi): 1 with its plan and multipliers in xs/ys when it
 * reports the QP solved; *infeasible when it reports it primal infeasible. *iters grows by
 * its ADMM iterations. */
static int solve_osqp(int *iters, int *infeasible)
{
    OSQPInt st;
    osqp_from_warm();
    osqp_solve(&pmpc_solver);
    *iters += (int)pmpc_solver.info->iter;
    st = pmpc_solver.info->status_val;
    *infeasible = st == OSQP_PRIMAL_INFEASIBLE || st == OSQP_PRIMAL_INFEASIBLE_INACCURATE;
    if (st != OSQP_SOLVED)
        return 0;
    memcpy(xs, pmpc_solver.solution->x, sizeof xs);
    memcpy(ys, pmpc_solver.solution->y, sizeof ys);
    return 1;
}
#endif

/* The QP of this step exactly or not at all, in bounded work: (1) the previous step's
 * active set, shifted, by the polish; (2) the dual active-set method hot-started from the
 * same guess, which ends at the exact solution or proves the QP infeasible within what is
 * left of the step budget PMPC_AS_MAX_ITER (shared by every QP of the control step). 1 with
 * the verified plan in xs/ys; 0 when none (*infeasible: the QP was proved infeasible).
 * *iters grows by the active-set steps (equality-constrained solves). */
static char active[NR], upper[NR];   /* the warm start's active-set guess */

static int solve_dual(int *iters, int *infeasible)
{
    int got, gi = 0, left = PMPC_AS_MAX_ITER - *iters;
    *infeasible = 0;
    if (left <= 0)
        return 0;
    if (warm == 2 && pmpc_polish(q, lo, hi, wx, wy, 1, xs, ys, iters))
        return 1;
    if (warm == 2)
        pmpc_guess_active(lo, hi, wx, wy, 1, active, upper);
    else
        memset(active, 0, sizeof active);
    got = pmpc_dual_solve(q, lo, hi, active, upper, PMPC_AS_MAX_ITER - *iters, xs, ys, &gi);
    *iters += gi;
    *infeasible = got == PMPC_DUAL_INFEASIBLE;
    return got == PMPC_DUAL_SOLVED;
}

/* This step's QP (q, lo, hi) by the backend, or by the exact second solver */
static int solve_qp(int *iters, int *infeasible)
{
#if !PMPC_QP_DUAL
    if (!exact_second)
        return solve_osqp(iters, infeasible);
#endif
    return solve_dual(iters, infeasible);
}

/* chain._reject: hard limits within HARD_TOL, stroke rows within STROKE_TOL */
static int acceptable(double u_prev)
{
    return hard_violation(xs, u_prev) <= PMPC_HARD_TOL
        && violation(xs, PMPC_STRK0, PMPC_STRK0 + PMPC_NSTROKE) <= PMPC_STROKE_TOL;
}

/* projected_plan: each move through clip_move from the command the previous ones reach */
static void projected(const double *plan, double u_prev, double *du)
{
    double u = u_prev;
    int j;
    for (j = 0; j < M; ++j) {
        du[j] = pmpc_clip_move(isfinite(plan[j]) ? plan[j] : 0.0, u);
        u += du[j];
    }
}

/* SolveChain._brake: hold, full slew down, full slew up (each projected), least stroke
 * violation; the first on a tie */
static void brake(double u_prev)
{
    const double steps[3] = {0.0, -PMPC_BRAKE_STEP, PMPC_BRAKE_STEP};
    double plan[M], du[M], best = INFINITY;
    int i, j;
    for (i = 0; i < 3; ++i) {
        double v;
        for (j = 0; j < M; ++j)
            plan[j] = steps[i];
        projected(plan, u_prev, du);
        v = violation(du, PMPC_STRK0, PMPC_STRK0 + PMPC_NSTROKE);
        if (v < best) {
            best = v;
            memcpy(xs, du, sizeof xs);
        }
    }
}

/* Full slew down (side -1) or up (+1) through clip_move. When every stroke row's
 * coefficients fall (or stay) along the horizon and end >= 0 (PMPC_STROKE_MONOTONE: a
 * prediction is a nonnegative combination of the commands u(t+i), each of which this plan
 * makes least / greatest at once), this plan gives every stroke row its least / greatest
 * predicted value over all plans within the voltage and slew limits. */
static int extreme_plan(int side, double u_prev, double *du)
{
    double u = u_prev;
    int j;
    for (j = 0; j < M; ++j) {
        du[j] = pmpc_clip_move(side * INFINITY, u);
        if (!isfinite(du[j]))
            return 0;
        u += du[j];
    }
    return 1;
}

/* The chain's phase 2 where the hard QP is proved infeasible (mpc/qp/min_violation.py),
 * where phase 1's answer is provable without an LP. The full-slew plan towards one side
 * gives every row of the other side its least violation s_k (extreme_plan); no plan has a
 * smaller violation of any row, so if the QP with those rows widened by s_k + 1e-6 and the
 * rows of this side by 1e-6 (QPProblem.relaxed) is feasible, s is phase 1's unique answer
 * and that QP is the one Python solves. The backend solves it or reports it infeasible;
 * then the other side is tried; else 0 (the hard bounds back in lo/hi) and the step takes the
 * chain's last link. 1 with the plan in xs/ys. */
static int relaxed(double u_prev, int *iters)
{
    double du[M], lo_h[NR], hi_h[NR];
    int side, r, infeasible = 1;
    if (!PMPC_STROKE_MONOTONE)
        return 0;
    memcpy(lo_h, lo, sizeof lo);
    memcpy(hi_h, hi, sizeof hi);
    for (side = -1; side <= 1 && infeasible; side += 2) {
        if (!extreme_plan(side, u_prev, du))
            continue;
        for (r = PMPC_STRK0; r < PMPC_STRK0 + PMPC_NSTROKE; ++r) {
            const double ax = pmpc_arow(r, du);   /* an absent side stays -inf / inf */
            lo[r] = lo_h[r] - ((side > 0 ? fmax(lo_h[r] - ax, 0.0) : 0.0) + 1e-6);
            hi[r] = hi_h[r] + ((side < 0 ? fmax(ax - hi_h[r], 0.0) : 0.0) + 1e-6);
        }
        if (solve_qp(iters, &infeasible) && acceptable(u_prev))
            return 1;
    }
    memcpy(lo, lo_h, sizeof lo);
    memcpy(hi, hi_h, sizeof hi);
    return 0;
}

/* Whether phase 1 would find the hard stroke rows infeasible, decided without an LP where
 * that is provable (PMPC_STROKE_MONOTONE, as relaxed() above): some row's least violation
 * over all plans within the voltage and slew limits is positive. Python's chain (after an
 * infeasible step, for a backend that proves nothing) asks phase 1 before the backend too;
 * either order gives the same plan, this one spares OSQP a hard QP it cannot solve. */
static int provably_infeasible(double u_prev)
{
    double du[M];
    int side, r;
    if (!PMPC_STROKE_MONOTONE)
        return 0;
    for (side = -1; side <= 1; side += 2) {
        if (!extreme_plan(side, u_prev, du))
            return 0;
        for (r = PMPC_STRK0; r < PMPC_STRK0 + PMPC_NSTROKE; ++r) {
            const double ax = pmpc_arow(r, du);
            if (side < 0 ? ax > hi[r] : ax < lo[r])
                return 1;
        }
    }
    return 0;
}

/* DenseQP.shift: moves one step ahead, last move 0; each row block's multipliers likewise */
static void shift_warm(int with_dual)
{
    int j, b;
    static const int starts[3] = {PMPC_VOLT0, PMPC_SLEW0, PMPC_STRK0};
    static const int sizes[3] = {PMPC_NVOLT, PMPC_NSLEW, PMPC_NSTROKE};
    for (j = 0; j + 1 < M; ++j)
        wx[j] = xs[j + 1];
    wx[M - 1] = 0.0;
    warm = with_dual ? 2 : 1;
    if (!with_dual)
        return;
    for (b = 0; b < 3; ++b)
        for (j = 0; j < sizes[b]; ++j)
            wy[starts[b] + j] = ys[starts[b] + (j + 1 < sizes[b] ? j + 1 : j)];
}

/* Links 2-4 with the solver exact_second selects: the hard QP, accepted; the relaxed QP where
 * the stroke rows are provably infeasible or the solver proved them so. 1 with the plan in
 * xs/ys and *path set (any plan of the exact second solver is PMPC_PATH_EXACT_FALLBACK, as
 * Python's chain names its second solver's plan of the hard or the relaxed QP). *iters grows
 * by the solver's iterations. */
static int solved(double u_prev, int *path, int *iters)
{
    int infeasible, found;
    if (PMPC_HAS_Y_LIMITS && provably_infeasible(u_prev)) {
        found = relaxed(u_prev, iters);
        *path = PMPC_PATH_RELAXED;
    } else if (solve_qp(iters, &infeasible) && acceptable(u_prev)) {
        found = 1;
        *path = PMPC_PATH_QP;
    } else {
        found = infeasible && PMPC_HAS_Y_LIMITS && relaxed(u_prev, iters);
        *path = PMPC_PATH_RELAXED;
    }
    if (found && exact_second)
        *path = PMPC_PATH_EXACT_FALLBACK;
    return found;
}

double pmpc_qp_move(const double *f, const double *w, double u_prev, int *path, int *iterations)
{
    build(f, w, u_prev);
    *iterations = 0;
    if (PMPC_UNCONSTRAINED_FIRST) {
        unconstrained_plan(xs);
        if (breaks_no_row(xs)) {
            memset(ys, 0, sizeof ys);
            shift_warm(1);
            *path = PMPC_PATH_UNCONSTRAINED;
            return xs[0];
        }
    }
    gradient();
    exact_second = 0;
    if (solved(u_prev, path, iterations)) {
        shift_warm(1);
        return xs[0];
    }
#if !PMPC_QP_DUAL
    {   /* link 4: the exact second solver, with its own budget of active-set steps */
        int steps = 0, found;
        exact_second = 1;
        found = solved(u_prev, path, &steps);
        exact_second = 0;
        *iterations += steps;
        if (found) {
            shift_warm(1);
            return xs[0];
        }
    }
#endif
    if (PMPC_HAS_Y_LIMITS) {
        brake(u_prev);
        *path = PMPC_PATH_BRAKE;
    } else {
        double plan[M];
        unconstrained_plan(plan);
        projected(plan, u_prev, xs);
        *path = PMPC_PATH_EQ21_PROJECTED;
    }
    shift_warm(0);
    return xs[0];
}
