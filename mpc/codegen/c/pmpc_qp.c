/* pmpc_qp.c - the constrained DMC's step after the free response: the QP vectors, the
 * chain from QP to applicable plan, the acceptance checks and the fallbacks. The QP is
 * solved exactly in bounded work: the previous active set by the polish (pmpc_polish.c),
 * then the dual active-set method (pmpc_dual.c); OSQP's generated ADMM only as a short
 * rescue when that method stops without a verified point.
 *
 * Mirrors mpc/qp/formulation.py (DenseQP.problem, shift, hard_violation, relaxed),
 * mpc/qp/chain.py (links 1, 2, 3 and the last link) and mpc/qp/polish.py (stage 0).
 * Differs from Python where Python has a solver C does not: the exact second solver is
 * C's own dual active-set method, and the minimum-violation relaxation of infeasible
 * stroke limits needs no LP where its answer is provable (relaxed() below); elsewhere C
 * takes the chain's last link (brake with stroke limits, eq 21 projected without). */
#include <math.h>
#include <string.h>
#include "pmpc.h"
#include "pmpc_internal.h"
#include "osqp.h"
#include "pmpc_workspace.h"

#define M PMPC_M
#define P PMPC_P
#define NR PMPC_NR

static double e[P], q[M], lo[NR], hi[NR], lo_c[NR], hi_c[NR];
static double wx[M], wy[NR];   /* warm start: the previous plan shifted */
static int warm;               /* 0 none, 1 primal only, 2 primal and dual */
static double xs[M], ys[NR];   /* this step's plan and multipliers */

void pmpc_qp_reset(void) { warm = 0; }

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


/* OSQP's ADMM (generated code, fixed rho) from the warm start, PMPC_MAX_ITER iterations at
 * most, at the tolerance of the Python backend's first stage; its status */
static int osqp_run(int *iters)
{
    osqp_solve(&pmpc_solver);
    *iters += (int)pmpc_solver.info->iter;
    return (int)pmpc_solver.info->status_val;
}

static int usable(int st)
{
    return st == OSQP_SOLVED || st == OSQP_SOLVED_INACCURATE || st == OSQP_MAX_ITER_REACHED;
}

/* the previous step's plan (and multipliers) shifted, as OSQP's warm start */
static void osqp_from_warm(void)
{
    int r;
    for (r = 0; r < NR; ++r) {
        lo_c[r] = fmax(lo[r], -OSQP_INFTY);   /* OSQP's representation of an absent side */
        hi_c[r] = fmin(hi[r], OSQP_INFTY);
    }
    osqp_update_data_vec(&pmpc_solver, q, lo_c, hi_c);
    if (warm)
        osqp_warm_start(&pmpc_solver, wx, warm == 2 ? wy : OSQP_NULL);
}

/* OSQP's rescue: PMPC_MAX_ITER iterations from the warm start, the point accepted after
 * the KKT check or the polish (the Python backend's stages 1 and 2). 1 with xs/ys. */
static int osqp_rescue(int *iters, int *steps)
{
    const double *x = pmpc_solver.solution->x, *y = pmpc_solver.solution->y;
    osqp_from_warm();
    if (!usable(osqp_run(iters)))
        return 0;
    if (pmpc_kkt_ok(q, lo, hi, x, y)) {
        memcpy(xs, x, sizeof xs);
        memcpy(ys, y, sizeof ys);
        return 1;
    }
    return pmpc_polish(q, lo, hi, x, y, 0, xs, ys, steps);
}

/* The QP of this step, exactly or not at all, in bounded work: (1) the previous step's
 * active set, shifted, by the polish (the Python backend's stage 0); (2) the dual
 * active-set method hot-started from the same guess, which ends at the exact solution or
 * proves the QP infeasible within the step budget PMPC_AS_MAX_ITER (shared by every QP of
 * the control step, the relaxed ones included); (3) only when it neither solves
 * nor proves infeasibility (step cap, rounding): OSQP's short rescue run. 1 with the
 * verified plan in xs/ys; 0 when none (*infeasible: the QP was proved infeasible). */
static char active[NR], upper[NR];   /* the warm start's active-set guess */

static int solve_qp(int *iters, int *steps, int *infeasible)
{
    int got, gi = 0;
    *iters = *steps = *infeasible = 0;
    if (warm == 2 && pmpc_polish(q, lo, hi, wx, wy, 1, xs, ys, steps))
        return 1;
    if (warm == 2)
        pmpc_guess_active(lo, hi, wx, wy, 1, active, upper);
    else
        memset(active, 0, sizeof active);
    got = pmpc_dual_solve(q, lo, hi, active, upper, PMPC_AS_MAX_ITER - *steps, xs, ys, &gi);
    *steps += gi;
    if (got == PMPC_DUAL_SOLVED)
        return 1;
    *infeasible = got == PMPC_DUAL_INFEASIBLE;
    return !*infeasible && PMPC_MAX_ITER > 0 && osqp_rescue(iters, steps);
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
 * and that QP is the one Python solves. The dual active-set method solves it or proves it
 * infeasible; then the other side is tried; else 0 (the hard bounds back in lo/hi) and the
 * step takes the chain's last link. 1 with the plan in xs/ys. */
static int relaxed(double u_prev, int *steps)
{
    double du[M], lo_h[NR], hi_h[NR];
    int side, r, got = PMPC_DUAL_INFEASIBLE;
    if (!PMPC_STROKE_MONOTONE)
        return 0;
    memcpy(lo_h, lo, sizeof lo);
    memcpy(hi_h, hi, sizeof hi);
    for (side = -1; side <= 1 && got == PMPC_DUAL_INFEASIBLE; side += 2) {
        int gi = 0;
        if (!extreme_plan(side, u_prev, du))
            continue;
        for (r = PMPC_STRK0; r < PMPC_STRK0 + PMPC_NSTROKE; ++r) {
            const double ax = pmpc_arow(r, du);   /* an absent side stays -inf / inf */
            lo[r] = lo_h[r] - ((side > 0 ? fmax(lo_h[r] - ax, 0.0) : 0.0) + 1e-6);
            hi[r] = hi_h[r] + ((side < 0 ? fmax(ax - hi_h[r], 0.0) : 0.0) + 1e-6);
        }
        got = pmpc_dual_solve(q, lo, hi, active, upper, PMPC_AS_MAX_ITER - *steps, xs, ys, &gi);
        *steps += gi;
        if (got == PMPC_DUAL_SOLVED && acceptable(u_prev))
            return 1;
    }
    memcpy(lo, lo_h, sizeof lo);
    memcpy(hi, hi_h, sizeof hi);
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

double pmpc_qp_move(const double *f, const double *w, double u_prev, int *path, int *iterations, int *steps)
{
    int ok, infeasible;
    build(f, w, u_prev);
    *iterations = *steps = 0;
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
    ok = solve_qp(iterations, steps, &infeasible);
    if (ok && acceptable(u_prev)) {
        shift_warm(1);
        *path = PMPC_PATH_QP;
        return xs[0];
    }
    if (infeasible && PMPC_HAS_Y_LIMITS && relaxed(u_prev, steps)) {
        shift_warm(1);
        *path = PMPC_PATH_RELAXED;
        return xs[0];
    }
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
