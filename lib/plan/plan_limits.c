/* plan_limits.c: the limit kinds of model.md sec. 6, their bounds (with the drive's headroom)
 * and the value each applies to. */
#include "plan_internal.h"

#include <math.h>

const char *scara_limit_str(scara_limit_kind_t kind)
{
    static const char *const names[SCARA_LIM_COUNT] = {"U", "I", "dI", "qd", "qdd", "qddd", "q", "I_rms"};
    return (unsigned)kind < SCARA_LIM_COUNT ? names[kind] : "?";
}

double plan_limit_value(const scara_sample_t *smp, scara_limit_kind_t kind, unsigned j, double centre)
{
    switch (kind)
    {
    case SCARA_LIM_U:
        return smp->u[j];
    case SCARA_LIM_I:
        return smp->i[j];
    case SCARA_LIM_DI:
        return smp->di[j];
    case SCARA_LIM_QD:
        return smp->qd[j];
    case SCARA_LIM_QDD:
        return smp->qdd[j];
    case SCARA_LIM_QDDD:
        return smp->qddd[j];
    case SCARA_LIM_Q:
        return smp->q[j] - centre;
    case SCARA_LIM_I_RMS:
    case SCARA_LIM_COUNT:
        break;
    }
    return 0.0;
}

const scara_real_t *plan_limit_grad(const scara_sample_grad_t *g, scara_limit_kind_t kind, unsigned j)
{
    switch (kind)
    {
    case SCARA_LIM_U:
        return g->u[j];
    case SCARA_LIM_I:
        return g->i[j];
    case SCARA_LIM_DI:
        return g->di[j];
    case SCARA_LIM_QD:
        return g->qd[j];
    case SCARA_LIM_QDD:
        return g->qdd[j];
    case SCARA_LIM_QDDD:
        return g->qddd[j];
    case SCARA_LIM_Q:
        return g->q[j];
    case SCARA_LIM_I_RMS:
    case SCARA_LIM_COUNT:
        break;
    }
    return g->u[j];
}

void plan_problem_limits(const scara_plan_problem_t *pr, plan_limits_t *lim)
{
    const scara_limits_t *l = &pr->limits;
    for (unsigned j = 0; j < SCARA_MAX_JOINTS; ++j)
    {
        /* the headroom is left to the drive's feedback loop */
        lim->bound[SCARA_LIM_U][j] = l->u_max[j] * (1.0 - pr->settings.u_headroom);
        lim->bound[SCARA_LIM_I][j] = l->i_max[j] * (1.0 - pr->settings.i_headroom);
        lim->bound[SCARA_LIM_DI][j] = l->di_max[j];
        lim->bound[SCARA_LIM_QD][j] = l->qd_max[j];
        lim->bound[SCARA_LIM_QDD][j] = l->qdd_max[j];
        lim->bound[SCARA_LIM_QDDD][j] = l->qddd_max[j];
        lim->bound[SCARA_LIM_I_RMS][j] = l->i_rms_max[j];
        double lo = l->q_min[j], hi = l->q_max[j];
        if (isfinite(lo) && isfinite(hi))
        {
            lim->centre[j] = 0.5 * (lo + hi);
            lim->bound[SCARA_LIM_Q][j] = 0.5 * (hi - lo);
        }
        else if (isfinite(hi) || isfinite(lo))
        {
            /* one-sided: |q - c| <= b with c far on the open side (b = 1e6 rad or m) */
            lim->bound[SCARA_LIM_Q][j] = 1e6;
            lim->centre[j] = isfinite(hi) ? hi - 1e6 : lo + 1e6;
        }
        else
        {
            lim->bound[SCARA_LIM_Q][j] = SCARA_NO_LIMIT;
            lim->centre[j] = 0.0;
        }
    }
}
