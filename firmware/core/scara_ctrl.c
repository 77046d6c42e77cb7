/* scara_ctrl.c: the drive's position controller. See scara_ctrl.h. */
#include "scara_ctrl.h"

#include <stddef.h>
#include <stdint.h>
#include <string.h>

/* Finite, judged on the bits: no libm on the drive. */
static bool finite_f(float x)
{
    uint32_t u;
    _Static_assert(sizeof u == sizeof x, "binary32");
    memcpy(&u, &x, sizeof u);
    return (u & 0x7F800000u) != 0x7F800000u;
}

static float clamp(float x, float lim)
{
    return x > lim ? lim : x < -lim ? -lim : x;
}

bool scara_ctrl_init(scara_ctrl_gains_t *g, float kp, float ki, float kd, float tau_d, float period_s,
                     float u_sat)
{
    if (g == NULL || !finite_f(kp) || !finite_f(ki) || !finite_f(kd) || !finite_f(tau_d) ||
        !finite_f(period_s) || !finite_f(u_sat) || !(kp >= 0.0f) || !(ki >= 0.0f) || !(kd >= 0.0f) ||
        !(tau_d >= 0.0f) || !(period_s > 0.0f) || !(u_sat > 0.0f))
    {
        return false;
    }
    const float a = tau_d / (tau_d + period_s);
    g->kp = kp;
    g->ki_t = ki * period_s;
    g->kd_t = kd * (1.0f - a) / period_s;
    g->a = a;
    g->u_sat = u_sat;
    return true;
}

void scara_ctrl_reset(scara_ctrl_state_t *s)
{
    s->integ = 0.0f;
    s->deriv = 0.0f;
    s->e_prev = 0.0f;
}

float scara_ctrl_step(const scara_ctrl_gains_t *g, scara_ctrl_state_t *s, float e, float u_ff,
                      bool *saturated)
{
    const float d = g->a * s->deriv + g->kd_t * (e - s->e_prev);
    const float pd = u_ff + g->kp * e + d;
    float integ = clamp(s->integ + g->ki_t * e, g->u_sat);
    float v = pd + integ;
    /* conditional integration: no integration that drives a saturated output further out */
    if ((v > g->u_sat && e > 0.0f) || (v < -g->u_sat && e < 0.0f))
    {
        integ = s->integ;
        v = pd + integ;
    }
    s->integ = integ;
    s->deriv = d;
    s->e_prev = e;
    const bool sat = v > g->u_sat || v < -g->u_sat;
    if (saturated != NULL)
    {
        *saturated = sat;
    }
    return clamp(v, g->u_sat);
}
