/* The planner's NLP (plan_objective, plan_constraints: what SLSQP sees) against central finite
 * differences, for both methods: auto (phase form, on the coarse grid) and thesis (time form,
 * on the task's grid, every (limit, point) its own constraint, then RMS, then gamma_d >= 0), on
 * the shipped tasks (and, for thesis, the corpus's two thesis-method tasks), at the start shapes
 * the solver builds and at a perturbed one. The problem is set up by the solver's own path
 * (scara_plan_path_analyse, plan_setup, the coarse grid, plan_initial_shape, plan_feasible_z,
 * plan_phase_start). Also: the grid violation and per-point worst ratios the repair and the
 * searches in z take from partial evaluations are the bits of a fresh evaluation, and the kept
 * task grid's basis is a rebuild's. */
#include <float.h>
#include <math.h>
#include <stdint.h>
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

/* Tolerance on |analytic - FD| of one gradient component, relative to the largest component
 * of the same function's gradient, every component taken per unit relative change of its
 * coefficient (g_i |x_i|: v's coefficients span four decades, and SLSQP sees them scaled).
 * FD: central differences with the relative steps h of g_steps and h/2; the truncation error
 * of D(h/2) is estimated as |D(h) - D(h/2)| / 3 (D(h) - D(h/2) = 3/4 c h^2) and must be below a
 * quarter of the tolerance for the component to be judged (otherwise the next, smaller step;
 * "unresolved" if none, which fails the test too). The gradients are exact partials in double
 * in both methods (the time form's through scara_eval_sample's partials and the Bernstein
 * basis, 3 to 13 unknowns), so agreement worse than 1e-7 is a missing or wrong term, not noise:
 * the missing d kappa / d t of the held rate showed as 1e-3 near the start on arc, line and
 * thesis_spiral; the time form's partial by gamma where the sample is taken at a gamma clamped
 * to gamma_f (an iterate that overshoots the end) as up to 5e5 times this on thesis_spiral. */
#define GRAD_TOL   1e-7
/* ... plus the FD's rounding: GRAD_ROUND ulps of the size f is rounded relative to, over the
 * half step (f = |value| / bound - 1 is rounded relative to 1; a held rate relative to the
 * prefix sums of U over the whole motion its windows are differences of, see check_point):
 * a constraint far from its limit (a ratio of 1e-5 near the ends, where the motion stops) has a
 * gradient below what a difference of f resolves, and is then judged only to that. */
#define GRAD_ROUND 16.0
/* relative steps tried per coefficient: the first that resolves the truncation error. The
 * fourth is for the Coulomb friction's smoothing (tanh of qd over 0.02 rad/s on thesis_spiral):
 * where a joint's velocity reverses, U, I and dI have large third derivatives, and in the time
 * form, whose unknowns move every point, 6e-6 leaves the truncation at up to 0.9 of the
 * tolerance (125 components of thesis_spiral at the smoothstep start, around the two reversals
 * of joint 2; none with the smoothing ten times wider). */
static const double g_steps[] = {1e-4, 2.5e-5, 6e-6, 1.5e-6};
#define N_STEPS (sizeof g_steps / sizeof g_steps[0])

static scara_task_t g_task;
static scara_plan_result_t g_res;
static plan_t g_pb;

/* The NLP of a task as scara_plan_solve sets it up for method: the grid SLSQP runs on (auto:
 * the coarse grid; thesis: the task's) and its start shapes. name: a shipped task's name, or a
 * path. x0: the smoothstep stretched until feasible; x1 (phase form, when the phase-plane start
 * is had): that start stretched until feasible. Returns whether x1 was had. */
static int setup(const char *name, scara_method_t method, double *x0, double *x1)
{
    const int have1 = plan_fixture_setup(name, method, 0.0, &g_task, &g_pb, &g_res, x0, x1);
    plan_t *pb = &g_pb;
    /* every (limit, block) pair selected: one constraint per block as SLSQP sees them (phase
     * form), per (limit, point) in the time form, then the RMS currents */
    memset(pb->mask, 1, pb->n_pairs);
    return have1;
}

/* |value| / bound of group g at grid point m, as plan_problem.c's ratio */
static double ratio(const plan_t *pb, const plan_group_t *g, unsigned m)
{
    const double v = g->hold
                         ? fmax(fabs(pb->hold_a[g->joint][m]), fabs(pb->hold_b[g->joint][m]))
                         : fabs(plan_limit_value(&pb->smp[m], g->kind, g->joint, pb->lim.centre[g->joint]));
    return v / plan_point_bound(pb, g, m);
}

/* What decides the smooth piece a constraint is on, after an evaluation: per block (phase form)
 * the group whose peak is largest, its largest point, whether the parabola's vertex is used,
 * and at the three points the sign of the value and (held rates) which of the two rates is
 * larger and where each window's far end falls; in the time form (blocks of one point) the
 * signs, and whether the point's gamma is clamped to [0, gamma_f]. Two points with the same
 * signature are on the same smooth piece of every constraint. */
#define SIG_W 16u
static void signature(const plan_t *pb, unsigned m_con, int32_t *sig)
{
    memset(sig, 0, sizeof(int32_t) * SIG_W * (m_con + 1)); /* the objective's row: no max */
    const unsigned n_peak = pb->phase ? pb->n_sel_blk : pb->n_sel;
    const double T = pb->opts->table_dt;
    for (unsigned q = 0; q < n_peak; ++q)
    {
        int32_t *s = &sig[(size_t)q * SIG_W];
        const unsigned b = pb->phase ? pb->sel_blk[q] : pb->sel[q] % pb->n_blocks;
        const unsigned m0 = b * pb->block, m1 = m0 + pb->block < pb->n_pts ? m0 + pb->block : pb->n_pts;
        double best_all = -INFINITY;
        for (unsigned gi = 0; gi < pb->n_groups; ++gi)
        {
            if (pb->phase ? !(pb->blk_mask[b] >> gi & 1u) : gi != pb->sel[q] / pb->n_blocks)
            {
                continue;
            }
            const plan_group_t *g = &pb->groups[gi];
            unsigned arg = m0;
            double best = -INFINITY;
            for (unsigned m = m0; m < m1; ++m)
            {
                if (ratio(pb, g, m) > best)
                {
                    best = ratio(pb, g, m);
                    arg = m;
                }
            }
            int par = 0;
            double peak = best;
            if (pb->phase && arg > 0 && arg + 1 < pb->n_pts)
            {
                const double rm = ratio(pb, g, arg - 1), rp = ratio(pb, g, arg + 1);
                const double b1 = 0.5 * (rp - rm), c2 = 0.5 * (rp + rm) - best;
                par = c2 < 0.0 && rm <= best && rp <= best;
                peak = par ? best - b1 * b1 / (4.0 * c2) : best;
            }
            if (!(peak > best_all))
            {
                continue;
            }
            best_all = peak;
            s[0] = (int32_t)gi;
            s[1] = (int32_t)arg;
            s[2] = par;
            for (unsigned k = 0; k < 3; ++k)
            {
                const unsigned m = arg + k - 1;
                if (m >= pb->n_pts)
                {
                    continue;
                }
                if (!g->hold)
                {
                    s[3 + k] = plan_limit_value(&pb->smp[m], g->kind, g->joint, pb->lim.centre[g->joint]) < 0;
                    continue;
                }
                const unsigned j = g->joint, last = pb->n_pts - 1;
                const int fwd = fabs(pb->hold_a[j][m]) >= fabs(pb->hold_b[j][m]);
                s[3 + k] = (fwd ? pb->hold_a[j][m] : pb->hold_b[j][m]) < 0;
                s[6 + k] = fwd;
                unsigned kf = m, kb = m;
                while (kf < last && pb->tm[kf + 1] - pb->tm[m] <= T)
                {
                    ++kf;
                }
                while (kb > 0 && pb->tm[m] - pb->tm[kb - 1] <= T)
                {
                    --kb;
                }
                s[9 + k] = (int32_t)kf;
                s[12 + k] = (int32_t)kb;
            }
            /* the time form samples at gamma clamped to [0, gamma_f]: a kink where it leaves */
            s[15] = !pb->phase && (pb->xs[arg][0] < 0.0 || pb->xs[arg][0] > pb->gamma_f);
        }
    }
}

typedef struct
{
    unsigned checked, excluded, unresolved, failed;
    unsigned moved;   /* (constraint, coefficient) pairs whose piece a 10 % step changes */
    unsigned clamped; /* time form: grid points whose gamma is outside [0, gamma_f] at x */
    double worst;     /* largest |analytic - FD| as a fraction of its tolerance, judged ones */
    unsigned worst_c, worst_i;
} grad_stats_t;

/* f(x) for the objective (c = m_con) and every constraint, and the signature */
static void values(plan_t *pb, unsigned m_con, const double *x, double *f, int32_t *sig)
{
    const unsigned nx = pb->n_free + 1;
    plan_constraints(m_con, f, nx, x, NULL, pb);
    TEST_ASSERT_EQUAL_INT(SCARA_OK, pb->eval_status);
    signature(pb, m_con, sig);
    f[m_con] = plan_objective(nx, x, NULL, pb);
}

/* Compare every gradient component of the objective and the constraints at x with central
 * differences. */
static grad_stats_t check_point(plan_t *pb, const double *x_in, const char *what)
{
    const unsigned nx = pb->n_free + 1;
    /* the phase form's constraints have no z column (its runs hold z): coefficients only */
    const unsigned n_var = pb->phase ? pb->n_free : nx;
    const unsigned m_con = plan_select_blocks(pb, x_in);
    const unsigned nf = m_con + 1;
    double *x = malloc(sizeof(double) * nx), *g = calloc((size_t)nf * nx, sizeof(double));
    double *f0 = malloc(sizeof(double) * nf), *fp = malloc(sizeof(double) * nf * 4 * N_STEPS);
    double *ref = calloc(nf, sizeof(double));
    int32_t *s0 = malloc(sizeof(int32_t) * SIG_W * nf),
            *sp = malloc(sizeof(int32_t) * SIG_W * nf * 4 * N_STEPS);
    TEST_ASSERT_NOT_NULL(x);
    TEST_ASSERT_NOT_NULL(g);
    TEST_ASSERT_NOT_NULL(f0);
    TEST_ASSERT_NOT_NULL(fp);
    TEST_ASSERT_NOT_NULL(ref);
    TEST_ASSERT_NOT_NULL(s0);
    TEST_ASSERT_NOT_NULL(sp);
    memcpy(x, x_in, sizeof(double) * nx);
    pb->cache_valid = 0;
    plan_constraints(m_con, f0, nx, x, g, pb);
    TEST_ASSERT_EQUAL_INT(SCARA_OK, pb->eval_status);
    signature(pb, m_con, s0);
    f0[m_con] = plan_objective(nx, x, &g[(size_t)m_con * nx], pb);
    /* the size of what f's rounding is relative to: 1 (f = ratio - 1); for a held rate, the
     * windows' integrals are differences of prefix sums of U over the whole motion (plan_problem.c
     * window_all), in units of the bound: int |U| dt / T / L / bound */
    double *fmag = malloc(sizeof(double) * nf);
    TEST_ASSERT_NOT_NULL(fmag);
    for (unsigned c = 0; c < nf; ++c)
    {
        fmag[c] = fmax(fabs(f0[c]), 1.0);
        const plan_group_t *gr = &pb->groups[s0[(size_t)c * SIG_W]];
        if (c < (pb->phase ? pb->n_sel_blk : pb->n_sel) && gr->hold)
        {
            double pre = 0.0;
            for (unsigned m = 0; m + 1 < pb->n_pts; ++m)
            {
                pre += 0.5 * pb->seg[m] * (fabs(pb->smp[m].u[gr->joint]) + fabs(pb->smp[m + 1].u[gr->joint]));
            }
            fmag[c] += pre / pb->opts->table_dt * pb->hold_il[gr->joint] /
                       plan_point_bound(pb, gr, (unsigned)s0[(size_t)c * SIG_W + 1]);
        }
    }
    double xmax = 0.0;
    for (unsigned i = 0; i < nx; ++i)
    {
        xmax = fmax(xmax, fabs(x[i]));
    }
    for (unsigned c = 0; c < nf; ++c)
    {
        for (unsigned i = 0; i < n_var; ++i)
        {
            const double xs = fabs(x[i]) > 0.0 ? fabs(x[i]) : xmax;
            ref[c] = fmax(ref[c], fabs(g[(size_t)c * nx + i]) * xs);
        }
    }
    grad_stats_t st = {0, 0, 0, 0, 0, 0, 0.0, 0, 0};
    for (unsigned m = 0; !pb->phase && m < pb->n_pts; ++m)
    {
        st.clamped += pb->xs[m][0] < 0.0 || pb->xs[m][0] > pb->gamma_f;
    }
    for (unsigned i = 0; i < n_var; ++i)
    {
        const double xs = fabs(x[i]) > 0.0 ? fabs(x[i]) : xmax;
        /* f at x +- h for every step h of g_steps and its half */
        for (unsigned k = 0; k < 2 * N_STEPS; ++k)
        {
            /* steps: g_steps[k / 2] for even k, its half for odd k; each at + and - */
            const double h = g_steps[k / 2] * (k % 2 ? 0.5 : 1.0) * xs;
            for (int sgn = 0; sgn < 2; ++sgn)
            {
                memcpy(x, x_in, sizeof(double) * nx);
                x[i] += sgn ? -h : h;
                values(pb, m_con, x, &fp[(size_t)(k * 2 + (unsigned)sgn) * nf],
                       &sp[(size_t)(k * 2 + (unsigned)sgn) * nf * SIG_W]);
            }
        }
        memcpy(x, x_in, sizeof(double) * nx);
        for (unsigned c = 0; c < nf; ++c)
        {
            /* a max whose piece changes within the largest step is not differentiable there */
            int same = 1;
            for (unsigned k = 0; k < 4 * N_STEPS && same; ++k)
            {
                same = memcmp(&s0[(size_t)c * SIG_W], &sp[((size_t)k * nf + c) * SIG_W],
                              sizeof(int32_t) * SIG_W) == 0;
            }
            const double ga = g[(size_t)c * nx + i];
            if (!same)
            {
                if (getenv("PLAN_GRAD_VERBOSE") != NULL && i == 0)
                {
                    printf("%s c %u excluded\n", what, c);
                }
                st.excluded++;
                continue;
            }
            int judged = 0;
            for (unsigned k = 0; k < N_STEPS && !judged; ++k)
            {
                const double h = g_steps[k] * xs;
                const double d1 =
                    (fp[(size_t)(4 * k) * nf + c] - fp[(size_t)(4 * k + 1) * nf + c]) / (2.0 * h);
                const double d2 = (fp[(size_t)(4 * k + 2) * nf + c] - fp[(size_t)(4 * k + 3) * nf + c]) / h;
                /* the rounding of f (a ratio minus 1: its last bits) over the half step, per unit
                 * relative change of x_i */
                const double round = GRAD_ROUND * DBL_EPSILON * fmag[c] / (0.5 * g_steps[k]);
                const double trunc = fabs(d1 - d2) / 3.0 * xs, tol = GRAD_TOL * ref[c] + round;
                if (trunc > 0.25 * tol && k + 1 < N_STEPS)
                {
                    continue;
                }
                judged = 1;
                if (trunc > 0.25 * tol)
                {
                    if (getenv("PLAN_GRAD_VERBOSE") != NULL)
                    {
                        const int32_t *q = &s0[(size_t)c * SIG_W];
                        printf("%s c %u/%u i %u unresolved: analytic %.10g fd %.10g (h) %.10g (h/2), "
                               "truncation %.3g of the tolerance, g %d kind %d arg %d\n",
                               what, c, m_con, i, ga, d1, d2, trunc / tol, q[0], pb->groups[q[0]].kind, q[1]);
                    }
                    st.unresolved++;
                    break;
                }
                st.checked++;
                const double e = fabs(ga - d2) * xs / tol;
                if (e > st.worst)
                {
                    st.worst = e;
                    st.worst_c = c;
                    st.worst_i = i;
                }
                if (fabs(ga - d2) * xs > tol)
                {
                    st.failed++;
                    if (getenv("PLAN_GRAD_VERBOSE") != NULL)
                    {
                        const int32_t *q = &s0[(size_t)c * SIG_W];
                        printf("%s c %u/%u i %u: analytic %.10g fd %.10g, %.3g of the tolerance (trunc %.3g) "
                               "g %d "
                               "kind %d hold %d arg %d par %d fwd %d%d%d\n",
                               what, c, m_con, i, ga, d2, e, trunc / tol, q[0], pb->groups[q[0]].kind,
                               pb->groups[q[0]].hold, q[1], q[2], q[6], q[7], q[8]);
                    }
                }
            }
        }
    }
    /* the detector itself: with 10 % steps some block's largest point or group does move */
    for (unsigned i = 0; i < n_var; ++i)
    {
        memcpy(x, x_in, sizeof(double) * nx);
        x[i] *= 1.1;
        values(pb, m_con, x, fp, sp);
        for (unsigned c = 0; c < m_con; ++c)
        {
            st.moved += memcmp(&s0[(size_t)c * SIG_W], &sp[(size_t)c * SIG_W], sizeof(int32_t) * SIG_W) != 0;
        }
    }
    printf(
        "%s: %u constraints + objective, %u variables: %u components checked, %u excluded (the max's "
        "piece changes), %u unresolved; worst %.3g of the tolerance (function %u, variable %u); %u over it; "
        "%u pieces moved by 10 %% steps; %u points with gamma outside [0, gamma_f]\n",
        what, m_con, n_var, st.checked, st.excluded, st.unresolved, st.worst, st.worst_c, st.worst_i,
        st.failed, st.moved, st.clamped);
    free(x);
    free(g);
    free(f0);
    free(fp);
    free(ref);
    free(fmag);
    free(s0);
    free(sp);
    return st;
}

/* x perturbed deterministically: each coefficient by up to +-10 %, tf 3 % shorter (an iterate
 * that runs over some limits, as SLSQP's do) */
static void perturb(const plan_t *pb, const double *x, double *y)
{
    for (unsigned i = 0; i < pb->n_free; ++i)
    {
        y[i] = x[i] * (1.0 + 0.1 * sin(1.7 * (double)i + 0.3));
    }
    y[pb->n_free] = x[pb->n_free] * 0.97;
}

/* Every point of one task for method; returns how many grid points had gamma outside
 * [0, gamma_f], summed over the points checked (time form). */
static unsigned check_task(const char *name, scara_method_t method)
{
    double x0[SCARA_PLAN_MAX_COEF + 1], x1[SCARA_PLAN_MAX_COEF + 1], y[SCARA_PLAN_MAX_COEF + 1];
    const int have1 = setup(name, method, x0, x1);
    char what[128];
    grad_stats_t st[3];
    unsigned n = 0;
    snprintf(what, sizeof what, "%s %s smoothstep start", name,
             method == SCARA_METHOD_THESIS ? "thesis" : "auto");
    st[n++] = check_point(&g_pb, x0, what);
    const double *base = have1 ? x1 : x0;
    if (have1)
    {
        snprintf(what, sizeof what, "%s phase-plane start", name);
        st[n++] = check_point(&g_pb, x1, what);
    }
    perturb(&g_pb, base, y);
    snprintf(what, sizeof what, "%s %s perturbed", name, method == SCARA_METHOD_THESIS ? "thesis" : "auto");
    st[n++] = check_point(&g_pb, y, what);
    plan_free(&g_pb);
    unsigned clamped = 0;
    for (unsigned k = 0; k < n; ++k)
    {
        clamped += st[k].clamped;
        TEST_ASSERT_EQUAL_UINT_MESSAGE(0, st[k].failed, "gradient components off their finite differences");
        TEST_ASSERT_EQUAL_UINT_MESSAGE(0, st[k].unresolved, "finite differences not resolved");
        TEST_ASSERT_TRUE_MESSAGE(st[k].checked > 0, "nothing checked");
        TEST_ASSERT_TRUE_MESSAGE(st[k].moved > 0, "the piece detector never sees a change");
    }
    return clamped;
}

static void test_plan_grad_ShouldMatchCentralDifferences_OnArc(void)
{
    check_task("arc", SCARA_METHOD_AUTO);
}
static void test_plan_grad_ShouldMatchCentralDifferences_OnLine(void)
{
    check_task("line", SCARA_METHOD_AUTO);
}
static void test_plan_grad_ShouldMatchCentralDifferences_OnThesisSpiral(void)
{
    check_task("thesis_spiral", SCARA_METHOD_AUTO);
}
static void test_plan_grad_ShouldMatchCentralDifferences_OnThesisSpiralTorque(void)
{
    check_task("thesis_spiral_torque", SCARA_METHOD_AUTO);
}
static void test_plan_grad_ShouldMatchCentralDifferences_OnThesisRrp(void)
{
    check_task("thesis_rrp", SCARA_METHOD_AUTO);
}

/* The thesis method (time form): the same check on the task's grid. On thesis_spiral the
 * perturbed point overshoots gamma_f before the end (its free Bernstein coefficients +3 % and
 * +9 %, the second then above 1): the clamped samples' gradients are checked there. */
static void test_plan_grad_ThesisMethod_ShouldMatchCentralDifferences_OnThesisSpiral(void)
{
    TEST_ASSERT_TRUE_MESSAGE(check_task("thesis_spiral", SCARA_METHOD_THESIS) > 0,
                             "the perturbed point no longer leaves [0, gamma_f]: the clamp is not covered");
}
static void test_plan_grad_ThesisMethod_ShouldMatchCentralDifferences_OnThesisSpiralTorque(void)
{
    (void)check_task("thesis_spiral_torque", SCARA_METHOD_THESIS);
}
static void test_plan_grad_ThesisMethod_ShouldMatchCentralDifferences_OnThesisRrp(void)
{
    (void)check_task("thesis_rrp", SCARA_METHOD_THESIS);
}
static void test_plan_grad_ThesisMethod_ShouldMatchCentralDifferences_OnArc(void)
{
    (void)check_task("arc", SCARA_METHOD_THESIS);
}
static void test_plan_grad_ThesisMethod_ShouldMatchCentralDifferences_OnLine(void)
{
    (void)check_task("line", SCARA_METHOD_THESIS);
}
/* the corpus's thesis-method tasks: degree 12 with powers 4...12 (5 free coefficients), and
 * degree 20 on a grid of 10 intervals (12 free coefficients, 11 points) */
static void test_plan_grad_ThesisMethod_ShouldMatchCentralDifferences_OnIntegralFloats(void)
{
    (void)check_task("tests/data/tasks/good/integral_floats.json", SCARA_METHOD_THESIS);
}
static void test_plan_grad_ThesisMethod_ShouldMatchCentralDifferences_OnPlannerBounds(void)
{
    (void)check_task("tests/data/tasks/good/planner_bounds.json", SCARA_METHOD_THESIS);
}

/* The per-point worst ratio of x from a fresh evaluation (plan_point_worst's r); returns the
 * violation of that evaluation (plan_grid_violation_fresh's). */
static double point_worst_ref(plan_t *pb, const double *x, double *r)
{
    const double v = plan_grid_violation_fresh(pb, x);
    for (unsigned m = 0; m < pb->n_pts; ++m)
    {
        r[m] = 0.0;
        for (unsigned gi = 0; gi < pb->n_groups; ++gi)
        {
            r[m] = fmax(r[m], ratio(pb, &pb->groups[gi], m));
        }
    }
    return v;
}

/* On the current grid, a sequence of points as the repair and refine_z visit them (z alone
 * changing, then a few coefficients at the same z, then z again, then x again), each reached
 * from the last either by plan_grid_violation or by plan_point_worst: the violation and the
 * per-point worst ratios are the bits of a fresh evaluation. */
static void check_violation_sequence(plan_t *pb, const double *x, const char *what)
{
    const unsigned nf = pb->n_free;
    double y[SCARA_PLAN_MAX_COEF + 1], *r = malloc(sizeof(double) * 2 * pb->n_pts), *alpha = r + pb->n_pts;
    double *rr = malloc(sizeof(double) * pb->n_pts);
    TEST_ASSERT_NOT_NULL(r);
    TEST_ASSERT_NOT_NULL(rr);
    memcpy(y, x, sizeof(double) * (nf + 1));
    for (unsigned step = 0; step < 10; ++step)
    {
        if (step == 1 || step == 2 || step == 7 || step == 8)
        {
            y[nf] *= step % 2 == 0 ? 0.985 : 1.01; /* z alone */
        }
        else if (step >= 3 && step <= 6)
        {
            for (unsigned i = nf / 3 + step; i < nf / 3 + step + 3 && i < nf; ++i)
            {
                y[i] *= 0.9; /* a few coefficients (a repair sweep) */
            }
        }
        else if (step == 9)
        {
            memcpy(y, x, sizeof(double) * (nf + 1));
        }
        char msg[160];
        snprintf(msg, sizeof msg, "%s: grid %u, step %u", what, pb->grid, step);
        double v;
        if (step % 2)
        {
            plan_point_worst(pb, y, r, alpha);
            v = plan_grid_violation(pb, y);
        }
        else
        {
            v = plan_grid_violation(pb, y);
            plan_point_worst(pb, y, r, alpha);
        }
        const double ref = point_worst_ref(pb, y, rr);
        TEST_ASSERT_TRUE_MESSAGE(memcmp(&v, &ref, sizeof v) == 0, msg);
        TEST_ASSERT_TRUE_MESSAGE(memcmp(r, rr, sizeof(double) * pb->n_pts) == 0, msg);
        /* and from the fresh evaluation */
        const double v2 = plan_grid_violation(pb, y);
        TEST_ASSERT_TRUE_MESSAGE(memcmp(&v2, &ref, sizeof v) == 0, msg);
    }
    free(r);
    free(rr);
}

static void check_violation_task(const char *name)
{
    double x0[SCARA_PLAN_MAX_COEF + 1], x1[SCARA_PLAN_MAX_COEF + 1];
    const int have1 = setup(name, SCARA_METHOD_AUTO, x0, x1);
    plan_t *pb = &g_pb;
    const double *x = have1 ? x1 : x0;
    const unsigned coarse = pb->grid, task = pb->pr->settings.grid;
    check_violation_sequence(pb, x, name);
    TEST_ASSERT_EQUAL_INT(SCARA_OK, plan_set_grid(pb, task)); /* the kept task grid */
    check_violation_sequence(pb, x, name);
    /* the kept points and basis are those a rebuild makes */
    const size_t nd = (size_t)pb->n_pts * PLAN_ORDERS * (pb->p + 1);
    double *xi = malloc(sizeof(double) * pb->n_pts), *ders = malloc(sizeof(double) * nd);
    TEST_ASSERT_NOT_NULL(xi);
    TEST_ASSERT_NOT_NULL(ders);
    memcpy(xi, pb->xi, sizeof(double) * pb->n_pts);
    memcpy(ders, pb->ders, sizeof(double) * nd);
    TEST_ASSERT_EQUAL_INT(SCARA_OK, plan_set_grid(pb, coarse));
    pb->knot_gen++; /* the same knots under a new generation: built again */
    TEST_ASSERT_EQUAL_INT(SCARA_OK, plan_set_grid(pb, task));
    TEST_ASSERT_EQUAL_MEMORY(xi, pb->xi, sizeof(double) * pb->n_pts);
    TEST_ASSERT_EQUAL_MEMORY(ders, pb->ders, sizeof(double) * nd);
    free(xi);
    free(ders);
    plan_free(pb);
}

static void test_plan_grid_violation_ShouldBeTheBitsOfAFreshEvaluation_OnArc(void)
{
    check_violation_task("arc");
}
static void test_plan_grid_violation_ShouldBeTheBitsOfAFreshEvaluation_OnThesisSpiral(void)
{
    check_violation_task("thesis_spiral");
}
static void test_plan_grid_violation_ShouldBeTheBitsOfAFreshEvaluation_OnThesisRrp(void)
{
    check_violation_task("thesis_rrp");
}

/* The sums the phase form's plan_chain reads from the evaluation (chain_dk, once per point,
 * in a loop without branches) give the bits of its own sums, at every point of the coarse
 * grid, for partials of every sign and size; and the tf plan_constraints reports (taken from
 * the evaluation's w) is plan_motion_time's to the bit. */
static double g_progress_tf;
static void record_progress(void *ctx, const scara_plan_progress_t *p)
{
    (void)ctx;
    g_progress_tf = p->tf;
}

static void check_chain_task(const char *name)
{
    double x0[SCARA_PLAN_MAX_COEF + 1], x1[SCARA_PLAN_MAX_COEF + 1];
    const int have1 = setup(name, SCARA_METHOD_AUTO, x0, x1);
    plan_t *pb = &g_pb;
    const double *x = have1 ? x1 : x0;
    const unsigned n = pb->n_free + 1, m_con = pb->n_pairs + pb->n_rms;
    double *res = malloc(sizeof(double) * m_con), *grad = malloc(sizeof(double) * m_con * n);
    TEST_ASSERT_NOT_NULL(res);
    TEST_ASSERT_NOT_NULL(grad);
    g_task.problem.settings.progress = record_progress;
    pb->select_all = 1;
    g_progress_tf = NAN;
    plan_constraints(m_con, res, n, x, grad, pb);
    pb->select_all = 0;
    g_task.problem.settings.progress = NULL;
    const double tf = plan_motion_time(pb, x) * pb->t_scale;
    TEST_ASSERT_TRUE_MESSAGE(memcmp(&tf, &g_progress_tf, sizeof tf) == 0, name);
    {
        /* the objective (its w from the evaluation it makes) is plan_motion_time's value, with or
         * without partials, from a fresh point and from the cached one */
        double go[SCARA_PLAN_MAX_COEF + 1];
        const double t0 = plan_motion_time(pb, x);
        pb->cache_valid = 0;
        const double f1 = plan_objective(n, x, NULL, pb), f2 = plan_objective(n, x, go, pb);
        TEST_ASSERT_TRUE_MESSAGE(memcmp(&t0, &f1, sizeof t0) == 0 && memcmp(&t0, &f2, sizeof t0) == 0, name);
        pb->select_all = 1; /* as before, for what follows */
        plan_constraints(m_con, res, n, x, grad, pb);
        pb->select_all = 0;
    }
    TEST_ASSERT_EQUAL_INT(2, pb->cache_valid);
    TEST_ASSERT_NOT_NULL(pb->dk);
    {
        /* the whole NLP's gradient without the evaluation's sums (dk dropped: the cached
         * evaluation is reused, and every chain sums for itself) is the same bits */
        double *res2 = malloc(sizeof(double) * m_con), *grad2 = malloc(sizeof(double) * m_con * n);
        TEST_ASSERT_NOT_NULL(res2);
        TEST_ASSERT_NOT_NULL(grad2);
        double *keep = pb->dk;
        pb->dk = NULL;
        pb->select_all = 1;
        plan_constraints(m_con, res2, n, x, grad2, pb);
        pb->select_all = 0;
        TEST_ASSERT_NULL_MESSAGE(pb->dk, "the evaluation was made again");
        pb->dk = keep;
        TEST_ASSERT_EQUAL_MEMORY_MESSAGE(res, res2, sizeof(double) * m_con, name);
        TEST_ASSERT_EQUAL_MEMORY_MESSAGE(grad, grad2, sizeof(double) * m_con * n, name);
        free(res2);
        free(grad2);
    }
    uint64_t s = 12345;
    double a[SCARA_PLAN_MAX_COEF + 1], b[SCARA_PLAN_MAX_COEF + 1];
    const double t = x[pb->n_free] * pb->t_scale;
    for (unsigned m = 0; m < pb->n_pts; ++m)
    {
        scara_real_t g[4];
        for (unsigned k = 0; k < 4; ++k)
        {
            s = s * 6364136223846793005ull + 1442695040888963407ull;
            g[k] = (double)(int64_t)(s >> 11) * 0x1p-40 * (k == 3 ? 1e-3 : 1.0);
        }
        memset(a, 0, sizeof a);
        memset(b, 0, sizeof b);
        plan_chain(pb, m, t, g, 0.37, a); /* from the evaluation's sums */
        pb->cache_valid = 1;              /* ... and plan_chain's own */
        plan_chain(pb, m, t, g, 0.37, b);
        pb->cache_valid = 2;
        char msg[96];
        snprintf(msg, sizeof msg, "%s: point %u", name, m);
        TEST_ASSERT_EQUAL_MEMORY_MESSAGE(b, a, sizeof a, msg);
    }
    free(res);
    free(grad);
    plan_free(pb);
}

static void test_plan_chain_ShouldGiveTheBitsOfItsOwnSums_OnThesisSpiral(void)
{
    check_chain_task("thesis_spiral");
}
static void test_plan_chain_ShouldGiveTheBitsOfItsOwnSums_OnThesisRrp(void)
{
    check_chain_task("thesis_rrp");
}

/* plan_basis_ders3 gives the first three orders of plan_basis_ders bit for bit and leaves the
 * fourth alone, and the zeroth order is plan_basis_vals' (the same recurrence), for the auto
 * degree and another, on graded knots at random points. */
static void test_plan_basis_ders3_ShouldGiveTheBitsOfTheFullBasis(void)
{
    uint64_t s = 777;
    for (unsigned p = 3; p <= PLAN_AUTO_DEGREE; p += PLAN_AUTO_DEGREE - 3)
    {
        const unsigned n_coef = 40;
        double knots[SCARA_PLAN_MAX_KNOTS];
        for (unsigned i = 0; i <= p; ++i)
        {
            knots[i] = 0.0;
            knots[n_coef + i] = 1.0;
        }
        for (unsigned i = p + 1; i < n_coef; ++i)
        {
            const double u = (double)(i - p) / (double)(n_coef - p);
            knots[i] = u * u * (3.0 - 2.0 * u); /* graded towards both ends */
        }
        for (unsigned k = 0; k < 2000; ++k)
        {
            s = s * 6364136223846793005ull + 1442695040888963407ull;
            const double xi = (double)(s >> 11) * 0x1p-53;
            const unsigned span = plan_find_span(n_coef, p, knots, xi);
            double full[PLAN_ORDERS][PLAN_MAX_P + 1], part[PLAN_ORDERS][PLAN_MAX_P + 1], vals[PLAN_MAX_P + 1];
            memset(part, 0, sizeof part);
            part[3][0] = 42.0;
            plan_basis_ders(span, p, knots, xi, full);
            plan_basis_ders3(span, p, knots, xi, part);
            plan_basis_vals(span, p, knots, xi, vals);
            for (unsigned o = 0; o < 3; ++o)
            {
                TEST_ASSERT_EQUAL_MEMORY(full[o], part[o], sizeof(double) * (p + 1));
            }
            TEST_ASSERT_EQUAL_MEMORY(full[0], vals, sizeof(double) * (p + 1));
            TEST_ASSERT_EQUAL_DOUBLE(42.0, part[3][0]);
        }
    }
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_plan_grad_ShouldMatchCentralDifferences_OnArc);
    RUN_TEST(test_plan_grad_ShouldMatchCentralDifferences_OnLine);
    RUN_TEST(test_plan_grad_ShouldMatchCentralDifferences_OnThesisSpiral);
    RUN_TEST(test_plan_grad_ShouldMatchCentralDifferences_OnThesisSpiralTorque);
    RUN_TEST(test_plan_grad_ShouldMatchCentralDifferences_OnThesisRrp);
    RUN_TEST(test_plan_grad_ThesisMethod_ShouldMatchCentralDifferences_OnThesisSpiral);
    RUN_TEST(test_plan_grad_ThesisMethod_ShouldMatchCentralDifferences_OnThesisSpiralTorque);
    RUN_TEST(test_plan_grad_ThesisMethod_ShouldMatchCentralDifferences_OnThesisRrp);
    RUN_TEST(test_plan_grad_ThesisMethod_ShouldMatchCentralDifferences_OnArc);
    RUN_TEST(test_plan_grad_ThesisMethod_ShouldMatchCentralDifferences_OnLine);
    RUN_TEST(test_plan_grad_ThesisMethod_ShouldMatchCentralDifferences_OnIntegralFloats);
    RUN_TEST(test_plan_grad_ThesisMethod_ShouldMatchCentralDifferences_OnPlannerBounds);
    RUN_TEST(test_plan_grid_violation_ShouldBeTheBitsOfAFreshEvaluation_OnArc);
    RUN_TEST(test_plan_grid_violation_ShouldBeTheBitsOfAFreshEvaluation_OnThesisSpiral);
    RUN_TEST(test_plan_grid_violation_ShouldBeTheBitsOfAFreshEvaluation_OnThesisRrp);
    RUN_TEST(test_plan_chain_ShouldGiveTheBitsOfItsOwnSums_OnThesisSpiral);
    RUN_TEST(test_plan_chain_ShouldGiveTheBitsOfItsOwnSums_OnThesisRrp);
    RUN_TEST(test_plan_basis_ders3_ShouldGiveTheBitsOfTheFullBasis);
    return UNITY_END();
}
