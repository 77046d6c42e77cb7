/* Robot data: base parameters from physical links (model.md sec. 2) and the limits reset. */
#include <math.h>
#include <string.h>

#include "scara_robot.h"
#include "unity.h"

#ifdef SCARA_USE_FLOAT
#define TOL 1e-6 /* a few float ulps of values ~1..10 */
#else
#define TOL 1e-14
#endif

void setUp(void)
{
}
void tearDown(void)
{
}

static void robot_init(scara_robot_t *r, scara_model_t model)
{
    memset(r, 0, sizeof *r);
    r->model = model;
    r->n_joints = model == SCARA_MODEL_RRP ? 3u : 2u;
    r->l1 = SCARA_R(0.21);
    r->l2 = SCARA_R(0.30);
    r->m3 = SCARA_R(1.5);
}

static const scara_link_t k_links[2] = {{SCARA_R(8.0), SCARA_R(0.1), SCARA_R(0.05)},
                                        {SCARA_R(2.5), SCARA_R(0.15), SCARA_R(0.02)}};

static void test_robot_from_links_ShouldGiveTheBaseParametersOfModelSection2(void)
{
    scara_robot_t r;
    robot_init(&r, SCARA_MODEL_2R);
    r.l1my2 = SCARA_R(7.0); /* overwritten: the centre of mass lies on the link axis */
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_robot_from_links(&r, k_links, NULL, NULL));
    TEST_ASSERT_DOUBLE_WITHIN(TOL, 0.05 + 8.0 * 0.1 * 0.1 + 2.5 * 0.21 * 0.21, (double)r.zz1r);
    TEST_ASSERT_DOUBLE_WITHIN(TOL, 0.02 + 2.5 * 0.15 * 0.15, (double)r.zz2);
    TEST_ASSERT_DOUBLE_WITHIN(TOL, 0.21 * 2.5 * 0.15, (double)r.l1mx2);
    TEST_ASSERT_EQUAL_DOUBLE(0.0, (double)r.l1my2);
    for (int i = 0; i < SCARA_MAX_JOINTS; ++i)
    {
        TEST_ASSERT_EQUAL_DOUBLE(0.0, (double)r.ia[i]);
    }
}

static void test_robot_from_links_ShouldAddTheJoint3MassAtTheTipForRrp(void)
{
    scara_robot_t r;
    robot_init(&r, SCARA_MODEL_RRP);
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_robot_from_links(&r, k_links, NULL, NULL));
    TEST_ASSERT_DOUBLE_WITHIN(TOL, 0.05 + 8.0 * 0.01 + 2.5 * 0.0441 + 1.5 * 0.0441, (double)r.zz1r);
    TEST_ASSERT_DOUBLE_WITHIN(TOL, 0.02 + 2.5 * 0.0225 + 1.5 * 0.09, (double)r.zz2);
    TEST_ASSERT_DOUBLE_WITHIN(TOL, 0.21 * 2.5 * 0.15 + 0.21 * 1.5 * 0.30, (double)r.l1mx2);
}

static void test_robot_from_links_ShouldReflectRotorInertiaThroughTheGearSquared(void)
{
    const scara_real_t jm[3] = {SCARA_R(1.2e-5), SCARA_R(8e-6), SCARA_R(2e-6)};
    const scara_real_t gears[3] = {SCARA_R(60.0), SCARA_R(30.0), SCARA_R(628.3185307179587)};
    scara_robot_t r;
    robot_init(&r, SCARA_MODEL_RRP);
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_robot_from_links(&r, k_links, jm, gears));
    TEST_ASSERT_DOUBLE_WITHIN(TOL, 1.2e-5 * 3600.0, (double)r.ia[0]);
    TEST_ASSERT_DOUBLE_WITHIN(TOL, 8e-6 * 900.0, (double)r.ia[1]);
    /* prismatic joint: kg m^2 * (rad/m)^2 = kg */
    TEST_ASSERT_DOUBLE_WITHIN(1e-6, 2e-6 * 628.3185307179587 * 628.3185307179587, (double)r.ia[2]);
}

static void test_robot_from_links_ShouldRefuseBadArgumentsAndLeaveTheRobotUnchanged(void)
{
    const scara_real_t jm[2] = {SCARA_R(1e-5), SCARA_R(1e-5)};
    const scara_real_t gears_bad[2] = {SCARA_R(60.0), -SCARA_NO_LIMIT};
    scara_link_t bad[2];
    scara_robot_t r, before;
    robot_init(&r, SCARA_MODEL_2R);
    before = r;
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_robot_from_links(NULL, k_links, NULL, NULL));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_robot_from_links(&r, NULL, NULL, NULL));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_robot_from_links(&r, k_links, jm, NULL));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_robot_from_links(&r, k_links, jm, gears_bad));
    memcpy(bad, k_links, sizeof bad);
    bad[1].mass = SCARA_R(-1.0);
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_robot_from_links(&r, bad, NULL, NULL));
    memcpy(bad, k_links, sizeof bad);
    bad[0].izz = (scara_real_t)NAN;
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_robot_from_links(&r, bad, NULL, NULL));
    r.n_joints = 3; /* does not match SCARA_MODEL_2R */
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_robot_from_links(&r, k_links, NULL, NULL));
    r.n_joints = 2;
    r.l2 = SCARA_R(0.0);
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_robot_from_links(&r, k_links, NULL, NULL));
    r.l2 = before.l2;
    TEST_ASSERT_EQUAL_MEMORY(&before, &r, sizeof r);
}

static void test_limits_clear_ShouldMarkEveryLimitOfEveryJointNotEnforced(void)
{
    scara_limits_t l;
    memset(&l, 0, sizeof l);
    scara_limits_clear(&l);
    for (int i = 0; i < SCARA_MAX_JOINTS; ++i)
    {
        TEST_ASSERT_TRUE(isinf(l.u_max[i]) && l.u_max[i] > 0);
        TEST_ASSERT_TRUE(isinf(l.i_max[i]) && l.i_max[i] > 0);
        TEST_ASSERT_TRUE(isinf(l.di_max[i]) && l.di_max[i] > 0);
        TEST_ASSERT_TRUE(isinf(l.i_rms_max[i]) && l.i_rms_max[i] > 0);
        TEST_ASSERT_TRUE(isinf(l.qd_max[i]) && l.qd_max[i] > 0);
        TEST_ASSERT_TRUE(isinf(l.q_min[i]) && l.q_min[i] < 0);
        TEST_ASSERT_TRUE(isinf(l.q_max[i]) && l.q_max[i] > 0);
        TEST_ASSERT_TRUE(isinf(l.qdd_max[i]) && l.qdd_max[i] > 0);
        TEST_ASSERT_TRUE(isinf(l.qddd_max[i]) && l.qddd_max[i] > 0);
    }
    scara_limits_clear(NULL); /* tolerated: returns without writing */
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_robot_from_links_ShouldGiveTheBaseParametersOfModelSection2);
    RUN_TEST(test_robot_from_links_ShouldAddTheJoint3MassAtTheTipForRrp);
    RUN_TEST(test_robot_from_links_ShouldReflectRotorInertiaThroughTheGearSquared);
    RUN_TEST(test_robot_from_links_ShouldRefuseBadArgumentsAndLeaveTheRobotUnchanged);
    RUN_TEST(test_limits_clear_ShouldMarkEveryLimitOfEveryJointNotEnforced);
    return UNITY_END();
}
