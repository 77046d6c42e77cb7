/* The constraint sample: golden values, partials against differences, consistency. */
#include <math.h>
#include <stdio.h>

#include "scara_dyn.h"
#include "scara_eval.h"
#include "support.h"
#include "unity.h"

void setUp(void) {}
void tearDown(void) {}

/* tests/data/golden_thesis_spiral.json: computed by an implementation of model.md written
 * independently of this project (symbolic, automatic differentiation). Columns: gamma,
 * gamma_d, gamma_dd, gamma_ddd, r[2], q[2], qd[2], qdd[2], tau[2], I[2], dI[2], U[2]. */
static const double k_golden[6][20] = {
    {0.3, 0.5, 2.0, 10.0, 0.1097384455636103, 0.1773772807132986, -0.5813762635977799, 2.3731675815869426, -0.5689408852116918, -0.21746893028107622, -1.4293736909309396, -1.224910990567274, -5.8269628871350445, -0.2284200009982999, -1.2139506014864676, -0.12690000055461106, -1.6363332278692526, -0.27177223363911657, -6.38094971961487, -0.9004029378925771},
    {1.0, 1.2, -1.0, -20.0, 0.2911235225818745, 0.09346413208730651, -0.8805191331000546, 1.8989691414778997, -0.033890831687089396, -0.9849976494833431, 0.9605043246795774, 0.24235793785669069, 2.853977199533368, -0.1245242473950491, 0.5945785832361183, -0.06918013744169395, -1.7402500271455439, 0.7324102107819869, 1.612358507474598, -2.0460542677828832},
    {1.8407, 0.8, 0.5, 5.0, 0.43282193130150887, -0.05987105314581871, -0.7970723565716861, 1.1029698655585913, 1.2020154388103777e-05, -0.6812913514720794, -0.7302071604308419, 0.47664547477294683, -2.8536022579091247, -0.25709362409539027, -0.5945004703977343, -0.1428297911641057, -7.9785158794188415, -0.3108405616456756, -1.8233362938492343, -1.7991978001143942},
    {2.5, 1.0, -3.0, 0.0, 0.35925439197447495, -0.24045760970083838, -1.271566384493098, 1.1385437003638215, -1.5961572761613967, 1.0148826050762378, 2.3699477073535715, -1.4323144281961304, 8.588048523448096, 0.715465664330194, 1.7891767757183534, 0.3974809246278856, 19.381975302950774, 0.3498411529218277, -2.1971147219048888, 3.4184615934133795},
    {3.3, 0.3, 1.0, -8.0, -0.11450260263700665, -0.3583901428183517, -2.8006510731226326, 1.5116003283676003, -0.3351378392660293, -0.3370688317498267, -0.6780417943389545, -1.5914181198871231, -3.4429962404484873, -0.3593425245567016, -0.7172908834267682, -0.19963473586483427, 10.644228225351464, 0.9373064726492849, -3.7073131376304875, -1.4005763082457787},
    {0.0, 0.0, 0.0, 0.0, 0.0, 0.2, -0.07029597581312008, 2.414071828110925, -0.0, 0.0, -0.0, 0.0, -0.0, 0.0, -0.0, 0.0, 0.0, 0.0, 0.0, 0.0},
};

static void test_eval_ShouldMatchTheIndependentGoldenSamplesOnThesisSpiral(void)
{
    scara_robot_t robot;
    scara_motor_t motors[SCARA_MAX_JOINTS];
    scara_path_t path;
    scara_jpath_t jp;
    fixture_thesis_robot(&robot, motors);
    fixture_path(0, 0, &path);
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_jpath_init(&jp, &robot, &path, NULL));
    for (int s = 0; s < 6; ++s)
    {
        const double *g = k_golden[s];
        const scara_real_t x[4] = {(scara_real_t)g[0], (scara_real_t)g[1], (scara_real_t)g[2], (scara_real_t)g[3]};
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
                    const scara_real_t *vp[9] = {op.q, op.qd, op.qdd, op.qddd, op.tau, op.tau_dot, op.i, op.di, op.u};
                    const scara_real_t *vm[9] = {om.q, om.qd, om.qdd, om.qddd, om.tau, om.tau_dot, om.i, om.di, om.u};
                    const scara_real_t (*gr[9])[SCARA_N_PARTIALS] = {grad.q, grad.qd, grad.qdd, grad.qddd, grad.tau,
                                                                      grad.tau_dot, grad.i, grad.di, grad.u};
                    const scara_real_t *va[9] = {out.q, out.qd, out.qdd, out.qddd, out.tau, out.tau_dot, out.i, out.di, out.u};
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
                                snprintf(msg, sizeof msg, "robot %d path %d field %d joint %u d/dx%d: %g vs %g", ri, pi,
                                         f, j, k, fd, (double)gr[f][j][k]);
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
        scara_real_t x[4] = {(scara_real_t)test_rng_uniform(&rng, 0, 1) * path.gamma_f, (scara_real_t)test_rng_uniform(&rng, 0, 1),
                             (scara_real_t)test_rng_uniform(&rng, -3, 3), (scara_real_t)test_rng_uniform(&rng, -30, 30)};
        scara_sample_t out;
        scara_real_t tau[3], taud[3];
        TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_eval_sample(&jp, motors, x, &out, NULL));
        scara_dyn_inverse(&robot, out.q, out.qd, out.qdd, out.qddd, tau, taud);
        for (int j = 0; j < 3; ++j)
        {
            TEST_ASSERT_TRUE(test_close(tau[j], out.tau[j], TEST_IDENTITY_TOL * 10, 1.0));
            TEST_ASSERT_TRUE(test_close(taud[j], out.tau_dot[j], TEST_IDENTITY_TOL * 10, 1.0));
            /* I = tau / (N Kt) */
            TEST_ASSERT_TRUE(test_close(out.tau[j] / (motors[j].gear * motors[j].kt), out.i[j], TEST_IDENTITY_TOL * 10, 1e-3));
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
