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
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define END_CAP_INTERVALS 2.0 /* the cap near the ends reaches this many knot intervals in */
#define U_TOL 1e-4            /* relative resolution of the maximum-velocity curve */

/* The interval [lo, hi] of gamma_dd that meets every limit at grid point m moving at gd
 * (gamma_ddd = 0; the joint range and the RMS are not in it). 0 if it is empty. */
static int accel_bounds(const plan_t *pb, unsigned m, double gd, double *lo, double *hi)
{
    scara_sample_t s0, s1;
    scara_proj_eval(&pb->pm, &pb->proj[m], gd, 0.0, 0.0, &s0, NULL);
    scara_proj_eval(&pb->pm, &pb->proj[m], gd, 1.0, 0.0, &s1, NULL);
    double l = -INFINITY, h = INFINITY;
    for (unsigned g = 0; g < pb->n_groups; ++g)
    {
        const scara_limit_kind_t kind = pb->groups[g].kind;
        const unsigned j = pb->groups[g].joint;
        if (kind == SCARA_LIM_Q)
        {
            continue;
        }
        const double b = plan_bound(pb, kind, j);
        const double v0 = plan_limit_value(&s0, kind, j, 0.0);
        const double a = plan_limit_value(&s1, kind, j, 0.0) - v0;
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
static double max_velocity_sq(const plan_t *pb, unsigned m, double u_guess)
{
    double lo, hi, a, b;
    if (!accel_bounds(pb, m, 0.0, &a, &b))
    {
        return 0.0;
    }
    double u_lo = 0.0, u_hi = u_guess > 0.0 ? u_guess : 1.0;
    while (accel_bounds(pb, m, sqrt(u_hi), &lo, &hi))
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
        if (accel_bounds(pb, m, sqrt(mid), &lo, &hi))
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

/* Fill x (free coefficients and z) with the phase-plane start on the current grid. 0 if the
 * profile is degenerate (no speed anywhere) or the fit fails; the caller keeps its shape. */
int plan_phase_start(plan_t *pb, double *x, unsigned stride)
{
    /* every stride-th grid point, and the last */
    const unsigned n = (pb->n_pts - 1 + stride - 1) / stride + 1;
    double *mem = malloc(sizeof(double) * 5 * n);
    unsigned *pt = malloc(sizeof(unsigned) * n);
    if (mem == NULL || pt == NULL)
    {
        free(mem);
        free(pt);
        return 0;
    }
    double *s = mem, *mvc = mem + n, *u = mem + 2 * n, *xi = mem + 3 * n, *target = mem + 4 * n;
    for (unsigned m = 0; m < n; ++m)
    {
        pt[m] = m + 1 < n ? m * stride : pb->n_pts - 1;
        s[m] = pb->gamma_f * pb->pv[pt[m]][0];
        xi[m] = (double)pt[m] / (double)pb->grid;
    }
    /* the maximum-velocity curve, each point bracketed from its neighbour's value */
    double guess = 1.0;
    for (unsigned m = 0; m < n; ++m)
    {
        mvc[m] = max_velocity_sq(pb, pt[m], guess);
        guess = mvc[m] > 0.0 ? mvc[m] : guess;
    }
    /* forward at the largest acceleration, backward at the smallest, both under the curve */
    u[0] = 0.0;
    for (unsigned m = 0; m + 1 < n; ++m)
    {
        double lo, hi;
        const double ds = s[m + 1] - s[m];
        const double acc = accel_bounds(pb, pt[m], sqrt(u[m]), &lo, &hi) ? hi : 0.0;
        u[m + 1] = fmin(mvc[m + 1], fmax(0.0, u[m] + 2.0 * ds * acc));
    }
    u[n - 1] = 0.0;
    for (unsigned m = n - 1; m-- > 0;)
    {
        double lo, hi;
        const double ds = s[m + 1] - s[m];
        const double dec = accel_bounds(pb, pt[m + 1], sqrt(u[m + 1]), &lo, &hi) ? lo : 0.0;
        u[m] = fmin(u[m], fmax(0.0, u[m + 1] - 2.0 * ds * dec));
    }
    /* xi_dot = gamma_d / (gamma_f P7'), capped near the ends */
    const double h = 1.0 / (double)(pb->n_coef - pb->p); /* a knot interval (uniform knots) */
    const double xc = END_CAP_INTERVALS * h;
    const unsigned mc = (unsigned)ceil(xc * pb->grid / stride);
    double peak = 0.0;
    for (unsigned m = 0; m < n; ++m)
    {
        const double dp = pb->gamma_f * pb->pv[pt[m]][1];
        target[m] = dp > 0.0 ? u[m] / (dp * dp) : 0.0; /* v = xi_dot^2 */
        peak = fmax(peak, target[m]);
    }
    if (!(peak > 0.0) || mc == 0 || 2 * mc >= n)
    {
        free(mem);
        free(pt);
        return 0;
    }
    const double w_start = target[mc], w_end = target[n - 1 - mc];
    for (unsigned m = 0; m < mc; ++m)
    {
        /* a ramp from a quarter of the capped value: the start needs some speed to be had */
        const double r = xi[m] / xc;
        target[m] = w_start * (0.25 + 0.75 * r);
        target[n - 1 - m] = w_end * (0.25 + 0.75 * r);
    }
    double coef[SCARA_PLAN_MAX_COEF];
    int ok = plan_fit_spline(pb, n, xi, target, NULL, 0, coef);
    if (getenv("PLAN_TRACE") != NULL)
    {
        double t = 0.0;
        for (unsigned m = 0; m + 1 < n; ++m)
        {
            t += 2.0 * (s[m + 1] - s[m]) / fmax(sqrt(u[m]) + sqrt(u[m + 1]), 1e-300);
        }
        fprintf(stderr, "pp: topp time %.5f\n", t);
        FILE *f = fopen("/tmp/pp_trace.txt", "w");
        for (unsigned m = 0; m < n; ++m)
        {
            double v = 0.0, bn[PLAN_MAX_P + 1];
            unsigned sp = plan_find_span(pb->n_coef, pb->p, pb->knots, xi[m]);
            plan_basis_vals(sp, pb->p, pb->knots, xi[m], bn);
            for (unsigned i = 0; i <= pb->p; ++i) v += bn[i] * coef[sp - pb->p + i];
            fprintf(f, "%g %g %g %g %g\n", xi[m], s[m], u[m], target[m], v);
        }
        fclose(f);
    }
    if (ok)
    {
        /* v in units of its first coefficient; z carries that scale: xi_dot = sqrt(v) / (z t_scale) */
        const double c0 = coef[0];
        ok = c0 > 0.0;
        for (unsigned i = 0; ok && i < pb->n_coef; ++i)
        {
            pb->coef[i] = fmax(coef[i] / c0, PLAN_V_MIN);
        }
        if (ok)
        {
            for (unsigned i = 0; i < pb->n_free; ++i)
            {
                x[i] = pb->coef[pb->lo + i];
            }
            x[pb->n_free] = 1.0 / (sqrt(c0) * pb->t_scale);
        }
    }
    free(mem);
    free(pt);
    return ok;
}
