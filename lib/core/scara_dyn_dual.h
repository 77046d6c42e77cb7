/* scara_dyn_dual.h (private): the dynamics of scara_dyn.h on dual numbers.
 *
 * The single implementation of model.md sec. 2-4: scara_dyn.c evaluates it with zero
 * tangents for plain values, scara_eval.c with tangents d/d(gamma, gamma_d, gamma_dd,
 * gamma_ddd) to get the planner's partial derivatives.
 */
#ifndef SCARA_DYN_DUAL_H
#define SCARA_DYN_DUAL_H

#include "scara_dual.h"
#include "scara_robot.h"

typedef scara_dual_t scara_dmat_t[SCARA_MAX_JOINTS][SCARA_MAX_JOINTS];

void scara_dyn_mass_d(const scara_robot_t *robot, const scara_dual_t q[], scara_dmat_t mass);
void scara_dyn_mass_dot_d(const scara_robot_t *robot, const scara_dual_t q[],
                          const scara_dual_t qd[], scara_dmat_t mass_dot);
void scara_dyn_coriolis_d(const scara_robot_t *robot, const scara_dual_t q[],
                          const scara_dual_t qd[], scara_dmat_t coriolis);
void scara_dyn_bias_d(const scara_robot_t *robot, const scara_dual_t q[], const scara_dual_t qd[],
                      scara_dual_t bias[]);
void scara_dyn_bias_dot_d(const scara_robot_t *robot, const scara_dual_t q[],
                          const scara_dual_t qd[], const scara_dual_t qdd[], scara_dual_t bias_dot[]);
void scara_dyn_gravity_d(const scara_robot_t *robot, scara_dual_t grav[]);
void scara_dyn_friction_d(const scara_robot_t *robot, const scara_dual_t qd[],
                          const scara_dual_t qdd[], scara_dual_t tau_f[], scara_dual_t tau_f_dot[]);
void scara_dyn_contact_d(const scara_robot_t *robot, const scara_dual_t q[],
                         const scara_dual_t qd[], const scara_dual_t qdd[], scara_dual_t force[2],
                         scara_dual_t force_dot[2], scara_dual_t tau_ext[],
                         scara_dual_t tau_ext_dot[]);
void scara_dyn_inverse_d(const scara_robot_t *robot, const scara_dual_t q[],
                         const scara_dual_t qd[], const scara_dual_t qdd[],
                         const scara_dual_t qddd[], scara_dual_t tau[], scara_dual_t tau_dot[]);

#endif /* SCARA_DYN_DUAL_H */
