/* plan_setup.c: settings, the path and static checks made before optimising, the grids and
 * basis, the knot adaptation, the start shape and the time stretch to feasibility. */
#define _POSIX_C_SOURCE 200809L
#include "plan_internal.h"

#include "scara_dyn.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

double plan_now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

double plan_cpu_s(void)
{
    struct timespec ts;
    if (clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts) != 0)
    {
        return 0.0;
    }
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

void scara_plan_settings_default(scara_plan_settings_t *opts)
{
    memset(opts, 0, sizeof *opts);
    opts->method = SCARA_METHOD_AUTO;
    opts->grid = 5000;
    opts->table_dt = 0.001;
    opts->degree = 10;
    opts->min_power = 5;
    opts->control_points = 60;
    opts->dense_factor = 10;
    opts->tolerance = SCARA_PLAN_TOLERANCE;
    opts->max_eval = 400;
    opts->max_rounds = 6;
    opts->adapt_rounds = 0;
    opts->u_headroom = SCARA_PLAN_U_HEADROOM;
    opts->i_headroom = SCARA_PLAN_I_HEADROOM;
    opts->table_version = 2;
    opts->loop_bandwidth_hz = SCARA_PLAN_LOOP_BANDWIDTH_HZ;
    opts->loop_phase_margin_deg = SCARA_PLAN_LOOP_PHASE_MARGIN_DEG;
}

void plan_fail(scara_plan_result_t *res, scara_status_t st, double gamma, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(res->message, sizeof res->message, fmt, ap);
    va_end(ap);
    res->status = st;
    res->fail_gamma = gamma;
}

/* plan_find_span's span for s, found from prev, the span of a point at or before s (the
 * grid's points are in order; the inner knots strictly increase): the largest span whose knot
 * is at or below s, the same index the bisection gives. */
static unsigned next_span(unsigned n_coef, unsigned p, const double *knots, double s, unsigned prev)
{
    if (s >= knots[n_coef] || s <= knots[p] || prev < p || prev >= n_coef || !(knots[prev] <= s))
    {
        return plan_find_span(n_coef, p, knots, s);
    }
    unsigned i = prev;
    while (i + 1 < n_coef && knots[i + 1] <= s)
    {
        ++i;
    }
    return i;
}

/* The basis functions and their derivatives at every grid point, for the current knots. */
static void grid_basis(plan_t *pb)
{
    for (unsigned m = 0; m < pb->n_pts; ++m)
    {
        double s = pb->xi[m], d[PLAN_ORDERS][PLAN_MAX_P + 1];
        pb->span[m] = m > 0 ? next_span(pb->n_coef, pb->p, pb->knots, s, pb->span[m - 1])
                            : plan_find_span(pb->n_coef, pb->p, pb->knots, s);
        plan_basis_ders(pb->span[m], pb->p, pb->knots, s, d);
        for (unsigned k = 0; k < PLAN_ORDERS; ++k)
        {
            memcpy(&pb->ders[((size_t)m * PLAN_ORDERS + k) * (pb->p + 1)], d[k],
                   sizeof(double) * (pb->p + 1));
        }
    }
    pb->cache_valid = 0;
}

void plan_knots_from_density(plan_t *pb, unsigned n, const double *xi, const double *rho)
{
    const unsigned p = pb->p, inner = pb->n_coef - p - 1;
    double total = 0.0;
    for (unsigned k = 0; k + 1 < n; ++k)
    {
        total += 0.5 * (rho[k] + rho[k + 1]) * (xi[k + 1] - xi[k]);
    }
    double acc = 0.0;
    unsigned k = 0;
    for (unsigned i = 1; i <= inner; ++i)
    {
        const double target = total * (double)i / (double)(inner + 1);
        double piece = 0.5 * (rho[k] + rho[k + 1]) * (xi[k + 1] - xi[k]);
        while (k + 2 < n && acc + piece < target)
        {
            acc += piece;
            ++k;
            piece = 0.5 * (rho[k] + rho[k + 1]) * (xi[k + 1] - xi[k]);
        }
        /* within [xi_k, xi_k+1] the density is linear: solve its quadratic cumulative, or take
         * the mean density where it is flat */
        const double h = xi[k + 1] - xi[k], need = target - acc, a = rho[k], b = (rho[k + 1] - rho[k]) / h;
        double d =
            fabs(b) > 1e-12 * (a + 1.0) ? (-a + sqrt(fmax(a * a + 2.0 * b * need, 0.0))) / b : need / a;
        d = fmin(fmax(d, 0.0), h);
        pb->knots[p + i] = xi[k] + d;
    }
    for (unsigned i = 1; i <= inner; ++i)
    {
        /* keep them strictly increasing (a density of zero somewhere would merge knots) */
        const double lo = pb->knots[p + i - 1] + 1e-9;
        pb->knots[p + i] = fmax(pb->knots[p + i], lo);
    }
}

/* The default knots (phase form): denser towards both ends, uniform in the middle. */
static void grade_knots(plan_t *pb)
{
    /* PLAN_KNOT_END_H0: geometric near the ends, from h0 up to h, uniform in the middle */
    enum
    {
        N = 2001
    };
    double *xi = malloc(sizeof(double) * 2 * N);
    const unsigned p = pb->p, inner = pb->n_coef - p - 1;
    if (xi == NULL)
    {
        for (unsigned i = 1; i <= inner; ++i)
        {
            pb->knots[p + i] = (double)i / (double)(inner + 1);
        }
        return;
    }
    double *rho = xi + N;
    const unsigned n_int = pb->n_coef - pb->p;
    const double h = 1.0 / n_int, h0 = PLAN_KNOT_END_H0 * h;
    for (unsigned k = 0; k < N; ++k)
    {
        xi[k] = (double)k / (N - 1);
        const double d = fmin(xi[k], 1.0 - xi[k]);
        rho[k] = 1.0 + h / (d + h0);
    }
    plan_knots_from_density(pb, N, xi, rho);
    free(xi);
}

/* Move the inner knots of the auto method to where the last solution needs resolution: the
 * knots equidistribute (|v^(6)| / v)^(1/6) (de Boor's criterion for splines of order 6, on the
 * relative error of v: t_f = z int v^(-1/2) and the limits weigh an error of v against v itself,
 * which spans four decades, largest near the ends), with v^(6) estimated from the jumps of the
 * piecewise-constant fifth derivative, plus the criterion's mean as a floor, so that half of the
 * knots are spread evenly (with half the mean, the spiral tasks lost 0.05 .. 0.1 % of t_f: the
 * knots left the stretches the criterion sees as smooth, where the limits still switch). Then
 * refit the solution to the new basis (least squares, v kept positive) so the next solve
 * starts from it. */
#define PLAN_ADAPT_SAMPLES 8u /* refit samples per new knot interval (> degree + 1: every interval is seen) */
void plan_adapt_knots(plan_t *pb, double *x)
{
    const unsigned p = pb->p, n = pb->n_coef, inner = n - p - 1;
    double c[SCARA_PLAN_MAX_COEF], old_knots[SCARA_PLAN_MAX_KNOTS];
    plan_set_coef(pb, x);
    memcpy(c, pb->coef, sizeof(double) * n);
    memcpy(old_knots, pb->knots, sizeof(double) * (n + p + 1));
    /* fifth derivative: difference the coefficients p times */
    double d[SCARA_PLAN_MAX_COEF];
    memcpy(d, c, sizeof(double) * n);
    for (unsigned k = 0; k < p; ++k)
    {
        for (unsigned i = 0; i + 1 + k < n; ++i)
        {
            double w = old_knots[i + p + 1] - old_knots[i + 1 + k];
            d[i] = w > 0.0 ? (double)(p - k) * (d[i + 1] - d[i]) / w : 0.0;
        }
    }
    /* interval j = [knots[p + j], knots[p + j + 1]], j = 0..inner; fifth derivative d[j]; v at
     * its middle */
    double rho[SCARA_PLAN_MAX_COEF], mean = 0.0;
    for (unsigned j = 0; j <= inner; ++j)
    {
        const double h = old_knots[p + j + 1] - old_knots[p + j], mid = old_knots[p + j] + 0.5 * h;
        double jl = j > 0 ? fabs(d[j] - d[j - 1]) : 0.0, jr = j < inner ? fabs(d[j + 1] - d[j]) : 0.0;
        double bo[PLAN_MAX_P + 1], v = 0.0;
        const unsigned so = plan_find_span(n, p, old_knots, mid);
        plan_basis_vals(so, p, old_knots, mid, bo);
        for (unsigned i = 0; i <= p; ++i)
        {
            v += bo[i] * c[so - p + i];
        }
        rho[j] = pow(0.5 * (jl + jr) / (h * fmax(v, PLAN_V_MIN)), 1.0 / 6.0);
        mean += rho[j] * h;
    }
    double total = 0.0;
    for (unsigned j = 0; j <= inner; ++j)
    {
        rho[j] += mean; /* floor: the average density, half of the knots spread evenly */
        total += rho[j] * (old_knots[p + j + 1] - old_knots[p + j]);
    }
    /* invert the cumulative density at equal steps */
    double acc = 0.0;
    unsigned j = 0;
    for (unsigned k = 1; k <= inner; ++k)
    {
        double target = total * (double)k / (double)(inner + 1);
        while (j < inner && acc + rho[j] * (old_knots[p + j + 1] - old_knots[p + j]) < target)
        {
            acc += rho[j] * (old_knots[p + j + 1] - old_knots[p + j]);
            ++j;
        }
        pb->knots[p + k] = old_knots[p + j] + (target - acc) / rho[j];
    }
    /* keep the old knots if the density was degenerate (a flat or non-finite solution) */
    for (unsigned k = p; k <= p + inner; ++k)
    {
        if (!isfinite(pb->knots[k + 1]) || !(pb->knots[k + 1] > pb->knots[k]))
        {
            memcpy(pb->knots, old_knots, sizeof(double) * (n + p + 1));
            return;
        }
    }
    /* refit: min of the integral of ((new - old) / old)^2 over the free coefficients, by
     * PLAN_ADAPT_SAMPLES points in every new knot interval weighted by their share of it. The
     * samples follow the new knots: uniform samples (8 per coefficient) left the adapted end
     * intervals, narrower than their spacing, without any, the normal equations singular and
     * the refit either rejected (no adaptation) or alternating by 1e287 (t_f of 496 s). The
     * error is relative because t_f = z int v^(-1/2) weighs it so, and v spans four decades. */
    const unsigned ns = (inner + 1) * PLAN_ADAPT_SAMPLES;
    double *sx = malloc(sizeof(double) * 3 * ns), coef[SCARA_PLAN_MAX_COEF];
    if (sx == NULL)
    {
        memcpy(pb->knots, old_knots, sizeof(double) * (n + p + 1));
        return;
    }
    double *sy = sx + ns, *sw = sy + ns;
    for (unsigned m = 0; m < ns; ++m)
    {
        const unsigned jn = m / PLAN_ADAPT_SAMPLES, q = m % PLAN_ADAPT_SAMPLES;
        const double a = pb->knots[p + jn], h = pb->knots[p + jn + 1] - a;
        double sv = a + h * ((double)q + 0.5) / PLAN_ADAPT_SAMPLES, bo[PLAN_MAX_P + 1];
        unsigned so = plan_find_span(n, p, old_knots, sv);
        plan_basis_vals(so, p, old_knots, sv, bo);
        sx[m] = sv;
        sy[m] = 0.0;
        for (unsigned i = 0; i <= p; ++i)
        {
            sy[m] += bo[i] * c[so - p + i];
        }
        const double y = fmax(sy[m], PLAN_V_MIN);
        sw[m] = h / (PLAN_ADAPT_SAMPLES * y * y);
    }
    if (!plan_fit_spline(pb, ns, sx, sy, sw, pb->lo, coef))
    {
        free(sx);
        memcpy(pb->knots, old_knots, sizeof(double) * (n + p + 1));
        return;
    }
    free(sx);
    for (unsigned i = 0; i < pb->n_free; ++i)
    {
        x[i] = fmax(coef[pb->lo + i], PLAN_V_MIN);
    }
    pb->knot_gen++;
    (void)plan_set_grid(pb, pb->grid); /* the grid follows the knots */
}

int plan_fit_spline(const plan_t *pb, unsigned n_samples, const double *xi, const double *target,
                    const double *weight, unsigned first, double *coef)
{
    const unsigned p = pb->p, n = pb->n_coef, nf = n - first;
    double *ata = calloc((size_t)nf * nf + nf, sizeof(double));
    if (ata == NULL)
    {
        return 0;
    }
    double *atb = ata + (size_t)nf * nf;
    memcpy(coef, pb->coef, sizeof(double) * n);
    unsigned sn = p;
    for (unsigned m = 0; m < n_samples; ++m)
    {
        double bn[PLAN_MAX_P + 1];
        sn = m > 0 ? next_span(n, p, pb->knots, xi[m], sn) : plan_find_span(n, p, pb->knots, xi[m]);
        plan_basis_vals(sn, p, pb->knots, xi[m], bn);
        const double wt = weight != NULL ? weight[m] : 1.0;
        double y = target[m];
        for (unsigned i = 0; i <= p; ++i)
        {
            if (sn - p + i < first)
            {
                y -= bn[i] * coef[sn - p + i]; /* fixed coefficients move to the right side */
            }
        }
        for (unsigned a = 0; a <= p; ++a)
        {
            const unsigned ca = sn - p + a;
            if (ca < first)
            {
                continue;
            }
            atb[ca - first] += wt * bn[a] * y;
            for (unsigned b = 0; b <= p; ++b)
            {
                const unsigned cb = sn - p + b;
                if (cb >= first)
                {
                    ata[(size_t)(ca - first) * nf + (cb - first)] += wt * bn[a] * bn[b];
                }
            }
        }
    }
    /* (the Gram matrix of a B-spline basis is positive definite) */
    int ok = plan_band_solve(nf, p, ata, atb);
    for (unsigned i = 0; i < nf; ++i)
    {
        coef[first + i] = atb[i];
        ok = ok && isfinite(atb[i]);
    }
    free(ata);
    return ok;
}

static void problem_free_grid(plan_t *pb)
{
    free(pb->span);
    free(pb->xi);
    free(pb->seg);
    free(pb->tm);
    pb->seg = pb->tm = NULL;
    for (unsigned j = 0; j < SCARA_MAX_JOINTS; ++j)
    {
        free(pb->hold_a[j]);
        free(pb->hold_b[j]);
        pb->hold_a[j] = pb->hold_b[j] = NULL;
    }
    free(pb->ders);
    free(pb->weight);
    free(pb->smp);
    free(pb->grad);
    free(pb->xs);
    free(pb->pv);
    free(pb->wj);
    pb->wj = NULL;
    free(pb->dk);
    pb->dk = NULL;
    free(pb->gv_raw);
    pb->gv_raw = NULL;
    pb->gv_valid = 0;
    pb->span = NULL;
    pb->ders = pb->weight = pb->xi = NULL;
    pb->smp = NULL;
    pb->grad = NULL;
    pb->xs = pb->pv = NULL;
    free(pb->grid_keep.xi);
    free(pb->grid_keep.ders);
    free(pb->grid_keep.weight);
    free(pb->grid_keep.span);
    free(pb->grid_keep.pv);
    memset(&pb->grid_keep, 0, sizeof pb->grid_keep);
}

void plan_grid_xi(unsigned n_coef, unsigned p, const double *knots, unsigned n, double *xi)
{
    unsigned n_int = 0;
    for (unsigned i = p; i < n_coef; ++i)
    {
        n_int += knots[i + 1] > knots[i];
    }
    unsigned m = 0, k = 0;
    xi[0] = 0.0;
    for (unsigned i = p; i < n_coef; ++i)
    {
        const double a = knots[i], b = knots[i + 1];
        if (!(b > a))
        {
            continue;
        }
        const unsigned cnt =
            (unsigned)(((unsigned long)(k + 1) * n) / n_int - ((unsigned long)k * n) / n_int);
        for (unsigned j = 1; j <= cnt; ++j)
        {
            xi[m + j] = j == cnt ? b : a + (b - a) * (double)j / (double)cnt;
        }
        m += cnt;
        ++k;
    }
    xi[n] = 1.0;
}

unsigned plan_grid_index(const plan_t *pb, double x)
{
    unsigned lo = 0, hi = pb->n_pts;
    while (lo < hi)
    {
        const unsigned mid = (lo + hi) / 2;
        if (pb->xi[mid] < x)
        {
            lo = mid + 1;
        }
        else
        {
            hi = mid;
        }
    }
    return lo;
}

/* The projected coefficients at the phase grid's gammas: from the cache, or built into its
 * older slot. */
static scara_status_t grid_proj(plan_t *pb)
{
    for (unsigned c = 0; c < 2; ++c)
    {
        if (pb->proj_cache[c].pts != NULL && pb->proj_cache[c].grid == pb->grid &&
            pb->proj_cache[c].knot_gen == pb->knot_gen)
        {
            pb->proj = pb->proj_cache[c].pts;
            return SCARA_OK;
        }
    }
    const unsigned c = pb->proj_cache[0].pts == NULL ? 0u : 1u;
    /* slot 1 is the newer: move it to 0 and rebuild 1 */
    if (c == 1 && pb->proj_cache[1].pts != NULL)
    {
        free(pb->proj_cache[0].pts);
        pb->proj_cache[0] = pb->proj_cache[1];
        pb->proj_cache[1].pts = NULL;
    }
    scara_proj_point_t *pts = malloc(sizeof(scara_proj_point_t) * pb->n_pts);
    if (pts == NULL)
    {
        return SCARA_E_INTERNAL;
    }
    for (unsigned m = 0; m < pb->n_pts; ++m)
    {
        /* gamma may leave [0, gamma_f] by rounding at the ends */
        const double g = fmin(fmax(pb->gamma_f * pb->pv[m][0], 0.0), pb->gamma_f);
        scara_real_t gamma = g;
        scara_status_t st = scara_proj_points(&pb->jpath, &gamma, 1, &pts[m], NULL);
        if (st != SCARA_OK)
        {
            free(pts);
            return st;
        }
    }
    pb->proj_cache[c].grid = pb->grid;
    pb->proj_cache[c].knot_gen = pb->knot_gen;
    pb->proj_cache[c].pts = pts;
    pb->proj = pts;
    return SCARA_OK;
}

/* The points of the grid of pb->grid intervals, their basis, weights and P7. */
static void grid_points(plan_t *pb)
{
    const unsigned grid = pb->grid;
    if (pb->phase)
    {
        plan_grid_xi(pb->n_coef, pb->p, pb->knots, grid, pb->xi);
    }
    else
    {
        for (unsigned m = 0; m < pb->n_pts; ++m)
        {
            pb->xi[m] = (double)m / (double)grid;
        }
    }
    grid_basis(pb);
    for (unsigned m = 0; m < pb->n_pts; ++m)
    {
        /* trapezoid weights of the (possibly uneven) points, summing to 1 */
        const double lo = m > 0 ? pb->xi[m - 1] : pb->xi[0], hi = m < grid ? pb->xi[m + 1] : pb->xi[grid];
        pb->weight[m] = 0.5 * (hi - lo);
        plan_p7(pb->xi[m], pb->pv[m]);
    }
}

/* (Re)build the constraint grid of `grid` intervals: basis, weights, constraint layout. The
 * thesis method treats every grid point as its own constraint (as the thesis does); auto takes
 * the largest value per block of points, three blocks per coefficient, which keeps SLSQP's dense
 * subproblem small. */
scara_status_t plan_set_grid(plan_t *pb, unsigned grid)
{
    /* the task grid's points and basis outlive the coarse grid (the same knots give the same
     * bits): taken out of pb before the grid is freed */
    plan_grid_keep_t keep = pb->grid_keep;
    memset(&pb->grid_keep, 0, sizeof pb->grid_keep);
    if (pb->phase && pb->xi != NULL && pb->grid == pb->pr->settings.grid && grid != pb->grid)
    {
        free(keep.xi);
        free(keep.ders);
        free(keep.weight);
        free(keep.span);
        free(keep.pv);
        keep.grid = pb->grid;
        keep.knot_gen = pb->grid_gen;
        keep.xi = pb->xi;
        keep.ders = pb->ders;
        keep.weight = pb->weight;
        keep.span = pb->span;
        keep.pv = pb->pv;
        pb->xi = pb->ders = pb->weight = NULL;
        pb->span = NULL;
        pb->pv = NULL;
    }
    problem_free_grid(pb);
    const int reuse = keep.xi != NULL && keep.grid == grid && keep.knot_gen == pb->knot_gen;
    pb->grid = grid;
    pb->grid_gen = pb->knot_gen;
    pb->n_pts = grid + 1;
    if (reuse)
    {
        pb->span = keep.span;
        pb->xi = keep.xi;
        pb->ders = keep.ders;
        pb->weight = keep.weight;
        pb->pv = keep.pv;
        memset(&keep, 0, sizeof keep);
    }
    else
    {
        pb->span = malloc(sizeof(unsigned) * pb->n_pts);
        pb->xi = malloc(sizeof(double) * pb->n_pts);
    }
    pb->grid_keep = keep;
    pb->seg = malloc(sizeof(double) * pb->n_pts);
    pb->tm = malloc(sizeof(double) * pb->n_pts);
    for (unsigned g = 0; g < pb->n_groups; ++g)
    {
        const unsigned j = pb->groups[g].joint;
        if (pb->groups[g].hold)
        {
            pb->hold_a[j] = malloc(sizeof(double) * pb->n_pts);
            pb->hold_b[j] = malloc(sizeof(double) * pb->n_pts);
            if (pb->hold_a[j] == NULL || pb->hold_b[j] == NULL)
            {
                return SCARA_E_INTERNAL;
            }
        }
    }
    if (!reuse)
    {
        pb->ders = malloc(sizeof(double) * pb->n_pts * PLAN_ORDERS * (pb->p + 1));
        pb->weight = malloc(sizeof(double) * pb->n_pts);
        pb->pv = malloc(sizeof(double[4]) * pb->n_pts);
    }
    pb->smp = malloc(sizeof(scara_sample_t) * pb->n_pts);
    pb->grad = malloc(sizeof(scara_sample_grad_t) * pb->n_pts);
    pb->xs = malloc(sizeof(double[4]) * pb->n_pts);
    pb->wj = pb->phase ? malloc(sizeof(double) * PLAN_WJ * pb->n_pts) : NULL;
    if ((pb->phase && pb->wj == NULL) || !pb->span || !pb->xi || !pb->seg || !pb->tm || !pb->ders ||
        !pb->weight || !pb->smp || !pb->grad || !pb->xs || !pb->pv)
    {
        return SCARA_E_INTERNAL;
    }
    if (!reuse)
    {
        grid_points(pb);
    }
    if (pb->phase && grid_proj(pb) != SCARA_OK)
    {
        return SCARA_E_INTERNAL;
    }
    for (unsigned j = 0; j < SCARA_MAX_JOINTS; ++j)
    {
        free(pb->di_local[j]);
        pb->di_local[j] = NULL;
        if (pb->phase && j < pb->pr->robot.n_joints)
        {
            pb->di_local[j] = malloc(sizeof(double) * pb->n_pts);
            if (pb->di_local[j] == NULL)
            {
                return SCARA_E_INTERNAL;
            }
        }
    }
    plan_apply_caps(pb);
    pb->block =
        pb->phase ? (pb->n_pts + PLAN_BLOCKS_PER_COEF * pb->n_coef - 1) / (PLAN_BLOCKS_PER_COEF * pb->n_coef)
                  : 1u;
    pb->block = pb->block == 0 ? 1 : pb->block;
    pb->n_blocks = (pb->n_pts + pb->block - 1) / pb->block;
    pb->n_pairs = pb->n_groups * pb->n_blocks;
    pb->n_con = pb->n_pairs + pb->n_rms + (pb->phase ? 0 : pb->n_blocks);
    free(pb->sel);
    free(pb->mask);
    free(pb->blk_mask);
    free(pb->sel_blk);
    pb->blk_mask = NULL;
    pb->sel_blk = NULL;
    pb->sel = malloc(sizeof(unsigned) * (pb->n_pairs + 1));
    pb->mask = calloc(pb->n_pairs + 1, 1);
    pb->cache_valid = 0;
    return pb->sel != NULL && pb->mask != NULL ? SCARA_OK : SCARA_E_INTERNAL;
}

/* The auto method's knots for pb->n_coef coefficients: at the bends of the fastest
 * second-order motion where something bounds the acceleration (plan_topp_knots; its predicted
 * loss into loss if not NULL), else graded towards the ends. */
static void set_auto_knots(plan_t *pb, double *loss)
{
    for (unsigned i = 0; i <= pb->p; ++i)
    {
        pb->knots[i] = 0.0;
        pb->knots[pb->n_coef + i] = 1.0;
    }
    if (!pb->bounded || !plan_topp_knots(pb, PLAN_TOPP_KNOT_POINTS, loss))
    {
        grade_knots(pb);
    }
}

/* The basis, the limits and the constraint groups: everything of plan_setup before the grids
 * (no allocation that outlives it). */
static scara_status_t setup_basis(plan_t *pb, double *loss_first)
{
    const scara_plan_problem_t *pr = pb->pr;
    const int thesis = pr->settings.method == SCARA_METHOD_THESIS;
    pb->gamma_f = pr->path.gamma_f;
    plan_problem_limits(pr, &pb->lim);
    scara_proj_model(&pr->robot, pr->motors, &pb->pm);
    for (unsigned k = 0; k < SCARA_LIM_COUNT; ++k)
    {
        for (unsigned j = 0; j < SCARA_MAX_JOINTS; ++j)
        {
            pb->tighten[k][j] = 1.0;
        }
    }
    if (thesis)
    {
        /* one Bernstein piece of degree n: powers below min_power vanish iff the first
         * min_power coefficients are zero */
        pb->p = pr->settings.degree;
        pb->n_coef = pb->p + 1;
        pb->lo = pr->settings.min_power;
        pb->hi = 4;
        pb->phase = 0;
        for (unsigned i = 0; i <= pb->p; ++i)
        {
            pb->knots[i] = 0.0;
            pb->knots[pb->p + 1 + i] = 1.0;
        }
    }
    else
    {
        pb->p = PLAN_AUTO_DEGREE;
        pb->n_coef = pb->opts->control_points;
        pb->lo = 0; /* every coefficient of v free: they carry the scale during a solve */
        pb->hi = 0;
        pb->phase = 1;
    }
    if (pb->n_coef > SCARA_PLAN_MAX_COEF || pb->p > PLAN_MAX_P || pb->n_coef < pb->lo + pb->hi + 1)
    {
        plan_fail(pb->res, SCARA_E_ARG, NAN, "planner: %u coefficients of degree %u are not usable",
                  pb->n_coef, pb->p);
        return SCARA_E_ARG;
    }
    pb->n_free = pb->n_coef - pb->lo - pb->hi;

    /* constraint groups: every enforced limit of every joint, RMS per joint. Not the joint range
     * in the phase form: on its grid in gamma q does not depend on the time law (the static
     * check has refused a path that leaves the range, the dense check still reads it), and a
     * constant row only misleads SLSQP (a one-sided range reads |q - c| / b = 1 - 1e-6 on every
     * point: the corpus task q_max_only without headroom took 154 + 196 evaluations, 75 + 45
     * without it) */
    pb->n_groups = pb->n_rms = 0;
    for (unsigned k = 0; k < SCARA_LIM_I_RMS; ++k)
    {
        for (unsigned j = 0; j < pr->robot.n_joints; ++j)
        {
            if (isfinite(pb->lim.bound[k][j]) && !(pb->phase && k == SCARA_LIM_Q))
            {
                pb->groups[pb->n_groups++] = (plan_group_t){(scara_limit_kind_t)k, j, 0};
            }
        }
    }
    for (unsigned j = 0; !thesis && j < pr->robot.n_joints; ++j)
    {
        /* the held table's current rate, where there is an inductance to hold it against */
        pb->hold_il[j] = pr->motors[j].l > 0.0 ? 1.0 / pr->motors[j].l : 0.0;
        /* the current lags the held voltage through R / L: with U rising at a steady rate the
         * current at the period boundaries settles below the plan's by a fixed amount, so the
         * rate jumps by kappa U' T / (2 L) at a period's start and (2 - kappa) U' T / (2 L) at
         * its end, kappa = 2 / (1 - exp(-aT)) - 2 / (aT), a = R / L (1 + aT / 6 for small aT) */
        const double at =
            pr->motors[j].l > 0.0 ? pr->motors[j].r / pr->motors[j].l * pr->settings.table_dt : 0.0;
        pb->hold_k[j] = at > 1e-4 ? 2.0 / (-expm1(-at)) - 2.0 / at : 1.0 + at / 6.0;
        pb->hold_a_rl[j] = pr->motors[j].l > 0.0 ? pr->motors[j].r / pr->motors[j].l : 0.0;
        if (isfinite(pb->lim.bound[SCARA_LIM_DI][j]) && pb->hold_il[j] > 0.0)
        {
            pb->groups[pb->n_groups++] = (plan_group_t){SCARA_LIM_DI, j, 1};
        }
    }
    for (unsigned j = 0; j < pr->robot.n_joints; ++j)
    {
        if (isfinite(pb->lim.bound[SCARA_LIM_I_RMS][j]))
        {
            pb->rms_joint[pb->n_rms++] = j;
        }
    }
    /* auto: knots where the fastest second-order motion bends, when something bounds the
     * acceleration (with joint speeds and ranges alone that motion jumps at the ends: the
     * graded knots, and no phase-plane start) */
    pb->bounded = 0;
    for (unsigned g = 0; g < pb->n_groups; ++g)
    {
        pb->bounded |= pb->groups[g].kind != SCARA_LIM_QD && pb->groups[g].kind != SCARA_LIM_Q;
    }
    if (!thesis)
    {
        double loss = NAN;
        const int fixed = pr->settings.control_points_fixed;
        /* the loss also where the count is fixed: it gates the move to a finer basis
         * (plan_warm.c) and the refine (plan_refine.c) */
        set_auto_knots(pb, &loss);
        if (loss_first != NULL)
        {
            *loss_first = loss;
        }
        /* automatic count: more coefficients where these knots are predicted to lose more than
         * PLAN_COEF_LOSS of t_f (4/3, then 5/3 of them: the levels scara_plan_gap compares) */
        const unsigned k0 = pb->n_coef;
        for (unsigned step = 4; !fixed && loss > PLAN_COEF_LOSS && step <= 5; ++step)
        {
            const unsigned k = (step * k0 + 1) / 3;
            pb->n_coef = k < SCARA_PLAN_MAX_COEF ? k : SCARA_PLAN_MAX_COEF;
            set_auto_knots(pb, &loss);
        }
        pb->n_free = pb->n_coef - pb->lo - pb->hi;
        pb->coef_loss = loss;
        pb->loss_n = pb->n_coef;
        memcpy(pb->loss_knots, pb->knots, sizeof(double) * (pb->n_coef + pb->p + 1));
    }
    return SCARA_OK;
}

scara_status_t plan_setup(plan_t *pb)
{
    const scara_status_t st = setup_basis(pb, NULL);
    if (st != SCARA_OK)
    {
        return st;
    }
    const scara_plan_problem_t *pr = pb->pr;
    pb->x_cached = calloc(pb->n_free + 1, sizeof(double));
    pb->x_full = calloc(pb->n_free + 1, sizeof(double));
    if (pb->x_cached == NULL || pb->x_full == NULL || plan_set_grid(pb, pr->settings.grid) != SCARA_OK)
    {
        plan_fail(pb->res, SCARA_E_INTERNAL, NAN, "planner: out of memory");
        return SCARA_E_INTERNAL;
    }

    return SCARA_OK;
}

scara_status_t scara_plan_control_points(const scara_plan_problem_t *problem, unsigned *k, double *loss)
{
    if (loss != NULL)
    {
        *loss = NAN;
    }
    if (problem == NULL || k == NULL)
    {
        return SCARA_E_ARG;
    }
    *k = problem->settings.control_points;
    if (problem->settings.method != SCARA_METHOD_AUTO ||
        (problem->settings.control_points_fixed && loss == NULL))
    {
        return SCARA_OK;
    }
    plan_t *pb = calloc(1, sizeof *pb);
    scara_plan_result_t *res = malloc(sizeof *res);
    scara_status_t st = pb != NULL && res != NULL ? SCARA_OK : SCARA_E_INTERNAL;
    if (st == SCARA_OK)
    {
        scara_plan_path_info_t info;
        pb->pr = problem;
        pb->opts = &problem->settings;
        pb->res = res;
        st = scara_plan_path_analyse(problem, SCARA_PLAN_PATH_SCAN, &pb->jpath, &info);
        st = st == SCARA_OK ? setup_basis(pb, loss) : st;
        *k = st == SCARA_OK ? pb->n_coef : *k;
    }
    free(pb);
    free(res);
    return st;
}

void plan_free(plan_t *pb)
{
    problem_free_grid(pb);
    free(pb->sel);
    free(pb->mask);
    free(pb->blk_mask);
    free(pb->sel_blk);
    for (unsigned j = 0; j < SCARA_MAX_JOINTS; ++j)
    {
        free(pb->di_local[j]);
    }
    free(pb->x_cached);
    free(pb->x_full);
    free(pb->g_full);
    free(pb->proj_cache[0].pts);
    free(pb->proj_cache[1].pts);
}

/* Initial shape: auto, w = 1 (gamma = gamma_f P7(t / tf)); thesis, the smoothstep of degree
 * 2 i0 - 1 (which is in the family), degree-elevated to n, in units of gamma_f. */
void plan_initial_shape(plan_t *pb)
{
    if (pb->phase)
    {
        for (unsigned i = 0; i < pb->n_coef; ++i)
        {
            pb->coef[i] = 1.0;
        }
        return;
    }
    double b[PLAN_MAX_P + 2] = {0};
    unsigned m = 2 * pb->lo - 1;
    for (unsigned k = pb->lo; k <= m; ++k)
    {
        b[k] = 1.0;
    }
    while (m < pb->p)
    {
        double nb[PLAN_MAX_P + 2];
        for (unsigned k = 0; k <= m + 1; ++k)
        {
            double a = (double)k / (double)(m + 1);
            nb[k] = (k > 0 ? a * b[k - 1] : 0.0) + (k <= m ? (1.0 - a) * b[k] : 0.0);
        }
        memcpy(b, nb, sizeof nb);
        ++m;
    }
    memcpy(pb->coef, b, sizeof(double) * pb->n_coef);
}

/* Between lo (violated, g_lo > 0) and hi (feasible, g_hi <= 0): the smallest feasible z to
 * relative 1e-6, by regula falsi with the Illinois step (the violation is smooth in z between
 * changes of the worst point, so it takes a few evaluations where bisection takes twenty). */
static double refine_z(plan_t *pb, double *x, double lo, double g_lo, double hi, double g_hi)
{
    int side = 0;
    for (unsigned it = 0; it < 60 && hi - lo > 1e-6 * hi; ++it)
    {
        double z = hi - g_hi * (hi - lo) / (g_hi - g_lo);
        /* keep inside, and off the ends so that the bracket shrinks */
        const double margin = 0.05 * (hi - lo);
        z = fmin(fmax(z, lo + margin), hi - margin);
        if (hi - lo < 4e-6 * hi)
        {
            z = 0.5 * (lo + hi);
        }
        x[pb->n_free] = z;
        const double g = plan_grid_violation(pb, x);
        if (g <= 0.0)
        {
            hi = z;
            g_hi = g;
            g_lo *= side == 1 ? 0.5 : 1.0; /* Illinois: the end kept twice is halved */
            side = 1;
        }
        else
        {
            lo = z;
            g_lo = g;
            g_hi *= side == -1 ? 0.5 : 1.0;
            side = -1;
        }
    }
    x[pb->n_free] = hi;
    return hi;
}

/* Smallest z >= z_lo (to relative 1e-6) at which the current shape meets every limit on the
 * grid: a bracket by doubling, then refine_z. Returns INFINITY if even 2^24 z_lo does not. */
double plan_feasible_z(plan_t *pb, double *x, double z_lo)
{
    double lo = z_lo, hi = z_lo;
    x[pb->n_free] = hi;
    double v = plan_grid_violation(pb, x), g_lo = v, g_hi = v;
    if (v > 0.0)
    {
        /* a small violation needs a small stretch: try that bracket before doubling */
        double step = v < 0.25 ? 1.0 + 2.0 * v + 1e-4 : 2.0;
        int k = 0;
        while (k < 24)
        {
            lo = hi;
            g_lo = g_hi;
            hi *= step;
            step = 2.0;
            x[pb->n_free] = hi;
            g_hi = plan_grid_violation(pb, x);
            if (g_hi <= 0.0)
            {
                break;
            }
            ++k;
        }
        if (k == 24)
        {
            return INFINITY;
        }
        return refine_z(pb, x, lo, g_lo, hi, g_hi);
    }
    x[pb->n_free] = hi;
    return hi;
}

/* The smallest feasible z of x, smaller or larger than its own. */
static double tight_z(plan_t *pb, double *x)
{
    const double z = x[pb->n_free];
    const double g = plan_grid_violation(pb, x);
    if (g > 0.0)
    {
        return plan_feasible_z(pb, x, z);
    }
    /* slack: a limit scaling like z^-1 .. z^-3 meets it about (1 + g) z; find a violated lo */
    double hi = z, g_hi = g, lo = z * fmax(1.0 + 1.05 * g, 0.5) - 1e-7 * z;
    for (unsigned k = 0; k < 20; ++k)
    {
        x[pb->n_free] = lo;
        const double g_lo = plan_grid_violation(pb, x);
        if (g_lo > 0.0)
        {
            return refine_z(pb, x, lo, g_lo, hi, g_hi);
        }
        hi = lo;
        g_hi = g_lo;
        lo = hi * 0.99;
    }
    x[pb->n_free] = hi;
    return hi;
}

double plan_repair(plan_t *pb, double *x)
{
    double *r = malloc(sizeof(double) * 2 * pb->n_pts);
    if (r == NULL)
    {
        return plan_feasible_z(pb, x, x[pb->n_free]);
    }
    double *alpha = r + pb->n_pts;
    for (unsigned it = 0; it < PLAN_REPAIR_SWEEPS; ++it)
    {
        plan_point_worst(pb, x, r, alpha);
        double fac[SCARA_PLAN_MAX_COEF];
        int any = 0;
        for (unsigned i = 0; i < pb->n_coef; ++i)
        {
            fac[i] = 1.0;
        }
        for (unsigned m = 0; m < pb->n_pts; ++m)
        {
            if (!(r[m] > 1.0) || alpha[m] == 0.0)
            {
                continue;
            }
            /* a little beyond the excess: the static and friction parts do not scale */
            const double f = pow(r[m], -alpha[m]) * (1.0 - 1e-4);
            const double *d = &pb->ders[(size_t)m * PLAN_ORDERS * (pb->p + 1)];
            const unsigned first = pb->span[m] - pb->p;
            for (unsigned j = 0; j <= pb->p; ++j)
            {
                if (d[j] > 0.05)
                {
                    fac[first + j] = fmin(fac[first + j], f);
                    any = 1;
                }
            }
        }
        if (!any)
        {
            break;
        }
        /* spread each reduction over the neighbours, fading over H coefficients (in log): a
         * lone lowered coefficient bends v, and the rates (dI, qddd: v'') would rise beside it */
        double lf[SCARA_PLAN_MAX_COEF];
        const int hw = PLAN_REPAIR_SPREAD;
        for (unsigned i = 0; i < pb->n_coef; ++i)
        {
            lf[i] = 0.0;
            for (int d = -hw; d <= hw; ++d)
            {
                const int k = (int)i + d;
                if (k >= 0 && k < (int)pb->n_coef)
                {
                    lf[i] = fmin(lf[i], log(fac[k]) * (1.0 - fabs((double)d) / (hw + 1)));
                }
            }
        }
        for (unsigned i = 0; i < pb->n_free; ++i)
        {
            x[i] = fmax(x[i] * exp(fmax(lf[pb->lo + i], log(0.5))), PLAN_V_MIN);
        }
    }
    free(r);
    /* then the tightest uniform time scale: compress while the grid holds, or stretch */
    return tight_z(pb, x);
}
