/* Dynamics: structure of M and C, friction and contact power, tau_dot against differences. */
#include <math.h>
#include <stdio.h>

#include "scara_dyn.h"
#include "scara_kin.h"
#include "support.h"
#include "unity.h"

void setUp(void)
{
}
void tearDown(void)
{
}

static void robots(scara_robot_t out[2])
{
    scara_motor_t motors[SCARA_MAX_JOINTS];
    fixture_thesis_robot(&out[0], motors);
    fixture_rrp_robot(&out[1], motors);
}

static void random_state(test_rng_t *rng, scara_real_t q[3], scara_real_t qd[3], scara_real_t qdd[3])
{
    for (int j = 0; j < 3; ++j)
    {
        q[j] = (scara_real_t)test_rng_uniform(rng, -3, 3);
        qd[j] = (scara_real_t)test_rng_uniform(rng, -2, 2);
        qdd[j] = (scara_real_t)test_rng_uniform(rng, -5, 5);
    }
}

static void test_dyn_ShouldMakeMassDotMinusTwoCoriolisSkewSymmetric(void)
{
    scara_robot_t rb[2];
    robots(rb);
    test_rng_t rng = {7};
    for (int ri = 0; ri < 2; ++ri)
    {
        const unsigned n = rb[ri].n_joints;
        for (int t = 0; t < 200; ++t)
        {
            scara_real_t q[3], qd[3], qdd[3], md[3][3], c[3][3];
            random_state(&rng, q, qd, qdd);
            scara_dyn_mass_dot(&rb[ri], q, qd, md);
            scara_dyn_coriolis(&rb[ri], q, qd, c);
            for (unsigned i = 0; i < n; ++i)
            {
                for (unsigned j = 0; j < n; ++j)
                {
                    double nij = md[i][j] - 2 * c[i][j], nji = md[j][i] - 2 * c[j][i];
                    TEST_ASSERT_DOUBLE_WITHIN(TEST_IDENTITY_TOL * 10, -nji, nij);
                }
            }
        }
    }
}

static void test_dyn_bias_ShouldEqualCoriolisMatrixTimesVelocity(void)
{
    scara_robot_t rb[2];
    robots(rb);
    test_rng_t rng = {8};
    for (int ri = 0; ri < 2; ++ri)
    {
        for (int t = 0; t < 200; ++t)
        {
            scara_real_t q[3], qd[3], qdd[3], c[3][3], bias[3];
            random_state(&rng, q, qd, qdd);
            scara_dyn_coriolis(&rb[ri], q, qd, c);
            scara_dyn_bias(&rb[ri], q, qd, bias);
            for (unsigned i = 0; i < rb[ri].n_joints; ++i)
            {
                double cq = 0;
                for (unsigned j = 0; j < rb[ri].n_joints; ++j)
                {
                    cq += c[i][j] * qd[j];
                }
                TEST_ASSERT_DOUBLE_WITHIN(TEST_IDENTITY_TOL * 10, cq, bias[i]);
            }
        }
    }
}

static void test_dyn_mass_ShouldBeSymmetricPositiveDefiniteAndMatchTheThesisAtQ2Zero(void)
{
    scara_robot_t rb[2];
    robots(rb);
    for (int s = 0; s < 100; ++s)
    {
        scara_real_t q[3] = {0, (scara_real_t)(-3.14 + 6.28 * s / 99.0), 0}, m[3][3];
        scara_dyn_mass(&rb[0], q, m);
        TEST_ASSERT_EQUAL_DOUBLE(m[0][1], m[1][0]);
        double det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
        TEST_ASSERT_TRUE(m[0][0] > 0 && det > 0.27); /* errata F17: min det M = 0.277 */
    }
    /* thesis eq. 5.1 at q2 = 0: M11 = 3.78 + 0.272, M12 = 0.08 + 0.136, M22 = 0.08 */
    scara_real_t q[3] = {0, 0, 0}, m[3][3];
    scara_dyn_mass(&rb[0], q, m);
    TEST_ASSERT_DOUBLE_WITHIN(1e-6, 4.052, m[0][0]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-6, 0.216, m[0][1]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-6, 0.08, m[1][1]);
}

static void test_dyn_robot_from_links_ShouldGiveTheBaseParametersOfModelSection2(void)
{
    /* RRP of Table 3.2: 1 kg links, 1 m, com 0.5 m, izz 1/12; m3 = 1 kg at the tip; rotor
     * inertias 1e-5, 1e-5, 2e-6 with gears 50, 30, 628 (fixture):
     * ZZ1R = 1/12 + 0.25 + 1 + 1, ZZ2 = 1/12 + 0.25 + 1, l1MX2 = 0.5 + 1, Ia = Jm N^2 */
    scara_robot_t rb[2];
    robots(rb);
    TEST_ASSERT_DOUBLE_WITHIN(1e-6, 2.25 + 1.0 / 12.0, rb[1].zz1r);
    TEST_ASSERT_DOUBLE_WITHIN(1e-6, 1.25 + 1.0 / 12.0, rb[1].zz2);
    TEST_ASSERT_DOUBLE_WITHIN(1e-6, 1.5, rb[1].l1mx2);
    TEST_ASSERT_DOUBLE_WITHIN(1e-6, 0.0, rb[1].l1my2);
    TEST_ASSERT_DOUBLE_WITHIN(1e-6, 0.025, rb[1].ia[0]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-6, 0.009, rb[1].ia[1]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, 0.788768, rb[1].ia[2]);
}

static void test_dyn_friction_and_contact_ShouldNeverAddEnergy(void)
{
    scara_robot_t rb[2];
    robots(rb);
    test_rng_t rng = {9};
    const scara_contact_model_t models[2] = {SCARA_CONTACT_COULOMB, SCARA_CONTACT_VISCOUS};
    for (int ri = 0; ri < 2; ++ri)
    {
        for (int mi = 0; mi < 2; ++mi)
        {
            rb[ri].contact = models[mi];
            for (int t = 0; t < 500; ++t)
            {
                scara_real_t q[3], qd[3], qdd[3], tf[3], tfd[3], f[2], fd[2], te[3], ted[3];
                random_state(&rng, q, qd, qdd);
                if (t % 5 == 0) /* include speeds inside the smoothing bands */
                {
                    for (int j = 0; j < 3; ++j)
                    {
                        qd[j] *= SCARA_R(1e-3);
                    }
                }
                scara_dyn_friction(&rb[ri], qd, qdd, tf, tfd);
                scara_dyn_contact(&rb[ri], q, qd, qdd, f, fd, te, ted);
                double p_friction = 0, p_contact = 0;
                for (unsigned j = 0; j < rb[ri].n_joints; ++j)
                {
                    TEST_ASSERT_TRUE(qd[j] * tf[j] >= 0); /* each joint dissipates */
                    p_friction += qd[j] * tf[j];
                    p_contact += qd[j] * te[j];
                }
                TEST_ASSERT_TRUE(p_friction >= 0);
                TEST_ASSERT_TRUE(p_contact <= 0); /* power of the plane on the robot */
                /* and it is v . F: the force opposes the tip velocity */
                scara_real_t jac[3][3];
                scara_kin_jacobian(&rb[ri], q, jac);
                double v0 = jac[0][0] * qd[0] + jac[0][1] * qd[1], v1 = jac[1][0] * qd[0] + jac[1][1] * qd[1];
                TEST_ASSERT_TRUE(test_close(v0 * f[0] + v1 * f[1], p_contact, TEST_IDENTITY_TOL * 100, 1e-9));
            }
        }
    }
}

/* A smooth joint trajectory with known derivatives: q_j(t) = a_j + b_j sin(w_j t + p_j). */
static void trajectory(double t, const double a[3], const double b[3], const double w[3], const double p[3],
                       scara_real_t q[3], scara_real_t qd[3], scara_real_t qdd[3], scara_real_t qddd[3])
{
    for (int j = 0; j < 3; ++j)
    {
        double ph = w[j] * t + p[j];
        q[j] = (scara_real_t)(a[j] + b[j] * sin(ph));
        qd[j] = (scara_real_t)(b[j] * w[j] * cos(ph));
        qdd[j] = (scara_real_t)(-b[j] * w[j] * w[j] * sin(ph));
        qddd[j] = (scara_real_t)(-b[j] * w[j] * w[j] * w[j] * cos(ph));
    }
}

#define CHECK_FD(fd, exact, scale, what)                                                                     \
    do                                                                                                       \
    {                                                                                                        \
        if (!test_close((fd), (exact), TEST_FD_TOL, (scale)))                                                \
        {                                                                                                    \
            char msg_[160];                                                                                  \
            snprintf(msg_, sizeof msg_, "%s: robot %d contact %d t %.3f: difference %g, exact %g", (what),   \
                     ri, mi, t, (double)(fd), (double)(exact));                                              \
            TEST_FAIL_MESSAGE(msg_);                                                                         \
        }                                                                                                    \
    } while (0)

static void test_dyn_inverse_RatesShouldMatchCentralDifferencesAlongATrajectory(void)
{
    scara_robot_t rb[2];
    robots(rb);
    const scara_contact_model_t models[3] = {SCARA_CONTACT_NONE, SCARA_CONTACT_COULOMB,
                                             SCARA_CONTACT_VISCOUS};
    const double a[3] = {0.3, 1.2, 0.2}, b[3] = {1.0, 0.6, 0.1}, w[3] = {1.3, 2.1, 1.7},
                 p[3] = {0.1, 0.7, 0.4};
    const double h = TEST_FD_STEP_SHARP;
    for (int ri = 0; ri < 2; ++ri)
    {
        const unsigned n = rb[ri].n_joints;
        for (int mi = 0; mi < 3; ++mi)
        {
            rb[ri].contact = models[mi];
            const double f_scale = rb[ri].mu * rb[ri].fn; /* size of the contact force */
            for (int s = 0; s < 100; ++s)
            {
                double t = 0.05 * s; /* crosses joint-velocity reversals (friction) */
                scara_real_t q[3], qd[3], qdd[3], qddd[3], tau[3], taud[3], tp[3], tm[3], junk[3];
                scara_real_t f[2], fdot[2], fp[2], fm[2], j2[2], te[3], ted[3], tep[3], tem[3];
                scara_real_t tf[3], tfd[3], tfp[3], tfm[3], m[3][3], md[3][3], mp[3][3], mm[3][3];
                trajectory(t, a, b, w, p, q, qd, qdd, qddd);
                scara_dyn_inverse(&rb[ri], q, qd, qdd, qddd, tau, taud);
                scara_dyn_contact(&rb[ri], q, qd, qdd, f, fdot, te, ted);
                scara_dyn_friction(&rb[ri], qd, qdd, tf, tfd);
                scara_dyn_mass(&rb[ri], q, m);
                scara_dyn_mass_dot(&rb[ri], q, qd, md);
                trajectory(t + h, a, b, w, p, q, qd, qdd, qddd);
                scara_dyn_inverse(&rb[ri], q, qd, qdd, qddd, tp, junk);
                scara_dyn_contact(&rb[ri], q, qd, qdd, fp, j2, tep, junk);
                scara_dyn_friction(&rb[ri], qd, qdd, tfp, junk);
                scara_dyn_mass(&rb[ri], q, mp);
                trajectory(t - h, a, b, w, p, q, qd, qdd, qddd);
                scara_dyn_inverse(&rb[ri], q, qd, qdd, qddd, tm, junk);
                scara_dyn_contact(&rb[ri], q, qd, qdd, fm, j2, tem, junk);
                scara_dyn_friction(&rb[ri], qd, qdd, tfm, junk);
                scara_dyn_mass(&rb[ri], q, mm);
                for (unsigned i = 0; i < n; ++i)
                {
                    CHECK_FD((tp[i] - tm[i]) / (2 * h), taud[i], 1.0, "tau_dot");
                    CHECK_FD((tfp[i] - tfm[i]) / (2 * h), tfd[i], 1.0, "tau_f_dot");
                    CHECK_FD((tep[i] - tem[i]) / (2 * h), ted[i], f_scale * (rb[ri].l1 + rb[ri].l2),
                             "tau_ext_dot");
                    for (unsigned j = 0; j < n; ++j)
                    {
                        CHECK_FD((mp[i][j] - mm[i][j]) / (2 * h), md[i][j], 1.0, "mass_dot");
                    }
                }
                for (int k = 0; k < 2; ++k)
                {
                    CHECK_FD((fp[k] - fm[k]) / (2 * h), fdot[k], f_scale, "force_dot");
                }
            }
        }
    }
}

static void test_dyn_rrp_ShouldNeedAConstantForceToHoldJoint3(void)
{
    scara_robot_t rb[2];
    robots(rb);
    scara_real_t q[3] = {SCARA_R(0.2), SCARA_R(1.0), SCARA_R(0.3)}, z[3] = {0, 0, 0}, tau[3], taud[3];
    scara_dyn_inverse(&rb[1], q, z, z, z, tau, taud);
    TEST_ASSERT_DOUBLE_WITHIN(TEST_IDENTITY_TOL * 10, 0.0, tau[0]);
    TEST_ASSERT_DOUBLE_WITHIN(TEST_IDENTITY_TOL * 10, 0.0, tau[1]);
    TEST_ASSERT_DOUBLE_WITHIN(TEST_IDENTITY_TOL * 10, -9.81, tau[2]);
    TEST_ASSERT_DOUBLE_WITHIN(TEST_IDENTITY_TOL * 10, 0.0, taud[2]);
}

static void test_dyn_passive_ShouldBeTheInverseModelWithoutInertia(void)
{
    scara_robot_t rb[2];
    robots(rb);
    test_rng_t rng = {10};
    for (int ri = 0; ri < 2; ++ri)
    {
        for (int t = 0; t < 50; ++t)
        {
            scara_real_t q[3], qd[3], qdd[3], m[3][3], tau[3], taud[3], pas[3], z[3] = {0, 0, 0};
            random_state(&rng, q, qd, qdd);
            scara_dyn_inverse(&rb[ri], q, qd, qdd, z, tau, taud);
            scara_dyn_passive(&rb[ri], q, qd, pas);
            scara_dyn_mass(&rb[ri], q, m);
            for (unsigned i = 0; i < rb[ri].n_joints; ++i)
            {
                double mq = 0;
                for (unsigned j = 0; j < rb[ri].n_joints; ++j)
                {
                    mq += m[i][j] * qdd[j];
                }
                TEST_ASSERT_TRUE(test_close(tau[i], mq + pas[i], TEST_IDENTITY_TOL * 100, 1.0));
            }
        }
    }
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_dyn_ShouldMakeMassDotMinusTwoCoriolisSkewSymmetric);
    RUN_TEST(test_dyn_bias_ShouldEqualCoriolisMatrixTimesVelocity);
    RUN_TEST(test_dyn_mass_ShouldBeSymmetricPositiveDefiniteAndMatchTheThesisAtQ2Zero);
    RUN_TEST(test_dyn_robot_from_links_ShouldGiveTheBaseParametersOfModelSection2);
    RUN_TEST(test_dyn_friction_and_contact_ShouldNeverAddEnergy);
    RUN_TEST(test_dyn_inverse_RatesShouldMatchCentralDifferencesAlongATrajectory);
    RUN_TEST(test_dyn_rrp_ShouldNeedAConstantForceToHoldJoint3);
    RUN_TEST(test_dyn_passive_ShouldBeTheInverseModelWithoutInertia);
    return UNITY_END();
}
