/* scara_kin.h: kinematics of the SCARA models and the joint-space image of a path.
 *
 * Planar part (model.md sec. 1): x = l1 c1 + l2 c12, y = l1 s1 + l2 s12; scara_rrp adds
 * z = -d (joint 3). Matrices are row-major [row][col] with n_joints valid rows/columns.
 */
#ifndef SCARA_KIN_H
#define SCARA_KIN_H

#include "scara_config.h"
#include "scara_path.h"
#include "scara_robot.h"
#include "scara_status.h"

/* |sin q2| below this is refused as near-singular (q2 within 2.9 deg of 0 or pi). */
#define SCARA_KIN_SINGULAR_TOL SCARA_R(0.05)

/* Largest change of q1 allowed between neighbouring unwrapping samples of a path. */
#define SCARA_JPATH_MAX_STEP (SCARA_PI / SCARA_R(4.0))

/* Tip position r = [x, y, z] (z = 0 for 2R). */
void scara_kin_fk(const scara_robot_t *robot, const scara_real_t q[], scara_real_t r[3]);

/* Jacobian dr/dq (n x n; for 2R the planar 2 x 2 block) and its time derivative. */
void scara_kin_jacobian(const scara_robot_t *robot, const scara_real_t q[],
                        scara_real_t jac[SCARA_MAX_JOINTS][SCARA_MAX_JOINTS]);
void scara_kin_jacobian_dot(const scara_robot_t *robot, const scara_real_t q[], const scara_real_t qd[],
                            scara_real_t jac_dot[SCARA_MAX_JOINTS][SCARA_MAX_JOINTS]);

/* Inverse kinematics with elbow sign (+1: q2 > 0). q1 is returned in (-pi, pi].
 * SCARA_E_UNREACHABLE if |c2| > 1, SCARA_E_SINGULAR if |sin q2| < SCARA_KIN_SINGULAR_TOL
 * (q is still filled in that case), SCARA_E_NONFINITE for NaN input, SCARA_E_ARG otherwise. */
scara_status_t scara_kin_ik(const scara_robot_t *robot, const scara_real_t r[3], int elbow, scara_real_t q[]);

/* The path in joint space: q(gamma) and q', q'', q''', q'''' (d/dgamma).
 * Holds pointers to the robot and path, which must outlive it and stay unchanged. */
typedef struct
{
    const scara_robot_t *robot;
    const scara_path_t *path;
    scara_real_t q1_scan[SCARA_JPATH_SCAN + 1]; /* unwrapped q1 at gamma_f * k / SCARA_JPATH_SCAN */
    scara_real_t min_abs_sin_q2;                /* over the scan: distance from singularity */
    scara_real_t gamma_min_sin_q2;              /* where it occurs */
    scara_real_t min_reach, max_reach;          /* planar distance of the tip from the base, m */
} scara_jpath_t;

/* Joint-space geometry at one gamma. */
typedef struct
{
    scara_real_t r[SCARA_PATH_ORDERS][3];                /* r .. r'''' */
    scara_real_t q[SCARA_PATH_ORDERS][SCARA_MAX_JOINTS]; /* q .. q'''' */
    scara_real_t sin_q2;
} scara_jgeom_t;

/* Check the path at SCARA_JPATH_SCAN + 1 uniform gamma samples and build the q1 unwrapping
 * table. On SCARA_E_UNREACHABLE / SCARA_E_SINGULAR / SCARA_E_PATH (q1 turns faster than the
 * table resolves), *fail_gamma (if not NULL) receives the first failing gamma.
 * Cost: SCARA_JPATH_SCAN + 1 IK solutions. */
scara_status_t scara_jpath_init(scara_jpath_t *jpath, const scara_robot_t *robot, const scara_path_t *path,
                                scara_real_t *fail_gamma);

/* Joint-space geometry at gamma (any finite value; the unwrapping branch is taken from the
 * nearest table sample, clamped to [0, gamma_f]). Same failure statuses as scara_kin_ik. */
scara_status_t scara_jpath_eval(const scara_jpath_t *jpath, scara_real_t gamma, scara_jgeom_t *geom);

/* The same up to q''' (what values without partials need): q .. q''' are those of
 * scara_jpath_eval bit for bit, q'''' is NaN. */
scara_status_t scara_jpath_eval_values(const scara_jpath_t *jpath, scara_real_t gamma, scara_jgeom_t *geom);

/* The same up to q' (what a scan of positions and joint speeds needs): r, q, q' and sin_q2
 * bit for bit, q'' .. q'''' NaN. */
scara_status_t scara_jpath_eval_speed(const scara_jpath_t *jpath, scara_real_t gamma, scara_jgeom_t *geom);

#endif /* SCARA_KIN_H */
