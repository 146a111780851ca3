/* pmpc_dual.c - the C-only QP backend "dual_active_set" of the generated constrained step
 * (mpc.codegen.generate(..., qp_solver="dual_active_set")): a dual active-set QP solver
 * (Goldfarb & Idnani, Math. Programming 27, 1983) on the QP's fixed matrices. It has no
 * Python copy: the Python twin of such a controller is solver="daqp", the exact solver it
 * is verified against.
 *
 *   min 1/2 x'Px + q'x  s.t.  l <= Ax <= u,   P = 2 (G'G + lam I) positive definite.
 *
 * Each row side is a constraint n'x >= b (upper: n = -A_r, b = -u_r; lower: n = A_r,
 * b = l_r). The method keeps a working set W of linearly independent constraints, the
 * minimiser x of the QP with W as equalities and multipliers >= 0 (dual feasible), and adds
 * the most violated constraint (its violation over sqrt(n'P^-1 n)) by a step that keeps the
 * multipliers >= 0, dropping a constraint whose multiplier reaches 0 on the way
 * ("partial step"). The objective grows at every full step, so no working set repeats: the
 * method ends in finitely many steps at the exact solution, or proves the QP infeasible
 * (a violated constraint that no step can satisfy). A step costs one Cholesky factorisation
 * of the signed A_W P^-1 A_W' (at most m x m) from the precomputed S = A P^-1 A'.
 *
 * Hot start: the working set starts from a guessed active set (the previous step's
 * multipliers): rows linearly dependent on earlier ones are left out, and
 * constraints with a multiplier of the wrong sign are dropped, most negative first, until
 * the equality-constrained minimiser is dual feasible, the method's starting condition.
 *
 * The steps are capped by the caller's budget (what is left of PMPC_AS_MAX_ITER in this
 * control step: the bound on its work); the point found is refined on its final working
 * set and returned only if pmpc_kkt_ok accepts it. */
#include <math.h>
#include <string.h>
#include "pmpc_internal.h"

#define M PMPC_M
#define NR PMPC_NR

static int wr[NR];           /* working set: rows, */
static signed char ws[NR];   /* sides (+1 upper, -1 lower), */
static double wu[NR];        /* multipliers (>= 0); at most M once independent */
static int nw;
static double Lw[NR * NR];   /* Cholesky factor of the signed A_W P^-1 A_W' */
static double xw[M];

/* the signed Gram matrix of the working set, factorised; -1, or the first dependent index */
static int factor(void)
{
    int a, b;
    for (a = 0; a < nw; ++a)
        for (b = 0; b < nw; ++b)
            Lw[a * nw + b] = ws[a] * ws[b] * pmpc_S[wr[a] * NR + wr[b]];
    return pmpc_cholesky(Lw, nw);
}

static void drop(int k)
{
    int a;
    for (a = k; a + 1 < nw; ++a) {
        wr[a] = wr[a + 1];
        ws[a] = ws[a + 1];
        wu[a] = wu[a + 1];
    }
    --nw;
}

static double bound(const double *l, const double *u, int r, int s) { return s > 0 ? u[r] : l[r]; }

/* x and the multipliers of the equality-constrained QP on W (factorised), with one step
 * of iterative refinement; the multipliers in GI's sign (>= 0 when dual feasible) */
static void equality_solution(const double *l, const double *u, const double *Pq, const double *APq)
{
    double nu[NR], res[NR];
    int a, i, it;
    for (a = 0; a < nw; ++a)   /* A_W x = b_W with x = -P^-1 (q + A_W' y): S_WW y = -(b + A P^-1 q) */
        nu[a] = -(bound(l, u, wr[a], ws[a]) + APq[wr[a]]) * ws[a];
    pmpc_chol_solve(Lw, nw, nu);
    for (it = 0; it <= 2; ++it) {
        for (i = 0; i < M; ++i)
            xw[i] = -Pq[i];
        for (a = 0; a < nw; ++a)
            for (i = 0; i < M; ++i)
                xw[i] -= nu[a] * ws[a] * pmpc_AP[wr[a] * M + i];
        if (it == 2)
            break;
        for (a = 0; a < nw; ++a)
            res[a] = (bound(l, u, wr[a], ws[a]) - pmpc_arow(wr[a], xw)) * ws[a];
        pmpc_chol_solve(Lw, nw, res);
        for (a = 0; a < nw; ++a)
            nu[a] -= res[a];
    }
    for (a = 0; a < nw; ++a)
        wu[a] = nu[a];   /* y_r = s nu and GI's multiplier is s y_r = nu */
}

/* the guess as a dual-feasible working set (module comment); the steps it took */
static int hot_start(const double *l, const double *u, const char *active, const char *upper,
                     const double *Pq, const double *APq)
{
    int r, a, dep, steps = 0;
    nw = 0;
    for (r = 0; r < NR; ++r) {
        if (!active[r] || !isfinite(upper[r] ? u[r] : l[r]))
            continue;
        wr[nw] = r;
        ws[nw] = upper[r] ? 1 : -1;
        ++nw;
    }
    for (;;) {
        int dropped = 0;
        while (nw > M)
            drop(nw - 1);   /* more rows than moves: dependent whatever the factorisation says */
        while ((dep = factor()) >= 0)
            drop(dep);      /* depends on the rows before it */
        equality_solution(l, u, Pq, APq);
        ++steps;
        for (a = nw - 1; a >= 0; --a)
            if (wu[a] < 0.0) {
                drop(a);
                dropped = 1;
            }
        if (!dropped)
            return steps;
    }
}

/* the most violated constraint (row, side) at xw, not in W; 0 if none beyond tol */
static int most_violated(const double *l, const double *u, const char *inw, int *rp, int *sp)
{
    double best = 0.0, amax = 0.0, ax[NR], tol;
    int r;
    for (r = 0; r < NR; ++r) {
        ax[r] = pmpc_arow(r, xw);
        amax = fmax(amax, fabs(ax[r]));
    }
    tol = 1e-9 * fmax(1.0, amax);
    for (r = 0; r < NR; ++r) {
        const double scale = sqrt(pmpc_S[r * NR + r]);
        double v;
        if (inw[r])
            continue;
        v = ax[r] - u[r];
        if (v > tol && v / scale > best) {
            best = v / scale;
            *rp = r;
            *sp = 1;
        }
        v = l[r] - ax[r];
        if (v > tol && v / scale > best) {
            best = v / scale;
            *rp = r;
            *sp = -1;
        }
    }
    return best > 0.0;
}

/* one step towards satisfying constraint (p, sp) whose multiplier so far is *up:
 * 1 full step (p joins W), 0 partial step (a constraint left W), -1 no step exists */
static int gi_step(const double *l, const double *u, int p, int sp, double *up)
{
    double v[M], r[M], z[M], ztn, t1 = INFINITY, t2 = INFINITY, t, c;
    int a, i, k = -1, dependent;
    for (a = 0; a < nw; ++a)
        r[a] = v[a] = ws[a] * sp * pmpc_S[wr[a] * NR + p];
    pmpc_chol_solve(Lw, nw, r);
    ztn = pmpc_S[p * NR + p] - pmpc_dot(v, r, nw);
    dependent = nw == M || ztn <= 1e-10 * pmpc_S[p * NR + p];
    for (a = 0; a < nw; ++a)
        if (r[a] > 0.0 && wu[a] / r[a] < t1) {
            t1 = wu[a] / r[a];
            k = a;
        }
    c = -sp * (pmpc_arow(p, xw) - bound(l, u, p, sp));   /* slack, < 0 */
    if (!dependent)
        t2 = -c / ztn;
    t = fmin(t1, t2);
    if (!isfinite(t))
        return -1;
    if (!dependent) {
        for (i = 0; i < M; ++i)
            z[i] = -sp * pmpc_AP[p * M + i];
        for (a = 0; a < nw; ++a)
            for (i = 0; i < M; ++i)
                z[i] += r[a] * ws[a] * pmpc_AP[wr[a] * M + i];
        for (i = 0; i < M; ++i)
            xw[i] += t * z[i];
    }
    for (a = 0; a < nw; ++a)
        wu[a] = fmax(wu[a] - t * r[a], 0.0);   /* >= 0 but for rounding */
    *up += t;
    if (t2 <= t1) {
        wr[nw] = p;
        ws[nw] = (signed char)sp;
        wu[nw] = *up;
        ++nw;
        return 1;
    }
    drop(k);
    return 0;
}

/* the final point on W: refined, in OSQP's multiplier convention, checked */
static int finish(const double *q, const double *l, const double *u, const double *Pq, const double *APq,
                  double *xo, double *yo)
{
    int a;
    if (factor() >= 0)
        return 0;
    equality_solution(l, u, Pq, APq);
    memset(yo, 0, NR * sizeof *yo);
    for (a = 0; a < nw; ++a)
        yo[wr[a]] = ws[a] * wu[a];
    memcpy(xo, xw, sizeof xw);
    return pmpc_kkt_ok(q, l, u, xo, yo);
}

int pmpc_dual_solve(const double *q, const double *l, const double *u, const char *active, const char *upper,
                    int budget, double *xo, double *yo, int *steps)
{
    static double Pq[M], APq[NR];
    static char inw[NR];
    int a;
    pmpc_matvec(pmpc_Pinv, q, Pq, M, M);
    pmpc_matvec(pmpc_AP, q, APq, NR, M);
    *steps = hot_start(l, u, active, upper, Pq, APq);
    while (*steps < budget) {
        int p = -1, sp = 0, got;
        double up = 0.0;
        memset(inw, 0, sizeof inw);
        for (a = 0; a < nw; ++a)
            inw[wr[a]] = 1;
        if (!most_violated(l, u, inw, &p, &sp))
            return finish(q, l, u, Pq, APq, xo, yo) ? PMPC_DUAL_SOLVED : PMPC_DUAL_FAILED;
        do {
            if (factor() >= 0)
                return PMPC_DUAL_FAILED;
            got = gi_step(l, u, p, sp, &up);
            ++*steps;
            if (got < 0)
                return PMPC_DUAL_INFEASIBLE;
        } while (got == 0 && *steps < budget);
    }
    return PMPC_DUAL_LIMIT;
}
