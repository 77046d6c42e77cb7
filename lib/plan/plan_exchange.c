/* plan_exchange.c: the auto method's nonlinear program, solved on the task's grid by exchange.
 *
 * SLSQP's cost per iteration grows with (coefficients)^2 x (constraints), and a constraint
 * "the largest value of a block of points" is not smooth (its argmax jumps), which makes SQP
 * creep. So each SLSQP run sees the limits at a set of grid points only: at the start of a
 * solve the point of largest value of every block (per limit and joint) that comes within
 * PLAN_SET_START of its bound; after a run, the points where the whole grid then reaches
 * PLAN_SET_ADD of its bound are added, and SLSQP runs again from its last point, until the
 * stretch in time that makes the whole grid hold is below PLAN_SET_DONE (the semi-infinite
 * programming "exchange" scheme). Constraints at fixed points are smooth in the coefficients,
 * and SLSQP sees only those that can bind. The objective and the RMS currents are integrals
 * and use every PLAN_SUB_STRIDE-th point of the grid.
 *
 * The decision vector is v's coefficients (the phase form, plan_problem.c) with z held during
 * a run; the objective is scaled to PLAN_F_SCALE at the run's start, because SLSQP starts its
 * quasi-Newton matrix at the identity and a tf of a few seconds with gradients of 1/K would
 * otherwise take steps K times too small. */
#include "plan_internal.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define PLAN_SET_START 0.9  /* first run: blocks within 10 % of their bound */
#define PLAN_SET_ADD 0.999  /* later runs add the points that reach 99.9 % of it */
#define PLAN_SET_DONE 1e-4  /* stop when the needed stretch is below this */
#define PLAN_SET_PASSES 8u
#define PLAN_F_SCALE 100.0
#define PLAN_SUB_STRIDE 8u
#define PLAN_CAND_VIOL 1e-4 /* an iterate this close to the set's limits may become the result */ /* objective and RMS: every 8th grid point (~600 on the task grid) */

scara_status_t plan_set_alloc(plan_t *pb)
{
    free(pb->set_g);
    free(pb->set_m);
    free(pb->set_mark);
    free(pb->need);
    free(pb->need_mark);
    pb->set_cap = pb->n_groups * pb->n_pts;
    pb->set_g = malloc(sizeof(unsigned) * (pb->set_cap + 1));
    pb->set_m = malloc(sizeof(unsigned) * (pb->set_cap + 1));
    pb->set_mark = calloc((size_t)pb->n_groups * pb->n_pts + 1, 1);
    pb->need = malloc(sizeof(unsigned) * (pb->n_pts + 1));
    pb->need_mark = calloc(pb->n_pts + 1, 1);
    pb->n_set = 0;
    if (pb->set_g == NULL || pb->set_m == NULL || pb->set_mark == NULL || pb->need == NULL || pb->need_mark == NULL)
    {
        return SCARA_E_INTERNAL;
    }
    /* the sub-sample of the integrals: always evaluated */
    pb->n_need = 0;
    for (unsigned m = 0; m < pb->n_pts; m += PLAN_SUB_STRIDE)
    {
        pb->need_mark[m] = 2;
        pb->need[pb->n_need++] = m;
    }
    if (pb->need[pb->n_need - 1] != pb->n_pts - 1)
    {
        pb->need_mark[pb->n_pts - 1] = 2;
        pb->need[pb->n_need++] = pb->n_pts - 1;
    }
    pb->n_sub = pb->n_need;
    return SCARA_OK;
}

void plan_set_free(plan_t *pb)
{
    free(pb->set_g);
    free(pb->set_m);
    free(pb->set_mark);
    free(pb->need);
    free(pb->need_mark);
    pb->set_g = pb->set_m = pb->need = NULL;
    pb->set_mark = pb->need_mark = NULL;
}

/* Empty the point set (the sub-sample stays). */
static void set_clear(plan_t *pb)
{
    for (unsigned k = 0; k < pb->n_set; ++k)
    {
        pb->set_mark[(size_t)pb->set_g[k] * pb->n_pts + pb->set_m[k]] = 0;
    }
    for (unsigned k = pb->n_sub; k < pb->n_need; ++k)
    {
        pb->need_mark[pb->need[k]] = 0;
    }
    pb->n_set = 0;
    pb->n_need = pb->n_sub;
}

static void set_add(plan_t *pb, unsigned g, unsigned m)
{
    unsigned char *mark = &pb->set_mark[(size_t)g * pb->n_pts + m];
    if (*mark || pb->n_set >= pb->set_cap)
    {
        return;
    }
    *mark = 1;
    pb->set_g[pb->n_set] = g;
    pb->set_m[pb->n_set++] = m;
    if (!pb->need_mark[m])
    {
        pb->need_mark[m] = 1;
        pb->need[pb->n_need++] = m;
    }
}

/* Evaluate the whole grid at x (values) and add, per block and limit, the point of largest
 * value if it reaches fraction of its bound. Returns the number of points added. */
static unsigned set_grow(plan_t *pb, const double *x, double fraction)
{
    (void)plan_grid_violation(pb, x); /* evaluates every point into pb->smp */
    const unsigned before = pb->n_set;
    for (unsigned g = 0; g < pb->n_groups; ++g)
    {
        const plan_group_t *gr = &pb->groups[g];
        for (unsigned b = 0; b < pb->n_blocks; ++b)
        {
            const unsigned m0 = b * pb->block, m1 = m0 + pb->block < pb->n_pts ? m0 + pb->block : pb->n_pts;
            unsigned arg = m0;
            double best = -INFINITY;
            for (unsigned m = m0; m < m1; ++m)
            {
                const double v = fabs(plan_limit_value(&pb->smp[m], gr->kind, gr->joint, pb->lim.centre[gr->joint])) /
                                 plan_point_bound(pb, gr->kind, gr->joint, m);
                if (v > best)
                {
                    best = v;
                    arg = m;
                }
            }
            if (best >= fraction)
            {
                set_add(pb, g, arg);
            }
        }
    }
    return pb->n_set - before;
}

/* Motion and samples at the needed points for coefficients c (n_free) and the run's z. */
static void eval_needed(plan_t *pb, const double *c, int want_grad)
{
    const unsigned n = pb->n_free;
    if (pb->cache_valid >= (want_grad ? 2 : 1) && pb->x_cached[n] == pb->z_fixed &&
        memcmp(pb->x_cached, c, sizeof(double) * n) == 0)
    {
        return;
    }
    plan_set_coef(pb, c);
    const double tf = pb->z_fixed * pb->t_scale;
    for (unsigned k = 0; k < pb->n_need; ++k)
    {
        const unsigned m = pb->need[k];
        plan_point_x(pb, m, tf, pb->xs[m]);
        scara_proj_eval(&pb->pm, &pb->proj[m], pb->xs[m][1], pb->xs[m][2], pb->xs[m][3], &pb->smp[m],
                        want_grad ? &pb->grad[m] : NULL);
    }
    memcpy(pb->x_cached, c, sizeof(double) * n);
    pb->x_cached[n] = pb->z_fixed;
    pb->cache_valid = want_grad ? 2 : 1;
}

/* Trapezoid weight of sub-sample point k (the sub-sample covers [0, 1]). */
static double sub_weight(const plan_t *pb, unsigned k)
{
    const double a = k > 0 ? (double)pb->need[k] - (double)pb->need[k - 1] : 0.0;
    const double b = k + 1 < pb->n_sub ? (double)pb->need[k + 1] - (double)pb->need[k] : 0.0;
    return 0.5 * (a + b) / (double)pb->grid;
}

/* tf / (z t_scale) = integral of dxi / w over the sub-sample, and its gradient (added). */
static double sub_time(const plan_t *pb, double *grad)
{
    double b = 0.0;
    for (unsigned k = 0; k < pb->n_sub; ++k)
    {
        const unsigned m = pb->need[k];
        const double wt = sub_weight(pb, k);
        double w[3];
        plan_phase_w(pb, m, w, NULL);
        b += wt / w[0];
        if (grad != NULL)
        {
            const double *d = &pb->ders[(size_t)m * PLAN_ORDERS * (pb->p + 1)];
            const unsigned first = pb->span[m] - pb->p;
            for (unsigned j = 0; j <= pb->p; ++j)
            {
                grad[first + j] -= 0.5 * wt * d[j] / (w[0] * w[0] * w[0]);
            }
        }
    }
    return b;
}

static double exchange_objective(unsigned n, const double *c, double *grad, void *data)
{
    plan_t *pb = data;
    pb->evals++;
    plan_set_coef(pb, c);
    if (grad != NULL)
    {
        memset(grad, 0, sizeof(double) * n);
    }
    const double k = pb->z_fixed * pb->t_scale * pb->f_scale;
    const double b = sub_time(pb, grad);
    for (unsigned i = 0; grad != NULL && i < n; ++i)
    {
        grad[i] *= k;
    }
    return k * b;
}

static void exchange_constraints(unsigned m_con, double *result, unsigned n, const double *c, double *grad, void *data)
{
    plan_t *pb = data;
    eval_needed(pb, c, grad != NULL);
    const double tf = pb->z_fixed * pb->t_scale;
    if (grad != NULL)
    {
        memset(grad, 0, sizeof(double) * m_con * n);
    }
    double worst = -INFINITY;
    unsigned row = 0;
    for (unsigned k = 0; k < pb->n_set; ++k, ++row)
    {
        const plan_group_t *g = &pb->groups[pb->set_g[k]];
        const unsigned m = pb->set_m[k];
        const double inv = 1.0 / plan_point_bound(pb, g->kind, g->joint, m);
        const double v = plan_limit_value(&pb->smp[m], g->kind, g->joint, pb->lim.centre[g->joint]);
        result[row] = fabs(v) * inv - 1.0;
        worst = fmax(worst, result[row]);
        if (grad != NULL)
        {
            plan_chain(pb, m, tf, plan_limit_grad(&pb->grad[m], g->kind, g->joint), (v < 0 ? -1.0 : 1.0) * inv,
                       &grad[(size_t)row * n]);
        }
    }
    for (unsigned r = 0; r < pb->n_rms; ++r, ++row)
    {
        /* mean of I^2 over time: A / B, A = int I^2 / w dxi, B = int 1 / w dxi */
        const unsigned j = pb->rms_joint[r];
        const double b = plan_bound(pb, SCARA_LIM_I_RMS, j), inv = 1.0 / (b * b);
        double acc = 0.0, bsum = 0.0;
        for (unsigned k = 0; k < pb->n_sub; ++k)
        {
            const unsigned m = pb->need[k];
            const double i = pb->smp[m].i[j], wt = sub_weight(pb, k);
            double w[3];
            plan_phase_w(pb, m, w, NULL);
            acc += wt * i * i / w[0];
            bsum += wt / w[0];
        }
        result[row] = acc / bsum * inv - 1.0;
        worst = fmax(worst, result[row]);
        if (grad == NULL)
        {
            continue;
        }
        double *gr = &grad[(size_t)row * n];
        for (unsigned k = 0; k < pb->n_sub; ++k)
        {
            const unsigned m = pb->need[k];
            const double i = pb->smp[m].i[j], wt = sub_weight(pb, k);
            double w[3];
            plan_phase_w(pb, m, w, NULL);
            plan_chain(pb, m, tf, pb->grad[m].i[j], 2.0 * wt * i / w[0] / bsum * inv, gr);
            /* through 1/w in A and B: d(A/B) = (dA - (A/B) dB) / B, dw/dc = N / (2 w) */
            const double *d = &pb->ders[(size_t)m * PLAN_ORDERS * (pb->p + 1)];
            const unsigned first = pb->span[m] - pb->p;
            const double coeff = -wt / (2.0 * w[0] * w[0] * w[0]) * (i * i - acc / bsum) / bsum * inv;
            for (unsigned jj = 0; jj <= pb->p; ++jj)
            {
                gr[first + jj] += coeff * d[jj];
            }
        }
    }
    (void)m_con;
    plan_set_coef(pb, c);
    const double t = pb->z_fixed * pb->t_scale * sub_time(pb, NULL);
    if (worst <= PLAN_CAND_VIOL && t < pb->cand_score)
    {
        /* NLopt keeps only points that meet every constraint to its tolerance: keep the fastest
         * iterate that nearly does (the stretch then makes it exact) */
        pb->cand_score = t;
        memcpy(pb->cand, c, sizeof(double) * n);
        pb->cand[n] = pb->z_fixed;
    }
    if (getenv("PLAN_TRACE") != NULL)
    {
        fprintf(stderr, "trace %u %d %.6f %+.3e\n", pb->evals, grad != NULL, t, worst);
    }
    if (pb->opts->progress != NULL && grad != NULL)
    {
        scara_plan_progress_t pr = {pb->evals, pb->round, t, worst};
        pb->opts->progress(pb->opts->progress_ctx, &pr);
    }
}

/* One SLSQP run on the point set from x (coefficients, then z; overwritten with NLopt's
 * result). */
static scara_status_t exchange_run(plan_t *pb, double *x)
{
    const unsigned n = pb->n_free, m_con = pb->n_set + pb->n_rms;
    nlopt_opt opt = nlopt_create(NLOPT_LD_SLSQP, n);
    double *mem = malloc(sizeof(double) * (2 * n + m_con + 1));
    scara_status_t st = SCARA_OK;
    if (opt == NULL || mem == NULL)
    {
        st = SCARA_E_INTERNAL;
        goto done;
    }
    double *lb = mem, *ub = mem + n, *tol = mem + 2 * n;
    for (unsigned i = 0; i < n; ++i)
    {
        lb[i] = PLAN_V_MIN; /* v > 0 */
        ub[i] = 1e6;
    }
    for (unsigned k = 0; k < m_con; ++k)
    {
        tol[k] = 1e-8;
    }
    pb->z_fixed = x[n];
    plan_set_coef(pb, x);
    pb->f_scale = PLAN_F_SCALE / (pb->z_fixed * pb->t_scale * sub_time(pb, NULL));
    pb->cache_valid = 0;
    pb->cand_score = INFINITY;
    double f = 0.0;
    if (nlopt_set_lower_bounds(opt, lb) < 0 || nlopt_set_upper_bounds(opt, ub) < 0 ||
        nlopt_set_min_objective(opt, exchange_objective, pb) < 0 ||
        nlopt_add_inequality_mconstraint(opt, m_con, exchange_constraints, pb, tol) < 0 ||
        nlopt_set_xtol_rel(opt, 1e-5) < 0 || nlopt_set_ftol_rel(opt, 1e-6) < 0 ||
        nlopt_set_maxeval(opt, (int)pb->opts->max_eval) < 0)
    {
        st = SCARA_E_INTERNAL;
        goto done;
    }
    nlopt_result how = nlopt_optimize(opt, x, &f);
    plan_record_run(pb, (int)how, (unsigned)nlopt_get_numevals(opt), m_con, x);
    if (how < 0 && how != NLOPT_ROUNDOFF_LIMITED)
    {
        st = how == NLOPT_OUT_OF_MEMORY ? SCARA_E_INTERNAL : SCARA_OK; /* x is its best point so far */
    }
done:
    free(mem);
    if (opt != NULL)
    {
        nlopt_destroy(opt);
    }
    pb->cache_valid = 0;
    return st;
}

scara_status_t plan_exchange_round(plan_t *pb, double *x, double *best)
{
    const unsigned nx = pb->n_free + 1;
    set_clear(pb);
    (void)set_grow(pb, best, getenv("PLAN_SS") ? atof(getenv("PLAN_SS")) : PLAN_SET_START);
    memcpy(x, best, sizeof(double) * nx);
    for (unsigned pass = 0; pass < PLAN_SET_PASSES; ++pass)
    {
        scara_status_t st = exchange_run(pb, x);
        if (st != SCARA_OK)
        {
            plan_fail(pb->res, st, NAN, "planner: NLopt failed (%s)", "SLSQP");
            return st;
        }
        /* the run's best (nearly) feasible iterate, stretched until the whole grid holds */
        double y[SCARA_PLAN_MAX_COEF + 1];
        memcpy(y, isfinite(pb->cand_score) ? pb->cand : x, sizeof(double) * nx);
        memcpy(x, y, sizeof(double) * nx);
        const double z_opt = y[pb->n_free], zf = plan_feasible_z(pb, y, z_opt);
        if (getenv("PLAN_TRACE3"))
        {
            plan_debug_violations(pb, x);
        }
        if (getenv("PLAN_TRACE2"))
        {
            fprintf(stderr, "  pass %u: set %u, run %.5f, stretched %.5f (best %.5f)\n", pass, pb->n_set,
                    z_opt / zf * plan_motion_time(pb, y) * pb->t_scale, plan_motion_time(pb, y) * pb->t_scale,
                    plan_motion_time(pb, best) * pb->t_scale);
        }
        if (isfinite(zf) && plan_motion_time(pb, y) < plan_motion_time(pb, best))
        {
            memcpy(best, y, sizeof(double) * nx);
        }
        if (!(zf > z_opt * (1.0 + PLAN_SET_DONE)) || set_grow(pb, x, PLAN_SET_ADD) == 0)
        {
            break;
        }
    }
    return SCARA_OK;
}

void plan_cap_di(plan_t *pb, const double *x, const plan_hold_hits_t *hits, double dt)
{
    const double tol = pb->opts->tolerance;
    (void)plan_grid_violation(pb, x); /* dI at every grid point */
    /* time at every grid point: trapezoid on dt = dxi / w */
    double *t = malloc(sizeof(double) * pb->n_pts);
    if (t == NULL)
    {
        return;
    }
    plan_set_coef(pb, x);
    const double tscale = x[pb->n_free] * pb->t_scale;
    double w_prev = 0.0;
    for (unsigned m = 0; m < pb->n_pts; ++m)
    {
        double w[3];
        plan_phase_w(pb, m, w, NULL);
        t[m] = m == 0 ? 0.0 : t[m - 1] + 0.5 * (tscale / w[0] + tscale / w_prev) / pb->grid;
        w_prev = w[0];
    }
    for (unsigned h = 0; h < hits->n; ++h)
    {
        /* the held rate follows the smooth dI around the boundary (within a period or so): cap
         * dI there, flat, below its present peak by the excess and a quarter more */
        const unsigned j = hits->joint[h];
        if (pb->di_local[j] == NULL)
        {
            continue;
        }
        const double b = plan_bound(pb, SCARA_LIM_DI, j);
        double peak = 0.0;
        for (unsigned m = 0; m < pb->n_pts; ++m)
        {
            if (fabs(t[m] - hits->t[h]) <= 1.5 * dt)
            {
                peak = fmax(peak, fabs(pb->smp[m].di[j]) / b);
            }
        }
        const double cap = fmax(0.2, peak / (1.0 + 1.25 * hits->excess[h] + 0.5 * tol));
        for (unsigned m = 0; m < pb->n_pts; ++m)
        {
            if (fabs(t[m] - hits->t[h]) <= 1.5 * dt)
            {
                pb->di_local[j][m] = fmin(pb->di_local[j][m], cap);
            }
        }
    }
    free(t);
}
