/* Paths: r and its derivatives, spline construction, argument checks. */
#include <math.h>
#include <stdio.h>

#include "scara_path.h"
#include "support.h"
#include "unity.h"

void setUp(void)
{
}
void tearDown(void)
{
}

/* Each derivative order against central differences of the order below it, at points
 * spread over the path and just beyond its ends. The step follows the path's own length
 * scale (a spline's segment length), and the error is measured relative to the largest
 * magnitude of that order along the path. */
static void check_derivatives(const scara_path_t *path)
{
    enum
    {
        N = 41
    };
    double seg = path->kind == SCARA_PATH_SPLINE ? path->gamma_f / (path->n_points - 1) : 1.0;
#ifdef SCARA_USE_FLOAT
    (void)seg; /* float: rounding, not truncation, limits the step */
    const double h = TEST_FD_STEP_PATH;
#else
    const double h = TEST_FD_STEP_PATH * (seg < 0.2 ? seg / 0.2 : 1.0);
#endif
    double scale[SCARA_PATH_ORDERS] = {0};
    for (int pass = 0; pass < 2; ++pass)
    {
        for (int s = 0; s < N; ++s)
        {
            double gamma = -0.05 * path->gamma_f + 1.1 * path->gamma_f * s / (N - 1);
            scara_real_t r[SCARA_PATH_ORDERS][3], rp[SCARA_PATH_ORDERS][3], rm[SCARA_PATH_ORDERS][3];
            scara_path_eval(path, (scara_real_t)gamma, r);
            scara_path_eval(path, (scara_real_t)(gamma + h), rp);
            scara_path_eval(path, (scara_real_t)(gamma - h), rm);
            for (int k = 1; k < SCARA_PATH_ORDERS; ++k)
            {
                for (int a = 0; a < 3; ++a)
                {
                    if (pass == 0)
                    {
                        scale[k] = fmax(scale[k], fabs((double)r[k][a]));
                        continue;
                    }
                    double fd = ((double)rp[k - 1][a] - (double)rm[k - 1][a]) / (2.0 * h);
                    if (!test_close(fd, r[k][a], TEST_FD_TOL, scale[k]))
                    {
                        char msg[128];
                        snprintf(msg, sizeof msg, "kind %d order %d axis %d gamma %.4f: %g vs %g", path->kind,
                                 k, a, gamma, fd, (double)r[k][a]);
                        TEST_FAIL_MESSAGE(msg);
                    }
                }
            }
        }
    }
}

static void test_path_eval_ShouldMatchCentralDifferencesForEveryKindAndOrder(void)
{
    for (int i = 0; i < FIXTURE_N_PATHS; ++i)
    {
        scara_path_t path;
        fixture_path(i, 0, &path);
        check_derivatives(&path);
        fixture_path(i, 1, &path);
        check_derivatives(&path);
    }
}

static void test_path_spiral_ShouldStartAndEndWhereTheModelSays(void)
{
    /* model.md sec. 8 and the errata (F39): r(0) = [0, 0.2], r(200 deg) = [-0.24900, -0.34205] */
    scara_path_t path;
    scara_real_t r[SCARA_PATH_ORDERS][3];
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_path_init_spiral(&path, SCARA_R(3.490658503988659), 1));
    scara_path_eval(&path, SCARA_R(0.0), r);
    TEST_ASSERT_DOUBLE_WITHIN(1e-6, 0.0, r[0][0]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-6, 0.2, r[0][1]);
    scara_path_eval(&path, path.gamma_f, r);
    TEST_ASSERT_DOUBLE_WITHIN(1e-5, -0.24900, r[0][0]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-5, -0.34205, r[0][1]);
}

static void test_path_line_and_arc_ShouldBeParametrisedByArcLength(void)
{
    for (int i = 1; i <= 2; ++i)
    {
        scara_path_t path;
        fixture_path(i, 0, &path);
        for (int s = 0; s <= 10; ++s)
        {
            scara_real_t r[SCARA_PATH_ORDERS][3];
            scara_path_eval(&path, path.gamma_f * (scara_real_t)s / SCARA_R(10.0), r);
            double speed = sqrt((double)(r[1][0] * r[1][0] + r[1][1] * r[1][1] + r[1][2] * r[1][2]));
            TEST_ASSERT_DOUBLE_WITHIN(TEST_IDENTITY_TOL * 10, 1.0, speed);
        }
    }
    /* arc from -90 deg to +90 deg of radius 0.15 about (0.2, 0): ends at (0.2, +-0.15) */
    scara_path_t arc;
    scara_real_t r[SCARA_PATH_ORDERS][3];
    fixture_path(2, 0, &arc);
    TEST_ASSERT_DOUBLE_WITHIN(1e-6, 3.14159265358979 * 0.15, arc.gamma_f);
    scara_path_eval(&arc, arc.gamma_f, r);
    TEST_ASSERT_DOUBLE_WITHIN(1e-6, 0.2, r[0][0]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-6, 0.15, r[0][1]);
}

static const scara_real_t k_points[5 * 3] = {SCARA_R(0.30),  SCARA_R(-0.20), SCARA_R(0.0),  SCARA_R(0.38),
                                             SCARA_R(0.00),  SCARA_R(-0.1),  SCARA_R(0.25), SCARA_R(0.18),
                                             SCARA_R(0.0),   SCARA_R(0.05),  SCARA_R(0.30), SCARA_R(0.05),
                                             SCARA_R(-0.15), SCARA_R(0.25),  SCARA_R(0.0)};

static void test_path_spline_ShouldInterpolateEveryPointAtItsChordLengthKnot(void)
{
    scara_path_t path;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_path_init_spline(&path, k_points, 5, 1));
    double t = 0.0;
    for (int i = 0; i < 5; ++i)
    {
        if (i > 0)
        {
            double dx = k_points[3 * i] - k_points[3 * i - 3], dy = k_points[3 * i + 1] - k_points[3 * i - 2];
            double dz = k_points[3 * i + 2] - k_points[3 * i - 1];
            t += sqrt(dx * dx + dy * dy + dz * dz);
        }
        TEST_ASSERT_DOUBLE_WITHIN(1e-6, t, path.knots[i]);
        scara_real_t r[SCARA_PATH_ORDERS][3];
        scara_path_eval(&path, (scara_real_t)t, r);
        for (int a = 0; a < 3; ++a)
        {
            TEST_ASSERT_DOUBLE_WITHIN(TEST_IDENTITY_TOL * 100, k_points[3 * i + a], r[0][a]);
        }
    }
}

static void test_path_spline_ShouldBeNaturalAtBothEndsAndC4AtInnerKnots(void)
{
    scara_path_t path;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_path_init_spline(&path, k_points, 5, 1));
    scara_real_t r[SCARA_PATH_ORDERS][3], left[SCARA_PATH_ORDERS][3], right[SCARA_PATH_ORDERS][3];
    const double scale = 1e3; /* r'''' is of order 1e3 m^-3 on this spline */
    scara_path_eval(&path, SCARA_R(0.0), r);
    for (int a = 0; a < 3; ++a)
    {
        TEST_ASSERT_DOUBLE_WITHIN(TEST_IDENTITY_TOL * scale * 100, 0.0, r[3][a]);
        TEST_ASSERT_DOUBLE_WITHIN(TEST_IDENTITY_TOL * scale * 100, 0.0, r[4][a]);
    }
    scara_path_eval(&path, path.gamma_f, r);
    for (int a = 0; a < 3; ++a)
    {
        TEST_ASSERT_DOUBLE_WITHIN(TEST_IDENTITY_TOL * scale * 100, 0.0, r[3][a]);
        TEST_ASSERT_DOUBLE_WITHIN(TEST_IDENTITY_TOL * scale * 100, 0.0, r[4][a]);
    }
    /* each derivative continuous across the inner knots: compare just left and right */
    const double dt = 1e-7 * path.gamma_f;
    for (unsigned i = 1; i + 1 < path.n_points; ++i)
    {
        scara_path_eval(&path, (scara_real_t)(path.knots[i] - dt), left);
        scara_path_eval(&path, (scara_real_t)(path.knots[i] + dt), right);
        for (int k = 0; k < SCARA_PATH_ORDERS; ++k)
        {
            for (int a = 0; a < 3; ++a)
            {
                TEST_ASSERT_TRUE(test_close(left[k][a], right[k][a], 1e-3, scale));
            }
        }
    }
}

static void test_path_spline_ShouldBeTheStraightLineForEvenlySpacedCollinearPoints(void)
{
    const scara_real_t pts[4 * 3] = {SCARA_R(0.1),  SCARA_R(0.2), SCARA_R(0.0),  SCARA_R(0.2),
                                     SCARA_R(0.25), SCARA_R(0.0), SCARA_R(0.3),  SCARA_R(0.3),
                                     SCARA_R(0.0),  SCARA_R(0.4), SCARA_R(0.35), SCARA_R(0.0)};
    scara_path_t path;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_path_init_spline(&path, pts, 4, 1));
    for (int s = 0; s <= 10; ++s)
    {
        scara_real_t r[SCARA_PATH_ORDERS][3];
        scara_path_eval(&path, path.gamma_f * (scara_real_t)s / SCARA_R(10.0), r);
        TEST_ASSERT_DOUBLE_WITHIN(TEST_IDENTITY_TOL * 1e3, 0.0, r[2][0]);
        TEST_ASSERT_DOUBLE_WITHIN(TEST_IDENTITY_TOL * 1e3, 0.0, r[2][1]);
        TEST_ASSERT_DOUBLE_WITHIN(TEST_IDENTITY_TOL * 1e3, 2.0 / sqrt(5.0), r[1][0]);
    }
}

static void test_path_init_ShouldRejectDegenerateOrInvalidInput(void)
{
    scara_path_t path;
    const scara_real_t p[3] = {SCARA_R(0.3), SCARA_R(0.1), SCARA_R(0.0)};
    const scara_real_t nan_p[3] = {(scara_real_t)NAN, SCARA_R(0.1), SCARA_R(0.0)};
    TEST_ASSERT_EQUAL_INT(SCARA_E_PATH, scara_path_init_line(&path, p, p, 1));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_path_init_line(&path, p, nan_p, 1));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_path_init_line(NULL, p, p, 1));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_path_init_line(&path, p, p, 0));
    TEST_ASSERT_EQUAL_INT(SCARA_E_PATH,
                          scara_path_init_arc(&path, p, SCARA_R(0.0), SCARA_R(0.0), SCARA_R(1.0), 1));
    TEST_ASSERT_EQUAL_INT(SCARA_E_PATH,
                          scara_path_init_arc(&path, p, SCARA_R(0.1), SCARA_R(1.0), SCARA_R(1.0), 1));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_path_init_spiral(&path, SCARA_R(-1.0), 1));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_path_init_spiral(&path, (scara_real_t)INFINITY, 1));
    TEST_ASSERT_EQUAL_INT(SCARA_E_PATH, scara_path_init_spline(&path, k_points, 2, 1));
    const scara_real_t repeated[3 * 3] = {SCARA_R(0.3), SCARA_R(0.1), SCARA_R(0.0),
                                          SCARA_R(0.3), SCARA_R(0.1), SCARA_R(0.0),
                                          SCARA_R(0.2), SCARA_R(0.1), SCARA_R(0.0)};
    TEST_ASSERT_EQUAL_INT(SCARA_E_PATH, scara_path_init_spline(&path, repeated, 3, 1));
    TEST_ASSERT_EQUAL_INT(SCARA_E_CAPACITY,
                          scara_path_init_spline(&path, k_points, SCARA_SPLINE_MAX_POINTS + 1, 1));
}

static void test_path_spline_ShouldHandleTheMaximumNumberOfPoints(void)
{
    scara_real_t pts[SCARA_SPLINE_MAX_POINTS * 3];
    for (int i = 0; i < SCARA_SPLINE_MAX_POINTS; ++i)
    {
        scara_real_t a = SCARA_R(0.1) * (scara_real_t)i;
        pts[3 * i] = SCARA_R(0.3) * SCARA_COS(a);
        pts[3 * i + 1] = SCARA_R(0.3) * SCARA_SIN(a);
        pts[3 * i + 2] = SCARA_R(0.0);
    }
    scara_path_t path;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_path_init_spline(&path, pts, SCARA_SPLINE_MAX_POINTS, 1));
#ifndef SCARA_USE_FLOAT
    /* 0.03 m segments: r^(5) jumps at the knots are so large that no float step resolves them */
    check_derivatives(&path);
#endif
    scara_real_t r[SCARA_PATH_ORDERS][3];
    scara_path_eval(&path, path.gamma_f, r);
    TEST_ASSERT_DOUBLE_WITHIN(TEST_IDENTITY_TOL * 100, pts[3 * (SCARA_SPLINE_MAX_POINTS - 1)], r[0][0]);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_path_eval_ShouldMatchCentralDifferencesForEveryKindAndOrder);
    RUN_TEST(test_path_spiral_ShouldStartAndEndWhereTheModelSays);
    RUN_TEST(test_path_line_and_arc_ShouldBeParametrisedByArcLength);
    RUN_TEST(test_path_spline_ShouldInterpolateEveryPointAtItsChordLengthKnot);
    RUN_TEST(test_path_spline_ShouldBeNaturalAtBothEndsAndC4AtInnerKnots);
    RUN_TEST(test_path_spline_ShouldBeTheStraightLineForEvenlySpacedCollinearPoints);
    RUN_TEST(test_path_init_ShouldRejectDegenerateOrInvalidInput);
    RUN_TEST(test_path_spline_ShouldHandleTheMaximumNumberOfPoints);
    return UNITY_END();
}
