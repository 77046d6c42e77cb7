/* The planner: the thesis method reaches the optimum of its own family; the refusals. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "scara_plan.h"
#include "scara_task.h"
#include "unity.h"

void setUp(void) {}
void tearDown(void) {}

static scara_task_t g_task;

static void load(const char *name)
{
    char path[256];
    snprintf(path, sizeof path, "tools/tasks/%s.json", name);
    scara_task_error_t err;
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_task_load_file(path, &g_task, &err), err.field);
}

/* The worst violation |v| / limit - 1 over the task's grid of a profile (values only, the
 * same limits and RMS as the planner, and gamma_d >= 0). */
static double worst_violation(const scara_jpath_t *jp, const scara_profile_t *prof)
{
    const scara_limits_t *l = &g_task.problem.limits;
    const unsigned n = g_task.problem.robot.n_joints, m = g_task.problem.settings.grid;
    double worst = -INFINITY, rms[SCARA_MAX_JOINTS] = {0};
    for (unsigned k = 0; k <= m; ++k)
    {
        scara_plan_point_t pt;
        if (scara_plan_point(&g_task.problem, jp, prof, prof->tf * k / m, &pt) != SCARA_OK)
        {
            return INFINITY;
        }
        worst = fmax(worst, -pt.x[1]);
        for (unsigned j = 0; j < n; ++j)
        {
            const double v[5] = {fabs(pt.sample.u[j]) / l->u_max[j], fabs(pt.sample.i[j]) / l->i_max[j],
                                 fabs(pt.sample.di[j]) / l->di_max[j], fabs(pt.sample.qd[j]) / l->qd_max[j],
                                 fabs(pt.sample.qdd[j]) / l->qdd_max[j]};
            for (unsigned c = 0; c < 5; ++c)
            {
                worst = fmax(worst, v[c] - 1.0);
            }
            rms[j] += (k == 0 || k == m ? 0.5 : 1.0) / m * pt.sample.i[j] * pt.sample.i[j];
        }
    }
    for (unsigned j = 0; j < n; ++j)
    {
        worst = fmax(worst, sqrt(rms[j]) / l->i_rms_max[j] - 1.0);
    }
    return worst;
}

/* Shortest feasible tf of one member of the thesis family, by bisection. */
static double shortest_tf(const scara_jpath_t *jp, scara_profile_t *prof)
{
    double lo = 1.0, hi = 40.0;
    prof->tf = hi;
    if (worst_violation(jp, prof) > 0.0)
    {
        return INFINITY;
    }
    while (hi - lo > 1e-4 * hi)
    {
        prof->tf = 0.5 * (lo + hi);
        if (worst_violation(jp, prof) <= 0.0)
        {
            hi = prof->tf;
        }
        else
        {
            lo = prof->tf;
        }
    }
    prof->tf = hi;
    return hi;
}

static void test_plan_thesis_ShouldReachTheBestOfItsFamilyFoundByAScan(void)
{
    /* degree 10, powers 5..10: gamma = gamma_f sum b_k B_k,10(t / tf) with b0..b4 = 0,
     * b7..b10 = 1; b5, b6 free. The scan's best on a 13 x 13 grid of (b5, b6) is an upper
     * bound of the family's optimum that SLSQP must match (to its 1e-5 time resolution plus
     * the scan's 1e-4 bisection). */
    load("thesis_spiral");
    g_task.problem.settings.method = SCARA_METHOD_THESIS;
    g_task.problem.settings.grid = 800; /* the same grid for the planner and the scan; keeps it quick */
    static scara_plan_result_t res;
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_solve(&g_task.problem, &res), res.message);
    TEST_ASSERT_EQUAL_UINT(10, res.profile.degree);

    scara_jpath_t jp;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_jpath_init(&jp, &g_task.problem.robot, &g_task.problem.path, NULL));
    static scara_profile_t member;
    member = res.profile;
    double best = INFINITY;
    for (int a = 0; a <= 12; ++a)
    {
        for (int b = 0; b <= 12; ++b)
        {
            member.coef[5] = g_task.problem.path.gamma_f * (-0.5 + 2.0 * a / 12.0);
            member.coef[6] = g_task.problem.path.gamma_f * (-0.5 + 2.0 * b / 12.0);
            best = fmin(best, shortest_tf(&jp, &member));
        }
    }
    TEST_ASSERT_TRUE(isfinite(best));
    char msg[128];
    snprintf(msg, sizeof msg, "SLSQP %.5f s, scan %.5f s", res.profile.tf, best);
    TEST_ASSERT_TRUE_MESSAGE(res.profile.tf <= best * (1.0 + 2e-4), msg);
    /* and its own tf is feasible on that grid */
    TEST_ASSERT_TRUE(worst_violation(&jp, &res.profile) <= 1e-3);
}

static void test_plan_ShouldRefuseAnUnreachablePathNamingGamma(void)
{
    load("line");
    const scara_real_t p0[3] = {SCARA_R(0.3), 0, 0}, p1[3] = {SCARA_R(0.6), 0, 0};
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_path_init_line(&g_task.problem.path, p0, p1, 1));
    static scara_plan_result_t res;
    TEST_ASSERT_EQUAL_INT(SCARA_E_UNREACHABLE, scara_plan_solve(&g_task.problem, &res));
    /* the arm reaches 0.51 m: 0.21 m along the line from 0.3 m */
    TEST_ASSERT_DOUBLE_WITHIN(2e-3, 0.21, res.fail_gamma);
    TEST_ASSERT_NOT_NULL(strstr(res.message, "gamma"));
}

static void test_plan_ShouldCallTooSmallACurrentLimitInfeasibleNamingIt(void)
{
    load("thesis_spiral");
    g_task.problem.limits.i_max[0] = SCARA_R(0.1); /* Coulomb breakaway of joint 1 needs 0.129 A */
    static scara_plan_result_t res;
    TEST_ASSERT_EQUAL_INT(SCARA_E_INFEASIBLE, scara_plan_solve(&g_task.problem, &res));
    TEST_ASSERT_NOT_NULL(strstr(res.message, "I_max"));
    TEST_ASSERT_NOT_NULL(strstr(res.message, "joint 1"));
}

static void test_plan_profile_ShouldBeAtRestAtBothEndsAndMonotone(void)
{
    load("arc");
    static scara_plan_result_t res;
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_solve(&g_task.problem, &res), res.message);
    double x[4], prev = -1.0;
    scara_profile_eval(&res.profile, 0.0, x);
    TEST_ASSERT_DOUBLE_WITHIN(1e-12, 0.0, x[0]);
    for (int k = 1; k < 4; ++k)
    {
        TEST_ASSERT_DOUBLE_WITHIN(1e-9, 0.0, x[k]);
    }
    scara_profile_eval(&res.profile, res.profile.tf, x);
    TEST_ASSERT_DOUBLE_WITHIN(1e-9, g_task.problem.path.gamma_f, x[0]);
    for (int s = 0; s <= 1000; ++s)
    {
        scara_profile_eval(&res.profile, res.profile.tf * s / 1000.0, x);
        TEST_ASSERT_TRUE(x[0] >= prev - 1e-12 && x[1] >= -1e-12);
        prev = x[0];
    }
    /* just inside both ends the derivatives are small: gamma_d ~ t^3 */
    scara_profile_eval(&res.profile, 1e-6, x);
    TEST_ASSERT_TRUE(fabs(x[1]) < 1e-9 && fabs(x[2]) < 1e-5);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_plan_thesis_ShouldReachTheBestOfItsFamilyFoundByAScan);
    RUN_TEST(test_plan_ShouldRefuseAnUnreachablePathNamingGamma);
    RUN_TEST(test_plan_ShouldCallTooSmallACurrentLimitInfeasibleNamingIt);
    RUN_TEST(test_plan_profile_ShouldBeAtRestAtBothEndsAndMonotone);
    return UNITY_END();
}
