/* The end polish (plan_polish: SLSQP over v's first and last coefficients alone, then
 * plan_repair): it never returns a plan slower than its input, what it returns meets every
 * limit on the grid it ran on, an input it cannot improve comes back bit for bit, and it
 * leaves the time form alone. The problem is set up by the solver's own path
 * (scara_plan_path_analyse, plan_setup, the coarse grid, plan_initial_shape, plan_feasible_z,
 * plan_phase_start), on shipped tasks with and without a jerk limit, from both start shapes
 * the solver builds (far from the optimum at the ends, so the polish has work to do). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "plan_internal.h"
#include "scara_task.h"
#include "unity.h"

void setUp(void)
{
}
void tearDown(void)
{
}

static scara_task_t g_task;
static scara_plan_result_t g_res;
static plan_t g_pb;

/* As scara_plan_solve sets the problem up: x0 the smoothstep stretched until feasible on the
 * coarse grid, x1 (when had) the phase-plane start stretched so. Returns whether x1 was had. */
static int setup(const char *name, scara_method_t method, double *x0, double *x1)
{
    char path[256];
    snprintf(path, sizeof path, "tools/tasks/%s.json", name);
    scara_task_error_t err;
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_task_load_file(path, &g_task, &err), err.field);
    g_task.problem.settings.method = method;
    g_task.problem.settings.progress = NULL;
    memset(&g_pb, 0, sizeof g_pb);
    memset(&g_res, 0, sizeof g_res);
    plan_t *pb = &g_pb;
    pb->pr = &g_task.problem;
    pb->opts = &g_task.problem.settings;
    pb->res = &g_res;
    pb->gamma_f = g_task.problem.path.gamma_f;
    scara_plan_path_info_t info;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_plan_path_analyse(pb->pr, SCARA_PLAN_PATH_SCAN, &pb->jpath, &info));
    TEST_ASSERT_EQUAL_INT(SCARA_OK, plan_setup(pb));
    const unsigned coarse =
        pb->phase && 10 * pb->n_coef < pb->pr->settings.grid ? 10 * pb->n_coef : pb->pr->settings.grid;
    if (coarse != pb->grid)
    {
        TEST_ASSERT_EQUAL_INT(SCARA_OK, plan_set_grid(pb, coarse));
    }
    plan_initial_shape(pb);
    for (unsigned i = 0; i < pb->n_free; ++i)
    {
        x0[i] = pb->coef[pb->lo + i];
    }
    pb->t_scale = info.t_velocity > 1e-3 ? info.t_velocity : 1e-3;
    x0[pb->n_free] = 1.0;
    x0[pb->n_free] = plan_feasible_z(pb, x0, 1.0);
    TEST_ASSERT_TRUE(isfinite(x0[pb->n_free]));
    int have1 = 0;
    if (pb->phase && pb->bounded)
    {
        memcpy(x1, x0, sizeof(double) * (pb->n_free + 1));
        if (plan_phase_start(pb, x1, 8))
        {
            x1[pb->n_free] = plan_feasible_z(pb, x1, 0.98 * x1[pb->n_free]);
            have1 = isfinite(x1[pb->n_free]);
        }
    }
    return have1;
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
 * held table (plan_polish.c) */
static void test_plan_polish_ShouldLeaveATaskWithoutThirdOrderLimitsAlone(void)
{
    double x0[SCARA_PLAN_MAX_COEF + 1], x1[SCARA_PLAN_MAX_COEF + 1], in[SCARA_PLAN_MAX_COEF + 1];
    TEST_ASSERT_TRUE(setup("thesis_spiral_torque", SCARA_METHOD_AUTO, x0, x1));
    plan_t *pb = &g_pb;
    memcpy(in, x1, sizeof(double) * (pb->n_free + 1));
    TEST_ASSERT_EQUAL_INT(SCARA_OK, plan_polish(pb, x1, 6, 40));
    TEST_ASSERT_EQUAL_MEMORY(in, x1, sizeof(double) * (pb->n_free + 1));
    TEST_ASSERT_EQUAL_UINT(0, g_res.n_solves);
    plan_free(pb);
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
    RUN_TEST(test_plan_polish_ShouldLeaveATaskWithoutThirdOrderLimitsAlone);
    RUN_TEST(test_plan_polish_ShouldNotBeSlowerAndHoldOnTheGrid_OnThesisRrp);
    RUN_TEST(test_plan_polish_ShouldNotBeSlowerAndHoldOnTheGrid_OnArc);
    RUN_TEST(test_plan_polish_ShouldLeaveTheTimeFormAlone);
    return UNITY_END();
}
