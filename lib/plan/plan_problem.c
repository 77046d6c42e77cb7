/* plan_problem.c: the nonlinear program SLSQP sees. Decision vector x: the free B-spline
 * coefficients (in units of gamma_f), then z = tf / t_scale. Constraints c(x) <= 0: per
 * (limit, joint) group and block of grid points the largest |value| / bound - 1, the RMS
 * currents, and (time form) gamma_d >= 0. */
#include "plan_internal.h"

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* Decision vector: free coefficients (in units of gamma_f), then z = tf / t_scale. */
void plan_set_coef(plan_t *pb, const double *x)
{
    for (unsigned i = 0; i < pb->n_free; ++i)
    {
        pb->coef[pb->lo + i] = x[i];
    }
}

/* The auto method's basis (degree PLAN_AUTO_DEGREE) with every coefficient free: loops over
 * the coefficients under a point then need neither a bound nor a test that is not a constant. */
static inline int all_free_auto(const plan_t *pb)
{
    return pb->p == PLAN_AUTO_DEGREE && pb->lo == 0 && pb->n_free == pb->n_coef;
}

/* out[j] += f * d[j] (or -=), j < p1: the basis loops of the objective's and the RMS gradients. */
static inline void axpy_p(double *restrict out, double f, const double *restrict d, unsigned p1)
{
    for (unsigned j = 0; j < p1; ++j)
    {
        out[j] += f * d[j];
    }
}

/* v, v', v'' at a point from its basis derivatives d (PLAN_ORDERS rows of p1) and the p1
 * coefficients c under it (p1 a constant where inlined for the auto degree). */
static inline void phase_v(const double *restrict d, const double *restrict c, unsigned p1,
                           double *restrict v)
{
    for (unsigned k = 0; k < 3; ++k)
    {
        double acc = 0.0;
        for (unsigned j = 0; j < p1; ++j)
        {
            acc += d[k * p1 + j] * c[j];
        }
        v[k] = acc;
    }
}

static inline double phase_v0(const double *d, const double *c, unsigned p1)
{
    double acc = 0.0;
    for (unsigned j = 0; j < p1; ++j)
    {
        acc += d[j] * c[j];
    }
    return acc;
}

/* w, w', w'' of the current coefficients at grid point m (phase form, before the time scale),
 * and (jac not NULL) their derivatives by v, v', v''. */
void plan_phase_w(const plan_t *pb, unsigned m, double w[3], double jac[3][3])
{
    const unsigned p1 = pb->p + 1;
    const double *d = &pb->ders[(size_t)m * PLAN_ORDERS * p1];
    const double *c = &pb->coef[pb->span[m] - pb->p];
    double v[3];
    if (p1 == PLAN_AUTO_DEGREE + 1)
    {
        phase_v(d, c, PLAN_AUTO_DEGREE + 1, v);
    }
    else
    {
        phase_v(d, c, p1, v);
    }
    plan_w_from_v(v, w, jac);
}

double plan_phase_w0(const plan_t *pb, unsigned m)
{
    const unsigned p1 = pb->p + 1;
    const double *d = &pb->ders[(size_t)m * PLAN_ORDERS * p1];
    const double *c = &pb->coef[pb->span[m] - pb->p];
    return sqrt(p1 == PLAN_AUTO_DEGREE + 1 ? phase_v0(d, c, PLAN_AUTO_DEGREE + 1) : phase_v0(d, c, p1));
}

/* Motion at grid point m for decision x: fills out = (gamma, gamma_d, gamma_dd, gamma_ddd). In
 * both forms the time scale tf = z t_scale divides the k-th derivative by tf^k. */
void plan_point_x(const plan_t *pb, unsigned m, double tf, double out[4])
{
    if (pb->phase)
    {
        double w[3];
        plan_phase_w(pb, m, w, NULL);
        plan_phase_x(pb->gamma_f, pb->pv[m], w[0], w[1], w[2], out, NULL);
        out[1] /= tf;
        out[2] /= tf * tf;
        out[3] /= tf * tf * tf;
        return;
    }
    const double *d = &pb->ders[(size_t)m * PLAN_ORDERS * (pb->p + 1)];
    unsigned first = pb->span[m] - pb->p;
    double scale = pb->gamma_f;
    for (unsigned k = 0; k < PLAN_ORDERS; ++k)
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

/* out += f * d(seg[i]) / dx, seg[i] = tf (xi[i + 1] - xi[i]) (1 / w_i + 1 / w_i+1) / 2 and
 * d(1 / w) / dc = -N / (2 w^3). */
static void seg_grad(const plan_t *pb, unsigned i, double tf, double f, double *out)
{
    const double h = 0.5 * tf * (pb->xi[i + 1] - pb->xi[i]) * f;
    for (unsigned k = i; k <= i + 1; ++k)
    {
        const double *w = &pb->wj[(size_t)k * PLAN_WJ];
        const double fac = -0.5 * h / (w[0] * w[0] * w[0]);
        const double *d = &pb->ders[(size_t)k * PLAN_ORDERS * (pb->p + 1)];
        const unsigned first = pb->span[k] - pb->p;
        for (unsigned jj = 0; jj <= pb->p; ++jj)
        {
            const unsigned ci = first + jj;
            if (ci >= pb->lo && ci < pb->lo + pb->n_free)
            {
                out[ci - pb->lo] += fac * d[jj];
            }
        }
    }
}

/* Integral of U of joint j over a table period from grid point m forward (dir > 0) or backward
 * (dir < 0), U linear in time between the points and at rest (U of the end point) beyond the
 * ends. With gu not NULL, out += gu * its gradient (through U at the points it covers and the
 * segments' durations). */
static double window_int(const plan_t *pb, unsigned j, unsigned m, int dir, double gu, double *out)
{
    const unsigned last = pb->n_pts - 1;
    double tau = pb->opts->table_dt, acc = 0.0;
    unsigned k = m;
    /* whole segments */
    while (dir > 0 ? (k < last && pb->seg[k] <= tau) : (k > 0 && pb->seg[k - 1] <= tau))
    {
        const unsigned i = dir > 0 ? k : k - 1;
        acc += 0.5 * pb->seg[i] * (pb->smp[i].u[j] + pb->smp[i + 1].u[j]);
        tau -= pb->seg[i];
        k = dir > 0 ? k + 1 : k - 1;
    }
    /* the partial segment from k (or the rest beyond an end) */
    const int inside = dir > 0 ? k < last : k > 0;
    const unsigned kn = inside ? (dir > 0 ? k + 1 : k - 1) : k; /* the segment's other end */
    const double s = inside ? pb->seg[dir > 0 ? k : k - 1] : 1.0;
    const double uk = pb->smp[k].u[j], un = pb->smp[kn].u[j];
    const double frac = inside ? tau / s : 0.0;
    const double ux = uk + frac * (un - uk); /* U at the window's far end */
    acc += tau * uk + 0.5 * tau * frac * (un - uk);
    if (out == NULL)
    {
        return acc;
    }
    const double tf = pb->x_cached[pb->n_free] * pb->t_scale;
    /* d/dU: the whole segments' trapezoids, the partial one */
    for (unsigned q = m; q != k; q = dir > 0 ? q + 1 : q - 1)
    {
        const unsigned i = dir > 0 ? q : q - 1;
        plan_chain(pb, i, tf, pb->grad[i].u[j], 0.5 * gu * pb->seg[i], out);
        plan_chain(pb, i + 1, tf, pb->grad[i + 1].u[j], 0.5 * gu * pb->seg[i], out);
        /* d/d(segment duration): its mean U, less U at the far end (where the window moves to) */
        seg_grad(pb, i, tf, gu * (0.5 * (pb->smp[i].u[j] + pb->smp[i + 1].u[j]) - ux), out);
    }
    plan_chain(pb, k, tf, pb->grad[k].u[j], gu * (tau - 0.5 * tau * frac), out);
    if (inside)
    {
        plan_chain(pb, kn, tf, pb->grad[kn].u[j], gu * 0.5 * tau * frac, out);
        seg_grad(pb, dir > 0 ? k : k - 1, tf, -gu * 0.5 * frac * frac * (un - uk), out);
    }
    return acc;
}

/* Where each grid point's table periods end, the same for every joint (they depend on the
 * times alone): forward from m, the last point kf[m] whose whole segments fit in the period
 * (found by a pointer that only moves forward) with the rest tf[m] and its share ff[m] of the
 * next segment; backward, the first such point kb[m] (tb, fb). One array per field. */
typedef struct
{
    unsigned *kf, *kb;
    double *tf, *ff, *tb, *fb;
} plan_window_t;

static void window_ends(const plan_t *pb, const plan_window_t *e)
{
    const unsigned last = pb->n_pts - 1;
    const double T = pb->opts->table_dt;
    const double *restrict tm = pb->tm, *restrict seg = pb->seg;
    unsigned k = 0;
    for (unsigned m = 0; m <= last; ++m)
    {
        /* forward: whole segments while they fit */
        k = k < m ? m : k;
        while (k < last && tm[k + 1] - tm[m] <= T)
        {
            ++k;
        }
        const double tau = T - (tm[k] - tm[m]);
        const int inside = k < last;
        const double s = inside ? seg[k] : 1.0;
        e->kf[m] = k;
        e->tf[m] = tau;
        e->ff[m] = inside ? tau / s : 0.0;
    }
    k = 0;
    for (unsigned m = 0; m <= last; ++m)
    {
        /* backward: the first point whose whole segments up to m fit */
        while (k < m && tm[m] - tm[k] > T)
        {
            ++k;
        }
        const double tau = T - (tm[m] - tm[k]);
        const int inside = k > 0;
        const double s = inside ? seg[k - 1] : 1.0;
        e->kb[m] = k;
        e->tb[m] = tau;
        e->fb[m] = inside ? tau / s : 0.0;
    }
}

/* The prefix sums of joint j's trapezoids of U (pre, n_pts): window_int's values (no
 * gradient) are differences of them plus the partial segments at the window ends; and U of
 * joint j at every point into u (n_pts, read at the window ends). */
static void window_prefix(const plan_t *pb, unsigned j, double *restrict pre, double *restrict u)
{
    const unsigned last = pb->n_pts - 1;
    const scara_sample_t *restrict smp = pb->smp;
    const double *restrict seg = pb->seg;
    for (unsigned i = 0; i <= last; ++i)
    {
        u[i] = smp[i].u[j];
    }
    pre[0] = 0.0;
    for (unsigned i = 0; i < last; ++i)
    {
        pre[i + 1] = pre[i] + 0.5 * seg[i] * (u[i] + u[i + 1]);
    }
}

/* kappa at grid point m: the table starts at rest with the current on the plan, and the lag
 * that makes kappa builds up like 1 - exp(-R t / L). */
static double hold_kappa(const plan_t *pb, unsigned j, unsigned m)
{
    const double at = pb->hold_a_rl[j] * pb->tm[m];
    /* past R t / L = 40 the lag is settled: expm1 returns -1 below -56 ln 2 (fdlibm, glibc), so
     * the same bits without the call */
    return 1.0 + (pb->hold_k[j] - 1.0) * (at > 40.0 ? 1.0 : -expm1(-at));
}

/* Phase form, after the samples: the time of every point and, for the held-rate groups, the
 * rates with a period starting or ending at each point. */
static void hold_rates(plan_t *pb, double tf)
{
    int any = 0;
    for (unsigned g = 0; g < pb->n_groups; ++g)
    {
        any |= pb->groups[g].hold;
    }
    if (!any)
    {
        return;
    }
    double inv_prev = 0.0;
    for (unsigned m = 0; m < pb->n_pts; ++m)
    {
        const double inv = 1.0 / pb->wj[(size_t)m * PLAN_WJ];
        if (m > 0)
        {
            pb->seg[m - 1] = 0.5 * tf * (pb->xi[m] - pb->xi[m - 1]) * (inv + inv_prev);
        }
        pb->tm[m] = m > 0 ? pb->tm[m - 1] + pb->seg[m - 1] : 0.0;
        inv_prev = inv;
    }
    /* a period boundary may fall at any point (where the plan changes, the table's boundaries
     * move along it): the held rate is bounded at every point. (Bounding it near the start only
     * at the points nearest to k table_dt, where the boundaries are whatever the plan, was
     * tried: 0.05 % shorter at most, but a start so abrupt within the first period that the
     * independent check of the table's first sample no longer holds.) */
    const double inv_t = 1.0 / pb->opts->table_dt;
    /* the windows' integrals by prefix sums (window_int walks each window: the same values up
     * to rounding, and its gradient) */
    /* scratch: the prefix sums, U of a joint, the window ends, kappa of a joint (7 arrays, two
     * of them indices) */
    const size_t np = pb->n_pts;
    double *pre = malloc(sizeof(double) * 7 * np + sizeof(unsigned) * 2 * np), *uj = NULL, *kj = NULL;
    plan_window_t ends = {NULL, NULL, NULL, NULL, NULL, NULL};
    if (pre != NULL)
    {
        uj = pre + np;
        ends.tf = pre + 2 * np;
        ends.ff = pre + 3 * np;
        ends.tb = pre + 4 * np;
        ends.fb = pre + 5 * np;
        kj = pre + 6 * np;
        ends.kf = (unsigned *)(pre + 7 * np);
        ends.kb = ends.kf + np;
        window_ends(pb, &ends);
    }
    const unsigned last = pb->n_pts - 1;
    for (unsigned g = 0; g < pb->n_groups; ++g)
    {
        if (!pb->groups[g].hold)
        {
            continue;
        }
        const unsigned j = pb->groups[g].joint;
        double *ha = pb->hold_a[j], *hb = pb->hold_b[j];
        if (pre == NULL)
        {
            for (unsigned m = 0; m < pb->n_pts; ++m)
            {
                const double u = pb->smp[m].u[j], di = pb->smp[m].di[j];
                const double kap = hold_kappa(pb, j, m);
                const double fw = window_int(pb, j, m, 1, 0.0, NULL),
                             bw = window_int(pb, j, m, -1, 0.0, NULL);
                ha[m] = di + kap * (fw * inv_t - u) * pb->hold_il[j];
                hb[m] = di + (2.0 - kap) * (bw * inv_t - u) * pb->hold_il[j];
            }
            continue;
        }
        window_prefix(pb, j, pre, uj);
        /* locals, so that the stores to the rates need not reload them */
        const unsigned *restrict ekf = ends.kf, *restrict ekb = ends.kb;
        const double *restrict etf = ends.tf, *restrict eff = ends.ff, *restrict etb = ends.tb,
                               *restrict efb = ends.fb;
        const scara_sample_t *restrict smp = pb->smp;
        const double *restrict pr = pre, *restrict tm = pb->tm, *restrict uu = uj;
        double *restrict oa = ha, *restrict ob = hb;
        const double il = pb->hold_il[j], hk = pb->hold_k[j], rl = pb->hold_a_rl[j];
        /* hold_kappa at every point first: the loop below then calls nothing (a call in it
         * spilled its every value, for the few points within 40 L / R of the start) */
        double *restrict kap_j = kj;
        for (unsigned m = 0; m <= last; ++m)
        {
            const double at = rl * tm[m];
            kap_j[m] = 1.0 + (hk - 1.0) * (at > 40.0 ? 1.0 : -expm1(-at));
        }
        for (unsigned m = 0; m <= last; ++m)
        {
            /* the windows from the prefix sums and the ends (window_int's values), then the rates */
            const unsigned kf = ekf[m], kfn = kf < last ? kf + 1 : kf;
            const double tf_ = etf[m], ff = eff[m];
            const double ufk = uu[kf], ufn = uu[kfn];
            const double fw = pr[kf] - pr[m] + tf_ * ufk + 0.5 * tf_ * ff * (ufn - ufk);
            const unsigned kb = ekb[m], kbn = kb > 0 ? kb - 1 : kb;
            const double tb = etb[m], fb = efb[m];
            const double ubk = uu[kb], ubn = uu[kbn];
            const double bw = pr[m] - pr[kb] + tb * ubk + 0.5 * tb * fb * (ubn - ubk);
            const double u = uu[m], di = smp[m].di[j], kap = kap_j[m];
            oa[m] = di + kap * (fw * inv_t - u) * il;
            ob[m] = di + (2.0 - kap) * (bw * inv_t - u) * il;
        }
    }
    free(pre);
}

/* Phase form: dk[k (p + 1) + j] = d x_k / d(coefficient first + j) at grid point m, from the
 * chain d x_k / d(v, v', v'') in wj and the basis derivatives (plan_chain's sums, in its order;
 * p1 = p + 1, a constant where inlined for the auto degree). */
static inline void chain_dk_p(const double *restrict dxv, const double *restrict d, unsigned p1,
                              double *restrict dk)
{
    for (unsigned k = 0; k < PLAN_ORDERS; ++k)
    {
        const double a0 = dxv[3 * k], a1 = dxv[3 * k + 1], a2 = dxv[3 * k + 2];
        for (unsigned j = 0; j < p1; ++j)
        {
            double acc = 0.0;
            acc += a0 * d[j];
            acc += a1 * d[p1 + j];
            acc += a2 * d[2 * p1 + j];
            dk[k * p1 + j] = acc;
        }
    }
}

static void chain_dk(const plan_t *pb, unsigned m, double *dk)
{
    const unsigned p1 = pb->p + 1;
    const double *dxv = &pb->wj[(size_t)m * PLAN_WJ + 3];
    const double *d = &pb->ders[(size_t)m * PLAN_ORDERS * p1];
    if (p1 == PLAN_AUTO_DEGREE + 1)
    {
        chain_dk_p(dxv, d, PLAN_AUTO_DEGREE + 1, dk);
    }
    else
    {
        chain_dk_p(dxv, d, p1, dk);
    }
}

/* Evaluate every grid point at x (values and, if want_grad, partials). */
static void evaluate(plan_t *pb, const double *x, int want_grad)
{
    const unsigned nx = pb->n_free + 1;
    if (pb->cache_valid >= (want_grad ? 2 : 1) && memcmp(pb->x_cached, x, sizeof(double) * nx) == 0)
    {
        return;
    }
    /* eval_keep (the end polish, which moves a few coefficients only): always with partials,
     * and a point whose coefficients and z are those of the last evaluation keeps its results */
    const int keep = pb->eval_keep && pb->phase && pb->cache_valid == 2 &&
                     memcmp(&pb->x_cached[pb->n_free], &x[pb->n_free], sizeof(double)) == 0;
    want_grad |= pb->eval_keep;
    unsigned nc[SCARA_PLAN_MAX_COEF + 1];
    nc[0] = 0;
    for (unsigned i = 0; keep && i < pb->n_coef; ++i)
    {
        const int free_i = i >= pb->lo && i < pb->lo + pb->n_free;
        nc[i + 1] = nc[i] + (unsigned)(free_i && memcmp(&pb->x_cached[i - pb->lo], &x[i - pb->lo],
                                                        sizeof(double)) != 0);
    }
    plan_set_coef(pb, x);
    double tf = x[pb->n_free] * pb->t_scale;
    pb->eval_status = SCARA_OK;
    if (pb->phase && want_grad && pb->dk == NULL)
    {
        pb->dk = malloc(sizeof(double) * pb->n_pts * PLAN_ORDERS * (pb->p + 1));
    }
    double *dk = pb->phase && want_grad ? pb->dk : NULL;
    for (unsigned m = 0; m < pb->n_pts; ++m)
    {
        if (keep && nc[pb->span[m] + 1] == nc[pb->span[m] - pb->p])
        {
            continue;
        }
        if (pb->phase)
        {
            /* w and, with partials, the chain d x / d(v, v', v'') at this point, once per x */
            double *wj = &pb->wj[(size_t)m * PLAN_WJ], jac[3][3], dxw[4][3], *xs = pb->xs[m];
            plan_phase_w(pb, m, wj, want_grad ? jac : NULL);
            plan_phase_x(pb->gamma_f, pb->pv[m], wj[0], wj[1], wj[2], xs, want_grad ? dxw : NULL);
            xs[1] /= tf;
            xs[2] /= tf * tf;
            xs[3] /= tf * tf * tf;
            for (unsigned k = 0; want_grad && k < PLAN_ORDERS; ++k)
            {
                for (unsigned l = 0; l < 3; ++l)
                {
                    wj[3 + 3 * k + l] = dxw[k][0] * jac[0][l] + dxw[k][1] * jac[1][l] + dxw[k][2] * jac[2][l];
                }
            }
            if (want_grad && dk != NULL)
            {
                chain_dk(pb, m, &dk[(size_t)m * PLAN_ORDERS * (pb->p + 1)]);
            }
        }
        else
        {
            plan_point_x(pb, m, tf, pb->xs[m]);
        }
        if (pb->phase)
        {
            /* gamma is fixed per grid point: the projected model */
            scara_proj_eval(&pb->pm, &pb->proj[m], pb->xs[m][1], pb->xs[m][2], pb->xs[m][3], &pb->smp[m],
                            want_grad ? &pb->grad[m] : NULL);
            continue;
        }
        scara_real_t xr[4] = {pb->xs[m][0], pb->xs[m][1], pb->xs[m][2], pb->xs[m][3]};
        /* gamma may leave [0, gamma_f] by rounding at the ends or during a step */
        xr[0] = xr[0] < 0 ? 0 : (xr[0] > pb->gamma_f ? pb->gamma_f : xr[0]);
        scara_status_t st =
            scara_eval_sample(&pb->jpath, pb->pr->motors, xr, &pb->smp[m], want_grad ? &pb->grad[m] : NULL);
        if (st != SCARA_OK && pb->eval_status == SCARA_OK)
        {
            pb->eval_status = st;
            pb->eval_fail_gamma = xr[0];
        }
    }
    if (pb->phase)
    {
        hold_rates(pb, tf);
    }
    memcpy(pb->x_cached, x, sizeof(double) * nx);
    pb->cache_valid = want_grad ? 2 : 1;
}

/* out[j] += w sum_k g[k] dk[k p1 + j] s[k], j < p1 (plan_chain's phase-form sums). */
static inline void chain_out(const double *restrict dk, unsigned p1, const scara_real_t g[4],
                             const double s[4], double w, double *restrict out)
{
    for (unsigned j = 0; j < p1; ++j)
    {
        double acc = 0.0;
        acc += g[0] * dk[j] * s[0];
        acc += g[1] * dk[p1 + j] * s[1];
        acc += g[2] * dk[2 * p1 + j] * s[2];
        acc += g[3] * dk[3 * p1 + j] * s[3];
        out[j] += w * acc;
    }
}

/* d(quantity)/dx from its partials g[4] w.r.t. (gamma, gamma_d, gamma_dd, gamma_ddd) at grid
 * point m, added to out (length n_free + 1) times w. */
void plan_chain(const plan_t *pb, unsigned m, double tf, const scara_real_t g[4], double w, double *out)
{
    const unsigned n_free = pb->n_free;
    const double z = tf / pb->t_scale;
    const double *d = &pb->ders[(size_t)m * PLAN_ORDERS * (pb->p + 1)];
    unsigned first = pb->span[m] - pb->p;
    /* phase: d x_k / d(v, v', v''), from the evaluation with partials at this x */
    const double *dxv = pb->phase ? &pb->wj[(size_t)m * PLAN_WJ + 3] : NULL;
    /* time form: where gamma has left [0, gamma_f] (an iterate that overshoots the end, with
     * gamma_d < 0 after it) the sample was taken at the clamped gamma, which does not move with
     * x: the value's partial by gamma is not in its derivative */
    const unsigned k0 = !pb->phase && (pb->xs[m][0] < 0.0 || pb->xs[m][0] > pb->gamma_f) ? 1u : 0u;
    if (pb->phase && pb->dk != NULL && pb->cache_valid == 2 && all_free_auto(pb))
    {
        /* every coefficient free, and the inner sums from the evaluation (chain_dk): the same
         * bits as the loop below, in a loop without branches */
        const double s[4] = {1.0, 1.0 / tf, 1.0 / tf / tf, 1.0 / tf / tf / tf};
        chain_out(&pb->dk[(size_t)m * PLAN_ORDERS * (PLAN_AUTO_DEGREE + 1)], PLAN_AUTO_DEGREE + 1, g, s, w,
                  &out[first]);
        return;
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
            for (unsigned k = 0; k < PLAN_ORDERS; ++k)
            {
                double dk = 0.0;
                for (unsigned i = 0; i < 3; ++i)
                {
                    dk += dxv[3 * k + i] * d[i * (pb->p + 1) + j];
                }
                acc += g[k] * dk * scale;
                scale /= tf;
            }
            out[c - pb->lo] += w * acc;
            continue;
        }
        double scale = pb->gamma_f, acc = 0.0;
        for (unsigned k = 0; k < PLAN_ORDERS; ++k)
        {
            acc += k >= k0 ? g[k] * d[k * (pb->p + 1) + j] * scale : 0.0;
            scale /= tf;
        }
        out[c - pb->lo] += w * acc;
    }
    if (pb->phase)
    {
        return; /* the phase form's SLSQP runs hold z (the coefficients carry the scale) */
    }
    /* d x_k / dz = -k x_k / z */
    double dz = 0.0;
    for (unsigned k = 1; k < PLAN_ORDERS; ++k)
    {
        dz -= g[k] * (double)k * pb->xs[m][k] / z;
    }
    out[n_free] += w * dz;
}

double plan_bound(const plan_t *pb, scara_limit_kind_t kind, unsigned j)
{
    return pb->lim.bound[kind][j] * pb->tighten[kind][j];
}

double plan_point_bound(const plan_t *pb, const plan_group_t *g, unsigned m)
{
    const double b = plan_bound(pb, g->kind, g->joint);
    return g->hold && pb->di_local[g->joint] != NULL ? b * pb->di_local[g->joint][m] : b;
}

size_t plan_sample_field(scara_limit_kind_t kind, unsigned joint)
{
    const size_t j = joint;
    switch (kind)
    {
    case SCARA_LIM_U:
        return offsetof(scara_sample_t, u) / sizeof(scara_real_t) + j;
    case SCARA_LIM_I:
        return offsetof(scara_sample_t, i) / sizeof(scara_real_t) + j;
    case SCARA_LIM_DI:
        return offsetof(scara_sample_t, di) / sizeof(scara_real_t) + j;
    case SCARA_LIM_QD:
        return offsetof(scara_sample_t, qd) / sizeof(scara_real_t) + j;
    case SCARA_LIM_QDD:
        return offsetof(scara_sample_t, qdd) / sizeof(scara_real_t) + j;
    case SCARA_LIM_QDDD:
        return offsetof(scara_sample_t, qddd) / sizeof(scara_real_t) + j;
    case SCARA_LIM_Q:
    case SCARA_LIM_I_RMS:
    case SCARA_LIM_COUNT:
        break;
    }
    return offsetof(scara_sample_t, q) / sizeof(scara_real_t) + j;
}

/* The value group g bounds at each point: a field of the samples (offset and stride in reals). */
static size_t group_field(const plan_group_t *g)
{
    return plan_sample_field(g->kind, g->joint);
}

/* What ratio reads of group g, looked up once for a loop over points. */
typedef struct
{
    const scara_real_t *f; /* the sample field (non-held groups), stride in reals */
    size_t stride;
    double c, b;                /* the centre (q only) and plan_bound */
    const double *ha, *hb, *dl; /* held rates and local factors (held groups) */
    int hold, q;
} ratio_src_t;

static ratio_src_t ratio_src(const plan_t *pb, const plan_group_t *g)
{
    const unsigned j = g->joint;
    ratio_src_t r;
    r.f = (const scara_real_t *)pb->smp + group_field(g);
    r.stride = sizeof(scara_sample_t) / sizeof(scara_real_t);
    r.c = pb->lim.centre[j];
    r.b = plan_bound(pb, g->kind, j);
    r.ha = pb->hold_a[j];
    r.hb = pb->hold_b[j];
    r.dl = pb->di_local[j];
    r.hold = g->hold;
    r.q = g->kind == SCARA_LIM_Q;
    return r;
}

/* ratio(pb, g, m) from its source (the same bits: plan_limit_value's field, less the centre for
 * the joint range, and plan_point_bound). */
static inline double ratio_at(const ratio_src_t *r, unsigned m)
{
    if (r->hold)
    {
        return plan_fmax(fabs(r->ha[m]), fabs(r->hb[m])) / (r->dl != NULL ? r->b * r->dl[m] : r->b);
    }
    const double v = r->f[m * r->stride];
    return fabs(r->q ? v - r->c : v) / r->b;
}

/* |value| / bound of group g at grid point m (from the last evaluation). */
static double ratio(const plan_t *pb, const plan_group_t *g, unsigned m)
{
    const double v = g->hold
                         ? plan_fmax(fabs(pb->hold_a[g->joint][m]), fabs(pb->hold_b[g->joint][m]))
                         : fabs(plan_limit_value(&pb->smp[m], g->kind, g->joint, pb->lim.centre[g->joint]));
    return v / plan_point_bound(pb, g, m);
}

/* out += wt * d(ratio of g at m) / dx. */
static void ratio_grad(const plan_t *pb, const plan_group_t *g, unsigned m, double wt, double *out)
{
    const double tf = pb->x_cached[pb->n_free] * pb->t_scale;
    const unsigned j = g->joint;
    const double inv = wt / plan_point_bound(pb, g, m);
    if (!g->hold)
    {
        /* |v| is smooth where it matters: a block near its limit is far from v = 0 */
        const double sign = plan_limit_value(&pb->smp[m], g->kind, j, pb->lim.centre[j]) < 0 ? -1.0 : 1.0;
        plan_chain(pb, m, tf, plan_limit_grad(&pb->grad[m], g->kind, j), sign * inv, out);
        return;
    }
    /* the larger of the two held rates: dI + (int U / T - U) / L */
    const int fwd = fabs(pb->hold_a[j][m]) >= fabs(pb->hold_b[j][m]);
    const double val = fwd ? pb->hold_a[j][m] : pb->hold_b[j][m];
    const double sg = (val < 0 ? -1.0 : 1.0) * inv;
    const double kap = fwd ? hold_kappa(pb, j, m) : 2.0 - hold_kappa(pb, j, m);
    plan_chain(pb, m, tf, pb->grad[m].di[j], sg, out);
    plan_chain(pb, m, tf, pb->grad[m].u[j], -sg * kap * pb->hold_il[j], out);
    const double win =
        window_int(pb, j, m, fwd ? 1 : -1, sg * kap * pb->hold_il[j] / pb->opts->table_dt, out);
    /* kappa moves with the point's time tm[m] = sum of the segments before it (the period-end
     * rate's factor 2 - kappa the other way) */
    /* (once R t / L > 40, exp(-R t / L) < 5e-18: kappa is settled to the last bit, and the loop
     * over the segments before the point would add nothing) */
    const double at = pb->hold_a_rl[j] * pb->tm[m];
    const double dkap = at < 40.0 ? (pb->hold_k[j] - 1.0) * pb->hold_a_rl[j] * exp(-at) : 0.0;
    const double ft =
        sg * (fwd ? dkap : -dkap) * (win / pb->opts->table_dt - pb->smp[m].u[j]) * pb->hold_il[j];
    for (unsigned i = 0; ft != 0.0 && i < m; ++i)
    {
        seg_grad(pb, i, tf, ft, out);
    }
}

/* The peak of group g's ratio in block b: its largest point arg and (phase form) the parabola
 * through it and its neighbours, so that the constraint follows the continuous maximum between
 * grid points and changes smoothly when the largest point moves to a neighbour; lw receives
 * the parabola's (Lagrange) weights at the vertex on the points arg - 1, arg, arg + 1, whose
 * gradients so combined are the peak's (at the vertex the parabola's slope is zero). */
static double block_peak(const plan_t *pb, const ratio_src_t *src, unsigned b, unsigned *arg_out,
                         double lw[3])
{
    const unsigned m0 = b * pb->block, m1 = m0 + pb->block < pb->n_pts ? m0 + pb->block : pb->n_pts;
    unsigned arg = m0;
    double best = -INFINITY;
    for (unsigned m = m0; m < m1; ++m)
    {
        const double v = ratio_at(src, m);
        if (v > best)
        {
            best = v;
            arg = m;
        }
    }
    lw[0] = lw[2] = 0.0;
    lw[1] = 1.0;
    *arg_out = arg;
    if (!pb->phase || arg == 0 || arg + 1 >= pb->n_pts || pb->point_rows)
    {
        return best;
    }
    const double rm = ratio_at(src, arg - 1), rp = ratio_at(src, arg + 1);
    const double b1 = 0.5 * (rp - rm), c2 = 0.5 * (rp + rm) - best;
    if (c2 < 0.0 && rm <= best && rp <= best)
    {
        const double sv = -b1 / (2.0 * c2); /* in [-1/2, 1/2] */
        lw[0] = 0.5 * sv * (sv - 1.0);
        lw[1] = 1.0 - sv * sv;
        lw[2] = 0.5 * sv * (sv + 1.0);
        return best - b1 * b1 / (4.0 * c2);
    }
    return best;
}

/* Phase form: phase_b of the point last evaluated, from its w (plan_phase_w's w[0] is
 * plan_phase_w0's value bit for bit: the same sum, then sqrt). */
static double evaluated_b(const plan_t *pb)
{
    double b = 0.0;
    for (unsigned m = 0; m < pb->n_pts; ++m)
    {
        b += pb->weight[m] / pb->wj[(size_t)m * PLAN_WJ];
    }
    return b;
}

/* c(x) <= 0: per group and block the largest |v| / bound - 1, then RMS, then (time form)
 * gamma_d >= 0. */
void plan_constraints(unsigned m_con, double *result, unsigned n, const double *x, double *grad, void *data)
{
    plan_t *pb = data;
    evaluate(pb, x, grad != NULL);
    if (grad != NULL)
    {
        memset(grad, 0, sizeof(double) * m_con * n);
    }
    unsigned c = 0;
    double worst = -INFINITY;
    const int agg = pb->phase && !pb->select_all && pb->blk_mask != NULL;
    const unsigned n_use = agg ? pb->n_sel_blk : pb->select_all ? pb->n_pairs : pb->n_sel;
    /* each group's source, looked up once for every block */
    ratio_src_t src[PLAN_MAX_GROUPS];
    for (unsigned gi = 0; gi < pb->n_groups; ++gi)
    {
        src[gi] = ratio_src(pb, &pb->groups[gi]);
    }
    for (unsigned q = 0; q < n_use; ++q, ++c)
    {
        /* one (group, block) pair, or (aggregated) the largest of the selected groups' peaks
         * in one block */
        unsigned gi_best = 0, arg_best = 0;
        double best = -INFINITY, lw_best[3] = {0.0, 1.0, 0.0};
        const unsigned b = agg ? pb->sel_blk[q] : (pb->select_all ? q : pb->sel[q]) % pb->n_blocks;
        for (unsigned gi = 0; gi < pb->n_groups; ++gi)
        {
            if (agg ? !(pb->blk_mask[b] >> gi & 1u) : gi != (pb->select_all ? q : pb->sel[q]) / pb->n_blocks)
            {
                continue;
            }
            unsigned arg;
            double lw[3];
            const double v = block_peak(pb, &src[gi], b, &arg, lw);
            if (v > best)
            {
                best = v;
                gi_best = gi;
                arg_best = arg;
                memcpy(lw_best, lw, sizeof lw);
            }
        }
        result[c] = best - 1.0;
        worst = plan_fmax(worst, best - 1.0);
        for (unsigned k = 0; grad != NULL && k < 3; ++k)
        {
            if (lw_best[k] != 0.0)
            {
                ratio_grad(pb, &pb->groups[gi_best], arg_best + k - 1, lw_best[k], &grad[(size_t)c * n]);
            }
        }
    }
    for (unsigned r = 0; r < pb->n_rms; ++r, ++c)
    {
        /* mean of I^2 over time: A / B with A = int I^2 / w dxi, B = int 1 / w dxi (phase form;
         * w = 1 in the time form, where the grid is uniform in time) */
        unsigned j = pb->rms_joint[r];
        double b = plan_bound(pb, SCARA_LIM_I_RMS, j), inv = 1.0 / (b * b), acc = 0.0, bsum = 0.0;
        for (unsigned m = 0; m < pb->n_pts; ++m)
        {
            double i = pb->smp[m].i[j], w[3] = {1.0, 0.0, 0.0};
            if (pb->phase)
            {
                w[0] = pb->wj[(size_t)m * PLAN_WJ];
            }
            acc += pb->weight[m] * i * i / w[0];
            bsum += pb->weight[m] / w[0];
        }
        result[c] = acc / bsum * inv - 1.0;
        if (grad != NULL && pb->phase && pb->dk != NULL && pb->cache_valid == 2 && all_free_auto(pb))
        {
            /* the loop below with plan_chain's fast path inlined (the same bits) */
            double *gr = &grad[(size_t)c * n];
            const double tf = pb->x_cached[pb->n_free] * pb->t_scale;
            const double s4[4] = {1.0, 1.0 / tf, 1.0 / tf / tf, 1.0 / tf / tf / tf};
            const unsigned p1 = PLAN_AUTO_DEGREE + 1;
            for (unsigned m = 0; m < pb->n_pts; ++m)
            {
                const double i = pb->smp[m].i[j], w0 = pb->wj[(size_t)m * PLAN_WJ];
                const unsigned first = pb->span[m] - PLAN_AUTO_DEGREE;
                chain_out(&pb->dk[(size_t)m * PLAN_ORDERS * p1], p1, pb->grad[m].i[j], s4,
                          2.0 * pb->weight[m] * i / w0 / bsum * inv, &gr[first]);
                const double coeff =
                    -pb->weight[m] / (2.0 * w0 * w0 * w0) * (i * i - acc / bsum) / bsum * inv;
                axpy_p(&gr[first], coeff, &pb->ders[(size_t)m * PLAN_ORDERS * p1], p1);
            }
        }
        else if (grad != NULL)
        {
            double *gr = &grad[(size_t)c * n];
            for (unsigned m = 0; m < pb->n_pts; ++m)
            {
                double i = pb->smp[m].i[j], w[3] = {1.0, 0.0, 0.0};
                if (pb->phase)
                {
                    w[0] = pb->wj[(size_t)m * PLAN_WJ];
                }
                plan_chain(pb, m, pb->x_cached[pb->n_free] * pb->t_scale, pb->grad[m].i[j],
                           2.0 * pb->weight[m] * i / w[0] / bsum * inv, gr);
                if (pb->phase)
                {
                    /* through 1/w in A and B: d(A/B) = (dA - (A/B) dB) / B, dw/dc = N / (2 w) */
                    const double *d = &pb->ders[(size_t)m * PLAN_ORDERS * (pb->p + 1)];
                    unsigned first = pb->span[m] - pb->p;
                    double coeff =
                        -pb->weight[m] / (2.0 * w[0] * w[0] * w[0]) * (i * i - acc / bsum) / bsum * inv;
                    if (all_free_auto(pb))
                    {
                        axpy_p(&gr[first], coeff, d, PLAN_AUTO_DEGREE + 1);
                        continue;
                    }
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
                const double *d = &pb->ders[(size_t)arg * PLAN_ORDERS * (pb->p + 1)];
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
    /* tf of x: phase_b's sum from the evaluation's w (the same bits as plan_phase_w0's) */
    double t_x = NAN;
    if (grad != NULL && (pb->cand != NULL || pb->opts->progress != NULL))
    {
        t_x = pb->phase ? x[pb->n_free] * evaluated_b(pb) : plan_motion_time(pb, x);
    }
    if (grad != NULL && pb->cand != NULL && pb->eval_status == SCARA_OK)
    {
        double score = t_x * (1.0 + (worst > 0.0 ? worst : 0.0));
        if (worst < 0.05 && score < pb->cand_score)
        {
            pb->cand_score = score;
            memcpy(pb->cand, x, sizeof(double) * n);
        }
    }
    if (pb->opts->progress != NULL && grad != NULL)
    {
        scara_plan_progress_t pr = {pb->evals, pb->round, t_x * pb->t_scale, worst};
        pb->opts->progress(pb->opts->progress_ctx, &pr);
    }
}

/* Phase form: B = integral of dxi / w over [0, 1] on the grid (trapezoid), so tf = z t_scale B,
 * and, if grad is not NULL, dB / dx for the free coefficients. */
static double phase_b(plan_t *pb, const double *x, double *grad, const double *wj)
{
    plan_set_coef(pb, x);
    double b = 0.0;
    for (unsigned m = 0; m < pb->n_pts; ++m)
    {
        /* w from the evaluation at x when there is one (plan_phase_w's w is plan_phase_w0's) */
        const double w[1] = {wj != NULL ? wj[(size_t)m * PLAN_WJ] : plan_phase_w0(pb, m)};
        b += pb->weight[m] / w[0];
        if (grad != NULL)
        {
            const double *d = &pb->ders[(size_t)m * PLAN_ORDERS * (pb->p + 1)];
            unsigned first = pb->span[m] - pb->p;
            if (all_free_auto(pb))
            {
                /* the loop below without its branches, the same bits */
                double *gr = &grad[first];
                const double h = 0.5 * pb->weight[m], w3 = w[0] * w[0] * w[0];
                for (unsigned j = 0; j <= PLAN_AUTO_DEGREE; ++j)
                {
                    gr[j] -= h * d[j] / w3;
                }
                continue;
            }
            for (unsigned j = 0; j <= pb->p; ++j)
            {
                unsigned c = first + j;
                if (c >= pb->lo && c < pb->lo + pb->n_free)
                {
                    grad[c - pb->lo] -= 0.5 * pb->weight[m] * d[j] / (w[0] * w[0] * w[0]);
                }
            }
        }
    }
    return b;
}

/* tf in units of t_scale. */
double plan_motion_time(plan_t *pb, const double *x)
{
    return pb->phase ? x[pb->n_free] * phase_b(pb, x, NULL, NULL) : x[pb->n_free];
}

double plan_objective(unsigned n, const double *x, double *grad, void *data)
{
    plan_t *pb = data;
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
    /* SLSQP asks for the constraints at the same point right after (with partials iff it asks
     * for them here): evaluate it now, and take w from it */
    evaluate(pb, x, grad != NULL);
    double b = phase_b(pb, x, grad, pb->wj);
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

/* evaluate(pb, x, 0) of the phase form, the same bits, doing less: the last evaluation is
 * reused when x is the point it was made at (as evaluate does); a point whose coefficients
 * and time scale are those of the last values evaluation keeps its samples (a repair sweep
 * lowers some coefficients only); and w, w', w'' and the motion before the time scale (x_k
 * tf^k) of every point are kept for the coefficients, so that a search in z alone (refine_z,
 * tight_z) evaluates the model and the held rates only. */
static void evaluate_values(plan_t *pb, const double *x)
{
    const unsigned nx = pb->n_free + 1, p = pb->p;
    /* (not after an evaluation with partials: scara_proj_eval's contact terms take another path) */
    const int prev = pb->cache_valid == 1;
    if (prev && memcmp(pb->x_cached, x, sizeof(double) * nx) == 0)
    {
        return;
    }
    if (pb->gv_raw == NULL)
    {
        pb->gv_raw = malloc(sizeof(double) * PLAN_GV * pb->n_pts);
        pb->gv_valid = 0;
        if (pb->gv_raw == NULL)
        {
            evaluate(pb, x, 0);
            return;
        }
    }
    plan_set_coef(pb, x);
    /* per coefficient, how many before it differ from the last evaluation (nc) and from the
     * kept motion's (ng): the points on coefficients first..first + p with no difference */
    unsigned nc[SCARA_PLAN_MAX_COEF + 1], ng[SCARA_PLAN_MAX_COEF + 1];
    const int same_z = prev && memcmp(&pb->x_cached[pb->n_free], &x[pb->n_free], sizeof(double)) == 0;
    nc[0] = ng[0] = 0;
    for (unsigned i = 0; i < pb->n_coef; ++i)
    {
        const int free_i = i >= pb->lo && i < pb->lo + pb->n_free;
        const int dc =
            !same_z || (free_i && memcmp(&pb->x_cached[i - pb->lo], &x[i - pb->lo], sizeof(double)) != 0);
        const int dg = !pb->gv_valid || memcmp(&pb->gv_coef[i], &pb->coef[i], sizeof(double)) != 0;
        nc[i + 1] = nc[i] + (unsigned)dc;
        ng[i + 1] = ng[i] + (unsigned)dg;
    }
    const double tf = x[pb->n_free] * pb->t_scale;
    int gv_all = 1;
    pb->eval_status = SCARA_OK;
    for (unsigned m = 0; m < pb->n_pts; ++m)
    {
        const unsigned first = pb->span[m] - p;
        const int kept = ng[first + p + 1] == ng[first];
        if (nc[first + p + 1] == nc[first])
        {
            gv_all &= kept; /* its samples, w and xs are the last evaluation's */
            continue;
        }
        double *wj = &pb->wj[(size_t)m * PLAN_WJ], *xs = pb->xs[m], *raw = &pb->gv_raw[(size_t)m * PLAN_GV];
        if (!kept)
        {
            plan_phase_w(pb, m, raw, NULL);
            plan_phase_x(pb->gamma_f, pb->pv[m], raw[0], raw[1], raw[2], raw + 3, NULL);
        }
        wj[0] = raw[0];
        wj[1] = raw[1];
        wj[2] = raw[2];
        xs[0] = raw[3];
        xs[1] = raw[4] / tf;
        xs[2] = raw[5] / (tf * tf);
        xs[3] = raw[6] / (tf * tf * tf);
        scara_proj_eval(&pb->pm, &pb->proj[m], xs[1], xs[2], xs[3], &pb->smp[m], NULL);
    }
    memcpy(pb->gv_coef, pb->coef, sizeof(double) * pb->n_coef);
    pb->gv_valid = gv_all;
    hold_rates(pb, tf);
    memcpy(pb->x_cached, x, sizeof(double) * nx);
    pb->cache_valid = 1;
}

/* ratio(pb, g, m) at every point m into r (the same bits). */
static void group_ratios(const plan_t *pb, const plan_group_t *g, double *r)
{
    const size_t stride = sizeof(scara_sample_t) / sizeof(scara_real_t);
    const unsigned j = g->joint;
    const double b = plan_bound(pb, g->kind, j);
    if (g->hold)
    {
        const double *ha = pb->hold_a[j], *hb = pb->hold_b[j], *dl = pb->di_local[j];
        for (unsigned m = 0; m < pb->n_pts; ++m)
        {
            r[m] = plan_fmax(fabs(ha[m]), fabs(hb[m])) / (dl != NULL ? b * dl[m] : b);
        }
        return;
    }
    const scara_real_t *f = (const scara_real_t *)pb->smp + group_field(g);
    const double c = g->kind == SCARA_LIM_Q ? pb->lim.centre[j] : 0.0;
    for (unsigned m = 0; m < pb->n_pts; ++m)
    {
        const double v = f[m * stride];
        r[m] = fabs(g->kind == SCARA_LIM_Q ? v - c : v) / b;
    }
}

/* The largest of plan_constraints' results with every pair selected (phase form, the model
 * evaluated at x): the same ratios, block peaks and RMS, in a loop per group with its bound and
 * value looked up once (the same bits: max is exact). */
static double grid_worst(const plan_t *pb)
{
    double worst = -INFINITY;
    double *r = malloc(sizeof(double) * pb->n_pts);
    if (r == NULL)
    {
        return INFINITY;
    }
    for (unsigned gi = 0; gi < pb->n_groups; ++gi)
    {
        group_ratios(pb, &pb->groups[gi], r);
        for (unsigned bl = 0; bl < pb->n_blocks; ++bl)
        {
            /* block_peak on r */
            const unsigned m0 = bl * pb->block, m1 = m0 + pb->block < pb->n_pts ? m0 + pb->block : pb->n_pts;
            unsigned arg = m0;
            double best = -INFINITY;
            for (unsigned m = m0; m < m1; ++m)
            {
                if (r[m] > best)
                {
                    best = r[m];
                    arg = m;
                }
            }
            if (arg > 0 && arg + 1 < pb->n_pts)
            {
                const double rm = r[arg - 1], rp = r[arg + 1];
                const double b1 = 0.5 * (rp - rm), c2 = 0.5 * (rp + rm) - best;
                if (c2 < 0.0 && rm <= best && rp <= best)
                {
                    best = best - b1 * b1 / (4.0 * c2);
                }
            }
            worst = best - 1.0 > worst ? best - 1.0 : worst;
        }
    }
    free(r);
    for (unsigned k = 0; k < pb->n_rms; ++k)
    {
        /* plan_constraints' RMS */
        unsigned j = pb->rms_joint[k];
        double b = plan_bound(pb, SCARA_LIM_I_RMS, j), inv = 1.0 / (b * b), acc = 0.0, bsum = 0.0;
        for (unsigned m = 0; m < pb->n_pts; ++m)
        {
            double i = pb->smp[m].i[j], w[3] = {pb->wj[(size_t)m * PLAN_WJ], 0.0, 0.0};
            acc += pb->weight[m] * i * i / w[0];
            bsum += pb->weight[m] / w[0];
        }
        const double v = acc / bsum * inv - 1.0;
        worst = v > worst ? v : worst;
    }
    return worst;
}

/* Largest violation on the optimisation grid (values only): max over groups, RMS. */
double plan_grid_violation(plan_t *pb, const double *x)
{
    if (pb->phase)
    {
        evaluate_values(pb, x);
        if (pb->eval_status == SCARA_OK)
        {
            return grid_worst(pb);
        }
    }
    return plan_grid_violation_fresh(pb, x);
}

double plan_grid_violation_fresh(plan_t *pb, const double *x)
{
    double *res = malloc(sizeof(double) * pb->n_con);
    if (res == NULL)
    {
        return INFINITY;
    }
    pb->cache_valid = 0;
    pb->select_all = 1;
    plan_constraints(pb->n_con, res, pb->n_free + 1, x, NULL, pb);
    pb->select_all = 0;
    double worst = -INFINITY;
    for (unsigned k = 0; k < pb->n_con; ++k)
    {
        worst = res[k] > worst ? res[k] : worst;
    }
    free(res);
    return worst;
}

/* How a quantity scales with v at a point when v is scaled there (gamma_d ~ v^(1/2), gamma_dd
 * ~ v, gamma_ddd ~ v^(3/2)): the exponent that undoes an excess r by v / r^alpha. */
static double group_alpha(const plan_group_t *g)
{
    switch (g->kind)
    {
    case SCARA_LIM_QD:
        return 2.0;
    case SCARA_LIM_DI:
    case SCARA_LIM_QDDD:
        return 2.0 / 3.0;
    case SCARA_LIM_Q:
        return 0.0;
    case SCARA_LIM_U: /* mostly R I where it binds */
    case SCARA_LIM_I:
    case SCARA_LIM_QDD:
    case SCARA_LIM_I_RMS:
    case SCARA_LIM_COUNT:
        break;
    }
    return 1.0;
}

/* plan_point_worst of the phase form (the same bits): evaluate_values, then each group's
 * ratios in one loop, taken in the groups' order at every point as the loop below does. */
static void point_worst_values(plan_t *pb, const double *x, double *r, double *alpha)
{
    evaluate_values(pb, x);
    double *v = malloc(sizeof(double) * pb->n_pts);
    for (unsigned m = 0; m < pb->n_pts; ++m)
    {
        r[m] = 0.0;
        alpha[m] = 1.0;
    }
    for (unsigned gi = 0; gi < pb->n_groups; ++gi)
    {
        const plan_group_t *g = &pb->groups[gi];
        const double a = group_alpha(g);
        if (v != NULL)
        {
            group_ratios(pb, g, v);
        }
        for (unsigned m = 0; m < pb->n_pts; ++m)
        {
            const double q = v != NULL ? v[m] : ratio(pb, g, m);
            if (q > r[m])
            {
                r[m] = q;
                alpha[m] = a;
            }
        }
    }
    free(v);
}

void plan_point_worst(plan_t *pb, const double *x, double *r, double *alpha)
{
    if (pb->phase)
    {
        point_worst_values(pb, x, r, alpha);
        return;
    }
    pb->cache_valid = 0;
    evaluate(pb, x, 0);
    for (unsigned m = 0; m < pb->n_pts; ++m)
    {
        r[m] = 0.0;
        alpha[m] = 1.0;
        for (unsigned gi = 0; gi < pb->n_groups; ++gi)
        {
            const double v = ratio(pb, &pb->groups[gi], m);
            if (v > r[m])
            {
                r[m] = v;
                alpha[m] = group_alpha(&pb->groups[gi]);
            }
        }
    }
}

/* Add to the selection the blocks whose value at x reaches PLAN_SELECT_FRACTION of the limit. */
void plan_mark_blocks(plan_t *pb, const double *x)
{
    evaluate(pb, x, 0);
    for (unsigned pair = 0; pair < pb->n_pairs; ++pair)
    {
        const unsigned gi = pair / pb->n_blocks, b = pair % pb->n_blocks;
        const plan_group_t *g = &pb->groups[gi];
        unsigned m0 = b * pb->block, m1 = m0 + pb->block < pb->n_pts ? m0 + pb->block : pb->n_pts;
        double best = -INFINITY;
        for (unsigned m = m0; m < m1; ++m)
        {
            best = plan_fmax(best, ratio(pb, g, m));
        }
        /* near the ends the start is least like the optimum (it rises there from a cap, and
         * the current's ramp decides): every limit applies from the start */
        const double end = PLAN_END_SELECT;
        const int at_end = pb->phase && (pb->xi[m0] < end || pb->xi[m1 - 1] > 1.0 - end);
        if (best >= PLAN_SELECT_FRACTION || (at_end && best > 0.0))
        {
            pb->mask[pair] = 1;
        }
    }
}

unsigned plan_mark_runaway(plan_t *pb, double above)
{
    unsigned n = 0;
    for (unsigned pair = 0; pair < pb->n_pairs; ++pair)
    {
        const unsigned gi = pair / pb->n_blocks, b = pair % pb->n_blocks;
        if (pb->mask[pair] || (pb->blk_mask != NULL && (pb->blk_mask[b] >> gi & 1u)))
        {
            continue; /* seen by the run */
        }
        const plan_group_t *g = &pb->groups[gi];
        const unsigned m0 = b * pb->block, m1 = m0 + pb->block < pb->n_pts ? m0 + pb->block : pb->n_pts;
        for (unsigned m = m0; m < m1; ++m)
        {
            if (ratio(pb, g, m) > above)
            {
                pb->mask[pair] = 1;
                ++n;
                break;
            }
        }
    }
    return n;
}

/* The blocks for the next solve: those marked at x or before in this round. Returns the
 * constraint count SLSQP will see. */
unsigned plan_select_blocks(plan_t *pb, const double *x)
{
    plan_mark_blocks(pb, x);
    pb->n_sel = 0;
    for (unsigned pair = 0; pair < pb->n_pairs; ++pair)
    {
        if (pb->mask[pair])
        {
            pb->sel[pb->n_sel++] = pair;
        }
    }
    free(pb->blk_mask);
    free(pb->sel_blk);
    pb->blk_mask = NULL;
    pb->sel_blk = NULL;
    pb->n_sel_blk = 0;
    if (pb->phase)
    {
        /* one constraint per block: the largest of its selected groups' peaks (the optimum has
         * about one active constraint per coefficient; per (group, block) SLSQP's subproblem
         * would be several times larger for the same information) */
        pb->blk_mask = calloc(pb->n_blocks, sizeof(uint32_t));
        pb->sel_blk = malloc(sizeof(unsigned) * pb->n_blocks);
        if (pb->blk_mask == NULL || pb->sel_blk == NULL)
        {
            free(pb->blk_mask);
            free(pb->sel_blk);
            pb->blk_mask = NULL;
            pb->sel_blk = NULL;
            return pb->n_sel + pb->n_rms;
        }
        for (unsigned q = 0; q < pb->n_sel; ++q)
        {
            pb->blk_mask[pb->sel[q] % pb->n_blocks] |= 1u << (pb->sel[q] / pb->n_blocks);
        }
        for (unsigned b = 0; b < pb->n_blocks; ++b)
        {
            if (pb->blk_mask[b] != 0)
            {
                pb->sel_blk[pb->n_sel_blk++] = b;
            }
        }
        return pb->n_sel_blk + pb->n_rms;
    }
    return pb->n_sel + pb->n_rms + (pb->phase ? 0 : pb->n_blocks);
}
