/* plan_refine.c: the refine after SLSQP (issue 9, round 7; lib/plan/README.md "Issue 9: the
 * refine (round 7)").
 *
 * SLSQP's plan at K coefficients is put on a finer basis (knots inserted by Boehm's algorithm,
 * The NURBS Book A5.1: the same v exactly, so the start is the SLSQP plan itself), then improved
 * by sequential convex steps (REFINE_ITERS of them): every (limit, grid point) constraint and
 * the RMS currents linearised at the current point (each point's row depends on the p + 1
 * coefficients under it, the held rates' and RMS rows on more), the exact convex objective
 * tf = z t_scale int dxi / sqrt(v) kept, a relative box around the point as trust region; that
 * subproblem is solved by a log-barrier Newton method (as plan_speed.c's; the Hessian stored
 * dense, n <= 200, and factored within its band). A step's point is stretched in time until the
 * grid holds (plan_feasible_z) and kept only if faster than the plan before; otherwise the box
 * shrinks. If nothing was kept, the knots and the plan before the refine are restored exactly. */
#include "plan_internal.h"

#include <stdlib.h>
#include <string.h>

/* a row is left out of the subproblem when its linearisation cannot come within this of its
 * limit anywhere in the box (value - 1 + sum_i |a_i| box_i < -REFINE_ROW_REACH; rows of
 * third order in the motion move by far more than the box: v'' of neighbouring coefficients) */
#define REFINE_ROW_REACH  0.05
/* a linearised row may exceed its limit by this much (relative) in the subproblem, so that a
 * point on its limit is strictly inside; the stretch in time takes the excess back */
#define REFINE_ROW_SLACK  1e-6
#define REFINE_BOX0       0.03 /* the trust region: |dc_i| <= box c_i */
/* one step: a second gained 0.026 % on thesis_spiral_torque for +11 % of its instructions
 * (README, round 7); with more, the box grows x1.5 after a kept step up to REFINE_BOX_MAX and
 * shrinks x0.3 after a refused one down to REFINE_BOX_MIN, and they stop once a kept step gains
 * less than REFINE_GAIN of tf */
#define REFINE_ITERS      1u
#define REFINE_BOX_MIN    2e-3
#define REFINE_BOX_MAX    0.2
#define REFINE_GAIN       2e-5
#define REFINE_NEWTON_GAP 3e-5 /* barrier: relative duality gap of a subproblem */
#define REFINE_T_STEP     30.0 /* barrier: t's factor per centring */
#define REFINE_LOG_CHUNK  8u   /* barrier: logarithms taken of products of this many slacks */

typedef struct
{
    unsigned lo, hi; /* nonzero columns [lo, hi) of the row's gradient */
    double r;        /* right-hand side: a . d <= r */
    const double *a; /* the gradient's columns lo .. hi - 1 */
} refine_row_t;

typedef struct
{
    plan_t *pb;
    unsigned n, n_rows;
    const double *c0;  /* linearisation point (the objective's points are the grid's) */
    const double *box; /* half widths */
    refine_row_t *rows;
} refine_sub_t;

/* T(c0 + d) / (z t_scale) on the grid (trapezoid, as phase_b), INFINITY where v <= 0;
 * with g / h (may be NULL) its gradient and Hessian (dense, lower triangle) scaled by t, added. */
static double sub_obj(const refine_sub_t *s, const double *d, double t, double *g, double *h)
{
    const plan_t *pb = s->pb;
    const unsigned p1 = pb->p + 1, n = s->n;
    double T = 0.0;
    for (unsigned m = 0; m < pb->n_pts; ++m)
    {
        const double *nb = &pb->ders[(size_t)m * PLAN_ORDERS * p1];
        const unsigned first = pb->span[m] - pb->p;
        double v = 0.0;
        for (unsigned j = 0; j < p1; ++j)
        {
            v += nb[j] * (s->c0[first + j] + d[first + j]);
        }
        if (!(v > 0.0))
        {
            return INFINITY;
        }
        const double iv = 1.0 / sqrt(v), wt = pb->weight[m];
        T += wt * iv;
        if (g != NULL)
        {
            const double g1 = -0.5 * t * wt * iv / v, h1 = 0.75 * t * wt * iv / (v * v);
            for (unsigned a = 0; a < p1; ++a)
            {
                g[first + a] += g1 * nb[a];
                for (unsigned b = 0; b <= a; ++b)
                {
                    h[(size_t)(first + a) * n + first + b] += h1 * nb[a] * nb[b];
                }
            }
        }
    }
    return T;
}

static double row_dot(const refine_row_t *r, const double *d)
{
    double s = 0.0;
    for (unsigned i = r->lo; i < r->hi; ++i)
    {
        s += r->a[i - r->lo] * d[i];
    }
    return s;
}

/* phi = t T - sum log(r - a.d) - sum log(box^2 - d^2); INFINITY outside. */
static double sub_phi(const refine_sub_t *s, const double *d, double t)
{
    /* the logarithms of products of REFINE_LOG_CHUNK factors (each in (0, 1e3]: no underflow
     * or overflow of the product before the log) */
    double bar = 0.0, prod = 1.0;
    unsigned in_prod = 0;
    for (unsigned i = 0; i < s->n; ++i)
    {
        const double q = s->box[i] * s->box[i] - d[i] * d[i];
        if (!(q > 0.0))
        {
            return INFINITY;
        }
        bar -= log(q);
    }
    for (unsigned k = 0; k < s->n_rows; ++k)
    {
        const double sl = s->rows[k].r - row_dot(&s->rows[k], d);
        if (!(sl > 0.0))
        {
            return INFINITY;
        }
        prod *= sl;
        if (++in_prod == REFINE_LOG_CHUNK)
        {
            bar -= log(prod);
            prod = 1.0;
            in_prod = 0;
        }
    }
    bar -= log(prod);
    const double T = sub_obj(s, d, 0.0, NULL, NULL);
    return isfinite(T) ? t * T + bar : (double)INFINITY;
}

/* The subproblem by barrier Newton from d (strictly inside); d receives the step. Returns the
 * Newton steps taken. */
static unsigned sub_solve(const refine_sub_t *s, double *d)
{
    const unsigned n = s->n;
    double *g = malloc(sizeof(double) * ((size_t)n * n + 3 * n));
    if (g == NULL)
    {
        return 0;
    }
    double *h = g + n, *dn = h + (size_t)n * n, *dt = dn + n;
    const double T0 = sub_obj(s, d, 0.0, NULL, NULL);
    const double m_all = (double)(s->n_rows + 2 * n);
    double t = m_all / fmax(T0, 1e-300) * 1e2;
    /* the Hessian's half bandwidth: the objective's p, and each row's width */
    unsigned bw = s->pb->p;
    for (unsigned k = 0; k < s->n_rows; ++k)
    {
        bw = s->rows[k].hi - s->rows[k].lo - 1 > bw ? s->rows[k].hi - s->rows[k].lo - 1 : bw;
    }
    unsigned steps = 0;
    for (unsigned outer = 0; outer < 30; ++outer)
    {
        for (unsigned inner = 0; inner < 60; ++inner)
        {
            memset(g, 0, sizeof(double) * n);
            memset(h, 0, sizeof(double) * (size_t)n * n);
            (void)sub_obj(s, d, t, g, h);
            for (unsigned i = 0; i < n; ++i)
            {
                /* -log(b^2 - d^2) */
                const double q = s->box[i] * s->box[i] - d[i] * d[i];
                g[i] += 2.0 * d[i] / q;
                h[(size_t)i * n + i] += 2.0 / q + 4.0 * d[i] * d[i] / (q * q);
            }
            for (unsigned k = 0; k < s->n_rows; ++k)
            {
                const refine_row_t *r = &s->rows[k];
                const double is = 1.0 / (r->r - row_dot(r, d));
                for (unsigned a = r->lo; a < r->hi; ++a)
                {
                    const double fa = is * r->a[a - r->lo];
                    g[a] += fa;
                    for (unsigned b = r->lo; b <= a; ++b)
                    {
                        h[(size_t)a * n + b] += fa * is * r->a[b - r->lo];
                    }
                }
            }
            for (unsigned i = 0; i < n; ++i)
            {
                dn[i] = -g[i];
            }
            if (!plan_band_solve(n, bw, h, dn))
            {
                break;
            }
            double lam2 = 0.0;
            for (unsigned i = 0; i < n; ++i)
            {
                lam2 -= g[i] * dn[i];
            }
            ++steps;
            const double f0 = sub_phi(s, d, t);
            if (!(lam2 > fmax(1e-8, 1e-13 * fabs(f0))))
            {
                break;
            }
            double alpha = 1.0;
            int moved = 0;
            for (unsigned ls = 0; ls < 40 && !moved; ++ls, alpha *= 0.5)
            {
                for (unsigned i = 0; i < n; ++i)
                {
                    dt[i] = d[i] + alpha * dn[i];
                }
                moved = sub_phi(s, dt, t) <= f0 - 0.25 * alpha * lam2;
            }
            if (!moved)
            {
                break;
            }
            memcpy(d, dt, sizeof(double) * n);
            if (lam2 < 1e-6)
            {
                break;
            }
        }
        const double T = sub_obj(s, d, 0.0, NULL, NULL);
        if (m_all / t < REFINE_NEWTON_GAP * T)
        {
            break;
        }
        t *= REFINE_T_STEP;
    }
    free(g);
    return steps;
}

/* The subproblem's rows from the point values val (ratio - 1, per (group, point) pair, then
 * the RMS rows) and their gradients gr (rows of nx, nonzero in [rlo, rhi)). Per group and grid
 * point: the parabola through the point and its neighbours at REFINE_NS (>= 2) offsets evenly in
 * [-1/2, 1/2] of a grid interval and at its vertex at the linearisation point (each a linear
 * combination of the three points' values), so that the rows bound the continuous maximum
 * between the points the way the grid's check reads it (block_peak's parabola), and not only the
 * points (a linearised optimum rides its limits at the points and overshoots between them).
 * Rows that cannot come within REFINE_ROW_REACH of their limit in the box are left out (reach:
 * each row's largest linearised value in the box). Returns the row count (UINT32_MAX: out of
 * memory). */
#define REFINE_NS 2u
static unsigned build_rows(const plan_t *pb, const double *reach, unsigned m_con, unsigned nx,
                           const double *val, const double *gr, const unsigned *rlo, const unsigned *rhi,
                           refine_row_t **rows, double **pool)
{
    const unsigned np = pb->n_pts;
    size_t need = 0, nrow = 0;
    for (int pass = 0; pass < 2; ++pass)
    {
        size_t at = 0;
        unsigned nr = 0;
        for (unsigned gi = 0; gi < pb->n_groups; ++gi)
        {
            for (unsigned m = 0; m < np; ++m)
            {
                const unsigned k = gi * np + m;
                const unsigned k0 = m > 0 ? k - 1 : k, k2 = m + 1 < np ? k + 1 : k;
                /* reachable: a point's linearisation, or the parabola's largest value in
                 * [-1/2, 1/2] (at the ends of the path the points can be far below it) moved
                 * by the most any of the three can move (its weights sum to at most 1.25) */
                const double pb1 = 0.5 * (val[k2] - val[k0]), pc2 = 0.5 * (val[k2] + val[k0]) - val[k];
                const double ps = pc2 < 0.0 ? -pb1 / (2.0 * pc2) : 2.0;
                const double par =
                    fabs(ps) < 0.5 ? val[k] - pb1 * pb1 / (4.0 * pc2) : val[k] + 0.5 * fabs(pb1) + 0.25 * pc2;
                const double mv = fmax(reach[k] - val[k], fmax(reach[k0] - val[k0], reach[k2] - val[k2]));
                const double top = fmax(fmax(reach[k], fmax(reach[k0], reach[k2])), par + 1.25 * mv);
                if (!(top >= -REFINE_ROW_REACH))
                {
                    continue;
                }
                unsigned lo = rlo[k], hi = rhi[k];
                if (k0 != k && rhi[k0] > rlo[k0])
                {
                    lo = rlo[k0] < lo ? rlo[k0] : lo;
                    hi = rhi[k0] > hi ? rhi[k0] : hi;
                }
                if (k2 != k && rhi[k2] > rlo[k2])
                {
                    lo = rlo[k2] < lo ? rlo[k2] : lo;
                    hi = rhi[k2] > hi ? rhi[k2] : hi;
                }
                if (hi <= lo)
                {
                    continue;
                }
                const unsigned ns = k0 == k || k2 == k ? 1u : REFINE_NS + 1;
                /* the parabola's vertex at the linearisation point, where it is concave and
                 * within the interval (the value the check reads there) */
                const double b1 = 0.5 * (val[k2] - val[k0]), c2 = 0.5 * (val[k2] + val[k0]) - val[k];
                const double s_v = c2 < 0.0 ? -b1 / (2.0 * c2) : 2.0;
                for (unsigned q = 0; q < ns; ++q)
                {
                    if (q == REFINE_NS && !(fabs(s_v) < 0.5))
                    {
                        continue;
                    }
                    if (pass == 0)
                    {
                        need += hi - lo;
                        ++nrow;
                        continue;
                    }
                    const double sv = ns == 1          ? 0.0
                                      : q == REFINE_NS ? s_v
                                                       : -0.5 + (double)q / (REFINE_NS - 1);
                    const double lw[3] = {0.5 * sv * (sv - 1.0), 1.0 - sv * sv, 0.5 * sv * (sv + 1.0)};
                    const unsigned ks[3] = {k0, k, k2};
                    double *a = *pool + at, v = 0.0;
                    memset(a, 0, sizeof(double) * (hi - lo));
                    for (unsigned t = 0; t < 3; ++t)
                    {
                        const unsigned kk = ns == 1 ? k : ks[t];
                        const double wt = ns == 1 ? (t == 1 ? 1.0 : 0.0) : lw[t];
                        if (wt == 0.0)
                        {
                            continue;
                        }
                        v += wt * val[kk];
                        for (unsigned i = rlo[kk]; i < rhi[kk]; ++i)
                        {
                            a[i - lo] += wt * gr[(size_t)kk * nx + i];
                        }
                    }
                    (*rows)[nr++] = (refine_row_t){lo, hi, -v + REFINE_ROW_SLACK, a};
                    at += hi - lo;
                }
            }
        }
        for (unsigned k = pb->n_groups * np; k < m_con; ++k)
        {
            if (!(reach[k] >= -REFINE_ROW_REACH) || rhi[k] <= rlo[k])
            {
                continue;
            }
            if (pass == 0)
            {
                need += rhi[k] - rlo[k];
                ++nrow;
                continue;
            }
            double *a = *pool + at;
            memcpy(a, &gr[(size_t)k * nx + rlo[k]], sizeof(double) * (rhi[k] - rlo[k]));
            (*rows)[nr++] = (refine_row_t){rlo[k], rhi[k], -val[k] + REFINE_ROW_SLACK, a};
            at += rhi[k] - rlo[k];
        }
        if (pass == 0)
        {
            free(*rows);
            free(*pool);
            *rows = malloc(sizeof(refine_row_t) * (nrow + 1));
            *pool = malloc(sizeof(double) * (need + 1));
            if (*rows == NULL || *pool == NULL)
            {
                return UINT32_MAX;
            }
        }
        else
        {
            return nr;
        }
    }
    return 0;
}

/* The constraint layout of one (group, point) pair per row with every pair given, and back. */
typedef struct
{
    unsigned block, n_blocks, n_pairs, n_con;
    int select_all;
    double *cand;
} refine_layout_t;

static void layout_points(plan_t *pb, refine_layout_t *keep)
{
    *keep = (refine_layout_t){pb->block, pb->n_blocks, pb->n_pairs, pb->n_con, pb->select_all, pb->cand};
    pb->block = 1;
    pb->n_blocks = pb->n_pts;
    pb->n_pairs = pb->n_groups * pb->n_pts;
    pb->n_con = pb->n_pairs + pb->n_rms;
    pb->select_all = 1;
    pb->cand = NULL; /* (plan_constraints records candidates of the solve's size there) */
    pb->point_rows = 1;
}

static void layout_back(plan_t *pb, const refine_layout_t *keep)
{
    pb->block = keep->block;
    pb->n_blocks = keep->n_blocks;
    pb->n_pairs = keep->n_pairs;
    pb->n_con = keep->n_con;
    pb->select_all = keep->select_all;
    pb->cand = keep->cand;
    pb->point_rows = 0;
    pb->cache_valid = 0;
}

int plan_refine_applies(const plan_t *pb)
{
    return pb->phase && pb->bounded && pb->p == PLAN_AUTO_DEGREE && pb->lo == 0 && pb->hi == 0 &&
           !plan_speed_only(pb);
}

int plan_jerk_limited(const plan_t *pb)
{
    int jerk = 0;
    for (unsigned g = 0; g < pb->n_groups; ++g)
    {
        jerk |= pb->groups[g].kind == SCARA_LIM_QDDD;
    }
    return jerk;
}

int plan_refine_wanted(const plan_t *pb)
{
    return plan_refine_applies(pb) && plan_jerk_limited(pb) && pb->coef_loss >= PLAN_REFINE_LOSS;
}

scara_status_t plan_refine(plan_t *pb, double **best, double **work, unsigned n_insert)
{
    if (!plan_refine_applies(pb) || n_insert == 0 || pb->n_coef + n_insert > SCARA_PLAN_MAX_COEF)
    {
        return SCARA_OK;
    }
    plan_basis_keep_t *keep = malloc(sizeof *keep);
    if (keep == NULL)
    {
        return SCARA_E_INTERNAL;
    }
    const unsigned n0 = pb->n_coef, p = pb->p;
    plan_basis_keep(pb, keep);
    double *b0 = malloc(sizeof(double) * (n0 + 1));
    const unsigned n1 = n0 + n_insert;
    if (b0 == NULL || !plan_grow(best, n1 + 1) || !plan_grow(work, n1 + 1) || !plan_grow(&pb->cand, n1 + 1) ||
        !plan_grow(&pb->x_cached, n1 + 1) || !plan_grow(&pb->x_full, n1 + 1))
    {
        free(b0);
        free(keep);
        return SCARA_E_INTERNAL;
    }
    memcpy(b0, *best, sizeof(double) * (n0 + 1));
    const double t_start = plan_motion_time(pb, *best);

    /* the knots: one inserted at the middle of each of the n_insert widest knot intervals within
     * [PLAN_COEF_LOSS_END, 1 - PLAN_COEF_LOSS_END] (the interior, where the basis loses time) */
    double coef[SCARA_PLAN_MAX_COEF + 1], z = (*best)[n0];
    memcpy(coef, *best, sizeof(double) * n0);
    unsigned n = n0;
    for (unsigned k = 0; k < n_insert; ++k)
    {
        double wbest = 0.0, u = NAN;
        for (unsigned i = p; i < n; ++i)
        {
            const double a = pb->knots[i], b = pb->knots[i + 1];
            if (b - a > wbest && a >= PLAN_COEF_LOSS_END && b <= 1.0 - PLAN_COEF_LOSS_END)
            {
                wbest = b - a;
                u = 0.5 * (a + b);
            }
        }
        if (!isfinite(u))
        {
            break;
        }
        plan_insert_knot(&n, p, pb->knots, coef, u);
    }
    pb->n_coef = pb->n_free = n;
    pb->knot_gen++;
    /* the grid: as many points in each knot interval as before (plan_grid_xi spreads the
     * points evenly over the intervals: with the same count the end intervals, which no knot
     * joins, would hold fewer, and a limit of third order there peaks between them; the
     * corpus task rrp_base_params_ia's jerk at its first points ran 10 % over) */
    const unsigned grid0 = pb->grid;
    scara_status_t st = plan_set_grid(pb, (unsigned)((double)pb->grid * (n - p) / (n0 - p) + 0.5));
    memcpy(*best, coef, sizeof(double) * n);
    (*best)[n] = z;
    pb->cache_valid = 0;
    pb->gv_valid = 0;

    const unsigned nx = n + 1;
    refine_layout_t lay;
    layout_points(pb, &lay);
    const unsigned m_con = pb->n_con;
    double *val = malloc(sizeof(double) * m_con), *gr = malloc(sizeof(double) * (size_t)m_con * nx);
    refine_row_t *rows = NULL;
    double *pool = NULL;
    unsigned *rlo = malloc(sizeof(unsigned) * 2 * m_con), *rhi = rlo != NULL ? rlo + m_con : NULL;
    double *reach = malloc(sizeof(double) * m_con);
    double *box = malloc(sizeof(double) * 2 * n), *d = box + n;
    double *x = *work;
    /* the bar is the plan before (on its own grid: on the new one it may exceed a limit) */
    double delta = REFINE_BOX0, t_best = t_start;
    unsigned kept = 0;
    if (st != SCARA_OK || val == NULL || gr == NULL || rlo == NULL || reach == NULL || box == NULL)
    {
        st = SCARA_E_INTERNAL;
        goto out;
    }
    for (unsigned it = 0; it < REFINE_ITERS && delta >= REFINE_BOX_MIN; ++it)
    {
        plan_constraints(m_con, val, nx, *best, gr, pb);
        /* the RMS rows (mean I^2 / bound^2 - 1) as I_rms / bound - 1: nearly linear in v along
         * the path, where the square's linearisation ran over by 16 box^2 (line, headroom 0) */
        for (unsigned k = pb->n_groups * pb->n_pts; k < m_con; ++k)
        {
            const double q = sqrt(fmax(val[k] + 1.0, 1e-300));
            val[k] = q - 1.0;
            for (unsigned i = 0; i < nx; ++i)
            {
                gr[(size_t)k * nx + i] *= 0.5 / q;
            }
        }
        /* each row's nonzero columns */
        for (unsigned k = 0; k < m_con; ++k)
        {
            const double *a = &gr[(size_t)k * nx];
            unsigned lo = 0, hi = n;
            while (lo < n && a[lo] == 0.0)
            {
                ++lo;
            }
            while (hi > lo && a[hi - 1] == 0.0)
            {
                --hi;
            }
            rlo[k] = lo;
            rhi[k] = hi;
        }
        for (unsigned i = 0; i < n; ++i)
        {
            box[i] = delta * (*best)[i];
        }
        for (unsigned k = 0; k < m_con; ++k)
        {
            double r = val[k];
            for (unsigned i = rlo[k]; i < rhi[k]; ++i)
            {
                r += fabs(gr[(size_t)k * nx + i]) * box[i];
            }
            reach[k] = r;
        }
        const unsigned nr = build_rows(pb, reach, m_con, nx, val, gr, rlo, rhi, &rows, &pool);
        if (nr == UINT32_MAX)
        {
            st = SCARA_E_INTERNAL;
            break;
        }
        refine_sub_t sub = {pb, n, nr, *best, box, rows};
        /* the start: v scaled down by eps, enough for every row to hold strictly (the grid's
         * points follow the knots, plan_grid_xi: on the new grid the plan may exceed a limit
         * between the old points; a row's change along the scaling is a . c, of the order of its
         * value); where that is not within half the box the rows left over are relaxed to
         * their value */
        double eps = 0.0;
        for (unsigned k = 0; k < nr; ++k)
        {
            const double ac = row_dot(&rows[k], *best);
            if (rows[k].r < 0.5 * REFINE_ROW_SLACK && ac > 0.0)
            {
                eps = fmax(eps, (0.5 * REFINE_ROW_SLACK - rows[k].r) / ac);
            }
        }
        eps = eps > 0.0 ? fmin(1.2 * eps, 0.5 * delta) : 0.0;
        for (unsigned i = 0; i < n; ++i)
        {
            d[i] = -eps * (*best)[i];
        }
        for (unsigned k = 0; k < nr; ++k)
        {
            const double at0 = row_dot(&rows[k], d);
            if (!(rows[k].r - at0 > 0.1 * REFINE_ROW_SLACK))
            {
                rows[k].r = at0 + REFINE_ROW_SLACK;
            }
        }
        pb->res->refine_steps += sub_solve(&sub, d);
        for (unsigned i = 0; i < n; ++i)
        {
            x[i] = fmax((*best)[i] + d[i], PLAN_V_MIN);
        }
        x[n] = z;
        layout_back(pb, &lay);
        /* what the linearisation leaves over the limits (its second-order terms) costs least
         * as a uniform stretch (a limit scales like z^-1 .. z^-3): plan_repair's local lowering
         * lost 5 .. 10 times as much of the step's gain on thesis_spiral_torque */
        const double zr = plan_feasible_z(pb, x, x[n]);
        const double t_new = isfinite(zr) ? plan_motion_time(pb, x) : (double)INFINITY;
        layout_points(pb, &lay);
        if (t_new < t_best)
        {
            const double gain = 1.0 - t_new / t_best;
            memcpy(*best, x, sizeof(double) * nx);
            z = x[n];
            t_best = t_new;
            ++kept;
            delta = fmin(delta * 1.5, REFINE_BOX_MAX);
            if (gain < REFINE_GAIN)
            {
                break;
            }
        }
        else
        {
            delta *= 0.3;
        }
    }
out:
    layout_back(pb, &lay);
    if (st != SCARA_OK || kept == 0 || !(t_best < t_start))
    {
        /* the plan before the refine, on its own knots (their tables cached by generation) */
        plan_basis_back(pb, keep);
        memcpy(*best, b0, sizeof(double) * (keep->n_coef + 1));
        const scara_status_t s2 = plan_set_grid(pb, grid0);
        st = st != SCARA_OK ? st : s2;
    }
    pb->cache_valid = 0;
    pb->gv_valid = 0;
    pb->res->tf_refine_in = t_start * pb->t_scale;
    pb->res->tf_refine_out = plan_motion_time(pb, *best) * pb->t_scale;
    free(val);
    free(gr);
    free(rows);
    free(pool);
    free(rlo);
    free(reach);
    free(box);
    free(b0);
    free(keep);
    return st;
}
