/* scara_motor.h: permanent-magnet DC motor with gear (model.md sec. 5).
 *   tau = N Kt I,  L dI/dt = U - R I - Kb N qd
 *   => I = tau / (N Kt), dI = tau_dot / (N Kt), U = R I + L dI + Kb N qd
 */
#ifndef SCARA_MOTOR_H
#define SCARA_MOTOR_H

#include "scara_config.h"
#include "scara_robot.h"

typedef struct
{
    scara_real_t i;  /* armature current, A */
    scara_real_t di; /* its rate, A/s */
    scara_real_t u;  /* terminal voltage, V */
} scara_motor_state_t;

/* Current, its rate and voltage that produce joint torque tau (rate tau_dot) at joint speed qd. */
scara_motor_state_t scara_motor_from_torque(const scara_motor_t *motor, scara_real_t tau,
                                            scara_real_t tau_dot, scara_real_t qd);

/* dI/dt for given U, I, qd (the armature ODE); requires motor->l > 0. */
scara_real_t scara_motor_current_rate(const scara_motor_t *motor, scara_real_t u, scara_real_t i,
                                      scara_real_t qd);

#endif /* SCARA_MOTOR_H */
