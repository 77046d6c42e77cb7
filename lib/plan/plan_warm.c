/* plan_warm.c: the phase form's move to a finer basis. The plan at K coefficients is carried
 * to K' > K coefficients on knots that contain the old ones (B-spline knot insertion, Boehm's
 * algorithm: the same v, exactly), the new knots placed in the knot intervals where the
 * predicted loss of the basis is largest (plan_topp_knots' per-interval share, loss_int);
 * SLSQP then moves the new coefficients and their neighbours from a point that is already the
 * K plan (scara_plan_solve's warm_finer). lib/plan/README.md, "Issue 9: warm starts at finer
 * knots (round 7)". */
#include "plan_internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

int plan_warm_knots(plan_t *pb, unsigned n_new, double *knots, double *coef)
{
    const unsigned p = pb->p, n_old = pb->n_coef;
    if (!pb->phase || n_new <= n_old || n_new > SCARA_PLAN_MAX_COEF)
    {
        return 0;
    }
    double li[SCARA_PLAN_MAX_COEF + 1];
    unsigned n = n_old;
    memcpy(knots, pb->knots, sizeof(double) * (n_old + p + 1));
    memcpy(coef, pb->coef, sizeof(double) * n_old);
    /* each current interval's share of the predicted loss: loss_int spread evenly over the
     * intervals of the knots it was predicted for (the same where the knots did not move) */
    for (unsigned j = 0; j < n_old - p; ++j)
    {
        const double a = knots[p + j], b = knots[p + j + 1];
        li[j] = 0.0;
        for (unsigned k = 0; pb->loss_n > p && k < pb->loss_n - p; ++k)
        {
            const double c = pb->loss_knots[p + k], d = pb->loss_knots[p + k + 1];
            const double over = fmin(b, d) - fmax(a, c);
            li[j] += over > 0.0 && d > c ? pb->loss_int[k] * (over == d - c ? 1.0 : over / (d - c)) : 0.0;
        }
    }
    while (n < n_new)
    {
        unsigned bj = 0;
        for (unsigned j = 1; j < n - p; ++j)
        {
            bj = li[j] > li[bj] ? j : bj;
        }
        if (!(li[bj] > 0.0))
        {
            return 0; /* no interval is predicted to lose anything */
        }
        /* interval bj = [knots[p + bj], knots[p + bj + 1]] split at its middle; each half keeps
         * PLAN_WARM_SPLIT of its loss */
        const double u = 0.5 * (knots[p + bj] + knots[p + bj + 1]);
        memmove(&li[bj + 1], &li[bj], sizeof(double) * (n - p - bj));
        li[bj] *= PLAN_WARM_SPLIT;
        li[bj + 1] *= PLAN_WARM_SPLIT;
        plan_insert_knot(&n, p, knots, coef, u);
    }
    return 1;
}

scara_status_t plan_warm_basis(plan_t *pb, unsigned n_new, const double *knots, const double *coef, double *x)
{
    const double z = x[pb->n_free];
    pb->n_coef = n_new;
    pb->n_free = n_new - pb->lo - pb->hi;
    memcpy(pb->knots, knots, sizeof(double) * (n_new + pb->p + 1));
    memcpy(pb->coef, coef, sizeof(double) * n_new);
    for (unsigned i = 0; i < pb->n_free; ++i)
    {
        x[i] = coef[pb->lo + i];
    }
    x[pb->n_free] = z;
    pb->cache_valid = 0;
    pb->gv_valid = 0;
    pb->knot_gen++;
    return plan_grow(&pb->x_cached, pb->n_free + 1) && plan_grow(&pb->x_full, pb->n_free + 1)
               ? SCARA_OK
               : SCARA_E_INTERNAL;
}

void plan_basis_keep(const plan_t *pb, plan_basis_keep_t *keep)
{
    keep->n_coef = pb->n_coef;
    keep->knot_gen = pb->knot_gen;
    memcpy(keep->knots, pb->knots, sizeof(double) * (pb->n_coef + pb->p + 1));
}

void plan_basis_back(plan_t *pb, const plan_basis_keep_t *keep)
{
    pb->n_coef = keep->n_coef;
    pb->n_free = keep->n_coef - pb->lo - pb->hi;
    memcpy(pb->knots, keep->knots, sizeof(double) * (keep->n_coef + pb->p + 1));
    pb->knot_gen = keep->knot_gen;
    pb->cache_valid = 0;
    pb->gv_valid = 0;
}

int plan_grow(double **a, unsigned n)
{
    double *b = realloc(*a, sizeof(double) * n);
    if (b == NULL)
    {
        return 0;
    }
    *a = b;
    return 1;
}

void plan_warm_changed(unsigned p, unsigned n_old, const double *old_knots, unsigned n_new,
                       const double *knots, unsigned margin, unsigned char *in)
{
    unsigned o = 0;
    for (unsigned i = 0; i < n_new; ++i)
    {
        /* the old coefficients' knot runs are in order: advance o to the first that could match */
        while (o < n_old && old_knots[o] < knots[i])
        {
            ++o;
        }
        int same = 0;
        for (unsigned c = o; c < n_old && old_knots[c] == knots[i] && !same; ++c)
        {
            same = memcmp(&old_knots[c], &knots[i], sizeof(double) * (p + 2)) == 0;
        }
        in[i] = !same;
    }
    unsigned char d[SCARA_PLAN_MAX_COEF];
    memcpy(d, in, n_new);
    for (unsigned i = 0; i < n_new; ++i)
    {
        for (unsigned k = 1; k <= margin && d[i]; ++k)
        {
            in[i >= k ? i - k : 0] = 1;
            in[i + k < n_new ? i + k : n_new - 1] = 1;
        }
    }
}
