/* scara_dyn_kernel.inc (private): the model of model.md sec. 2-4, written once on
 * scara_dual_t.
 *
 * Included by scara_dyn.c with SCARA_N_DUAL 0 (plain values, for the public functions and
 * value-only samples) and by scara_dyn_dual.c with SCARA_N_DUAL 4 (values and the partials
 * d/d(gamma, gamma_d, gamma_dd, gamma_ddd) the planner needs). All functions are static: each
 * including file exports what it needs. */

typedef scara_dual_t scara_dmat_t[SCARA_MAX_JOINTS][SCARA_MAX_JOINTS];

/* k = l1MX2 cos q2 - l1MY2 sin q2 and h = l1MX2 sin q2 + l1MY2 cos q2 = -dk/dq2. */
static inline void k_and_h(const scara_robot_t *robot, scara_dual_t q2, scara_dual_t *k, scara_dual_t *h)
{
    scara_dual_t s2, c2;
    dual_sincos(q2, &s2, &c2);
    *k = dual_axpy(dual_scale(robot->l1mx2, c2), -robot->l1my2, s2);
    *h = dual_axpy(dual_scale(robot->l1mx2, s2), robot->l1my2, c2);
}

static void dmat_zero(scara_dmat_t m)
{
    for (int i = 0; i < SCARA_MAX_JOINTS; ++i)
    {
        for (int j = 0; j < SCARA_MAX_JOINTS; ++j)
        {
            m[i][j] = dual_const(SCARA_R(0.0));
        }
    }
}

/* The pieces below take k and h (one sincos per sample) from their caller. */
static void mass_kh(const scara_robot_t *robot, scara_dual_t k, scara_dmat_t mass)
{
    dmat_zero(mass);
    mass[0][0] = dual_add(dual_const(robot->zz1r + robot->zz2 + robot->ia[0]), dual_scale(SCARA_R(2.0), k));
    mass[0][1] = dual_add(dual_const(robot->zz2), k);
    mass[1][0] = mass[0][1];
    mass[1][1] = dual_const(robot->zz2 + robot->ia[1]);
    if (robot->model == SCARA_MODEL_RRP)
    {
        mass[2][2] = dual_const(robot->m3 + robot->ia[2]);
    }
}

static void mass_dot_kh(scara_dual_t h, const scara_dual_t qd[], scara_dmat_t mass_dot)
{
    scara_dual_t kdot = dual_scale(SCARA_R(-1.0), dual_mul(h, qd[1])); /* dk/dt = -h qd2 */
    dmat_zero(mass_dot);
    mass_dot[0][0] = dual_scale(SCARA_R(2.0), kdot);
    mass_dot[0][1] = kdot;
    mass_dot[1][0] = kdot;
}

static inline void k_coriolis(const scara_robot_t *robot, const scara_dual_t q[], const scara_dual_t qd[],
                              scara_dmat_t coriolis)
{
    scara_dual_t k, h;
    k_and_h(robot, q[1], &k, &h);
    dmat_zero(coriolis);
    coriolis[0][0] = dual_scale(SCARA_R(-1.0), dual_mul(h, qd[1]));
    coriolis[0][1] = dual_scale(SCARA_R(-1.0), dual_mul(h, dual_add(qd[0], qd[1])));
    coriolis[1][0] = dual_mul(h, qd[0]);
}

static void bias_kh(const scara_robot_t *robot, scara_dual_t h, const scara_dual_t qd[], scara_dual_t bias[])
{
    /* c = [-h (2 qd1 qd2 + qd2^2), h qd1^2] */
    scara_dual_t w = dual_mul(qd[1], dual_axpy(qd[1], SCARA_R(2.0), qd[0]));
    bias[0] = dual_scale(SCARA_R(-1.0), dual_mul(h, w));
    bias[1] = dual_mul(h, dual_mul(qd[0], qd[0]));
    if (robot->model == SCARA_MODEL_RRP)
    {
        bias[2] = dual_const(SCARA_R(0.0));
    }
}

static void bias_dot_kh(const scara_robot_t *robot, scara_dual_t k, scara_dual_t h, const scara_dual_t qd[],
                        const scara_dual_t qdd[], scara_dual_t bias_dot[])
{
    scara_dual_t hdot = dual_mul(k, qd[1]); /* dh/dt = k qd2 */
    scara_dual_t w = dual_mul(qd[1], dual_axpy(qd[1], SCARA_R(2.0), qd[0]));
    /* dw/dt = 2 (qdd1 qd2 + qd1 qdd2 + qd2 qdd2) */
    scara_dual_t wdot =
        dual_scale(SCARA_R(2.0), dual_add(dual_add(dual_mul(qdd[0], qd[1]), dual_mul(qd[0], qdd[1])),
                                          dual_mul(qd[1], qdd[1])));
    bias_dot[0] = dual_scale(SCARA_R(-1.0), dual_add(dual_mul(hdot, w), dual_mul(h, wdot)));
    bias_dot[1] = dual_add(dual_mul(hdot, dual_mul(qd[0], qd[0])),
                           dual_scale(SCARA_R(2.0), dual_mul(h, dual_mul(qd[0], qdd[0]))));
    if (robot->model == SCARA_MODEL_RRP)
    {
        bias_dot[2] = dual_const(SCARA_R(0.0));
    }
}

static inline void k_mass(const scara_robot_t *robot, const scara_dual_t q[], scara_dmat_t mass)
{
    scara_dual_t k, h;
    k_and_h(robot, q[1], &k, &h);
    mass_kh(robot, k, mass);
}

static inline void k_mass_dot(const scara_robot_t *robot, const scara_dual_t q[], const scara_dual_t qd[],
                              scara_dmat_t mass_dot)
{
    scara_dual_t k, h;
    k_and_h(robot, q[1], &k, &h);
    mass_dot_kh(h, qd, mass_dot);
}

static inline void k_bias(const scara_robot_t *robot, const scara_dual_t q[], const scara_dual_t qd[],
                          scara_dual_t bias[])
{
    scara_dual_t k, h;
    k_and_h(robot, q[1], &k, &h);
    bias_kh(robot, h, qd, bias);
}

static inline void k_bias_dot(const scara_robot_t *robot, const scara_dual_t q[], const scara_dual_t qd[],
                              const scara_dual_t qdd[], scara_dual_t bias_dot[])
{
    scara_dual_t k, h;
    k_and_h(robot, q[1], &k, &h);
    bias_dot_kh(robot, k, h, qd, qdd, bias_dot);
}

static inline void k_gravity(const scara_robot_t *robot, scara_dual_t grav[])
{
    grav[0] = grav[1] = dual_const(SCARA_R(0.0));
    if (robot->model == SCARA_MODEL_RRP)
    {
        grav[2] = dual_const(-robot->m3 * robot->g);
    }
}

static inline void k_friction(const scara_robot_t *robot, const scara_dual_t qd[], const scara_dual_t qdd[],
                              scara_dual_t tau_f[], scara_dual_t tau_f_dot[])
{
    scara_real_t inv_eps = SCARA_R(1.0) / robot->eps_v;
    for (unsigned j = 0; j < robot->n_joints; ++j)
    {
        scara_dual_t t = dual_tanh(dual_scale(inv_eps, qd[j]));
        tau_f[j] = dual_axpy(dual_scale(robot->fv[j], qd[j]), robot->fs[j], t);
        /* (fv + fs sech^2(qd/eps) / eps) qdd, sech^2 = 1 - tanh^2 */
        scara_dual_t sech2 = dual_sub(dual_const(SCARA_R(1.0)), dual_mul(t, t));
        scara_dual_t gain = dual_axpy(dual_const(robot->fv[j]), robot->fs[j] * inv_eps, sech2);
        tau_f_dot[j] = dual_mul(gain, qdd[j]);
    }
}

static inline void k_contact(const scara_robot_t *robot, const scara_dual_t q[], const scara_dual_t qd[],
                             const scara_dual_t qdd[], scara_dual_t force[2], scara_dual_t force_dot[2],
                             scara_dual_t tau_ext[], scara_dual_t tau_ext_dot[])
{
    for (unsigned j = 0; j < robot->n_joints; ++j)
    {
        tau_ext[j] = tau_ext_dot[j] = dual_const(SCARA_R(0.0));
    }
    force[0] = force[1] = force_dot[0] = force_dot[1] = dual_const(SCARA_R(0.0));
    if (robot->contact == SCARA_CONTACT_NONE)
    {
        return;
    }
    scara_dual_t s1, c1, s12, c12;
    dual_sincos(q[0], &s1, &c1);
    dual_sincos(dual_add(q[0], q[1]), &s12, &c12);
    scara_dual_t w1 = qd[0], w12 = dual_add(qd[0], qd[1]);
    scara_dual_t jac[2][2], jdot[2][2];
    jac[0][0] = dual_axpy(dual_scale(-robot->l1, s1), -robot->l2, s12);
    jac[0][1] = dual_scale(-robot->l2, s12);
    jac[1][0] = dual_axpy(dual_scale(robot->l1, c1), robot->l2, c12);
    jac[1][1] = dual_scale(robot->l2, c12);
    jdot[0][0] = dual_axpy(dual_scale(-robot->l1, dual_mul(c1, w1)), -robot->l2, dual_mul(c12, w12));
    jdot[0][1] = dual_scale(-robot->l2, dual_mul(c12, w12));
    jdot[1][0] = dual_axpy(dual_scale(-robot->l1, dual_mul(s1, w1)), -robot->l2, dual_mul(s12, w12));
    jdot[1][1] = dual_scale(-robot->l2, dual_mul(s12, w12));
    scara_dual_t v[2], a[2];
    for (int i = 0; i < 2; ++i)
    {
        v[i] = dual_add(dual_mul(jac[i][0], qd[0]), dual_mul(jac[i][1], qd[1]));
        a[i] = dual_add(dual_add(dual_mul(jac[i][0], qdd[0]), dual_mul(jac[i][1], qdd[1])),
                        dual_add(dual_mul(jdot[i][0], qd[0]), dual_mul(jdot[i][1], qd[1])));
    }
    scara_real_t gain = -robot->mu * robot->fn;
    if (robot->contact == SCARA_CONTACT_VISCOUS)
    {
        for (int i = 0; i < 2; ++i)
        {
            force[i] = dual_scale(gain, v[i]);
            force_dot[i] = dual_scale(gain, a[i]);
        }
    }
    else
    {
        /* F = gain v / s, Fdot = gain (a / s - v (v.a) / s^3), s = sqrt(|v|^2 + eps_t^2) */
        scara_dual_t vv = dual_add(dual_mul(v[0], v[0]), dual_mul(v[1], v[1]));
        scara_dual_t va = dual_add(dual_mul(v[0], a[0]), dual_mul(v[1], a[1]));
        scara_dual_t s = dual_sqrt(dual_add(vv, dual_const(robot->eps_t * robot->eps_t)));
        scara_dual_t inv_s = dual_div(dual_const(SCARA_R(1.0)), s);
        scara_dual_t va_s3 = dual_mul(va, dual_mul(inv_s, dual_mul(inv_s, inv_s)));
        for (int i = 0; i < 2; ++i)
        {
            force[i] = dual_scale(gain, dual_mul(v[i], inv_s));
            force_dot[i] = dual_scale(gain, dual_sub(dual_mul(a[i], inv_s), dual_mul(v[i], va_s3)));
        }
    }
    /* tau_ext = J^T F, its rate Jdot^T F + J^T Fdot (planar joints only) */
    for (int j = 0; j < 2; ++j)
    {
        tau_ext[j] = dual_add(dual_mul(jac[0][j], force[0]), dual_mul(jac[1][j], force[1]));
        tau_ext_dot[j] =
            dual_add(dual_add(dual_mul(jdot[0][j], force[0]), dual_mul(jdot[1][j], force[1])),
                     dual_add(dual_mul(jac[0][j], force_dot[0]), dual_mul(jac[1][j], force_dot[1])));
    }
}

static inline void k_inverse(const scara_robot_t *robot, const scara_dual_t q[], const scara_dual_t qd[],
                             const scara_dual_t qdd[], const scara_dual_t qddd[], scara_dual_t tau[],
                             scara_dual_t tau_dot[])
{
    const unsigned n = robot->n_joints;
    scara_dmat_t mass, mass_dot;
    scara_dual_t bias[SCARA_MAX_JOINTS], bias_dot[SCARA_MAX_JOINTS], grav[SCARA_MAX_JOINTS];
    scara_dual_t tf[SCARA_MAX_JOINTS], tf_dot[SCARA_MAX_JOINTS];
    scara_dual_t force[2], force_dot[2], text[SCARA_MAX_JOINTS], text_dot[SCARA_MAX_JOINTS];
    scara_dual_t k, h;
    k_and_h(robot, q[1], &k, &h);
    mass_kh(robot, k, mass);
    mass_dot_kh(h, qd, mass_dot);
    bias_kh(robot, h, qd, bias);
    bias_dot_kh(robot, k, h, qd, qdd, bias_dot);
    k_gravity(robot, grav);
    k_friction(robot, qd, qdd, tf, tf_dot);
    k_contact(robot, q, qd, qdd, force, force_dot, text, text_dot);
    for (unsigned i = 0; i < n; ++i)
    {
        scara_dual_t t = dual_sub(dual_add(dual_add(bias[i], grav[i]), tf[i]), text[i]);
        scara_dual_t td = dual_sub(dual_add(bias_dot[i], tf_dot[i]), text_dot[i]);
        for (unsigned j = 0; j < n; ++j)
        {
            t = dual_add(t, dual_mul(mass[i][j], qdd[j]));
            td = dual_add(td, dual_add(dual_mul(mass_dot[i][j], qdd[j]), dual_mul(mass[i][j], qddd[j])));
        }
        tau[i] = t;
        tau_dot[i] = td;
    }
}
