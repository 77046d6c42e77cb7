/* scara_dual.h (private): forward-mode dual numbers with SCARA_N_DUAL tangents.
 *
 * A value v and its partial derivatives d[k] with respect to SCARA_N_DUAL independent
 * inputs. The dynamics are written once on these (scara_dyn_kernel.inc), so the values and the
 * exact partials that gradient-based planners need come from the same formulas. With
 * SCARA_N_DUAL 0 the type holds the value alone and every operation is plain arithmetic.
 * Define SCARA_N_DUAL before the first include in a file; it defaults to 4.
 */
#ifndef SCARA_DUAL_H
#define SCARA_DUAL_H

#include "scara_config.h"

#ifndef SCARA_N_DUAL
#define SCARA_N_DUAL 4
#endif

#if SCARA_N_DUAL > 0
typedef struct
{
    scara_real_t v;
    scara_real_t d[SCARA_N_DUAL];
} scara_dual_t;
/* r.d[k] = expr for every tangent k */
#define DUAL_EACH(r, expr)                                                                                   \
    for (int k = 0; k < SCARA_N_DUAL; ++k)                                                                   \
    {                                                                                                        \
        (r).d[k] = (expr);                                                                                   \
    }
#else
typedef struct
{
    scara_real_t v;
} scara_dual_t;
#define DUAL_EACH(r, expr)
#endif

static inline scara_dual_t dual_const(scara_real_t v)
{
    scara_dual_t r;
    r.v = v;
    DUAL_EACH(r, SCARA_R(0.0))
    return r;
}

static inline scara_dual_t dual_add(scara_dual_t a, scara_dual_t b)
{
    scara_dual_t r;
    r.v = a.v + b.v;
    DUAL_EACH(r, a.d[k] + b.d[k])
    return r;
}

static inline scara_dual_t dual_sub(scara_dual_t a, scara_dual_t b)
{
    scara_dual_t r;
    r.v = a.v - b.v;
    DUAL_EACH(r, a.d[k] - b.d[k])
    return r;
}

static inline scara_dual_t dual_mul(scara_dual_t a, scara_dual_t b)
{
    scara_dual_t r;
    r.v = a.v * b.v;
    DUAL_EACH(r, a.d[k] * b.v + a.v * b.d[k])
    return r;
}

static inline scara_dual_t dual_scale(scara_real_t s, scara_dual_t a)
{
    scara_dual_t r;
    r.v = s * a.v;
    DUAL_EACH(r, s * a.d[k])
    return r;
}

/* a + s * b: the common multiply-accumulate. */
static inline scara_dual_t dual_axpy(scara_dual_t a, scara_real_t s, scara_dual_t b)
{
    scara_dual_t r;
    r.v = a.v + s * b.v;
    DUAL_EACH(r, a.d[k] + s * b.d[k])
    return r;
}

/* f(a) given f(a.v) and f'(a.v). */
static inline scara_dual_t dual_chain(scara_dual_t a, scara_real_t f, scara_real_t df)
{
    scara_dual_t r;
    r.v = f;
    DUAL_EACH(r, df * a.d[k])
    (void)a;
    (void)df;
    return r;
}

static inline scara_dual_t dual_div(scara_dual_t a, scara_dual_t b)
{
    scara_real_t inv = SCARA_R(1.0) / b.v;
    scara_dual_t r;
    r.v = a.v * inv;
    DUAL_EACH(r, (a.d[k] - r.v * b.d[k]) * inv)
    return r;
}

static inline void dual_sincos(scara_dual_t a, scara_dual_t *s, scara_dual_t *c)
{
    scara_real_t sv = SCARA_SIN(a.v);
    scara_real_t cv = SCARA_COS(a.v);
    *s = dual_chain(a, sv, cv);
    *c = dual_chain(a, cv, -sv);
}

static inline scara_dual_t dual_tanh(scara_dual_t a)
{
    scara_real_t t = scara_tanh(a.v);
    return dual_chain(a, t, SCARA_R(1.0) - t * t);
}

static inline scara_dual_t dual_sqrt(scara_dual_t a)
{
    scara_real_t s = SCARA_SQRT(a.v);
    return dual_chain(a, s, SCARA_R(0.5) / s);
}

#endif /* SCARA_DUAL_H */
