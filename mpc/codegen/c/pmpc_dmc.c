/* pmpc_dmc.c - DMC of the paper (eqs 11-21): the recursive free response and the step.
 *
 * Mirrors mpc/dmc.py. The state is M_0..M_{L+1} (M_k(t) = sum_i c_{k+i} du(t-i), c = g in
 * the position form, c = h in the increment form of an integrating model), advanced per
 * sample by M_k <- M_{k+1} + c_{k+1} du; two buffers swap so no copy is made. */
#include <math.h>
#include <string.h>
#include "pmpc.h"
#include "pmpc_internal.h"

static double Mb[2][PMPC_L + 2];
static int live;
static double u_now, y_prev;
static double y_offset, slope;   /* pmpc_predict_output: DMC._y_offset, DMC._slope */
static int has_prev;
static int last_path, last_iter;
static long path_count[PMPC_PATH_LAST + 1];

double pmpc_clip_move(double du, double u_prev)
{   /* Constraints.clip_move: slew first, then the command range */
    double d = fmin(fmax(du, pmpc_du_min), pmpc_du_max);
    double u = fmin(fmax(u_prev + d, pmpc_u_min), pmpc_u_max);
    return u - u_prev;
}

int pmpc_reset(double u0)
{
    if (!isfinite(u0) || u0 < pmpc_u_min || u0 > pmpc_u_max)
        return PMPC_EBADARG;
    memset(Mb, 0, sizeof Mb);
    live = 0;
    u_now = u0;
    y_prev = 0.0;
    y_offset = 0.0;
    slope = 0.0;
    has_prev = 0;
    last_path = PMPC_PATH_NONE;
    last_iter = 0;
    memset(path_count, 0, sizeof path_count);
#if PMPC_CONSTRAINED
    pmpc_qp_reset();
#endif
    return PMPC_OK;
}

int pmpc_set_applied(double u)
{   /* DMC.set_applied: the last move ends at u; the state it entered corrected by c*delta */
    double delta, *M;
    int k;
    if (!isfinite(u) || u < pmpc_u_min || u > pmpc_u_max)
        return PMPC_EBADARG;
    delta = u - u_now;
    if (delta == 0.0)
        return PMPC_OK;
    if (has_prev) {   /* before the first step u is just the new initial command */
        M = Mb[live];
        for (k = 0; k <= PMPC_L; ++k)
            M[k] += pmpc_c[k] * delta;
        M[PMPC_L + 1] = M[PMPC_L];
    }
    u_now = u;
    return PMPC_OK;
}

int pmpc_init(void) { return pmpc_reset(pmpc_u0); }
double pmpc_u_prev(void) { return u_now; }
int pmpc_horizon(void) { return PMPC_P; }
int pmpc_last_path(void) { return last_path; }
int pmpc_last_iterations(void) { return last_iter; }
long pmpc_path_count(int path) { return path >= 0 && path <= PMPC_PATH_LAST ? path_count[path] : 0; }

/* a = dy - M_0 (increment form; 0 at the first step) or -M_0 (position form) */
static double slope_term(double y)
{
    const double M0 = Mb[live][0];
#if PMPC_INTEGRATING
    return has_prev ? y - y_prev - M0 : 0.0;
#else
    (void)y;
    return -M0;
#endif
}

static void commit(double y, double du)
{
    const double un = fmin(fmax(u_now + du, pmpc_u_min), pmpc_u_max);
    const double *old = Mb[live];
    double *nw = Mb[1 - live];
    int k;
    du = un - u_now;
    for (k = 0; k <= PMPC_L; ++k)
        nw[k] = old[k + 1] + pmpc_c[k] * du;
    nw[PMPC_L + 1] = nw[PMPC_L];
#if PMPC_INTEGRATING   /* the increment model's disturbance, held by pmpc_predict_output */
    slope = has_prev ? y - y_prev - old[0] : 0.0;
    y_offset = y;
#else
    y_offset = y - old[0];
#endif
    live = 1 - live;
    y_prev = y;
    has_prev = 1;
    u_now = un;
}

double pmpc_predict_output(void)
{   /* DMC.predict_output: y(t-1) + M_0 + a (increment form) or y(t-1) - M_0(t-1) + M_0(t) */
    if (!has_prev)
        return NAN;
#if PMPC_INTEGRATING
    return y_offset + Mb[live][0] + slope;
#else
    return y_offset + Mb[live][0];
#endif
}

#if !PMPC_CONSTRAINED
/* K[0] @ (w - f) without forming f: k0 @ f = s0 y + s1 a + r @ M_1..p (DMC._fused_move) */
static double closed_form_move(double y, double kw)
{
    const double *M1 = Mb[live] + 1;
    double kf = pmpc_s0 * y + pmpc_s1 * slope_term(y), u;
    int k;
    for (k = 0; k < PMPC_P; ++k)
        kf += pmpc_r[k] * M1[k];
    u = fmin(fmax(u_now + (kw - kf), pmpc_u_min), pmpc_u_max);
    last_path = PMPC_PATH_CLOSED_FORM;
    last_iter = 0;
    return u - u_now;
}
#else
/* f(t+1..t+p) from the recursive state (DMC._predict_free) */
static void free_response(double y, double *f)
{
    const double *M1 = Mb[live] + 1;
    const double a = slope_term(y);
    int k;
#if PMPC_INTEGRATING
    double s = 0.0;
    for (k = 0; k < PMPC_P; ++k) {
        s += M1[k];
        f[k] = s + ((k + 1.0) * a + y);
    }
#else
    for (k = 0; k < PMPC_P; ++k)
        f[k] = M1[k] + (y - Mb[live][0]);
    (void)a;
#endif
}

static double constrained_move(double y, const double *w)
{
    double f[PMPC_P];
    double d;
    free_response(y, f);
    d = pmpc_qp_move(f, w, u_now, &last_path, &last_iter);
    if (!isfinite(d))
        d = 0.0;   /* cannot happen after the chain; the last guard, as in Python */
    return pmpc_clip_move(d, u_now);
}
#endif

static int finish(double y, double du, double *u)
{
    if (!isfinite(du))
        return PMPC_EBADARG;   /* setpoint or measurement too large; state unchanged */
    commit(y, du);
    ++path_count[last_path];
    *u = u_now;
    return PMPC_OK;
}

int pmpc_step(double y, double w, double *u)
{
    if (!isfinite(y) || !isfinite(w) || u == 0)
        return PMPC_EBADARG;
#if PMPC_CONSTRAINED
    {
        double wv[PMPC_P];
        int k;
        for (k = 0; k < PMPC_P; ++k)
            wv[k] = w;
        return finish(y, constrained_move(y, wv), u);
    }
#else
    return finish(y, closed_form_move(y, pmpc_s0 * w), u);
#endif
}

double pmpc_step_value(double y, double w)
{
    double u;
    return pmpc_step(y, w, &u) == PMPC_OK ? u : NAN;
}

int pmpc_step_preview(double y, const double *w, double *u)
{
    int k;
    if (!isfinite(y) || w == 0 || u == 0)
        return PMPC_EBADARG;
    for (k = 0; k < PMPC_P; ++k)
        if (!isfinite(w[k]))
            return PMPC_EBADARG;
#if PMPC_CONSTRAINED
    return finish(y, constrained_move(y, w), u);
#else
    {
        double kw = 0.0;
        for (k = 0; k < PMPC_P; ++k)
            kw += pmpc_k0[k] * w[k];
        return finish(y, closed_form_move(y, kw), u);
    }
#endif
}
