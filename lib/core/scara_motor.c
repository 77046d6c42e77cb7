#include "scara_motor.h"

scara_motor_state_t scara_motor_from_torque(const scara_motor_t *motor, scara_real_t tau,
                                            scara_real_t tau_dot, scara_real_t qd)
{
    scara_real_t k = SCARA_R(1.0) / (motor->gear * motor->kt);
    scara_motor_state_t s;
    s.i = tau * k;
    s.di = tau_dot * k;
    s.u = motor->r * s.i + motor->l * s.di + motor->kb * motor->gear * qd;
    return s;
}

scara_real_t scara_motor_current_rate(const scara_motor_t *motor, scara_real_t u, scara_real_t i,
                                      scara_real_t qd)
{
    return (u - motor->r * i - motor->kb * motor->gear * qd) / motor->l;
}
