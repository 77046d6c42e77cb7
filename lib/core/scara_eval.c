#include "scara_eval.h"

#include "scara_dyn.h"
#include "scara_dyn_dual.h"
#include "scara_motor.h"

static void put(scara_dual_t d, scara_real_t *value, scara_real_t grad[SCARA_N_PARTIALS])
{
    *value = d.v;
    if (grad != NULL)
    {
        for (int k = 0; k < SCARA_N_PARTIALS; ++k)
        {
            grad[k] = d.d[k];
        }
    }
}

/* Values only: the same chain rule and model without tangents. */
static void eval_values(const scara_robot_t *robot, const scara_motor_t motors[], const scara_jgeom_t *geom,
                        const scara_real_t x[SCARA_N_PARTIALS], scara_sample_t *out)
{
    const unsigned n = robot->n_joints;
    const scara_real_t gd = x[1], gdd = x[2], gddd = x[3];
    for (unsigned j = 0; j < n; ++j)
    {
        const scara_real_t q1 = geom->q[1][j], q2 = geom->q[2][j], q3 = geom->q[3][j];
        out->q[j] = geom->q[0][j];
        out->qd[j] = q1 * gd;
        out->qdd[j] = q1 * gdd + q2 * gd * gd;
        out->qddd[j] = q1 * gddd + SCARA_R(3.0) * q2 * gd * gdd + q3 * gd * gd * gd;
    }
    scara_dyn_inverse(robot, out->q, out->qd, out->qdd, out->qddd, out->tau, out->tau_dot);
    for (unsigned a = 0; a < 3; ++a)
    {
        out->r[a] = geom->r[0][a];
    }
    for (unsigned j = 0; j < n; ++j)
    {
        scara_motor_state_t m = scara_motor_from_torque(&motors[j], out->tau[j], out->tau_dot[j], out->qd[j]);
        out->i[j] = m.i;
        out->di[j] = m.di;
        out->u[j] = m.u;
    }
}

void scara_eval_from_geom(const scara_robot_t *robot, const scara_motor_t motors[], const scara_jgeom_t *geom,
                          const scara_real_t x[SCARA_N_PARTIALS], scara_sample_t *out,
                          scara_sample_grad_t *grad)
{
    if (grad == NULL)
    {
        eval_values(robot, motors, geom, x, out);
        return;
    }
    const unsigned n = robot->n_joints;
    const scara_real_t gd = x[1], gdd = x[2], gddd = x[3];
    scara_dual_t q[SCARA_MAX_JOINTS], qd[SCARA_MAX_JOINTS], qdd[SCARA_MAX_JOINTS];
    scara_dual_t qddd[SCARA_MAX_JOINTS], tau[SCARA_MAX_JOINTS], tau_dot[SCARA_MAX_JOINTS];
    for (unsigned j = 0; j < n; ++j)
    {
        /* q^(k) are d^k q / dgamma^k; the chain rule (model.md sec. 1) and its partials */
        const scara_real_t q1 = geom->q[1][j], q2 = geom->q[2][j];
        const scara_real_t q3 = geom->q[3][j], q4 = geom->q[4][j];
        q[j] = (scara_dual_t){geom->q[0][j], {q1, 0, 0, 0}};
        qd[j] = (scara_dual_t){q1 * gd, {q2 * gd, q1, 0, 0}};
        qdd[j] =
            (scara_dual_t){q1 * gdd + q2 * gd * gd, {q2 * gdd + q3 * gd * gd, SCARA_R(2.0) * q2 * gd, q1, 0}};
        qddd[j] = (scara_dual_t){q1 * gddd + SCARA_R(3.0) * q2 * gd * gdd + q3 * gd * gd * gd,
                                 {q2 * gddd + SCARA_R(3.0) * q3 * gd * gdd + q4 * gd * gd * gd,
                                  SCARA_R(3.0) * q2 * gdd + SCARA_R(3.0) * q3 * gd * gd,
                                  SCARA_R(3.0) * q2 * gd, q1}};
    }
    scara_dyn_inverse_d(robot, q, qd, qdd, qddd, tau, tau_dot);
    for (unsigned a = 0; a < 3; ++a)
    {
        scara_dual_t r = {geom->r[0][a], {geom->r[1][a], 0, 0, 0}};
        put(r, &out->r[a], grad != NULL ? grad->r[a] : NULL);
    }
    for (unsigned j = 0; j < n; ++j)
    {
        /* I = tau / (N Kt), dI = tau_dot / (N Kt), U = R I + L dI + Kb N qd */
        const scara_motor_t *m = &motors[j];
        scara_real_t k = SCARA_R(1.0) / (m->gear * m->kt);
        scara_dual_t i = dual_scale(k, tau[j]);
        scara_dual_t di = dual_scale(k, tau_dot[j]);
        scara_dual_t u = dual_axpy(dual_axpy(dual_scale(m->r, i), m->l, di), m->kb * m->gear, qd[j]);
        put(q[j], &out->q[j], grad != NULL ? grad->q[j] : NULL);
        put(qd[j], &out->qd[j], grad != NULL ? grad->qd[j] : NULL);
        put(qdd[j], &out->qdd[j], grad != NULL ? grad->qdd[j] : NULL);
        put(qddd[j], &out->qddd[j], grad != NULL ? grad->qddd[j] : NULL);
        put(tau[j], &out->tau[j], grad != NULL ? grad->tau[j] : NULL);
        put(tau_dot[j], &out->tau_dot[j], grad != NULL ? grad->tau_dot[j] : NULL);
        put(i, &out->i[j], grad != NULL ? grad->i[j] : NULL);
        put(di, &out->di[j], grad != NULL ? grad->di[j] : NULL);
        put(u, &out->u[j], grad != NULL ? grad->u[j] : NULL);
    }
}

scara_status_t scara_eval_sample(const scara_jpath_t *jpath, const scara_motor_t motors[],
                                 const scara_real_t x[SCARA_N_PARTIALS], scara_sample_t *out,
                                 scara_sample_grad_t *grad)
{
    if (jpath == NULL || motors == NULL || x == NULL || out == NULL)
    {
        return SCARA_E_ARG;
    }
    for (int k = 0; k < SCARA_N_PARTIALS; ++k)
    {
        if (!isfinite(x[k]))
        {
            return SCARA_E_NONFINITE;
        }
    }
    scara_jgeom_t geom;
    /* values need the jet up to q''' only */
    scara_status_t st =
        grad != NULL ? scara_jpath_eval(jpath, x[0], &geom) : scara_jpath_eval_values(jpath, x[0], &geom);
    if (st != SCARA_OK)
    {
        return st;
    }
    scara_eval_from_geom(jpath->robot, motors, &geom, x, out, grad);
    return SCARA_OK;
}
