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
void pmpc_qp_reset(void);
/* the first move of the chain's plan for free response f and setpoints w (mpc/qp/chain.py) */
double pmpc_qp_move(const double *f, const double *w, double u_prev, int *path, int *iterations);
#endif

#endif /* PMPC_INTERNAL_H */
