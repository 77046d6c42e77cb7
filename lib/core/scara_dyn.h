/* scara_dyn.h: rigid-body dynamics, joint friction, tip contact and the inverse model.
 *
 * model.md sec. 2-4. Joint-space functions of q, qd (and qdd, qddd where the quantity needs
 * them); every output array has n_joints entries (matrices n x n, row-major).
 *   tau     = M(q) qdd + c(q, qd) + G(q) + tau_f(qd) - J^T F
 *   tau_dot = Mdot qdd + M qddd + cdot + tau_f_dot - Jdot^T F - J^T Fdot
 * None of them can fail for a valid robot and finite inputs.
 */
#ifndef SCARA_DYN_H
#define SCARA_DYN_H

#include "scara_config.h"
#include "scara_robot.h"

void scara_dyn_mass(const scara_robot_t *robot, const scara_real_t q[],
                    scara_real_t mass[SCARA_MAX_JOINTS][SCARA_MAX_JOINTS]);
void scara_dyn_mass_dot(const scara_robot_t *robot, const scara_real_t q[], const scara_real_t qd[],
                        scara_real_t mass_dot[SCARA_MAX_JOINTS][SCARA_MAX_JOINTS]);
/* The Christoffel C(q, qd) with c = C qd and Mdot - 2C skew-symmetric. */
void scara_dyn_coriolis(const scara_robot_t *robot, const scara_real_t q[], const scara_real_t qd[],
                        scara_real_t coriolis[SCARA_MAX_JOINTS][SCARA_MAX_JOINTS]);
/* c(q, qd) = C(q, qd) qd. */
void scara_dyn_bias(const scara_robot_t *robot, const scara_real_t q[], const scara_real_t qd[],
                    scara_real_t bias[]);
void scara_dyn_gravity(const scara_robot_t *robot, const scara_real_t q[], scara_real_t grav[]);

/* Joint friction tau_f and its rate (model.md sec. 3). */
void scara_dyn_friction(const scara_robot_t *robot, const scara_real_t qd[], const scara_real_t qdd[],
                        scara_real_t tau_f[], scara_real_t tau_f_dot[]);

/* Tip contact: planar force of the plane on the robot F = [Fx, Fy] and its rate, and the
 * joint torques tau_ext = J^T F and their rate. All zero without contact. */
void scara_dyn_contact(const scara_robot_t *robot, const scara_real_t q[], const scara_real_t qd[],
                       const scara_real_t qdd[], scara_real_t force[2], scara_real_t force_dot[2],
                       scara_real_t tau_ext[], scara_real_t tau_ext_dot[]);

/* Inverse model: tau and tau_dot for the given motion. */
void scara_dyn_inverse(const scara_robot_t *robot, const scara_real_t q[], const scara_real_t qd[],
                       const scara_real_t qdd[], const scara_real_t qddd[], scara_real_t tau[],
                       scara_real_t tau_dot[]);

/* Everything but inertia, for forward simulation: n = c + G + tau_f - J^T F, so that
 * M qdd = tau - n. */
void scara_dyn_passive(const scara_robot_t *robot, const scara_real_t q[], const scara_real_t qd[],
                       scara_real_t passive[]);

#endif /* SCARA_DYN_H */
