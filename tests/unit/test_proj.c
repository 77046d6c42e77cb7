/* The path-projected model (scara_proj.h): every constrained quantity and its four partials
 * against the full kernel (scara_eval_sample) at random states, and against central
 * differences of itself. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "scara_eval.h"
#include "scara_proj.h"
#include "support.h"
#include "unity.h"

#ifndef SCARA_USE_FLOAT
#include <dirent.h>
#include <stdlib.h>

#include "scara_task.h"
#endif

void setUp(void)
{
}
void tearDown(void)
{
}

/* Agreement with scara_eval_sample. The two evaluate the same formulas in a different order
 * (coefficients first, then the motion), so they differ by rounding: a few ulps of the largest
 * term. Relative, with a floor: a value that is small only by cancellation of larger terms is
 * compared with FLOOR_SHARE of the largest |value| of that quantity over the task's samples.
 * double: 1e-12 (the largest seen is ~1e-14); float: 1e-3 (a few hundred ulps of 6e-8). */
#ifdef SCARA_USE_FLOAT
#define PROJ_TOL 1e-3
#else
#define PROJ_TOL 1e-12
#endif
#define FLOOR_SHARE 1e-3
#define N_FIELDS    10 /* r, q, qd, qdd, qddd, tau, tau_dot, i, di, u */
#define N_COLS      5  /* the value and its four partials */

static const char *const k_field[N_FIELDS] = {"r",   "q",       "qd", "qdd", "qddd",
                                              "tau", "tau_dot", "I",  "dI",  "U"};

static const scara_real_t *field(const scara_sample_t *s, int f)
{
    const scara_real_t *v[N_FIELDS] = {s->r,   s->q,       s->qd, s->qdd, s->qddd,
                                       s->tau, s->tau_dot, s->i,  s->di,  s->u};
    return v[f];
}

static const scara_real_t (*gfield(const scara_sample_grad_t *g, int f))[SCARA_N_PARTIALS]
{
    const scara_real_t(*v[N_FIELDS])[SCARA_N_PARTIALS] = {g->r,   g->q,       g->qd, g->qdd, g->qddd,
                                                          g->tau, g->tau_dot, g->i,  g->di,  g->u};
    return v[f];
}

/* A random state: gamma on the path, gamma_d both ways and a quarter of the samples slow
 * enough that the friction's tanh is in its transition, gamma_dd and gamma_ddd beyond what a
 * plan uses. */
static void random_state(test_rng_t *rng, double gamma_f, scara_real_t x[4])
{
    x[0] = (scara_real_t)test_rng_uniform(rng, 0.0, gamma_f);
    x[1] = (scara_real_t)(test_rng_uniform(rng, 0.0, 1.0) < 0.25 ? test_rng_uniform(rng, -0.05, 0.05)
                                                                 : test_rng_uniform(rng, -0.5, 3.0));
    x[2] = (scara_real_t)test_rng_uniform(rng, -20.0, 20.0);
    x[3] = (scara_real_t)test_rng_uniform(rng, -300.0, 300.0);
}

/* Both evaluations at one state; 0 if the state is off the path's reachable set. */
static int both(const scara_jpath_t *jp, const scara_motor_t *motors, const scara_proj_model_t *md,
                const scara_real_t x[4], scara_sample_t *ref, scara_sample_grad_t *gref, scara_sample_t *got,
                scara_sample_grad_t *ggot)
{
    if (scara_eval_sample(jp, motors, x, ref, gref) != SCARA_OK)
    {
        return 0;
    }
    scara_proj_point_t pt;
    unsigned bad = 0;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_proj_points(jp, &x[0], 1, &pt, &bad));
    scara_proj_eval(md, &pt, x[1], x[2], x[3], got, ggot);
    return 1;
}

/* n_samples random states of one arm and path: the largest |value| per field, joint and
 * column first (the floors), then the worst relative difference. Returns that worst. */
static double compare_with_kernel(const scara_jpath_t *jp, const scara_motor_t *motors, unsigned n_samples,
                                  uint64_t seed, const char *what)
{
    const unsigned n = jp->robot->n_joints;
    scara_proj_model_t md;
    scara_proj_model(jp->robot, motors, &md);
    static double peak[N_FIELDS][3][N_COLS];
    memset(peak, 0, sizeof peak);
    for (int pass = 0; pass < 2; ++pass)
    {
        test_rng_t rng = {seed};
        double worst = 0.0;
        unsigned used = 0;
        for (unsigned s = 0; s < n_samples; ++s)
        {
            scara_real_t x[4];
            random_state(&rng, jp->path->gamma_f, x);
            scara_sample_t ref, got;
            scara_sample_grad_t gref, ggot;
            if (!both(jp, motors, &md, x, &ref, &gref, &got, &ggot))
            {
                continue;
            }
            ++used;
            for (int f = 0; f < N_FIELDS; ++f)
            {
                const unsigned nj = f == 0 ? 3 : n;
                for (unsigned j = 0; j < nj; ++j)
                {
                    for (int c = 0; c < N_COLS; ++c)
                    {
                        const double e = c == 0 ? field(&ref, f)[j] : gfield(&gref, f)[j][c - 1];
                        const double p = c == 0 ? field(&got, f)[j] : gfield(&ggot, f)[j][c - 1];
                        if (pass == 0)
                        {
                            peak[f][j][c] = fmax(peak[f][j][c], fabs(e));
                            continue;
                        }
                        const double scale = fmax(fabs(e), FLOOR_SHARE * peak[f][j][c]);
                        const double rel = scale > 0.0 ? fabs(p - e) / scale : fabs(p - e);
                        if (rel > worst)
                        {
                            worst = rel;
                        }
                        if (!(rel <= PROJ_TOL))
                        {
                            char msg[800];
                            snprintf(msg, sizeof msg,
                                     "%s: %s of joint %u, column %d at x = (%.6g, %.6g, %.6g, %.6g): kernel "
                                     "%.17g, "
                                     "projected %.17g (relative %.3g)",
                                     what, k_field[f], j + 1, c, (double)x[0], (double)x[1], (double)x[2],
                                     (double)x[3], e, p, rel);
                            TEST_FAIL_MESSAGE(msg);
                        }
                    }
                }
            }
        }
        if (pass == 1)
        {
            /* most samples must be on the path: a test of nothing does not pass */
            TEST_ASSERT_TRUE_MESSAGE(used >= n_samples * 9 / 10, what);
            return worst;
        }
    }
    return 0.0;
}

static void test_proj_ShouldMatchTheKernelOnTheFixtureArmsAndEveryContactModel(void)
{
    scara_robot_t robots[2];
    scara_motor_t motors[2][SCARA_MAX_JOINTS];
    fixture_thesis_robot(&robots[0], motors[0]);
    fixture_rrp_robot(&robots[1], motors[1]);
    const scara_contact_model_t models[3] = {SCARA_CONTACT_COULOMB, SCARA_CONTACT_VISCOUS,
                                             SCARA_CONTACT_NONE};
    double worst = 0.0;
    for (int ri = 0; ri < 2; ++ri)
    {
        for (int ci = 0; ci < 3; ++ci)
        {
            scara_robot_t rb = robots[ri];
            rb.contact = models[ci];
            for (int pi = 0; pi < FIXTURE_N_PATHS; ++pi)
            {
                scara_path_t path;
                scara_jpath_t jp;
                fixture_path(pi, ri, &path);
                TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_jpath_init(&jp, &rb, &path, NULL));
                char what[64];
                snprintf(what, sizeof what, "arm %d contact %d path %d", ri, ci, pi);
                worst = fmax(
                    worst, compare_with_kernel(&jp, motors[ri], 2000, 77u + (uint64_t)(10 * ri + pi), what));
            }
        }
    }
    printf("projected vs kernel, fixture arms: worst relative difference %.3g (tolerance %.0e)\n", worst,
           PROJ_TOL);
}

/* The partials against central differences of scara_proj_eval itself; in gamma the point is
 * rebuilt at gamma +- h. Steps and tolerances of support.h (the sharp step where the friction
 * tanh varies fast). */
static void test_proj_PartialsShouldMatchCentralDifferences(void)
{
    scara_robot_t robots[2];
    scara_motor_t motors[2][SCARA_MAX_JOINTS];
    fixture_thesis_robot(&robots[0], motors[0]);
    fixture_rrp_robot(&robots[1], motors[1]);
    test_rng_t rng = {4242};
    const double steps[4] = {TEST_FD_STEP_SHARP, TEST_FD_STEP_SHARP, TEST_FD_STEP, TEST_FD_STEP};
    int checked = 0;
    for (int ri = 0; ri < 2; ++ri)
    {
        scara_proj_model_t md;
        scara_proj_model(&robots[ri], motors[ri], &md);
        for (int pi = 0; pi < FIXTURE_N_PATHS; ++pi)
        {
            scara_path_t path;
            scara_jpath_t jp;
            fixture_path(pi, ri, &path);
            TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_jpath_init(&jp, &robots[ri], &path, NULL));
            for (int t = 0; t < 40; ++t)
            {
                scara_real_t x[4] = {(scara_real_t)test_rng_uniform(&rng, 0.02, 0.98) * path.gamma_f,
                                     (scara_real_t)test_rng_uniform(&rng, 0.0, 1.5),
                                     (scara_real_t)test_rng_uniform(&rng, -5, 5),
                                     (scara_real_t)test_rng_uniform(&rng, -50, 50)};
                scara_proj_point_t pt, pp, pm;
                scara_sample_t out, op, om;
                scara_sample_grad_t grad;
                TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_proj_points(&jp, &x[0], 1, &pt, NULL));
                scara_proj_eval(&md, &pt, x[1], x[2], x[3], &out, &grad);
                for (int k = 0; k < 4; ++k)
                {
                    scara_real_t xp[4] = {x[0], x[1], x[2], x[3]}, xm[4] = {x[0], x[1], x[2], x[3]};
                    xp[k] = (scara_real_t)(x[k] + steps[k]);
                    xm[k] = (scara_real_t)(x[k] - steps[k]);
                    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_proj_points(&jp, &xp[0], 1, &pp, NULL));
                    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_proj_points(&jp, &xm[0], 1, &pm, NULL));
                    scara_proj_eval(&md, &pp, xp[1], xp[2], xp[3], &op, NULL);
                    scara_proj_eval(&md, &pm, xm[1], xm[2], xm[3], &om, NULL);
                    for (int f = 0; f < N_FIELDS; ++f)
                    {
                        const unsigned nj = f == 0 ? 3 : robots[ri].n_joints;
                        for (unsigned j = 0; j < nj; ++j)
                        {
                            const double fd =
                                ((double)field(&op, f)[j] - (double)field(&om, f)[j]) / (2 * steps[k]);
                            /* scale: the quantity's own size per unit of x[k] */
                            const double scale = fmax(1.0, fabs((double)field(&out, f)[j]));
                            if (!test_close(fd, gfield(&grad, f)[j][k], TEST_FD_TOL * 10, scale))
                            {
                                char msg[160];
                                snprintf(msg, sizeof msg, "arm %d path %d %s of joint %u d/dx%d: %g vs %g",
                                         ri, pi, k_field[f], j + 1, k, fd, (double)gfield(&grad, f)[j][k]);
                                TEST_FAIL_MESSAGE(msg);
                            }
                            ++checked;
                        }
                    }
                }
            }
        }
    }
    TEST_ASSERT_GREATER_THAN(10000, checked);
}

/* One case of the bit-for-bit tests: an arm, a contact model on it, its projected model and
 * a fixture path. Filled in place, since the jpath points into it. */
typedef struct
{
    scara_robot_t robot;
    scara_motor_t motors[SCARA_MAX_JOINTS];
    scara_proj_model_t md;
    scara_path_t path;
    scara_jpath_t jp;
    int contact; /* 0 none, 1 Coulomb, 2 viscous */
} proj_case_t;

#define N_CASES (2 * 3 * FIXTURE_N_PATHS) /* both arms, three contact models, every fixture path */

static void proj_case(int c, proj_case_t *pc)
{
    const int ri = c / (3 * FIXTURE_N_PATHS), pi = c % FIXTURE_N_PATHS;
    pc->contact = c / FIXTURE_N_PATHS % 3;
    if (ri == 0)
    {
        fixture_thesis_robot(&pc->robot, pc->motors);
    }
    else
    {
        fixture_rrp_robot(&pc->robot, pc->motors);
    }
    pc->robot.contact = pc->contact == 0 ? SCARA_CONTACT_NONE
                                         : (pc->contact == 1 ? SCARA_CONTACT_COULOMB : SCARA_CONTACT_VISCOUS);
    if (pc->contact > 0)
    {
        pc->robot.mu = SCARA_R(0.3);
        pc->robot.fn = SCARA_R(5.0);
    }
    scara_proj_model(&pc->robot, pc->motors, &pc->md);
    fixture_path(pi, ri, &pc->path);
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_jpath_init(&pc->jp, &pc->robot, &pc->path, NULL));
}

/* check at 200 random states of every case, in order, from one generator seeded seed (the
 * check may draw from it too); asserts that more than 1000 states were checked. */
typedef void (*state_check_t)(const proj_case_t *pc, const scara_real_t x[4], int t, test_rng_t *rng);

static void check_states(uint64_t seed, state_check_t check)
{
    test_rng_t rng = {seed};
    int checked = 0;
    for (int c = 0; c < N_CASES; ++c)
    {
        proj_case_t pc;
        proj_case(c, &pc);
        for (int t = 0; t < 200; ++t)
        {
            scara_real_t x[4];
            random_state(&rng, pc.path.gamma_f, x);
            check(&pc, x, t, &rng);
            ++checked;
        }
    }
    TEST_ASSERT_GREATER_THAN(1000, checked);
}

static void values_state(const proj_case_t *pc, const scara_real_t x[4], int t, test_rng_t *rng)
{
    (void)t;
    (void)rng;
    scara_proj_point_t full, vals;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_proj_points(&pc->jp, &x[0], 1, &full, NULL));
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_proj_points_values(&pc->jp, &x[0], 1, &vals, NULL));
    scara_sample_t a, b;
    memset(&a, 0, sizeof a); /* a 2-joint arm leaves the third entries */
    memset(&b, 0, sizeof b);
    scara_proj_eval(&pc->md, &full, x[1], x[2], x[3], &a, NULL);
    scara_proj_eval(&pc->md, &vals, x[1], x[2], x[3], &b, NULL);
    TEST_ASSERT_EQUAL_MEMORY(&a, &b, sizeof a);
    for (unsigned j = 0; j < 2; ++j)
    {
        TEST_ASSERT_TRUE(isnan((double)vals.a[2][j]) && isnan((double)vals.b[2][j]));
        TEST_ASSERT_TRUE(pc->contact == 0 || isnan((double)vals.e[2][j]));
        TEST_ASSERT_EQUAL_MEMORY(full.a[1], vals.a[1], sizeof full.a[1]);
        TEST_ASSERT_EQUAL_MEMORY(full.b[1], vals.b[1], sizeof full.b[1]);
        TEST_ASSERT_EQUAL_MEMORY(full.e[1], vals.e[1], sizeof full.e[1]);
    }
    TEST_ASSERT_TRUE(pc->contact == 0 || isnan((double)vals.s[2]));
}

/* scara_proj_points_values fills every coefficient a values-only evaluation reads with the
 * same bits as scara_proj_points (so its samples are identical, not merely close), and the
 * second gamma-derivatives, which only the partials read, with NaN. Both arms, every fixture
 * path and contact model. */
static void test_proj_points_values_ShouldEqualTheFullPointsBitForBit_WhenEvaluatedWithoutPartials(void)
{
    check_states(777, values_state);
}

static void sample_state(const proj_case_t *pc, const scara_real_t x[4], int t, test_rng_t *rng)
{
    (void)t;
    (void)rng;
    scara_proj_point_t pt;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_proj_points_values(&pc->jp, &x[0], 1, &pt, NULL));
    scara_sample_t a, b;
    memset(&a, 0, sizeof a); /* a 2-joint arm leaves the third entries */
    memset(&b, 0, sizeof b);
    scara_proj_eval(&pc->md, &pt, x[1], x[2], x[3], &a, NULL);
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_proj_sample_values(&pc->jp, &pc->md, x[0], x[1], x[2], x[3], &b));
    TEST_ASSERT_EQUAL_MEMORY(&a, &b, sizeof a);
}

/* scara_proj_sample_values (the dense check's evaluation) gives the bits of
 * scara_proj_points_values then scara_proj_eval at that gamma: the check's peaks and spans are
 * the same numbers, not merely close. Both arms, every fixture path and contact model. */
static void test_proj_sample_values_ShouldGiveTheBitsOfThePointThenTheEvaluation(void)
{
    check_states(2718, sample_state);
}

/* ... and the statuses of scara_jpath_eval where the path leaves the workspace, SCARA_E_ARG
 * for NULL pointers. */
static void test_proj_sample_values_ShouldRefuseWhatThePointsRefuse(void)
{
    scara_robot_t robot;
    scara_motor_t motors[SCARA_MAX_JOINTS];
    fixture_thesis_robot(&robot, motors);
    scara_proj_model_t md;
    scara_proj_model(&robot, motors, &md);
    /* a line from 0.3 m to 0.6 m along x: the arm (0.51 m) leaves it at gamma = 0.21 */
    const scara_real_t p0[3] = {SCARA_R(0.3), 0, 0}, p1[3] = {SCARA_R(0.6), 0, 0};
    scara_path_t path;
    scara_jpath_t jp;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_path_init_line(&path, p0, p1, 1));
    TEST_ASSERT_EQUAL_INT(SCARA_E_UNREACHABLE, scara_jpath_init(&jp, &robot, &path, NULL));
    scara_sample_t out;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_proj_sample_values(&jp, &md, SCARA_R(0.05), 1, 0, 0, &out));
    TEST_ASSERT_EQUAL_INT(SCARA_E_UNREACHABLE,
                          scara_proj_sample_values(&jp, &md, SCARA_R(0.25), 1, 0, 0, &out));
    TEST_ASSERT_EQUAL_INT(SCARA_E_NONFINITE,
                          scara_proj_sample_values(&jp, &md, (scara_real_t)NAN, 1, 0, 0, &out));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_proj_sample_values(NULL, &md, SCARA_R(0.05), 1, 0, 0, &out));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_proj_sample_values(&jp, NULL, SCARA_R(0.05), 1, 0, 0, &out));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_proj_sample_values(&jp, &md, SCARA_R(0.05), 1, 0, 0, NULL));
}

static void pair_state(const proj_case_t *pc, const scara_real_t x[4], int t, test_rng_t *rng)
{
    scara_proj_point_t pt;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_proj_points_values(&pc->jp, &x[0], 1, &pt, NULL));
    const int fixed = t % 2 == 0; /* the start's pair, or two random accelerations */
    const scara_real_t gdd0 = fixed ? SCARA_R(0.0) : x[2];
    const scara_real_t gdd1 = fixed ? SCARA_R(1.0) : (scara_real_t)test_rng_uniform(rng, -20.0, 20.0);
    const scara_real_t gddd = fixed ? SCARA_R(0.0) : x[3];
    scara_sample_t a0, a1, b0, b1;
    memset(&a0, 0, sizeof a0); /* a 2-joint arm leaves the third entries */
    memset(&a1, 0, sizeof a1);
    memset(&b0, 0, sizeof b0);
    memset(&b1, 0, sizeof b1);
    scara_proj_eval(&pc->md, &pt, x[1], gdd0, gddd, &a0, NULL);
    scara_proj_eval(&pc->md, &pt, x[1], gdd1, gddd, &a1, NULL);
    scara_proj_eval_pair(&pc->md, &pt, x[1], gdd0, gdd1, gddd, &b0, &b1);
    TEST_ASSERT_EQUAL_MEMORY(&a0, &b0, sizeof a0);
    TEST_ASSERT_EQUAL_MEMORY(&a1, &b1, sizeof a1);
}

/* scara_proj_eval_pair gives each of its two samples with the bits of its own
 * scara_proj_eval (the phase-plane start's slopes in gamma_dd are differences of the two, so
 * close is not enough). Both arms, every fixture path and contact model, speeds in the friction's
 * transition and beyond the tanh's saturation, the accelerations the start uses (0 and 1) and
 * random ones. */
static void test_proj_eval_pair_ShouldGiveTheBitsOfTwoEvaluations(void)
{
    check_states(4242, pair_state);
}

/* scara_tanh is tanh bit for bit: beyond |x| = 22, where it skips the call, and across the
 * threshold (both signs, the infinities, NaN, and a sweep through the transition). */
static void test_tanh_ShouldEqualTheLibraryTanhBitForBit(void)
{
    test_rng_t rng = {99};
    int checked = 0;
    for (int k = 0; k < 20000; ++k)
    {
        /* |x| log-uniform over [1e-3, 1e6], half of them within 1 of the threshold */
        double a = k % 2 == 0 ? 22.0 + test_rng_uniform(&rng, -1.0, 1.0)
                              : pow(10.0, test_rng_uniform(&rng, -3.0, 6.0));
        for (int sgn = -1; sgn <= 1; sgn += 2)
        {
            const scara_real_t x = (scara_real_t)(sgn * a), want = SCARA_TANH(x), got = scara_tanh(x);
            TEST_ASSERT_EQUAL_MEMORY(&want, &got, sizeof want);
            ++checked;
        }
    }
    const scara_real_t edge[] = {SCARA_R(22.0),           SCARA_R(-22.0),       (scara_real_t)INFINITY,
                                 (scara_real_t)-INFINITY, SCARA_R(0.0),         SCARA_R(-0.0),
                                 nextafter(22.0, 0.0),    -nextafter(22.0, 0.0)};
    for (unsigned k = 0; k < sizeof edge / sizeof edge[0]; ++k)
    {
        const scara_real_t want = SCARA_TANH(edge[k]), got = scara_tanh(edge[k]);
        TEST_ASSERT_EQUAL_MEMORY(&want, &got, sizeof want);
    }
    TEST_ASSERT_TRUE(isnan((double)scara_tanh((scara_real_t)NAN)));
    TEST_ASSERT_GREATER_THAN(10000, checked);
}

static void test_proj_points_ShouldNameTheFirstPointOffTheWorkspace(void)
{
    scara_robot_t robot;
    scara_motor_t motors[SCARA_MAX_JOINTS];
    fixture_thesis_robot(&robot, motors);
    /* a line from 0.3 m to 0.6 m along x: the arm (0.51 m) leaves it at gamma = 0.21 */
    const scara_real_t p0[3] = {SCARA_R(0.3), 0, 0}, p1[3] = {SCARA_R(0.6), 0, 0};
    scara_path_t path;
    scara_jpath_t jp;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_path_init_line(&path, p0, p1, 1));
    scara_real_t where = 0;
    TEST_ASSERT_EQUAL_INT(SCARA_E_UNREACHABLE, scara_jpath_init(&jp, &robot, &path, &where));
    /* jpath_init refuses, but its scan table is filled up to there: evaluate before and after */
    const scara_real_t gammas[3] = {SCARA_R(0.05), SCARA_R(0.1), SCARA_R(0.25)};
    scara_proj_point_t pts[3];
    unsigned bad = 99;
    TEST_ASSERT_EQUAL_INT(SCARA_E_UNREACHABLE, scara_proj_points(&jp, gammas, 3, pts, &bad));
    TEST_ASSERT_EQUAL_UINT(2, bad);
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_proj_points(NULL, gammas, 3, pts, &bad));
}

#ifndef SCARA_USE_FLOAT
/* Every task file of a folder. */
static double compare_folder(const char *dir, unsigned *n_tasks)
{
    DIR *d = opendir(dir);
    TEST_ASSERT_NOT_NULL_MESSAGE(d, dir);
    struct dirent *ent;
    double worst = 0.0;
    static scara_task_t task;
    while ((ent = readdir(d)) != NULL)
    {
        const size_t len = strlen(ent->d_name);
        if (len < 6 || strcmp(ent->d_name + len - 5, ".json") != 0)
        {
            continue;
        }
        char file[512];
        snprintf(file, sizeof file, "%s/%s", dir, ent->d_name);
        scara_task_error_t err;
        TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_task_load_file(file, &task, &err), file);
        scara_jpath_t jp;
        TEST_ASSERT_EQUAL_INT_MESSAGE(
            SCARA_OK, scara_jpath_init(&jp, &task.problem.robot, &task.problem.path, NULL), file);
        worst = fmax(worst, compare_with_kernel(&jp, task.problem.motors, 10000, 9001, file));
        ++*n_tasks;
    }
    closedir(d);
    return worst;
}

/* >= 1e4 random states per shipped task and per task of the corpus. */
static void test_proj_ShouldMatchTheKernelOnEveryShippedAndCorpusTask(void)
{
    unsigned shipped = 0, corpus = 0;
    const double w1 = compare_folder("tools/tasks", &shipped);
    const double w2 = compare_folder("tests/data/tasks/good", &corpus);
    TEST_ASSERT_GREATER_OR_EQUAL_UINT(5, shipped);
    TEST_ASSERT_GREATER_OR_EQUAL_UINT(20, corpus);
    printf(
        "projected vs kernel, 10000 states per task: worst relative difference %.3g over %u shipped tasks, "
        "%.3g over %u corpus tasks (tolerance %.0e, floor %.0e of the largest |value|)\n",
        w1, shipped, w2, corpus, PROJ_TOL, FLOOR_SHARE);
}
#endif

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_proj_ShouldMatchTheKernelOnTheFixtureArmsAndEveryContactModel);
    RUN_TEST(test_proj_PartialsShouldMatchCentralDifferences);
    RUN_TEST(test_proj_points_values_ShouldEqualTheFullPointsBitForBit_WhenEvaluatedWithoutPartials);
    RUN_TEST(test_proj_eval_pair_ShouldGiveTheBitsOfTwoEvaluations);
    RUN_TEST(test_proj_sample_values_ShouldGiveTheBitsOfThePointThenTheEvaluation);
    RUN_TEST(test_proj_sample_values_ShouldRefuseWhatThePointsRefuse);
    RUN_TEST(test_tanh_ShouldEqualTheLibraryTanhBitForBit);
    RUN_TEST(test_proj_points_ShouldNameTheFirstPointOffTheWorkspace);
#ifndef SCARA_USE_FLOAT
    RUN_TEST(test_proj_ShouldMatchTheKernelOnEveryShippedAndCorpusTask);
#endif
    return UNITY_END();
}
