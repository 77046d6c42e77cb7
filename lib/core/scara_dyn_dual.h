/* scara_dyn_dual.h (private): the inverse model with partial derivatives.
 *
 * tau and tau_dot (model.md sec. 4) on dual numbers carrying d/d(gamma, gamma_d, gamma_dd,
 * gamma_ddd), for scara_eval. The same kernel (scara_dyn_kernel.inc) gives scara_dyn.h's
 * plain values.
 */
#ifndef SCARA_DYN_DUAL_H
#define SCARA_DYN_DUAL_H

#include "scara_dual.h"
#include "scara_robot.h"

void scara_dyn_inverse_d(const scara_robot_t *robot, const scara_dual_t q[], const scara_dual_t qd[],
                         const scara_dual_t qdd[], const scara_dual_t qddd[], scara_dual_t tau[],
                         scara_dual_t tau_dot[]);

#endif /* SCARA_DYN_DUAL_H */
