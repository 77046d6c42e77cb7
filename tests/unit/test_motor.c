/* DC motor with gear: the armature identity. */
#include <math.h>

#include "scara_motor.h"
#include "support.h"
#include "unity.h"

void setUp(void)
{
}
void tearDown(void)
{
}

static void test_motor_ShouldSatisfyTheArmatureEquationUEqualsRIPlusLdIPlusKbNqd(void)
{
    scara_robot_t robot;
    scara_motor_t motors[SCARA_MAX_JOINTS];
    fixture_thesis_robot(&robot, motors);
    test_rng_t rng = {3};
    for (int t = 0; t < 1000; ++t)
    {
        const scara_motor_t *m = &motors[t % 2];
        scara_real_t tau = (scara_real_t)test_rng_uniform(&rng, -20, 20);
        scara_real_t taud = (scara_real_t)test_rng_uniform(&rng, -500, 500);
        scara_real_t qd = (scara_real_t)test_rng_uniform(&rng, -2, 2);
        scara_motor_state_t s = scara_motor_from_torque(m, tau, taud, qd);
        /* tau = N Kt I and the rate likewise */
        TEST_ASSERT_TRUE(test_close(tau, m->gear * m->kt * s.i, TEST_IDENTITY_TOL, 1.0));
        TEST_ASSERT_TRUE(test_close(taud, m->gear * m->kt * s.di, TEST_IDENTITY_TOL, 1.0));
        /* the armature ODE L dI/dt = U - R I - Kb N qd gives back the same current rate */
        TEST_ASSERT_TRUE(
            test_close(s.di, scara_motor_current_rate(m, s.u, s.i, qd), TEST_IDENTITY_TOL * 100, 1.0));
        double u = (double)m->r * s.i + (double)m->l * s.di + (double)m->kb * m->gear * qd;
        TEST_ASSERT_TRUE(test_close(u, s.u, TEST_IDENTITY_TOL * 10, 1.0));
    }
}

static void test_motor_ShouldNeedOnlyBackEmfToTurnAtConstantSpeedWithoutLoad(void)
{
    scara_robot_t robot;
    scara_motor_t motors[SCARA_MAX_JOINTS];
    fixture_thesis_robot(&robot, motors);
    /* joint 1: Kb N = 0.08 * 60 = 4.8 V per rad/s */
    scara_motor_state_t s = scara_motor_from_torque(&motors[0], 0, 0, SCARA_R(1.5));
    TEST_ASSERT_DOUBLE_WITHIN(1e-5, 7.2, s.u);
    TEST_ASSERT_DOUBLE_WITHIN(1e-12, 0.0, s.i);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_motor_ShouldSatisfyTheArmatureEquationUEqualsRIPlusLdIPlusKbNqd);
    RUN_TEST(test_motor_ShouldNeedOnlyBackEmfToTurnAtConstantSpeedWithoutLoad);
    return UNITY_END();
}
