/* plan_fmt.c: the numbers of the output files, written without printf: the same bytes as
 * glibc's printf "%.Pg" and "%.Df" in the C locale, whatever the process's locale.
 *
 * A finite double x is the exact value it holds; printf rounds it correctly (ties to even) to
 * P significant digits or D decimals. Here x 10^k is formed exactly as the sum of four doubles
 * (10^k = 10^22 10^(k - 22) is an exact double-double for 0 <= k <= 44, and each product
 * x * c is the exact pair (x c, fma(x, c, -x c))), so the integer part and the fraction are
 * known to about 1e-13; the rounding is decided from that unless the fraction lies within
 * PLAN_FMT_TIE_MARGIN of one half. Those near-ties, and the magnitudes outside the exact
 * range (below about 1e-28 or above 1e17, and subnormals, inf and nan), go to snprintf, whose
 * decimal point is then made '.' if the locale has another. */
#include "plan_internal.h"

#include <locale.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

/* The fraction of x 10^k is known to within ~1e-13 (sums of doubles below 2^7, see above);
 * this margin leaves four orders of magnitude. */
#define PLAN_FMT_TIE_MARGIN 1e-9

/* 10^k as an exact double-double, 0 <= k <= 44 */
static void pow10_dd(int k, double *hi, double *lo)
{
    static const double p10[23] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,  1e8,  1e9,  1e10, 1e11,
                                   1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};
    if (k <= 22)
    {
        *hi = p10[k];
        *lo = 0.0;
        return;
    }
    *hi = p10[22] * p10[k - 22];
    *lo = fma(p10[22], p10[k - 22], -*hi);
}

/* round(|x| 10^k) to the nearest integer, ties to even; 0 if that cannot be decided here (a
 * near-tie, or out of range). |x| 10^k must be below 2^62. */
static int scaled_round(double ax, int k, uint64_t *out)
{
    if (k < 0 || k > 44)
    {
        return 0;
    }
    double hi, lo;
    pow10_dd(k, &hi, &lo);
    const double p1 = ax * hi, e1 = fma(ax, hi, -p1);
    const double p2 = ax * lo, e2 = fma(ax, lo, -p2);
    if (!(p1 < 4.0e18))
    {
        return 0;
    }
    const double n0 = floor(p1);
    /* the exact value is n0 + (p1 - n0) + e1 + p2 + e2; p1 - n0 is exact */
    const double r = ((p1 - n0) + e1 + p2) + e2;
    const double fr = r - floor(r);
    if (fabs(fr - 0.5) < PLAN_FMT_TIE_MARGIN)
    {
        return 0;
    }
    const double up = floor(r + 0.5);
    const int64_t n = (int64_t)n0 + (int64_t)up;
    if (n < 0)
    {
        return 0;
    }
    *out = (uint64_t)n;
    return 1;
}

/* printf's own text, with the locale's decimal point (if not '.') made '.'. */
static size_t fallback(char *out, size_t cap, const char *fmt, int prec, double x)
{
    int len = snprintf(out, cap, fmt, prec, x);
    if (len < 0)
    {
        out[0] = '\0';
        return 0;
    }
    const char *dp = localeconv()->decimal_point;
    const size_t dl = dp != NULL ? strlen(dp) : 0;
    if (dl > 0 && !(dl == 1 && dp[0] == '.'))
    {
        char *at = strstr(out, dp);
        if (at != NULL)
        {
            *at = '.';
            memmove(at + 1, at + dl, strlen(at + dl) + 1);
            len -= (int)(dl - 1);
        }
    }
    return (size_t)len;
}

/* the n <= 9 decimal digits of v (leading zeros kept) into d, two at a time */
static void digits32(uint32_t v, int n, char *d)
{
    static const char pairs[201] =
        "00010203040506070809101112131415161718192021222324252627282930313233343536373839"
        "40414243444546474849505152535455565758596061626364656667686970717273747576777879"
        "8081828384858687888990919293949596979899";
    int i = n;
    while (i >= 2)
    {
        const uint32_t r = v % 100u;
        v /= 100u;
        i -= 2;
        d[i] = pairs[2 * r];
        d[i + 1] = pairs[2 * r + 1];
    }
    if (i == 1)
    {
        d[0] = (char)('0' + (int)(v % 10u));
    }
}

/* the n <= 18 decimal digits of v (leading zeros kept) into d: 32-bit arithmetic on halves */
static void digits(uint64_t v, int n, char *d)
{
    if (n <= 9)
    {
        digits32((uint32_t)v, n, d);
        return;
    }
    digits32((uint32_t)(v / 1000000000u), n - 9, d);
    digits32((uint32_t)(v % 1000000000u), 9, d + n - 9);
}

size_t plan_fmt_g(char out[PLAN_FMT_G_MAX], double x, int prec)
{
    if (prec < 1 || prec > 17 || !isfinite(x))
    {
        return fallback(out, PLAN_FMT_G_MAX, "%.*g", prec, x);
    }
    char *o = out;
    if (signbit(x))
    {
        *o++ = '-';
    }
    const double ax = fabs(x);
    if (ax == 0.0)
    {
        *o++ = '0';
        *o = '\0';
        return (size_t)(o - out);
    }
    if (!(ax >= 1e-28 && ax < 1e17))
    {
        return fallback(out, PLAN_FMT_G_MAX, "%.*g", prec, x);
    }
    /* decimal exponent: floor(log10 ax) is e or e + 1 for this e */
    int e2;
    (void)frexp(ax, &e2);
    int e = (int)floor((e2 - 1) * 0.30102999566398120);
    static const uint64_t p10u[19] = {1u,
                                      10u,
                                      100u,
                                      1000u,
                                      10000u,
                                      100000u,
                                      1000000u,
                                      10000000u,
                                      100000000u,
                                      1000000000u,
                                      10000000000u,
                                      100000000000u,
                                      1000000000000u,
                                      10000000000000u,
                                      100000000000000u,
                                      1000000000000000u,
                                      10000000000000000u,
                                      100000000000000000u,
                                      1000000000000000000u};
    uint64_t n = 0;
    for (int attempt = 0;; ++attempt)
    {
        if (attempt > 2 || !scaled_round(ax, prec - 1 - e, &n))
        {
            return fallback(out, PLAN_FMT_G_MAX, "%.*g", prec, x);
        }
        if (n >= p10u[prec])
        {
            ++e; /* the estimate was low, or the rounding carried into the next decade */
            continue;
        }
        if (n < p10u[prec - 1])
        {
            --e;
            continue;
        }
        break;
    }
    char d[17];
    digits(n, prec, d);
    unsigned nd = (unsigned)prec;
    while (nd > 1 && d[nd - 1] == '0')
    {
        --nd; /* %g drops trailing zeros */
    }
    if (e < -4 || e >= prec)
    {
        *o++ = d[0];
        if (nd > 1)
        {
            *o++ = '.';
            memcpy(o, d + 1, nd - 1);
            o += nd - 1;
        }
        *o++ = 'e';
        *o++ = e < 0 ? '-' : '+';
        const int ae = e < 0 ? -e : e;
        if (ae >= 100)
        {
            *o++ = (char)('0' + ae / 100);
        }
        *o++ = (char)('0' + ae / 10 % 10);
        *o++ = (char)('0' + ae % 10);
    }
    else if (e >= 0)
    {
        const unsigned ni = (unsigned)e + 1u;
        memcpy(o, d, ni);
        o += ni;
        if (nd > ni)
        {
            *o++ = '.';
            memcpy(o, d + ni, nd - ni);
            o += nd - ni;
        }
    }
    else
    {
        *o++ = '0';
        *o++ = '.';
        for (int z = -1; z > e; --z)
        {
            *o++ = '0';
        }
        memcpy(o, d, nd);
        o += nd;
    }
    *o = '\0';
    return (size_t)(o - out);
}

size_t plan_fmt_f(char out[PLAN_FMT_F_MAX], double x, int decimals)
{
    if (decimals < 0 || decimals > 9 || !isfinite(x))
    {
        return fallback(out, PLAN_FMT_F_MAX, "%.*f", decimals, x);
    }
    const double ax = fabs(x);
    uint64_t n = 0;
    if (!(ax < 1e9))
    {
        return fallback(out, PLAN_FMT_F_MAX, "%.*f", decimals, x);
    }
    if (ax >= 1e-12 && !scaled_round(ax, decimals, &n))
    {
        return fallback(out, PLAN_FMT_F_MAX, "%.*f", decimals, x);
    }
    /* below 1e-12, |x| 10^9 < 0.5: n = 0 */
    char *o = out;
    if (signbit(x))
    {
        *o++ = '-';
    }
    uint64_t scale = 1u;
    for (int i = 0; i < decimals; ++i)
    {
        scale *= 10u;
    }
    uint64_t ip = n / scale, fp = n % scale;
    char d[24];
    unsigned ni = 0;
    do
    {
        d[ni++] = (char)('0' + (int)(ip % 10u));
        ip /= 10u;
    } while (ip > 0);
    while (ni > 0)
    {
        *o++ = d[--ni];
    }
    if (decimals > 0)
    {
        *o++ = '.';
        digits(fp, decimals, o);
        o += decimals;
    }
    *o = '\0';
    return (size_t)(o - out);
}
