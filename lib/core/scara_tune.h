/* scara_tune.h: the rule that gives a drive's position-loop gains from the nominal model.
 *
 * The drive (firmware/core/scara_ctrl.h) runs, per joint, the PID
 *     C(z) = Kp + Ki T / (1 - z^-1) + Kd (1 - a) / T (1 - z^-1) / (1 - a z^-1),
 *     a = tau_d / (tau_d + T),
 * on the position error, and applies its output one tick later, held for a tick. This module
 * chooses Kp, Ki, Kd, tau_d for one joint from its nominal, linearised, decoupled plant
 *     J qdd = N Kt I - Fv qd,      L dI/dt = U - R I - Kb N qd           (model.md sec. 5)
 * seen through a zero-order hold at the table period T (exact discretisation, matrix
 * exponential) and a delay of delay_ticks ticks, so that the open loop
 *     L(z) = z^-d C(z) P(z)
 * crosses |L| = 1 at the requested bandwidth w_c = 2 pi f_c with the requested phase margin
 * (the rule, lib/plan/README.md "Closed-loop tables"):
 *   1. Ki = Kp w_i with w_i = integral_ratio w_c (the integral zero a decade-ish below w_c);
 *   2. tau_d = 1 / (filter_ratio w_c) (the derivative filter pole above w_c);
 *   3. Kp and Kd solve the complex equation L(e^{j w_c T}) = -e^{j PM} exactly (two real
 *      unknowns, two real equations); if that asks for Kd < 0 (a strongly damped axis, whose
 *      plant has phase to spare), Kd = 0 and the same equation is solved for Kp and Ki (a PI);
 *   4. the result is accepted only if Kp > 0, Kd >= 0, the closed loop is stable (its impulse
 *      response decays) and w_c is the loop's only crossover below the Nyquist frequency.
 * Coulomb friction, contact and coupling are left out of the plant: the feed-forward carries
 * them, the loop sees only what the model gets wrong.
 *
 * libm only, no heap, no globals; double precision (host side: the planner writes the gains
 * into the table). Cost: a few hundred 3x3 complex solves and one closed-loop simulation of at
 * most SCARA_TUNE_SIM_TICKS ticks.
 */
#ifndef SCARA_TUNE_H
#define SCARA_TUNE_H

#include "scara_status.h"

#define SCARA_TUNE_SIM_TICKS 60000u

/* One joint's nominal plant (joint side: rad, or m for a prismatic joint). */
typedef struct
{
    double j;             /* inertia seen at the joint, kg m^2 (kg), > 0 */
    double fv;            /* viscous friction, N m s/rad (N s/m), >= 0 */
    double r, l;          /* armature resistance (> 0) and inductance (>= 0; 0: no current state) */
    double kt, kb;        /* torque and back-EMF constants, > 0 and >= 0 */
    double gear;          /* N, > 0 */
    double period;        /* T, s, > 0 */
    unsigned delay_ticks; /* computation delay, 0..4; the drive has 1 */
} scara_tune_plant_t;

typedef struct
{
    double bandwidth_hz;     /* crossover f_c, > 0, below a fifth of the Nyquist frequency */
    double phase_margin_deg; /* PM, (0, 90) */
    double integral_ratio;   /* w_i / w_c, [0, 1) (0: no integral action) */
    double filter_ratio;     /* derivative filter pole / w_c, > 1 */
} scara_tune_spec_t;

typedef struct
{
    double kp, ki, kd, tau_d;   /* V/rad, V/(rad s), V s/rad, s */
    double crossover_hz;        /* checked: where |L| = 1 */
    double phase_margin_deg;    /* checked, at that crossover */
    double gain_margin_db;      /* 1/|L| where the phase of L crosses -180 deg (inf if never) */
    double stiffness_v_per_rad; /* |C| at 1 rad/s: how hard a slow load error is resisted */
} scara_tune_gains_t;

/* Defaults: 30 Hz, 40 deg, integral_ratio 0.5, filter_ratio 12 (lib/plan/README.md says why). */
void scara_tune_spec_default(scara_tune_spec_t *spec);

/* Design the gains. SCARA_OK; SCARA_E_ARG for NULL or a value out of range;
 * SCARA_E_INFEASIBLE when the rule's conditions (step 4) fail, e.g. more phase than a PID with
 * that filter can give at that bandwidth after the delay. *gains is written only on success. */
scara_status_t scara_tune_design(const scara_tune_plant_t *plant, const scara_tune_spec_t *spec,
                                 scara_tune_gains_t *gains);

/* The open loop L(e^{j w T}) = z^-d C(z) P(z) at w (rad/s, 0 < w < pi / T) for given gains:
 * re and im. For tests and reports; SCARA_E_ARG for bad arguments. */
scara_status_t scara_tune_loop_response(const scara_tune_plant_t *plant, double kp, double ki, double kd,
                                        double tau_d, double w, double *re, double *im);

/* The plant alone, P(e^{j w T}) (exact ZOH discretisation, no delay). */
scara_status_t scara_tune_plant_response(const scara_tune_plant_t *plant, double w, double *re, double *im);

#endif /* SCARA_TUNE_H */
