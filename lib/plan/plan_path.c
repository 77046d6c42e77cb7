/* plan_path.c: the path analysis and the static-feasibility check (scara_plan.h), computed
 * once here for the planner, scara-info and scara-table-from-profile. */
#include "plan_internal.h"

#include "scara_dyn.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#define MOVES 1e-6 /* |dq/dgamma| above this: the joint moves (rad or m per unit of gamma) */

scara_status_t scara_plan_path_analyse(const scara_plan_problem_t *pr, unsigned n_scan, scara_jpath_t *jpath,
                                       scara_plan_path_info_t *info)
{
    if (info == NULL)
    {
        return SCARA_E_ARG;
    }
    memset(info, 0, sizeof *info);
    info->fail_gamma = NAN;
    info->n_scan = n_scan;
    if (pr == NULL || jpath == NULL || n_scan < 2)
    {
        info->status = SCARA_E_ARG;
        snprintf(info->message, sizeof info->message, "path analysis: no problem, or fewer than 2 intervals");
        return info->status;
    }
    scara_real_t where = 0;
    scara_status_t st = scara_jpath_init(jpath, &pr->robot, &pr->path, &where);
    double gamma = (double)where;
    const unsigned n = pr->robot.n_joints;
    const double gf = pr->path.gamma_f;
    for (unsigned j = 0; j < SCARA_MAX_JOINTS; ++j)
    {
        info->q_min[j] = INFINITY;
        info->q_max[j] = -INFINITY;
        info->first_move[j] = NAN;
    }
    info->min_abs_sin_q2 = INFINITY;
    double prev = 0.0;
    for (unsigned k = 0; k <= n_scan && st == SCARA_OK; ++k)
    {
        gamma = gf * k / n_scan;
        scara_jgeom_t geo;
        st = scara_jpath_eval_speed(jpath, gamma, &geo); /* reads q, q' and sin q2 only */
        if (st != SCARA_OK)
        {
            break;
        }
        double rate = 0.0; /* dt/dgamma at the joint-speed limits */
        for (unsigned j = 0; j < n; ++j)
        {
            const double dq = fabs(geo.q[1][j]);
            info->q_min[j] = fmin(info->q_min[j], geo.q[0][j]);
            info->q_max[j] = fmax(info->q_max[j], geo.q[0][j]);
            info->dq_max[j] = fmax(info->dq_max[j], dq);
            if (dq > MOVES && isnan(info->first_move[j]))
            {
                info->first_move[j] = gamma;
            }
            if (isfinite(pr->limits.qd_max[j]))
            {
                rate = fmax(rate, dq / pr->limits.qd_max[j]);
            }
        }
        if (fabs(geo.sin_q2) < info->min_abs_sin_q2)
        {
            info->min_abs_sin_q2 = fabs(geo.sin_q2);
            info->gamma_min_sin_q2 = gamma;
        }
        info->t_velocity += k > 0 ? 0.5 * (rate + prev) * gf / n_scan : 0.0;
        prev = rate;
    }
    if (st != SCARA_OK)
    {
        info->status = st;
        info->fail_gamma = gamma;
        snprintf(info->message, sizeof info->message, "path refused at gamma = %.6f: %s", gamma,
                 scara_status_str(st));
        return st;
    }
    info->min_reach = jpath->min_reach;
    info->max_reach = jpath->max_reach;
    info->status = SCARA_OK;
    return SCARA_OK;
}

static scara_status_t infeasible(scara_plan_static_t *out, double gamma, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

static scara_status_t infeasible(scara_plan_static_t *out, double gamma, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(out->message, sizeof out->message, fmt, ap);
    va_end(ap);
    out->fail_gamma = gamma;
    out->status = SCARA_E_INFEASIBLE;
    return out->status;
}

/* Joint j's range against the path's (info, on its scan): the time law cannot change where the
 * path goes. The excess allowed is the one tolerance of the half-width of a two-sided range (as
 * the checks read it) or of the joint's travel along the path for a one-sided one. Where it is
 * exceeded, the first scan point over it is named. */
static scara_status_t out_of_range(const scara_plan_problem_t *pr, const scara_jpath_t *jpath,
                                   const scara_plan_path_info_t *info, unsigned j, scara_plan_static_t *out)
{
    const double lo = pr->limits.q_min[j], hi = pr->limits.q_max[j];
    const double scale = isfinite(lo) && isfinite(hi) ? 0.5 * (hi - lo) : info->q_max[j] - info->q_min[j];
    const double slack = pr->settings.tolerance * scale;
    if (!(info->q_max[j] > hi + slack || info->q_min[j] < lo - slack))
    {
        return SCARA_OK;
    }
    for (unsigned k = 0; k <= info->n_scan; ++k)
    {
        const double gamma = pr->path.gamma_f * k / info->n_scan;
        scara_jgeom_t geo;
        if (scara_jpath_eval_speed(jpath, gamma, &geo) != SCARA_OK)
        {
            break;
        }
        const double q = geo.q[0][j];
        if (q > hi + slack || q < lo - slack)
        {
            const int rev = !(pr->robot.model == SCARA_MODEL_RRP && j == 2);
            return infeasible(
                out, gamma,
                "infeasible: the path leaves the range of joint %u: q = %.6g %s at gamma = %.4f, "
                "%s %s = %.6g %s (the range holds whatever the timing)",
                j + 1, q, rev ? "rad" : "m", gamma, q > hi ? "over" : "under", q > hi ? "q_max" : "q_min",
                q > hi ? hi : lo, rev ? "rad" : "m");
        }
    }
    return infeasible(out, NAN, "infeasible: the path leaves the range of joint %u (q from %.6g to %.6g)",
                      j + 1, info->q_min[j], info->q_max[j]);
}

scara_status_t scara_plan_static_check(const scara_plan_problem_t *pr, const scara_jpath_t *jpath,
                                       const scara_plan_path_info_t *info, scara_plan_static_t *out)
{
    if (out == NULL)
    {
        return SCARA_E_ARG;
    }
    memset(out, 0, sizeof *out);
    out->fail_gamma = NAN;
    if (pr == NULL || jpath == NULL || info == NULL || info->status != SCARA_OK)
    {
        out->status = SCARA_E_ARG;
        snprintf(out->message, sizeof out->message, "static check: no analysed path");
        return out->status;
    }
    const scara_robot_t *rb = &pr->robot;
    scara_jgeom_t g0;
    (void)scara_jpath_eval(jpath, 0.0, &g0);
    scara_real_t grav[SCARA_MAX_JOINTS];
    scara_dyn_gravity(rb, g0.q[0], grav);
    for (unsigned j = 0; j < rb->n_joints; ++j)
    {
        const double nkt = pr->motors[j].gear * pr->motors[j].kt;
        out->hold_torque[j] = grav[j];
        out->hold_current[j] = fabs(grav[j]) / nkt;
        out->breakaway_torque[j] = fabs(grav[j]) + rb->fs[j];
        out->breakaway_current[j] = out->breakaway_torque[j] / nkt;
    }
    out->status = SCARA_OK;
    for (unsigned j = 0; j < rb->n_joints; ++j)
    {
        if (out_of_range(pr, jpath, info, j, out) != SCARA_OK)
        {
            return out->status;
        }
    }
    for (unsigned j = 0; j < rb->n_joints; ++j)
    {
        const double hold = out->hold_current[j], brk = out->breakaway_current[j];
        const double i_max = pr->limits.i_max[j] * (1.0 - pr->settings.i_headroom);
        const double u_max = pr->limits.u_max[j] * (1.0 - pr->settings.u_headroom);
        const double first = info->first_move[j];
        if (hold > i_max || hold > pr->limits.i_rms_max[j])
        {
            return infeasible(
                out, 0.0, "infeasible: joint %u needs %.4g A to hold against gravity, more than %s = %.4g A",
                j + 1, hold, hold > i_max ? "I_max" : "I_rms_max",
                hold > i_max ? i_max : pr->limits.i_rms_max[j]);
        }
        if (isnan(first))
        {
            continue; /* the joint never moves: only holding counts */
        }
        if (brk > i_max)
        {
            return infeasible(
                out, first,
                "infeasible: joint %u must move (from gamma = %.4f) but Coulomb friction %.4g N m needs "
                "%.4g A, more than I_max = %.4g A",
                j + 1, first, (double)rb->fs[j], brk, i_max);
        }
        if (pr->motors[j].r * brk > u_max)
        {
            return infeasible(
                out, first,
                "infeasible: joint %u must move (from gamma = %.4f) but overcoming Coulomb friction takes "
                "R I = %.4g V, more than U_max = %.4g V",
                j + 1, first, pr->motors[j].r * brk, u_max);
        }
    }
    return SCARA_OK;
}
