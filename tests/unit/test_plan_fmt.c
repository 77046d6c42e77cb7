/* The output files' number formatting (lib/plan/plan_fmt.c): the same bytes as glibc's
 * printf in the C locale (this process never sets another), and %.17g reads back as the same
 * double, over many random doubles of every kind. */
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "plan_internal.h"
#include "unity.h"

void setUp(void)
{
}
void tearDown(void)
{
}

/* xorshift64*: a fixed seed per test, so that a failure reproduces */
static uint64_t g_state;
static uint64_t next_u64(void)
{
    g_state ^= g_state >> 12;
    g_state ^= g_state << 25;
    g_state ^= g_state >> 27;
    return g_state * 2685821657736338717ull;
}

static double from_bits(uint64_t b)
{
    double x;
    memcpy(&x, &b, sizeof x);
    return x;
}

/* A double of one of the kinds the outputs hold or that could break the formatter: any bit
 * pattern (subnormals, huge, inf, nan included), values of ordinary size, short decimals
 * (k / 10^d, many of them near or on a rounding tie), integers, table times k * dt, voltages
 * code * lsb, powers of two and their neighbours, the extremes. */
static double random_double(unsigned kind)
{
    const uint64_t r = next_u64();
    const double sign = (r & 1u) ? -1.0 : 1.0;
    switch (kind % 9u)
    {
    case 0:
        return from_bits(r);
    case 1:
        return sign * ldexp((double)(r >> 11) / 9007199254740992.0, (int)(r % 80u) - 40);
    case 2:
        return sign * (double)(int64_t)(r >> 40) / pow(10.0, (double)(r % 12u));
    case 3:
        return sign * (double)(int64_t)(r >> (11u + r % 50u));
    case 4:
        return (double)(r % 100000u) * 0.001;
    case 5:
        return sign * (double)(int16_t)(r >> 48) * (1000u * (1u + r % 4u) * 1e-6);
    case 6:
        return nextafter(sign * ldexp(1.0, (int)(r % 200u) - 100), (r & 2u) ? INFINITY : -INFINITY);
    case 7:
    {
        static const double ext[] = {0.0,    -0.0,     5e-324, -5e-324, 2.2250738585072014e-308,
                                     1e-308, DBL_MAX,  1e300,  1e17,    99999999999999999.0,
                                     1e16,   0.5,      0.125,  1e-5,    0.0001,
                                     1e-28,  9.5e-29,  1e22,   1e23,    123456.5,
                                     2.5,    0.0078125};
        return sign * ext[r % (sizeof ext / sizeof ext[0])];
    }
    default:
        /* finite, every binary exponent alike */
        return sign * from_bits((r & 0x000FFFFFFFFFFFFFull) | (((r >> 52) % 2047u) << 52));
    }
}

static void check_g(double x, int prec)
{
    char want[64], got[PLAN_FMT_G_MAX];
    snprintf(want, sizeof want, "%.*g", prec, x);
    const size_t len = plan_fmt_g(got, x, prec);
    char msg[128];
    snprintf(msg, sizeof msg, "%%.%dg of %a", prec, x);
    TEST_ASSERT_EQUAL_STRING_MESSAGE(want, got, msg);
    TEST_ASSERT_EQUAL_UINT32_MESSAGE((uint32_t)strlen(want), (uint32_t)len, msg);
}

static void check_f(double x, int decimals)
{
    char want[400], got[PLAN_FMT_F_MAX];
    snprintf(want, sizeof want, "%.*f", decimals, x);
    const size_t len = plan_fmt_f(got, x, decimals);
    char msg[128];
    snprintf(msg, sizeof msg, "%%.%df of %a", decimals, x);
    TEST_ASSERT_EQUAL_STRING_MESSAGE(want, got, msg);
    TEST_ASSERT_EQUAL_UINT32_MESSAGE((uint32_t)strlen(want), (uint32_t)len, msg);
}

/* 300 000 doubles per precision the files use (17 and 12: trajectory.csv; 9, 6, 4, 3:
 * plan.json), each compared byte for byte with printf. */
static void test_fmt_g_ShouldMatchPrintf_WhenRandomDoublesOfEveryKind(void)
{
    static const int precs[] = {17, 12, 9, 6, 4, 3, 1};
    g_state = 0x9E3779B97F4A7C15ull;
    for (unsigned p = 0; p < sizeof precs / sizeof precs[0]; ++p)
    {
        for (unsigned i = 0; i < 300000u; ++i)
        {
            check_g(random_double(i), precs[p]);
        }
    }
}

static void test_fmt_f_ShouldMatchPrintf_WhenRandomDoublesOfEveryKind(void)
{
    static const int decs[] = {6, 4, 0, 9};
    g_state = 0xD1B54A32D192ED03ull;
    for (unsigned p = 0; p < sizeof decs / sizeof decs[0]; ++p)
    {
        for (unsigned i = 0; i < 300000u; ++i)
        {
            check_f(random_double(i), decs[p]);
        }
    }
}

/* The ties of %.6f (x 10^6 exactly an odd multiple of 1/2: x = m / 2^7 with m odd, and
 * halves of integers) round to even as printf does. */
static void test_fmt_f_ShouldRoundTiesToEven_WhenTheValueIsExactlyHalfway(void)
{
    for (int m = -20000; m <= 20000; ++m)
    {
        check_f(m / 128.0, 6);
        check_f(m / 2.0, 0);
        check_f(m / 2.0e4, 4); /* not exact: the nearest double decides */
    }
}

/* %.17g of any finite double reads back (strtod) as the same double, -0 included. */
static void test_fmt_g17_ShouldReadBackAsTheSameDouble_WhenAnyFiniteDouble(void)
{
    g_state = 0x2545F4914F6CDD1Dull;
    unsigned n = 0;
    for (unsigned i = 0; n < 300000u; ++i)
    {
        const double x = random_double(i);
        if (!isfinite(x))
        {
            continue;
        }
        char got[PLAN_FMT_G_MAX];
        plan_fmt_g(got, x, 17);
        char *end = NULL;
        const double back = strtod(got, &end);
        TEST_ASSERT_TRUE_MESSAGE(*end == '\0', got);
        TEST_ASSERT_TRUE_MESSAGE(memcmp(&back, &x, sizeof x) == 0, got);
        ++n;
    }
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_fmt_g_ShouldMatchPrintf_WhenRandomDoublesOfEveryKind);
    RUN_TEST(test_fmt_f_ShouldMatchPrintf_WhenRandomDoublesOfEveryKind);
    RUN_TEST(test_fmt_f_ShouldRoundTiesToEven_WhenTheValueIsExactlyHalfway);
    RUN_TEST(test_fmt_g17_ShouldReadBackAsTheSameDouble_WhenAnyFiniteDouble);
    return UNITY_END();
}
