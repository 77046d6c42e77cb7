/* The end polish (plan_polish: SLSQP over v's first and last coefficients alone, then
 * plan_repair): it never returns a plan slower than its input, what it returns meets every
 * limit on the grid it ran on, an input it cannot improve comes back bit for bit, it holds the
 * first and last table periods where no third-order limit applies, its gate stops it after a
 * first step that gains little, and it leaves the time form alone. The problem is set up by the solver's own path
 * (scara_plan_path_analyse, plan_setup, the coarse grid, plan_initial_shape, plan_feasible_z,
 * plan_phase_start), on shipped tasks with and without a jerk limit, from both start shapes
 * the solver builds (far from the optimum at the ends, so the polish has work to do). */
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

/* As scara_plan_solve sets the problem up (plan_fixture.h); setup_dt with the table period
 * table_dt (> 0). Returns whether the phase-plane start x1 was had. */
static int setup_dt(const char *name, scara_method_t method, double table_dt, double *x0, double *x1)
{
    return plan_fixture_setup(name, method, table_dt, &g_task, &g_pb, &g_res, x0, x1);
}
static int setup(const char *name, scara_method_t method, double *x0, double *x1)
{
    return setup_dt(name, method, 0.0, x0, x1);
}

/* One polish of x: not slower, the grid holds, and unchanged bit for bit unless faster.
 * Returns the relative change of t_f. */
static double polish_once(plan_t *pb, double *x, unsigned n_end, unsigned max_eval, const char *what)
{
    const unsigned nx = pb->n_free + 1;
    double in[SCARA_PLAN_MAX_COEF + 1];
    memcpy(in, x, sizeof(double) * nx);
    const double t_in = plan_motion_time(pb, x);
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, plan_polish(pb, x, n_end, max_eval), what);
    const double t_out = plan_motion_time(pb, x);
    TEST_ASSERT_TRUE_MESSAGE(t_out <= t_in, what);
    if (t_out < t_in)
    {
        /* what plan_repair promises: every limit met at every point of the grid (the
         * violation is the largest |value| / bound - 1, exactly <= 0 when it holds) */
        TEST_ASSERT_TRUE_MESSAGE(plan_grid_violation(pb, x) <= 0.0, what);
    }
    else
    {
        TEST_ASSERT_EQUAL_MEMORY_MESSAGE(in, x, sizeof(double) * nx, what);
    }
    return t_out / t_in - 1.0;
}

static void check_task(const char *name)
{
    double x0[SCARA_PLAN_MAX_COEF + 1], x1[SCARA_PLAN_MAX_COEF + 1];
    const int have1 = setup(name, SCARA_METHOD_AUTO, x0, x1);
    plan_t *pb = &g_pb;
    char what[96];
    snprintf(what, sizeof what, "%s, smoothstep start", name);
    (void)polish_once(pb, x0, 6, 40, what);
    if (have1)
    {
        snprintf(what, sizeof what, "%s, phase-plane start", name);
        /* the phase-plane start's ends are capped (lib/plan/README.md, Methods 1): there the
         * polish gains; again from its result, fewer coefficients and a short run */
        const double gain = polish_once(pb, x1, 6, 40, what);
        TEST_ASSERT_TRUE_MESSAGE(gain < 0.0, what);
        snprintf(what, sizeof what, "%s, polished again", name);
        (void)polish_once(pb, x1, 3, 10, what);
    }
    plan_free(pb);
}

static void test_plan_polish_ShouldNotBeSlowerAndHoldOnTheGrid_OnThesisSpiral(void)
{
    check_task("thesis_spiral");
}
static void test_plan_polish_ShouldNotBeSlowerAndHoldOnTheGrid_OnThesisRrp(void)
{
    check_task("thesis_rrp"); /* jerk limits decide the ends */
}
static void test_plan_polish_ShouldNotBeSlowerAndHoldOnTheGrid_OnArc(void)
{
    check_task("arc");
}

/* thesis_spiral_torque: currents and speeds only, nothing bounds how fast its ends go but the
 * held table (plan_polish.c): the coefficients whose whole support lies within
 * PLAN_POLISH_HOLD_PERIODS table periods of an end come back bit for bit, and the others still
 * gain. The time of a grid point is z t_scale times the trapezoid of 1 / w up to it. The
 * phase-plane start's first and last coefficients span 7.7 and 3.8 ms (its ends are capped):
 * with the default 1 ms table none is held there, so the table period here is 5 ms. */
static void test_plan_polish_ShouldHoldTheCoefficientsOfTheFirstPeriods_WhenNoThirdOrderLimitApplies(void)
{
    double x0[SCARA_PLAN_MAX_COEF + 1], x1[SCARA_PLAN_MAX_COEF + 1], in[SCARA_PLAN_MAX_COEF + 1];
    TEST_ASSERT_TRUE(setup_dt("thesis_spiral_torque", SCARA_METHOD_AUTO, 5e-3, x0, x1));
    plan_t *pb = &g_pb;
    const unsigned nf = pb->n_free;
    memcpy(in, x1, sizeof(double) * (nf + 1));
    plan_set_coef(pb, x1);
    static double tc[200001];
    TEST_ASSERT_TRUE(pb->n_pts <= sizeof tc / sizeof tc[0]);
    double acc = 0.0;
    for (unsigned m = 0; m < pb->n_pts; ++m)
    {
        acc += pb->weight[m] / plan_phase_w0(pb, m);
        tc[m] = acc;
    }
    const double ts = x1[nf] * pb->t_scale,
                 hold_t = PLAN_POLISH_HOLD_PERIODS * g_task.problem.settings.table_dt;
    unsigned char held[SCARA_PLAN_MAX_COEF];
    unsigned n_held_start = 0, n_held_end = 0;
    for (unsigned i = 0; i < nf; ++i)
    {
        /* the support of coefficient lo + i: the points whose span covers it */
        double far = 0.0;
        for (unsigned m = 0; m < pb->n_pts; ++m)
        {
            const unsigned c = pb->lo + i;
            if (c + pb->p >= pb->span[m] && c <= pb->span[m])
            {
                far = fmax(far, (2 * i < nf ? tc[m] : acc - tc[m]) * ts);
            }
        }
        held[i] = far < hold_t;
        n_held_start += held[i] && 2 * i < nf;
        n_held_end += held[i] && 2 * i >= nf;
    }
    TEST_ASSERT_TRUE(n_held_start >= 1 && n_held_end >= 1);
    const double gain = polish_once(pb, x1, PLAN_POLISH_COEFS, PLAN_POLISH_EVALS, "thesis_spiral_torque");
    TEST_ASSERT_TRUE(gain < 0.0);
    unsigned moved = 0;
    for (unsigned i = 0; i < nf; ++i)
    {
        if (held[i])
        {
            TEST_ASSERT_EQUAL_MEMORY(&in[i], &x1[i], sizeof(double));
        }
        moved += memcmp(&in[i], &x1[i], sizeof(double)) != 0;
    }
    TEST_ASSERT_TRUE(moved > 0);
    plan_free(pb);
}

/* The gate: thesis_rrp's plan (jerk limits decide its ends) after its passes has ends the
 * polish's first step speeds up by 0.006 % only (below PLAN_POLISH_GAIN): the polish run stops
 * there, after two evaluations (the input and that step), and the plan is the passes' plan. */
static void test_plan_polish_ShouldStopAfterItsFirstStep_WhenThatStepGainsLittle(void)
{
    char path[] = "tools/tasks/thesis_rrp.json";
    scara_task_error_t err;
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_task_load_file(path, &g_task, &err), err.field);
    g_task.problem.settings.progress = NULL;
    static scara_plan_result_t res;
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_solve(&g_task.problem, &res), res.message);
    unsigned stopped = 0;
    for (unsigned r = 0; r < res.n_solves; ++r)
    {
        stopped += res.solves[r].nlopt_result == NLOPT_FORCED_STOP && res.solves[r].evaluations == 2;
    }
    TEST_ASSERT_EQUAL_UINT(1, stopped);
}

static void test_plan_polish_ShouldLeaveTheTimeFormAlone(void)
{
    double x0[SCARA_PLAN_MAX_COEF + 1], x1[SCARA_PLAN_MAX_COEF + 1], in[SCARA_PLAN_MAX_COEF + 1];
    (void)setup("arc", SCARA_METHOD_THESIS, x0, x1);
    plan_t *pb = &g_pb;
    memcpy(in, x0, sizeof(double) * (pb->n_free + 1));
    TEST_ASSERT_EQUAL_INT(SCARA_OK, plan_polish(pb, x0, 1, 10));
    TEST_ASSERT_EQUAL_MEMORY(in, x0, sizeof(double) * (pb->n_free + 1));
    TEST_ASSERT_EQUAL_UINT(0, g_res.n_solves);
    plan_free(pb);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_plan_polish_ShouldNotBeSlowerAndHoldOnTheGrid_OnThesisSpiral);
    RUN_TEST(test_plan_polish_ShouldHoldTheCoefficientsOfTheFirstPeriods_WhenNoThirdOrderLimitApplies);
    RUN_TEST(test_plan_polish_ShouldStopAfterItsFirstStep_WhenThatStepGainsLittle);
    RUN_TEST(test_plan_polish_ShouldNotBeSlowerAndHoldOnTheGrid_OnThesisRrp);
    RUN_TEST(test_plan_polish_ShouldNotBeSlowerAndHoldOnTheGrid_OnArc);
    RUN_TEST(test_plan_polish_ShouldLeaveTheTimeFormAlone);
    return UNITY_END();
}
