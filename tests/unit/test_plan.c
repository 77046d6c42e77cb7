/* The planner: the thesis method reaches the optimum of its own family; the refusals. */
#include <math.h>
#include <nlopt.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "scara_plan.h"
#include "scara_task.h"
#include "unity.h"

void setUp(void)
{
}
void tearDown(void)
{
}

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

/* The table walks the profile forward (a cursor on the Taylor form of v, each xi from the last);
 * it must give what the stateless evaluation gives at the same Simpson points. */
static void test_plan_table_ShouldBeTheSimpsonMeanOfTheStatelessEvaluation(void)
{
    /* both solve t(xi) = t by Newton to 1e-9 of a sub-interval of xi, and evaluate v by two
     * forms (Taylor / de Boor) that agree to rounding: far below the 1 mV LSB */
    const double tol_v = 1e-6;
    load("thesis_spiral");
    static scara_plan_result_t res;
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_solve(&g_task.problem, &res), res.message);
    scara_jpath_t jp;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_jpath_init(&jp, &g_task.problem.robot, &g_task.problem.path, NULL));
    const double T = g_task.problem.settings.table_dt;
    const uint32_t ns = (uint32_t)ceil(res.profile.tf / T) + 2u;
    const unsigned n = g_task.problem.robot.n_joints, sub = SCARA_PLAN_TABLE_SUB;
    static double volts[SCARA_MAX_JOINTS * 4000];
    TEST_ASSERT_TRUE(n * ns <= sizeof volts / sizeof volts[0]);
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_plan_table(&g_task.problem, &jp, &res.profile, T, ns, volts));
    double worst = 0.0;
    for (uint32_t k = 0; k < ns; ++k)
    {
        double acc[SCARA_MAX_JOINTS] = {0};
        for (unsigned i = 0; i <= sub; ++i)
        {
            scara_plan_point_t pt;
            TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_plan_point(&g_task.problem, &jp, &res.profile,
                                                             (k + (double)i / sub) * T, &pt));
            const double w = (i == 0 || i == sub) ? 1.0 : (i % 2 ? 4.0 : 2.0);
            for (unsigned j = 0; j < n; ++j)
            {
                acc[j] += w * pt.sample.u[j];
            }
        }
        for (unsigned j = 0; j < n; ++j)
        {
            worst = fmax(worst, fabs(volts[(size_t)j * ns + k] - acc[j] / (3.0 * sub)));
        }
    }
    TEST_ASSERT_TRUE_MESSAGE(worst <= tol_v, "table differs from the stateless Simpson mean");
}

/* |value| / limit of kind k, joint j at a point (q from the range's centre), as the check reads it. */
static double point_ratio(const scara_plan_result_t *res, const scara_plan_point_t *pt, scara_limit_kind_t k,
                          unsigned j)
{
    const scara_limits_t *l = &g_task.problem.limits;
    const scara_real_t *v[SCARA_LIM_I_RMS] = {pt->sample.u,   pt->sample.i,    pt->sample.di, pt->sample.qd,
                                              pt->sample.qdd, pt->sample.qddd, pt->sample.q};
    const double c = k == SCARA_LIM_Q ? 0.5 * (l->q_min[j] + l->q_max[j]) : 0.0;
    return fabs(v[k][j] - c) / res->limit[k][j];
}

/* Each "active" span runs from its first to its last binding point of the check grid (>= 99 %
 * of the limit, PLAN_BINDING): both ends bind, re-evaluated at their times by the plan's own
 * clock (before, t1 was the first point below; and the check grid's clock, a trapezoid sum of
 * dxi / w over the whole grid, had drifted 1.96 us from the plan's by thesis_spiral's stop, where
 * its current rate falls through 99 % of dI_max within microseconds: that end read 98.994 %).
 * And the check grid's largest spacing in t is recorded: tf / dense_grid in the thesis method's
 * time form, more in the auto method's grid, graded in its own coordinate (the reference
 * re-check bounds what lies between the grid's points by it). */
#define SPAN_END_BINDING (0.99 * (1.0 - 1e-9)) /* the end's time, re-evaluated: rounding only */
static void test_plan_ShouldBindAtBothEndsOfEverySpan_AndRecordTheCheckGridsSpacing(void)
{
    static scara_plan_result_t res;
    const char *names[] = {"thesis_spiral", "thesis_rrp"};
    for (unsigned t = 0; t < 2; ++t)
    {
        load(names[t]);
        TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_solve(&g_task.problem, &res), res.message);
        const double mean = res.profile.tf / res.dense_grid;
        TEST_ASSERT_TRUE_MESSAGE(res.dense_dt_max > 1.5 * mean && res.dense_dt_max < 0.01 * res.profile.tf,
                                 names[t]);
        scara_jpath_t jp;
        TEST_ASSERT_EQUAL_INT(SCARA_OK,
                              scara_jpath_init(&jp, &g_task.problem.robot, &g_task.problem.path, NULL));
        unsigned ends = 0;
        for (unsigned s = 0; s < res.n_spans; ++s)
        {
            const scara_plan_span_t *sp = &res.spans[s];
            TEST_ASSERT_TRUE(sp->t0 <= sp->t1);
            for (unsigned e = 0; e < 2; ++e)
            {
                const double at = e ? sp->t1 : sp->t0;
                scara_plan_point_t pt;
                TEST_ASSERT_EQUAL_INT(SCARA_OK,
                                      scara_plan_point(&g_task.problem, &jp, &res.profile, at, &pt));
                TEST_ASSERT_TRUE_MESSAGE(point_ratio(&res, &pt, sp->limit, sp->joint) >= SPAN_END_BINDING,
                                         names[t]);
                ++ends;
            }
        }
        TEST_ASSERT_TRUE_MESSAGE(ends >= 10, names[t]);
    }
    load("arc");
    g_task.problem.settings.method = SCARA_METHOD_THESIS;
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_solve(&g_task.problem, &res), res.message);
    TEST_ASSERT_DOUBLE_WITHIN(1e-12 * res.profile.tf, res.profile.tf / res.dense_grid, res.dense_dt_max);
}

static void test_plan_ShouldRecordEveryNloptRunAndItsEvaluations(void)
{
    load("thesis_spiral_torque");
    static scara_plan_result_t res;
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_solve(&g_task.problem, &res), res.message);
    TEST_ASSERT_TRUE(res.n_solves >= 1 && res.n_solves <= SCARA_PLAN_MAX_SOLVES);
    unsigned sum = 0;
    for (unsigned r = 0; r < res.n_solves; ++r)
    {
        /* NLopt's own codes: > 0 is a success of some kind (a stop on ftol, xtol or maxeval);
         * NLOPT_FORCED_STOP only for a first-round run the planner stopped (it ran over a limit
         * it did not see), followed by one that sees more: more (limit, block) pairs, so at
         * least as many constraints (one per block; the new pair may be in a block that
         * already had one: thesis_spiral_torque 86, 93, 93, 96 since the knots of 4b139a5),
         * or for an end polish its gate stopped after the first step (two evaluations) */
        TEST_ASSERT_TRUE(res.solves[r].nlopt_result > 0 ||
                         (res.solves[r].nlopt_result == NLOPT_FORCED_STOP && res.solves[r].round == 0 &&
                          r + 1 < res.n_solves &&
                          res.solves[r + 1].constraints >= res.solves[r].constraints) ||
                         (res.solves[r].nlopt_result == NLOPT_FORCED_STOP && res.solves[r].evaluations == 2));
        TEST_ASSERT_TRUE(res.solves[r].evaluations > 0 && res.solves[r].constraints > 0);
        sum += res.solves[r].evaluations;
    }
    /* every objective evaluation the planner counts is one NLopt counted */
    TEST_ASSERT_EQUAL_UINT(res.iterations, sum);
    static scara_plan_files_t files;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_plan_render("t", &g_task.problem, &res, &files));
    TEST_ASSERT_NOT_NULL(strstr(files.file[SCARA_PLAN_FILE_JSON].data, "\"nlopt\": {\"algorithm\""));
    TEST_ASSERT_NOT_NULL(strstr(files.file[SCARA_PLAN_FILE_JSON].data, "\"evaluations\": "));
    scara_plan_files_free(&files);
}

/* Where every limit is of first or second order (thesis_spiral_torque: currents and joint
 * speeds), the first run from the phase-plane start is stopped as soon as an iterate runs far
 * over a block it does not see, and begins again seeing it; with third-order limits
 * (thesis_spiral: jerks, voltages, current rates) it is not. */
static void test_plan_ShouldStopTheFirstRunEarly_WhenItRunsOverALimitItDoesNotSee(void)
{
    static scara_plan_result_t res;
    load("thesis_spiral_torque");
    g_task.problem.settings.u_headroom = g_task.problem.settings.i_headroom = 0.0;
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_solve(&g_task.problem, &res), res.message);
    TEST_ASSERT_TRUE(res.n_solves >= 2);
    TEST_ASSERT_EQUAL_INT(NLOPT_FORCED_STOP, res.solves[0].nlopt_result);
    /* stopped within the first few iterates (the whole run took 61 evaluations) */
    TEST_ASSERT_TRUE(res.solves[0].evaluations <= 10);
    TEST_ASSERT_TRUE(res.solves[1].constraints > res.solves[0].constraints);
    TEST_ASSERT_TRUE(res.solves[1].nlopt_result > 0);
    /* the plan it reaches is the one the unstopped passes reached: 2.93189 s (round 2, b47dea8)
     * within the check's tolerance */
    TEST_ASSERT_TRUE(res.profile.tf <= 2.93189 * (1.0 + SCARA_PLAN_TOLERANCE));

    load("thesis_spiral");
    g_task.problem.settings.u_headroom = g_task.problem.settings.i_headroom = 0.0;
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_solve(&g_task.problem, &res), res.message);
    for (unsigned r = 0; r < res.n_solves && r < SCARA_PLAN_MAX_SOLVES; ++r)
    {
        /* (or the end polish, stopped by its gate after its first step: two evaluations) */
        TEST_ASSERT_TRUE(res.solves[r].nlopt_result > 0 ||
                         (res.solves[r].nlopt_result == NLOPT_FORCED_STOP && res.solves[r].evaluations == 2));
    }
}

/* The first round's passes from a phase-plane start see every block from its first run, as
 * many constraints as any later run of the round (thesis_spiral at both headrooms; before, its
 * first optimum without headroom ran over blocks left out and a second pass followed). With
 * second-order limits only the first run is screened and watched instead: it sees fewer
 * (thesis_spiral_torque). */
static unsigned round0_runs(const scara_plan_result_t *res)
{
    /* the last run of round 0 is the end polish, which sees only the blocks its coefficients
     * meet (plan_polish.c): the passes before it */
    unsigned n0 = 0;
    while (n0 < res->n_solves && n0 < SCARA_PLAN_MAX_SOLVES && res->solves[n0].round == 0)
    {
        ++n0;
    }
    TEST_ASSERT_TRUE(n0 >= 2 && res->solves[n0 - 1].constraints < res->solves[0].constraints);
    return n0 - 1;
}

static void test_plan_ShouldGiveEveryBlockToTheFirstRun_UnlessItIsWatched(void)
{
    static scara_plan_result_t res;
    for (unsigned h = 0; h < 2; ++h)
    {
        load("thesis_spiral");
        if (h == 1)
        {
            g_task.problem.settings.u_headroom = g_task.problem.settings.i_headroom = 0.0;
        }
        TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_solve(&g_task.problem, &res), res.message);
        const unsigned n = round0_runs(&res);
        for (unsigned r = 0; r < n; ++r)
        {
            TEST_ASSERT_EQUAL_UINT(res.solves[0].constraints, res.solves[r].constraints);
        }
    }
    load("thesis_spiral_torque");
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_solve(&g_task.problem, &res), res.message);
    const unsigned n = round0_runs(&res);
    TEST_ASSERT_TRUE(n >= 2 && res.solves[n - 1].constraints > res.solves[0].constraints);
}

/* adapt_rounds: the plan on knots moved to the last solution passes both checks and is not
 * longer than the plan on the task's own knots. An adapted round is kept only if it is faster
 * on the optimisation grid; the plan then moves to the task's grid and is checked there, which
 * may tighten it by up to the check's tolerance: so not longer by more than that. Before the
 * refit followed the new knots, thesis_spiral failed ("refitting to new knots failed", default
 * headroom: a refit alternating by 1e287) or kept its knots unmoved (headroom 0; reported
 * elsewhere: t_f = 496 s); and on thesis_rrp (default headroom) two adapted rounds taken
 * whatever they gave were 1.3 % longer (1.58746 against 1.56702 s, de95abe). On arc without
 * headroom the adapted round is faster (1.251181 against 1.251637 s; arc at its own headroom and
 * line were the examples until their first passes saw every block), so its knots are the
 * profile's: the adaptation is not silently skipped. */
#define ADAPT_TF_TOL SCARA_PLAN_TOLERANCE
static void plan_adapted(const char *name, double headroom, scara_plan_result_t *plain,
                         scara_plan_result_t *adapted)
{
    load(name);
    if (headroom >= 0.0)
    {
        g_task.problem.settings.u_headroom = g_task.problem.settings.i_headroom = headroom;
    }
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_solve(&g_task.problem, plain), plain->message);
    g_task.problem.settings.adapt_rounds = 2;
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_solve(&g_task.problem, adapted), adapted->message);
    TEST_ASSERT_TRUE_MESSAGE(adapted->max_violation_dense <= SCARA_PLAN_TOLERANCE, name);
    TEST_ASSERT_TRUE_MESSAGE(adapted->max_violation_hold <= SCARA_PLAN_TOLERANCE, name);
    TEST_ASSERT_TRUE_MESSAGE(adapted->profile.tf <= plain->profile.tf * (1.0 + ADAPT_TF_TOL), name);
}

static void test_plan_adapt_ShouldPassTheChecksAndNotBeLonger_WhenTheKnotsMove(void)
{
    static scara_plan_result_t plain, adapted;
    plan_adapted("thesis_spiral", -1.0, &plain, &adapted);
    plan_adapted("thesis_spiral", 0.0, &plain, &adapted);
    plan_adapted("thesis_rrp", -1.0, &plain, &adapted);
    plan_adapted("arc", 0.0, &plain, &adapted);
    TEST_ASSERT_TRUE(adapted.profile.tf < plain.profile.tf);
    unsigned moved = 0;
    for (unsigned i = 0; i < adapted.profile.n_coef + adapted.profile.degree + 1; ++i)
    {
        moved += adapted.profile.knots[i] != plain.profile.knots[i];
    }
    TEST_ASSERT_TRUE(moved > 0);
}

static void test_plan_render_ShouldWarnWhenAnAcceptedPlanExceedsALimitWithinTheTolerance(void)
{
    /* a plan within every limit on the check grid (arc: 8.7e-5 below its worst; plans that touch
     * a limit between the task grid's points warn of excesses of 1e-8 .. 1e-6, as
     * thesis_spiral_torque's does since round 7) */
    load("arc");
    static scara_plan_result_t res;
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_solve(&g_task.problem, &res), res.message);
    TEST_ASSERT_EQUAL_DOUBLE(SCARA_PLAN_TOLERANCE, g_task.problem.settings.tolerance);
    static scara_plan_files_t files;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_plan_render("t", &g_task.problem, &res, &files));
    for (unsigned w = 0; w < files.n_warnings; ++w)
    {
        /* an accepted plan within every limit says nothing about limits */
        TEST_ASSERT_NULL(strstr(files.warnings[w], "exceeds"));
    }
    scara_plan_files_free(&files);
    /* the same plan had it peaked 0.05 % over I_max of joint 2 (still within the tolerance) */
    res.excess[SCARA_LIM_I][1] = 0.5 * SCARA_PLAN_TOLERANCE;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_plan_render("t", &g_task.problem, &res, &files));
    int found = 0;
    for (unsigned w = 0; w < files.n_warnings; ++w)
    {
        found |= strstr(files.warnings[w], "I of joint 2 exceeds its limit by 0.05 %") != NULL;
    }
    TEST_ASSERT_TRUE_MESSAGE(found, files.n_warnings ? files.warnings[0] : "no warning");
    TEST_ASSERT_NOT_NULL(strstr(files.file[SCARA_PLAN_FILE_JSON].data, "I of joint 2 exceeds"));
    scara_plan_files_free(&files);
}

/* plan.json without its two clock lines ("wall_s", "cpu_s"): what a plan's bytes are. */
static size_t without_clocks(const char *json, size_t len, char *out, size_t cap)
{
    size_t n = 0;
    for (size_t a = 0; a < len;)
    {
        const char *nl = memchr(json + a, '\n', len - a);
        const size_t b = nl != NULL ? (size_t)(nl - json) + 1 : len;
        const int clock = (b - a > 10 && strncmp(json + a, "  \"wall_s\"", 10) == 0) ||
                          (b - a > 9 && strncmp(json + a, "  \"cpu_s\"", 9) == 0);
        if (!clock && n + (b - a) <= cap)
        {
            memcpy(out + n, json + a, b - a);
            n += b - a;
        }
        a = b;
    }
    return n;
}

/* scara_plan_solve_render renders the accepted held-table check's table instead of sampling it
 * again: the same result and the same four files, byte for byte, as scara_plan_solve and then
 * scara_plan_render (phase form, and the thesis method's time form); after a failed solve the
 * solve's status and message, and no files. */
static void solve_render_same(const char *name, scara_method_t method)
{
    static scara_plan_result_t res2, res1;
    static scara_plan_files_t files2, files1;
    static char a[1 << 16], b[1 << 16];
    load(name);
    g_task.problem.settings.method = method;
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_solve(&g_task.problem, &res2), res2.message);
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_render("t", &g_task.problem, &res2, &files2),
                                  files2.message);
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_solve_render("t", &g_task.problem, &res1, &files1),
                                  res1.message);
    TEST_ASSERT_EQUAL_INT(0, memcmp(&res1.profile, &res2.profile, sizeof res1.profile));
    TEST_ASSERT_EQUAL_DOUBLE(res2.max_violation_hold, res1.max_violation_hold);
    TEST_ASSERT_EQUAL_DOUBLE(res2.max_violation_dense, res1.max_violation_dense);
    for (unsigned i = 0; i < SCARA_PLAN_N_FILES; ++i)
    {
        TEST_ASSERT_NOT_NULL(files1.file[i].data);
        if (i == SCARA_PLAN_FILE_JSON)
        {
            const size_t na = without_clocks(files1.file[i].data, files1.file[i].len, a, sizeof a);
            const size_t nb = without_clocks(files2.file[i].data, files2.file[i].len, b, sizeof b);
            TEST_ASSERT_TRUE(na > 1000 && na < sizeof a);
            TEST_ASSERT_EQUAL_UINT64((uint64_t)nb, (uint64_t)na);
            TEST_ASSERT_EQUAL_INT_MESSAGE(0, memcmp(a, b, na), name);
            continue;
        }
        TEST_ASSERT_EQUAL_UINT64((uint64_t)files2.file[i].len, (uint64_t)files1.file[i].len);
        TEST_ASSERT_EQUAL_INT_MESSAGE(0, memcmp(files1.file[i].data, files2.file[i].data, files1.file[i].len),
                                      files1.file[i].name);
    }
    TEST_ASSERT_EQUAL_UINT(files2.n_warnings, files1.n_warnings);
    scara_plan_files_free(&files1);
    scara_plan_files_free(&files2);
}

static void test_plan_solve_render_ShouldWriteTheBytesOfSolveThenRender(void)
{
    solve_render_same("thesis_spiral", SCARA_METHOD_AUTO);
    solve_render_same("arc", SCARA_METHOD_THESIS);
    static scara_plan_result_t res;
    static scara_plan_files_t files;
    load("thesis_spiral");
    g_task.problem.limits.i_max[0] = SCARA_R(0.1); /* infeasible, as in the test above */
    TEST_ASSERT_EQUAL_INT(SCARA_E_INFEASIBLE, scara_plan_solve_render("t", &g_task.problem, &res, &files));
    TEST_ASSERT_EQUAL_INT(SCARA_E_INFEASIBLE, res.status);
    TEST_ASSERT_NOT_NULL(strstr(res.message, "I_max"));
    for (unsigned i = 0; i < SCARA_PLAN_N_FILES; ++i)
    {
        TEST_ASSERT_NULL(files.file[i].data);
    }
    TEST_ASSERT_TRUE(files.message[0] != '\0');
    scara_plan_files_free(&files);
}

static void test_plan_path_analyse_ShouldGiveTheHoldCurrentOfTheVerticalAxis(void)
{
    load("thesis_rrp");
    scara_jpath_t jp;
    scara_plan_path_info_t info;
    scara_plan_static_t rest;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_plan_path_analyse(&g_task.problem, 2000, &jp, &info));
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_plan_static_check(&g_task.problem, &jp, &info, &rest));
    /* joint 3 holds m3 g through its gear: I = m3 g / (N Kt); joints 1 and 2 need nothing */
    const scara_robot_t *rb = &g_task.problem.robot;
    const scara_motor_t *m3 = &g_task.problem.motors[2];
    TEST_ASSERT_DOUBLE_WITHIN(1e-12, rb->m3 * rb->g / (m3->gear * m3->kt), rest.hold_current[2]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-12, 0.0, rest.hold_current[0]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-12, (rb->m3 * rb->g + rb->fs[2]) / (m3->gear * m3->kt),
                              rest.breakaway_current[2]);
    /* the velocity-only time converges with the scan: 2000 and 20000 intervals agree to 1e-5 */
    scara_plan_path_info_t fine;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_plan_path_analyse(&g_task.problem, 20000, &jp, &fine));
    TEST_ASSERT_DOUBLE_WITHIN(1e-5 * fine.t_velocity, fine.t_velocity, info.t_velocity);
    TEST_ASSERT_TRUE(info.t_velocity > 0.0 && info.min_abs_sin_q2 > 0.05);
}

static void test_plan_path_analyse_ShouldRefuseAnUnreachablePathNamingGamma(void)
{
    load("line");
    const scara_real_t p0[3] = {SCARA_R(0.3), 0, 0}, p1[3] = {SCARA_R(0.6), 0, 0};
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_path_init_line(&g_task.problem.path, p0, p1, 1));
    scara_jpath_t jp;
    scara_plan_path_info_t info;
    TEST_ASSERT_EQUAL_INT(SCARA_E_UNREACHABLE, scara_plan_path_analyse(&g_task.problem, 1000, &jp, &info));
    TEST_ASSERT_DOUBLE_WITHIN(2e-3, 0.21, info.fail_gamma);
    TEST_ASSERT_NOT_NULL(strstr(info.message, "gamma"));
}

/* The joint range is the path's alone: a range the path leaves by more than the tolerance is
 * refused before any optimisation, under either method, naming the joint, the bound and the first
 * scan point over it; the path's own extremes pass, one-sided and two-sided. */
static void test_plan_static_check_ShouldRefuseAPathThatLeavesTheJointRange_NamingJointAndGamma(void)
{
    load("thesis_spiral");
    scara_jpath_t jp;
    scara_plan_path_info_t info;
    scara_plan_static_t rest;
    const unsigned n_scan = 2000;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_plan_path_analyse(&g_task.problem, n_scan, &jp, &info));
    scara_limits_t *l = &g_task.problem.limits;
    l->q_max[1] = (scara_real_t)info.q_max[1]; /* one-sided, at the path's peak */
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_static_check(&g_task.problem, &jp, &info, &rest),
                                  rest.message);
    l->q_min[1] = (scara_real_t)info.q_min[1]; /* two-sided, the path's own range */
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_static_check(&g_task.problem, &jp, &info, &rest),
                                  rest.message);
    /* 1 % of the travel under the peak: far over the tolerance (0.1 % of the half-width) */
    const double travel = info.q_max[1] - info.q_min[1];
    l->q_max[1] = (scara_real_t)(info.q_max[1] - 0.01 * travel);
    TEST_ASSERT_EQUAL_INT(SCARA_E_INFEASIBLE, scara_plan_static_check(&g_task.problem, &jp, &info, &rest));
    TEST_ASSERT_NOT_NULL(strstr(rest.message, "range of joint 2"));
    TEST_ASSERT_NOT_NULL(strstr(rest.message, "q_max"));
    scara_jgeom_t at, before;
    const double step = g_task.problem.path.gamma_f / n_scan;
    TEST_ASSERT_TRUE(rest.fail_gamma >= 0.0);
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_jpath_eval(&jp, (scara_real_t)rest.fail_gamma, &at));
    TEST_ASSERT_TRUE(at.q[0][1] > l->q_max[1]);
    if (rest.fail_gamma >= step)
    {
        TEST_ASSERT_EQUAL_INT(SCARA_OK,
                              scara_jpath_eval(&jp, (scara_real_t)(rest.fail_gamma - step), &before));
        TEST_ASSERT_TRUE(before.q[0][1] <= l->q_max[1] + 1e-3 * 0.5 * (l->q_max[1] - l->q_min[1]));
    }
    /* the planner refuses it as infeasible with that message, under both methods */
    static scara_plan_result_t res;
    for (unsigned m = 0; m < 2; ++m)
    {
        g_task.problem.settings.method = m == 0 ? SCARA_METHOD_AUTO : SCARA_METHOD_THESIS;
        TEST_ASSERT_EQUAL_INT(SCARA_E_INFEASIBLE, scara_plan_solve(&g_task.problem, &res));
        TEST_ASSERT_NOT_NULL_MESSAGE(strstr(res.message, "range of joint 2"), res.message);
    }
    /* under q_min by as much: named as such */
    g_task.problem.settings.method = SCARA_METHOD_AUTO;
    l->q_max[1] = SCARA_NO_LIMIT;
    l->q_min[1] = (scara_real_t)(info.q_min[1] + 0.01 * travel);
    TEST_ASSERT_EQUAL_INT(SCARA_E_INFEASIBLE, scara_plan_static_check(&g_task.problem, &jp, &info, &rest));
    TEST_ASSERT_NOT_NULL(strstr(rest.message, "q_min"));
}

/* Auto method: on its grid in gamma the joint range does not depend on the time law, so a range
 * the path stays within leaves the plan as it is, bit for bit (one-sided and two-sided). */
static void test_plan_ShouldPlanTheSameMotion_WhenThePathStaysWithinTheJointRange(void)
{
    static scara_plan_result_t free_res, ranged;
    load("thesis_spiral");
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_solve(&g_task.problem, &free_res), free_res.message);
    scara_jpath_t jp;
    scara_plan_path_info_t info;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_plan_path_analyse(&g_task.problem, 2000, &jp, &info));
    for (unsigned sides = 1; sides <= 2; ++sides)
    {
        for (unsigned j = 0; j < g_task.problem.robot.n_joints; ++j)
        {
            /* a hair over the path's peak (as in the corpus task q_max_only) */
            g_task.problem.limits.q_max[j] = (scara_real_t)(info.q_max[j] + 1e-3);
            g_task.problem.limits.q_min[j] =
                sides == 2 ? (scara_real_t)(info.q_min[j] - 1e-3) : -SCARA_NO_LIMIT;
        }
        TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_solve(&g_task.problem, &ranged), ranged.message);
        TEST_ASSERT_EQUAL_DOUBLE(free_res.profile.tf, ranged.profile.tf);
        TEST_ASSERT_EQUAL_INT(0, memcmp(&free_res.profile, &ranged.profile, sizeof ranged.profile));
        TEST_ASSERT_EQUAL_UINT(free_res.iterations, ranged.iterations);
        /* the dense check still reads the range, and finds it held */
        TEST_ASSERT_TRUE(isfinite(ranged.excess[SCARA_LIM_Q][1]) && ranged.excess[SCARA_LIM_Q][1] <= 0.0);
    }
}

static void test_plan_gap_ShouldExtrapolateBelowEveryLevel(void)
{
    load("thesis_spiral_torque");
    static scara_plan_gap_t gap;
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_gap(&g_task.problem, &gap), gap.message);
    TEST_ASSERT_EQUAL_UINT(60, gap.k[0]);
    TEST_ASSERT_EQUAL_UINT(80, gap.k[1]);
    TEST_ASSERT_EQUAL_UINT(100, gap.k[2]);
    for (unsigned l = 0; l < SCARA_PLAN_GAP_LEVELS; ++l)
    {
        TEST_ASSERT_TRUE(gap.tf_inf <= gap.tf[l] * (1.0 + 1e-12));
    }
    TEST_ASSERT_DOUBLE_WITHIN(1e-12, gap.tf[0] / gap.tf_inf - 1.0, gap.gap);
    /* current and voltage limits: no closed form, the levels' own extrapolation */
    TEST_ASSERT_FALSE(gap.infimum);
    TEST_ASSERT_EQUAL_DOUBLE(gap.tf_fit, gap.tf_inf);
    printf("thesis_spiral_torque: gap %+.3f %% (t_f %.6f %.6f %.6f s, monotone %d)\n", 100.0 * gap.gap,
           gap.tf[0], gap.tf[1], gap.tf[2], gap.monotone);
    g_task.problem.settings.method = SCARA_METHOD_THESIS;
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_plan_gap(&g_task.problem, &gap));
}

/* The automatic number of coefficients: all_joint_limits, whose knots of 60 the second-order
 * motion's fit predicts to lose 0.57 % of the interior's time (README, round 6), is planned with
 * 4/3 of them, and that plan passes its checks and is shorter than the one with 60 (2.9683 against
 * 2.9781 s when written); thesis_spiral (0.28 %) keeps 60; a fixed count and the thesis method
 * are taken as given. */
static void test_plan_control_points_ShouldRaiseTheCount_WhenTheKnotsArePredictedToLoseMuch(void)
{
    scara_task_error_t err;
    TEST_ASSERT_EQUAL_INT_MESSAGE(
        SCARA_OK, scara_task_load_file("tests/data/tasks/good/all_joint_limits.json", &g_task, &err),
        err.field);
    TEST_ASSERT_EQUAL_UINT(60, g_task.problem.settings.control_points);
    TEST_ASSERT_EQUAL_INT(0, g_task.problem.settings.control_points_fixed);
    unsigned k = 0;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_plan_control_points(&g_task.problem, &k, NULL));
    TEST_ASSERT_EQUAL_UINT(80, k);
    static scara_plan_result_t raised, fixed;
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_solve(&g_task.problem, &raised), raised.message);
    TEST_ASSERT_EQUAL_UINT(80, raised.profile.n_coef);
    g_task.problem.settings.control_points_fixed = 1;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_plan_control_points(&g_task.problem, &k, NULL));
    TEST_ASSERT_EQUAL_UINT(60, k);
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_plan_solve(&g_task.problem, &fixed), fixed.message);
    /* SLSQP's count; the refine after it (plan_refine.c: its knots of 60 are predicted to lose
     * more than PLAN_REFINE_LOSS) inserts PLAN_REFINE_INSERT(60) = 40 knots where it keeps a step */
    TEST_ASSERT_EQUAL_UINT(fixed.tf_refine_out < fixed.tf_refine_in ? 100 : 60, fixed.profile.n_coef);
    TEST_ASSERT_TRUE(fixed.refine_steps > 0);
    printf("all_joint_limits: t_f %.6f s with %u coefficients, %.6f s with %u (SLSQP's at 60: %.6f s on "
           "its grid)\n",
           raised.profile.tf, raised.profile.n_coef, fixed.profile.tf, fixed.profile.n_coef,
           fixed.tf_refine_in);
    /* against SLSQP's plan at 60 (before the refine, which then made 100 of them 2.96565 s when
     * written, shorter than the raised count's 2.96725 s: README.md, round 7) */
    TEST_ASSERT_TRUE(raised.profile.tf < fixed.tf_refine_in);

    load("thesis_spiral");
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_plan_control_points(&g_task.problem, &k, NULL));
    TEST_ASSERT_EQUAL_UINT(60, k);
    g_task.problem.settings.control_points = 70;
    g_task.problem.settings.method = SCARA_METHOD_THESIS;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_plan_control_points(&g_task.problem, &k, NULL));
    TEST_ASSERT_EQUAL_UINT(70, k);
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_plan_control_points(NULL, &k, NULL));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_plan_control_points(&g_task.problem, NULL, NULL));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_plan_thesis_ShouldReachTheBestOfItsFamilyFoundByAScan);
    RUN_TEST(test_plan_ShouldRefuseAnUnreachablePathNamingGamma);
    RUN_TEST(test_plan_ShouldCallTooSmallACurrentLimitInfeasibleNamingIt);
    RUN_TEST(test_plan_profile_ShouldBeAtRestAtBothEndsAndMonotone);
    RUN_TEST(test_plan_table_ShouldBeTheSimpsonMeanOfTheStatelessEvaluation);
    RUN_TEST(test_plan_ShouldRecordEveryNloptRunAndItsEvaluations);
    RUN_TEST(test_plan_ShouldBindAtBothEndsOfEverySpan_AndRecordTheCheckGridsSpacing);
    RUN_TEST(test_plan_ShouldStopTheFirstRunEarly_WhenItRunsOverALimitItDoesNotSee);
    RUN_TEST(test_plan_ShouldGiveEveryBlockToTheFirstRun_UnlessItIsWatched);
    RUN_TEST(test_plan_render_ShouldWarnWhenAnAcceptedPlanExceedsALimitWithinTheTolerance);
    RUN_TEST(test_plan_solve_render_ShouldWriteTheBytesOfSolveThenRender);
    RUN_TEST(test_plan_path_analyse_ShouldGiveTheHoldCurrentOfTheVerticalAxis);
    RUN_TEST(test_plan_path_analyse_ShouldRefuseAnUnreachablePathNamingGamma);
    RUN_TEST(test_plan_static_check_ShouldRefuseAPathThatLeavesTheJointRange_NamingJointAndGamma);
    RUN_TEST(test_plan_ShouldPlanTheSameMotion_WhenThePathStaysWithinTheJointRange);
    RUN_TEST(test_plan_gap_ShouldExtrapolateBelowEveryLevel);
    RUN_TEST(test_plan_adapt_ShouldPassTheChecksAndNotBeLonger_WhenTheKnotsMove);
    RUN_TEST(test_plan_control_points_ShouldRaiseTheCount_WhenTheKnotsArePredictedToLoseMuch);
    return UNITY_END();
}
