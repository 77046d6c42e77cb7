/* plan_bspline.c: B-spline spans and basis functions (The NURBS Book, A2.1-A2.3). */
#include "plan_internal.h"

#include <string.h>

unsigned plan_find_span(unsigned n_coef, unsigned p, const double *knots, double s)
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

/* Non-zero basis functions N_{span-p..span} and their derivatives below n_ord at s (The NURBS
 * Book, algorithm A2.3). ders[k][j] = d^k N_{span-p+j} / ds^k, k < n_ord; each order is
 * computed from the lower ones only, so the orders below n_ord have the same bits whatever
 * n_ord. Inlined with constant p and n_ord where the auto degree asks, and the loops unrolled
 * (the same operations; with the auto degree's constants unrolled, the index arithmetic of
 * the recurrence folds away: callgrind, thesis_spiral, 1770 -> 440 instructions a call). */
static inline void basis_ders(unsigned span, unsigned p, const double *knots, double s, unsigned n_ord,
                              double ders[PLAN_ORDERS][PLAN_MAX_P + 1])
{
    double ndu[PLAN_MAX_P + 1][PLAN_MAX_P + 1], left[PLAN_MAX_P + 1], right[PLAN_MAX_P + 1],
        a[2][PLAN_MAX_P + 1];
    ndu[0][0] = 1.0;
#pragma GCC unroll 8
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
    for (unsigned k = 1; k < n_ord; ++k)
    {
        for (unsigned j = 0; j <= p; ++j)
        {
            ders[k][j] = 0.0;
        }
    }
#pragma GCC unroll 8
    for (int r = 0; r <= (int)p; ++r)
    {
        int s1 = 0, s2 = 1;
        a[0][0] = 1.0;
#pragma GCC unroll 4
        for (int k = 1; k < (int)n_ord && k <= (int)p; ++k)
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
    for (unsigned k = 1; k < n_ord; ++k)
    {
        for (unsigned j = 0; j <= p; ++j)
        {
            ders[k][j] *= f;
        }
        f *= (double)(p - k);
    }
}

void plan_basis_ders(unsigned span, unsigned p, const double *knots, double s,
                     double ders[PLAN_ORDERS][PLAN_MAX_P + 1])
{
    if (p == PLAN_AUTO_DEGREE)
    {
        basis_ders(span, PLAN_AUTO_DEGREE, knots, s, PLAN_ORDERS, ders);
    }
    else
    {
        basis_ders(span, p, knots, s, PLAN_ORDERS, ders);
    }
}

void plan_basis_ders3(unsigned span, unsigned p, const double *knots, double s,
                      double ders[PLAN_ORDERS][PLAN_MAX_P + 1])
{
    if (p == PLAN_AUTO_DEGREE)
    {
        basis_ders(span, PLAN_AUTO_DEGREE, knots, s, 3, ders);
    }
    else
    {
        basis_ders(span, p, knots, s, 3, ders);
    }
}

static inline void basis_vals(unsigned span, unsigned p, const double *knots, double s,
                              double n[PLAN_MAX_P + 1])
{
    double left[PLAN_MAX_P + 1], right[PLAN_MAX_P + 1];
    n[0] = 1.0;
#pragma GCC unroll 8
    for (unsigned j = 1; j <= p; ++j)
    {
        left[j] = s - knots[span + 1 - j];
        right[j] = knots[span + j] - s;
        double saved = 0.0;
#pragma GCC unroll 8
        for (unsigned r = 0; r < j; ++r)
        {
            double temp = n[r] / (right[r + 1] + left[j - r]);
            n[r] = saved + right[r + 1] * temp;
            saved = left[j - r] * temp;
        }
        n[j] = saved;
    }
}

void plan_basis_vals(unsigned span, unsigned p, const double *knots, double s, double n[PLAN_MAX_P + 1])
{
    if (p == PLAN_AUTO_DEGREE)
    {
        basis_vals(span, PLAN_AUTO_DEGREE, knots, s, n);
    }
    else
    {
        basis_vals(span, p, knots, s, n);
    }
}

void plan_pp_form(unsigned n_coef, unsigned p, const double *knots, const double *coef, double *pp)
{
    /* derivatives of every order at each nonzero interval's left end, from values at p + 1
     * points by divided differences would lose digits; instead the spline's derivative
     * coefficients (The NURBS Book, eq. 3.8) evaluated there */
    double d[PLAN_MAX_P + 1][SCARA_PLAN_MAX_COEF];
    for (unsigned i = 0; i < n_coef; ++i)
    {
        d[0][i] = coef[i];
    }
    for (unsigned k = 1; k <= p; ++k)
    {
        for (unsigned i = 0; i + k < n_coef; ++i)
        {
            const double h = knots[i + p + 1] - knots[i + k];
            d[k][i] = h > 0.0 ? (double)(p - k + 1) * (d[k - 1][i + 1] - d[k - 1][i]) / h : 0.0;
        }
    }
    unsigned q = 0;
    for (unsigned span = p; span < n_coef; ++span)
    {
        const double a = knots[span];
        if (!(knots[span + 1] > a))
        {
            continue;
        }
        /* the k-th derivative is a spline of degree p - k with coefficients d[k][span - p ..
         * span - k]; at the left end of the span only its value there is needed */
        double fact = 1.0;
        for (unsigned k = 0; k <= p; ++k)
        {
            const unsigned pk = p - k;
            double nb[PLAN_MAX_P + 1];
            /* basis of degree pk on the knots shifted by k (the derivative's knot vector is
             * the original without its first and last k) */
            plan_basis_vals(span, pk, knots, a, nb);
            double v = 0.0;
            for (unsigned j = 0; j <= pk; ++j)
            {
                v += nb[j] * d[k][span - pk + j - k];
            }
            fact *= k > 0 ? (double)k : 1.0;
            pp[q * (p + 1) + k] = v / fact; /* Taylor coefficient */
        }
        ++q;
    }
}

void plan_insert_knot(unsigned *n_coef, unsigned p, double *knots, double *coef, double u)
{
    const unsigned n = *n_coef, k = plan_find_span(n, p, knots, u);
    double q[SCARA_PLAN_MAX_COEF + 1];
    for (unsigned i = 0; i <= n; ++i)
    {
        if (i + p <= k)
        {
            q[i] = coef[i];
        }
        else if (i > k)
        {
            q[i] = coef[i - 1];
        }
        else
        {
            const double al = (u - knots[i]) / (knots[i + p] - knots[i]);
            q[i] = al * coef[i] + (1.0 - al) * coef[i - 1];
        }
    }
    memmove(&knots[k + 2], &knots[k + 1], sizeof(double) * (n + p - k));
    knots[k + 1] = u;
    memcpy(coef, q, sizeof(double) * (n + 1));
    *n_coef = n + 1;
}

int plan_band_solve(unsigned n, unsigned bw, double *h, double *b)
{
    for (unsigned j = 0; j < n; ++j)
    {
        const unsigned k0 = j > bw ? j - bw : 0;
        double s = h[(size_t)j * n + j];
        for (unsigned k = k0; k < j; ++k)
        {
            s -= h[(size_t)j * n + k] * h[(size_t)j * n + k];
        }
        if (!(s > 0.0))
        {
            return 0;
        }
        const double l = sqrt(s);
        h[(size_t)j * n + j] = l;
        for (unsigned i = j + 1; i < n && i <= j + bw; ++i)
        {
            const unsigned ki = i > bw ? i - bw : 0;
            double u = h[(size_t)i * n + j];
            for (unsigned k = ki > k0 ? ki : k0; k < j; ++k)
            {
                u -= h[(size_t)i * n + k] * h[(size_t)j * n + k];
            }
            h[(size_t)i * n + j] = u / l;
        }
    }
    for (unsigned i = 0; i < n; ++i)
    {
        double s = b[i];
        for (unsigned k = i > bw ? i - bw : 0; k < i; ++k)
        {
            s -= h[(size_t)i * n + k] * b[k];
        }
        b[i] = s / h[(size_t)i * n + i];
    }
    for (unsigned i = n; i-- > 0;)
    {
        double s = b[i];
        for (unsigned k = i + 1; k < n && k <= i + bw; ++k)
        {
            s -= h[(size_t)k * n + i] * b[k];
        }
        b[i] = s / h[(size_t)i * n + i];
    }
    return 1;
}
