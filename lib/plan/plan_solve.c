/* plan_solve.c: SLSQP runs and rounds, and scara_plan_solve as a sequence of steps. */
#include "plan_internal.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* The phase form's runs see the coefficients only (z held, the coefficients carry the scale):
 * its callbacks append z, drop the z column of the gradients and scale the objective. */
static double objective_phase(unsigned n, const double *y, double *grad, void *data)
{
    plan_t *pb = data;
    for (unsigned i = 0; i < n; ++i)
    {
        pb->x_full[i] = y[i] * pb->x_scale[i];
    }
    pb->x_full[n] = pb->z_fixed;
    double gz[SCARA_PLAN_MAX_COEF + 1];
    double f = plan_objective(n + 1, pb->x_full, grad != NULL ? gz : NULL, data);
    for (unsigned i = 0; grad != NULL && i < n; ++i)
    {
        grad[i] = gz[i] * pb->f_scale * pb->x_scale[i];
    }
    return f * pb->f_scale;
}

static void constraints_phase(unsigned m_con, double *result, unsigned n, const double *y, double *grad,
                              void *data)
{
    plan_t *pb = data;
    for (unsigned i = 0; i < n; ++i)
    {
        pb->x_full[i] = y[i] * pb->x_scale[i];
    }
    pb->x_full[n] = pb->z_fixed;
    plan_constraints(m_con, result, n + 1, pb->x_full, grad != NULL ? pb->g_full : NULL, data);
    if (pb->run_opt != NULL && plan_mark_runaway(pb, PLAN_RUNAWAY) > 0)
    {
        pb->runaway = 1;
        nlopt_force_stop(pb->run_opt);
    }
    for (unsigned c = 0; grad != NULL && c < m_con; ++c)
    {
        for (unsigned i = 0; i < n; ++i)
        {
            grad[(size_t)c * n + i] = pb->g_full[(size_t)c * (n + 1) + i] * pb->x_scale[i];
        }
    }
}

void plan_record_run(plan_t *pb, int code, unsigned evaluations, unsigned constraints, const double *x)
{
    scara_plan_result_t *res = pb->res;
    if (res->n_solves < SCARA_PLAN_MAX_SOLVES)
    {
        res->solves[res->n_solves] = (scara_plan_solve_record_t){
            code, evaluations, pb->round, pb->grid, constraints, plan_motion_time(pb, x) * pb->t_scale};
    }
    res->n_solves++;
}

/* Phase form: SLSQP sees coefficient i divided by this, 1 / sqrt of the second derivative of
 * its (scaled) objective by that coefficient at x: SLSQP starts its quasi-Newton matrix at the
 * identity, which is then the objective's own curvature on the diagonal. The coefficients of
 * v span four decades (v grows like 1 / xi^2 near the ends) and so does that curvature. */
static double coef_scale(plan_t *pb, const double *x, unsigned i)
{
    plan_set_coef(pb, x);
    double h = 0.0;
    for (unsigned m = 0; m < pb->n_pts; ++m)
    {
        const unsigned first = pb->span[m] - pb->p;
        if (i < first || i > first + pb->p)
        {
            continue;
        }
        const double w[1] = {plan_phase_w0(pb, m)};
        /* t = z int 1 / sqrt(v): d2t / dc_i^2 = 3/4 z int N_i^2 v^(-5/2) */
        const double nb = pb->ders[(size_t)m * PLAN_ORDERS * (pb->p + 1) + (i - first)];
        h += 0.75 * pb->weight[m] * nb * nb / (w[0] * w[0] * w[0] * w[0] * w[0]);
    }
    h *= x[pb->n_free] * pb->f_scale;
    return h > 0.0 ? 1.0 / sqrt(h) : 1.0;
}

/* Whether the move to a finer basis applies (warm_finer): the phase form where something bounds
 * the acceleration, not speed limits alone, no joint with a jerk limit (there it gained nothing:
 * thesis_rrp, rrp_base_params_ia without headroom -0.0007 %, -0.0003 %; and the looser stop before it
 * cost thesis_rrp +24 % at its own headroom, a local optimum), and the knots predicted to lose
 * more than PLAN_WARM_LOSS. */
static int warm_applies(const plan_t *pb)
{
    return pb->phase && pb->bounded && !plan_jerk_limited(pb) && !plan_speed_only(pb) &&
           pb->coef_loss > PLAN_WARM_LOSS;
}

/* One SLSQP run from x (overwritten with NLopt's result); recorded in res->solves. watch
 * (phase form): stop it as soon as an iterate exceeds a limit it does not see by PLAN_RUNAWAY
 * (pb->runaway is then set). */
static scara_status_t run_slsqp(plan_t *pb, double *x, int watch)
{
    /* the phase form's coefficients carry the time scale (z held); the time form's z is free */
    const unsigned n = pb->phase ? pb->n_free : pb->n_free + 1;
    const unsigned m_con = plan_select_blocks(pb, x);
    nlopt_opt opt = nlopt_create(NLOPT_LD_SLSQP, n);
    if (opt == NULL)
    {
        return SCARA_E_INTERNAL;
    }
    double *lb = malloc(sizeof(double) * n), *ub = malloc(sizeof(double) * n);
    double *tol = malloc(sizeof(double) * m_con);
    scara_status_t st = SCARA_OK;
    free(pb->g_full);
    pb->g_full = pb->phase ? malloc(sizeof(double) * m_con * (pb->n_free + 1)) : NULL;
    if (lb == NULL || ub == NULL || tol == NULL || (pb->phase && pb->g_full == NULL))
    {
        st = SCARA_E_INTERNAL;
        goto done;
    }
    for (unsigned i = 0; i < pb->n_free; ++i)
    {
        /* phase: v > 0 and no upper bound (NLopt's subproblem keeps a row for every bound, but
         * an infinite one's is zero and costs less: the same plans in fewer instructions);
         * thesis: Bernstein coefficients may leave [0, 1] (the curve stays in [0, gamma_f]
         * through gamma_d >= 0 on the grid), so only a loose box */
        lb[i] = pb->phase ? PLAN_V_MIN : -5.0;
        ub[i] = pb->phase ? HUGE_VAL : 6.0;
    }
    if (!pb->phase)
    {
        lb[pb->n_free] = 1e-3 * x[pb->n_free];
        ub[pb->n_free] = 1e3 * x[pb->n_free];
    }
    pb->z_fixed = x[pb->n_free];
    pb->f_scale = PLAN_F_SCALE / plan_motion_time(pb, x);
    for (unsigned i = 0; pb->phase && i < pb->n_free; ++i)
    {
        pb->x_scale[i] = coef_scale(pb, x, i);
        x[i] /= pb->x_scale[i];
        lb[i] /= pb->x_scale[i];
        ub[i] /= pb->x_scale[i];
    }
    for (unsigned k = 0; k < m_con; ++k)
    {
        tol[k] = 1e-9;
    }
    double f = 0.0;
    if (nlopt_set_lower_bounds(opt, lb) < 0 || nlopt_set_upper_bounds(opt, ub) < 0 ||
        nlopt_set_min_objective(opt, pb->phase ? objective_phase : plan_objective, pb) < 0 ||
        nlopt_add_inequality_mconstraint(opt, m_con, pb->phase ? constraints_phase : plan_constraints, pb,
                                         tol) < 0 ||
        nlopt_set_xtol_rel(opt, PLAN_XTOL) < 0 ||
        /* the first pass of the rounds before the move to a finer basis stops sooner: the warm
         * run goes on from it. A later pass (after a repair that cost more than PLAN_PASS_TOL)
         * stops as usual: stopped sooner too, the corpus task q_max_only without headroom took a
         * third pass (154, 159, 141 evaluations instead of 154, 196) */
        nlopt_set_ftol_rel(opt, warm_applies(pb) && pb->res->warm_from == 0 && pb->pass_no == 0
                                    ? PLAN_WARM_FTOL
                                    : PLAN_FTOL) < 0 ||
        nlopt_set_maxeval(opt, (int)pb->opts->max_eval) < 0)
    {
        st = SCARA_E_INTERNAL;
        goto done;
    }
    pb->cache_valid = 0;
    pb->cand_score = INFINITY;
    pb->runaway = 0;
    pb->run_opt = pb->phase && watch ? opt : NULL;
    nlopt_result how = nlopt_optimize(opt, x, &f);
    pb->run_opt = NULL;
    for (unsigned i = 0; pb->phase && i < pb->n_free; ++i)
    {
        x[i] *= pb->x_scale[i];
    }
    plan_record_run(pb, (int)how, (unsigned)nlopt_get_numevals(opt), m_con, x);
done:
    free(lb);
    free(ub);
    free(tol);
    nlopt_destroy(opt);
    return st;
}

/* Whether every limit the phase form sees is of first or second order in the motion (joint
 * ranges and speeds, accelerations, currents; no jerk, voltage or current rate) and something
 * bounds the acceleration: then the phase-plane start is the fastest motion of those very
 * limits (up to the C3 ends), and stopping the first run early left t_f as it was (every
 * shipped and corpus task without headroom: thesis_spiral_torque equal, null_motor_limits
 * +0.005 %); with third-order limits the first run's path decides which local optimum SLSQP
 * reaches (on the RRP tasks, stopping it early moved t_f by -0.3 .. +0.2 %). */
static int second_order_only(const plan_t *pb)
{
    int ok = pb->phase && pb->bounded;
    for (unsigned g = 0; g < pb->n_groups; ++g)
    {
        const scara_limit_kind_t k = pb->groups[g].kind;
        ok &= !pb->groups[g].hold && k != SCARA_LIM_QDDD && k != SCARA_LIM_DI && k != SCARA_LIM_U;
    }
    return ok;
}

/* One solve round from best: SLSQP, then its best iterate made to hold on the grid (phase
 * form: plan_repair; time form: stretched in time) replaces best if it is faster; again (up to
 * passes) while that fix shows that a block left out by the screening became binding. A round after a tightening starts near its
 * optimum: PLAN_PASSES_TIGHTEN passes (more gain little and cost as much as the first round). */
#define PLAN_PASSES         6u
#define PLAN_PASSES_TIGHTEN 4u
static scara_status_t solve_round(plan_t *pb, double *x, double *best, unsigned passes, int select_all)
{
    const unsigned nx = pb->n_free + 1;
    memset(pb->mask, select_all ? 1 : 0, pb->n_pairs);
    double *from = malloc(sizeof(double) * nx);
    if (from == NULL)
    {
        return SCARA_E_INTERNAL;
    }
    memcpy(from, best, sizeof(double) * nx);
    /* the first round's first run (from the phase-plane start, its blocks screened at
     * PLAN_SELECT_FRACTION) is watched: an iterate far over a block it does not see means its
     * optimum would need a large repair and a second pass from the start anyway; it is stopped
     * there and the pass begins again with those blocks (up to PLAN_RUNAWAY_STOPS times) */
    int watch = pb->round == 0 && second_order_only(pb) && !select_all;
    unsigned stops = 0;
    for (unsigned pass = 0; pass < passes; ++pass)
    {
        memcpy(x, from, sizeof(double) * nx);
        pb->pass_no = pass;
        const unsigned ev0 = pb->evals;
        scara_status_t st = run_slsqp(pb, x, watch);
        if (st == SCARA_OK && watch && pb->runaway)
        {
            watch = ++stops < PLAN_RUNAWAY_STOPS;
            --pass; /* not a pass (unsigned wrap, then ++): the same start, with what it ran into */
            continue;
        }
        watch = 0;
        if (st == SCARA_OK && pb->phase && pb->evals - ev0 < PLAN_MIN_EVALS && isfinite(pb->cand_score))
        {
            /* SLSQP's own test stops it when one step gains little, which early on is often
             * a step it had to shorten: once more from its best, with a fresh quasi-Newton
             * matrix */
            memcpy(x, pb->cand, sizeof(double) * nx);
            const double keep = pb->cand_score;
            double *kept = malloc(sizeof(double) * nx);
            if (kept != NULL)
            {
                memcpy(kept, pb->cand, sizeof(double) * nx);
            }
            st = run_slsqp(pb, x, 0);
            if (kept != NULL && !(pb->cand_score < keep))
            {
                memcpy(pb->cand, kept, sizeof(double) * nx);
                pb->cand_score = keep;
            }
            free(kept);
        }
        if (st != SCARA_OK)
        {
            free(from);
            plan_fail(pb->res, st, NAN, "planner: NLopt could not be set up");
            return st;
        }
        /* whatever stopped NLopt, the iterates are judged on the whole grid below */
        if (!isfinite(pb->cand_score))
        {
            break;
        }
        memcpy(x, pb->cand, sizeof(double) * nx);
        plan_mark_blocks(pb, x); /* what the candidate ran into joins the next pass */
        const double z_opt = x[pb->n_free], t_opt = plan_motion_time(pb, x);
        /* phase form: what the grid shows over the limits between the blocks' peaks, lowered
         * locally; time form: the candidate stretched in time */
        const int ok = isfinite(pb->phase ? plan_repair(pb, x) : plan_feasible_z(pb, x, z_opt));
        const double t_new = plan_motion_time(pb, x);
        if (ok && t_new < plan_motion_time(pb, best))
        {
            memcpy(best, x, sizeof(double) * nx);
        }
        /* another pass when that cost more than PLAN_PASS_TOL (a block the screening left out
         * became binding: it is selected now) */
        if (ok && !(t_new > t_opt * (1.0 + PLAN_PASS_TOL)))
        {
            break;
        }
        if (ok && (pb->phase || t_new <= t_opt * (1.0 + PLAN_RESTART)))
        {
            /* the next pass from the best so far. Phase form: also when the repair had to lower
             * the candidate by much: SLSQP from that repaired shape, with the blocks it ran into
             * selected, took fewer evaluations than again from this pass's start (thesis_rrp
             * 139 -> 71 at its own headroom, 119 -> 70 without). Time form: not from a
             * candidate the stretch cost more than PLAN_RESTART (the corpus task
             * integral_floats: 3.83777 -> 3.84125 s), again from this pass's start */
            memcpy(from, best, sizeof(double) * nx);
        }
    }
    free(from);
    /* the end polish after each round of optimise (so that an adapted round is judged
     * polished), not after the rounds that follow a tightening */
    return passes == PLAN_PASSES ? plan_polish(pb, best, PLAN_POLISH_COEFS, PLAN_POLISH_EVALS) : SCARA_OK;
}

/* The state of one scara_plan_solve call. */
typedef struct
{
    plan_t pb;
    double *x, *best;      /* working point and best feasible point, n_free + 1 each */
    unsigned coarse;       /* the optimisation grid */
    plan_hold_hits_t hits; /* where the last held-table check failed */
    /* the table of the last accepted held-table check and the profile it was sampled from
     * (kept only when the caller wants the table: scara_plan_solve_render) */
    int keep_table;
    double *table;
    scara_profile_t *table_prof;
    int select_all; /* the first round gives SLSQP every (limit, block) pair (start) */
} solve_t;

static scara_status_t check_settings(const scara_plan_settings_t *opts, scara_plan_result_t *res)
{
    if (!(opts->u_headroom >= 0.0 && opts->u_headroom < 0.5 && opts->i_headroom >= 0.0 &&
          opts->i_headroom < 0.5))
    {
        plan_fail(res, SCARA_E_ARG, NAN, "planner settings: headroom must be in [0, 0.5)");
        return SCARA_E_ARG;
    }
    if (opts->dense_factor < 10 || opts->control_points < 10 || opts->control_points > SCARA_PLAN_MAX_COEF ||
        !(opts->tolerance > 0.0))
    {
        plan_fail(res, SCARA_E_ARG, NAN,
                  "planner options out of range (dense factor >= 10, 10..%u control points)",
                  SCARA_PLAN_MAX_COEF);
        return SCARA_E_ARG;
    }
    return SCARA_OK;
}

static scara_status_t out_of_memory(plan_t *pb)
{
    plan_fail(pb->res, SCARA_E_INTERNAL, NAN, "planner: out of memory");
    return SCARA_E_INTERNAL;
}

/* Path, static limits, basis and grids; the work arrays. */
static scara_status_t prepare(solve_t *s, double *t_velocity)
{
    plan_t *pb = &s->pb;
    scara_plan_path_info_t info;
    scara_plan_static_t stat;
    if (scara_plan_path_analyse(pb->pr, SCARA_PLAN_PATH_SCAN, &pb->jpath, &info) != SCARA_OK)
    {
        plan_fail(pb->res, info.status, info.fail_gamma, "%s", info.message);
        return info.status;
    }
    if (scara_plan_static_check(pb->pr, &pb->jpath, &info, &stat) != SCARA_OK)
    {
        plan_fail(pb->res, stat.status, stat.fail_gamma, "%s", stat.message);
        return stat.status;
    }
    *t_velocity = info.t_velocity;
    scara_status_t st = plan_setup(pb);
    if (st != SCARA_OK)
    {
        return st;
    }
    const unsigned nx = pb->n_free + 1;
    s->x = malloc(sizeof(double) * nx);
    s->best = malloc(sizeof(double) * nx);
    pb->cand = malloc(sizeof(double) * nx);
    if (s->x == NULL || s->best == NULL || pb->cand == NULL)
    {
        return out_of_memory(pb);
    }
    /* auto: optimise on a coarse grid first (ten points per coefficient), then check and
     * stretch on the task's grid */
    s->coarse =
        pb->phase && 10 * pb->n_coef < pb->pr->settings.grid ? 10 * pb->n_coef : pb->pr->settings.grid;
    return SCARA_OK;
}

/* The start: the initial shape stretched in time until it meets every limit on the
 * optimisation grid (or tf_init if that is feasible). */
static scara_status_t start(solve_t *s, double t_velocity)
{
    plan_t *pb = &s->pb;
    const scara_plan_settings_t *opts = pb->opts;
    if (s->coarse != pb->grid && plan_set_grid(pb, s->coarse) != SCARA_OK)
    {
        return out_of_memory(pb);
    }
    plan_initial_shape(pb);
    for (unsigned i = 0; i < pb->n_free; ++i)
    {
        s->x[i] = pb->coef[pb->lo + i];
    }
    pb->t_scale = t_velocity > 1e-3 ? t_velocity : 1e-3;
    double z = opts->tf_init > 0 ? opts->tf_init / pb->t_scale : 1.0;
    s->x[pb->n_free] = z;
    if (!(opts->tf_init > 0 && plan_grid_violation(pb, s->x) <= 0.0))
    {
        z = plan_feasible_z(pb, s->x, 1.0);
    }
    if (pb->phase && !(opts->tf_init > 0))
    {
        /* the phase-plane start, stretched from just below its own scale (it is nearly an upper
         * bound of the speed), if it is faster than the smoothstep stretched. Not where nothing
         * bounds the acceleration: that profile jumps to the speed limits at both ends, and
         * SLSQP from it keeps kilovolts and jerks of 1e7 rad/s^3 near the ends (corpus task
         * minimal: a table whose voltage cannot be encoded) */
        double *y = pb->cand;
        memcpy(y, s->x, sizeof(double) * (pb->n_free + 1));
        if (pb->bounded && plan_phase_start(pb, y, 8))
        {
            const double zy = plan_feasible_z(pb, y, 0.98 * y[pb->n_free]);
            s->x[pb->n_free] = z;
            if (isfinite(zy) && (!isfinite(z) || plan_motion_time(pb, y) < plan_motion_time(pb, s->x)))
            {
                /* the first round's first run sees every (limit, block) pair (but with
                 * second-order limits only, whose first run is watched instead: solve_round).
                 * The start is far in shape from the optimum, where nearly every block binds;
                 * screened, its first optimum ran over blocks left out and a second pass
                 * followed. Measured on every shipped and corpus task at both headrooms against
                 * screening below a stretch of 1.17 (round 8): SLSQP evaluations 8656 -> 7761,
                 * thesis_spiral without headroom 140 -> 73 (1.80 -> 1.11 G instructions); the
                 * screening had paid on arc and line without headroom (1.24 -> 1.66 G,
                 * 1.05 -> 1.20 G): no measure of the start told the two kinds apart */
                s->select_all = !second_order_only(pb);
                memcpy(s->x, y, sizeof(double) * (pb->n_free + 1));
                z = zy;
            }
        }
        plan_set_coef(pb, s->x);
    }
    if (!isfinite(z))
    {
        double viol[SCARA_LIM_COUNT][SCARA_MAX_JOINTS];
        scara_profile_t prof;
        s->x[pb->n_free] = 16777216.0;
        plan_profile_from(pb, s->x, &prof);
        (void)plan_check_dense(pb, &prof, pb->grid, viol, 1);
        plan_fail(pb->res, SCARA_E_INFEASIBLE, NAN,
                  "infeasible: even %.3g s is too fast for %s of joint %u (at t = %.4g s)", prof.tf,
                  scara_limit_str(pb->res->worst_limit), pb->res->worst_joint + 1, pb->res->worst_t);
        return SCARA_E_INFEASIBLE;
    }
    s->x[pb->n_free] = z;
    pb->res->tf_start = plan_motion_time(pb, s->x) * pb->t_scale;
    memcpy(s->best, s->x, sizeof(double) * (pb->n_free + 1));
    return SCARA_OK;
}

/* auto: solve, move the knots to where that solution needs them (adapt_rounds times), solve
 * again, and keep the faster plan: a move is a guess of where resolution pays (on the shipped
 * tasks the first one changed t_f by -0.30 .. +0.002 % at headroom 0 and by -0.25 .. +0.9 % at
 * the default headroom), so a round that is not faster, or whose refit cannot be made feasible,
 * goes back to the knots and plan before it and ends the adaptation. thesis: solve. */
static scara_status_t optimise(solve_t *s)
{
    plan_t *pb = &s->pb;
    const unsigned nx = pb->n_free + 1, nk = pb->n_coef + pb->p + 1;
    const unsigned n_adapt = pb->phase ? pb->opts->adapt_rounds : 0;
    double prev[SCARA_PLAN_MAX_COEF + 1], prev_knots[SCARA_PLAN_MAX_KNOTS];
    for (unsigned a = 0; a <= n_adapt; ++a, ++pb->round)
    {
        const unsigned prev_gen = pb->knot_gen;
        const double t_prev = plan_motion_time(pb, s->best);
        if (a > 0)
        {
            memcpy(prev, s->best, sizeof(double) * nx);
            memcpy(prev_knots, pb->knots, sizeof(double) * nk);
            memcpy(s->x, s->best, sizeof(double) * nx);
            plan_adapt_knots(pb, s->x);
            if (isfinite(plan_feasible_z(pb, s->x, s->best[pb->n_free] * 0.98)))
            {
                memcpy(s->best, s->x, sizeof(double) * nx);
                scara_status_t st = solve_round(pb, s->x, s->best, PLAN_PASSES, 0);
                if (st != SCARA_OK)
                {
                    return st;
                }
            }
            if (plan_motion_time(pb, s->best) < t_prev)
            {
                continue;
            }
            /* back to the knots before (their projected tables are still cached by generation) */
            memcpy(s->best, prev, sizeof(double) * nx);
            memcpy(pb->knots, prev_knots, sizeof(double) * nk);
            pb->knot_gen = prev_gen;
            return plan_set_grid(pb, pb->grid) == SCARA_OK ? SCARA_OK : out_of_memory(pb);
        }
        scara_status_t st = solve_round(pb, s->x, s->best, PLAN_PASSES, s->select_all);
        if (st != SCARA_OK)
        {
            return st;
        }
    }
    return SCARA_OK;
}

/* Move best to the task's grid (when it was optimised on a coarser one) and stretch it in time
 * until that grid holds. 0 if no stretch is feasible. */
static int to_task_grid(solve_t *s)
{
    plan_t *pb = &s->pb;
    if (pb->grid != pb->pr->settings.grid)
    {
        if (plan_set_grid(pb, pb->pr->settings.grid) != SCARA_OK)
        {
            return 0;
        }
        memcpy(s->x, s->best, sizeof(double) * (pb->n_free + 1));
        s->best[pb->n_free] =
            pb->phase ? plan_repair(pb, s->best) : plan_feasible_z(pb, s->best, s->best[pb->n_free]);
    }
    return isfinite(s->best[pb->n_free]);
}

/* The checks of one round on best: the held table first (cheaper; if it fails the plan is
 * solved again anyway), then the dense grid, both recorded in res. 1 if both pass; otherwise
 * the per-limit excesses in viol (the held-table dI folded into dI). */
static int check_best(solve_t *s, double viol[SCARA_LIM_COUNT][SCARA_MAX_JOINTS])
{
    plan_t *pb = &s->pb;
    scara_plan_result_t *res = pb->res;
    const double tol = pb->opts->tolerance;
    scara_profile_t prof;
    double hold[SCARA_MAX_JOINTS], *table = NULL;
    plan_profile_from(pb, s->best, &prof);
    double worst_hold =
        plan_check_hold(pb, &prof, hold, res->peak_di_hold, &s->hits, s->keep_table ? &table : NULL);
    double worst = -INFINITY;
    for (unsigned k = 0; k < SCARA_LIM_COUNT; ++k)
    {
        for (unsigned j = 0; j < SCARA_MAX_JOINTS; ++j)
        {
            viol[k][j] = -INFINITY;
        }
    }
    if (worst_hold <= tol)
    {
        worst = plan_check_dense(pb, &prof, res->dense_grid, viol, 1);
    }
    res->max_violation_dense = worst;
    res->max_violation_hold = worst_hold;
    if (worst <= tol && worst_hold <= tol)
    {
        free(s->table);
        s->table = table;
        if (table != NULL && s->table_prof == NULL)
        {
            s->table_prof = malloc(sizeof *s->table_prof);
        }
        if (s->table_prof != NULL)
        {
            memcpy(s->table_prof, &prof, sizeof prof); /* padding too: compared by memcmp */
        }
        return 1;
    }
    free(table);
    if (pb->phase && s->hits.n > 0)
    {
        /* a held-table excess of dI follows the smooth dI near it: cap that there */
        plan_cap_di(pb, s->best, &s->hits, pb->opts->table_dt);
        return 0;
    }
    for (unsigned j = 0; j < pb->pr->robot.n_joints; ++j)
    {
        /* a hold-step excess of dI is met by a tighter dI on the smooth motion; the step grows
         * less than in proportion, so overshoot the correction by a quarter */
        if (hold[j] > 0.5 * tol)
        {
            viol[SCARA_LIM_DI][j] = fmax(viol[SCARA_LIM_DI][j], 1.25 * hold[j]);
        }
    }
    return 0;
}

/* Tighten what the checks found exceeded and solve again from best (auto: on the coarse grid,
 * then stretched on the task's). 0 if no feasible stretch remains. */
static int tighten_and_resolve(solve_t *s, double viol[SCARA_LIM_COUNT][SCARA_MAX_JOINTS], scara_status_t *st)
{
    plan_t *pb = &s->pb;
    const double tol = pb->opts->tolerance;
    for (unsigned k = 0; k < SCARA_LIM_COUNT; ++k)
    {
        for (unsigned j = 0; j < pb->pr->robot.n_joints; ++j)
        {
            if (viol[k][j] > 0.5 * tol)
            {
                pb->tighten[k][j] /= 1.0 + viol[k][j] + 0.5 * tol;
            }
        }
    }
    const unsigned nx = pb->n_free + 1;
    if (pb->phase && pb->grid == pb->pr->settings.grid)
    {
        /* first the local fix on the task's grid (a held-table cap or a tightened limit moves
         * the plan only near where it was exceeded); solved again only if that costs more */
        memcpy(s->x, s->best, sizeof(double) * nx);
        const double t0 = plan_motion_time(pb, s->best);
        if (isfinite(plan_repair(pb, s->x)) && plan_motion_time(pb, s->x) <= t0 * (1.0 + PLAN_REPAIR_ACCEPT))
        {
            memcpy(s->best, s->x, sizeof(double) * nx);
            return 1;
        }
    }
    if (s->coarse != pb->grid && plan_set_grid(pb, s->coarse) != SCARA_OK)
    {
        return 0;
    }
    memcpy(s->x, s->best, sizeof(double) * nx);
    s->best[pb->n_free] = plan_feasible_z(pb, s->x, s->best[pb->n_free]);
    if (!isfinite(s->best[pb->n_free]))
    {
        return 0;
    }
    *st = solve_round(pb, s->x, s->best, PLAN_PASSES_TIGHTEN, 0);
    return *st == SCARA_OK && to_task_grid(s);
}

/* Why no plan passed: the held table, or the worst limit of the dense grid. */
static scara_status_t not_converged(const solve_t *s)
{
    const plan_t *pb = &s->pb;
    scara_plan_result_t *res = pb->res;
    const scara_plan_problem_t *pr = pb->pr;
    if (res->max_violation_hold > pb->opts->tolerance)
    {
        unsigned jw = 0;
        for (unsigned j = 1; j < pr->robot.n_joints; ++j)
        {
            jw = res->peak_di_hold[j] / pb->lim.bound[SCARA_LIM_DI][j] >
                         res->peak_di_hold[jw] / pb->lim.bound[SCARA_LIM_DI][jw]
                     ? j
                     : jw;
        }
        plan_fail(res, SCARA_E_NOT_CONVERGED, NAN,
                  "not converged: with each sample held for table_dt = %.4g s the current rate of joint %u "
                  "reaches %.4g A/s, %.3g %% over dI_max (a shorter table_dt helps)",
                  pr->settings.table_dt, jw + 1, res->peak_di_hold[jw], 100.0 * res->max_violation_hold);
    }
    else
    {
        plan_fail(res, SCARA_E_NOT_CONVERGED, NAN,
                  "not converged: worst violation on the check grid %.3g %% (%s of joint %u at t = %.4g s)",
                  100.0 * res->max_violation_dense, scara_limit_str(res->worst_limit), res->worst_joint + 1,
                  res->worst_t);
    }
    return SCARA_E_NOT_CONVERGED;
}

/* Both checks of best, values only: 1 if each is within half the tolerance. */
static int checks_pass(solve_t *s, scara_profile_t *prof)
{
    plan_t *pb = &s->pb;
    double hold[SCARA_MAX_JOINTS], viol[SCARA_LIM_COUNT][SCARA_MAX_JOINTS];
    plan_profile_from(pb, s->best, prof);
    return plan_check_hold(pb, prof, hold, NULL, NULL, NULL) <= 0.5 * pb->opts->tolerance &&
           plan_check_dense(pb, prof, pb->res->dense_grid, viol, 0) <= 0.5 * pb->opts->tolerance;
}

/* Last resort when the rounds could not make the held table (or the check grid) hold: stretch
 * best in time until both do (a slower motion steps its voltage less between samples). 1 if a
 * stretch up to 2^10 passes. */
static int stretch_for_hold(solve_t *s)
{
    plan_t *pb = &s->pb;
    const double z0 = s->best[pb->n_free];
    double lo = z0, hi = z0;
    scara_profile_t *prof = malloc(sizeof *prof);
    if (prof == NULL)
    {
        return 0;
    }
    int ok = 0;
    for (unsigned k = 0; k < 10 && !ok; ++k)
    {
        lo = hi;
        hi *= 2.0;
        s->best[pb->n_free] = hi;
        ok = checks_pass(s, prof);
    }
    for (unsigned it = 0; ok && it < 12; ++it)
    {
        const double mid = 0.5 * (lo + hi);
        s->best[pb->n_free] = mid;
        if (checks_pass(s, prof))
        {
            hi = mid;
        }
        else
        {
            lo = mid;
        }
    }
    s->best[pb->n_free] = ok ? hi : z0;
    free(prof);
    return ok;
}

/* Phase form, after the solve rounds: the plan carried to (K + 1) / 3 more coefficients by knot
 * insertion where warm_applies (plan_warm.c; PLAN_WARM_LOSS), and the new coefficients and their
 * neighbours moved by a short SLSQP run from there (plan_polish_set); the result, on the task's
 * grid, replaces best only if it is faster there. Otherwise the K plan stands, with its basis and
 * grids back. Recorded in res (warm_from, warm_tf_from, warm_kept). */
static scara_status_t warm_finer(solve_t *s)
{
    plan_t *pb = &s->pb;
    if (!warm_applies(pb))
    {
        return SCARA_OK;
    }
    const unsigned n_old = pb->n_coef, nx_old = pb->n_free + 1, n_new = n_old + (n_old + 1) / 3;
    double knots[SCARA_PLAN_MAX_KNOTS], coef[SCARA_PLAN_MAX_COEF];
    double old_best[SCARA_PLAN_MAX_COEF + 1];
    plan_set_coef(pb, s->best);
    if (n_new > SCARA_PLAN_MAX_COEF || !plan_warm_knots(pb, n_new, knots, coef))
    {
        return SCARA_OK;
    }
    plan_basis_keep_t old;
    plan_basis_keep(pb, &old);
    memcpy(old_best, s->best, sizeof(double) * nx_old);
    const double t_old = plan_motion_time(pb, s->best);
    const unsigned old_coarse = s->coarse;
    const unsigned nx = n_new - pb->lo - pb->hi + 1;
    if (!plan_grow(&s->x, nx) || !plan_grow(&s->best, nx) || !plan_grow(&pb->cand, nx) ||
        plan_warm_basis(pb, n_new, knots, coef, s->best) != SCARA_OK)
    {
        return out_of_memory(pb); /* (plan_warm_basis has set the new count: pb is freed whole) */
    }
    /* the optimisation grid of K' coefficients, as prepare makes it */
    s->coarse = 10 * n_new < pb->pr->settings.grid ? 10 * n_new : pb->pr->settings.grid;
    if (plan_set_grid(pb, s->coarse) != SCARA_OK)
    {
        return out_of_memory(pb);
    }
    scara_status_t st = SCARA_OK;
    /* the same v on other grid points: made to hold there first */
    if (isfinite(plan_repair(pb, s->best)))
    {
        unsigned char in[SCARA_PLAN_MAX_COEF];
        plan_warm_changed(pb->p, n_old, old.knots, n_new, knots, PLAN_WARM_MARGIN, in);
        st = plan_polish_set(pb, s->best, in, PLAN_WARM_EVALS, 0, PLAN_POLISH_POWER);
    }
    pb->res->warm_from = n_old;
    pb->res->warm_tf_from = t_old * pb->t_scale;
    if (st == SCARA_OK && to_task_grid(s) && plan_motion_time(pb, s->best) < t_old)
    {
        pb->res->warm_kept = 1;
        return SCARA_OK;
    }
    /* the K plan stands: its basis back (its projected tables are rebuilt for its generation) */
    plan_basis_back(pb, &old);
    memcpy(s->best, old_best, sizeof(double) * nx_old);
    s->coarse = old_coarse;
    if (st != SCARA_OK || plan_set_grid(pb, pb->pr->settings.grid) != SCARA_OK)
    {
        return st != SCARA_OK ? st : out_of_memory(pb);
    }
    return SCARA_OK;
}

static scara_status_t solve_steps(solve_t *s)
{
    plan_t *pb = &s->pb;
    scara_plan_result_t *res = pb->res;
    const scara_plan_settings_t *opts = pb->opts;
    double t_velocity = 0.0;
    scara_status_t st = prepare(s, &t_velocity);
    if (st != SCARA_OK)
    {
        return st;
    }
    res->grid = opts->grid;
    res->dense_grid = opts->grid * opts->dense_factor;
    /* joint speeds alone: a convex problem, solved as such (plan_speed.c) */
    if ((st = start(s, t_velocity)) != SCARA_OK ||
        (st = plan_speed_only(pb) ? plan_speed_solve(pb, s->best) : optimise(s)) != SCARA_OK)
    {
        return st;
    }
    /* the refine at finer knots, where the knots are predicted to lose time (plan_refine.c) */
    if (plan_refine_wanted(pb) &&
        plan_refine(pb, &s->best, &s->x, PLAN_REFINE_INSERT(pb->n_coef)) != SCARA_OK)
    {
        return out_of_memory(pb);
    }
    if (!to_task_grid(s))
    {
        /* the coarse optimum, stretched in time until the task's grid holds (a further solve on
         * the full grid gains < 0.1 % of tf here and costs more than the rest together) */
        plan_fail(res, SCARA_E_NOT_CONVERGED, NAN, "not converged: no feasible stretch on the task's grid");
        return SCARA_E_NOT_CONVERGED;
    }
    if ((st = warm_finer(s)) != SCARA_OK)
    {
        return st;
    }
    int accepted = 0;
    for (unsigned r = 0; r < opts->max_rounds && !accepted; ++r, ++pb->round)
    {
        double viol[SCARA_LIM_COUNT][SCARA_MAX_JOINTS];
        accepted = check_best(s, viol);
        if (!accepted && !tighten_and_resolve(s, viol, &st))
        {
            if (st != SCARA_OK)
            {
                return st;
            }
            break;
        }
    }
    if (!accepted && stretch_for_hold(s))
    {
        double viol[SCARA_LIM_COUNT][SCARA_MAX_JOINTS];
        accepted = check_best(s, viol);
    }
    res->rounds = pb->round;
    res->iterations = pb->evals;
    plan_profile_from(pb, s->best, &res->profile);
    res->max_violation_grid = plan_grid_violation(pb, s->best);
    if (!accepted)
    {
        return not_converged(s);
    }
    res->status = SCARA_OK;
    snprintf(res->message, sizeof res->message, "tf = %.6f s, worst violation on the check grid %.3g %%",
             res->profile.tf, 100.0 * res->max_violation_dense);
    return SCARA_OK;
}

scara_status_t plan_solve_keep(const scara_plan_problem_t *pr, scara_plan_result_t *res, double **table)
{
    if (table != NULL)
    {
        *table = NULL;
    }
    if (res == NULL)
    {
        return SCARA_E_ARG;
    }
    memset(res, 0, sizeof *res);
    res->fail_gamma = NAN;
    if (pr == NULL)
    {
        plan_fail(res, SCARA_E_ARG, NAN, "no problem");
        return SCARA_E_ARG;
    }
    scara_status_t st = check_settings(&pr->settings, res);
    if (st != SCARA_OK)
    {
        return st;
    }
    const double t0 = plan_now_s(), c0 = plan_cpu_s();
    solve_t s;
    memset(&s, 0, sizeof s);
    s.pb.pr = pr;
    s.pb.opts = &pr->settings;
    s.pb.res = res;
    s.pb.gamma_f = pr->path.gamma_f;
    s.keep_table = table != NULL;
    st = solve_steps(&s);
    if (st != SCARA_OK && res->status == SCARA_OK)
    {
        res->status = st; /* a failure never reads as a success (scara_plan_solve_render) */
    }
    res->wall_s = plan_now_s() - t0;
    res->cpu_s = plan_cpu_s() - c0;
    /* the accepted check's table is the plan's only if it was sampled from this very profile */
    if (st == SCARA_OK && table != NULL && s.table != NULL && s.table_prof != NULL &&
        memcmp(s.table_prof, &res->profile, sizeof res->profile) == 0)
    {
        *table = s.table;
        s.table = NULL;
    }
    free(s.table);
    free(s.table_prof);
    free(s.x);
    free(s.best);
    free(s.pb.cand);
    plan_free(&s.pb);
    return st;
}

scara_status_t scara_plan_solve(const scara_plan_problem_t *pr, scara_plan_result_t *res)
{
    return plan_solve_keep(pr, res, NULL);
}
