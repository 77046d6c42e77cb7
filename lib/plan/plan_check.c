/* plan_check.c: what decides success: every limit on a grid dense_factor times finer than the
 * task's, and the table as a drive plays it (each sample held for a period). */
#include "plan_internal.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void plan_profile_from(const plan_t *pb, const double *x, scara_profile_t *prof)
{
    memset(prof, 0, sizeof *prof);
    prof->phase = pb->phase;
    prof->gamma_f = pb->gamma_f;
    prof->degree = pb->p;
    prof->n_coef = pb->n_coef;
    memcpy(prof->knots, pb->knots, sizeof(double) * (pb->n_coef + pb->p + 1));
    const double tscale = x[pb->n_free] * pb->t_scale;
    for (unsigned i = 0; i < pb->n_coef; ++i)
    {
        /* phase: v in 1/s^2; time: gamma in its own unit */
        double c = i >= pb->lo && i < pb->lo + pb->n_free ? x[i - pb->lo] : pb->coef[i];
        prof->coef[i] = pb->phase ? c / (tscale * tscale) : c * pb->gamma_f;
    }
    if (pb->phase)
    {
        plan_phase_times(prof);
    }
    else
    {
        prof->tf = tscale;
    }
}

scara_status_t scara_plan_point(const scara_plan_problem_t *pr, const scara_jpath_t *jpath,
                                const scara_profile_t *profile, double t, scara_plan_point_t *pt)
{
    scara_profile_eval(profile, t, pt->x);
    scara_real_t xr[4] = {pt->x[0], pt->x[1], pt->x[2], pt->x[3]};
    xr[0] = xr[0] < 0 ? 0 : (xr[0] > pr->path.gamma_f ? pr->path.gamma_f : xr[0]);
    return scara_eval_sample(jpath, pr->motors, xr, &pt->sample, NULL);
}

/* scara_plan_point at increasing times through a cursor. */
static scara_status_t plan_point_at(const scara_plan_problem_t *pr, const scara_jpath_t *jpath,
                                    plan_cursor_t *cur, double t, scara_plan_point_t *pt)
{
    plan_cursor_eval(cur, t, pt->x);
    scara_real_t xr[4] = {pt->x[0], pt->x[1], pt->x[2], pt->x[3]};
    xr[0] = xr[0] < 0 ? 0 : (xr[0] > pr->path.gamma_f ? pr->path.gamma_f : xr[0]);
    return scara_eval_sample(jpath, pr->motors, xr, &pt->sample, NULL);
}

/* Peaks, worst violation and binding spans of a profile on a grid of n intervals. Returns the
 * worst violation (|v| / limit - 1) over all limits; per-kind worst in viol[][]. */
double plan_check_dense(plan_t *pb, const scara_profile_t *prof, unsigned n,
                        double viol[SCARA_LIM_COUNT][SCARA_MAX_JOINTS], int record)
{
    const scara_plan_problem_t *pr = pb->pr;
    scara_plan_result_t *res = pb->res;
    const unsigned nj = pr->robot.n_joints;
    double rms[SCARA_MAX_JOINTS] = {0}, worst = -INFINITY;
    double peak[SCARA_LIM_I_RMS][SCARA_MAX_JOINTS] = {{0}}; /* res->peak, kept here while it runs */
    scara_plan_point_t pt;
    /* |value| per joint in the order of scara_limit_kind_t (q from the range's centre) */
    const scara_real_t *const value[SCARA_LIM_I_RMS] = {
        pt.sample.u, pt.sample.i, pt.sample.di, pt.sample.qd, pt.sample.qdd, pt.sample.qddd, pt.sample.q};
    /* the enforced limits (k < SCARA_LIM_I_RMS) in the loop's order, joint by joint: where the
     * value is, the centre it is measured from, the bound, the value from which it binds and
     * whether it can (a one-sided joint range is held as |q - c| <= 1e6 with c far away: no
     * span); the largest |value| / bound - 1 so far and where it was first reached; the open
     * span */
    struct
    {
        const scara_real_t *val;
        double centre, bound, bind_at, r_max, t_max, start, last;
        unsigned k, j, m_max;
        int can_bind, open;
    } lims[SCARA_LIM_I_RMS * SCARA_MAX_JOINTS];
    unsigned n_lims = 0;
    for (unsigned k = 0; k < SCARA_LIM_COUNT; ++k)
    {
        for (unsigned j = 0; j < SCARA_MAX_JOINTS; ++j)
        {
            viol[k][j] = -INFINITY;
            if (record)
            {
                res->peak[k][j] = 0.0;
                res->limit[k][j] = j < nj ? pb->lim.bound[k][j] : SCARA_NO_LIMIT;
            }
        }
    }
    for (unsigned j = 0; j < nj; ++j)
    {
        for (unsigned k = 0; k < SCARA_LIM_I_RMS; ++k)
        {
            const double b = pb->lim.bound[k][j];
            if (isfinite(b))
            {
                lims[n_lims].val = &value[k][j];
                /* |v - 0| is |v| bit for bit (NaN stays NaN) */
                lims[n_lims].centre = k == SCARA_LIM_Q ? pb->lim.centre[j] : 0.0;
                lims[n_lims].bound = b;
                lims[n_lims].bind_at = PLAN_BINDING * b;
                lims[n_lims].r_max = -INFINITY;
                lims[n_lims].t_max = 0.0;
                lims[n_lims].start = 0.0;
                lims[n_lims].last = 0.0;
                lims[n_lims].k = k;
                lims[n_lims].j = j;
                lims[n_lims].m_max = 0;
                lims[n_lims].can_bind =
                    !(k == SCARA_LIM_Q && !(isfinite(pr->limits.q_min[j]) && isfinite(pr->limits.q_max[j])));
                lims[n_lims].open = 0;
                ++n_lims;
            }
        }
    }
    if (record)
    {
        res->n_spans = 0;
    }
    /* time form: uniform in t; phase form: graded in its own coordinate xi (the optimisation
     * grid is too), t by the trapezoid rule on dt = dxi / w, restarted at each node of the
     * profile's sub-table from the profile's own time there (t_sub: the clock of tf and of
     * scara_plan_point; over the whole grid the trapezoid drifted 2 us from it on thesis_spiral),
     * and each point's share of the RMS weighted by its dt / tf */
    double t = 0.0, w_prev = 1.0, dt_max = 0.0;
    unsigned node = 0;
    double *xis = prof->phase ? malloc(sizeof(double) * (n + 1)) : NULL;
    if (prof->phase && xis == NULL)
    {
        return INFINITY;
    }
    plan_cursor_t cur;
    plan_cursor_init(&cur, prof);
    if (prof->phase)
    {
        plan_grid_xi(prof->n_coef, prof->degree, prof->knots, n, xis);
    }
    for (unsigned m = 0; m <= n; ++m)
    {
        double share = 1.0 / n; /* of [0, tf], before the trapezoid's half at the ends */
        if (prof->phase)
        {
            const double xi = xis[m];
            const double dxi = 0.5 * ((m < n ? xis[m + 1] : xi) - (m > 0 ? xis[m - 1] : xi)) *
                               (m == 0 || m == n ? 2.0 : 1.0);
            double pv[4], w[3];
            plan_p7(xi, pv);
            plan_cursor_w(&cur, xi, w);
            plan_phase_x(prof->gamma_f, pv, w[0], w[1], w[2], pt.x, NULL);
            const double t_prev = t;
            double xi_from = m > 0 ? xis[m - 1] : 0.0, t_from = t;
            while (node < prof->n_sub && prof->xi_sub[node + 1] <= xi)
            {
                ++node;
                xi_from = prof->xi_sub[node];
                t_from = prof->t_sub[node];
                w_prev = plan_profile_w0(prof, xi_from);
            }
            t = m == 0 ? 0.0 : t_from + 0.5 * (1.0 / w[0] + 1.0 / w_prev) * (xi - xi_from);
            dt_max = t - t_prev > dt_max ? t - t_prev : dt_max;
            w_prev = w[0];
            share = dxi / (w[0] * prof->tf);
            scara_real_t gamma = pt.x[0] < 0 ? 0 : (pt.x[0] > pb->gamma_f ? pb->gamma_f : pt.x[0]);
            if (scara_proj_sample_values(&pb->jpath, &pb->pm, gamma, pt.x[1], pt.x[2], pt.x[3], &pt.sample) !=
                SCARA_OK)
            {
                free(xis);
                plan_cursor_free(&cur);
                return INFINITY;
            }
        }
        else
        {
            t = prof->tf * m / n;
            dt_max = prof->tf / n;
            if (scara_plan_point(pr, &pb->jpath, prof, t, &pt) != SCARA_OK)
            {
                free(xis);
                plan_cursor_free(&cur);
                return INFINITY;
            }
        }
        const double w_end = (m == 0 || m == n ? 0.5 : 1.0) * share;
        for (unsigned j = 0; j < nj; ++j)
        {
            rms[j] += w_end * pt.sample.i[j] * pt.sample.i[j];
        }
        for (unsigned k = 0; record && k < SCARA_LIM_I_RMS; ++k)
        {
            for (unsigned j = 0; j < nj; ++j)
            {
                /* as fmax: a NaN value leaves the peak */
                const double pk = fabs(value[k][j]);
                peak[k][j] = pk > peak[k][j] ? pk : peak[k][j];
            }
        }
        for (unsigned l = 0; l < n_lims; ++l)
        {
            const double v = fabs(*lims[l].val - lims[l].centre);
            const double r = v / lims[l].bound - 1.0;
            if (r > lims[l].r_max)
            {
                lims[l].r_max = r;
                lims[l].m_max = m;
                lims[l].t_max = t;
            }
            if (!record || !lims[l].can_bind)
            {
                continue;
            }
            const int binding = v >= lims[l].bind_at;
            if (binding && !lims[l].open)
            {
                lims[l].open = 1;
                lims[l].start = t;
            }
            lims[l].last = binding ? t : lims[l].last;
            if (lims[l].open && (!binding || m == n))
            {
                /* from the first to the last binding point: the rows between lie between
                 * binding points whatever the grid's spacing in t (the phase form's is not
                 * uniform) */
                lims[l].open = 0;
                if (res->n_spans < SCARA_PLAN_MAX_SPANS)
                {
                    res->spans[res->n_spans++] = (scara_plan_span_t){(scara_limit_kind_t)lims[l].k, lims[l].j,
                                                                     lims[l].start, lims[l].last};
                }
            }
        }
    }
    free(xis);
    plan_cursor_free(&cur);
    /* the worst: the largest excess, where it is first reached (the first point, then the first
     * limit in the loop's order), as a running maximum over points and limits would leave it */
    unsigned l_worst = n_lims;
    for (unsigned l = 0; l < n_lims; ++l)
    {
        viol[lims[l].k][lims[l].j] = lims[l].r_max;
        if (lims[l].r_max > worst)
        {
            worst = lims[l].r_max;
            l_worst = l;
        }
        else if (l_worst < n_lims && lims[l].r_max == worst && lims[l].m_max < lims[l_worst].m_max)
        {
            l_worst = l;
        }
    }
    if (record)
    {
        res->dense_dt_max = dt_max;
    }
    if (record && l_worst < n_lims)
    {
        res->worst_limit = (scara_limit_kind_t)lims[l_worst].k;
        res->worst_joint = lims[l_worst].j;
        res->worst_t = lims[l_worst].t_max;
    }
    for (unsigned k = 0; record && k < SCARA_LIM_COUNT; ++k)
    {
        for (unsigned j = 0; j < SCARA_MAX_JOINTS; ++j)
        {
            res->excess[k][j] = viol[k][j];
            res->peak[k][j] = k < SCARA_LIM_I_RMS ? peak[k][j] : res->peak[k][j];
        }
    }
    for (unsigned j = 0; j < nj; ++j)
    {
        double b = pb->lim.bound[SCARA_LIM_I_RMS][j];
        if (record)
        {
            res->peak[SCARA_LIM_I_RMS][j] = sqrt(rms[j]);
        }
        if (isfinite(b))
        {
            double r = sqrt(rms[j]) / b - 1.0;
            viol[SCARA_LIM_I_RMS][j] = r;
            if (record)
            {
                res->excess[SCARA_LIM_I_RMS][j] = r;
            }
            if (record && r > worst)
            {
                res->worst_limit = SCARA_LIM_I_RMS;
                res->worst_joint = j;
                res->worst_t = NAN;
            }
            worst = fmax(worst, r);
        }
    }
    return worst;
}

scara_status_t scara_plan_table(const scara_plan_problem_t *pr, const scara_jpath_t *jpath,
                                const scara_profile_t *profile, double period, uint32_t n_samples,
                                double *volts)
{
    /* composite Simpson, SCARA_PLAN_TABLE_SUB sub-intervals: a period in which the motion
     * ramps steeply or stops is averaged correctly; after tf the motion is at rest */
    const unsigned n = pr->robot.n_joints, sub = SCARA_PLAN_TABLE_SUB;
    plan_cursor_t cur;
    plan_cursor_init(&cur, profile);
    double u_end[SCARA_MAX_JOINTS] = {0}; /* U at the end of the last period: the next one's start */
    for (uint32_t k = 0; k < n_samples; ++k)
    {
        double acc[SCARA_MAX_JOINTS] = {0};
        for (unsigned i = 0; i <= sub; ++i)
        {
            double w = (i == 0 || i == sub) ? 1.0 : (i % 2 ? 4.0 : 2.0);
            if (i == 0 && k > 0)
            {
                for (unsigned j = 0; j < n; ++j)
                {
                    acc[j] += w * u_end[j];
                }
                continue;
            }
            scara_plan_point_t pt;
            scara_status_t st = plan_point_at(pr, jpath, &cur, (k + (double)i / sub) * period, &pt);
            if (st != SCARA_OK)
            {
                plan_cursor_free(&cur);
                return st;
            }
            for (unsigned j = 0; j < n; ++j)
            {
                acc[j] += w * pt.sample.u[j];
                u_end[j] = pt.sample.u[j];
            }
        }
        for (unsigned j = 0; j < n; ++j)
        {
            volts[(size_t)j * n_samples + k] = acc[j] / (3.0 * sub);
        }
    }
    plan_cursor_free(&cur);
    return SCARA_OK;
}

double *plan_table_of(const plan_t *pb, const scara_profile_t *prof, uint32_t *ns)
{
    const double dt = pb->pr->settings.table_dt;
    *ns = (uint32_t)ceil(prof->tf / dt - 1e-9);
    const unsigned n = pb->pr->robot.n_joints;
    double *volts = malloc(sizeof(double) * n * (*ns > 0 ? *ns : 1));
    if (volts != NULL && scara_plan_table(pb->pr, &pb->jpath, prof, dt, *ns, volts) != SCARA_OK)
    {
        free(volts);
        volts = NULL;
    }
    return volts;
}

/* A drive holds each sample for a period, so the voltage steps at every sample boundary and
 * the current rate jumps by the step over L. The armature circuit L dI/dt = U - R I - e(t),
 * e = Kb N qd, is integrated exactly across the table (U held, e linear in each period, from
 * the planned joint speeds), and |dI/dt| at both ends of every period must stay within dI_max
 * too. Returns the worst |dI/dt| / dI_max - 1 (-INFINITY if nothing to check); per joint in
 * viol[], the peak rate in peak[] (may be NULL). table (may be NULL): receives the table it
 * checked (scara_plan_table's, heap, the caller frees it; NULL when the check failed to run). */
double plan_check_hold(plan_t *pb, const scara_profile_t *prof, double viol[SCARA_MAX_JOINTS],
                       double peak[SCARA_MAX_JOINTS], plan_hold_hits_t *hits, double **table)
{
    if (table != NULL)
    {
        *table = NULL;
    }
    if (hits != NULL)
    {
        hits->n = 0;
    }
    const scara_plan_problem_t *pr = pb->pr;
    const unsigned n = pr->robot.n_joints;
    const double dt = pr->settings.table_dt;
    uint32_t ns;
    double worst = -INFINITY;
    for (unsigned j = 0; j < n; ++j)
    {
        viol[j] = -INFINITY;
        if (peak != NULL)
        {
            peak[j] = 0.0;
        }
    }
    double *volts = plan_table_of(pb, prof, &ns);
    double *emf = volts != NULL ? malloc(sizeof(double) * n * (ns + 2)) : NULL;
    if (volts == NULL || emf == NULL)
    {
        free(volts);
        free(emf);
        return INFINITY;
    }
    plan_cursor_t cur;
    plan_cursor_init(&cur, prof);
    for (uint32_t k = 0; k <= ns + 1; ++k)
    {
        /* the joint speeds only: qd = q' gamma_d, as scara_eval_sample computes them (the same
         * point as plan_point_at, its refusals included), without the dynamics and without the
         * jet beyond q' (scara_jpath_eval_speed: q' has the bits of the full jet's) */
        double x[4];
        plan_cursor_eval(&cur, k * dt, x);
        const scara_real_t g = x[0] < 0 ? 0 : (x[0] > pr->path.gamma_f ? pr->path.gamma_f : x[0]);
        scara_jgeom_t geom;
        if (!(isfinite(x[0]) && isfinite(x[1]) && isfinite(x[2]) && isfinite(x[3])) ||
            scara_jpath_eval_speed(&pb->jpath, g, &geom) != SCARA_OK)
        {
            plan_cursor_free(&cur);
            free(volts);
            free(emf);
            return INFINITY;
        }
        for (unsigned j = 0; j < n; ++j)
        {
            const scara_real_t qd = geom.q[1][j] * (scara_real_t)x[1];
            emf[(size_t)j * (ns + 2) + k] = pr->motors[j].kb * pr->motors[j].gear * qd;
        }
    }
    plan_cursor_free(&cur);
    for (unsigned j = 0; j < n; ++j)
    {
        const scara_motor_t *m = &pr->motors[j];
        const double b = pb->lim.bound[SCARA_LIM_DI][j];
        if (!(m->l > 0.0))
        {
            continue; /* no inductance: the current follows the voltage, no rate to bound */
        }
        const double a = m->r / m->l, decay = exp(-a * dt);
        double i0 = 0.0, rate_max = 0.0; /* at rest before the table */
        for (uint32_t k = 0; k <= ns; ++k)
        {
            /* period k (k = ns: the first period after the table, at 0 V) */
            const double u = k < ns ? volts[(size_t)j * ns + k] : 0.0;
            const double e0 = emf[(size_t)j * (ns + 2) + k], e1 = emf[(size_t)j * (ns + 2) + k + 1];
            const double slope = (e1 - e0) / dt;
            /* particular solution for linear e: ip(t) = (u - e(t)) / R + slope L / R^2 */
            const double ip0 = (u - e0) / m->r + slope * m->l / (m->r * m->r);
            const double ip1 = (u - e1) / m->r + slope * m->l / (m->r * m->r);
            const double rate0 = (u - e0 - m->r * i0) / m->l;
            const double i1 = ip1 + (i0 - ip0) * decay;
            const double rate1 = -slope / m->r - a * (i0 - ip0) * decay;
            const double rate = plan_fmax(fabs(rate0), fabs(rate1));
            if (hits != NULL && rate > b && hits->n < PLAN_MAX_HOLD_HITS)
            {
                hits->t[hits->n] = k * dt;
                hits->joint[hits->n] = j;
                hits->excess[hits->n++] = rate / b - 1.0;
            }
            rate_max = plan_fmax(rate_max, rate);
            i0 = i1;
        }
        if (peak != NULL)
        {
            peak[j] = rate_max;
        }
        if (isfinite(b))
        {
            viol[j] = rate_max / b - 1.0;
            worst = fmax(worst, viol[j]);
        }
    }
    if (table != NULL)
    {
        *table = volts;
        volts = NULL;
    }
    free(volts);
    free(emf);
    return worst;
}

/* ---- caps on the smooth dI where the held table needs them (phase form) ---- */

void plan_apply_caps(plan_t *pb)
{
    for (unsigned j = 0; j < SCARA_MAX_JOINTS; ++j)
    {
        if (pb->di_local[j] == NULL)
        {
            continue;
        }
        for (unsigned m = 0; m < pb->n_pts; ++m)
        {
            pb->di_local[j][m] = 1.0;
        }
    }
    for (unsigned c = 0; c < pb->n_caps; ++c)
    {
        double *loc = pb->di_local[pb->caps[c].joint];
        if (loc == NULL)
        {
            continue;
        }
        const unsigned m0 = plan_grid_index(pb, pb->caps[c].xi0), m1 = plan_grid_index(pb, pb->caps[c].xi1);
        for (unsigned m = m0 > 0 ? m0 - 1 : 0; m <= m1 && m < pb->n_pts; ++m)
        {
            loc[m] = fmin(loc[m], pb->caps[c].factor);
        }
    }
}

void plan_cap_di(plan_t *pb, const double *x, const plan_hold_hits_t *hits, double dt)
{
    const double tol = pb->opts->tolerance;
    (void)plan_grid_violation(pb, x); /* the held rates and times at every grid point */
    for (unsigned h = 0; h < hits->n && pb->n_caps < PLAN_MAX_CAPS; ++h)
    {
        /* the grid's held rate near the boundary (within a period or so) missed the table's by
         * the excess: cap it there, flat, below its present peak by that excess; the cap is
         * kept in xi, so that every grid sees it */
        const unsigned j = hits->joint[h];
        if (pb->hold_a[j] == NULL)
        {
            continue;
        }
        const double b = plan_bound(pb, SCARA_LIM_DI, j);
        double peak = 0.0, xi0 = 2.0, xi1 = -1.0;
        for (unsigned m = 0; m < pb->n_pts; ++m)
        {
            if (fabs(pb->tm[m] - hits->t[h]) <= 1.5 * dt)
            {
                peak = fmax(peak, fmax(fabs(pb->hold_a[j][m]), fabs(pb->hold_b[j][m])) / b);
                xi0 = fmin(xi0, pb->xi[m]);
                xi1 = fmax(xi1, pb->xi[m]);
            }
        }
        if (!(xi1 >= xi0))
        {
            continue;
        }
        pb->caps[pb->n_caps++] =
            (plan_cap_t){j, xi0, xi1, fmax(0.2, fmin(peak, 1.0) / (1.0 + hits->excess[h] + 0.5 * tol))};
    }
    plan_apply_caps(pb);
}
