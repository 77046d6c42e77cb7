/* The refine after SLSQP (plan_refine.c): knot insertion represents the same spline; the refine
 * never returns a plan slower than its input, what it returns meets every limit on the grid it
 * ran on, an input it cannot improve comes back bit for bit on its own knots, and it leaves the
 * time form alone. End to end (scara_plan_solve): on thesis_rrp (a jerk limit) without headroom
 * it runs, shortens t_f and the plan passes the dense and held-table checks; at thesis_rrp's own
 * headroom (knots predicted to lose less than PLAN_REFINE_LOSS) and on thesis_spiral_torque (no
 * jerk limit: the move to a finer basis runs there instead) it does not run. The white-box
 * cases start from the solver's phase-plane start (plan_fixture.h), on the coarse grid. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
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

/* Boehm's insertion forms each new coefficient as a convex combination of two old ones: the
 * spline's values change by rounding only, a few ulps of the largest coefficient per insertion;
 * 40 insertions stay far below this */
#define BOEHM_RTOL 1e-13

/* plan_free, and the candidate buffer plan_refine grows (scara_plan_solve frees it itself) */
static void done(plan_t *pb)
{
    free(pb->cand);
    pb->cand = NULL;
    plan_free(pb);
}

static double spline_at(unsigned n, unsigned p, const double *knots, const double *coef, double s)
{
    const unsigned span = plan_find_span(n, p, knots, s);
    double nv[PLAN_MAX_P + 1];
    plan_basis_vals(span, p, knots, s, nv);
    double v = 0.0;
    for (unsigned j = 0; j <= p; ++j)
    {
        v += nv[j] * coef[span - p + j];
    }
    return v;
}

static void test_plan_insert_knot_ShouldRepresentTheSameSpline_WhenKnotsAreInserted(void)
{
    double x0[SCARA_PLAN_MAX_COEF + 1], x1[SCARA_PLAN_MAX_COEF + 1];
    (void)plan_fixture_setup("thesis_spiral_torque", SCARA_METHOD_AUTO, 0.0, &g_task, &g_pb, &g_res, x0, x1);
    plan_t *pb = &g_pb;
    unsigned n = pb->n_coef;
    const unsigned p = pb->p;
    double knots[SCARA_PLAN_MAX_KNOTS], coef[SCARA_PLAN_MAX_COEF], vmax = 0.0;
    memcpy(knots, pb->knots, sizeof(double) * (n + p + 1));
    srand(9);
    for (unsigned i = 0; i < n; ++i)
    {
        coef[i] = 0.1 + (double)rand() / RAND_MAX; /* positive, as v's */
        vmax = fmax(vmax, coef[i]);
    }
    static double before[2001];
    for (unsigned k = 0; k <= 2000; ++k)
    {
        before[k] = spline_at(n, p, knots, coef, k / 2000.0);
    }
    for (unsigned r = 0; r < 40; ++r)
    {
        /* anywhere inside, also onto an existing knot (a double knot) now and then */
        const double u =
            r % 7 == 3 ? knots[p + 1 + r % (n - p - 1)] : 0.01 + 0.98 * (double)rand() / RAND_MAX;
        plan_insert_knot(&n, p, knots, coef, u);
    }
    TEST_ASSERT_EQUAL_UINT(pb->n_coef + 40, n);
    for (unsigned i = 0; i + 1 < n + p + 1; ++i)
    {
        TEST_ASSERT_TRUE(knots[i] <= knots[i + 1]);
    }
    for (unsigned i = 0; i < n; ++i)
    {
        TEST_ASSERT_TRUE(coef[i] > 0.0); /* convex combinations of positive coefficients */
    }
    for (unsigned k = 0; k <= 2000; ++k)
    {
        TEST_ASSERT_DOUBLE_WITHIN(BOEHM_RTOL * vmax, before[k], spline_at(n, p, knots, coef, k / 2000.0));
    }
    done(pb);
}

/* One refine of x (heap copies, as plan_refine grows them): not slower, and either faster on
 * more coefficients with the grid holding, or bit for bit the input on its own knots. Returns
 * the relative change of t_f. */
static double refine_once(plan_t *pb, const double *x, unsigned n_insert, const char *what)
{
    const unsigned n0 = pb->n_coef, nx = pb->n_free + 1, grid0 = pb->grid;
    double knots0[SCARA_PLAN_MAX_KNOTS];
    memcpy(knots0, pb->knots, sizeof knots0);
    double *best = malloc(sizeof(double) * nx), *work = malloc(sizeof(double) * nx);
    TEST_ASSERT_NOT_NULL(best);
    TEST_ASSERT_NOT_NULL(work);
    memcpy(best, x, sizeof(double) * nx);
    const double t_in = plan_motion_time(pb, best);
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, plan_refine(pb, &best, &work, n_insert), what);
    const double t_out = plan_motion_time(pb, best);
    TEST_ASSERT_TRUE_MESSAGE(t_out <= t_in, what);
    if (t_out < t_in)
    {
        TEST_ASSERT_TRUE_MESSAGE(pb->n_coef > n0 && pb->n_coef <= n0 + n_insert, what);
        TEST_ASSERT_EQUAL_UINT_MESSAGE(pb->n_coef, pb->n_free, what);
        /* what plan_feasible_z promises: every limit met at every point of the grid */
        TEST_ASSERT_TRUE_MESSAGE(plan_grid_violation(pb, best) <= 0.0, what);
        TEST_ASSERT_TRUE_MESSAGE(g_res.refine_steps > 0, what);
        TEST_ASSERT_DOUBLE_WITHIN_MESSAGE(1e-12 * t_out, t_out * pb->t_scale, g_res.tf_refine_out, what);
    }
    else
    {
        TEST_ASSERT_EQUAL_UINT_MESSAGE(n0, pb->n_coef, what);
        TEST_ASSERT_EQUAL_UINT_MESSAGE(grid0, pb->grid, what);
        TEST_ASSERT_EQUAL_MEMORY_MESSAGE(knots0, pb->knots, sizeof(double) * (n0 + pb->p + 1), what);
        TEST_ASSERT_EQUAL_MEMORY_MESSAGE(x, best, sizeof(double) * nx, what);
    }
    free(best);
    free(work);
    return t_out / t_in - 1.0;
}

static void check_task(const char *name, int must_gain)
{
    double x0[SCARA_PLAN_MAX_COEF + 1], x1[SCARA_PLAN_MAX_COEF + 1];
    TEST_ASSERT_TRUE(plan_fixture_setup(name, SCARA_METHOD_AUTO, 0.0, &g_task, &g_pb, &g_res, x0, x1));
    const double gain = refine_once(&g_pb, x1, PLAN_REFINE_INSERT(g_pb.n_coef), name);
    if (must_gain)
    {
        TEST_ASSERT_TRUE_MESSAGE(gain < 0.0, name);
    }
    done(&g_pb);
}

/* from the phase-plane start (stretched until it holds: far from the optimum, so each has work) */
static void test_plan_refine_ShouldBeFasterAndHoldOnItsGrid_OnThesisSpiralTorque(void)
{
    check_task("thesis_spiral_torque", 1); /* currents and speeds */
}
static void test_plan_refine_ShouldBeFasterAndHoldOnItsGrid_OnThesisRrp(void)
{
    check_task("thesis_rrp", 1); /* jerk limits, an RRP arm */
}
static void test_plan_refine_ShouldNotBeSlowerAndHoldOnItsGrid_OnThesisSpiral(void)
{
    check_task("thesis_spiral", 0); /* voltages and current rates */
}
static void test_plan_refine_ShouldNotBeSlowerAndHoldOnItsGrid_OnArc(void)
{
    check_task("arc", 0); /* RMS currents */
}

static void test_plan_refine_ShouldLeaveThePlanAlone_WhenTheCountWouldExceedTheMaximum(void)
{
    double x0[SCARA_PLAN_MAX_COEF + 1], x1[SCARA_PLAN_MAX_COEF + 1];
    (void)plan_fixture_setup("thesis_spiral_torque", SCARA_METHOD_AUTO, 0.0, &g_task, &g_pb, &g_res, x0, x1);
    const unsigned n0 = g_pb.n_coef;
    (void)refine_once(&g_pb, x0, SCARA_PLAN_MAX_COEF - n0 + 1, "over the maximum");
    TEST_ASSERT_EQUAL_UINT(0, g_res.refine_steps);
    done(&g_pb);
}

static void test_plan_refine_ShouldLeaveTheTimeFormAlone(void)
{
    double x0[SCARA_PLAN_MAX_COEF + 1], x1[SCARA_PLAN_MAX_COEF + 1];
    (void)plan_fixture_setup("arc", SCARA_METHOD_THESIS, 0.0, &g_task, &g_pb, &g_res, x0, x1);
    TEST_ASSERT_FALSE(plan_refine_applies(&g_pb));
    (void)refine_once(&g_pb, x0, 10, "time form");
    TEST_ASSERT_EQUAL_UINT(0, g_res.refine_steps);
    done(&g_pb);
}

/* the t_f target for thesis_spiral_torque (issue 9: t_f <= 2.93 s, headroom 0) */
#define TORQUE_TF_TARGET 2.93

static void solve_task(const char *name, double headroom, scara_plan_result_t *res)
{
    char path[128];
    snprintf(path, sizeof path, "tools/tasks/%s.json", name);
    scara_task_error_t err;
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_task_load_file(path, &g_task, &err), err.field);
    g_task.problem.settings.progress = NULL;
    if (headroom >= 0.0)
    {
        g_task.problem.settings.u_headroom = g_task.problem.settings.i_headroom = headroom;
    }
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_solve(&g_task.problem, res), res->message);
}

static void test_plan_solve_ShouldRefineAndShortenTf_OnThesisRrpWithoutHeadroom(void)
{
    static scara_plan_result_t res;
    solve_task("thesis_rrp", 0.0, &res); /* a jerk limit; predicted loss 0.282 % */
    TEST_ASSERT_TRUE(res.refine_steps > 0);
    TEST_ASSERT_TRUE(res.tf_refine_out < res.tf_refine_in);
    TEST_ASSERT_EQUAL_UINT(60 + PLAN_REFINE_INSERT(60), res.profile.n_coef);
    /* the checks the plan was accepted by (scara_plan_settings_t.tolerance) */
    TEST_ASSERT_TRUE(res.max_violation_dense <= g_task.problem.settings.tolerance);
    TEST_ASSERT_TRUE(res.max_violation_hold <= g_task.problem.settings.tolerance);
    TEST_ASSERT_EQUAL_UINT(0, res.warm_from); /* the move to a finer basis: not with a jerk limit */
}

static void test_plan_solve_ShouldNotRefine_WhenTheKnotsArePredictedToLoseLittle(void)
{
    static scara_plan_result_t res;
    solve_task("thesis_rrp", -1.0, &res); /* its own headroom: predicted loss 0.233 % */
    TEST_ASSERT_EQUAL_UINT(0, res.refine_steps);
    TEST_ASSERT_EQUAL_UINT(60, res.profile.n_coef);
}

static void test_plan_solve_ShouldNotRefine_WhenNoJointHasAJerkLimit(void)
{
    static scara_plan_result_t res;
    /* predicted loss 0.308 %, over PLAN_REFINE_LOSS: the move to a finer basis runs instead */
    solve_task("thesis_spiral_torque", 0.0, &res);
    TEST_ASSERT_EQUAL_UINT(0, res.refine_steps);
    TEST_ASSERT_EQUAL_UINT(60, res.warm_from);
    TEST_ASSERT_TRUE(res.profile.tf <= TORQUE_TF_TARGET);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_plan_insert_knot_ShouldRepresentTheSameSpline_WhenKnotsAreInserted);
    RUN_TEST(test_plan_refine_ShouldBeFasterAndHoldOnItsGrid_OnThesisSpiralTorque);
    RUN_TEST(test_plan_refine_ShouldBeFasterAndHoldOnItsGrid_OnThesisRrp);
    RUN_TEST(test_plan_refine_ShouldNotBeSlowerAndHoldOnItsGrid_OnThesisSpiral);
    RUN_TEST(test_plan_refine_ShouldNotBeSlowerAndHoldOnItsGrid_OnArc);
    RUN_TEST(test_plan_refine_ShouldLeaveThePlanAlone_WhenTheCountWouldExceedTheMaximum);
    RUN_TEST(test_plan_refine_ShouldLeaveTheTimeFormAlone);
    RUN_TEST(test_plan_solve_ShouldRefineAndShortenTf_OnThesisRrpWithoutHeadroom);
    RUN_TEST(test_plan_solve_ShouldNotRefine_WhenTheKnotsArePredictedToLoseLittle);
    RUN_TEST(test_plan_solve_ShouldNotRefine_WhenNoJointHasAJerkLimit);
    return UNITY_END();
}
