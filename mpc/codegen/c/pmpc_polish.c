/* pmpc_polish.c - part of the C-only QP backend "dual_active_set" (pmpc_dual.c): the KKT
 * check (the definition of mpc/qp/problem.py QPProblem.is_optimal) and the active-set
 * polish that tries the previous step's active set, shifted, before the dual method: guess
 * the active set,
 * solve the equality-constrained QP through its dual system (A_a P^-1 A_a^T) nu =
 * -(b_a + A_a P^-1 q) by Cholesky with two steps of
 * iterative refinement, correct the active set up to PMPC_ROUNDS times, and return a point
 * only when the KKT check accepts it. A row that depends linearly on the active rows
 * before it is left out of the system (the primal point is the same), and a wrong-sign
 * multiplier drops its row for the next round. */
#include <math.h>
#include <string.h>
#include "pmpc_internal.h"

#define M PMPC_M
#define NR PMPC_NR

int pmpc_kkt_ok(const double *q, const double *l, const double *u, const double *x, const double *y)
{
    double Px[M], r[M], ax, ax_max = 0.0, q_max = 0.0, px_max = 0.0, y_max = 0.0;
    double primal = 0.0, dual = 0.0, comp = 0.0, tg;
    static double Ax[NR];
    int i, k;
    pmpc_matvec(pmpc_Pd, x, Px, M, M);
    for (i = 0; i < M; ++i)
        r[i] = Px[i] + q[i];
    for (k = 0; k < NR; ++k) {
        ax = Ax[k] = pmpc_arow(k, x);
        for (i = pmpc_A_j0[k]; i < pmpc_A_j1[k]; ++i)
            r[i] += y[k] * pmpc_A[k * M + i];
        ax_max = fmax(ax_max, fabs(ax));
        y_max = fmax(y_max, fabs(y[k]));
        primal = fmax(primal, fmax(ax - u[k], l[k] - ax));
    }
    for (i = 0; i < M; ++i) {
        dual = fmax(dual, fabs(r[i]));
        q_max = fmax(q_max, fabs(q[i]));
        px_max = fmax(px_max, fabs(Px[i]));
    }
    dual /= fmax(1.0, fmax(q_max, px_max));
    tg = 1e-7 * fmax(1.0, ax_max);
    for (k = 0; k < NR; ++k) {
        const int off = y[k] > 0.0 ? (u[k] - Ax[k] > tg) : (Ax[k] - l[k] > tg);
        if (off && y[k] != 0.0)
            comp = fmax(comp, fabs(y[k]));
    }
    comp /= fmax(1.0, y_max);
    if (!(isfinite(primal) && isfinite(dual) && isfinite(ax_max)))
        return 0;
    return primal / fmax(1.0, ax_max) <= PMPC_KKT_TOL && dual <= PMPC_KKT_TOL && comp <= PMPC_KKT_TOL;
}

/* in-place Cholesky of the n x n matrix S (row-major, lower triangle). -1 when done; else
 * the index of the first row that depends linearly on the rows before it (its pivot is
 * below 1e-10 of its diagonal) or whose pivot is not positive */
int pmpc_cholesky(double *S, int n)
{
    int i, j, k;
    for (j = 0; j < n; ++j) {
        double d = S[j * n + j];
        const double diag = d;
        for (k = 0; k < j; ++k)
            d -= S[j * n + k] * S[j * n + k];
        if (!(d > 1e-10 * diag))
            return j;
        d = sqrt(d);
        S[j * n + j] = d;
        for (i = j + 1; i < n; ++i) {
            double s = S[i * n + j];
            for (k = 0; k < j; ++k)
                s -= S[i * n + k] * S[j * n + k];
            S[i * n + j] = s / d;
        }
    }
    return -1;
}

void pmpc_chol_solve(const double *L, int n, double *b)
{
    int i, k;
    for (i = 0; i < n; ++i) {
        for (k = 0; k < i; ++k)
            b[i] -= L[i * n + k] * b[k];
        b[i] /= L[i * n + i];
    }
    for (i = n - 1; i >= 0; --i) {
        for (k = i + 1; k < n; ++k)
            b[i] -= L[k * n + i] * b[k];
        b[i] /= L[i * n + i];
    }
}

/* of two identical rows both in the guess, keep the one whose active bound binds */
static void one_of_identical_rows(char *active, const char *upper, const double *l, const double *u)
{
    int k;
    for (k = 0; k < PMPC_NDUP; ++k) {
        const int i = pmpc_dup[2 * k], j = pmpc_dup[2 * k + 1];
        if (!(active[i] && active[j]))
            continue;
        if (upper[i] && upper[j])
            active[u[i] <= u[j] ? j : i] = 0;
        else if (!upper[i] && !upper[j])
            active[l[i] >= l[j] ? j : i] = 0;
    }
}

/* x = -(P^-1 q + sum_k nu_k (A P^-1)_{act_k}) */
static void primal_from(const double *Pq, const int *act, const double *nu, int na, double *x)
{
    int i, k;
    for (i = 0; i < M; ++i)
        x[i] = -Pq[i];
    for (k = 0; k < na; ++k)
        for (i = 0; i < M; ++i)
            x[i] -= nu[k] * pmpc_AP[act[k] * M + i];
}

static double Sa[NR * NR];

/* the equality-constrained QP on the rows act (na of them): x, nu. A row that depends
 * linearly on earlier active rows is taken out of act (and of active): its value is fixed
 * by the others, so x is the same; when it is then violated, the caller adds it back in
 * place of another. 0 if nothing is left. */
static int solve_on(const double *l, const double *u, int *act, char *active, const char *upper, int *nap,
                    const double *Pq, const double *APq, double *x, double *nu)
{
    double res[NR];
    int a, b, it, na = *nap, dep;
    for (;;) {
        if (!na)
            return 0;
        for (a = 0; a < na; ++a)
            for (b = 0; b < na; ++b)
                Sa[a * na + b] = pmpc_S[act[a] * NR + act[b]];
        dep = pmpc_cholesky(Sa, na);
        if (dep < 0)
            break;
        active[act[dep]] = 0;
        for (a = dep; a + 1 < na; ++a)
            act[a] = act[a + 1];
        --na;
    }
    *nap = na;
    for (a = 0; a < na; ++a)
        nu[a] = -((upper[act[a]] ? u[act[a]] : l[act[a]]) + APq[act[a]]);
    pmpc_chol_solve(Sa, na, nu);
    for (it = 0; it < 2; ++it) {   /* iterative refinement of A_a x = b_a */
        primal_from(Pq, act, nu, na, x);
        for (a = 0; a < na; ++a)
            res[a] = (upper[act[a]] ? u[act[a]] : l[act[a]]) - pmpc_arow(act[a], x);
        pmpc_chol_solve(Sa, na, res);
        for (a = 0; a < na; ++a)
            nu[a] -= res[a];
    }
    primal_from(Pq, act, nu, na, x);
    return 1;
}

void pmpc_guess_active(const double *l, const double *u, const double *x, const double *y, int from_multipliers,
                       char *active, char *upper)
{
    int k;
    for (k = 0; k < NR; ++k) {
        if (from_multipliers) {
            upper[k] = y[k] > 0.0;
            active[k] = y[k] != 0.0;
        } else {
            const double ax = pmpc_arow(k, x);
            upper[k] = (u[k] - ax) < y[k];
            active[k] = ((ax - l[k]) < -y[k]) || upper[k];
        }
    }
}

int pmpc_polish(const double *q, const double *l, const double *u, const double *x, const double *y,
                int from_multipliers, double *xo, double *yo, int *rounds)
{
    static char active[NR], upper[NR], vu[NR], vl[NR];
    static int act[NR];
    static double Pq[M], APq[NR], xk[M], nu[NR], yk[NR], Axk[NR];
    int k, round, na;
    pmpc_guess_active(l, u, x, y, from_multipliers, active, upper);
    pmpc_matvec(pmpc_Pinv, q, Pq, M, M);
    pmpc_matvec(pmpc_AP, q, APq, NR, M);
    for (round = 0; round < PMPC_ROUNDS; ++round) {
        double amax = 0.0, tol;
        int violated = 0, wrong = 0;
        ++*rounds;
        one_of_identical_rows(active, upper, l, u);
        for (na = 0, k = 0; k < NR; ++k)
            if (active[k])
                act[na++] = k;
        if (!na || !solve_on(l, u, act, active, upper, &na, Pq, APq, xk, nu))
            return 0;
        for (k = 0; k < NR; ++k) {
            Axk[k] = pmpc_arow(k, xk);
            amax = fmax(amax, fabs(Axk[k]));
        }
        tol = 1e-9 * fmax(1.0, amax);
        for (k = 0; k < NR; ++k) {
            vu[k] = Axk[k] - u[k] > tol;
            vl[k] = l[k] - Axk[k] > tol;
            violated |= vu[k] | vl[k];
        }
        memset(yk, 0, sizeof yk);
        for (k = 0; k < na; ++k) {
            yk[act[k]] = nu[k];
            if ((upper[act[k]] ? nu[k] : -nu[k]) < 0.0) {
                active[act[k]] = 0;   /* wrong-sign multiplier: drop the row */
                wrong = 1;
            }
        }
        if (!violated) {
            if (pmpc_kkt_ok(q, l, u, xk, yk)) {
                memcpy(xo, xk, sizeof xk);
                memcpy(yo, yk, sizeof yk);
                return 1;
            }
            if (!wrong)
                return 0;
        }
        for (k = 0; k < NR; ++k) {
            if (vu[k] || vl[k]) {
                active[k] = 1;
                upper[k] = vu[k] ? 1 : (vl[k] ? 0 : upper[k]);
            }
        }
    }
    return 0;
}
