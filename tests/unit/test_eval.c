/* The constraint sample: golden values, partials against differences, consistency. */
#include <math.h>
#include <stdio.h>

#include "golden_thesis_spiral.h"
#include "scara_dyn.h"
#include "scara_eval.h"
#include "support.h"
#include "unity.h"

void setUp(void)
{
}
void tearDown(void)
{
}

/* k_golden: the independent samples of tests/data/golden_thesis_spiral.json, generated into
 * golden_thesis_spiral.h by tests/unit/gen_golden.py (columns listed there). */

static void test_eval_ShouldMatchTheIndependentGoldenSamplesOnThesisSpiral(void)
{
    scara_robot_t robot;
    scara_motor_t motors[SCARA_MAX_JOINTS];
    scara_path_t path;
    scara_jpath_t jp;
    fixture_thesis_robot(&robot, motors);
    fixture_path(0, 0, &path);
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_jpath_init(&jp, &robot, &path, NULL));
    for (int s = 0; s < GOLDEN_N_SAMPLES; ++s)
    {
        const double *g = k_golden[s];
        const scara_real_t x[4] = {(scara_real_t)g[0], (scara_real_t)g[1], (scara_real_t)g[2],
                                   (scara_real_t)g[3]};
        scara_sample_t out;
        TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_eval_sample(&jp, motors, x, &out, NULL));
        const scara_real_t *got[8] = {out.r, out.q, out.qd, out.qdd, out.tau, out.i, out.di, out.u};
        for (int f = 0; f < 8; ++f)
        {
            for (int j = 0; j < 2; ++j)
            {
                /* relative, with an absolute floor at 1 (SI unit): every quantity here is of order 1,
                 * and qd1 of sample 3 is 1.2e-5 only by cancellation */
                if (!test_close(g[4 + 2 * f + j], got[f][j], TEST_GOLDEN_TOL, 1.0))
                {
                    char msg[160];
                    snprintf(msg, sizeof msg, "sample %d field %d joint %d: %.15g vs %.15g", s, f, j,
                             g[4 + 2 * f + j], (double)got[f][j]);
                    TEST_FAIL_MESSAGE(msg);
                }
            }
        }
    }
}

/* Every quantity's partial derivative against central differences of eval itself, at random
 * samples on every fixture path of both arms. */
static void test_eval_PartialsShouldMatchCentralDifferencesForEveryQuantity(void)
{
    scara_robot_t robots[2];
    scara_motor_t motors[2][SCARA_MAX_JOINTS];
    fixture_thesis_robot(&robots[0], motors[0]);
    fixture_rrp_robot(&robots[1], motors[1]);
    test_rng_t rng = {2024};
    const double steps[4] = {TEST_FD_STEP_SHARP, TEST_FD_STEP_SHARP, TEST_FD_STEP, TEST_FD_STEP};
    int checked = 0;
    for (int ri = 0; ri < 2; ++ri)
    {
        const unsigned n = robots[ri].n_joints;
        for (int pi = 0; pi < FIXTURE_N_PATHS; ++pi)
        {
            scara_path_t path;
            scara_jpath_t jp;
            fixture_path(pi, ri, &path);
            TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_jpath_init(&jp, &robots[ri], &path, NULL));
            for (int t = 0; t < 40; ++t)
            {
                scara_real_t x[4] = {(scara_real_t)test_rng_uniform(&rng, 0.02, 0.98) * path.gamma_f,
                                     (scara_real_t)test_rng_uniform(&rng, 0.0, 1.5),
                                     (scara_real_t)test_rng_uniform(&rng, -5, 5),
                                     (scara_real_t)test_rng_uniform(&rng, -50, 50)};
                scara_sample_t out, op, om;
                scara_sample_grad_t grad;
                TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_eval_sample(&jp, motors[ri], x, &out, &grad));
                for (int k = 0; k < 4; ++k)
                {
                    scara_real_t xp[4] = {x[0], x[1], x[2], x[3]}, xm[4] = {x[0], x[1], x[2], x[3]};
                    xp[k] = (scara_real_t)(x[k] + steps[k]);
                    xm[k] = (scara_real_t)(x[k] - steps[k]);
                    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_eval_sample(&jp, motors[ri], xp, &op, NULL));
                    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_eval_sample(&jp, motors[ri], xm, &om, NULL));
                    const scara_real_t *vp[9] = {op.q,       op.qd, op.qdd, op.qddd, op.tau,
                                                 op.tau_dot, op.i,  op.di,  op.u};
                    const scara_real_t *vm[9] = {om.q,       om.qd, om.qdd, om.qddd, om.tau,
                                                 om.tau_dot, om.i,  om.di,  om.u};
                    const scara_real_t(*gr[9])[SCARA_N_PARTIALS] = {grad.q,    grad.qd,  grad.qdd,
                                                                    grad.qddd, grad.tau, grad.tau_dot,
                                                                    grad.i,    grad.di,  grad.u};
                    const scara_real_t *va[9] = {out.q,       out.qd, out.qdd, out.qddd, out.tau,
                                                 out.tau_dot, out.i,  out.di,  out.u};
                    for (int f = 0; f < 9; ++f)
                    {
                        for (unsigned j = 0; j < n; ++j)
                        {
                            double fd = ((double)vp[f][j] - (double)vm[f][j]) / (2 * steps[k]);
                            /* scale: the quantity's own size per unit of x[k] */
                            double scale = fmax(1.0, fabs((double)va[f][j]));
                            if (!test_close(fd, gr[f][j][k], TEST_FD_TOL * 10, scale))
                            {
                                char msg[160];
                                snprintf(msg, sizeof msg,
                                         "robot %d path %d field %d joint %u d/dx%d: %g vs %g", ri, pi, f, j,
                                         k, fd, (double)gr[f][j][k]);
                                TEST_FAIL_MESSAGE(msg);
                            }
                            ++checked;
                        }
                    }
                    for (int a = 0; a < 3; ++a)
                    {
                        double fd = ((double)op.r[a] - (double)om.r[a]) / (2 * steps[k]);
                        TEST_ASSERT_TRUE(test_close(fd, grad.r[a][k], TEST_FD_TOL * 10, 1.0));
                    }
                }
            }
        }
    }
    TEST_ASSERT_GREATER_THAN(10000, checked);
}

static void test_eval_ShouldAgreeWithTheJointSpaceInverseModel(void)
{
    scara_robot_t robot;
    scara_motor_t motors[SCARA_MAX_JOINTS];
    scara_path_t path;
    scara_jpath_t jp;
    fixture_rrp_robot(&robot, motors);
    fixture_path(3, 1, &path);
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_jpath_init(&jp, &robot, &path, NULL));
    test_rng_t rng = {5};
    for (int t = 0; t < 100; ++t)
    {
        scara_real_t x[4] = {(scara_real_t)test_rng_uniform(&rng, 0, 1) * path.gamma_f,
                             (scara_real_t)test_rng_uniform(&rng, 0, 1),
                             (scara_real_t)test_rng_uniform(&rng, -3, 3),
                             (scara_real_t)test_rng_uniform(&rng, -30, 30)};
        scara_sample_t out;
        scara_real_t tau[3], taud[3];
        TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_eval_sample(&jp, motors, x, &out, NULL));
        scara_dyn_inverse(&robot, out.q, out.qd, out.qdd, out.qddd, tau, taud);
        for (int j = 0; j < 3; ++j)
        {
            TEST_ASSERT_TRUE(test_close(tau[j], out.tau[j], TEST_IDENTITY_TOL * 10, 1.0));
            TEST_ASSERT_TRUE(test_close(taud[j], out.tau_dot[j], TEST_IDENTITY_TOL * 10, 1.0));
            /* I = tau / (N Kt) */
            TEST_ASSERT_TRUE(test_close(out.tau[j] / (motors[j].gear * motors[j].kt), out.i[j],
                                        TEST_IDENTITY_TOL * 10, 1e-3));
        }
    }
}

static void test_eval_ShouldGiveZeroVoltageAtRestAtBothEndsForScara2r(void)
{
    /* model.md sec. 6: with gamma_d = gamma_dd = gamma_ddd = 0 the voltage is 0 V */
    scara_robot_t robot;
    scara_motor_t motors[SCARA_MAX_JOINTS];
    scara_path_t path;
    scara_jpath_t jp;
    fixture_thesis_robot(&robot, motors);
    fixture_path(0, 0, &path);
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_jpath_init(&jp, &robot, &path, NULL));
    const scara_real_t ends[2] = {SCARA_R(0.0), path.gamma_f};
    for (int e = 0; e < 2; ++e)
    {
        const scara_real_t x[4] = {ends[e], 0, 0, 0};
        scara_sample_t out;
        TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_eval_sample(&jp, motors, x, &out, NULL));
        for (int j = 0; j < 2; ++j)
        {
            TEST_ASSERT_DOUBLE_WITHIN(1e-12, 0.0, out.u[j]);
            TEST_ASSERT_DOUBLE_WITHIN(1e-12, 0.0, out.i[j]);
        }
    }
}

static void test_eval_ShouldRejectNonFiniteInputAndNullPointers(void)
{
    scara_robot_t robot;
    scara_motor_t motors[SCARA_MAX_JOINTS];
    scara_path_t path;
    scara_jpath_t jp;
    fixture_thesis_robot(&robot, motors);
    fixture_path(0, 0, &path);
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_jpath_init(&jp, &robot, &path, NULL));
    scara_sample_t out;
    for (int k = 0; k < 4; ++k)
    {
        scara_real_t x[4] = {SCARA_R(1.0), SCARA_R(0.5), 0, 0};
        x[k] = (scara_real_t)NAN;
        TEST_ASSERT_EQUAL_INT(SCARA_E_NONFINITE, scara_eval_sample(&jp, motors, x, &out, NULL));
        x[k] = (scara_real_t)INFINITY;
        TEST_ASSERT_EQUAL_INT(SCARA_E_NONFINITE, scara_eval_sample(&jp, motors, x, &out, NULL));
    }
    const scara_real_t x[4] = {SCARA_R(1.0), SCARA_R(0.5), 0, 0};
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_eval_sample(NULL, motors, x, &out, NULL));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_eval_sample(&jp, NULL, x, &out, NULL));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_eval_sample(&jp, motors, x, NULL, NULL));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_eval_ShouldMatchTheIndependentGoldenSamplesOnThesisSpiral);
    RUN_TEST(test_eval_PartialsShouldMatchCentralDifferencesForEveryQuantity);
    RUN_TEST(test_eval_ShouldAgreeWithTheJointSpaceInverseModel);
    RUN_TEST(test_eval_ShouldGiveZeroVoltageAtRestAtBothEndsForScara2r);
    RUN_TEST(test_eval_ShouldRejectNonFiniteInputAndNullPointers);
    return UNITY_END();
}
