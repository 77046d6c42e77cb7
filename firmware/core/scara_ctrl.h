/* scara_ctrl.h: the drive's position controller (one joint), for version-2 tables.
 *
 * A discrete PID with a first-order filter on the derivative, around the table's feed-forward
 * voltage, saturated at the table's u_sat, with anti-windup by conditional integration. All in
 * single precision (the Cortex-M4's FPU); no heap, no state outside the caller's structs,
 * O(1) per call, about 20 floating-point operations.
 *
 * With e_k = r_k - y_k (rad, or m: reference minus measured position) at tick k, the
 * unsaturated feedback is
 *
 *     P_k = Kp e_k
 *     I_k = I_{k-1} + Ki T e_k
 *     D_k = a D_{k-1} + Kd (1 - a) / T (e_k - e_{k-1}),     a = tau_d / (tau_d + T)
 *     u_fb,k = P_k + I_k + D_k
 *
 * (zero initial state, e_{-1} = 0), i.e. the transfer function from E to U_fb
 *
 *     C(z) = Kp + Ki T / (1 - z^-1) + Kd (1 - a) / T (1 - z^-1) / (1 - a z^-1),
 *
 * the backward-Euler discretisation of Kp + Ki/s + Kd s / (tau_d s + 1). The drive applies
 * u_k = sat(u_ff,k+1 + u_fb,k) at the next tick (one tick of computation delay;
 * lib/vtab/README.md "Version 2, playback semantics"). Anti-windup: when that sum would
 * exceed +-u_sat and e_k pushes it further out, I_k = I_{k-1} (the integrator holds); |I| is
 * also kept within u_sat. The gain design rule that fills Kp, Ki, Kd, tau_d from the nominal
 * model is lib/core/scara_tune.h.
 */
#ifndef SCARA_CTRL_H
#define SCARA_CTRL_H

#include <stdbool.h>

/* The discrete coefficients, computed once from the table's gains. */
typedef struct
{
    float kp;    /* V per rad */
    float ki_t;  /* Ki T: V per rad per tick */
    float kd_t;  /* Kd (1 - a) / T: V per rad of error change */
    float a;     /* derivative filter pole, [0, 1) */
    float u_sat; /* V, > 0 */
} scara_ctrl_gains_t;

typedef struct
{
    float integ;  /* I_{k-1}, V */
    float deriv;  /* D_{k-1}, V */
    float e_prev; /* e_{k-1}, rad */
} scara_ctrl_state_t;

/* Coefficients from kp (V/rad), ki (V/(rad s)), kd (V s/rad), tau_d (s), the tick period_s and
 * u_sat (V). false (g untouched) unless every value is finite, the gains and tau_d >= 0,
 * period_s > 0 and u_sat > 0. */
bool scara_ctrl_init(scara_ctrl_gains_t *g, float kp, float ki, float kd, float tau_d, float period_s,
                     float u_sat);

/* Zero initial state. */
void scara_ctrl_reset(scara_ctrl_state_t *s);

/* One tick: the error e_k and the feed-forward of the tick at which the result is applied.
 * Returns sat(u_ff + u_fb,k), within +-u_sat; *saturated (may be NULL) tells whether it was
 * clipped. */
float scara_ctrl_step(const scara_ctrl_gains_t *g, scara_ctrl_state_t *s, float e, float u_ff,
                      bool *saturated);

#endif /* SCARA_CTRL_H */
