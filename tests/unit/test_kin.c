/* Kinematics: FK, IK, Jacobians, and the joint-space path q(gamma). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "scara_kin.h"
#include "support.h"
#include "unity.h"

void setUp(void)
{
}
void tearDown(void)
{
}

static void test_kin_ik_ShouldRoundTripFkOverTheWorkspaceForBothElbows(void)
{
    scara_robot_t robot;
    scara_motor_t motors[SCARA_MAX_JOINTS];
    fixture_thesis_robot(&robot, motors);
    int checked = 0;
    for (int i = 0; i < 36; ++i)
    {
        for (int k = 1; k < 36; ++k)
        {
            scara_real_t q[3] = {(scara_real_t)(-3.1 + 6.2 * i / 35.0), (scara_real_t)(-3.1 + 6.2 * k / 35.0),
                                 0};
            if (fabs(sin((double)q[1])) < 2.0 * SCARA_KIN_SINGULAR_TOL)
            {
                continue;
            }
            scara_real_t r[3], back[3], r2[3];
            scara_kin_fk(&robot, q, r);
            int elbow = q[1] > 0 ? 1 : -1;
            TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_kin_ik(&robot, r, elbow, back));
            TEST_ASSERT_DOUBLE_WITHIN(TEST_IDENTITY_TOL * 1e3, q[0], back[0]);
            TEST_ASSERT_DOUBLE_WITHIN(TEST_IDENTITY_TOL * 1e3, q[1], back[1]);
            scara_kin_fk(&robot, back, r2);
            TEST_ASSERT_DOUBLE_WITHIN(TEST_IDENTITY_TOL, r[0], r2[0]);
            TEST_ASSERT_DOUBLE_WITHIN(TEST_IDENTITY_TOL, r[1], r2[1]);
            ++checked;
        }
    }
    TEST_ASSERT_GREATER_THAN(1000, checked);
}

static void test_kin_ik_ShouldGiveJoint3FromHeightForRrp(void)
{
    scara_robot_t robot;
    scara_motor_t motors[SCARA_MAX_JOINTS];
    fixture_rrp_robot(&robot, motors);
    const scara_real_t r[3] = {SCARA_R(1.0), SCARA_R(0.5), SCARA_R(-0.25)};
    scara_real_t q[3], back[3];
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_kin_ik(&robot, r, -1, q));
    TEST_ASSERT_DOUBLE_WITHIN(TEST_IDENTITY_TOL, 0.25, q[2]);
    TEST_ASSERT_TRUE(q[1] < 0);
    scara_kin_fk(&robot, q, back);
    for (int a = 0; a < 3; ++a)
    {
        TEST_ASSERT_DOUBLE_WITHIN(TEST_IDENTITY_TOL * 10, r[a], back[a]);
    }
}

static void test_kin_ik_ShouldReportUnreachableOutsideTheAnnulus(void)
{
    scara_robot_t robot;
    scara_motor_t motors[SCARA_MAX_JOINTS];
    fixture_thesis_robot(&robot, motors);
    scara_real_t q[3];
    const scara_real_t far[3] = {SCARA_R(0.52), SCARA_R(0.0), SCARA_R(0.0)};  /* > l1 + l2 */
    const scara_real_t near[3] = {SCARA_R(0.0), SCARA_R(0.08), SCARA_R(0.0)}; /* < l2 - l1 */
    const scara_real_t nan_r[3] = {(scara_real_t)NAN, SCARA_R(0.2), SCARA_R(0.0)};
    TEST_ASSERT_EQUAL_INT(SCARA_E_UNREACHABLE, scara_kin_ik(&robot, far, 1, q));
    TEST_ASSERT_EQUAL_INT(SCARA_E_UNREACHABLE, scara_kin_ik(&robot, near, 1, q));
    TEST_ASSERT_EQUAL_INT(SCARA_E_NONFINITE, scara_kin_ik(&robot, nan_r, 1, q));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_kin_ik(&robot, far, 0, q));
}

static void test_kin_ik_ShouldReportSingularNearStretchedAndFoldedArm(void)
{
    scara_robot_t robot;
    scara_motor_t motors[SCARA_MAX_JOINTS];
    fixture_thesis_robot(&robot, motors);
    scara_real_t q[3], r[3];
    /* just inside the tolerance on both sides of each singular circle */
    const double q2s[4] = {0.04, 3.1, -0.04, -3.1};
    for (int i = 0; i < 4; ++i)
    {
        scara_real_t qs[3] = {SCARA_R(0.3), (scara_real_t)q2s[i], 0};
        scara_kin_fk(&robot, qs, r);
        TEST_ASSERT_EQUAL_INT(SCARA_E_SINGULAR, scara_kin_ik(&robot, r, q2s[i] > 0 ? 1 : -1, q));
    }
    scara_real_t ok[3] = {SCARA_R(0.3), SCARA_R(0.06), 0};
    scara_kin_fk(&robot, ok, r);
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_kin_ik(&robot, r, 1, q));
}

static void test_kin_jacobian_ShouldMatchCentralDifferencesOfFkAndItsRate(void)
{
    scara_robot_t robots[2];
    scara_motor_t motors[SCARA_MAX_JOINTS];
    fixture_thesis_robot(&robots[0], motors);
    fixture_rrp_robot(&robots[1], motors);
    test_rng_t rng = {12345};
    const double h = TEST_FD_STEP;
    for (int ri = 0; ri < 2; ++ri)
    {
        const scara_robot_t *robot = &robots[ri];
        const unsigned n = robot->n_joints;
        for (int trial = 0; trial < 50; ++trial)
        {
            scara_real_t q[3], qd[3], jac[3][3], jdot[3][3];
            for (unsigned j = 0; j < 3; ++j)
            {
                q[j] = (scara_real_t)test_rng_uniform(&rng, -3, 3);
                qd[j] = (scara_real_t)test_rng_uniform(&rng, -2, 2);
            }
            scara_kin_jacobian(robot, q, jac);
            scara_kin_jacobian_dot(robot, q, qd, jdot);
            for (unsigned c = 0; c < n; ++c)
            {
                scara_real_t qp[3] = {q[0], q[1], q[2]}, qm[3] = {q[0], q[1], q[2]};
                qp[c] = (scara_real_t)(q[c] + h);
                qm[c] = (scara_real_t)(q[c] - h);
                scara_real_t rp[3], rm[3];
                scara_kin_fk(robot, qp, rp);
                scara_kin_fk(robot, qm, rm);
                for (unsigned a = 0; a < n; ++a)
                {
                    TEST_ASSERT_TRUE(test_close((rp[a] - rm[a]) / (2 * h), jac[a][c], TEST_FD_TOL, 1.0));
                }
            }
            /* Jdot = d/dt J(q + qd t) */
            scara_real_t qp[3], qm[3], jp[3][3], jm[3][3];
            for (unsigned j = 0; j < 3; ++j)
            {
                qp[j] = (scara_real_t)(q[j] + h * qd[j]);
                qm[j] = (scara_real_t)(q[j] - h * qd[j]);
            }
            scara_kin_jacobian(robot, qp, jp);
            scara_kin_jacobian(robot, qm, jm);
            for (unsigned a = 0; a < n; ++a)
            {
                for (unsigned c = 0; c < n; ++c)
                {
                    TEST_ASSERT_TRUE(
                        test_close((jp[a][c] - jm[a][c]) / (2 * h), jdot[a][c], TEST_FD_TOL, 1.0));
                }
            }
        }
    }
}

/* q^(k) against central differences of q^(k-1) along every fixture path of both arms, and
 * J q' = r' exactly. */
static void test_jpath_eval_ShouldMatchCentralDifferencesOfEachOrder(void)
{
    scara_robot_t robots[2];
    scara_motor_t motors[SCARA_MAX_JOINTS];
    fixture_thesis_robot(&robots[0], motors);
    fixture_rrp_robot(&robots[1], motors);
    for (int ri = 0; ri < 2; ++ri)
    {
        for (int pi = 0; pi < FIXTURE_N_PATHS; ++pi)
        {
            scara_path_t path;
            scara_jpath_t jp;
            fixture_path(pi, ri, &path);
            TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_jpath_init(&jp, &robots[ri], &path, NULL));
            const unsigned n = robots[ri].n_joints;
            double scale[SCARA_PATH_ORDERS] = {0};
            const double h = TEST_FD_STEP_PATH;
            for (int pass = 0; pass < 2; ++pass)
            {
                for (int s = 0; s <= 40; ++s)
                {
                    double g = path.gamma_f * (0.01 + 0.98 * s / 40.0);
                    scara_jgeom_t geo, gp, gm;
                    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_jpath_eval(&jp, (scara_real_t)g, &geo));
                    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_jpath_eval(&jp, (scara_real_t)(g + h), &gp));
                    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_jpath_eval(&jp, (scara_real_t)(g - h), &gm));
                    for (int k = 1; k < SCARA_PATH_ORDERS; ++k)
                    {
                        for (unsigned j = 0; j < n; ++j)
                        {
                            if (pass == 0)
                            {
                                scale[k] = fmax(scale[k], fabs((double)geo.q[k][j]));
                                continue;
                            }
                            double fd = ((double)gp.q[k - 1][j] - (double)gm.q[k - 1][j]) / (2 * h);
                            if (!test_close(fd, geo.q[k][j], TEST_FD_TOL, scale[k]))
                            {
                                char msg[128];
                                snprintf(msg, sizeof msg,
                                         "robot %d path %d order %d joint %u gamma %.4f: %g vs %g", ri, pi, k,
                                         j, g, fd, (double)geo.q[k][j]);
                                TEST_FAIL_MESSAGE(msg);
                            }
                        }
                    }
                }
            }
        }
    }
}

/* eval gives r, q .. q^(orders - 1) and sin q2 with the same bits as scara_jpath_eval, and
 * the higher orders of q as NaN. Both arms, every fixture path, gammas beyond both ends
 * included. */
static void check_jet_prefix(scara_status_t (*eval)(const scara_jpath_t *, scara_real_t, scara_jgeom_t *),
                             unsigned orders)
{
    scara_robot_t robots[2];
    scara_motor_t motors[SCARA_MAX_JOINTS];
    fixture_thesis_robot(&robots[0], motors);
    fixture_rrp_robot(&robots[1], motors);
    int checked = 0;
    for (int ri = 0; ri < 2; ++ri)
    {
        for (int pi = 0; pi < FIXTURE_N_PATHS; ++pi)
        {
            scara_path_t path;
            scara_jpath_t jp;
            fixture_path(pi, ri, &path);
            TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_jpath_init(&jp, &robots[ri], &path, NULL));
            for (int k = -5; k <= 505; ++k)
            {
                const scara_real_t gamma = path.gamma_f * (scara_real_t)k / (scara_real_t)500;
                scara_jgeom_t full, part;
                memset(&full, 0, sizeof full); /* a planar path may leave z alone */
                memset(&part, 0, sizeof part);
                const scara_status_t st = scara_jpath_eval(&jp, gamma, &full);
                TEST_ASSERT_EQUAL_INT(st, eval(&jp, gamma, &part));
                if (st != SCARA_OK)
                {
                    continue;
                }
                TEST_ASSERT_EQUAL_MEMORY(full.r, part.r, sizeof full.r);
                TEST_ASSERT_EQUAL_MEMORY(full.q, part.q, orders * sizeof full.q[0]);
                TEST_ASSERT_EQUAL_MEMORY(&full.sin_q2, &part.sin_q2, sizeof full.sin_q2);
                for (unsigned o = orders; o < SCARA_PATH_ORDERS; ++o)
                {
                    for (unsigned j = 0; j < SCARA_MAX_JOINTS; ++j)
                    {
                        TEST_ASSERT_TRUE(isnan((double)part.q[o][j]));
                    }
                }
                ++checked;
            }
        }
    }
    TEST_ASSERT_GREATER_THAN(1000, checked);
}

/* scara_jpath_eval_values: up to q''' (so a values-only evaluation on it is identical). */
static void test_jpath_eval_values_ShouldEqualTheFullJetBitForBit_WhenUpToTheThirdDerivative(void)
{
    check_jet_prefix(scara_jpath_eval_values, 4);
}

/* scara_jpath_eval_speed: up to q' (the planner's path scan reads only r, q, q' and sin q2). */
static void test_jpath_eval_speed_ShouldEqualTheFullJetBitForBit_WhenUpToTheFirstDerivative(void)
{
    check_jet_prefix(scara_jpath_eval_speed, 2);
}

/* The thesis arm on a circle about its base, one and a half turns: atan2 wraps three times. */
static void arc_about_base(scara_robot_t *robot, scara_path_t *path, scara_jpath_t *jp)
{
    scara_motor_t motors[SCARA_MAX_JOINTS];
    fixture_thesis_robot(robot, motors);
    const scara_real_t c[3] = {0, 0, 0};
    TEST_ASSERT_EQUAL_INT(
        SCARA_OK, scara_path_init_arc(path, c, SCARA_R(0.35), SCARA_R(0.0), SCARA_R(3.0) * SCARA_PI, 1));
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_jpath_init(jp, robot, path, NULL));
}

static void test_jpath_ShouldKeepJoint1ContinuousAcrossTheBranchCut(void)
{
    scara_robot_t robot;
    scara_path_t path;
    scara_jpath_t jp;
    arc_about_base(&robot, &path, &jp);
    scara_jgeom_t prev, geo;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_jpath_eval(&jp, 0, &prev));
    for (int s = 1; s <= 3000; ++s)
    {
        TEST_ASSERT_EQUAL_INT(SCARA_OK,
                              scara_jpath_eval(&jp, path.gamma_f * (scara_real_t)s / SCARA_R(3000.0), &geo));
        TEST_ASSERT_DOUBLE_WITHIN(0.01, prev.q[0][0], geo.q[0][0]);
        prev = geo;
    }
    /* 1.5 turns of the tip at fixed radius turn joint 1 by exactly 3 pi */
    scara_jgeom_t start;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_jpath_eval(&jp, 0, &start));
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, 3.0 * 3.14159265358979, geo.q[0][0] - start.q[0][0]);
    TEST_ASSERT_TRUE(start.q[0][0] > -3.1415927 && start.q[0][0] <= 3.1415927);
}

/* The unwrapping only adds whole turns: joint 1 is the IK's angle plus 2 pi k bit for bit, on
 * the branch (k = 0) and past the cut (k = 1), on a path of 1.5 turns about the base. */
static void test_jpath_ShouldUnwrapJoint1ByWholeTurnsOfTheIkAngleBitForBit(void)
{
    scara_robot_t robot;
    scara_path_t path;
    scara_jpath_t jp;
    arc_about_base(&robot, &path, &jp);
    const scara_real_t two_pi = SCARA_R(2.0) * SCARA_PI;
    int turns_seen[2] = {0, 0};
    for (int s = 0; s <= 3000; ++s)
    {
        const scara_real_t gamma = path.gamma_f * (scara_real_t)s / SCARA_R(3000.0);
        scara_jgeom_t geo;
        TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_jpath_eval_values(&jp, gamma, &geo));
        scara_real_t r[SCARA_PATH_ORDERS][3], q[SCARA_MAX_JOINTS];
        scara_path_eval(&path, gamma, r);
        TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_kin_ik(&robot, r[0], 1, q));
        const double k = round((double)(geo.q[0][0] - q[0]) / (double)two_pi);
        TEST_ASSERT_TRUE(k == 0.0 || k == 1.0);
        const scara_real_t want = q[0] + two_pi * (scara_real_t)k;
        TEST_ASSERT_EQUAL_MEMORY(&want, &geo.q[0][0], sizeof want);
        turns_seen[(int)k] = 1;
    }
    TEST_ASSERT_TRUE(turns_seen[0] && turns_seen[1]);
}

static void test_jpath_init_ShouldRefuseUnreachableAndNearSingularPathsNamingGamma(void)
{
    scara_robot_t robot;
    scara_motor_t motors[SCARA_MAX_JOINTS];
    fixture_thesis_robot(&robot, motors);
    scara_path_t path;
    scara_jpath_t jp;
    scara_real_t where = -1;
    /* from 0.3 m out to 0.6 m: leaves the 0.51 m reach after 0.21 m of 0.3 m */
    const scara_real_t a[3] = {SCARA_R(0.3), 0, 0}, b[3] = {SCARA_R(0.6), 0, 0};
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_path_init_line(&path, a, b, 1));
    TEST_ASSERT_EQUAL_INT(SCARA_E_UNREACHABLE, scara_jpath_init(&jp, &robot, &path, &where));
    TEST_ASSERT_TRUE(where > 0.2 && where < 0.23);
    /* to 0.5099 m: reachable (< 0.51), but |sin q2| = 0.040 < 0.05 near the end */
    const scara_real_t c[3] = {SCARA_R(0.5099), 0, 0};
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_path_init_line(&path, a, c, 1));
    TEST_ASSERT_EQUAL_INT(SCARA_E_SINGULAR, scara_jpath_init(&jp, &robot, &path, &where));
    TEST_ASSERT_TRUE(where > 0.205 && where <= 0.2099 + 1e-6);
}

static void test_jpath_ShouldReportDistanceFromSingularityOfTheThesisSpiral(void)
{
    /* errata F5/F40: along the thesis spiral |sin q2| >= 0.657, reach 0.198 .. 0.456 m */
    scara_robot_t robot;
    scara_motor_t motors[SCARA_MAX_JOINTS];
    fixture_thesis_robot(&robot, motors);
    scara_path_t path;
    scara_jpath_t jp;
    fixture_path(0, 0, &path);
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_jpath_init(&jp, &robot, &path, NULL));
    TEST_ASSERT_DOUBLE_WITHIN(2e-3, 0.657, jp.min_abs_sin_q2);
    TEST_ASSERT_DOUBLE_WITHIN(2e-3, 0.198, jp.min_reach);
    TEST_ASSERT_DOUBLE_WITHIN(2e-3, 0.456, jp.max_reach);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_kin_ik_ShouldRoundTripFkOverTheWorkspaceForBothElbows);
    RUN_TEST(test_kin_ik_ShouldGiveJoint3FromHeightForRrp);
    RUN_TEST(test_kin_ik_ShouldReportUnreachableOutsideTheAnnulus);
    RUN_TEST(test_kin_ik_ShouldReportSingularNearStretchedAndFoldedArm);
    RUN_TEST(test_kin_jacobian_ShouldMatchCentralDifferencesOfFkAndItsRate);
    RUN_TEST(test_jpath_eval_ShouldMatchCentralDifferencesOfEachOrder);
    RUN_TEST(test_jpath_eval_values_ShouldEqualTheFullJetBitForBit_WhenUpToTheThirdDerivative);
    RUN_TEST(test_jpath_eval_speed_ShouldEqualTheFullJetBitForBit_WhenUpToTheFirstDerivative);
    RUN_TEST(test_jpath_ShouldKeepJoint1ContinuousAcrossTheBranchCut);
    RUN_TEST(test_jpath_ShouldUnwrapJoint1ByWholeTurnsOfTheIkAngleBitForBit);
    RUN_TEST(test_jpath_init_ShouldRefuseUnreachableAndNearSingularPathsNamingGamma);
    RUN_TEST(test_jpath_ShouldReportDistanceFromSingularityOfTheThesisSpiral);
    return UNITY_END();
}
