/* plan_gap.c: a plan's gap to its own K -> infinity extrapolation (scara_plan.h). */
#include "plan_internal.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define PLAN_GAP_MIN_ORDER 1.0 /* the smallest order p taken for a power law */

/* (K0^-p - K1^-p) / (K1^-p - K2^-p): the ratio of successive differences of the model. */
static double diff_ratio(const unsigned k[3], double p)
{
    const double a = pow(k[0], -p), b = pow(k[1], -p), c = pow(k[2], -p);
    return (a - b) / (b - c);
}

scara_status_t scara_plan_gap(const scara_plan_problem_t *problem, scara_plan_gap_t *gap)
{
    if (gap == NULL)
    {
        return SCARA_E_ARG;
    }
    memset(gap, 0, sizeof *gap);
    gap->tf_inf = gap->tf_fit = gap->p = gap->c = gap->gap = NAN;
    if (problem == NULL || problem->settings.method != SCARA_METHOD_AUTO)
    {
        gap->status = SCARA_E_ARG;
        snprintf(gap->message, sizeof gap->message, "the gap is defined for the auto method");
        return gap->status;
    }
    scara_plan_problem_t *pr = malloc(sizeof *pr);
    scara_plan_result_t *res = malloc(sizeof *res);
    if (pr == NULL || res == NULL)
    {
        free(pr);
        free(res);
        gap->status = SCARA_E_INTERNAL;
        snprintf(gap->message, sizeof gap->message, "out of memory");
        return gap->status;
    }
    /* joint speeds and ranges alone: the infimum in closed form, from the planner's path scan */
    gap->infimum = plan_first_order_only(problem);
    double infimum = NAN;
    if (gap->infimum)
    {
        scara_jpath_t *jp = malloc(sizeof *jp);
        scara_plan_path_info_t info;
        snprintf(info.message, sizeof info.message, "out of memory");
        const scara_status_t st =
            jp != NULL ? scara_plan_path_analyse(problem, SCARA_PLAN_PATH_SCAN, jp, &info) : SCARA_E_INTERNAL;
        free(jp);
        if (st != SCARA_OK)
        {
            free(pr);
            free(res);
            gap->status = st;
            snprintf(gap->message, sizeof gap->message, "%s", info.message);
            return st;
        }
        infimum = info.t_velocity;
    }
    /* the levels start from the count the default plan uses, each planned with exactly its own */
    unsigned k0 = problem->settings.control_points;
    if (!problem->settings.control_points_fixed)
    {
        const scara_status_t st = scara_plan_control_points(problem, &k0, NULL);
        if (st != SCARA_OK)
        {
            free(pr);
            free(res);
            gap->status = st;
            snprintf(gap->message, sizeof gap->message, "the number of coefficients: %s",
                     scara_status_str(st));
            return st;
        }
    }
    const unsigned levels[SCARA_PLAN_GAP_LEVELS] = {k0, (4 * k0 + 1) / 3, (5 * k0 + 1) / 3};
    gap->status = SCARA_OK;
    for (unsigned l = 0; l < SCARA_PLAN_GAP_LEVELS; ++l)
    {
        *pr = *problem;
        pr->settings.control_points = levels[l] < SCARA_PLAN_MAX_COEF ? levels[l] : SCARA_PLAN_MAX_COEF;
        pr->settings.control_points_fixed = 1;
        pr->settings.progress = NULL;
        gap->k[l] = pr->settings.control_points;
        scara_status_t st = scara_plan_solve(pr, res);
        gap->wall_s[l] = res->wall_s;
        if (st != SCARA_OK)
        {
            gap->status = st;
            snprintf(gap->message, sizeof gap->message, "K = %u: %s", gap->k[l], res->message);
            free(pr);
            free(res);
            return st;
        }
        gap->tf[l] = res->profile.tf;
    }
    free(pr);
    free(res);
    const double d1 = gap->tf[0] - gap->tf[1], d2 = gap->tf[1] - gap->tf[2];
    gap->monotone = d1 > 0.0 && d2 > 0.0;
    if (gap->monotone)
    {
        /* p from the ratio of the differences (bisection: the ratio falls monotonically from
         * (K1 - K0)/(K2 - K1)-like values at p -> 0 to infinity at large p), then C and tf_inf */
        const double want = d1 / d2;
        double lo = 0.05, hi = 12.0;
        if ((diff_ratio(gap->k, lo) - want) * (diff_ratio(gap->k, hi) - want) < 0.0)
        {
            for (int it = 0; it < 200; ++it)
            {
                const double mid = 0.5 * (lo + hi);
                if ((diff_ratio(gap->k, lo) - want) * (diff_ratio(gap->k, mid) - want) > 0.0)
                {
                    lo = mid;
                }
                else
                {
                    hi = mid;
                }
            }
            gap->p = 0.5 * (lo + hi);
            gap->c = d2 / (pow(gap->k[1], -gap->p) - pow(gap->k[2], -gap->p));
            gap->tf_inf = gap->tf[2] - gap->c * pow(gap->k[2], -gap->p);
            /* slower than 1 / K is not convergence of a smooth basis but noise of the solver
             * between nearly equal levels: no extrapolation from it */
            gap->monotone = gap->p >= PLAN_GAP_MIN_ORDER;
        }
        else
        {
            gap->monotone = 0; /* no power law through the three */
        }
    }
    if (!gap->monotone)
    {
        /* not a power law: the shortest level stands for the optimum (the gap is then a lower
         * bound of the true one) */
        gap->tf_inf = fmin(gap->tf[0], fmin(gap->tf[1], gap->tf[2]));
    }
    gap->tf_fit = gap->tf_inf;
    if (gap->infimum)
    {
        gap->tf_inf = infimum;
    }
    gap->gap = gap->tf[0] / gap->tf_inf - 1.0;
    snprintf(gap->message, sizeof gap->message, "gap %+.3f %% to t_f(K -> inf) = %.6f s%s", 100.0 * gap->gap,
             gap->tf_inf,
             gap->infimum    ? " (joint speeds alone: the infimum, int max_j |q_j'| / qd_max_j dgamma)"
             : gap->monotone ? ""
                             : " (not a power law in K: the shortest level)");
    return SCARA_OK;
}
