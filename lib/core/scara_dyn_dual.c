#include "scara_dyn_dual.h"

/* The kernel with the four tangents of scara_eval. */
#include "scara_dyn_kernel.inc"

void scara_dyn_inverse_d(const scara_robot_t *robot, const scara_dual_t q[], const scara_dual_t qd[],
                         const scara_dual_t qdd[], const scara_dual_t qddd[], scara_dual_t tau[],
                         scara_dual_t tau_dot[])
{
    k_inverse(robot, q, qd, qdd, qddd, tau, tau_dot);
}
