/* plan_phase.c: the phase-plane start of the auto method.
 *
 * On the optimisation grid (gamma_m = gamma_f P7(xi_m)), with gamma_ddd set to 0, every limited
 * quantity is affine in gamma_dd at a given gamma_d (scara_proj.h), so each limit bounds
 * gamma_dd to an interval. The fastest motion under those second-order limits follows from
 * the velocity-squared profile u = gamma_d^2 (Pham 2014; Verscheure et al. 2009): its upper
 * bound (the maximum-velocity curve, where the interval closes), a forward pass at the
 * largest gamma_dd and a backward pass at the smallest. That profile becomes xi_dot^2 =
 * (gamma_d / (gamma_f P7'))^2, capped near both ends where it grows like 1/xi (there the
 * third-order limits decide: gamma_dd cannot jump), and its square v is fitted in least squares
 * by the degree-5 B-spline. The stretch in time that makes it feasible follows in the caller. */
#include "plan_internal.h"

#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#define END_CAP_INTERVALS 2.0  /* the cap near the ends reaches this many knot intervals in */
#define U_TOL             1e-4 /* relative resolution of the maximum-velocity curve */
#define START_PASSES      4u   /* profile and fit, with the limits lowered where the fit exceeds them */
#define START_DONE        0.02 /* a fit within 2 % of every limit is kept as it is */

/* The limits accel_bounds applies (not the held rate; the phase form has no joint range): where each value
 * is in a sample (in reals) and its bound, looked up once per pass. */
typedef struct
{
    unsigned n;
    size_t off[PLAN_MAX_GROUPS];
    double bound[PLAN_MAX_GROUPS];
} accel_limits_t;

static void accel_limits(const plan_t *pb, accel_limits_t *al)
{
    al->n = 0;
    for (unsigned g = 0; g < pb->n_groups; ++g)
    {
        const scara_limit_kind_t kind = pb->groups[g].kind;
        const unsigned j = pb->groups[g].joint;
        if (pb->groups[g].hold)
        {
            continue;
        }
        al->off[al->n] = plan_sample_field(kind, j);
        al->bound[al->n++] = plan_bound(pb, kind, j);
    }
}

/* The interval [lo, hi] of gamma_dd that meets every limit, each scaled by f, at grid point m
 * moving at gd (gamma_ddd = 0; the joint range and the RMS are not in it). 0 if empty. The
 * values are plan_limit_value's (centre 0: the range is not among them). */
static int accel_bounds(const plan_t *pb, const accel_limits_t *al, const scara_proj_point_t *pp, double gd,
                        double f, double *lo, double *hi)
{
    scara_sample_t s0, s1;
    scara_proj_eval_pair(&pb->pm, pp, gd, 0.0, 1.0, 0.0, &s0, &s1);
    const scara_real_t *r0 = (const scara_real_t *)&s0, *r1 = (const scara_real_t *)&s1;
    double l = -INFINITY, h = INFINITY;
    for (unsigned g = 0; g < al->n; ++g)
    {
        const double b = f * al->bound[g];
        const double v0 = r0[al->off[g]];
        const double a = r1[al->off[g]] - v0;
        if (fabs(a) <= 1e-12 * (fabs(v0) + b))
        {
            if (fabs(v0) > b)
            {
                return 0;
            }
            continue;
        }
        double x0 = (-b - v0) / a, x1 = (b - v0) / a;
        if (a < 0.0)
        {
            const double t = x0;
            x0 = x1;
            x1 = t;
        }
        l = fmax(l, x0);
        h = fmin(h, x1);
    }
    *lo = l;
    *hi = h;
    return l <= h;
}

/* The largest u = gamma_d^2 at grid point m for which some gamma_dd meets every limit
 * (bisection; the feasible speeds are taken to be an interval from rest). */
static double max_velocity_sq(const plan_t *pb, const accel_limits_t *al, const scara_proj_point_t *m,
                              double f, double u_guess)
{
    double lo, hi;
    if (!accel_bounds(pb, al, m, 0.0, f, &lo, &hi))
    {
        return 0.0;
    }
    double u_lo = 0.0, u_hi = u_guess > 0.0 ? u_guess : 1.0;
    while (accel_bounds(pb, al, m, sqrt(u_hi), f, &lo, &hi))
    {
        u_lo = u_hi;
        u_hi *= 4.0;
        if (u_hi > 1e12)
        {
            return u_hi;
        }
    }
    while (u_hi - u_lo > U_TOL * u_hi)
    {
        const double mid = 0.5 * (u_lo + u_hi);
        if (accel_bounds(pb, al, m, sqrt(mid), f, &lo, &hi))
        {
            u_lo = mid;
        }
        else
        {
            u_hi = mid;
        }
    }
    return u_lo;
}

typedef struct
{
    unsigned n;                    /* points of the pass: every stride-th grid point and the last */
    unsigned *pt;                  /* their grid indices */
    const scara_proj_point_t **pp; /* their projected coefficients */
    double *s, *xi, *u, *mvc, *target, *f, *r;
} pass_t;

/* The velocity-squared profile under the limits scaled by f: the maximum-velocity curve, then
 * forward at the largest acceleration and backward at the smallest, both under the curve. */
static void topp(const plan_t *pb, pass_t *ps)
{
    const unsigned n = ps->n;
    accel_limits_t al;
    accel_limits(pb, &al);
    double guess = 1.0;
    for (unsigned k = 0; k < n; ++k)
    {
        ps->mvc[k] = max_velocity_sq(pb, &al, ps->pp[k], ps->f[k], guess);
        guess = ps->mvc[k] > 0.0 ? ps->mvc[k] : guess;
    }
    ps->u[0] = 0.0;
    for (unsigned k = 0; k + 1 < n; ++k)
    {
        double lo, hi;
        const double ds = ps->s[k + 1] - ps->s[k];
        const double acc = accel_bounds(pb, &al, ps->pp[k], sqrt(ps->u[k]), ps->f[k], &lo, &hi) ? hi : 0.0;
        ps->u[k + 1] = fmin(ps->mvc[k + 1], fmax(0.0, ps->u[k] + 2.0 * ds * acc));
    }
    ps->u[n - 1] = 0.0;
    for (unsigned k = n - 1; k-- > 0;)
    {
        double lo, hi;
        const double ds = ps->s[k + 1] - ps->s[k];
        const double dec =
            accel_bounds(pb, &al, ps->pp[k + 1], sqrt(ps->u[k + 1]), ps->f[k + 1], &lo, &hi) ? lo : 0.0;
        ps->u[k] = fmin(ps->u[k], fmax(0.0, ps->u[k + 1] - 2.0 * ds * dec));
    }
}

/* v = xi_dot^2 = (gamma_d / (gamma_f P7'))^2 of the profile, capped near the ends (a ramp
 * from a quarter of the value END_CAP_INTERVALS knot intervals in), fitted by the B-spline into
 * coef. 0 if degenerate. */
static int fit_profile(plan_t *pb, pass_t *ps, double *coef)
{
    const unsigned n = ps->n;
    const double xc = END_CAP_INTERVALS / (double)(pb->n_coef - pb->p);
    unsigned kc = 0;
    while (kc < n && ps->xi[kc] < xc)
    {
        ++kc;
    }
    double peak = 0.0;
    for (unsigned k = 0; k < n; ++k)
    {
        const double dp = pb->gamma_f * pb->pv[ps->pt[k]][1];
        ps->target[k] = dp > 0.0 ? ps->u[k] / (dp * dp) : 0.0;
        peak = fmax(peak, ps->target[k]);
    }
    if (!(peak > 0.0) || kc == 0 || 2 * kc >= n)
    {
        return 0;
    }
    const double v_start = ps->target[kc], v_end = ps->target[n - 1 - kc];
    for (unsigned k = 0; k < kc; ++k)
    {
        const double r = ps->xi[k] / xc;
        ps->target[k] = v_start * (0.25 + 0.75 * r);
        ps->target[n - 1 - k] = v_end * (0.25 + 0.75 * r);
    }
    return plan_fit_spline(pb, n, ps->xi, ps->target, NULL, 0, coef) && coef[0] > 0.0;
}

/* x (coefficients, z) from fitted coefficients: v in units of its first one, z carrying that
 * scale (xi_dot = sqrt(v) / (z t_scale)). */
static void to_decision(plan_t *pb, const double *coef, double *x)
{
    const double c0 = coef[0];
    for (unsigned i = 0; i < pb->n_coef; ++i)
    {
        pb->coef[i] = fmax(coef[i] / c0, PLAN_V_MIN);
    }
    for (unsigned i = 0; i < pb->n_free; ++i)
    {
        x[i] = pb->coef[pb->lo + i];
    }
    x[pb->n_free] = 1.0 / (sqrt(c0) * pb->t_scale);
    /* the fixed coefficients changed too, and the evaluation caches key on x alone */
    pb->cache_valid = 0;
    pb->gv_valid = 0;
}

/* Largest |value| / bound of x over the limits at each pass point, into ps->r; the maximum. */
static double ratios(plan_t *pb, pass_t *ps, const double *x)
{
    plan_set_coef(pb, x);
    const double tf = x[pb->n_free] * pb->t_scale;
    double worst = 0.0;
    for (unsigned k = 0; k < ps->n; ++k)
    {
        const unsigned m = ps->pt[k];
        double xm[4];
        scara_sample_t smp;
        plan_point_x(pb, m, tf, xm);
        scara_proj_eval(&pb->pm, &pb->proj[m], xm[1], xm[2], xm[3], &smp, NULL);
        ps->r[k] = 0.0;
        for (unsigned g = 0; g < pb->n_groups; ++g)
        {
            const scara_limit_kind_t kind = pb->groups[g].kind;
            const unsigned j = pb->groups[g].joint;
            if (!pb->groups[g].hold)
            {
                ps->r[k] = fmax(ps->r[k], fabs(plan_limit_value(&smp, kind, j, 0.0)) /
                                              plan_point_bound(pb, &pb->groups[g], m));
            }
        }
        worst = fmax(worst, ps->r[k]);
    }
    return worst;
}

int plan_phase_start(plan_t *pb, double *x, unsigned stride)
{
    pass_t ps;
    ps.n = (pb->n_pts - 1 + stride - 1) / stride + 1;
    double *mem = malloc(sizeof(double) * 7 * ps.n);
    ps.pt = malloc(sizeof(unsigned) * ps.n);
    ps.pp = malloc(sizeof(*ps.pp) * ps.n);
    if (mem == NULL || ps.pt == NULL || ps.pp == NULL)
    {
        free(mem);
        free(ps.pt);
        free(ps.pp);
        return 0;
    }
    ps.s = mem;
    ps.xi = mem + ps.n;
    ps.u = mem + 2 * ps.n;
    ps.mvc = mem + 3 * ps.n;
    ps.target = mem + 4 * ps.n;
    ps.f = mem + 5 * ps.n;
    ps.r = mem + 6 * ps.n;
    for (unsigned k = 0; k < ps.n; ++k)
    {
        ps.pt[k] = k + 1 < ps.n ? k * stride : pb->n_pts - 1;
        ps.pp[k] = &pb->proj[ps.pt[k]];
        ps.s[k] = pb->gamma_f * pb->pv[ps.pt[k]][0];
        ps.xi[k] = pb->xi[ps.pt[k]];
        ps.f[k] = 1.0;
    }
    /* the smooth fit overshoots the profile near its corners (where the limiting acceleration
     * switches) and ignores gamma_ddd: lower the limits locally by what the fit exceeds, over a
     * knot interval around it, and again */
    const unsigned half = (unsigned)ceil((double)pb->grid / (double)(pb->n_coef - pb->p) / stride);
    double coef[SCARA_PLAN_MAX_COEF];
    int ok = 0;
    for (unsigned it = 0; it < START_PASSES; ++it)
    {
        topp(pb, &ps);
        if (!fit_profile(pb, &ps, coef))
        {
            break;
        }
        ok = 1;
        to_decision(pb, coef, x);
        const double worst = ratios(pb, &ps, x);
        if (worst <= 1.0 + START_DONE || it + 1 == START_PASSES)
        {
            break;
        }
        for (unsigned k = 0; k < ps.n; ++k)
        {
            double need = 1.0;
            const unsigned k0 = k > half ? k - half : 0, k1 = k + half < ps.n ? k + half : ps.n - 1;
            for (unsigned q = k0; q <= k1; ++q)
            {
                need = fmax(need, ps.r[q]);
            }
            /* a third-order excess r needs the speed lower by r^(1/3), the second-order limits
             * the profile follows by r^(2/3): the milder of the two for a first try */
            ps.target[k] = ps.f[k] / pow(need, 2.0 / 3.0); /* scratch: the new factors */
        }
        for (unsigned k = 0; k < ps.n; ++k)
        {
            ps.f[k] = fmax(ps.target[k], 0.2);
        }
    }
    free(mem);
    free(ps.pt);
    free(ps.pp);
    return ok;
}

/* The share of the time over xi in [PLAN_COEF_LOSS_END, 1 - PLAN_COEF_LOSS_END] that the knots
 * are predicted to lose: v of the second-order motion (log v in ps->target on the uniform points
 * ps->xi, interpolated linearly; near the ends, where it is singular, held at its value xc in, as
 * the start's fit does) at LOSS_SAMPLES points within every knot interval, fitted there in
 * relative least squares by the B-spline on pb's knots, and its relative error r = v_fit / v - 1
 * weighed by the time it acts on, the integral of |r| / (2 sqrt v) over that of 1 / sqrt v
 * (dt = dxi / sqrt v, and a spline kept under the limits must stay under the profile by about
 * its error on either side). NaN if the fit fails. */
#define LOSS_SAMPLES 8u
static double basis_loss(const plan_t *pb, const pass_t *ps, double xc, double *per_int)
{
    const unsigned p = pb->p, n_int = pb->n_coef - p, n = LOSS_SAMPLES * n_int, last = ps->n - 1;
    double *xi = malloc(sizeof(double) * 4 * n), coef[SCARA_PLAN_MAX_COEF];
    if (xi == NULL)
    {
        return NAN;
    }
    double *v = xi + n, *w = v + n, *dx = w + n;
    unsigned kc = 0;
    while (kc < last && !(ps->xi[kc] >= xc && isfinite(ps->target[kc])))
    {
        ++kc;
    }
    unsigned ke = last;
    while (ke > kc && !(ps->xi[ke] <= 1.0 - xc && isfinite(ps->target[ke])))
    {
        --ke;
    }
    int ok = ke > kc;
    for (unsigned j = 0; ok && j < n_int; ++j)
    {
        const double k0 = pb->knots[p + j], width = pb->knots[p + j + 1] - k0;
        for (unsigned i = 0; ok && i < LOSS_SAMPLES; ++i)
        {
            const unsigned m = j * LOSS_SAMPLES + i;
            xi[m] = k0 + ((double)i + 0.5) / LOSS_SAMPLES * width;
            dx[m] = width / LOSS_SAMPLES;
            /* ps->xi[k] = k / last */
            const double at = fmin(fmax(xi[m] * last, (double)kc), (double)ke);
            const unsigned k = at >= (double)ke ? ke - 1 : (unsigned)at;
            const double f = at - (double)k;
            const double t1 = k + 1 <= ke ? ps->target[k + 1] : ps->target[k];
            v[m] = exp((1.0 - f) * ps->target[k] + f * t1);
            ok = isfinite(v[m]) && v[m] > 0.0;
            w[m] = ok ? 1.0 / (v[m] * v[m]) : 0.0;
        }
    }
    double lost = 0.0, total = 0.0;
    ok = ok && plan_fit_spline(pb, n, xi, v, w, 0, coef);
    for (unsigned m = 0; ok && m < n; ++m)
    {
        if (xi[m] < PLAN_COEF_LOSS_END || xi[m] > 1.0 - PLAN_COEF_LOSS_END)
        {
            continue;
        }
        double b[PLAN_MAX_P + 1], fit = 0.0;
        const unsigned span = p + m / LOSS_SAMPLES;
        plan_basis_vals(span, p, pb->knots, xi[m], b);
        for (unsigned i = 0; i <= p; ++i)
        {
            fit += b[i] * coef[span - p + i];
        }
        const double sv = sqrt(v[m]);
        lost += 0.5 * fabs(fit / v[m] - 1.0) * dx[m] / sv;
        total += dx[m] / sv;
        if (per_int != NULL)
        {
            per_int[m / LOSS_SAMPLES] += 0.5 * fabs(fit / v[m] - 1.0) * dx[m] / sv;
        }
    }
    for (unsigned j = 0; per_int != NULL && j < n_int; ++j)
    {
        per_int[j] = ok && total > 0.0 ? per_int[j] / total : 0.0;
    }
    free(xi);
    return ok && total > 0.0 ? lost / total : (double)NAN;
}

int plan_topp_knots(plan_t *pb, unsigned n, double *loss)
{
    pass_t ps;
    ps.n = n + 1;
    double *mem = malloc(sizeof(double) * 8 * ps.n);
    ps.pt = NULL;
    ps.pp = malloc(sizeof(*ps.pp) * ps.n);
    scara_proj_point_t *proj = malloc(sizeof(scara_proj_point_t) * ps.n);
    int ok = mem != NULL && ps.pp != NULL && proj != NULL;
    if (ok)
    {
        ps.s = mem;
        ps.xi = mem + ps.n;
        ps.u = mem + 2 * ps.n;
        ps.mvc = mem + 3 * ps.n;
        ps.target = mem + 4 * ps.n;
        ps.f = mem + 5 * ps.n;
        ps.r = mem + 6 * ps.n;
        double *rho = mem + 7 * ps.n;
        for (unsigned k = 0; ok && k < ps.n; ++k)
        {
            double pv[4];
            ps.xi[k] = (double)k / n;
            plan_p7(ps.xi[k], pv);
            ps.s[k] = pb->gamma_f * pv[0];
            ps.f[k] = 1.0;
            scara_real_t g = fmin(fmax(ps.s[k], 0.0), pb->gamma_f);
            /* values only: the passes evaluate without partials */
            ok = scara_proj_points_values(&pb->jpath, &g, 1, &proj[k], NULL) == SCARA_OK;
            ps.pp[k] = &proj[k];
        }
        if (ok)
        {
            topp(pb, &ps);
            /* log v of the profile; kinks where the limiting acceleration switches (or the
             * profile meets the maximum-velocity curve) show as jumps of its slope */
            for (unsigned k = 0; k < ps.n; ++k)
            {
                double pv[4];
                plan_p7(ps.xi[k], pv);
                const double dp = pb->gamma_f * pv[1];
                ps.target[k] = dp > 0.0 && ps.u[k] > 0.0 ? log(ps.u[k] / (dp * dp)) : (double)NAN;
            }
            /* without a jerk limit the ends are a current's ramp of a few ms: the knots near
             * them graded more finely (PLAN_KNOT_BEND_H0), and the monitor blind within
             * PLAN_KNOT_END_CUT knot intervals of either end, where log v of the profile is
             * singular (u grows like gamma from rest, P7' like xi^3) and drew 16 of the 54
             * inner knots of thesis_spiral within 2 h of the ends; with one, the jerk holds the ends for
             * a / j ~ 0.1 s and the knots stay as they were (see PLAN_KNOT_END_CUT) */
            int jerk = 0;
            for (unsigned g = 0; g < pb->n_groups; ++g)
            {
                jerk |= pb->groups[g].kind == SCARA_LIM_QDDD;
            }
            const unsigned n_int = pb->n_coef - pb->p;
            const double h = 1.0 / n_int, h0 = (jerk ? PLAN_KNOT_END_H0 : PLAN_KNOT_BEND_H0) * h;
            const double cut = jerk ? 0.0 : PLAN_KNOT_END_CUT * h;
            /* the kink monitor: |second difference| of log v, spread over a knot interval */
            double msum = 0.0;
            for (unsigned k = 0; k < ps.n; ++k)
            {
                ps.r[k] = 0.0;
                if (k > 0 && k + 1 < ps.n && isfinite(ps.target[k - 1]) && isfinite(ps.target[k]) &&
                    isfinite(ps.target[k + 1]) && ps.xi[k] >= cut && ps.xi[k] <= 1.0 - cut)
                {
                    ps.r[k] = fabs(ps.target[k + 1] - 2.0 * ps.target[k] + ps.target[k - 1]);
                }
            }
            const int half = (int)ceil(0.5 * h * n);
            for (unsigned k = 0; k < ps.n; ++k)
            {
                double m = 0.0;
                for (int d = -half; d <= half; ++d)
                {
                    const int q = (int)k + d;
                    if (q >= 0 && q < (int)ps.n)
                    {
                        m = fmax(m, ps.r[q]);
                    }
                }
                ps.mvc[k] = sqrt(m);
                msum += ps.mvc[k] / n;
            }
            const double share = PLAN_KNOT_BEND_SHARE;
            for (unsigned k = 0; k < ps.n; ++k)
            {
                const double d = fmin(ps.xi[k], 1.0 - ps.xi[k]);
                const double base = 1.0 + h / (d + h0);
                /* the bend part takes about `share` of the knots (the graded base integrates to
                 * about PLAN_KNOT_BASE_MASS) */
                rho[k] = base +
                         (msum > 0.0 ? share / (1.0 - share) * ps.mvc[k] / msum * PLAN_KNOT_BASE_MASS : 0.0);
            }
            plan_knots_from_density(pb, ps.n, ps.xi, rho);
            if (loss != NULL)
            {
                memset(pb->loss_int, 0, sizeof pb->loss_int);
                *loss = basis_loss(pb, &ps, END_CAP_INTERVALS * h, pb->loss_int);
            }
        }
    }
    free(mem);
    free(ps.pp);
    free(proj);
    return ok;
}
