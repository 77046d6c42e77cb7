/* The move to a finer basis (plan_warm.c and scara_plan_solve's warm_finer): the knots it
 * inserts keep v as it was and the old knots where they were, they go where the predicted loss
 * is, the coefficients it reports as unchanged are the old ones bit for bit; and scara_plan_solve
 * runs it only where the knots are predicted to lose more than PLAN_WARM_LOSS, keeps the finer
 * plan only if it is shorter, and on thesis_spiral_torque without headroom that plan is shorter
 * and passes its checks. The problem is set up by the solver's own path (plan_fixture.h). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "plan_fixture.h"

void setUp(void)
{
}
void tearDown(void)
{
}

static scara_task_t g_task;
static scara_plan_result_t g_res;
static plan_t g_pb;

/* v of (n, knots, coef) at xi (degree p). */
static double v_at(unsigned n, unsigned p, const double *knots, const double *coef, double xi)
{
    double b[PLAN_MAX_P + 1], v = 0.0;
    const unsigned span = plan_find_span(n, p, knots, xi);
    plan_basis_vals(span, p, knots, xi, b);
    for (unsigned i = 0; i <= p; ++i)
    {
        v += b[i] * coef[span - p + i];
    }
    return v;
}

/* Knot insertion on thesis_spiral_torque's phase-plane start, (K + 1) / 3 more knots as the
 * solver inserts. */
static void test_plan_warm_knots_ShouldKeepVAndTheOldKnots_WhenKnotsAreInserted(void)
{
    static double x0[SCARA_PLAN_MAX_COEF + 1], x1[SCARA_PLAN_MAX_COEF + 1];
    TEST_ASSERT_TRUE(
        plan_fixture_setup("thesis_spiral_torque", SCARA_METHOD_AUTO, 0.0, &g_task, &g_pb, &g_res, x0, x1));
    plan_t *pb = &g_pb;
    const unsigned p = pb->p, n = pb->n_coef, n_new = n + (n + 1) / 3;
    plan_set_coef(pb, x1);
    double before[SCARA_PLAN_MAX_KNOTS], knots[SCARA_PLAN_MAX_KNOTS], coef[SCARA_PLAN_MAX_COEF];
    memcpy(before, pb->knots, sizeof(double) * (n + p + 1));
    TEST_ASSERT_TRUE(plan_warm_knots(pb, n_new, knots, coef));
    /* pb itself is left as it was */
    TEST_ASSERT_EQUAL_UINT(n, pb->n_coef);
    TEST_ASSERT_EQUAL_MEMORY(before, pb->knots, sizeof(double) * (n + p + 1));
    /* every old knot is a new knot (the new vector is the old one with n_new - n inserted), and
     * every inserted knot lies in an old interval the loss was predicted for */
    unsigned o = 0, inserted = 0;
    for (unsigned i = 0; i < n_new + p + 1; ++i)
    {
        if (o < n + p + 1 && knots[i] == before[o])
        {
            ++o;
            continue;
        }
        ++inserted;
        TEST_ASSERT_TRUE(o > p && o <= n);
        TEST_ASSERT_TRUE(knots[i] > before[o - 1] && knots[i] < before[o]);
        TEST_ASSERT_TRUE(pb->loss_int[o - 1 - p] > 0.0);
    }
    TEST_ASSERT_EQUAL_UINT(n + p + 1, o);
    TEST_ASSERT_EQUAL_UINT(n_new - n, inserted);
    /* the same v: each insertion replaces p coefficients by convex blends of two (about an ulp
     * each), at most (n_new - n) of them in one place; 1e-12 relative is 300 times that bound
     * (20 (p + 1) 2.2e-16 = 2.7e-14) and still far below anything the planner resolves */
    double worst = 0.0;
    for (unsigned k = 0; k <= 20000; ++k)
    {
        const double xi = (double)k / 20000.0;
        const double a = v_at(n, p, before, pb->coef, xi), b = v_at(n_new, p, knots, coef, xi);
        worst = fmax(worst, fabs(b - a) / fabs(a));
    }
    printf("thesis_spiral_torque: %u -> %u coefficients, largest relative change of v %.3g\n", n, n_new,
           worst);
    TEST_ASSERT_TRUE(worst <= 1e-12);

    /* the coefficients plan_warm_changed leaves out (margin 0) are the old ones bit for bit, on
     * the same knots; with a margin of 1 the set only grows, by its neighbours */
    unsigned char in0[SCARA_PLAN_MAX_COEF], in1[SCARA_PLAN_MAX_COEF];
    plan_warm_changed(p, n, before, n_new, knots, 0, in0);
    plan_warm_changed(p, n, before, n_new, knots, 1, in1);
    unsigned kept = 0, changed = 0;
    for (unsigned i = 0; i < n_new; ++i)
    {
        changed += in0[i];
        TEST_ASSERT_TRUE(in1[i] >= in0[i]);
        TEST_ASSERT_TRUE(!in1[i] || in0[i] || (i > 0 && in0[i - 1]) || (i + 1 < n_new && in0[i + 1]));
        if (in0[i])
        {
            continue;
        }
        int found = 0;
        for (unsigned c = 0; c < n && !found; ++c)
        {
            found = memcmp(&before[c], &knots[i], sizeof(double) * (p + 2)) == 0 && pb->coef[c] == coef[i];
        }
        TEST_ASSERT_TRUE_MESSAGE(found, "an unchanged coefficient is an old one");
        ++kept;
    }
    /* each inserted knot changes the p + 1 coefficients whose support it falls in */
    TEST_ASSERT_TRUE(changed >= inserted + p && changed <= inserted * (p + 1));
    TEST_ASSERT_EQUAL_UINT(n_new, kept + changed);
    plan_free(pb);
}

static void load(const char *path, double headroom)
{
    scara_task_error_t err;
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_task_load_file(path, &g_task, &err), err.field);
    if (headroom >= 0.0)
    {
        g_task.problem.settings.u_headroom = g_task.problem.settings.i_headroom = headroom;
    }
}

/* thesis_spiral_torque without headroom, whose knots of 60 are predicted to lose 0.31 % of the
 * interior's time: planned at 60, moved to 80 and kept; the plan passes its checks and is
 * shorter than the plan at 60 it started from by more than 0.1 % (0.19 % when written: 2.92122
 * -> 2.91575 s; the 0.1 % is well above the t_f noise of one check round, 1e-5 relative). */
static void test_plan_warm_ShouldShortenThePlan_OnThesisSpiralTorqueWithoutHeadroom(void)
{
    static scara_plan_result_t res;
    load("tools/tasks/thesis_spiral_torque.json", 0.0);
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_solve(&g_task.problem, &res), res.message);
    printf("thesis_spiral_torque, headroom 0: %u coefficients, t_f %.6f s -> %.6f s with %u (kept %d)\n",
           res.warm_from, res.warm_tf_from, res.profile.tf, res.profile.n_coef, res.warm_kept);
    TEST_ASSERT_EQUAL_UINT(60, res.warm_from);
    TEST_ASSERT_EQUAL_INT(1, res.warm_kept);
    TEST_ASSERT_EQUAL_UINT(80, res.profile.n_coef);
    TEST_ASSERT_TRUE(res.profile.tf < res.warm_tf_from * (1.0 - 1e-3));
    TEST_ASSERT_TRUE(res.max_violation_dense <= g_task.problem.settings.tolerance);
    TEST_ASSERT_TRUE(res.max_violation_hold <= g_task.problem.settings.tolerance);
    /* the warm run is one of NLopt's runs, on the grid of 80 coefficients */
    TEST_ASSERT_TRUE(res.n_solves >= 1 && res.n_solves <= SCARA_PLAN_MAX_SOLVES);
    TEST_ASSERT_EQUAL_UINT(800, res.solves[res.n_solves - 1].grid);
    TEST_ASSERT_TRUE(res.solves[res.n_solves - 1].evaluations <= PLAN_WARM_EVALS);
}

/* Every shipped or corpus task the step runs on at its own headroom (the predicted loss over
 * PLAN_WARM_LOSS, no jerk limit) ends no longer than the plan it started from; arc (0.15 %) and
 * thesis_rrp (0.23 %, but a jerk limit) do not run it and keep 60 coefficients. */
static void test_plan_warm_ShouldNeverLengthenThePlan_AndRunOnlyWhereTheLossIsPredictedLarge(void)
{
    static scara_plan_result_t res;
    const char *gated[] = {"tools/tasks/thesis_spiral_torque.json",
                           "tools/tasks/thesis_spiral.json",
                           "tests/data/tasks/good/null_motor_limits.json",
                           "tests/data/tasks/good/headroom_bounds.json",
                           "tests/data/tasks/good/links_with_rotor_inertia.json",
                           "tests/data/tasks/good/links_instead_of_base_params.json"};
    for (unsigned t = 0; t < sizeof gated / sizeof gated[0]; ++t)
    {
        load(gated[t], -1.0);
        TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_solve(&g_task.problem, &res), res.message);
        printf("%s: %u coefficients, t_f %.6f s -> %.6f s with %u (kept %d)\n", gated[t], res.warm_from,
               res.warm_tf_from, res.profile.tf, res.profile.n_coef, res.warm_kept);
        TEST_ASSERT_EQUAL_UINT_MESSAGE(60, res.warm_from, gated[t]);
        TEST_ASSERT_TRUE_MESSAGE(res.profile.tf <= res.warm_tf_from, gated[t]);
        TEST_ASSERT_EQUAL_UINT_MESSAGE(res.warm_kept ? 80 : 60, res.profile.n_coef, gated[t]);
    }
    const char *plain[] = {"tools/tasks/arc.json", "tools/tasks/thesis_rrp.json"};
    for (unsigned t = 0; t < sizeof plain / sizeof plain[0]; ++t)
    {
        load(plain[t], -1.0);
        TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_solve(&g_task.problem, &res), res.message);
        TEST_ASSERT_EQUAL_UINT_MESSAGE(0, res.warm_from, plain[t]);
        TEST_ASSERT_EQUAL_INT_MESSAGE(0, res.warm_kept, plain[t]);
        TEST_ASSERT_EQUAL_UINT_MESSAGE(60, res.profile.n_coef, plain[t]);
    }
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_plan_warm_knots_ShouldKeepVAndTheOldKnots_WhenKnotsAreInserted);
    RUN_TEST(test_plan_warm_ShouldShortenThePlan_OnThesisSpiralTorqueWithoutHeadroom);
    RUN_TEST(test_plan_warm_ShouldNeverLengthenThePlan_AndRunOnlyWhereTheLossIsPredictedLarge);
    return UNITY_END();
}
