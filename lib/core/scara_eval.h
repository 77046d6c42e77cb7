/* scara_eval.h: one constraint sample of a motion along a path.
 *
 * Given the path parameter and its time derivatives x = (gamma, gamma_d, gamma_dd, gamma_ddd),
 * returns every quantity the planner constrains, per joint, and (optionally) its partial
 * derivatives with respect to x. The partials are exact (forward-mode dual numbers through
 * the same formulas that give the values).
 */
#ifndef SCARA_EVAL_H
#define SCARA_EVAL_H

#include "scara_config.h"
#include "scara_kin.h"
#include "scara_robot.h"
#include "scara_status.h"

/* Index of the partial derivative in the [4] arrays. */
enum
{
    SCARA_D_GAMMA = 0,
    SCARA_D_GAMMA_D = 1,
    SCARA_D_GAMMA_DD = 2,
    SCARA_D_GAMMA_DDD = 3,
    SCARA_N_PARTIALS = 4
};

typedef struct
{
    scara_real_t r[3];                   /* tip position, m */
    scara_real_t q[SCARA_MAX_JOINTS];    /* joint position */
    scara_real_t qd[SCARA_MAX_JOINTS];   /* velocity */
    scara_real_t qdd[SCARA_MAX_JOINTS];  /* acceleration */
    scara_real_t qddd[SCARA_MAX_JOINTS]; /* jerk */
    scara_real_t tau[SCARA_MAX_JOINTS];  /* joint torque (force), N m */
    scara_real_t tau_dot[SCARA_MAX_JOINTS];
    scara_real_t i[SCARA_MAX_JOINTS];  /* armature current, A */
    scara_real_t di[SCARA_MAX_JOINTS]; /* its rate, A/s */
    scara_real_t u[SCARA_MAX_JOINTS];  /* voltage, V */
} scara_sample_t;

/* d(field)/dx for every field of scara_sample_t, same layout with a trailing [4]. */
typedef struct
{
    scara_real_t r[3][SCARA_N_PARTIALS];
    scara_real_t q[SCARA_MAX_JOINTS][SCARA_N_PARTIALS];
    scara_real_t qd[SCARA_MAX_JOINTS][SCARA_N_PARTIALS];
    scara_real_t qdd[SCARA_MAX_JOINTS][SCARA_N_PARTIALS];
    scara_real_t qddd[SCARA_MAX_JOINTS][SCARA_N_PARTIALS];
    scara_real_t tau[SCARA_MAX_JOINTS][SCARA_N_PARTIALS];
    scara_real_t tau_dot[SCARA_MAX_JOINTS][SCARA_N_PARTIALS];
    scara_real_t i[SCARA_MAX_JOINTS][SCARA_N_PARTIALS];
    scara_real_t di[SCARA_MAX_JOINTS][SCARA_N_PARTIALS];
    scara_real_t u[SCARA_MAX_JOINTS][SCARA_N_PARTIALS];
} scara_sample_grad_t;

/* Evaluate at x. motors has jpath->robot->n_joints entries. grad may be NULL (values only).
 * Statuses: SCARA_E_NONFINITE for non-finite x, those of scara_jpath_eval. */
scara_status_t scara_eval_sample(const scara_jpath_t *jpath, const scara_motor_t motors[],
                                 const scara_real_t x[SCARA_N_PARTIALS], scara_sample_t *out,
                                 scara_sample_grad_t *grad);

/* Same, from joint-space geometry already computed by scara_jpath_eval at x[0] (lets a caller
 * reuse the geometry of a fixed gamma grid). */
void scara_eval_from_geom(const scara_robot_t *robot, const scara_motor_t motors[], const scara_jgeom_t *geom,
                          const scara_real_t x[SCARA_N_PARTIALS], scara_sample_t *out,
                          scara_sample_grad_t *grad);

#endif /* SCARA_EVAL_H */
