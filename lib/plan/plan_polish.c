/* plan_polish.c: the end polish of the phase form. SLSQP's stopping test ends the solve rounds
 * while v's first and last coefficients are still near the start's shape (the optimum's v
 * rises steeply towards the ends, like xi^-2/3 .. xi^-6, where an error costs little per
 * coefficient, so the objective's relative change is below PLAN_FTOL long before they
 * converge). A short SLSQP run over those coefficients alone, the others held, with only the
 * blocks their support meets, moves them at the price of a few small QPs; the result is
 * repaired on the grid (plan_repair) and kept only if it is faster. It pays for itself only
 * where its first step predicts a gain (PLAN_POLISH_GAIN, PLAN_POLISH_RUNAWAY), and it is
 * short (PLAN_POLISH_EVALS): lib/plan/README.md, "Issue 9: the end polish (round 6)". */
#include "plan_internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

typedef struct
{
    plan_t *pb;
    unsigned n;                        /* polished coefficients */
    unsigned idx[SCARA_PLAN_MAX_COEF]; /* their indices in x (free coefficients) */
    double sig[SCARA_PLAN_MAX_COEF];   /* x[idx[k]] = (sig[k] y[k])^(1 / PLAN_POLISH_POWER) */
    double dxy[SCARA_PLAN_MAX_COEF];   /* d x[idx[k]] / d y[k] at the last point */
    /* the start in y and its coefficients: y0 maps back to c0 bit for bit (pow does not), so
     * that a candidate that did not move is recognised as the input and not repaired */
    double y0[SCARA_PLAN_MAX_COEF], c0[SCARA_PLAN_MAX_COEF];
    double *x;   /* the full point: the held coefficients and z */
    double *gx;  /* plan_objective's gradient, n_free + 1 */
    double *gc;  /* plan_constraints' gradients, m_con x (n_free + 1) */
    double *alt; /* the fastest iterate within PLAN_POLISH_EXCESS of the limits */
    double alt_t;
    double t0;       /* the input's motion time */
    unsigned n_eval; /* constraint evaluations so far */
    nlopt_opt opt;   /* the run, stopped by the gate after its first step */
    int gated;       /* the gate applies */
    double power;    /* SLSQP sees c^power / sig */
} polish_t;

static void polish_point(polish_t *ps, const double *y)
{
    for (unsigned k = 0; k < ps->n; ++k)
    {
        const double c = y[k] == ps->y0[k] ? ps->c0[k] : pow(fmax(ps->sig[k] * y[k], 0.0), 1.0 / ps->power);
        ps->x[ps->idx[k]] = c;
        ps->dxy[k] = ps->sig[k] / (ps->power * pow(c, ps->power - 1.0));
    }
}

static double polish_objective(unsigned n, const double *y, double *grad, void *data)
{
    polish_t *ps = data;
    plan_t *pb = ps->pb;
    polish_point(ps, y);
    const double f = plan_objective(pb->n_free + 1, ps->x, grad != NULL ? ps->gx : NULL, pb);
    for (unsigned k = 0; grad != NULL && k < n; ++k)
    {
        grad[k] = ps->gx[ps->idx[k]] * pb->f_scale * ps->dxy[k];
    }
    return f * pb->f_scale;
}

static void polish_constraints(unsigned m_con, double *result, unsigned n, const double *y, double *grad,
                               void *data)
{
    polish_t *ps = data;
    plan_t *pb = ps->pb;
    const unsigned nx = pb->n_free + 1;
    polish_point(ps, y);
    plan_constraints(m_con, result, nx, ps->x, grad != NULL ? ps->gc : NULL, pb);
    double worst = -INFINITY;
    for (unsigned c = 0; c < m_con; ++c)
    {
        worst = fmax(worst, result[c]);
    }
    /* the gate: SLSQP's first step (the second evaluation) is the linearised problem's
     * optimum; where it gains less than PLAN_POLISH_GAIN or runs more than PLAN_POLISH_RUNAWAY
     * over a limit, the short run does not get a faster plan out of the ends (measured over
     * the shipped and corpus tasks, README round 6): stop there */
    if (++ps->n_eval == 2 && ps->gated &&
        (plan_motion_time(pb, ps->x) > ps->t0 * (1.0 - PLAN_POLISH_GAIN) || worst > PLAN_POLISH_RUNAWAY))
    {
        nlopt_force_stop(ps->opt);
    }
    if (worst <= PLAN_POLISH_EXCESS && pb->eval_status == SCARA_OK)
    {
        const double t = plan_motion_time(pb, ps->x);
        if (t < ps->alt_t)
        {
            ps->alt_t = t;
            memcpy(ps->alt, ps->x, sizeof(double) * nx);
        }
    }
    for (unsigned c = 0; grad != NULL && c < m_con; ++c)
    {
        for (unsigned k = 0; k < n; ++k)
        {
            grad[(size_t)c * n + k] = ps->gc[(size_t)c * nx + ps->idx[k]] * ps->dxy[k];
        }
    }
}

/* 1 / sqrt of the (scaled) objective's second derivative by free coefficient i at x (t = z int
 * 1 / sqrt(v): d2t / dc_i^2 = 3/4 z int N_i^2 v^(-5/2)), from x's own coefficients. */
static double polish_scale(plan_t *pb, const double *x, unsigned i)
{
    const unsigned ci = pb->lo + i;
    double h = 0.0;
    for (unsigned m = 0; m < pb->n_pts; ++m)
    {
        const unsigned first = pb->span[m] - pb->p;
        if (ci < first || ci > first + pb->p)
        {
            continue;
        }
        const double w = plan_phase_w0(pb, m);
        const double nb = pb->ders[(size_t)m * PLAN_ORDERS * (pb->p + 1) + (ci - first)];
        h += 0.75 * pb->weight[m] * nb * nb / (w * w * w * w * w);
    }
    h *= x[pb->n_free] * pb->f_scale;
    return h > 0.0 ? 1.0 / sqrt(h) : 1.0;
}

/* The blocks any of whose points lies in the support of a polished coefficient, each with
 * every group: the selection of the run. */
static unsigned polish_blocks(plan_t *pb, const unsigned char *in)
{
    free(pb->blk_mask);
    free(pb->sel_blk);
    pb->n_sel_blk = 0;
    pb->blk_mask = calloc(pb->n_blocks, sizeof(uint32_t));
    pb->sel_blk = malloc(sizeof(unsigned) * pb->n_blocks);
    if (pb->blk_mask == NULL || pb->sel_blk == NULL)
    {
        return 0;
    }
    const uint32_t groups = pb->n_groups < 32 ? (1u << pb->n_groups) - 1u : ~0u;
    for (unsigned b = 0; b < pb->n_blocks; ++b)
    {
        const unsigned m0 = b * pb->block, m1 = m0 + pb->block < pb->n_pts ? m0 + pb->block : pb->n_pts;
        int meets = 0;
        for (unsigned m = m0; m < m1 && !meets; ++m)
        {
            for (unsigned c = pb->span[m] - pb->p; c <= pb->span[m] && !meets; ++c)
            {
                meets = c >= pb->lo && c < pb->lo + pb->n_free && in[c - pb->lo];
            }
        }
        if (meets && groups != 0)
        {
            pb->blk_mask[b] = groups;
            pb->sel_blk[pb->n_sel_blk++] = b;
        }
    }
    pb->select_all = 0;
    return pb->n_sel_blk;
}

/* Without a third-order limit (jerk, voltage, current rate, held rate) nothing the planner
 * sees bounds how fast the motion leaves and reaches rest; the drive's held table does: a
 * coefficient whose whole support lies within PLAN_POLISH_HOLD_PERIODS table periods of an
 * end is not moved (in[i] cleared). The time of each grid point from the start, t = z t_scale
 * int dxi / w, by the grid's own trapezoid weights. */
static scara_status_t polish_hold_ends(plan_t *pb, const double *best, unsigned char *in)
{
    double *tc = malloc(sizeof(double) * pb->n_pts);
    if (tc == NULL)
    {
        return SCARA_E_INTERNAL;
    }
    plan_set_coef(pb, best);
    double acc = 0.0;
    for (unsigned m = 0; m < pb->n_pts; ++m)
    {
        acc += pb->weight[m] / plan_phase_w0(pb, m);
        tc[m] = acc;
    }
    const double ts = best[pb->n_free] * pb->t_scale, hold_t = PLAN_POLISH_HOLD_PERIODS * pb->opts->table_dt;
    /* the latest time of each free coefficient's support from the start and from the end */
    double far_s[SCARA_PLAN_MAX_COEF] = {0}, far_e[SCARA_PLAN_MAX_COEF] = {0};
    for (unsigned m = 0; m < pb->n_pts; ++m)
    {
        for (unsigned c = pb->span[m] - pb->p; c <= pb->span[m]; ++c)
        {
            if (c >= pb->lo && c < pb->lo + pb->n_free)
            {
                far_s[c - pb->lo] = fmax(far_s[c - pb->lo], tc[m] * ts);
                far_e[c - pb->lo] = fmax(far_e[c - pb->lo], (acc - tc[m]) * ts);
            }
        }
    }
    free(tc);
    for (unsigned i = 0; i < pb->n_free; ++i)
    {
        if ((2 * i < pb->n_free ? far_s[i] : far_e[i]) < hold_t)
        {
            in[i] = 0;
        }
    }
    return SCARA_OK;
}

scara_status_t plan_polish(plan_t *pb, double *best, unsigned n_end, unsigned max_eval)
{
    /* speed limits alone (nothing bounds the acceleration): the ends' optimum is an infinite
     * acceleration, and the polish drove the corpus task minimal's voltage out of the table's
     * range (exit 2) */
    if (!pb->phase || !pb->bounded || n_end == 0 || 4 * n_end > pb->n_free)
    {
        return SCARA_OK;
    }
    int third = 0;
    for (unsigned g = 0; g < pb->n_groups; ++g)
    {
        const scara_limit_kind_t k = pb->groups[g].kind;
        third |= pb->groups[g].hold || k == SCARA_LIM_QDDD || k == SCARA_LIM_DI || k == SCARA_LIM_U;
    }
    unsigned char in[SCARA_PLAN_MAX_COEF] = {0};
    for (unsigned k = 0; k < n_end; ++k)
    {
        in[k] = in[pb->n_free - 1 - k] = 1;
    }
    if (!third)
    {
        /* (polished with nothing held, thesis_spiral_torque's table replayed open loop 0.136 mm
         * off its path: its first period's held voltage set a speed error the motion kept) */
        const scara_status_t st = polish_hold_ends(pb, best, in);
        if (st != SCARA_OK)
        {
            return st;
        }
    }
    unsigned n_in = 0;
    for (unsigned i = 0; i < pb->n_free; ++i)
    {
        n_in += in[i];
    }
    return n_in > 0 ? plan_polish_set(pb, best, in, max_eval, 1, PLAN_POLISH_POWER) : SCARA_OK;
}

scara_status_t plan_polish_set(plan_t *pb, double *best, const unsigned char *in, unsigned max_eval,
                               int gated, double power)
{
    const unsigned nx = pb->n_free + 1;
    polish_t ps;
    memset(&ps, 0, sizeof ps);
    ps.pb = pb;
    ps.gated = gated;
    ps.power = power;
    for (unsigned i = 0; i < pb->n_free; ++i)
    {
        if (in[i])
        {
            ps.idx[ps.n++] = i;
        }
    }
    const unsigned n_blk = polish_blocks(pb, in);
    const unsigned m_con = n_blk + pb->n_rms;
    nlopt_opt opt = nlopt_create(NLOPT_LD_SLSQP, ps.n);
    ps.x = malloc(sizeof(double) * nx);
    ps.gx = malloc(sizeof(double) * nx);
    ps.alt = malloc(sizeof(double) * nx);
    ps.alt_t = INFINITY;
    ps.gc = malloc(sizeof(double) * (m_con > 0 ? m_con : 1) * nx);
    double *tol = malloc(sizeof(double) * (m_con > 0 ? m_con : 1));
    /* the run's best iterate is kept by plan_constraints in pb->cand (scara_plan_solve's; a
     * caller without one gets one for the run) */
    double *own_cand = pb->cand == NULL ? malloc(sizeof(double) * nx) : NULL;
    pb->cand = own_cand != NULL ? own_cand : pb->cand;
    double y[SCARA_PLAN_MAX_COEF], lb[SCARA_PLAN_MAX_COEF], ub[SCARA_PLAN_MAX_COEF];
    scara_status_t st = SCARA_OK;
    if (opt == NULL || pb->cand == NULL || ps.x == NULL || ps.gx == NULL || ps.alt == NULL || ps.gc == NULL ||
        tol == NULL || n_blk == 0)
    {
        st = n_blk == 0 && pb->sel_blk != NULL ? SCARA_OK : SCARA_E_INTERNAL;
        goto done;
    }
    memcpy(ps.x, best, sizeof(double) * nx);
    const double t0 = plan_motion_time(pb, best);
    pb->f_scale = PLAN_F_SCALE / t0;
    plan_set_coef(pb, best);
    for (unsigned k = 0; k < ps.n; ++k)
    {
        /* y = c^P / sig with sig = P c^(P-1) s: dy = dc / s at the start, s the coefficient's
         * own curvature scale (polish_scale) */
        const double c = best[ps.idx[k]];
        ps.sig[k] = power * pow(c, power - 1.0) * polish_scale(pb, best, ps.idx[k]);
        y[k] = pow(c, power) / ps.sig[k];
        ps.y0[k] = y[k];
        ps.c0[k] = c;
        lb[k] = pow(PLAN_V_MIN, power) / ps.sig[k];
        ub[k] = HUGE_VAL;
    }
    for (unsigned c = 0; c < m_con; ++c)
    {
        tol[c] = 1e-9;
    }
    double f = 0.0;
    if (nlopt_set_lower_bounds(opt, lb) < 0 || nlopt_set_upper_bounds(opt, ub) < 0 ||
        nlopt_set_min_objective(opt, polish_objective, &ps) < 0 ||
        nlopt_add_inequality_mconstraint(opt, m_con, polish_constraints, &ps, tol) < 0 ||
        nlopt_set_xtol_rel(opt, PLAN_POLISH_XTOL) < 0 || nlopt_set_ftol_rel(opt, PLAN_POLISH_FTOL) < 0 ||
        nlopt_set_maxeval(opt, (int)max_eval) < 0)
    {
        st = SCARA_E_INTERNAL;
        goto done;
    }
    pb->cache_valid = 0;
    pb->cand_score = INFINITY;
    pb->eval_keep = 1;
    ps.t0 = t0;
    ps.opt = opt;
    const nlopt_result how = nlopt_optimize(opt, y, &f);
    pb->eval_keep = 0;
    pb->cache_valid = 0;
    polish_point(&ps, y);
    plan_record_run(pb, (int)how, (unsigned)nlopt_get_numevals(opt), m_con, ps.x);
    /* three candidates: NLopt's result (its best point feasible to its tolerance), the best
     * iterate by tf * (1 + excess) (pb->cand, as the solve rounds judge them) and the fastest
     * within PLAN_POLISH_EXCESS of the limits; each may exceed a limit between the blocks'
     * peaks or in a block the run did not see: plan_repair lowers it locally. The fastest,
     * if faster than what came in. */
    for (int k = 0; k < 3; ++k)
    {
        if ((k == 1 && !isfinite(pb->cand_score)) || (k == 2 && !isfinite(ps.alt_t)))
        {
            continue;
        }
        if (k == 0)
        {
            polish_point(&ps, y);
        }
        else
        {
            memcpy(ps.x, k == 1 ? pb->cand : ps.alt, sizeof(double) * nx);
        }
        if (memcmp(ps.x, best, sizeof(double) * nx) == 0)
        {
            continue; /* the input itself (NLopt found nothing feasible to its tolerance) */
        }
        const double zr = plan_repair(pb, ps.x);
        if (isfinite(zr) && plan_motion_time(pb, ps.x) < plan_motion_time(pb, best))
        {
            memcpy(best, ps.x, sizeof(double) * nx);
        }
    }
    plan_set_coef(pb, best);
done:
    if (own_cand != NULL)
    {
        pb->cand = NULL;
        free(own_cand);
    }
    free(tol);
    free(ps.x);
    free(ps.gx);
    free(ps.alt);
    free(ps.gc);
    if (opt != NULL)
    {
        nlopt_destroy(opt);
    }
    return st;
}
