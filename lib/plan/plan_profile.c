/* plan_profile.c: the two forms of scara_profile_t (scara_plan.h): the phase map of the auto
 * method (gamma = gamma_f P7(xi), xi_dot = w(xi) = sqrt(v(xi))) with its time table, and the
 * time form. */
#include "plan_internal.h"

#include <math.h>
#include <stdlib.h>

void plan_profile_w(const scara_profile_t *prof, double xi, double w[3])
{
    double ders[PLAN_ORDERS][PLAN_MAX_P + 1], v[3];
    unsigned span = plan_find_span(prof->n_coef, prof->degree, prof->knots, xi);
    plan_basis_ders3(span, prof->degree, prof->knots, xi, ders); /* v, v', v'' only */
    for (unsigned k = 0; k < 3; ++k)
    {
        double acc = 0.0;
        for (unsigned j = 0; j <= prof->degree; ++j)
        {
            acc += ders[k][j] * prof->coef[span - prof->degree + j];
        }
        v[k] = acc;
    }
    plan_w_from_v(v, w, NULL);
}

/* plan_find_span's span of xi, without its search when *hint is it: inside (knots[p],
 * knots[n_coef]) the span is the one index with knots[span] <= xi < knots[span + 1], which
 * is what the search finds too. *hint receives the span. */
static unsigned span_at(const scara_profile_t *prof, double xi, unsigned *hint)
{
    const unsigned p = prof->degree, h = *hint;
    const double *k = prof->knots;
    if (!(h >= p && h < prof->n_coef && xi > k[p] && xi < k[prof->n_coef] && k[h] <= xi && xi < k[h + 1]))
    {
        *hint = plan_find_span(prof->n_coef, p, k, xi);
    }
    return *hint;
}

/* w = sqrt(v) at xi; hint as span_at's. */
static double w0_at(const scara_profile_t *prof, double xi, unsigned *hint)
{
    const unsigned p = prof->degree;
    const unsigned span = span_at(prof, xi, hint);
    double n[PLAN_MAX_P + 1];
    plan_basis_vals(span, p, prof->knots, xi, n);
    double v = 0.0;
    for (unsigned j = 0; j <= p; ++j)
    {
        v += n[j] * prof->coef[span - p + j];
    }
    return sqrt(v);
}

double plan_profile_w0(const scara_profile_t *prof, double xi)
{
    unsigned hint = 0; /* below the degree: no hint, the span is searched */
    return w0_at(prof, xi, &hint);
}

/* Time to go from xi = a to xi = b (within one table step of phase_times, at most an eighth
 * of a knot interval): 3-point Gauss-Legendre of 1 / w, whose error there is far below
 * rounding of t for the smooth w between knots. */
static double phase_time(const scara_profile_t *prof, double a, double b, unsigned *hint)
{
    static const double node = 0.7745966692414834, w_out = 5.0 / 9.0, w_mid = 8.0 / 9.0;
    const double mid = 0.5 * (a + b), half = 0.5 * (b - a);
    /* the same sums in the same order as with plan_profile_w0 */
    const double w_m = w0_at(prof, mid, hint), w_l = w0_at(prof, mid - half * node, hint);
    const double w_r = w0_at(prof, mid + half * node, hint);
    return half * (w_mid / w_m + w_out * (1.0 / w_l + 1.0 / w_r));
}

/* Times of a phase profile at SCARA_PLAN_SUB points per knot interval, and its tf. */
void plan_phase_times(scara_profile_t *prof)
{
    const unsigned p = prof->degree;
    unsigned k = 0, hint = p;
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
            prof->t_sub[k + 1] = prof->t_sub[k] + phase_time(prof, prof->xi_sub[k], x1, &hint);
        }
    }
    prof->n_sub = k;
    prof->tf = prof->t_sub[k];
}

/* xi at time t within sub-table interval lo: Newton from the linear interpolation. */
static double xi_in_sub(const scara_profile_t *prof, unsigned lo, double t)
{
    const double a = prof->xi_sub[lo], b = prof->xi_sub[lo + 1], dt = t - prof->t_sub[lo];
    const double span = prof->t_sub[lo + 1] - prof->t_sub[lo];
    double xi = span > 0.0 ? a + (b - a) * dt / span : a;
    xi = plan_fmin(plan_fmax(xi, a), b);
    unsigned hint = prof->degree;
    for (int it = 0; it < 20; ++it)
    {
        const double tt = phase_time(prof, a, xi, &hint);
        const double next = plan_fmin(plan_fmax(xi - (tt - dt) * w0_at(prof, xi, &hint), a), b);
        /* Newton converges quadratically: after a step below 1e-9 of the sub-interval the next
         * would be below rounding */
        if (fabs(next - xi) <= 1e-9 * (b - a) || fabs(next - xi) <= 1e-15)
        {
            return next;
        }
        xi = next;
    }
    return xi;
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
    return xi_in_sub(prof, lo, t);
}

void plan_cursor_init(plan_cursor_t *c, const scara_profile_t *prof)
{
    c->prof = prof;
    c->lo = 0;
    c->t_prev = -1.0;
    c->xi_prev = 0.0;
    c->w_prev = 0.0;
    c->pp = prof->phase ? malloc(sizeof(double) * prof->n_coef * (prof->degree + 1)) : NULL;
    if (c->pp != NULL)
    {
        plan_pp_form(prof->n_coef, prof->degree, prof->knots, prof->coef, c->pp);
    }
}

void plan_cursor_free(plan_cursor_t *c)
{
    free(c->pp);
    c->pp = NULL;
}

/* v, v', v'' at xi in knot interval q (its left end a) from the Taylor form (Horner; p a
 * constant where inlined for the auto degree, the same operations). */
static inline void pp_v_p(const double *t, unsigned p, double h, double v[3])
{
    double v0 = t[p], v1 = 0.0, v2 = 0.0;
    for (unsigned k = p; k-- > 0;)
    {
        v2 = v2 * h + 2.0 * v1;
        v1 = v1 * h + v0;
        v0 = v0 * h + t[k];
    }
    v[0] = v0;
    v[1] = v1;
    v[2] = v2;
}

static void pp_v(const plan_cursor_t *c, unsigned q, double a, double xi, double v[3])
{
    const unsigned p = c->prof->degree;
    const double *t = &c->pp[q * (p + 1)], h = xi - a;
    if (p == PLAN_AUTO_DEGREE)
    {
        pp_v_p(t, PLAN_AUTO_DEGREE, h, v);
    }
    else
    {
        pp_v_p(t, p, h, v);
    }
}

static inline double pp_w0_p(const double *t, unsigned p, double h)
{
    double v = t[p];
    for (unsigned k = p; k-- > 0;)
    {
        v = v * h + t[k];
    }
    return sqrt(v);
}

static inline double pp_w0(const plan_cursor_t *c, unsigned q, double a, double xi)
{
    const unsigned p = c->prof->degree;
    const double *t = &c->pp[q * (p + 1)], h = xi - a;
    return p == PLAN_AUTO_DEGREE ? pp_w0_p(t, PLAN_AUTO_DEGREE, h) : pp_w0_p(t, p, h);
}

void plan_cursor_w(plan_cursor_t *c, double xi, double w[3])
{
    const scara_profile_t *prof = c->prof;
    if (c->pp == NULL)
    {
        plan_profile_w(prof, xi, w);
        return;
    }
    /* knot interval q from the sub-table's knot points (every SCARA_PLAN_SUB-th), walking
     * forward from the last one (the dense grid is in increasing xi) */
    const unsigned n_int = prof->n_sub / SCARA_PLAN_SUB;
    unsigned q = c->lo / SCARA_PLAN_SUB;
    if (q >= n_int || xi < prof->xi_sub[q * SCARA_PLAN_SUB])
    {
        q = 0;
    }
    while (q + 1 < n_int && xi >= prof->xi_sub[(q + 1) * SCARA_PLAN_SUB])
    {
        ++q;
    }
    c->lo = q * SCARA_PLAN_SUB;
    double v[3];
    pp_v(c, q, prof->xi_sub[q * SCARA_PLAN_SUB], xi, v);
    plan_w_from_v(v, w, NULL);
}

void plan_cursor_eval(plan_cursor_t *c, double t, double x[4])
{
    const scara_profile_t *prof = c->prof;
    if (!prof->phase || c->pp == NULL || t <= 0.0 || t >= prof->tf)
    {
        scara_profile_eval(prof, t, x);
        return;
    }
    if (!(t >= c->t_prev))
    {
        /* the first call or a step back: bracket in the sub-table */
        unsigned lo = 0, hi = prof->n_sub;
        while (hi - lo > 1)
        {
            const unsigned mid = (lo + hi) / 2;
            if (t < prof->t_sub[mid])
            {
                hi = mid;
            }
            else
            {
                lo = mid;
            }
        }
        c->lo = lo;
        c->t_prev = prof->t_sub[lo];
        c->xi_prev = prof->xi_sub[lo];
        c->w_prev = 0.0;
    }
    while (c->lo + 1 < prof->n_sub && t >= prof->t_sub[c->lo + 1])
    {
        ++c->lo;
    }
    /* the sub-table has SCARA_PLAN_SUB points per nonzero knot interval */
    const unsigned q = c->lo / SCARA_PLAN_SUB, lo = c->lo;
    const double ka = prof->xi_sub[q * SCARA_PLAN_SUB];
    const double a = prof->xi_sub[lo], b = prof->xi_sub[lo + 1], dt = t - prof->t_sub[lo];
    const double span = prof->t_sub[lo + 1] - prof->t_sub[lo];
    /* from the last point: xi moves at w, off by about w' w dt^2 / 2, so one or two Newton
     * steps on the time from a (3-point Gauss-Legendre, as plan_phase_times) reach rounding */
    double xi = c->w_prev > 0.0 && c->xi_prev >= a ? c->xi_prev + c->w_prev * (t - c->t_prev)
                                                   : (span > 0.0 ? a + (b - a) * dt / span : a);
    xi = plan_fmin(plan_fmax(xi, a), b);
    static const double node = 0.7745966692414834, w_out = 5.0 / 9.0, w_mid = 8.0 / 9.0;
    for (int it = 0; it < 20; ++it)
    {
        const double mid = 0.5 * (a + xi), half = 0.5 * (xi - a);
        const double tt =
            half * (w_mid / pp_w0(c, q, ka, mid) + w_out * (1.0 / pp_w0(c, q, ka, mid - half * node) +
                                                            1.0 / pp_w0(c, q, ka, mid + half * node)));
        const double next = plan_fmin(plan_fmax(xi - (tt - dt) * pp_w0(c, q, ka, xi), a), b);
        const int done = fabs(next - xi) <= 1e-9 * (b - a) || fabs(next - xi) <= 1e-15;
        xi = next;
        if (done)
        {
            break;
        }
    }
    double pv[4], v[3], w[3];
    plan_p7(xi, pv);
    pp_v(c, q, ka, xi, v);
    plan_w_from_v(v, w, NULL);
    plan_phase_x(prof->gamma_f, pv, w[0], w[1], w[2], x, NULL);
    c->t_prev = t;
    c->xi_prev = xi;
    c->w_prev = w[0];
}

static void phase_eval(const scara_profile_t *prof, double t, double x[4])
{
    double pv[4], w[3], xi = phase_xi(prof, t);
    plan_p7(xi, pv);
    plan_profile_w(prof, xi, w);
    plan_phase_x(prof->gamma_f, pv, w[0], w[1], w[2], x, NULL);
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
    double s = t / tf, ders[PLAN_ORDERS][PLAN_MAX_P + 1];
    unsigned span = plan_find_span(profile->n_coef, profile->degree, profile->knots, s);
    plan_basis_ders(span, profile->degree, profile->knots, s, ders);
    double scale = 1.0;
    for (unsigned k = 0; k < PLAN_ORDERS; ++k)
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
