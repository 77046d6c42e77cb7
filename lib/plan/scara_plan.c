/* scara_plan.c: see scara_plan.h. */
#define _POSIX_C_SOURCE 200809L
#include "scara_plan.h"

#include "scara_dyn.h"

#include <math.h>
#include <nlopt.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define MAX_P 21u    /* highest B-spline degree (thesis degree up to 20) */
#define ORDERS 4u    /* gamma and three derivatives */
#define AUTO_DEGREE 5u
#define BINDING 0.99 /* a limit "binds" where |value| >= 99 % of it */

/* ---- B-splines ------------------------------------------------------------------------- */

static unsigned find_span(unsigned n_coef, unsigned p, const double *knots, double s)
{
    if (s >= knots[n_coef])
    {
        return n_coef - 1;
    }
    if (s <= knots[p])
    {
        return p;
    }
    unsigned lo = p, hi = n_coef;
    while (hi - lo > 1)
    {
        unsigned mid = (lo + hi) / 2;
        if (s < knots[mid])
        {
            hi = mid;
        }
        else
        {
            lo = mid;
        }
    }
    return lo;
}

/* Non-zero basis functions N_{span-p..span} and their first three derivatives at s
 * (The NURBS Book, algorithm A2.3). ders[k][j] = d^k N_{span-p+j} / ds^k. */
static void basis_ders(unsigned span, unsigned p, const double *knots, double s,
                       double ders[ORDERS][MAX_P + 1])
{
    double ndu[MAX_P + 1][MAX_P + 1], left[MAX_P + 1], right[MAX_P + 1], a[2][MAX_P + 1];
    ndu[0][0] = 1.0;
    for (unsigned j = 1; j <= p; ++j)
    {
        left[j] = s - knots[span + 1 - j];
        right[j] = knots[span + j] - s;
        double saved = 0.0;
        for (unsigned r = 0; r < j; ++r)
        {
            ndu[j][r] = right[r + 1] + left[j - r];
            double temp = ndu[r][j - 1] / ndu[j][r];
            ndu[r][j] = saved + right[r + 1] * temp;
            saved = left[j - r] * temp;
        }
        ndu[j][j] = saved;
    }
    for (unsigned j = 0; j <= p; ++j)
    {
        ders[0][j] = ndu[j][p];
    }
    for (unsigned k = 1; k < ORDERS; ++k)
    {
        for (unsigned j = 0; j <= p; ++j)
        {
            ders[k][j] = 0.0;
        }
    }
    for (int r = 0; r <= (int)p; ++r)
    {
        int s1 = 0, s2 = 1;
        a[0][0] = 1.0;
        for (int k = 1; k < (int)ORDERS && k <= (int)p; ++k)
        {
            double d = 0.0;
            int rk = r - k, pk = (int)p - k;
            if (r >= k)
            {
                a[s2][0] = a[s1][0] / ndu[pk + 1][rk];
                d = a[s2][0] * ndu[rk][pk];
            }
            int j1 = rk >= -1 ? 1 : -rk;
            int j2 = r - 1 <= pk ? k - 1 : (int)p - r;
            for (int j = j1; j <= j2; ++j)
            {
                a[s2][j] = (a[s1][j] - a[s1][j - 1]) / ndu[pk + 1][rk + j];
                d += a[s2][j] * ndu[rk + j][pk];
            }
            if (r <= pk)
            {
                a[s2][k] = -a[s1][k - 1] / ndu[pk + 1][r];
                d += a[s2][k] * ndu[r][pk];
            }
            ders[k][r] = d;
            int t = s1;
            s1 = s2;
            s2 = t;
        }
    }
    double f = (double)p;
    for (unsigned k = 1; k < ORDERS; ++k)
    {
        for (unsigned j = 0; j <= p; ++j)
        {
            ders[k][j] *= f;
        }
        f *= (double)(p - k);
    }
}

static void phase_x(double gamma_f, const double p[4], double w, double w1, double w2, double x[4],
                    double d[4][3]);
static void p7(double xi, double out[4]);

/* w, w', w'' of a phase profile at xi. */
static void profile_w(const scara_profile_t *prof, double xi, double w[3])
{
    double ders[ORDERS][MAX_P + 1];
    unsigned span = find_span(prof->n_coef, prof->degree, prof->knots, xi);
    basis_ders(span, prof->degree, prof->knots, xi, ders);
    for (unsigned k = 0; k < 3; ++k)
    {
        double acc = 0.0;
        for (unsigned j = 0; j <= prof->degree; ++j)
        {
            acc += ders[k][j] * prof->coef[span - prof->degree + j];
        }
        w[k] = acc;
    }
}

/* w alone at xi (The NURBS Book, A2.2: the basis values without derivatives). */
static double profile_w0(const scara_profile_t *prof, double xi)
{
    const unsigned p = prof->degree;
    const unsigned span = find_span(prof->n_coef, p, prof->knots, xi);
    double n[MAX_P + 1], left[MAX_P + 1], right[MAX_P + 1];
    n[0] = 1.0;
    for (unsigned j = 1; j <= p; ++j)
    {
        left[j] = xi - prof->knots[span + 1 - j];
        right[j] = prof->knots[span + j] - xi;
        double saved = 0.0;
        for (unsigned r = 0; r < j; ++r)
        {
            double temp = n[r] / (right[r + 1] + left[j - r]);
            n[r] = saved + right[r + 1] * temp;
            saved = left[j - r] * temp;
        }
        n[j] = saved;
    }
    double w = 0.0;
    for (unsigned j = 0; j <= p; ++j)
    {
        w += n[j] * prof->coef[span - p + j];
    }
    return w;
}

/* Time to go from xi = a to xi = b (within one table step of phase_times, at most an eighth
 * of a knot interval): 3-point Gauss-Legendre of 1 / w, whose error there is far below
 * rounding of t for the smooth w between knots. */
static double phase_time(const scara_profile_t *prof, double a, double b)
{
    static const double node = 0.7745966692414834, w_out = 5.0 / 9.0, w_mid = 8.0 / 9.0;
    const double mid = 0.5 * (a + b), half = 0.5 * (b - a);
    return half * (w_mid / profile_w0(prof, mid) +
                   w_out * (1.0 / profile_w0(prof, mid - half * node) + 1.0 / profile_w0(prof, mid + half * node)));
}

/* Times of a phase profile at SCARA_PLAN_SUB points per knot interval, and its tf. */
static void phase_times(scara_profile_t *prof)
{
    const unsigned p = prof->degree;
    unsigned k = 0;
    prof->xi_sub[0] = 0.0;
    prof->t_sub[0] = 0.0;
    for (unsigned i = p; i < prof->n_coef; ++i)
    {
        const double a = prof->knots[i], b = prof->knots[i + 1];
        if (!(b > a))
        {
            continue;
        }
        for (unsigned j = 1; j <= SCARA_PLAN_SUB; ++j, ++k)
        {
            double x1 = j == SCARA_PLAN_SUB ? b : a + (b - a) * j / SCARA_PLAN_SUB;
            prof->xi_sub[k + 1] = x1;
            prof->t_sub[k + 1] = prof->t_sub[k] + phase_time(prof, prof->xi_sub[k], x1);
        }
    }
    prof->n_sub = k;
    prof->tf = prof->t_sub[k];
}

/* xi at time t: bracket in the sub-table, then Newton on the time from the bracket start
 * (dt/dxi = 1 / w); the sub-intervals are short, so two or three steps reach rounding. */
static double phase_xi(const scara_profile_t *prof, double t)
{
    unsigned lo = 0, hi = prof->n_sub;
    while (hi - lo > 1)
    {
        unsigned mid = (lo + hi) / 2;
        if (t < prof->t_sub[mid])
        {
            hi = mid;
        }
        else
        {
            lo = mid;
        }
    }
    const double a = prof->xi_sub[lo], b = prof->xi_sub[lo + 1], dt = t - prof->t_sub[lo];
    const double span = prof->t_sub[lo + 1] - prof->t_sub[lo];
    double xi = span > 0.0 ? a + (b - a) * dt / span : a;
    for (int it = 0; it < 20; ++it)
    {
        double next = fmin(fmax(xi - (phase_time(prof, a, xi) - dt) * profile_w0(prof, xi), a), b);
        if (fabs(next - xi) <= 1e-15)
        {
            return next;
        }
        xi = next;
    }
    return xi;
}

static void phase_eval(const scara_profile_t *prof, double t, double x[4])
{
    double pv[4], w[3], xi = phase_xi(prof, t);
    p7(xi, pv);
    profile_w(prof, xi, w);
    phase_x(prof->gamma_f, pv, w[0], w[1], w[2], x, NULL);
}

void scara_profile_eval(const scara_profile_t *profile, double t, double x[4])
{
    const double tf = profile->tf;
    if (t <= 0.0 || t >= tf)
    {
        x[0] = t <= 0.0 ? 0.0 : profile->gamma_f;
        x[1] = x[2] = x[3] = 0.0;
        return;
    }
    if (profile->phase)
    {
        phase_eval(profile, t, x);
        return;
    }
    double s = t / tf, ders[ORDERS][MAX_P + 1];
    unsigned span = find_span(profile->n_coef, profile->degree, profile->knots, s);
    basis_ders(span, profile->degree, profile->knots, s, ders);
    double scale = 1.0;
    for (unsigned k = 0; k < ORDERS; ++k)
    {
        double acc = 0.0;
        for (unsigned j = 0; j <= profile->degree; ++j)
        {
            acc += ders[k][j] * profile->coef[span - profile->degree + j];
        }
        x[k] = acc * scale;
        scale /= tf;
    }
}

/* ---- limits ---------------------------------------------------------------------------- */

const char *scara_limit_str(scara_limit_kind_t kind)
{
    static const char *const names[SCARA_LIM_COUNT] = {"U", "I", "dI", "qd", "qdd", "qddd", "q", "I_rms"};
    return (unsigned)kind < SCARA_LIM_COUNT ? names[kind] : "?";
}

/* The value a limit applies to, centred so that the limit reads |v| <= bound. */
static double limit_value(const scara_sample_t *smp, scara_limit_kind_t kind, unsigned j, double centre)
{
    switch (kind)
    {
    case SCARA_LIM_U:
        return smp->u[j];
    case SCARA_LIM_I:
        return smp->i[j];
    case SCARA_LIM_DI:
        return smp->di[j];
    case SCARA_LIM_QD:
        return smp->qd[j];
    case SCARA_LIM_QDD:
        return smp->qdd[j];
    case SCARA_LIM_QDDD:
        return smp->qddd[j];
    case SCARA_LIM_Q:
        return smp->q[j] - centre;
    case SCARA_LIM_I_RMS:
    case SCARA_LIM_COUNT:
        break;
    }
    return 0.0;
}

static const scara_real_t *limit_grad(const scara_sample_grad_t *g, scara_limit_kind_t kind, unsigned j)
{
    switch (kind)
    {
    case SCARA_LIM_U:
        return g->u[j];
    case SCARA_LIM_I:
        return g->i[j];
    case SCARA_LIM_DI:
        return g->di[j];
    case SCARA_LIM_QD:
        return g->qd[j];
    case SCARA_LIM_QDD:
        return g->qdd[j];
    case SCARA_LIM_QDDD:
        return g->qddd[j];
    case SCARA_LIM_Q:
        return g->q[j];
    case SCARA_LIM_I_RMS:
    case SCARA_LIM_COUNT:
        break;
    }
    return g->u[j];
}

/* bound and centre of each limit (bound = SCARA_NO_LIMIT when not enforced) */
typedef struct
{
    double bound[SCARA_LIM_COUNT][SCARA_MAX_JOINTS];
    double centre[SCARA_MAX_JOINTS];
} limits_t;

static void problem_limits(const scara_plan_problem_t *pr, limits_t *lim)
{
    const scara_limits_t *l = &pr->limits;
    for (unsigned j = 0; j < SCARA_MAX_JOINTS; ++j)
    {
        /* the headroom is left to the drive's feedback loop */
        lim->bound[SCARA_LIM_U][j] = l->u_max[j] * (1.0 - pr->settings.u_headroom);
        lim->bound[SCARA_LIM_I][j] = l->i_max[j] * (1.0 - pr->settings.i_headroom);
        lim->bound[SCARA_LIM_DI][j] = l->di_max[j];
        lim->bound[SCARA_LIM_QD][j] = l->qd_max[j];
        lim->bound[SCARA_LIM_QDD][j] = l->qdd_max[j];
        lim->bound[SCARA_LIM_QDDD][j] = l->qddd_max[j];
        lim->bound[SCARA_LIM_I_RMS][j] = l->i_rms_max[j];
        double lo = l->q_min[j], hi = l->q_max[j];
        if (isfinite(lo) && isfinite(hi))
        {
            lim->centre[j] = 0.5 * (lo + hi);
            lim->bound[SCARA_LIM_Q][j] = 0.5 * (hi - lo);
        }
        else if (isfinite(hi) || isfinite(lo))
        {
            /* one-sided: |q - c| <= b with c far on the open side (b = 1e6 rad or m) */
            lim->bound[SCARA_LIM_Q][j] = 1e6;
            lim->centre[j] = isfinite(hi) ? hi - 1e6 : lo + 1e6;
        }
        else
        {
            lim->bound[SCARA_LIM_Q][j] = SCARA_NO_LIMIT;
            lim->centre[j] = 0.0;
        }
    }
}

/* ---- the problem ----------------------------------------------------------------------- */

typedef struct
{
    scara_limit_kind_t kind;
    unsigned joint;
} group_t; /* |v| <= bound for one limit of one joint */

#define MAX_GROUPS (SCARA_LIM_COUNT * SCARA_MAX_JOINTS)

typedef struct
{
    const scara_plan_problem_t *pr;
    const scara_plan_settings_t *opts;
    scara_plan_result_t *res;
    scara_jpath_t jpath;
    limits_t lim;
    double tighten[SCARA_LIM_COUNT][SCARA_MAX_JOINTS]; /* effective bound = bound * tighten */
    /* basis */
    unsigned p, n_coef, n_free;
    unsigned lo; /* coefficients fixed at the start: 1 (auto) or min_power (thesis) */
    unsigned hi; /* coefficients fixed at the end: 0 (auto) or 4 (thesis) */
    int phase;   /* auto: xi_dot = w(xi) / (z t_scale), gamma = gamma_f P7(xi); thesis: gamma(t / tf) */
    double (*pv)[4]; /* phase: P7 and its three derivatives at every grid point */
    double knots[SCARA_PLAN_MAX_KNOTS];
    double coef[SCARA_PLAN_MAX_COEF]; /* current coefficients in units of gamma_f */
    double gamma_f, t_scale;
    /* grid: points s_m = m / grid, m = 0..grid, and their basis */
    unsigned grid, n_pts;
    unsigned *span;
    double *ders; /* n_pts x ORDERS x (p + 1) */
    double *weight; /* trapezoid weights for the RMS integral, sum 1 */
    /* constraint layout */
    unsigned n_groups, block, n_blocks, n_rms, n_mono, n_con;
    group_t groups[MAX_GROUPS];
    unsigned rms_joint[SCARA_MAX_JOINTS];
    /* per-point results of the last evaluation */
    scara_sample_t *smp;
    scara_sample_grad_t *grad;
    double (*xs)[4];
    scara_status_t eval_status;
    double eval_fail_gamma;
    double *x_cached;
    int cache_valid;
    unsigned evals;
    unsigned round;
    /* the iterate with the smallest tf * (1 + violation) seen in this round: SLSQP's own best
     * is only what met the constraints to its tolerance */
    double *cand;
    double cand_score;
    /* screening: the (group, block) pairs given to SLSQP, those within reach of their limit at
     * the start of a solve; all of them when select_all is set */
    unsigned *sel, n_sel, n_pairs;
    unsigned char *mask; /* pairs selected so far in this solve round (they stay selected) */
    int select_all;
} problem_t;

#define SELECT_FRACTION 0.3 /* a block enters a solve when its value reaches 30 % of the limit */

/* Decision vector: free coefficients (in units of gamma_f), then z = tf / t_scale. */
static void set_coef(problem_t *pb, const double *x)
{
    for (unsigned i = 0; i < pb->n_free; ++i)
    {
        pb->coef[pb->lo + i] = x[i];
    }
}

/* The 7th-order smoothstep P7 and its derivatives: P7' = P7'' = P7''' = 0 at both ends, which
 * is what makes gamma_d, gamma_dd, gamma_ddd vanish at rest whatever w is. */
static void p7(double xi, double out[4])
{
    double x2 = xi * xi, x3 = x2 * xi;
    out[0] = x2 * x2 * (35.0 - 84.0 * xi + 70.0 * x2 - 20.0 * x3);
    out[1] = 140.0 * x3 * (1.0 - xi) * (1.0 - xi) * (1.0 - xi);
    out[2] = 420.0 * x2 - 1680.0 * x3 + 2100.0 * x2 * x2 - 840.0 * x2 * x3;
    out[3] = 840.0 * xi - 5040.0 * x2 + 8400.0 * x3 - 4200.0 * x2 * x2;
}

/* Phase form: (gamma, gamma_d, gamma_dd, gamma_ddd) from P7 at xi and xi_dot = w, with w' and
 * w'' its xi-derivatives; d[k][i] = d x_k / d(w, w', w'')_i. */
static void phase_x(double gamma_f, const double p[4], double w, double w1, double w2, double x[4],
                    double d[4][3])
{
    x[0] = gamma_f * p[0];
    x[1] = gamma_f * p[1] * w;
    x[2] = gamma_f * (p[2] * w * w + p[1] * w * w1);
    x[3] = gamma_f * (p[3] * w * w * w + 3.0 * p[2] * w * w * w1 + p[1] * (w * w * w2 + w * w1 * w1));
    if (d != NULL)
    {
        d[0][0] = d[0][1] = d[0][2] = 0.0;
        d[1][0] = gamma_f * p[1];
        d[1][1] = d[1][2] = 0.0;
        d[2][0] = gamma_f * (2.0 * p[2] * w + p[1] * w1);
        d[2][1] = gamma_f * p[1] * w;
        d[2][2] = 0.0;
        d[3][0] = gamma_f * (3.0 * p[3] * w * w + 6.0 * p[2] * w * w1 + p[1] * (2.0 * w * w2 + w1 * w1));
        d[3][1] = gamma_f * (3.0 * p[2] * w * w + 2.0 * p[1] * w * w1);
        d[3][2] = gamma_f * p[1] * w * w;
    }
}

/* w, w', w'' of the current coefficients at grid point m (phase form, before the time scale). */
static void phase_w(const problem_t *pb, unsigned m, double w[3])
{
    const double *d = &pb->ders[(size_t)m * ORDERS * (pb->p + 1)];
    unsigned first = pb->span[m] - pb->p;
    for (unsigned k = 0; k < 3; ++k)
    {
        double acc = 0.0;
        for (unsigned j = 0; j <= pb->p; ++j)
        {
            acc += d[k * (pb->p + 1) + j] * pb->coef[first + j];
        }
        w[k] = acc;
    }
}

/* Motion at grid point m for decision x: fills out = (gamma, gamma_d, gamma_dd, gamma_ddd). In
 * both forms the time scale tf = z t_scale divides the k-th derivative by tf^k. */
static void point_x(const problem_t *pb, unsigned m, double tf, double out[4])
{
    if (pb->phase)
    {
        double w[3];
        phase_w(pb, m, w);
        phase_x(pb->gamma_f, pb->pv[m], w[0], w[1], w[2], out, NULL);
        out[1] /= tf;
        out[2] /= tf * tf;
        out[3] /= tf * tf * tf;
        return;
    }
    const double *d = &pb->ders[(size_t)m * ORDERS * (pb->p + 1)];
    unsigned first = pb->span[m] - pb->p;
    double scale = pb->gamma_f;
    for (unsigned k = 0; k < ORDERS; ++k)
    {
        double acc = 0.0;
        for (unsigned j = 0; j <= pb->p; ++j)
        {
            acc += d[k * (pb->p + 1) + j] * pb->coef[first + j];
        }
        out[k] = acc * scale;
        scale /= tf;
    }
}

/* Evaluate every grid point at x (values and, if want_grad, partials). */
static void evaluate(problem_t *pb, const double *x, int want_grad)
{
    const unsigned nx = pb->n_free + 1;
    if (pb->cache_valid >= (want_grad ? 2 : 1) && memcmp(pb->x_cached, x, sizeof(double) * nx) == 0)
    {
        return;
    }
    set_coef(pb, x);
    double tf = x[pb->n_free] * pb->t_scale;
    pb->eval_status = SCARA_OK;
    for (unsigned m = 0; m < pb->n_pts; ++m)
    {
        point_x(pb, m, tf, pb->xs[m]);
        scara_real_t xr[4] = {pb->xs[m][0], pb->xs[m][1], pb->xs[m][2], pb->xs[m][3]};
        /* gamma may leave [0, gamma_f] by rounding at the ends or during a step */
        xr[0] = xr[0] < 0 ? 0 : (xr[0] > pb->gamma_f ? pb->gamma_f : xr[0]);
        scara_status_t st = scara_eval_sample(&pb->jpath, pb->pr->motors, xr, &pb->smp[m],
                                              want_grad ? &pb->grad[m] : NULL);
        if (st != SCARA_OK && pb->eval_status == SCARA_OK)
        {
            pb->eval_status = st;
            pb->eval_fail_gamma = xr[0];
        }
    }
    memcpy(pb->x_cached, x, sizeof(double) * nx);
    pb->cache_valid = want_grad ? 2 : 1;
}

/* d(quantity)/dx from its partials g[4] w.r.t. (gamma, gamma_d, gamma_dd, gamma_ddd) at grid
 * point m, added to out (length n_free + 1) times w. */
static void chain(const problem_t *pb, unsigned m, const scara_real_t g[4], double w, double *out)
{
    const unsigned n_free = pb->n_free;
    const double z = pb->x_cached[n_free], tf = z * pb->t_scale;
    const double *d = &pb->ders[(size_t)m * ORDERS * (pb->p + 1)];
    unsigned first = pb->span[m] - pb->p;
    double dxw[4][3] = {{0}};
    if (pb->phase)
    {
        double ww[3], xx[4];
        phase_w(pb, m, ww);
        phase_x(pb->gamma_f, pb->pv[m], ww[0], ww[1], ww[2], xx, dxw);
    }
    for (unsigned j = 0; j <= pb->p; ++j)
    {
        unsigned c = first + j;
        if (c < pb->lo || c >= pb->lo + n_free)
        {
            continue;
        }
        if (pb->phase)
        {
            double acc = 0.0, scale = 1.0;
            for (unsigned k = 0; k < ORDERS; ++k)
            {
                double dk = 0.0;
                for (unsigned i = 0; i < 3; ++i)
                {
                    dk += dxw[k][i] * d[i * (pb->p + 1) + j];
                }
                acc += g[k] * dk * scale;
                scale /= tf;
            }
            out[c - pb->lo] += w * acc;
            continue;
        }
        double scale = pb->gamma_f, acc = 0.0;
        for (unsigned k = 0; k < ORDERS; ++k)
        {
            acc += g[k] * d[k * (pb->p + 1) + j] * scale;
            scale /= tf;
        }
        out[c - pb->lo] += w * acc;
    }
    /* d x_k / dz = -k x_k / z */
    double dz = 0.0;
    for (unsigned k = 1; k < ORDERS; ++k)
    {
        dz -= g[k] * (double)k * pb->xs[m][k] / z;
    }
    out[n_free] += w * dz;
}

static double motion_time(problem_t *pb, const double *x);

static double bound_of(const problem_t *pb, scara_limit_kind_t kind, unsigned j)
{
    return pb->lim.bound[kind][j] * pb->tighten[kind][j];
}

/* c(x) <= 0: per group and block the largest |v| / bound - 1, then RMS, then (time form)
 * gamma_d >= 0. */
static void constraints(unsigned m_con, double *result, unsigned n, const double *x, double *grad, void *data)
{
    problem_t *pb = data;
    evaluate(pb, x, grad != NULL);
    if (grad != NULL)
    {
        memset(grad, 0, sizeof(double) * m_con * n);
    }
    unsigned c = 0;
    double worst = -INFINITY;
    const unsigned n_use = pb->select_all ? pb->n_pairs : pb->n_sel;
    for (unsigned q = 0; q < n_use; ++q, ++c)
    {
        const unsigned pair = pb->select_all ? q : pb->sel[q];
        const unsigned gi = pair / pb->n_blocks, b = pair % pb->n_blocks;
        const group_t *g = &pb->groups[gi];
        const double inv = 1.0 / bound_of(pb, g->kind, g->joint);
        {
            unsigned m0 = b * pb->block, m1 = m0 + pb->block < pb->n_pts ? m0 + pb->block : pb->n_pts;
            unsigned arg = m0;
            double best = -INFINITY;
            for (unsigned m = m0; m < m1; ++m)
            {
                double v = fabs(limit_value(&pb->smp[m], g->kind, g->joint, pb->lim.centre[g->joint])) * inv;
                if (v > best)
                {
                    best = v;
                    arg = m;
                }
            }
            result[c] = best - 1.0;
            worst = best - 1.0 > worst ? best - 1.0 : worst;
            if (grad != NULL)
            {
                /* |v| is smooth where it matters: a block near its limit is far from v = 0 */
                double sign = limit_value(&pb->smp[arg], g->kind, g->joint, pb->lim.centre[g->joint]) < 0 ? -1.0 : 1.0;
                chain(pb, arg, limit_grad(&pb->grad[arg], g->kind, g->joint), sign * inv, &grad[(size_t)c * n]);
            }
        }
    }
    for (unsigned r = 0; r < pb->n_rms; ++r, ++c)
    {
        /* mean of I^2 over time: A / B with A = int I^2 / w dxi, B = int 1 / w dxi (phase form;
         * w = 1 in the time form, where the grid is uniform in time) */
        unsigned j = pb->rms_joint[r];
        double b = bound_of(pb, SCARA_LIM_I_RMS, j), inv = 1.0 / (b * b), acc = 0.0, bsum = 0.0;
        for (unsigned m = 0; m < pb->n_pts; ++m)
        {
            double i = pb->smp[m].i[j], w[3] = {1.0, 0.0, 0.0};
            if (pb->phase)
            {
                phase_w(pb, m, w);
            }
            acc += pb->weight[m] * i * i / w[0];
            bsum += pb->weight[m] / w[0];
        }
        result[c] = acc / bsum * inv - 1.0;
        if (grad != NULL)
        {
            double *gr = &grad[(size_t)c * n];
            for (unsigned m = 0; m < pb->n_pts; ++m)
            {
                double i = pb->smp[m].i[j], w[3] = {1.0, 0.0, 0.0};
                if (pb->phase)
                {
                    phase_w(pb, m, w);
                }
                chain(pb, m, pb->grad[m].i[j], 2.0 * pb->weight[m] * i / w[0] / bsum * inv, gr);
                if (pb->phase)
                {
                    /* through 1/w in A and B: d(A/B) = (dA - (A/B) dB) / B, dw/dc = N */
                    const double *d = &pb->ders[(size_t)m * ORDERS * (pb->p + 1)];
                    unsigned first = pb->span[m] - pb->p;
                    double coeff = -pb->weight[m] / (w[0] * w[0]) * (i * i - acc / bsum) / bsum * inv;
                    for (unsigned jj = 0; jj <= pb->p; ++jj)
                    {
                        unsigned ci = first + jj;
                        if (ci >= pb->lo && ci < pb->lo + pb->n_free)
                        {
                            gr[ci - pb->lo] += coeff * d[jj];
                        }
                    }
                }
            }
        }
    }
    if (!pb->phase)
    {
        /* thesis: gamma_d >= 0 on the grid (in the phase form gamma_d = gamma_f P7' w > 0 by the
         * bounds on w) */
        /* gamma_d >= 0 on the grid, per block: max of -gamma'(s) / gamma_f <= 0 */
        for (unsigned b = 0; b < pb->n_blocks; ++b, ++c)
        {
            unsigned m0 = b * pb->block, m1 = m0 + pb->block < pb->n_pts ? m0 + pb->block : pb->n_pts;
            unsigned arg = m0;
            double best = -INFINITY;
            for (unsigned m = m0; m < m1; ++m)
            {
                double v = -pb->xs[m][1] * x[pb->n_free] * pb->t_scale / pb->gamma_f;
                if (v > best)
                {
                    best = v;
                    arg = m;
                }
            }
            result[c] = best;
            if (grad != NULL)
            {
                const double *d = &pb->ders[(size_t)arg * ORDERS * (pb->p + 1)];
                unsigned first = pb->span[arg] - pb->p;
                for (unsigned j = 0; j <= pb->p; ++j)
                {
                    unsigned ci = first + j;
                    if (ci >= pb->lo && ci < pb->lo + pb->n_free)
                    {
                        grad[(size_t)c * n + (ci - pb->lo)] -= d[(pb->p + 1) + j];
                    }
                }
            }
        }
    }
    (void)m_con;
    if (pb->eval_status != SCARA_OK)
    {
        /* a step left the reachable path: make every constraint violated */
        for (unsigned k = 0; k < c; ++k)
        {
            result[k] = fmax(result[k], 1.0);
        }
    }
    if (grad != NULL && pb->cand != NULL && pb->eval_status == SCARA_OK)
    {
        double score = motion_time(pb, x) * (1.0 + (worst > 0.0 ? worst : 0.0));
        if (worst < 0.05 && score < pb->cand_score)
        {
            pb->cand_score = score;
            memcpy(pb->cand, x, sizeof(double) * n);
        }
    }
    if (pb->opts->progress != NULL && grad != NULL)
    {
        scara_plan_progress_t pr = {pb->evals, pb->round, motion_time(pb, x) * pb->t_scale, worst};
        pb->opts->progress(pb->opts->progress_ctx, &pr);
    }
}

/* Phase form: B = integral of dxi / w over [0, 1] on the grid (trapezoid), so tf = z t_scale B,
 * and, if grad is not NULL, dB / dx for the free coefficients. */
static double phase_b(problem_t *pb, const double *x, double *grad)
{
    set_coef(pb, x);
    double b = 0.0;
    for (unsigned m = 0; m < pb->n_pts; ++m)
    {
        double w[3];
        phase_w(pb, m, w);
        b += pb->weight[m] / w[0];
        if (grad != NULL)
        {
            const double *d = &pb->ders[(size_t)m * ORDERS * (pb->p + 1)];
            unsigned first = pb->span[m] - pb->p;
            for (unsigned j = 0; j <= pb->p; ++j)
            {
                unsigned c = first + j;
                if (c >= pb->lo && c < pb->lo + pb->n_free)
                {
                    grad[c - pb->lo] -= pb->weight[m] * d[j] / (w[0] * w[0]);
                }
            }
        }
    }
    return b;
}

/* tf in units of t_scale. */
static double motion_time(problem_t *pb, const double *x)
{
    return pb->phase ? x[pb->n_free] * phase_b(pb, x, NULL) : x[pb->n_free];
}

static double objective(unsigned n, const double *x, double *grad, void *data)
{
    problem_t *pb = data;
    pb->evals++;
    if (grad != NULL)
    {
        memset(grad, 0, sizeof(double) * n);
    }
    if (!pb->phase)
    {
        if (grad != NULL)
        {
            grad[n - 1] = 1.0;
        }
        return x[n - 1];
    }
    double b = phase_b(pb, x, grad);
    if (grad != NULL)
    {
        for (unsigned i = 0; i + 1 < n; ++i)
        {
            grad[i] *= x[n - 1];
        }
        grad[n - 1] = b;
    }
    return x[n - 1] * b;
}

/* Largest violation on the optimisation grid (values only): max over groups, RMS. */
static double grid_violation(problem_t *pb, const double *x)
{
    double *res = malloc(sizeof(double) * pb->n_con);
    if (res == NULL)
    {
        return INFINITY;
    }
    pb->cache_valid = 0;
    pb->select_all = 1;
    constraints(pb->n_con, res, pb->n_free + 1, x, NULL, pb);
    pb->select_all = 0;
    double worst = -INFINITY;
    for (unsigned k = 0; k < pb->n_con; ++k)
    {
        worst = res[k] > worst ? res[k] : worst;
    }
    free(res);
    return worst;
}

/* Add to the selection the blocks whose value at x reaches SELECT_FRACTION of the limit. */
static void mark_blocks(problem_t *pb, const double *x)
{
    evaluate(pb, x, 0);
    for (unsigned pair = 0; pair < pb->n_pairs; ++pair)
    {
        const unsigned gi = pair / pb->n_blocks, b = pair % pb->n_blocks;
        const group_t *g = &pb->groups[gi];
        const double inv = 1.0 / bound_of(pb, g->kind, g->joint);
        unsigned m0 = b * pb->block, m1 = m0 + pb->block < pb->n_pts ? m0 + pb->block : pb->n_pts;
        double best = -INFINITY;
        for (unsigned m = m0; m < m1; ++m)
        {
            best = fmax(best, fabs(limit_value(&pb->smp[m], g->kind, g->joint, pb->lim.centre[g->joint])) * inv);
        }
        if (best >= SELECT_FRACTION)
        {
            pb->mask[pair] = 1;
        }
    }
}

/* The blocks for the next solve: those marked at x or before in this round. Returns the
 * constraint count SLSQP will see. */
static unsigned select_blocks(problem_t *pb, const double *x)
{
    mark_blocks(pb, x);
    pb->n_sel = 0;
    for (unsigned pair = 0; pair < pb->n_pairs; ++pair)
    {
        if (pb->mask[pair])
        {
            pb->sel[pb->n_sel++] = pair;
        }
    }
    return pb->n_sel + pb->n_rms + (pb->phase ? 0 : pb->n_blocks);
}

/* ---- set-up ---------------------------------------------------------------------------- */

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

void scara_plan_settings_default(scara_plan_settings_t *opts)
{
    memset(opts, 0, sizeof *opts);
    opts->method = SCARA_METHOD_AUTO;
    opts->grid = 5000;
    opts->table_dt = 0.001;
    opts->degree = 10;
    opts->min_power = 5;
    opts->control_points = 60;
    opts->dense_factor = 10;
    opts->tolerance = 1e-3;
    opts->max_eval = 400;
    opts->max_rounds = 6;
    opts->adapt_rounds = 1;
    opts->u_headroom = SCARA_PLAN_U_HEADROOM;
    opts->i_headroom = SCARA_PLAN_I_HEADROOM;
    opts->table_version = 2;
    opts->loop_bandwidth_hz = SCARA_PLAN_LOOP_BANDWIDTH_HZ;
    opts->loop_phase_margin_deg = SCARA_PLAN_LOOP_PHASE_MARGIN_DEG;
}

static void fail(scara_plan_result_t *res, scara_status_t st, double gamma, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));

static void fail(scara_plan_result_t *res, scara_status_t st, double gamma, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(res->message, sizeof res->message, fmt, ap);
    va_end(ap);
    res->status = st;
    res->fail_gamma = gamma;
}

/* Refuse paths the arm cannot follow, finer than the unwrapping scan: 20 000 points. */
static scara_status_t check_path(problem_t *pb, double *t_velocity)
{
    const scara_plan_problem_t *pr = pb->pr;
    scara_real_t where = 0;
    scara_status_t st = scara_jpath_init(&pb->jpath, &pr->robot, &pr->path, &where);
    if (st != SCARA_OK)
    {
        fail(pb->res, st, where, "path refused at gamma = %.6f: %s", (double)where, scara_status_str(st));
        return st;
    }
    const unsigned scan = 20000, n = pr->robot.n_joints;
    double prev = 0.0, tv = 0.0;
    for (unsigned k = 0; k <= scan; ++k)
    {
        double gamma = pb->gamma_f * k / scan;
        scara_jgeom_t geo;
        st = scara_jpath_eval(&pb->jpath, gamma, &geo);
        if (st != SCARA_OK)
        {
            fail(pb->res, st, gamma, "path refused at gamma = %.6f: %s", gamma, scara_status_str(st));
            return st;
        }
        double rate = 0.0; /* dt/dgamma at the joint-speed limits */
        for (unsigned j = 0; j < n; ++j)
        {
            rate = fmax(rate, fabs(geo.q[1][j]) / pr->limits.qd_max[j]);
        }
        tv += k > 0 ? 0.5 * (rate + prev) * pb->gamma_f / scan : 0.0;
        prev = rate;
    }
    *t_velocity = tv;
    return SCARA_OK;
}

/* Limits no motion can meet: holding against gravity, and breaking Coulomb friction loose. */
static scara_status_t check_static(problem_t *pb)
{
    const scara_plan_problem_t *pr = pb->pr;
    const scara_robot_t *rb = &pr->robot;
    scara_jgeom_t g0;
    (void)scara_jpath_eval(&pb->jpath, 0.0, &g0);
    scara_real_t zero[SCARA_MAX_JOINTS] = {0}, grav[SCARA_MAX_JOINTS];
    scara_dyn_gravity(rb, g0.q[0], grav);
    for (unsigned j = 0; j < rb->n_joints; ++j)
    {
        const scara_motor_t *m = &pr->motors[j];
        const double nkt = m->gear * m->kt;
        const double hold = fabs(grav[j]) / nkt, brk = (fabs(grav[j]) + rb->fs[j]) / nkt;
        const double i_max = pr->limits.i_max[j] * (1.0 - pr->settings.i_headroom);
        const double u_max = pr->limits.u_max[j] * (1.0 - pr->settings.u_headroom);
        if (hold > i_max || hold > pr->limits.i_rms_max[j])
        {
            fail(pb->res, SCARA_E_INFEASIBLE, 0.0,
                 "infeasible: joint %u needs %.4g A to hold against gravity, more than %s = %.4g A", j + 1, hold,
                 hold > i_max ? "I_max" : "I_rms_max", hold > i_max ? i_max : pr->limits.i_rms_max[j]);
            return SCARA_E_INFEASIBLE;
        }
        /* does the joint move at all along the path? where first? */
        double first = -1.0;
        for (unsigned k = 0; k <= 2000 && first < 0; ++k)
        {
            scara_jgeom_t geo;
            double gamma = pb->gamma_f * k / 2000;
            (void)scara_jpath_eval(&pb->jpath, gamma, &geo);
            if (fabs(geo.q[1][j]) > 1e-6)
            {
                first = gamma;
            }
        }
        if (first < 0.0)
        {
            continue;
        }
        if (brk > i_max)
        {
            fail(pb->res, SCARA_E_INFEASIBLE, first,
                 "infeasible: joint %u must move (from gamma = %.4f) but Coulomb friction %.4g N m needs %.4g A, "
                 "more than I_max = %.4g A", j + 1, first, (double)rb->fs[j], brk, i_max);
            return SCARA_E_INFEASIBLE;
        }
        if (m->r * brk > u_max)
        {
            fail(pb->res, SCARA_E_INFEASIBLE, first,
                 "infeasible: joint %u must move (from gamma = %.4f) but overcoming Coulomb friction takes R I = "
                 "%.4g V, more than U_max = %.4g V", j + 1, first, m->r * brk, u_max);
            return SCARA_E_INFEASIBLE;
        }
    }
    (void)zero;
    return SCARA_OK;
}

/* The basis functions and their derivatives at every grid point, for the current knots. */
static void grid_basis(problem_t *pb)
{
    for (unsigned m = 0; m < pb->n_pts; ++m)
    {
        double s = (double)m / (double)pb->grid, d[ORDERS][MAX_P + 1];
        pb->span[m] = find_span(pb->n_coef, pb->p, pb->knots, s);
        basis_ders(pb->span[m], pb->p, pb->knots, s, d);
        for (unsigned k = 0; k < ORDERS; ++k)
        {
            memcpy(&pb->ders[((size_t)m * ORDERS + k) * (pb->p + 1)], d[k], sizeof(double) * (pb->p + 1));
        }
    }
    pb->cache_valid = 0;
}

/* Move the inner knots of the auto method to where the last solution needs resolution: the
 * knots equidistribute |gamma^(6)|^(1/6) (de Boor's criterion for splines of order 6), with
 * gamma^(6) estimated from the jumps of the piecewise-constant fifth derivative, plus a floor
 * so that smooth stretches keep some knots. Then refit the solution to the new basis (least
 * squares, w(0) fixed, w kept positive) so the next solve starts from it. */
static void adapt_knots(problem_t *pb, double *x)
{
    const unsigned p = pb->p, n = pb->n_coef, inner = n - p - 1;
    double c[SCARA_PLAN_MAX_COEF], old_knots[SCARA_PLAN_MAX_KNOTS];
    set_coef(pb, x);
    memcpy(c, pb->coef, sizeof(double) * n);
    memcpy(old_knots, pb->knots, sizeof(double) * (n + p + 1));
    /* fifth derivative: difference the coefficients p times */
    double d[SCARA_PLAN_MAX_COEF];
    memcpy(d, c, sizeof(double) * n);
    for (unsigned k = 0; k < p; ++k)
    {
        for (unsigned i = 0; i + 1 + k < n; ++i)
        {
            double w = old_knots[i + p + 1] - old_knots[i + 1 + k];
            d[i] = w > 0.0 ? (double)(p - k) * (d[i + 1] - d[i]) / w : 0.0;
        }
    }
    /* interval j = [knots[p + j], knots[p + j + 1]], j = 0..inner; fifth derivative d[j] */
    double rho[SCARA_PLAN_MAX_COEF], mean = 0.0;
    for (unsigned j = 0; j <= inner; ++j)
    {
        double h = old_knots[p + j + 1] - old_knots[p + j];
        double jl = j > 0 ? fabs(d[j] - d[j - 1]) : 0.0, jr = j < inner ? fabs(d[j + 1] - d[j]) : 0.0;
        rho[j] = pow(0.5 * (jl + jr) / h, 1.0 / 6.0);
        mean += rho[j] * h;
    }
    double total = 0.0;
    for (unsigned j = 0; j <= inner; ++j)
    {
        rho[j] += 0.5 * mean; /* floor: half the average density */
        total += rho[j] * (old_knots[p + j + 1] - old_knots[p + j]);
    }
    /* invert the cumulative density at equal steps */
    double acc = 0.0;
    unsigned j = 0;
    for (unsigned k = 1; k <= inner; ++k)
    {
        double target = total * (double)k / (double)(inner + 1);
        while (j < inner && acc + rho[j] * (old_knots[p + j + 1] - old_knots[p + j]) < target)
        {
            acc += rho[j] * (old_knots[p + j + 1] - old_knots[p + j]);
            ++j;
        }
        pb->knots[p + k] = old_knots[p + j] + (target - acc) / rho[j];
    }
    /* keep the old knots if the density was degenerate (a flat or non-finite solution) */
    for (unsigned k = p; k <= p + inner; ++k)
    {
        if (!isfinite(pb->knots[k + 1]) || !(pb->knots[k + 1] > pb->knots[k]))
        {
            memcpy(pb->knots, old_knots, sizeof(double) * (n + p + 1));
            return;
        }
    }
    /* refit: min sum (new(s) - old(s))^2 over the free coefficients, normal equations */
    const unsigned nf = pb->n_free, ns = 8 * n;
    double *ata = calloc((size_t)nf * nf, sizeof(double)), *atb = calloc(nf, sizeof(double));
    if (ata == NULL || atb == NULL)
    {
        free(ata);
        free(atb);
        memcpy(pb->knots, old_knots, sizeof(double) * (n + p + 1));
        return;
    }
    for (unsigned m = 0; m <= ns; ++m)
    {
        double sv = (double)m / ns, bo[ORDERS][MAX_P + 1], bn[ORDERS][MAX_P + 1];
        unsigned so = find_span(n, p, old_knots, sv), sn = find_span(n, p, pb->knots, sv);
        basis_ders(so, p, old_knots, sv, bo);
        basis_ders(sn, p, pb->knots, sv, bn);
        double target = 0.0;
        for (unsigned i = 0; i <= p; ++i)
        {
            target += bo[0][i] * c[so - p + i];
        }
        for (unsigned i = 0; i <= p; ++i)
        {
            unsigned ci = sn - p + i;
            if (ci < pb->lo || ci >= pb->lo + nf)
            {
                target -= bn[0][i] * pb->coef[ci]; /* fixed coefficients move to the right side */
            }
        }
        for (unsigned a = 0; a <= p; ++a)
        {
            unsigned ca = sn - p + a;
            if (ca < pb->lo || ca >= pb->lo + nf)
            {
                continue;
            }
            atb[ca - pb->lo] += bn[0][a] * target;
            for (unsigned b = 0; b <= p; ++b)
            {
                unsigned cb = sn - p + b;
                if (cb >= pb->lo && cb < pb->lo + nf)
                {
                    ata[(size_t)(ca - pb->lo) * nf + (cb - pb->lo)] += bn[0][a] * bn[0][b];
                }
            }
        }
    }
    /* Cholesky (the Gram matrix of a B-spline basis is positive definite) */
    for (unsigned i = 0; i < nf; ++i)
    {
        for (unsigned k = 0; k <= i; ++k)
        {
            double sum = ata[(size_t)i * nf + k];
            for (unsigned l = 0; l < k; ++l)
            {
                sum -= ata[(size_t)i * nf + l] * ata[(size_t)k * nf + l];
            }
            ata[(size_t)i * nf + k] = i == k ? sqrt(fmax(sum, 1e-300)) : sum / ata[(size_t)k * nf + k];
        }
    }
    for (unsigned i = 0; i < nf; ++i)
    {
        double sum = atb[i];
        for (unsigned l = 0; l < i; ++l)
        {
            sum -= ata[(size_t)i * nf + l] * atb[l];
        }
        atb[i] = sum / ata[(size_t)i * nf + i];
    }
    for (unsigned i = nf; i-- > 0;)
    {
        double sum = atb[i];
        for (unsigned l = i + 1; l < nf; ++l)
        {
            sum -= ata[(size_t)l * nf + i] * atb[l];
        }
        atb[i] = sum / ata[(size_t)i * nf + i];
    }
    for (unsigned i = 0; i < nf; ++i)
    {
        x[i] = fmax(atb[i], 1e-3);
    }
    free(ata);
    free(atb);
    grid_basis(pb);
}

static void problem_free_grid(problem_t *pb)
{
    free(pb->span);
    free(pb->ders);
    free(pb->weight);
    free(pb->smp);
    free(pb->grad);
    free(pb->xs);
    free(pb->pv);
    pb->span = NULL;
    pb->ders = pb->weight = NULL;
    pb->smp = NULL;
    pb->grad = NULL;
    pb->xs = pb->pv = NULL;
}

/* (Re)build the constraint grid of `grid` intervals: basis, weights, constraint layout. The
 * thesis method treats every grid point as its own constraint (as the thesis does); auto takes
 * the largest value per block of points, three blocks per coefficient, which keeps SLSQP's dense
 * subproblem small. */
static scara_status_t set_grid(problem_t *pb, unsigned grid)
{
    problem_free_grid(pb);
    pb->grid = grid;
    pb->n_pts = grid + 1;
    pb->span = malloc(sizeof(unsigned) * pb->n_pts);
    pb->ders = malloc(sizeof(double) * pb->n_pts * ORDERS * (pb->p + 1));
    pb->weight = malloc(sizeof(double) * pb->n_pts);
    pb->smp = malloc(sizeof(scara_sample_t) * pb->n_pts);
    pb->grad = malloc(sizeof(scara_sample_grad_t) * pb->n_pts);
    pb->xs = malloc(sizeof(double[4]) * pb->n_pts);
    pb->pv = malloc(sizeof(double[4]) * pb->n_pts);
    if (!pb->span || !pb->ders || !pb->weight || !pb->smp || !pb->grad || !pb->xs || !pb->pv)
    {
        return SCARA_E_INTERNAL;
    }
    grid_basis(pb);
    for (unsigned m = 0; m < pb->n_pts; ++m)
    {
        pb->weight[m] = (m == 0 || m == grid ? 0.5 : 1.0) / (double)grid;
        p7((double)m / (double)grid, pb->pv[m]);
    }
    pb->block = pb->phase ? (pb->n_pts + 3 * pb->n_coef - 1) / (3 * pb->n_coef) : 1u;
    pb->block = pb->block == 0 ? 1 : pb->block;
    pb->n_blocks = (pb->n_pts + pb->block - 1) / pb->block;
    pb->n_pairs = pb->n_groups * pb->n_blocks;
    pb->n_con = pb->n_pairs + pb->n_rms + (pb->phase ? 0 : pb->n_blocks);
    free(pb->sel);
    free(pb->mask);
    pb->sel = malloc(sizeof(unsigned) * (pb->n_pairs + 1));
    pb->mask = calloc(pb->n_pairs + 1, 1);
    pb->cache_valid = 0;
    return pb->sel != NULL && pb->mask != NULL ? SCARA_OK : SCARA_E_INTERNAL;
}

static scara_status_t setup(problem_t *pb)
{
    const scara_plan_problem_t *pr = pb->pr;
    const int thesis = pr->settings.method == SCARA_METHOD_THESIS;
    pb->gamma_f = pr->path.gamma_f;
    problem_limits(pr, &pb->lim);
    for (unsigned k = 0; k < SCARA_LIM_COUNT; ++k)
    {
        for (unsigned j = 0; j < SCARA_MAX_JOINTS; ++j)
        {
            pb->tighten[k][j] = 1.0;
        }
    }
    if (thesis)
    {
        /* one Bernstein piece of degree n: powers below min_power vanish iff the first
         * min_power coefficients are zero */
        pb->p = pr->settings.degree;
        pb->n_coef = pb->p + 1;
        pb->lo = pr->settings.min_power;
        pb->hi = 4;
        pb->phase = 0;
        for (unsigned i = 0; i <= pb->p; ++i)
        {
            pb->knots[i] = 0.0;
            pb->knots[pb->p + 1 + i] = 1.0;
        }
    }
    else
    {
        pb->p = AUTO_DEGREE;
        pb->n_coef = pb->opts->control_points;
        pb->lo = 1; /* w(0) = 1: the time scale z carries the magnitude */
        pb->hi = 0;
        pb->phase = 1;
        unsigned inner = pb->n_coef - pb->p - 1;
        for (unsigned i = 0; i <= pb->p; ++i)
        {
            pb->knots[i] = 0.0;
            pb->knots[pb->n_coef + i] = 1.0;
        }
        for (unsigned i = 1; i <= inner; ++i)
        {
            pb->knots[pb->p + i] = (double)i / (double)(inner + 1);
        }
    }
    if (pb->n_coef > SCARA_PLAN_MAX_COEF || pb->p > MAX_P || pb->n_coef < pb->lo + pb->hi + 1)
    {
        fail(pb->res, SCARA_E_ARG, NAN, "planner: %u coefficients of degree %u are not usable", pb->n_coef, pb->p);
        return SCARA_E_ARG;
    }
    pb->n_free = pb->n_coef - pb->lo - pb->hi;

    /* constraint groups: every enforced limit of every joint, RMS per joint */
    pb->n_groups = pb->n_rms = 0;
    for (unsigned k = 0; k < SCARA_LIM_I_RMS; ++k)
    {
        for (unsigned j = 0; j < pr->robot.n_joints; ++j)
        {
            if (isfinite(pb->lim.bound[k][j]))
            {
                pb->groups[pb->n_groups++] = (group_t){(scara_limit_kind_t)k, j};
            }
        }
    }
    for (unsigned j = 0; j < pr->robot.n_joints; ++j)
    {
        if (isfinite(pb->lim.bound[SCARA_LIM_I_RMS][j]))
        {
            pb->rms_joint[pb->n_rms++] = j;
        }
    }
    pb->x_cached = calloc(pb->n_free + 1, sizeof(double));
    if (pb->x_cached == NULL || set_grid(pb, pr->settings.grid) != SCARA_OK)
    {
        fail(pb->res, SCARA_E_INTERNAL, NAN, "planner: out of memory");
        return SCARA_E_INTERNAL;
    }

    return SCARA_OK;
}

static void problem_free(problem_t *pb)
{
    problem_free_grid(pb);
    free(pb->sel);
    free(pb->mask);
    free(pb->x_cached);
}

/* Initial shape: auto, w = 1 (gamma = gamma_f P7(t / tf)); thesis, the smoothstep of degree
 * 2 i0 - 1 (which is in the family), degree-elevated to n, in units of gamma_f. */
static void initial_shape(problem_t *pb)
{
    if (pb->phase)
    {
        for (unsigned i = 0; i < pb->n_coef; ++i)
        {
            pb->coef[i] = 1.0;
        }
        return;
    }
    double b[MAX_P + 2] = {0};
    unsigned m = 2 * pb->lo - 1;
    for (unsigned k = pb->lo; k <= m; ++k)
    {
        b[k] = 1.0;
    }
    while (m < pb->p)
    {
        double nb[MAX_P + 2];
        for (unsigned k = 0; k <= m + 1; ++k)
        {
            double a = (double)k / (double)(m + 1);
            nb[k] = (k > 0 ? a * b[k - 1] : 0.0) + (k <= m ? (1.0 - a) * b[k] : 0.0);
        }
        memcpy(b, nb, sizeof nb);
        ++m;
    }
    memcpy(pb->coef, b, sizeof(double) * pb->n_coef);
}

/* Smallest z >= z_lo (to relative 1e-6) at which the current shape meets every limit on the
 * grid, by doubling then bisection. Returns INFINITY if even 2^24 z_lo does not. */
static double feasible_z(problem_t *pb, double *x, double z_lo)
{
    double lo = z_lo, hi = z_lo;
    x[pb->n_free] = hi;
    double v = grid_violation(pb, x);
    if (v > 0.0)
    {
        /* a small violation needs a small stretch: try that bracket before doubling */
        double step = v < 0.25 ? 1.0 + 2.0 * v + 1e-4 : 2.0;
        int k = 0;
        while (k < 24)
        {
            lo = hi;
            hi *= step;
            step = 2.0;
            x[pb->n_free] = hi;
            if (grid_violation(pb, x) <= 0.0)
            {
                break;
            }
            ++k;
        }
        if (k == 24)
        {
            return INFINITY;
        }
        while (hi - lo > 1e-5 * hi)
        {
            double mid = 0.5 * (lo + hi);
            x[pb->n_free] = mid;
            if (grid_violation(pb, x) <= 0.0)
            {
                hi = mid;
            }
            else
            {
                lo = mid;
            }
        }
    }
    x[pb->n_free] = hi;
    return hi;
}

/* ---- the check on the dense grid ------------------------------------------------------- */

static void profile_from(const problem_t *pb, const double *x, scara_profile_t *prof)
{
    memset(prof, 0, sizeof *prof);
    prof->phase = pb->phase;
    prof->gamma_f = pb->gamma_f;
    prof->degree = pb->p;
    prof->n_coef = pb->n_coef;
    memcpy(prof->knots, pb->knots, sizeof(double) * (pb->n_coef + pb->p + 1));
    const double tscale = x[pb->n_free] * pb->t_scale;
    for (unsigned i = 0; i < pb->n_coef; ++i)
    {
        double c = i >= pb->lo && i < pb->lo + pb->n_free ? x[i - pb->lo] : pb->coef[i];
        prof->coef[i] = pb->phase ? c / tscale : c * pb->gamma_f;
    }
    if (pb->phase)
    {
        phase_times(prof);
    }
    else
    {
        prof->tf = tscale;
    }
}

scara_status_t scara_plan_point(const scara_plan_problem_t *pr, const scara_jpath_t *jpath,
                                const scara_profile_t *profile, double t, scara_plan_point_t *pt)
{
    scara_profile_eval(profile, t, pt->x);
    scara_real_t xr[4] = {pt->x[0], pt->x[1], pt->x[2], pt->x[3]};
    xr[0] = xr[0] < 0 ? 0 : (xr[0] > pr->path.gamma_f ? pr->path.gamma_f : xr[0]);
    return scara_eval_sample(jpath, pr->motors, xr, &pt->sample, NULL);
}

/* Peaks, worst violation and binding spans of a profile on a grid of n intervals. Returns the
 * worst violation (|v| / limit - 1) over all limits; per-kind worst in viol[][]. */
static double check_dense(problem_t *pb, const scara_profile_t *prof, unsigned n,
                          double viol[SCARA_LIM_COUNT][SCARA_MAX_JOINTS], int record)
{
    const scara_plan_problem_t *pr = pb->pr;
    scara_plan_result_t *res = pb->res;
    const unsigned nj = pr->robot.n_joints;
    double rms[SCARA_MAX_JOINTS] = {0}, worst = -INFINITY;
    int open[SCARA_LIM_COUNT][SCARA_MAX_JOINTS];
    double start[SCARA_LIM_COUNT][SCARA_MAX_JOINTS];
    for (unsigned k = 0; k < SCARA_LIM_COUNT; ++k)
    {
        for (unsigned j = 0; j < SCARA_MAX_JOINTS; ++j)
        {
            viol[k][j] = -INFINITY;
            open[k][j] = 0;
            start[k][j] = 0.0;
            if (record)
            {
                res->peak[k][j] = 0.0;
                res->limit[k][j] = j < nj ? pb->lim.bound[k][j] : SCARA_NO_LIMIT;
            }
        }
    }
    if (record)
    {
        res->n_spans = 0;
    }
    /* time form: uniform in t; phase form: uniform in its own coordinate xi (the optimisation
     * grid is too), t accumulated by the trapezoid rule on dt = dxi / w, and each point's share
     * of the RMS weighted by its dt / tf */
    double t = 0.0, w_prev = 1.0;
    for (unsigned m = 0; m <= n; ++m)
    {
        double share = 1.0 / n; /* of [0, tf] */
        scara_plan_point_t pt;
        if (prof->phase)
        {
            double xi = (double)m / n, pv[4], w[3];
            p7(xi, pv);
            profile_w(prof, xi, w);
            phase_x(prof->gamma_f, pv, w[0], w[1], w[2], pt.x, NULL);
            t = m == 0 ? 0.0 : t + 0.5 * (1.0 / w[0] + 1.0 / w_prev) / n;
            w_prev = w[0];
            share = 1.0 / (w[0] * n * prof->tf);
            scara_real_t xr[4] = {pt.x[0], pt.x[1], pt.x[2], pt.x[3]};
            xr[0] = xr[0] < 0 ? 0 : (xr[0] > pb->gamma_f ? pb->gamma_f : xr[0]);
            if (scara_eval_sample(&pb->jpath, pr->motors, xr, &pt.sample, NULL) != SCARA_OK)
            {
                return INFINITY;
            }
        }
        else
        {
            t = prof->tf * m / n;
            if (scara_plan_point(pr, &pb->jpath, prof, t, &pt) != SCARA_OK)
            {
                return INFINITY;
            }
        }
        for (unsigned j = 0; j < nj; ++j)
        {
            double w = (m == 0 || m == n ? 0.5 : 1.0) * share;
            rms[j] += w * pt.sample.i[j] * pt.sample.i[j];
            for (unsigned k = 0; k < SCARA_LIM_I_RMS; ++k)
            {
                double v = fabs(limit_value(&pt.sample, (scara_limit_kind_t)k, j, pb->lim.centre[j]));
                double b = pb->lim.bound[k][j];
                if (record)
                {
                    res->peak[k][j] = fmax(res->peak[k][j], k == SCARA_LIM_Q ? fabs(pt.sample.q[j]) : v);
                }
                if (!isfinite(b))
                {
                    continue;
                }
                double r = v / b - 1.0;
                if (r > viol[k][j])
                {
                    viol[k][j] = r;
                    if (record && r > worst)
                    {
                        res->worst_limit = (scara_limit_kind_t)k;
                        res->worst_joint = j;
                        res->worst_t = t;
                    }
                }
                worst = fmax(worst, r);
                if (!record)
                {
                    continue;
                }
                int binding = v >= BINDING * b;
                if (binding && !open[k][j])
                {
                    open[k][j] = 1;
                    start[k][j] = t;
                }
                if (open[k][j] && (!binding || m == n))
                {
                    open[k][j] = 0;
                    if (res->n_spans < SCARA_PLAN_MAX_SPANS)
                    {
                        res->spans[res->n_spans++] = (scara_plan_span_t){(scara_limit_kind_t)k, j, start[k][j], t};
                    }
                }
            }
        }
    }
    for (unsigned j = 0; j < nj; ++j)
    {
        double b = pb->lim.bound[SCARA_LIM_I_RMS][j];
        if (record)
        {
            res->peak[SCARA_LIM_I_RMS][j] = sqrt(rms[j]);
        }
        if (isfinite(b))
        {
            double r = sqrt(rms[j]) / b - 1.0;
            viol[SCARA_LIM_I_RMS][j] = r;
            if (record && r > worst)
            {
                res->worst_limit = SCARA_LIM_I_RMS;
                res->worst_joint = j;
                res->worst_t = NAN;
            }
            worst = fmax(worst, r);
        }
    }
    return worst;
}

/* ---- the table as a drive plays it ----------------------------------------------------- */

scara_status_t scara_plan_table(const scara_plan_problem_t *pr, const scara_jpath_t *jpath,
                                const scara_profile_t *profile, double period, uint32_t n_samples,
                                double *volts)
{
    /* composite Simpson, SCARA_PLAN_TABLE_SUB sub-intervals: a period in which the motion
     * ramps steeply or stops is averaged correctly; after tf the motion is at rest */
    const unsigned n = pr->robot.n_joints, sub = SCARA_PLAN_TABLE_SUB;
    for (uint32_t k = 0; k < n_samples; ++k)
    {
        double acc[SCARA_MAX_JOINTS] = {0};
        for (unsigned i = 0; i <= sub; ++i)
        {
            scara_plan_point_t pt;
            scara_status_t st = scara_plan_point(pr, jpath, profile, (k + (double)i / sub) * period, &pt);
            if (st != SCARA_OK)
            {
                return st;
            }
            double w = (i == 0 || i == sub) ? 1.0 : (i % 2 ? 4.0 : 2.0);
            for (unsigned j = 0; j < n; ++j)
            {
                acc[j] += w * pt.sample.u[j];
            }
        }
        for (unsigned j = 0; j < n; ++j)
        {
            volts[(size_t)j * n_samples + k] = acc[j] / (3.0 * sub);
        }
    }
    return SCARA_OK;
}

/* A drive holds each sample for a period, so the voltage steps at every sample boundary and
 * the current rate jumps by the step over L. The armature circuit L dI/dt = U - R I - e(t),
 * e = Kb N qd, is integrated exactly across the table (U held, e linear in each period, from
 * the planned joint speeds), and |dI/dt| at both ends of every period must stay within dI_max
 * too. Returns the worst |dI/dt| / dI_max - 1 (-INFINITY if nothing to check); per joint in
 * viol[], the peak rate in peak[] (may be NULL). */
static double check_hold(problem_t *pb, const scara_profile_t *prof, double viol[SCARA_MAX_JOINTS],
                         double peak[SCARA_MAX_JOINTS])
{
    const scara_plan_problem_t *pr = pb->pr;
    const unsigned n = pr->robot.n_joints;
    const double dt = pr->settings.table_dt;
    const uint32_t ns = (uint32_t)ceil(prof->tf / dt - 1e-9);
    double worst = -INFINITY;
    for (unsigned j = 0; j < n; ++j)
    {
        viol[j] = -INFINITY;
        if (peak != NULL)
        {
            peak[j] = 0.0;
        }
    }
    double *volts = malloc(sizeof(double) * n * (ns > 0 ? ns : 1));
    double *emf = malloc(sizeof(double) * n * (ns + 2));
    if (volts == NULL || emf == NULL || scara_plan_table(pr, &pb->jpath, prof, dt, ns, volts) != SCARA_OK)
    {
        free(volts);
        free(emf);
        return INFINITY;
    }
    for (uint32_t k = 0; k <= ns + 1; ++k)
    {
        scara_plan_point_t pt;
        if (scara_plan_point(pr, &pb->jpath, prof, k * dt, &pt) != SCARA_OK)
        {
            free(volts);
            free(emf);
            return INFINITY;
        }
        for (unsigned j = 0; j < n; ++j)
        {
            emf[(size_t)j * (ns + 2) + k] = pr->motors[j].kb * pr->motors[j].gear * pt.sample.qd[j];
        }
    }
    for (unsigned j = 0; j < n; ++j)
    {
        const scara_motor_t *m = &pr->motors[j];
        const double b = pb->lim.bound[SCARA_LIM_DI][j];
        if (!(m->l > 0.0))
        {
            continue; /* no inductance: the current follows the voltage, no rate to bound */
        }
        const double a = m->r / m->l, decay = exp(-a * dt);
        double i0 = 0.0, rate_max = 0.0; /* at rest before the table */
        for (uint32_t k = 0; k <= ns; ++k)
        {
            /* period k (k = ns: the first period after the table, at 0 V) */
            const double u = k < ns ? volts[(size_t)j * ns + k] : 0.0;
            const double e0 = emf[(size_t)j * (ns + 2) + k], e1 = emf[(size_t)j * (ns + 2) + k + 1];
            const double slope = (e1 - e0) / dt;
            /* particular solution for linear e: ip(t) = (u - e(t)) / R + slope L / R^2 */
            const double ip0 = (u - e0) / m->r + slope * m->l / (m->r * m->r);
            const double ip1 = (u - e1) / m->r + slope * m->l / (m->r * m->r);
            const double rate0 = (u - e0 - m->r * i0) / m->l;
            const double i1 = ip1 + (i0 - ip0) * decay;
            const double rate1 = -slope / m->r - a * (i0 - ip0) * decay;
            rate_max = fmax(rate_max, fmax(fabs(rate0), fabs(rate1)));
            i0 = i1;
        }
        if (peak != NULL)
        {
            peak[j] = rate_max;
        }
        if (isfinite(b))
        {
            viol[j] = rate_max / b - 1.0;
            worst = fmax(worst, viol[j]);
        }
    }
    free(volts);
    free(emf);
    return worst;
}

/* ---- solve ----------------------------------------------------------------------------- */

static scara_status_t run_slsqp(problem_t *pb, double *x, nlopt_result *how)
{
    const unsigned n = pb->n_free + 1;
    const unsigned m_con = select_blocks(pb, x);
    nlopt_opt opt = nlopt_create(NLOPT_LD_SLSQP, n);
    if (opt == NULL)
    {
        return SCARA_E_INTERNAL;
    }
    double *lb = malloc(sizeof(double) * n), *ub = malloc(sizeof(double) * n);
    double *tol = malloc(sizeof(double) * m_con);
    scara_status_t st = SCARA_OK;
    if (lb == NULL || ub == NULL || tol == NULL)
    {
        st = SCARA_E_INTERNAL;
        goto done;
    }
    for (unsigned i = 0; i < pb->n_free; ++i)
    {
        /* phase: w > 0; thesis: Bernstein coefficients may leave [0, 1] (the curve stays in
         * [0, gamma_f] through gamma_d >= 0 on the grid), so only a loose box */
        lb[i] = pb->phase ? 1e-3 : -5.0;
        ub[i] = pb->phase ? 1e3 : 6.0;
    }
    lb[pb->n_free] = 1e-3 * x[pb->n_free];
    ub[pb->n_free] = 1e3 * x[pb->n_free];
    for (unsigned k = 0; k < m_con; ++k)
    {
        tol[k] = 1e-9;
    }
    double f = 0.0;
    if (nlopt_set_lower_bounds(opt, lb) < 0 || nlopt_set_upper_bounds(opt, ub) < 0 ||
        nlopt_set_min_objective(opt, objective, pb) < 0 ||
        nlopt_add_inequality_mconstraint(opt, m_con, constraints, pb, tol) < 0 ||
        nlopt_set_xtol_rel(opt, 1e-5) < 0 || nlopt_set_ftol_rel(opt, 1e-6) < 0 ||
        nlopt_set_maxeval(opt, (int)pb->opts->max_eval) < 0)
    {
        st = SCARA_E_INTERNAL;
        goto done;
    }
    pb->cache_valid = 0;
    pb->cand_score = INFINITY;
    *how = nlopt_optimize(opt, x, &f);
done:
    free(lb);
    free(ub);
    free(tol);
    nlopt_destroy(opt);
    return st;
}

/* One SLSQP solve from best; the best iterate, stretched in time until the grid holds,
 * replaces best if it is faster. */
static scara_status_t solve_round(problem_t *pb, double *x, double *best)
{
    const unsigned nx = pb->n_free + 1;
    memset(pb->mask, 0, pb->n_pairs);
    for (unsigned pass = 0; pass < 6; ++pass)
    {
        nlopt_result how = NLOPT_SUCCESS;
        memcpy(x, best, sizeof(double) * nx);
        scara_status_t st = run_slsqp(pb, x, &how);
        if (st != SCARA_OK)
        {
            fail(pb->res, st, NAN, "planner: NLopt could not be set up");
            return st;
        }
        (void)how; /* whatever stopped it, the iterates are judged on the whole grid below */
        if (!isfinite(pb->cand_score))
        {
            break;
        }
        memcpy(x, pb->cand, sizeof(double) * nx);
        mark_blocks(pb, x); /* what the candidate ran into joins the next pass */
        const double z_opt = x[pb->n_free];
        double zf = feasible_z(pb, x, z_opt);
        if (isfinite(zf) && motion_time(pb, x) < motion_time(pb, best))
        {
            memcpy(best, x, sizeof(double) * nx);
        }
        /* a large stretch means a block left out by the screening became binding: again */
        if (!(zf > z_opt * (1.0 + 1e-3)))
        {
            break;
        }
    }
    return SCARA_OK;
}

scara_status_t scara_plan_solve(const scara_plan_problem_t *pr, scara_plan_result_t *res)
{
    if (res == NULL)
    {
        return SCARA_E_ARG;
    }
    memset(res, 0, sizeof *res);
    res->fail_gamma = NAN;
    if (pr == NULL)
    {
        fail(res, SCARA_E_ARG, NAN, "no problem");
        return SCARA_E_ARG;
    }
    const scara_plan_settings_t *opts = &pr->settings;
    if (!(opts->u_headroom >= 0.0 && opts->u_headroom < 0.5 && opts->i_headroom >= 0.0 && opts->i_headroom < 0.5))
    {
        fail(res, SCARA_E_ARG, NAN, "planner settings: headroom must be in [0, 0.5)");
        return SCARA_E_ARG;
    }
    if (opts->dense_factor < 10 || opts->control_points < 10 || opts->control_points > SCARA_PLAN_MAX_COEF ||
        !(opts->tolerance > 0.0))
    {
        fail(res, SCARA_E_ARG, NAN, "planner options out of range (dense factor >= 10, 10..%u control points)",
             SCARA_PLAN_MAX_COEF);
        return SCARA_E_ARG;
    }
    const double t0 = now_s();
    problem_t pb;
    memset(&pb, 0, sizeof pb);
    pb.pr = pr;
    pb.opts = opts;
    pb.res = res;
    pb.gamma_f = pr->path.gamma_f;
    double t_velocity = 0.0;
    scara_status_t st = check_path(&pb, &t_velocity);
    if (st == SCARA_OK)
    {
        st = check_static(&pb);
    }
    if (st == SCARA_OK)
    {
        st = setup(&pb);
    }
    double *x = NULL, *best = NULL;
    if (st != SCARA_OK)
    {
        goto out;
    }
    res->grid = pb.grid;
    res->dense_grid = pb.grid * opts->dense_factor;
    const unsigned nx = pb.n_free + 1;
    x = malloc(sizeof(double) * nx);
    best = malloc(sizeof(double) * nx);
    pb.cand = malloc(sizeof(double) * nx);
    if (x == NULL || best == NULL || pb.cand == NULL)
    {
        fail(res, SCARA_E_INTERNAL, NAN, "planner: out of memory");
        st = SCARA_E_INTERNAL;
        goto out;
    }
    /* auto: optimise on a coarse grid first (ten points per coefficient), then check and
     * stretch on the task's grid */
    const unsigned coarse = 10 * pb.n_coef;
    if (pb.phase && coarse < pr->settings.grid && set_grid(&pb, coarse) != SCARA_OK)
    {
        fail(res, SCARA_E_INTERNAL, NAN, "planner: out of memory");
        st = SCARA_E_INTERNAL;
        goto out;
    }
    initial_shape(&pb);
    for (unsigned i = 0; i < pb.n_free; ++i)
    {
        x[i] = pb.coef[pb.lo + i];
    }
    pb.t_scale = t_velocity > 1e-3 ? t_velocity : 1e-3;
    double z = pr->settings.tf_init > 0 ? pr->settings.tf_init / pb.t_scale : 1.0;
    x[pb.n_free] = z;
    if (!(pr->settings.tf_init > 0 && grid_violation(&pb, x) <= 0.0))
    {
        z = feasible_z(&pb, x, 1.0);
    }
    if (!isfinite(z))
    {
        double viol[SCARA_LIM_COUNT][SCARA_MAX_JOINTS];
        scara_profile_t prof;
        x[pb.n_free] = 16777216.0;
        profile_from(&pb, x, &prof);
        (void)check_dense(&pb, &prof, pb.grid, viol, 1);
        fail(res, SCARA_E_INFEASIBLE, NAN,
             "infeasible: even %.3g s is too fast for %s of joint %u (at t = %.4g s)", prof.tf,
             scara_limit_str(res->worst_limit), res->worst_joint + 1, res->worst_t);
        st = SCARA_E_INFEASIBLE;
        goto out;
    }
    res->tf_start = z * pb.t_scale;
    memcpy(best, x, sizeof(double) * nx);
    /* auto: solve, move the knots to where that solution needs them, solve again */
    const unsigned n_adapt = pb.phase ? opts->adapt_rounds : 0;
    pb.round = 0;
    for (unsigned a = 0; a <= n_adapt; ++a, ++pb.round)
    {
        if (a > 0)
        {
            memcpy(x, best, sizeof(double) * nx);
            adapt_knots(&pb, x);
            double zf = feasible_z(&pb, x, best[pb.n_free] * 0.98);
            if (!isfinite(zf))
            {
                fail(res, SCARA_E_NOT_CONVERGED, NAN, "not converged: refitting to new knots failed");
                st = SCARA_E_NOT_CONVERGED;
                goto out;
            }
            memcpy(best, x, sizeof(double) * nx);
        }
        st = solve_round(&pb, x, best);
        if (st != SCARA_OK)
        {
            goto out;
        }
    }
    if (pb.grid != pr->settings.grid)
    {
        if (set_grid(&pb, pr->settings.grid) != SCARA_OK)
        {
            fail(res, SCARA_E_INTERNAL, NAN, "planner: out of memory");
            st = SCARA_E_INTERNAL;
            goto out;
        }
        memcpy(x, best, sizeof(double) * nx);
        best[pb.n_free] = feasible_z(&pb, best, best[pb.n_free]);
        /* the coarse optimum, stretched in time until the task's grid holds (a further solve on
         * the full grid gains < 0.1 % of tf here and costs more than the rest together) */
        if (!isfinite(best[pb.n_free]))
        {
            fail(res, SCARA_E_NOT_CONVERGED, NAN, "not converged: no feasible stretch on the task's grid");
            st = SCARA_E_NOT_CONVERGED;
            goto out;
        }
    }
    int accepted = 0;
    for (unsigned r = 0; r < opts->max_rounds && !accepted; ++r, ++pb.round)
    {
        scara_profile_t prof;
        double viol[SCARA_LIM_COUNT][SCARA_MAX_JOINTS];
        profile_from(&pb, best, &prof);
        double hold[SCARA_MAX_JOINTS];
        /* recorded in res: the accepted plan's check is the last one made. The cheaper hold
         * check first: if it fails, the plan is solved again anyway */
        double worst_hold = check_hold(&pb, &prof, hold, res->peak_di_hold);
        double worst = -INFINITY;
        for (unsigned k = 0; k < SCARA_LIM_COUNT; ++k)
        {
            for (unsigned j = 0; j < SCARA_MAX_JOINTS; ++j)
            {
                viol[k][j] = -INFINITY;
            }
        }
        if (worst_hold <= opts->tolerance)
        {
            worst = check_dense(&pb, &prof, res->dense_grid, viol, 1);
        }
        res->max_violation_dense = worst;
        res->max_violation_hold = worst_hold;
        if (worst <= opts->tolerance && worst_hold <= opts->tolerance)
        {
            accepted = 1;
            break;
        }
        for (unsigned j = 0; j < pr->robot.n_joints; ++j)
        {
            /* a hold-step excess of dI is met by a tighter dI on the smooth motion; the step
             * grows less than in proportion, so overshoot the correction by a quarter */
            if (hold[j] > 0.5 * opts->tolerance)
            {
                viol[SCARA_LIM_DI][j] = fmax(viol[SCARA_LIM_DI][j], 1.25 * hold[j]);
            }
        }
        /* tighten what the dense grid found exceeded, and solve again from the best plan */
        for (unsigned k = 0; k < SCARA_LIM_COUNT; ++k)
        {
            for (unsigned j = 0; j < pr->robot.n_joints; ++j)
            {
                if (viol[k][j] > 0.5 * opts->tolerance)
                {
                    pb.tighten[k][j] /= 1.0 + viol[k][j] + 0.5 * opts->tolerance;
                }
            }
        }
        /* solve again from the best plan: auto on the coarse grid, then stretched on the task's */
        const int recoarse = pb.phase && coarse < pr->settings.grid;
        if (recoarse && set_grid(&pb, coarse) != SCARA_OK)
        {
            break;
        }
        memcpy(x, best, sizeof(double) * nx);
        best[pb.n_free] = feasible_z(&pb, x, best[pb.n_free]);
        if (!isfinite(best[pb.n_free]))
        {
            break;
        }
        st = solve_round(&pb, x, best);
        if (st != SCARA_OK)
        {
            goto out;
        }
        if (recoarse)
        {
            if (set_grid(&pb, pr->settings.grid) != SCARA_OK)
            {
                break;
            }
            memcpy(x, best, sizeof(double) * nx);
            best[pb.n_free] = feasible_z(&pb, x, best[pb.n_free]);
            if (!isfinite(best[pb.n_free]))
            {
                break;
            }
        }
    }
    res->rounds = pb.round;
    res->iterations = pb.evals;
    profile_from(&pb, best, &res->profile);
    res->max_violation_grid = grid_violation(&pb, best);
    if (!accepted || !(res->max_violation_dense <= opts->tolerance) ||
        res->max_violation_hold > opts->tolerance)
    {
        if (res->max_violation_hold > opts->tolerance)
        {
            unsigned jw = 0;
            for (unsigned j = 1; j < pr->robot.n_joints; ++j)
            {
                jw = res->peak_di_hold[j] / pb.lim.bound[SCARA_LIM_DI][j] >
                             res->peak_di_hold[jw] / pb.lim.bound[SCARA_LIM_DI][jw]
                         ? j
                         : jw;
            }
            fail(res, SCARA_E_NOT_CONVERGED, NAN,
                 "not converged: with each sample held for table_dt = %.4g s the current rate of joint %u "
                 "reaches %.4g A/s, %.3g %% over dI_max (a shorter table_dt helps)",
                 pr->settings.table_dt, jw + 1, res->peak_di_hold[jw], 100.0 * res->max_violation_hold);
        }
        else
        {
            fail(res, SCARA_E_NOT_CONVERGED, NAN,
                 "not converged: worst violation on the check grid %.3g %% (%s of joint %u at t = %.4g s)",
                 100.0 * res->max_violation_dense, scara_limit_str(res->worst_limit), res->worst_joint + 1,
                 res->worst_t);
        }
        st = SCARA_E_NOT_CONVERGED;
        goto out;
    }
    res->status = SCARA_OK;
    snprintf(res->message, sizeof res->message, "tf = %.6f s, worst violation on the check grid %.3g %%",
             res->profile.tf, 100.0 * res->max_violation_dense);
    st = SCARA_OK;
out:
    res->wall_s = now_s() - t0;
    free(x);
    free(best);
    free(pb.cand);
    problem_free(&pb);
    return st;
}
