#include "scara_dyn.h"

/* Plain values: the kernel with no tangents. */
#define SCARA_N_DUAL 0
#include "scara_dual.h"
#include "scara_dyn_kernel.inc"

static void to_dual(unsigned n, const scara_real_t *x, scara_dual_t *d)
{
    for (unsigned j = 0; j < n; ++j)
    {
        d[j] = dual_const(x[j]);
    }
}

static void from_dual(unsigned n, const scara_dual_t *d, scara_real_t *x)
{
    for (unsigned j = 0; j < n; ++j)
    {
        x[j] = d[j].v;
    }
}

static void from_dmat(scara_dmat_t d, scara_real_t m[SCARA_MAX_JOINTS][SCARA_MAX_JOINTS])
{
    for (int i = 0; i < SCARA_MAX_JOINTS; ++i)
    {
        for (int j = 0; j < SCARA_MAX_JOINTS; ++j)
        {
            m[i][j] = d[i][j].v;
        }
    }
}

void scara_dyn_mass(const scara_robot_t *robot, const scara_real_t q[],
                    scara_real_t mass[SCARA_MAX_JOINTS][SCARA_MAX_JOINTS])
{
    scara_dual_t qd_[SCARA_MAX_JOINTS] = {{0}};
    scara_dmat_t m;
    to_dual(robot->n_joints, q, qd_);
    k_mass(robot, qd_, m);
    from_dmat(m, mass);
}

void scara_dyn_mass_dot(const scara_robot_t *robot, const scara_real_t q[], const scara_real_t qd[],
                        scara_real_t mass_dot[SCARA_MAX_JOINTS][SCARA_MAX_JOINTS])
{
    scara_dual_t dq[SCARA_MAX_JOINTS] = {{0}}, dqd[SCARA_MAX_JOINTS] = {{0}};
    scara_dmat_t m;
    to_dual(robot->n_joints, q, dq);
    to_dual(robot->n_joints, qd, dqd);
    k_mass_dot(robot, dq, dqd, m);
    from_dmat(m, mass_dot);
}

void scara_dyn_coriolis(const scara_robot_t *robot, const scara_real_t q[], const scara_real_t qd[],
                        scara_real_t coriolis[SCARA_MAX_JOINTS][SCARA_MAX_JOINTS])
{
    scara_dual_t dq[SCARA_MAX_JOINTS] = {{0}}, dqd[SCARA_MAX_JOINTS] = {{0}};
    scara_dmat_t m;
    to_dual(robot->n_joints, q, dq);
    to_dual(robot->n_joints, qd, dqd);
    k_coriolis(robot, dq, dqd, m);
    from_dmat(m, coriolis);
}

void scara_dyn_bias(const scara_robot_t *robot, const scara_real_t q[], const scara_real_t qd[],
                    scara_real_t bias[])
{
    scara_dual_t dq[SCARA_MAX_JOINTS] = {{0}}, dqd[SCARA_MAX_JOINTS] = {{0}}, out[SCARA_MAX_JOINTS] = {{0}};
    to_dual(robot->n_joints, q, dq);
    to_dual(robot->n_joints, qd, dqd);
    k_bias(robot, dq, dqd, out);
    from_dual(robot->n_joints, out, bias);
}

void scara_dyn_gravity(const scara_robot_t *robot, const scara_real_t q[], scara_real_t grav[])
{
    (void)q; /* G is constant for both models; q stays in the contract for other arms */
    scara_dual_t out[SCARA_MAX_JOINTS] = {{0}};
    k_gravity(robot, out);
    from_dual(robot->n_joints, out, grav);
}

void scara_dyn_friction(const scara_robot_t *robot, const scara_real_t qd[], const scara_real_t qdd[],
                        scara_real_t tau_f[], scara_real_t tau_f_dot[])
{
    scara_dual_t dqd[SCARA_MAX_JOINTS] = {{0}}, dqdd[SCARA_MAX_JOINTS] = {{0}};
    scara_dual_t tf[SCARA_MAX_JOINTS] = {{0}}, tfd[SCARA_MAX_JOINTS] = {{0}};
    to_dual(robot->n_joints, qd, dqd);
    to_dual(robot->n_joints, qdd, dqdd);
    k_friction(robot, dqd, dqdd, tf, tfd);
    from_dual(robot->n_joints, tf, tau_f);
    from_dual(robot->n_joints, tfd, tau_f_dot);
}

void scara_dyn_contact(const scara_robot_t *robot, const scara_real_t q[], const scara_real_t qd[],
                       const scara_real_t qdd[], scara_real_t force[2], scara_real_t force_dot[2],
                       scara_real_t tau_ext[], scara_real_t tau_ext_dot[])
{
    scara_dual_t dq[SCARA_MAX_JOINTS] = {{0}}, dqd[SCARA_MAX_JOINTS] = {{0}}, dqdd[SCARA_MAX_JOINTS] = {{0}};
    scara_dual_t f[2] = {{0}}, fd[2] = {{0}}, te[SCARA_MAX_JOINTS] = {{0}}, ted[SCARA_MAX_JOINTS] = {{0}};
    to_dual(robot->n_joints, q, dq);
    to_dual(robot->n_joints, qd, dqd);
    to_dual(robot->n_joints, qdd, dqdd);
    k_contact(robot, dq, dqd, dqdd, f, fd, te, ted);
    from_dual(2, f, force);
    from_dual(2, fd, force_dot);
    from_dual(robot->n_joints, te, tau_ext);
    from_dual(robot->n_joints, ted, tau_ext_dot);
}

void scara_dyn_inverse(const scara_robot_t *robot, const scara_real_t q[], const scara_real_t qd[],
                       const scara_real_t qdd[], const scara_real_t qddd[], scara_real_t tau[],
                       scara_real_t tau_dot[])
{
    scara_dual_t dq[SCARA_MAX_JOINTS] = {{0}}, dqd[SCARA_MAX_JOINTS] = {{0}}, dqdd[SCARA_MAX_JOINTS] = {{0}};
    scara_dual_t dqddd[SCARA_MAX_JOINTS] = {{0}}, t[SCARA_MAX_JOINTS] = {{0}}, td[SCARA_MAX_JOINTS] = {{0}};
    to_dual(robot->n_joints, q, dq);
    to_dual(robot->n_joints, qd, dqd);
    to_dual(robot->n_joints, qdd, dqdd);
    to_dual(robot->n_joints, qddd, dqddd);
    k_inverse(robot, dq, dqd, dqdd, dqddd, t, td);
    from_dual(robot->n_joints, t, tau);
    from_dual(robot->n_joints, td, tau_dot);
}

void scara_dyn_passive(const scara_robot_t *robot, const scara_real_t q[], const scara_real_t qd[],
                       scara_real_t passive[])
{
    /* the inverse model at zero acceleration and jerk is exactly c + G + tau_f - J^T F */
    scara_real_t zero[SCARA_MAX_JOINTS] = {0}, rate[SCARA_MAX_JOINTS];
    scara_dyn_inverse(robot, q, qd, zero, zero, passive, rate);
}
