#include "scara_path.h"

#include <string.h>

static int valid_elbow(int elbow)
{
    return elbow == 1 || elbow == -1;
}

static int finite3(const scara_real_t p[3])
{
    return isfinite(p[0]) && isfinite(p[1]) && isfinite(p[2]);
}

static void path_clear(scara_path_t *path, scara_path_kind_t kind, int elbow)
{
    memset(path, 0, sizeof *path);
    path->kind = kind;
    path->elbow = elbow;
}

scara_status_t scara_path_init_spiral(scara_path_t *path, scara_real_t gamma_f, int elbow)
{
    if (path == NULL || !valid_elbow(elbow) || !isfinite(gamma_f) || gamma_f <= SCARA_R(0.0))
    {
        return SCARA_E_ARG;
    }
    path_clear(path, SCARA_PATH_SPIRAL, elbow);
    path->gamma_f = gamma_f;
    return SCARA_OK;
}

scara_status_t scara_path_init_line(scara_path_t *path, const scara_real_t p0[3], const scara_real_t p1[3],
                                    int elbow)
{
    if (path == NULL || p0 == NULL || p1 == NULL || !valid_elbow(elbow) || !finite3(p0) || !finite3(p1))
    {
        return SCARA_E_ARG;
    }
    scara_real_t d[3] = {p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]};
    scara_real_t len = SCARA_SQRT(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    if (!(len > SCARA_R(0.0)))
    {
        return SCARA_E_PATH;
    }
    path_clear(path, SCARA_PATH_LINE, elbow);
    path->gamma_f = len;
    for (int a = 0; a < 3; ++a)
    {
        path->p0[a] = p0[a];
        path->u[a] = d[a] / len;
    }
    return SCARA_OK;
}

scara_status_t scara_path_init_arc(scara_path_t *path, const scara_real_t centre[3], scara_real_t radius,
                                   scara_real_t theta0, scara_real_t theta1, int elbow)
{
    if (path == NULL || centre == NULL || !valid_elbow(elbow) || !finite3(centre) || !isfinite(radius) ||
        !isfinite(theta0) || !isfinite(theta1))
    {
        return SCARA_E_ARG;
    }
    if (!(radius > SCARA_R(0.0)) || !(theta0 != theta1))
    {
        return SCARA_E_PATH;
    }
    path_clear(path, SCARA_PATH_ARC, elbow);
    memcpy(path->centre, centre, sizeof path->centre);
    path->radius = radius;
    path->theta0 = theta0;
    path->sense = theta1 > theta0 ? SCARA_R(1.0) : SCARA_R(-1.0);
    path->gamma_f = radius * SCARA_FABS(theta1 - theta0);
    return SCARA_OK;
}

/* Natural quintic spline.
 * On a segment of length h with end values f0, f1, first derivatives d0, d1 and second
 * derivatives s0, s1 the quintic Hermite polynomial in u = (gamma - t)/h has
 *   c3 = 10 df - 6 h d0 - 4 h d1 - 3/2 h^2 s0 + 1/2 h^2 s1,   df = f1 - f0
 *   c4 = -15 df + 8 h d0 + 7 h d1 + 3/2 h^2 s0 - h^2 s1
 *   c5 = 6 df - 3 h d0 - 3 h d1 - 1/2 h^2 s0 + 1/2 h^2 s1.
 * The unknowns are (d_i, s_i) at every knot; the equations are continuity of the third and
 * fourth derivatives at inner knots and r''' = r'''' = 0 at both ends. Per segment, the
 * third derivative at its start and end, and the fourth, as coefficients on
 * (f0, f1, d0, d1, s0, s1), times h^3 (h^4):                                              */
static const scara_real_t k_t0[6] = {-60, 60, -36, -24, -9, 3};       /* 6 c3              */
static const scara_real_t k_t1[6] = {-60, 60, -24, -36, -3, 9};       /* 6c3 + 24c4 + 60c5 */
static const scara_real_t k_q0[6] = {360, -360, 192, 168, 36, -24};   /* 24 c4             */
static const scara_real_t k_q1[6] = {-360, 360, -168, -192, -24, 36}; /* 24c4 + 120c5    */

#define SPLINE_UNK (2 * SCARA_SPLINE_MAX_POINTS)
#define BAND_LO    3                 /* sub-diagonals of the system */
#define BAND_W     (3 * BAND_LO + 1) /* row window: BAND_LO left, 2 BAND_LO right after pivoting */

typedef struct
{
    scara_real_t a[SPLINE_UNK][BAND_W]; /* row i holds columns i - BAND_LO .. i + 2 BAND_LO */
    scara_real_t b[SPLINE_UNK][3];
    unsigned n;
} band_system_t;

static scara_real_t *band_at(band_system_t *s, unsigned row, unsigned col)
{
    return &s->a[row][col + BAND_LO - row];
}

/* Adds coef * (derivative map k on segment seg) to row `row`, moving the known values to the
 * right-hand side. */
static void add_segment_terms(band_system_t *s, unsigned row, const scara_real_t k[6], scara_real_t scale,
                              unsigned seg, scara_real_t h, const scara_real_t points[])
{
    /* columns of d_seg, d_seg+1, s_seg, s_seg+1 and their powers of h */
    const unsigned cols[4] = {2 * seg, 2 * seg + 2, 2 * seg + 1, 2 * seg + 3};
    const scara_real_t hp[4] = {h, h, h * h, h * h};
    for (unsigned j = 0; j < 4; ++j)
    {
        *band_at(s, row, cols[j]) += scale * k[2 + j] * hp[j];
    }
    for (unsigned axis = 0; axis < 3; ++axis)
    {
        s->b[row][axis] -= scale * (k[0] * points[3 * seg + axis] + k[1] * points[3 * seg + 3 + axis]);
    }
}

static scara_status_t band_solve(band_system_t *s)
{
    const unsigned n = s->n;
    for (unsigned k = 0; k < n; ++k)
    {
        unsigned last = k + BAND_LO < n ? k + BAND_LO : n - 1;
        unsigned piv = k;
        for (unsigned i = k + 1; i <= last; ++i)
        {
            if (SCARA_FABS(*band_at(s, i, k)) > SCARA_FABS(*band_at(s, piv, k)))
            {
                piv = i;
            }
        }
        scara_real_t pv = *band_at(s, piv, k);
        if (!(SCARA_FABS(pv) > SCARA_R(0.0)))
        {
            return SCARA_E_PATH;
        }
        unsigned right = k + 2 * BAND_LO < n ? k + 2 * BAND_LO : n - 1;
        if (piv != k)
        {
            for (unsigned j = k; j <= right; ++j)
            {
                scara_real_t t = *band_at(s, k, j);
                *band_at(s, k, j) = *band_at(s, piv, j);
                *band_at(s, piv, j) = t;
            }
            for (unsigned axis = 0; axis < 3; ++axis)
            {
                scara_real_t t = s->b[k][axis];
                s->b[k][axis] = s->b[piv][axis];
                s->b[piv][axis] = t;
            }
        }
        for (unsigned i = k + 1; i <= last; ++i)
        {
            scara_real_t f = *band_at(s, i, k) / pv;
            if (f == SCARA_R(0.0))
            {
                continue;
            }
            for (unsigned j = k; j <= right; ++j)
            {
                *band_at(s, i, j) -= f * *band_at(s, k, j);
            }
            for (unsigned axis = 0; axis < 3; ++axis)
            {
                s->b[i][axis] -= f * s->b[k][axis];
            }
        }
    }
    for (unsigned kk = n; kk-- > 0;)
    {
        unsigned right = kk + 2 * BAND_LO < n ? kk + 2 * BAND_LO : n - 1;
        for (unsigned axis = 0; axis < 3; ++axis)
        {
            scara_real_t acc = s->b[kk][axis];
            for (unsigned j = kk + 1; j <= right; ++j)
            {
                acc -= *band_at(s, kk, j) * s->b[j][axis];
            }
            s->b[kk][axis] = acc / *band_at(s, kk, kk);
        }
    }
    return SCARA_OK;
}

scara_status_t scara_path_init_spline(scara_path_t *path, const scara_real_t points[], unsigned n_points,
                                      int elbow)
{
    if (path == NULL || points == NULL || !valid_elbow(elbow))
    {
        return SCARA_E_ARG;
    }
    if (n_points > SCARA_SPLINE_MAX_POINTS)
    {
        return SCARA_E_CAPACITY;
    }
    if (n_points < 3)
    {
        return SCARA_E_PATH;
    }
    for (unsigned i = 0; i < n_points; ++i)
    {
        if (!finite3(&points[3 * i]))
        {
            return SCARA_E_ARG;
        }
    }
    path_clear(path, SCARA_PATH_SPLINE, elbow);
    path->n_points = n_points;
    path->knots[0] = SCARA_R(0.0);
    for (unsigned i = 0; i + 1 < n_points; ++i)
    {
        const scara_real_t *a = &points[3 * i], *b = &points[3 * i + 3];
        scara_real_t dx = b[0] - a[0], dy = b[1] - a[1], dz = b[2] - a[2];
        scara_real_t h = SCARA_SQRT(dx * dx + dy * dy + dz * dz);
        if (!(h > SCARA_R(0.0)))
        {
            return SCARA_E_PATH;
        }
        path->knots[i + 1] = path->knots[i] + h;
    }
    path->gamma_f = path->knots[n_points - 1];

    /* The system is large for a stack frame on an MCU; splines are set up on the host. */
    band_system_t sys;
    memset(&sys, 0, sizeof sys);
    sys.n = 2 * n_points;
    const unsigned last = n_points - 1;
    for (unsigned i = 0; i < n_points; ++i)
    {
        if (i < last) /* segment i starts here: its third and fourth derivative at the start */
        {
            scara_real_t h = path->knots[i + 1] - path->knots[i];
            add_segment_terms(&sys, 2 * i, k_t0, SCARA_R(1.0) / (h * h * h), i, h, points);
            add_segment_terms(&sys, 2 * i + 1, k_q0, SCARA_R(1.0) / (h * h * h * h), i, h, points);
        }
        if (i > 0) /* segment i-1 ends here: continuity (inner knot) or zero (last knot) */
        {
            scara_real_t h = path->knots[i] - path->knots[i - 1];
            add_segment_terms(&sys, 2 * i, k_t1, SCARA_R(-1.0) / (h * h * h), i - 1, h, points);
            add_segment_terms(&sys, 2 * i + 1, k_q1, SCARA_R(-1.0) / (h * h * h * h), i - 1, h, points);
        }
    }
    scara_status_t st = band_solve(&sys);
    if (st != SCARA_OK)
    {
        return st;
    }
    for (unsigned seg = 0; seg < last; ++seg)
    {
        scara_real_t h = path->knots[seg + 1] - path->knots[seg];
        for (unsigned axis = 0; axis < 3; ++axis)
        {
            scara_real_t df = points[3 * seg + 3 + axis] - points[3 * seg + axis];
            scara_real_t d0 = h * sys.b[2 * seg][axis], d1 = h * sys.b[2 * seg + 2][axis];
            scara_real_t s0 = h * h * sys.b[2 * seg + 1][axis];
            scara_real_t s1 = h * h * sys.b[2 * seg + 3][axis];
            /* coefficients in u, then rescaled to powers of (gamma - t) */
            scara_real_t c[6];
            c[0] = points[3 * seg + axis];
            c[1] = d0;
            c[2] = SCARA_R(0.5) * s0;
            c[3] = SCARA_R(10.0) * df - SCARA_R(6.0) * d0 - SCARA_R(4.0) * d1 - SCARA_R(1.5) * s0 +
                   SCARA_R(0.5) * s1;
            c[4] = SCARA_R(-15.0) * df + SCARA_R(8.0) * d0 + SCARA_R(7.0) * d1 + SCARA_R(1.5) * s0 - s1;
            c[5] = SCARA_R(6.0) * df - SCARA_R(3.0) * d0 - SCARA_R(3.0) * d1 - SCARA_R(0.5) * s0 +
                   SCARA_R(0.5) * s1;
            scara_real_t hk = SCARA_R(1.0);
            for (unsigned k = 0; k < 6; ++k)
            {
                path->coef[seg][axis][k] = c[k] / hk;
                hk *= h;
            }
        }
    }
    return SCARA_OK;
}

/* d^k/dgamma^k of sin and cos at gamma: the derivatives cycle with period 4. */
static void sincos_derivs(scara_real_t g, scara_real_t sd[SCARA_PATH_ORDERS],
                          scara_real_t cd[SCARA_PATH_ORDERS])
{
    scara_real_t s = SCARA_SIN(g), c = SCARA_COS(g);
    const scara_real_t sc[4] = {s, c, -s, -c};
    for (int k = 0; k < SCARA_PATH_ORDERS; ++k)
    {
        sd[k] = sc[k % 4];
        cd[k] = sc[(k + 1) % 4];
    }
}

static void eval_spiral(scara_real_t g, scara_real_t r[SCARA_PATH_ORDERS][3])
{
    static const scara_real_t binom[SCARA_PATH_ORDERS][SCARA_PATH_ORDERS] = {
        {1, 0, 0, 0, 0}, {1, 1, 0, 0, 0}, {1, 2, 1, 0, 0}, {1, 3, 3, 1, 0}, {1, 4, 6, 4, 1}};
    scara_real_t sd[SCARA_PATH_ORDERS], cd[SCARA_PATH_ORDERS], rho[SCARA_PATH_ORDERS];
    sincos_derivs(g, sd, cd);
    /* rho = 0.4 - 0.1 g cos g; (g cos g)^(k) = g cos^(k) g + k cos^(k-1) g */
    rho[0] = SCARA_R(0.4) - SCARA_R(0.1) * g * cd[0];
    for (int k = 1; k < SCARA_PATH_ORDERS; ++k)
    {
        rho[k] = SCARA_R(-0.1) * (g * cd[k] + (scara_real_t)k * cd[k - 1]);
    }
    /* unrolled: the binomials become constants (the same operations) */
#pragma GCC unroll 5
    for (int k = 0; k < SCARA_PATH_ORDERS; ++k)
    {
        scara_real_t x = SCARA_R(0.0), y = SCARA_R(0.0);
#pragma GCC unroll 5
        for (int j = 0; j <= k; ++j)
        {
            x += binom[k][j] * rho[j] * sd[k - j];
            y += binom[k][j] * rho[j] * cd[k - j];
        }
        r[k][0] = x;
        r[k][1] = SCARA_R(0.5) * y;
        r[k][2] = SCARA_R(0.0);
    }
}

static void eval_arc(const scara_path_t *p, scara_real_t g, scara_real_t r[SCARA_PATH_ORDERS][3])
{
    scara_real_t sd[SCARA_PATH_ORDERS], cd[SCARA_PATH_ORDERS];
    scara_real_t w = p->sense / p->radius; /* dtheta/dgamma */
    sincos_derivs(p->theta0 + w * g, sd, cd);
    scara_real_t scale = p->radius;
    for (int k = 0; k < SCARA_PATH_ORDERS; ++k)
    {
        r[k][0] = scale * cd[k];
        r[k][1] = scale * sd[k];
        r[k][2] = SCARA_R(0.0);
        scale *= w;
    }
    r[0][0] += p->centre[0];
    r[0][1] += p->centre[1];
    r[0][2] = p->centre[2];
}

static void eval_spline(const scara_path_t *p, scara_real_t g, scara_real_t r[SCARA_PATH_ORDERS][3])
{
    unsigned seg = 0;
    while (seg + 2 < p->n_points && g >= p->knots[seg + 1])
    {
        ++seg;
    }
    scara_real_t t = g - p->knots[seg];
    for (unsigned axis = 0; axis < 3; ++axis)
    {
        const scara_real_t *c = p->coef[seg][axis];
        /* Horner for the value and each derivative: d^k/dt^k sum c_j t^j */
        for (unsigned k = 0; k < SCARA_PATH_ORDERS; ++k)
        {
            scara_real_t acc = SCARA_R(0.0);
            for (unsigned j = 6; j-- > k;)
            {
                scara_real_t fall = SCARA_R(1.0); /* j (j-1) ... (j-k+1) */
                for (unsigned m = 0; m < k; ++m)
                {
                    fall *= (scara_real_t)(j - m);
                }
                acc = acc * t + fall * c[j];
            }
            r[k][axis] = acc;
        }
    }
}

void scara_path_eval(const scara_path_t *path, scara_real_t gamma, scara_real_t r[SCARA_PATH_ORDERS][3])
{
    switch (path->kind)
    {
    case SCARA_PATH_SPIRAL:
        eval_spiral(gamma, r);
        break;
    case SCARA_PATH_LINE:
        memset(r, 0, sizeof(scara_real_t) * SCARA_PATH_ORDERS * 3);
        for (int a = 0; a < 3; ++a)
        {
            r[0][a] = path->p0[a] + path->u[a] * gamma;
            r[1][a] = path->u[a];
        }
        break;
    case SCARA_PATH_ARC:
        eval_arc(path, gamma, r);
        break;
    case SCARA_PATH_SPLINE:
        eval_spline(path, gamma, r);
        break;
    }
}
