/* scara_tune.c: loop gains from the nominal model. See scara_tune.h. */
#include "scara_tune.h"

#include <math.h>
#include <stddef.h>
#include <string.h>

#define PI          3.14159265358979323846
#define MAXN        4     /* plant states (3) + the input, for the augmented exponential */
#define SCAN_POINTS 2000u /* log grid from w_c / 1000 to the Nyquist frequency */

typedef struct
{
    double re, im;
} cx_t;

static cx_t cx(double re, double im)
{
    cx_t z = {re, im};
    return z;
}
static cx_t cadd(cx_t a, cx_t b)
{
    return cx(a.re + b.re, a.im + b.im);
}
static cx_t csub(cx_t a, cx_t b)
{
    return cx(a.re - b.re, a.im - b.im);
}
static cx_t cmul(cx_t a, cx_t b)
{
    return cx(a.re * b.re - a.im * b.im, a.re * b.im + a.im * b.re);
}
static cx_t cdiv(cx_t a, cx_t b)
{
    const double d = b.re * b.re + b.im * b.im;
    return cx((a.re * b.re + a.im * b.im) / d, (a.im * b.re - a.re * b.im) / d);
}
static cx_t cscale(cx_t a, double s)
{
    return cx(a.re * s, a.im * s);
}
static double cabs2(cx_t a)
{
    return hypot(a.re, a.im);
}

/* ---- the plant: continuous state space, exact ZOH discretisation ------------------------- */

typedef struct
{
    unsigned n;               /* states: q, qd (, I) */
    double phi[3][3], gam[3]; /* x+ = phi x + gam U over one period */
} dplant_t;

/* e^M for an m x m matrix (m <= MAXN): scaling and squaring with a Taylor series of degree 16
 * on the scaled matrix (norm <= 1/2: truncation below 1e-19 relative). */
static void expm(unsigned m, double a[MAXN][MAXN], double out[MAXN][MAXN])
{
    double norm = 0.0;
    for (unsigned i = 0; i < m; ++i)
    {
        double row = 0.0;
        for (unsigned j = 0; j < m; ++j)
        {
            row += fabs(a[i][j]);
        }
        norm = fmax(norm, row);
    }
    int squarings = 0;
    while (norm > 0.5 && squarings < 60)
    {
        norm *= 0.5;
        squarings++;
    }
    const double scale = ldexp(1.0, -squarings);
    double term[MAXN][MAXN], sum[MAXN][MAXN], tmp[MAXN][MAXN];
    for (unsigned i = 0; i < m; ++i)
    {
        for (unsigned j = 0; j < m; ++j)
        {
            term[i][j] = i == j ? 1.0 : 0.0;
            sum[i][j] = term[i][j];
        }
    }
    for (int k = 1; k <= 16; ++k)
    {
        for (unsigned i = 0; i < m; ++i)
        {
            for (unsigned j = 0; j < m; ++j)
            {
                double s = 0.0;
                for (unsigned l = 0; l < m; ++l)
                {
                    s += term[i][l] * a[l][j] * scale;
                }
                tmp[i][j] = s / k;
            }
        }
        for (unsigned i = 0; i < m; ++i)
        {
            for (unsigned j = 0; j < m; ++j)
            {
                term[i][j] = tmp[i][j];
                sum[i][j] += term[i][j];
            }
        }
    }
    for (int s = 0; s < squarings; ++s)
    {
        for (unsigned i = 0; i < m; ++i)
        {
            for (unsigned j = 0; j < m; ++j)
            {
                double v = 0.0;
                for (unsigned l = 0; l < m; ++l)
                {
                    v += sum[i][l] * sum[l][j];
                }
                tmp[i][j] = v;
            }
        }
        memcpy(sum, tmp, sizeof sum);
    }
    memcpy(out, sum, sizeof sum);
}

static int plant_ok(const scara_tune_plant_t *p)
{
    return p != NULL && isfinite(p->j) && p->j > 0 && isfinite(p->fv) && p->fv >= 0 && isfinite(p->r) &&
           p->r > 0 && isfinite(p->l) && p->l >= 0 && isfinite(p->kt) && p->kt > 0 && isfinite(p->kb) &&
           p->kb >= 0 && isfinite(p->gear) && p->gear > 0 && isfinite(p->period) && p->period > 0 &&
           p->delay_ticks <= 4u;
}

static void discretise(const scara_tune_plant_t *p, dplant_t *d)
{
    double a[MAXN][MAXN] = {{0}}, e[MAXN][MAXN];
    const double nk = p->gear * p->kt, nb = p->gear * p->kb, t = p->period;
    if (p->l > 0)
    {
        d->n = 3;
        a[0][1] = 1.0;
        a[1][1] = -p->fv / p->j;
        a[1][2] = nk / p->j;
        a[2][1] = -nb / p->l;
        a[2][2] = -p->r / p->l;
        a[2][3] = 1.0 / p->l; /* the input column of the augmented matrix */
    }
    else
    {
        d->n = 2; /* I = (U - Kb N qd) / R is algebraic */
        a[0][1] = 1.0;
        a[1][1] = -(p->fv + nk * nb / p->r) / p->j;
        a[1][2] = nk / (p->r * p->j);
    }
    const unsigned m = d->n + 1u;
    for (unsigned i = 0; i < m; ++i)
    {
        for (unsigned j = 0; j < m; ++j)
        {
            a[i][j] *= t;
        }
    }
    expm(m, a, e);
    for (unsigned i = 0; i < d->n; ++i)
    {
        for (unsigned j = 0; j < d->n; ++j)
        {
            d->phi[i][j] = e[i][j];
        }
        d->gam[i] = e[i][d->n];
    }
}

/* P(z) = [1 0 0] (z I - phi)^-1 gam: a complex solve by Gaussian elimination (n <= 3). */
static cx_t plant_at(const dplant_t *d, cx_t z)
{
    const unsigned n = d->n;
    cx_t m[3][4];
    for (unsigned i = 0; i < n; ++i)
    {
        for (unsigned j = 0; j < n; ++j)
        {
            m[i][j] = cx((i == j ? z.re : 0.0) - d->phi[i][j], i == j ? z.im : 0.0);
        }
        m[i][n] = cx(d->gam[i], 0.0);
    }
    for (unsigned c = 0; c < n; ++c)
    {
        unsigned piv = c;
        for (unsigned r = c + 1; r < n; ++r)
        {
            if (cabs2(m[r][c]) > cabs2(m[piv][c]))
            {
                piv = r;
            }
        }
        for (unsigned j = 0; j <= n; ++j)
        {
            cx_t t = m[c][j];
            m[c][j] = m[piv][j];
            m[piv][j] = t;
        }
        for (unsigned r = c + 1; r < n; ++r)
        {
            const cx_t f = cdiv(m[r][c], m[c][c]);
            for (unsigned j = c; j <= n; ++j)
            {
                m[r][j] = csub(m[r][j], cmul(f, m[c][j]));
            }
        }
    }
    cx_t x[3];
    for (unsigned r = n; r-- > 0;)
    {
        cx_t s = m[r][n];
        for (unsigned j = r + 1; j < n; ++j)
        {
            s = csub(s, cmul(m[r][j], x[j]));
        }
        x[r] = cdiv(s, m[r][r]);
    }
    return x[0];
}

/* The controller's two shapes at z^-1 = zi: A = 1 + w_i T / (1 - z^-1) multiplies Kp (with
 * Ki = Kp w_i), B = (1 - a)/T (1 - z^-1) / (1 - a z^-1) multiplies Kd. */
static cx_t integ_shape(cx_t zi, double t)
{
    return cdiv(cx(t, 0.0), csub(cx(1.0, 0.0), zi)); /* T / (1 - z^-1) */
}

static cx_t deriv_shape(cx_t zi, double t, double tau)
{
    const double a = tau / (tau + t);
    return cscale(cdiv(csub(cx(1.0, 0.0), zi), csub(cx(1.0, 0.0), cscale(zi, a))), (1.0 - a) / t);
}

static cx_t zinv_at(double w, double t)
{
    return cx(cos(w * t), -sin(w * t));
}

static cx_t loop_at(const scara_tune_plant_t *p, const dplant_t *d, double kp, double ki, double kd,
                    double tau, double w)
{
    const double t = p->period;
    const cx_t zi = zinv_at(w, t);
    const cx_t z = cx(zi.re, -zi.im); /* 1 / z^-1 on the unit circle */
    cx_t c = cadd(cx(kp, 0.0), cscale(integ_shape(zi, t), ki));
    c = cadd(c, cscale(deriv_shape(zi, t, tau), kd));
    cx_t l = cmul(c, plant_at(d, z));
    for (unsigned k = 0; k < p->delay_ticks; ++k)
    {
        l = cmul(l, zi);
    }
    return l;
}

scara_status_t scara_tune_plant_response(const scara_tune_plant_t *plant, double w, double *re, double *im)
{
    if (!plant_ok(plant) || re == NULL || im == NULL || !(w > 0 && w < PI / plant->period))
    {
        return SCARA_E_ARG;
    }
    dplant_t d;
    discretise(plant, &d);
    const cx_t zi = zinv_at(w, plant->period);
    const cx_t v = plant_at(&d, cx(zi.re, -zi.im));
    *re = v.re;
    *im = v.im;
    return SCARA_OK;
}

scara_status_t scara_tune_loop_response(const scara_tune_plant_t *plant, double kp, double ki, double kd,
                                        double tau_d, double w, double *re, double *im)
{
    if (!plant_ok(plant) || re == NULL || im == NULL || !(w > 0 && w < PI / plant->period) || !isfinite(kp) ||
        !isfinite(ki) || !isfinite(kd) || !(isfinite(tau_d) && tau_d >= 0))
    {
        return SCARA_E_ARG;
    }
    dplant_t d;
    discretise(plant, &d);
    const cx_t v = loop_at(plant, &d, kp, ki, kd, tau_d, w);
    *re = v.re;
    *im = v.im;
    return SCARA_OK;
}

void scara_tune_spec_default(scara_tune_spec_t *spec)
{
    if (spec == NULL)
    {
        return;
    }
    spec->bandwidth_hz = 30.0;
    spec->phase_margin_deg = 40.0;
    spec->integral_ratio = 0.5;
    spec->filter_ratio = 12.0;
}

/* The closed loop's response to a reference pulse, simulated as the drive runs it (the output
 * computed at tick k is applied from tick k + d, held for a tick; the controller's difference
 * equations; no saturation): 1 if it decays to 1e-9 of its peak, 0 if it grows or lingers. */
static int closed_loop_stable(const scara_tune_plant_t *p, const dplant_t *d, double kp, double ki, double kd,
                              double tau)
{
    const double t = p->period, a = tau / (tau + t), kd_t = kd * (1.0 - a) / t, ki_t = ki * t;
    const unsigned delay = p->delay_ticks;
    double x[3] = {0.0, 0.0, 0.0}, integ = 0.0, deriv = 0.0, e_prev = 0.0;
    double pending[4] = {0.0, 0.0, 0.0, 0.0};
    double peak = 0.0;
    unsigned quiet = 0;
    for (unsigned k = 0; k < SCARA_TUNE_SIM_TICKS; ++k)
    {
        const double e = (k == 0 ? 1.0 : 0.0) - x[0];
        deriv = a * deriv + kd_t * (e - e_prev);
        integ += ki_t * e;
        e_prev = e;
        const double c = kp * e + integ + deriv;
        double u = c;
        if (delay > 0u)
        {
            u = pending[0];
            for (unsigned i = 0; i + 1u < delay; ++i)
            {
                pending[i] = pending[i + 1u];
            }
            pending[delay - 1u] = c;
        }
        double nx[3];
        for (unsigned i = 0; i < d->n; ++i)
        {
            nx[i] = d->gam[i] * u;
            for (unsigned j = 0; j < d->n; ++j)
            {
                nx[i] += d->phi[i][j] * x[j];
            }
        }
        memcpy(x, nx, sizeof x);
        const double mag = fabs(x[0]) + fabs(c) / kp;
        if (!(mag < 1e6))
        {
            return 0;
        }
        peak = fmax(peak, mag);
        quiet = mag < 1e-9 * peak ? quiet + 1u : 0u;
        if (quiet >= 2000u)
        {
            return 1;
        }
    }
    return 0;
}

scara_status_t scara_tune_design(const scara_tune_plant_t *plant, const scara_tune_spec_t *spec,
                                 scara_tune_gains_t *gains)
{
    if (!plant_ok(plant) || spec == NULL || gains == NULL)
    {
        return SCARA_E_ARG;
    }
    const double t = plant->period, wn = PI / t;
    const double wc = 2.0 * PI * spec->bandwidth_hz;
    if (!(isfinite(wc) && wc > 0 && wc < wn / 5.0) ||
        !(spec->phase_margin_deg > 0 && spec->phase_margin_deg < 90) ||
        !(spec->integral_ratio >= 0 && spec->integral_ratio < 1) ||
        !(isfinite(spec->filter_ratio) && spec->filter_ratio > 1))
    {
        return SCARA_E_ARG;
    }
    dplant_t d;
    discretise(plant, &d);
    const double wi = spec->integral_ratio * wc;
    const double tau = 1.0 / (spec->filter_ratio * wc);
    const cx_t zi = zinv_at(wc, t);
    /* target: C(w_c) = -e^{j PM} / (z^-d P(w_c)) */
    cx_t pl = plant_at(&d, cx(zi.re, -zi.im));
    for (unsigned k = 0; k < plant->delay_ticks; ++k)
    {
        pl = cmul(pl, zi);
    }
    const double pm = spec->phase_margin_deg * PI / 180.0;
    const cx_t target = cdiv(cx(-cos(pm), -sin(pm)), pl);
    const cx_t sa = cadd(cx(1.0, 0.0), cscale(integ_shape(zi, t), wi));
    const cx_t sb = deriv_shape(zi, t, tau);
    /* [Re A Re B; Im A Im B] [Kp Kd] = [Re C; Im C] */
    const double det = sa.re * sb.im - sa.im * sb.re;
    if (!(fabs(det) > 0))
    {
        return SCARA_E_INFEASIBLE;
    }
    double kp = (target.re * sb.im - target.im * sb.re) / det;
    double kd = (sa.re * target.im - sa.im * target.re) / det;
    double ki = kp * wi;
    if (kd < 0 && isfinite(kd) && spec->integral_ratio > 0)
    {
        /* the plant has phase to spare (a damped axis): no derivative, and the same equation
         * solved for Kp and Ki instead: [Re 1 Re I; Im 1 Im I] [Kp Ki] = target */
        const cx_t si = integ_shape(zi, t);
        const double det2 = si.im;
        kd = 0.0;
        kp = fabs(det2) > 0 ? (target.re * si.im - target.im * si.re) / det2 : (double)NAN;
        ki = fabs(det2) > 0 ? target.im / det2 : (double)NAN;
    }
    if (!(kp > 0) || !(kd >= 0) || !(ki >= 0) || !isfinite(kp) || !isfinite(kd) || !isfinite(ki))
    {
        return SCARA_E_INFEASIBLE;
    }
    /* check: the only crossover below Nyquist is w_c; phase and gain margins from the scan */
    unsigned crossings = 0;
    double w_cross = (double)NAN, gm = (double)INFINITY;
    double prev_mag = 0.0, prev_ph = 0.0, ph_offset = 0.0;
    const double w0 = wc / 1000.0;
    for (unsigned i = 0; i <= SCAN_POINTS; ++i)
    {
        const double w = w0 * pow(wn * 0.999 / w0, (double)i / SCAN_POINTS);
        const cx_t l = loop_at(plant, &d, kp, ki, kd, tau, w);
        const double mag = cabs2(l);
        double ph = atan2(l.im, l.re) + ph_offset;
        if (i > 0)
        {
            while (ph - prev_ph > PI)
            {
                ph -= 2 * PI;
                ph_offset -= 2 * PI;
            }
            while (ph - prev_ph < -PI)
            {
                ph += 2 * PI;
                ph_offset += 2 * PI;
            }
            if ((prev_mag - 1.0) * (mag - 1.0) <= 0 && prev_mag != mag)
            {
                crossings++;
                w_cross = w;
            }
            /* phase crossings of -180 deg (mod 360) above the crossover give the gain margin */
            const double a0 = (prev_ph + PI) / (2 * PI), a1 = (ph + PI) / (2 * PI);
            if (floor(a0) != floor(a1) && w > wc)
            {
                gm = fmin(gm, 1.0 / mag);
            }
        }
        prev_mag = mag;
        prev_ph = ph;
    }
    if (crossings != 1u || fabs(w_cross / wc - 1.0) > 0.01 || !closed_loop_stable(plant, &d, kp, ki, kd, tau))
    {
        return SCARA_E_INFEASIBLE;
    }
    const cx_t lc = loop_at(plant, &d, kp, ki, kd, tau, wc);
    double pm_got = atan2(lc.im, lc.re) * 180.0 / PI + 180.0;
    pm_got = pm_got > 180.0 ? pm_got - 360.0 : pm_got;
    gains->kp = kp;
    gains->ki = ki;
    gains->kd = kd;
    gains->tau_d = tau;
    gains->crossover_hz = wc / (2.0 * PI);
    gains->phase_margin_deg = pm_got;
    gains->gain_margin_db = isfinite(gm) ? 20.0 * log10(gm) : (double)INFINITY;
    {
        const cx_t c1 = cadd(cadd(cx(kp, 0.0), cscale(integ_shape(zinv_at(1.0, t), t), ki)),
                             cscale(deriv_shape(zinv_at(1.0, t), t, tau), kd));
        gains->stiffness_v_per_rad = cabs2(c1);
    }
    return SCARA_OK;
}
