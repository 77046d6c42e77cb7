/* plan_speed.c: the auto method where joint speeds (and ranges) are the only limits.
 *
 * There the problem is convex: with xi_dot^2 = v(xi) a B-spline linear in its coefficients c,
 * the joint speed |q_j'| gamma_f P7' sqrt(v) / (z t_scale) <= qd_max_j reads v(xi) <= V(xi) =
 * (z t_scale / (r(xi) gamma_f P7'(xi)))^2 with r = max_j |q_j'| / qd_max_j, a linear bound on c
 * at every point, and tf = z t_scale int dxi / sqrt(v) is convex in c. So instead of SLSQP (which
 * stops with the end coefficients far from converged: lib/plan/README.md, "Issue 9: the gap,
 * task by task (round 5)") it is solved here to its optimum on its own knots by a log-barrier
 * Newton method (Boyd and Vandenberghe, Convex Optimization, ch. 11), the Hessian banded.
 *
 * The knots: graded towards both ends, and denser where the joint that binds switches (there V
 * has a corner, which the spline rounds at a cost of order h^2). The infimum, V everywhere,
 * needs an infinite acceleration at both ends (V grows like xi^-6 there); the C3 ends are
 * bought with an acceleration bound near the ends and a cap on v at them (below, "The ends"),
 * which cost about 0.23 % of t_f on the corpus task minimal (lib/plan/README.md, "Issue 9:
 * speed limits alone (round 6)"). Called from one place: solve_steps (plan_solve.c). */
#include "plan_internal.h"

#include <stdlib.h>
#include <string.h>

#define P1 (PLAN_AUTO_DEGREE + 1u)

/* Joint speeds (and ranges) alone, with at least one speed limit, on these bounds. */
static int first_order_only(const plan_limits_t *lim, unsigned n_joints)
{
    int speed = 0;
    for (unsigned k = 0; k < SCARA_LIM_COUNT; ++k)
    {
        for (unsigned j = 0; j < n_joints; ++j)
        {
            if (isfinite(lim->bound[k][j]) && k == SCARA_LIM_QD)
            {
                speed = 1;
            }
            else if (isfinite(lim->bound[k][j]) && k != SCARA_LIM_Q)
            {
                return 0;
            }
        }
    }
    return speed;
}

int plan_first_order_only(const scara_plan_problem_t *pr)
{
    plan_limits_t lim;
    plan_problem_limits(pr, &lim);
    return first_order_only(&lim, pr->robot.n_joints);
}

int plan_speed_only(const plan_t *pb)
{
    return pb->phase && pb->p == PLAN_AUTO_DEGREE && !pb->bounded &&
           first_order_only(&pb->lim, pb->pr->robot.n_joints);
}

/* r(xi) = max_j |dq_j / dgamma| / qd_bound_j (dt / dgamma at the speed limits) and the joint
 * that decides; 0 if the path cannot be evaluated there. */
static int rate_at(const plan_t *pb, double xi, double *r, unsigned *arg)
{
    double p7[4];
    plan_p7(xi, p7);
    scara_jgeom_t geo;
    if (scara_jpath_eval_speed(&pb->jpath, pb->gamma_f * p7[0], &geo) != SCARA_OK)
    {
        return 0;
    }
    double best = 0.0;
    unsigned jb = 0;
    for (unsigned j = 0; j < pb->pr->robot.n_joints; ++j)
    {
        const double b = plan_bound(pb, SCARA_LIM_QD, j);
        const double x = isfinite(b) ? fabs(geo.q[1][j]) / b : 0.0;
        if (x > best)
        {
            best = x;
            jb = j;
        }
    }
    *r = best;
    *arg = jb;
    return 1;
}

/* The bound of v at xi (x units: z = 1), INFINITY where nothing moves or at the ends. */
static double v_bound(const plan_t *pb, double xi, int *ok)
{
    double r, p7[4];
    unsigned arg;
    if (!rate_at(pb, xi, &r, &arg))
    {
        *ok = 0;
        return NAN;
    }
    plan_p7(xi, p7);
    const double g = r * pb->gamma_f * p7[1];
    return g > 0.0 ? (pb->t_scale / g) * (pb->t_scale / g) : (double)INFINITY;
}

/* The knots: the density 1 + h / (d + h0) (d the distance to the nearer end, h the uniform
 * spacing) plus PLAN_SPEED_KINK_WEIGHT h / (|xi - xi_k| + hk) at each switch xi_k of the joint that
 * binds, found on SPEED_SCAN + 1 uniform points. At each switch V has a corner (the lower
 * envelope of two smooth bounds) that the spline rounds, at a time cost of order h^2: with
 * weight 0.5 and hk = 0.1 h the optimum on minimal (ends capped within h/2 only) was 2.5830 s,
 * 0.37 % over the infimum, 5.1 ms of it in the two knot intervals at the switch at xi = 0.538;
 * with 4 and 0.03 h, 2.5744 s. With the ends of plan_speed_solve: weights 2 .. 8 and hk
 * 0.01 .. 0.1 h within 0.04 % of the kept setting (but weight 2 with 0.1 h: +0.1 %), h0 = h/4
 * instead of h +0.01 % (lib/plan/README.md, "Issue 9: speed limits alone (round 6)"). */
#define SPEED_SCAN             4000u
#define SPEED_MAX_KINKS        64u
#define PLAN_SPEED_KINK_WEIGHT 4.0
#define PLAN_SPEED_KINK_H      0.03 /* hk / h */
#define PLAN_SPEED_END_H0      1.0  /* h0 / h */
static int speed_knots(plan_t *pb)
{
    double *xi = malloc(sizeof(double) * 2 * (SPEED_SCAN + 1));
    if (xi == NULL)
    {
        return 0;
    }
    double *rho = xi + SPEED_SCAN + 1, kinks[SPEED_MAX_KINKS];
    unsigned n_k = 0, prev = 0;
    for (unsigned k = 0; k <= SPEED_SCAN; ++k)
    {
        xi[k] = (double)k / SPEED_SCAN;
        double r;
        unsigned arg;
        if (!rate_at(pb, xi[k], &r, &arg))
        {
            free(xi);
            return 0;
        }
        if (k > 0 && arg != prev && r > 0.0 && n_k < SPEED_MAX_KINKS)
        {
            kinks[n_k++] = 0.5 * (xi[k] + xi[k - 1]);
        }
        prev = r > 0.0 ? arg : prev;
    }
    const double h = 1.0 / (pb->n_coef - pb->p);
    const double h0 = PLAN_SPEED_END_H0 * h, hk = PLAN_SPEED_KINK_H * h;
    for (unsigned k = 0; k <= SPEED_SCAN; ++k)
    {
        const double d = fmin(xi[k], 1.0 - xi[k]);
        rho[k] = 1.0 + h / (d + h0);
        for (unsigned q = 0; q < n_k; ++q)
        {
            rho[k] += PLAN_SPEED_KINK_WEIGHT * h / (fabs(xi[k] - kinks[q]) + hk);
        }
    }
    plan_knots_from_density(pb, SPEED_SCAN + 1, xi, rho);
    pb->knot_gen++;
    free(xi);
    return 1;
}

/* A point of the solve: the basis values under it (coefficients first .. first + p), and the
 * quadrature weight (objective points) or the bound of v (constraint points). */
typedef struct
{
    unsigned first;
    double n[P1];
    double a;  /* weight or bound */
    int accel; /* constraint rows: an acceleration row (not v itself) */
} speed_pt_t;

typedef struct
{
    unsigned n;        /* coefficients */
    unsigned n_q, n_c; /* objective and constraint points */
    speed_pt_t *q, *c;
    double *sigma; /* c = sigma y (rescaled between barrier steps) */
} speed_nlp_t;

static double dot_pt(const speed_pt_t *pt, const double *sigma, const double *y)
{
    double s = 0.0;
    for (unsigned j = 0; j < P1; ++j)
    {
        s += pt->n[j] * sigma[pt->first + j] * y[pt->first + j];
    }
    return s;
}

/* Phi = t T(y) - sum log(V - v) - sum log y; INFINITY outside; T in *obj. */
static double phi(const speed_nlp_t *nl, const double *y, double t, double *obj)
{
    double T = 0.0, bar = 0.0;
    for (unsigned i = 0; i < nl->n; ++i)
    {
        if (!(y[i] > 0.0))
        {
            return INFINITY;
        }
        bar -= log(y[i]);
    }
    for (unsigned m = 0; m < nl->n_q; ++m)
    {
        const double u = dot_pt(&nl->q[m], nl->sigma, y);
        if (!(u > 0.0))
        {
            return INFINITY;
        }
        T += nl->q[m].a / sqrt(u);
    }
    for (unsigned m = 0; m < nl->n_c; ++m)
    {
        const double s = nl->c[m].a - dot_pt(&nl->c[m], nl->sigma, y);
        if (!(s > 0.0))
        {
            return INFINITY;
        }
        bar -= log(s);
    }
    if (obj != NULL)
    {
        *obj = T;
    }
    return t * T + bar;
}

/* Band Cholesky in place: hb[i * P1 + k] = H[i][i - k]; 0 if not positive definite. Then
 * solves H d = b (d overwrites b). */
static int band_solve(unsigned n, double *hb, double *b)
{
    for (unsigned i = 0; i < n; ++i)
    {
        const unsigned k0 = i >= P1 - 1 ? i - (P1 - 1) : 0;
        for (unsigned k = k0; k <= i; ++k)
        {
            double s = hb[i * P1 + (i - k)];
            for (unsigned l = k0; l < k; ++l) /* (k - p <= i - p: k0 bounds both bands) */
            {
                s -= hb[i * P1 + (i - l)] * hb[k * P1 + (k - l)];
            }
            if (k == i)
            {
                if (!(s > 0.0))
                {
                    return 0;
                }
                hb[i * P1] = sqrt(s);
            }
            else
            {
                hb[i * P1 + (i - k)] = s / hb[k * P1];
            }
        }
    }
    for (unsigned i = 0; i < n; ++i) /* L z = b */
    {
        const unsigned k0 = i >= P1 - 1 ? i - (P1 - 1) : 0;
        double s = b[i];
        for (unsigned k = k0; k < i; ++k)
        {
            s -= hb[i * P1 + (i - k)] * b[k];
        }
        b[i] = s / hb[i * P1];
    }
    for (unsigned ii = n; ii-- > 0;) /* L^T d = z */
    {
        double s = b[ii];
        for (unsigned k = ii + 1; k < n && k < ii + P1; ++k)
        {
            s -= hb[k * P1 + (k - ii)] * b[k];
        }
        b[ii] = s / hb[ii * P1];
    }
    return 1;
}

static void add_outer(double *hb, const speed_pt_t *pt, const double *sigma, double f)
{
    for (unsigned a = 0; a < P1; ++a)
    {
        const unsigned i = pt->first + a;
        const double fa = f * pt->n[a] * sigma[i];
        for (unsigned b = 0; b <= a; ++b)
        {
            hb[i * P1 + (a - b)] += fa * pt->n[b] * sigma[pt->first + b];
        }
    }
}

/* Barrier Newton from y (strictly feasible) to relative duality gap tol. Returns the Newton
 * steps taken; counts objective evaluations in *evals. */
static unsigned barrier_newton(const speed_nlp_t *nl, double *y, double tol, unsigned *evals)
{
    const unsigned n = nl->n;
    double *g = malloc(sizeof(double) * (n * (P1 + 3)));
    if (g == NULL)
    {
        return 0;
    }
    double *hb = g + n, *d = hb + n * P1, *yt = d + n;
    double T0 = 0.0;
    (void)phi(nl, y, 1.0, &T0);
    const double m_all = (double)(nl->n_c + n);
    double t = m_all / fmax(T0, 1e-300);
    unsigned steps = 0;
    for (unsigned outer = 0; outer < 40; ++outer)
    {
        for (unsigned inner = 0; inner < 80; ++inner)
        {
            memset(g, 0, sizeof(double) * n);
            memset(hb, 0, sizeof(double) * n * P1);
            for (unsigned i = 0; i < n; ++i)
            {
                g[i] = -1.0 / y[i];
                hb[i * P1] = 1.0 / (y[i] * y[i]);
            }
            for (unsigned m = 0; m < nl->n_q; ++m)
            {
                const speed_pt_t *pt = &nl->q[m];
                const double u = dot_pt(pt, nl->sigma, y), iu = 1.0 / sqrt(u);
                const double g1 = -0.5 * t * pt->a * iu / u, h1 = 0.75 * t * pt->a * iu / (u * u);
                for (unsigned a = 0; a < P1; ++a)
                {
                    g[pt->first + a] += g1 * pt->n[a] * nl->sigma[pt->first + a];
                }
                add_outer(hb, pt, nl->sigma, h1);
            }
            for (unsigned m = 0; m < nl->n_c; ++m)
            {
                const speed_pt_t *pt = &nl->c[m];
                const double is = 1.0 / (pt->a - dot_pt(pt, nl->sigma, y));
                for (unsigned a = 0; a < P1; ++a)
                {
                    g[pt->first + a] += is * pt->n[a] * nl->sigma[pt->first + a];
                }
                add_outer(hb, pt, nl->sigma, is * is);
            }
            for (unsigned i = 0; i < n; ++i)
            {
                d[i] = -g[i];
            }
            if (!band_solve(n, hb, d))
            {
                break;
            }
            double lam2 = 0.0;
            for (unsigned i = 0; i < n; ++i)
            {
                lam2 -= g[i] * d[i];
            }
            ++steps;
            /* lam2 / 2 is what Newton still expects to gain in phi, lam2 / (2 t) in T: far
             * below the gap at 1e-6, or at 1e-12 of phi, below which phi's rounding (t T reaches
             * 1e10) hides it */
            const double f0 = phi(nl, y, t, NULL);
            if (!(lam2 > fmax(1e-6, 1e-12 * fabs(f0))))
            {
                break;
            }
            /* the longest step that stays inside (0.99 of the way to the nearest bound) */
            double alpha = 1.0;
            for (unsigned i = 0; i < n; ++i)
            {
                if (d[i] < 0.0)
                {
                    alpha = fmin(alpha, -0.99 * y[i] / d[i]);
                }
            }
            for (unsigned m = 0; m < nl->n_c; ++m)
            {
                const double ds = dot_pt(&nl->c[m], nl->sigma, d);
                if (ds > 0.0)
                {
                    alpha = fmin(alpha, 0.99 * (nl->c[m].a - dot_pt(&nl->c[m], nl->sigma, y)) / ds);
                }
            }
            int moved = 0;
            for (unsigned ls = 0; ls < 30 && !moved; ++ls, alpha *= 0.5)
            {
                for (unsigned i = 0; i < n; ++i)
                {
                    yt[i] = y[i] + alpha * d[i];
                }
                ++*evals;
                moved = phi(nl, yt, t, NULL) <= f0 - 0.25 * alpha * lam2;
            }
            if (!moved)
            {
                break; /* no decrease that rounding lets one see: this t is done */
            }
            memcpy(y, yt, sizeof(double) * n);
        }
        double T;
        (void)phi(nl, y, t, &T);
        if (m_all / t < tol * T)
        {
            break;
        }
        t *= 8.0;
        /* rescale: c = sigma y with y = 1 again (Newton is affine invariant; the rounding is not,
         * and the end coefficients move by decades from the start) */
        for (unsigned i = 0; i < n; ++i)
        {
            nl->sigma[i] *= y[i];
            y[i] = 1.0;
        }
    }
    free(g);
    return steps;
}

/* Basis values of point xi into pt. */
static void basis_at(const plan_t *pb, double xi, speed_pt_t *pt)
{
    const unsigned span = plan_find_span(pb->n_coef, pb->p, pb->knots, xi);
    double nv[PLAN_MAX_P + 1];
    plan_basis_vals(span, pb->p, pb->knots, xi, nv);
    pt->first = span - pb->p;
    for (unsigned j = 0; j < P1; ++j)
    {
        pt->n[j] = nv[j];
    }
}

#define SPEED_CON_PER_INTERVAL 48u /* constraint points per knot interval */

/* The ends. The infimum has every point at the speed limit, which needs an infinite
 * acceleration at both ends; the C3 start and stop are bought by two bounds that only the ends
 * meet: |q_j''| <= qd_max_j / tau (tau = PLAN_SPEED_RAMP t_inf) within PLAN_SPEED_ZONE of either
 * end, linear in c like the speed, and v <= V(xi_c) within xi_c = PLAN_SPEED_CAP of either end
 * (without it v(0) grows without bound, the acceleration then jumps within microseconds and the
 * plan's voltage peaks at 18 kV on minimal). Each end then costs about tau / 2 plus the capped
 * stretch; on minimal (README, "Issue 9: speed limits alone (round 6)") tau = 3.9 ms and
 * xi_c = 0.045 leave the plan 0.27 % over the infimum with the voltage table's peak at 1.37 kV
 * (the table of the SLSQP plan before: 4.8 % over it, 121 V): the shorter the ramp, the larger
 * the voltage, which the task does not bound. What the table format can hold does bound it
 * (version 2: u_sat = 2 x the table's peak in a uint32 of microvolts, 2147 V): where the table
 * would peak above PLAN_SPEED_TABLE_U, tau and xi_c grow (x2, x1.2) and the problem is solved
 * again, up to PLAN_SPEED_RETRIES times. */
#define PLAN_SPEED_RAMP    1.5e-3 /* tau / t_inf */
#define PLAN_SPEED_CAP     0.045
#define PLAN_SPEED_ZONE    0.15
#define PLAN_SPEED_TABLE_U 2000.0 /* V */
#define PLAN_SPEED_RETRIES 6u
/* Newton stops at this relative duality gap; the speed bound is met with this margin (the
 * repair on the task's grid then takes the time scale to the limit) */
#define PLAN_SPEED_GAP     1e-6
#define PLAN_SPEED_MARGIN  1e-4

#define SPEED_CON_PER_INTERVAL 48u /* constraint points per knot interval */

/* Constraint rows for the ends' acceleration bound at xi (two per joint with a speed limit). */
static int accel_rows(const plan_t *pb, double xi, double tau, speed_pt_t *rows, unsigned *n_rows)
{
    double p7[4], ders[PLAN_ORDERS][PLAN_MAX_P + 1];
    plan_p7(xi, p7);
    scara_jgeom_t geo;
    if (scara_jpath_eval_values(&pb->jpath, pb->gamma_f * p7[0], &geo) != SCARA_OK)
    {
        return 0;
    }
    const unsigned p = pb->p, span = plan_find_span(pb->n_coef, p, pb->knots, xi);
    plan_basis_ders(span, p, pb->knots, xi, ders);
    const double its2 = 1.0 / (pb->t_scale * pb->t_scale), gf = pb->gamma_f;
    for (unsigned j = 0; j < pb->pr->robot.n_joints; ++j)
    {
        const double bq = plan_bound(pb, SCARA_LIM_QD, j);
        if (!isfinite(bq))
        {
            continue;
        }
        speed_pt_t *r0 = &rows[(*n_rows)++], *r1 = &rows[(*n_rows)++];
        r0->first = r1->first = span - p;
        r0->a = r1->a = bq / tau;
        r0->accel = r1->accel = 1;
        for (unsigned k = 0; k < P1; ++k)
        {
            /* q'' = q_j'' gamma_d^2 + q_j' gamma_dd, gamma_d^2 = (gamma_f P7')^2 v, gamma_dd =
             * gamma_f (P7'' v + P7' v' / 2), v = c / t_scale^2 */
            const double e = its2 * (geo.q[2][j] * gf * gf * p7[1] * p7[1] * ders[0][k] +
                                     geo.q[1][j] * gf * (p7[2] * ders[0][k] + 0.5 * p7[1] * ders[1][k]));
            r0->n[k] = e;
            r1->n[k] = -e;
        }
    }
    return 1;
}

/* The points of one solve on the current knots (quadrature in q, bounds in c); 0 if the path
 * could not be evaluated. */
static int speed_points(const plan_t *pb, double tau, double xc, speed_pt_t *q, speed_pt_t *c, unsigned *n_c)
{
    const unsigned n = pb->n_coef, p = pb->p;
    int ok = 1;
    const double cap0 = v_bound(pb, xc, &ok), cap1 = v_bound(pb, 1.0 - xc, &ok);
    if (!ok || !(cap0 > 0.0) || !(cap1 > 0.0))
    {
        return 0;
    }
    /* quadrature as plan_phase_times: 3-point Gauss-Legendre on eighths of each knot interval */
    static const double node = 0.7745966692414834, w_out = 5.0 / 9.0, w_mid = 8.0 / 9.0;
    unsigned kq = 0, kc = 0;
    for (unsigned i = p; i < n && ok; ++i)
    {
        const double a = pb->knots[i], b = pb->knots[i + 1];
        for (unsigned s = 0; s < SCARA_PLAN_SUB; ++s)
        {
            const double a1 = a + (b - a) * s / SCARA_PLAN_SUB, b1 = a + (b - a) * (s + 1) / SCARA_PLAN_SUB;
            const double mid = 0.5 * (a1 + b1), half = 0.5 * (b1 - a1);
            const double xs[3] = {mid - half * node, mid, mid + half * node}, ws[3] = {w_out, w_mid, w_out};
            for (unsigned g = 0; g < 3; ++g, ++kq)
            {
                basis_at(pb, xs[g], &q[kq]);
                q[kq].a = half * ws[g];
            }
        }
        for (unsigned s = 0; s < SPEED_CON_PER_INTERVAL + (i + 1 == n) && ok; ++s)
        {
            const double xi = a + (b - a) * s / SPEED_CON_PER_INTERVAL, d = fmin(xi, 1.0 - xi);
            const double vb = xi < xc ? cap0 : xi > 1.0 - xc ? cap1 : v_bound(pb, xi, &ok);
            if (isfinite(vb))
            {
                basis_at(pb, xi, &c[kc]);
                c[kc].accel = 0;
                c[kc++].a = vb * (1.0 - PLAN_SPEED_MARGIN);
            }
            /* (at the ends themselves the acceleration row vanishes) */
            if (ok && d > 0.0 && d <= PLAN_SPEED_ZONE)
            {
                ok = accel_rows(pb, xi, tau, c, &kc);
            }
        }
    }
    *n_c = kc;
    return ok;
}

/* A strictly feasible start: each coefficient half the smallest speed bound over its support
 * (v is a convex combination of the coefficients under a point), scaled down until the
 * acceleration rows hold with room (they are linear in c). */
static void feasible_start(unsigned n, const speed_pt_t *c, unsigned n_c, double *sigma, double *y)
{
    for (unsigned i = 0; i < n; ++i)
    {
        sigma[i] = INFINITY;
        y[i] = 1.0;
    }
    for (unsigned m = 0; m < n_c; ++m)
    {
        for (unsigned j = 0; j < P1; ++j)
        {
            if (!c[m].accel && c[m].n[j] > 0.0)
            {
                sigma[c[m].first + j] = fmin(sigma[c[m].first + j], 0.5 * c[m].a);
            }
        }
    }
    for (unsigned i = 0; i < n; ++i)
    {
        sigma[i] = isfinite(sigma[i]) ? sigma[i] : 1.0;
    }
    double lam = 1.0;
    for (unsigned m = 0; m < n_c; ++m)
    {
        double sv = 0.0;
        for (unsigned j = 0; j < P1; ++j)
        {
            sv += c[m].n[j] * sigma[c[m].first + j];
        }
        if (sv > 0.5 * c[m].a)
        {
            lam = fmin(lam, 0.5 * c[m].a / sv);
        }
    }
    for (unsigned i = 0; i < n; ++i)
    {
        sigma[i] *= lam;
    }
}

/* The largest |U| of the voltage table the coefficients x (z = 1) give; INFINITY on failure. */
static double table_peak(plan_t *pb, const double *x)
{
    scara_profile_t *prof = malloc(sizeof *prof);
    if (prof == NULL)
    {
        return INFINITY;
    }
    plan_profile_from(pb, x, prof);
    uint32_t ns;
    double *volts = plan_table_of(pb, prof, &ns);
    double peak = INFINITY;
    if (volts != NULL)
    {
        peak = 0.0;
        for (size_t k = 0; k < (size_t)pb->pr->robot.n_joints * ns; ++k)
        {
            peak = fmax(peak, fabs(volts[k]));
        }
    }
    free(volts);
    free(prof);
    return peak;
}

scara_status_t plan_speed_solve(plan_t *pb, double *x)
{
    if (!speed_knots(pb))
    {
        return SCARA_OK; /* keep the knots and the start: the caller's solve */
    }
    const unsigned n = pb->n_coef, n_int = n - pb->p;
    const unsigned n_q = n_int * SCARA_PLAN_SUB * 3;
    const unsigned n_c_max = (n_int * SPEED_CON_PER_INTERVAL + 1) * (1 + 2 * SCARA_MAX_JOINTS);
    speed_pt_t *q = malloc(sizeof(speed_pt_t) * (n_q + n_c_max));
    double *sigma = malloc(sizeof(double) * (3 * n + 1)); /* sigma, y, and x with z */
    if (q == NULL || sigma == NULL)
    {
        free(q);
        free(sigma);
        return SCARA_E_INTERNAL;
    }
    double *y = sigma + n, *xs = y + n;
    speed_pt_t *c = q + n_q;
    double tau = PLAN_SPEED_RAMP * pb->t_scale, xc = PLAN_SPEED_CAP;
    int have = 0;
    for (unsigned r = 0; r <= PLAN_SPEED_RETRIES; ++r, tau *= 2.0, xc = fmin(1.2 * xc, 0.25))
    {
        unsigned n_c = 0, evals = 0;
        if (!speed_points(pb, tau, xc, q, c, &n_c))
        {
            break;
        }
        feasible_start(n, c, n_c, sigma, y);
        speed_nlp_t nl = {n, n_q, n_c, q, c, sigma};
        pb->res->newton_steps += barrier_newton(&nl, y, PLAN_SPEED_GAP, &evals);
        pb->evals += evals;
        for (unsigned i = 0; i < n; ++i)
        {
            xs[i] = sigma[i] * y[i];
        }
        xs[pb->n_free] = 1.0;
        have = 1;
        memcpy(x, xs, sizeof(double) * (pb->n_free + 1));
        if (table_peak(pb, xs) <= PLAN_SPEED_TABLE_U)
        {
            break;
        }
    }
    free(q);
    free(sigma);
    if (have)
    {
        plan_set_coef(pb, x);
    }
    return plan_set_grid(pb, pb->grid);
}
