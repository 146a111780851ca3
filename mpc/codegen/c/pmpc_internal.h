/* pmpc_internal.h - the controller's constants (pmpc_data.c, generated) and the pieces
 * shared by pmpc_dmc.c and pmpc_qp.c. Not part of the public interface. */
#ifndef PMPC_INTERNAL_H
#define PMPC_INTERNAL_H

#include "pmpc_config.h"   /* PMPC_P, PMPC_M, PMPC_L, PMPC_CONSTRAINED, ... (generated) */

/* free-response recursion (mpc/dmc.py, module docstring): c_1..c_{L+1} */
extern const double pmpc_c[PMPC_L + 1];
/* first row of K (eq 21) and the constants of the fused move */
extern const double pmpc_k0[PMPC_P];
extern const double pmpc_r[PMPC_P];
extern const double pmpc_s0, pmpc_s1;
extern const double pmpc_u0, pmpc_u_min, pmpc_u_max, pmpc_du_min, pmpc_du_max;

double pmpc_clip_move(double du, double u_prev);

#if PMPC_CONSTRAINED
extern const double pmpc_Gt2[PMPC_M * PMPC_P];   /* 2 G^T, row-major (m, p) */
extern const double pmpc_Pd[PMPC_M * PMPC_M];    /* P = 2 (G^T G + lam I) */
extern const double pmpc_Pinv[PMPC_M * PMPC_M];
extern const double pmpc_A[PMPC_NR * PMPC_M];    /* rows: voltage, slew, stroke */
extern const int pmpc_A_j0[PMPC_NR], pmpc_A_j1[PMPC_NR];   /* row r's nonzeros lie in [j0, j1) */
extern const double pmpc_Kt[PMPC_P * PMPC_M];    /* K' with K = -P^-1 2 G^T: eq 21's plan is K (f - w) */
extern const double pmpc_l0[PMPC_NR], pmpc_h0[PMPC_NR];
extern const int pmpc_stroke_step[PMPC_NSTROKE_ALLOC];
/* the dual active-set method's products (pmpc_dual.c, pmpc_polish.c) */
extern const double pmpc_AP[PMPC_NR * PMPC_M];   /* A P^-1 */
extern const double pmpc_S[PMPC_NR * PMPC_NR];   /* A P^-1 A^T */
extern const int pmpc_dup[PMPC_NDUP_ALLOC * 2];  /* pairs of identical rows of A */

double pmpc_dot(const double *a, const double *b, int n);
/* A_r x over row r's nonzeros (the same sum as over the whole row: the zeros add nothing) */
static inline double pmpc_arow(int r, const double *x)
{
    double s = 0.0;
    int j;
    for (j = pmpc_A_j0[r]; j < pmpc_A_j1[r]; ++j)
        s += pmpc_A[r * PMPC_M + j] * x[j];
    return s;
}
void pmpc_matvec(const double *A, const double *x, double *out, int rows, int cols);
/* QPProblem.is_optimal(x, y, KKT_TOL) for the QP (q, l, u) of this step */
int pmpc_kkt_ok(const double *q, const double *l, const double *u, const double *x, const double *y);
/* the active-set guess from the previous step's multipliers (y's signs) */
void pmpc_guess_active(const double *l, const double *u, const double *x, const double *y, int from_multipliers,
                       char *active, char *upper);
/* the polish: 1 and the exact (x, y) in xo, yo, or 0 (xo, yo untouched); adds the rounds
 * it ran (one equality-constrained solve each) to *rounds */
int pmpc_polish(const double *q, const double *l, const double *u, const double *x, const double *y,
                int from_multipliers, double *xo, double *yo, int *rounds);
/* in-place Cholesky (row-major n x n, lower): -1, or the first dependent row; its solve */
int pmpc_cholesky(double *S, int n);
void pmpc_chol_solve(const double *L, int n, double *b);
/* pmpc_dual.c: the dual active-set method hot-started from a guessed active set, at most
 * budget working-set steps (*steps: how many it took); one of PMPC_DUAL_*, the exact
 * (x, y) in xo, yo when SOLVED */
#define PMPC_DUAL_SOLVED 1
#define PMPC_DUAL_INFEASIBLE 2
#define PMPC_DUAL_LIMIT 3
#define PMPC_DUAL_FAILED 4
int pmpc_dual_solve(const double *q, const double *l, const double *u, const char *active, const char *upper,
                    int budget, double *xo, double *yo, int *steps);
void pmpc_qp_reset(void);
/* the first move of the chain's plan for free response f and setpoints w (mpc/qp/chain.py) */
double pmpc_qp_move(const double *f, const double *w, double u_prev, int *path, int *iterations);
#endif

#endif /* PMPC_INTERNAL_H */
