#include "scara_kin.h"

#include <string.h>

void scara_kin_fk(const scara_robot_t *robot, const scara_real_t q[], scara_real_t r[3])
{
    scara_real_t q12 = q[0] + q[1];
    r[0] = robot->l1 * SCARA_COS(q[0]) + robot->l2 * SCARA_COS(q12);
    r[1] = robot->l1 * SCARA_SIN(q[0]) + robot->l2 * SCARA_SIN(q12);
    r[2] = robot->model == SCARA_MODEL_RRP ? -q[2] : SCARA_R(0.0);
}

void scara_kin_jacobian(const scara_robot_t *robot, const scara_real_t q[],
                        scara_real_t jac[SCARA_MAX_JOINTS][SCARA_MAX_JOINTS])
{
    scara_real_t s1 = SCARA_SIN(q[0]), c1 = SCARA_COS(q[0]);
    scara_real_t s12 = SCARA_SIN(q[0] + q[1]), c12 = SCARA_COS(q[0] + q[1]);
    memset(jac, 0, sizeof(scara_real_t) * SCARA_MAX_JOINTS * SCARA_MAX_JOINTS);
    jac[0][0] = -robot->l1 * s1 - robot->l2 * s12;
    jac[0][1] = -robot->l2 * s12;
    jac[1][0] = robot->l1 * c1 + robot->l2 * c12;
    jac[1][1] = robot->l2 * c12;
    if (robot->model == SCARA_MODEL_RRP)
    {
        jac[2][2] = SCARA_R(-1.0);
    }
}

void scara_kin_jacobian_dot(const scara_robot_t *robot, const scara_real_t q[], const scara_real_t qd[],
                            scara_real_t jac_dot[SCARA_MAX_JOINTS][SCARA_MAX_JOINTS])
{
    scara_real_t s1 = SCARA_SIN(q[0]), c1 = SCARA_COS(q[0]);
    scara_real_t s12 = SCARA_SIN(q[0] + q[1]), c12 = SCARA_COS(q[0] + q[1]);
    scara_real_t w1 = qd[0], w12 = qd[0] + qd[1];
    memset(jac_dot, 0, sizeof(scara_real_t) * SCARA_MAX_JOINTS * SCARA_MAX_JOINTS);
    jac_dot[0][0] = -robot->l1 * c1 * w1 - robot->l2 * c12 * w12;
    jac_dot[0][1] = -robot->l2 * c12 * w12;
    jac_dot[1][0] = -robot->l1 * s1 * w1 - robot->l2 * s12 * w12;
    jac_dot[1][1] = -robot->l2 * s12 * w12;
}

/* Cosine and sine of q1 and q1 + q2 at one point. */
typedef struct
{
    scara_real_t c1, s1, c12, s12;
} planar_trig_t;

/* IK without the argument checks, also giving the cosines and sines the derivative jet needs:
 * with k1 = l1 + l2 c2, k2 = l2 s2 and |r|^2 = k1^2 + k2^2, c1 = (k1 x + k2 y) / |r|^2 and
 * s1 = (k1 y - k2 x) / |r|^2, so one atan2 per angle and no trigonometric calls. */
static scara_status_t ik_trig(const scara_robot_t *robot, const scara_real_t r[3], int elbow,
                              scara_real_t q[], planar_trig_t *tr)
{
    const scara_real_t l1 = robot->l1, l2 = robot->l2, x = r[0], y = r[1];
    const scara_real_t rr = x * x + y * y;
    const scara_real_t c2 = (rr - l1 * l1 - l2 * l2) / (SCARA_R(2.0) * l1 * l2);
    if (c2 > SCARA_R(1.0) || c2 < SCARA_R(-1.0))
    {
        return SCARA_E_UNREACHABLE;
    }
    const scara_real_t s2 = (scara_real_t)elbow * SCARA_SQRT(SCARA_R(1.0) - c2 * c2);
    const scara_real_t k1 = l1 + l2 * c2, k2 = l2 * s2;
    tr->c1 = rr > SCARA_R(0.0) ? (k1 * x + k2 * y) / rr : SCARA_R(1.0);
    tr->s1 = rr > SCARA_R(0.0) ? (k1 * y - k2 * x) / rr : SCARA_R(0.0);
    tr->c12 = tr->c1 * c2 - tr->s1 * s2;
    tr->s12 = tr->s1 * c2 + tr->c1 * s2;
    q[0] = SCARA_ATAN2(tr->s1, tr->c1);
    q[1] = SCARA_ATAN2(s2, c2);
    if (robot->model == SCARA_MODEL_RRP)
    {
        q[2] = -r[2];
    }
    return SCARA_FABS(s2) < SCARA_KIN_SINGULAR_TOL ? SCARA_E_SINGULAR : SCARA_OK;
}

scara_status_t scara_kin_ik(const scara_robot_t *robot, const scara_real_t r[3], int elbow, scara_real_t q[])
{
    if (robot == NULL || r == NULL || q == NULL || (elbow != 1 && elbow != -1))
    {
        return SCARA_E_ARG;
    }
    if (!isfinite(r[0]) || !isfinite(r[1]) || !isfinite(r[2]))
    {
        return SCARA_E_NONFINITE;
    }
    planar_trig_t tr;
    return ik_trig(robot, r, elbow, q, &tr);
}

/* k-th gamma-derivative (k = 1..4) of e^{i theta(gamma)} divided by e^{i theta}, from the
 * derivatives th[1..4] of theta: returned as (re, im). The highest derivative th[k] enters
 * only as i th[k]; callers set it to zero to get the part that does not depend on it. */
static void phase_deriv(int k, const scara_real_t th[SCARA_PATH_ORDERS], scara_real_t *re, scara_real_t *im)
{
    scara_real_t a = th[1], b = th[2], c = th[3], d = th[4];
    switch (k)
    {
    case 1:
        *re = SCARA_R(0.0);
        *im = a;
        break;
    case 2:
        *re = -a * a;
        *im = b;
        break;
    case 3:
        *re = SCARA_R(-3.0) * a * b;
        *im = c - a * a * a;
        break;
    default:
        *re = a * a * a * a - SCARA_R(3.0) * b * b - SCARA_R(4.0) * a * c;
        *im = d - SCARA_R(6.0) * a * a * b;
        break;
    }
}

/* k-th derivative of the planar tip position for the joint jet q[0..k] (q[k] included). */
static void planar_deriv(const scara_robot_t *robot, const planar_trig_t *tr, int k,
                         scara_real_t q[SCARA_PATH_ORDERS][SCARA_MAX_JOINTS], scara_real_t out[2])
{
    scara_real_t th1[SCARA_PATH_ORDERS], th12[SCARA_PATH_ORDERS];
    for (int j = 0; j < SCARA_PATH_ORDERS; ++j)
    {
        th1[j] = j <= k ? q[j][0] : SCARA_R(0.0);
        th12[j] = j <= k ? q[j][0] + q[j][1] : SCARA_R(0.0);
    }
    scara_real_t re1, im1, re12, im12;
    phase_deriv(k, th1, &re1, &im1);
    phase_deriv(k, th12, &re12, &im12);
    out[0] = robot->l1 * (re1 * tr->c1 - im1 * tr->s1) + robot->l2 * (re12 * tr->c12 - im12 * tr->s12);
    out[1] = robot->l1 * (re1 * tr->s1 + im1 * tr->c1) + robot->l2 * (re12 * tr->s12 + im12 * tr->c12);
}

/* The derivative jet q', q'', ... up to order n_orders - 1 (at most q'''') at one point whose q
 * (and q1 branch) is known; each order from the lower ones only. */
static void joint_jet(const scara_robot_t *robot, const planar_trig_t tr,
                      scara_real_t r[SCARA_PATH_ORDERS][3],
                      scara_real_t q[SCARA_PATH_ORDERS][SCARA_MAX_JOINTS], scara_real_t *sin_q2, int n_orders)
{
    /* J (model.md sec. 1) from the same cosines and sines */
    const scara_real_t j00 = -robot->l1 * tr.s1 - robot->l2 * tr.s12, j01 = -robot->l2 * tr.s12;
    const scara_real_t j10 = robot->l1 * tr.c1 + robot->l2 * tr.c12, j11 = robot->l2 * tr.c12;
    const scara_real_t det = j00 * j11 - j01 * j10; /* l1 l2 sin q2 */
    *sin_q2 = det / (robot->l1 * robot->l2);
    /* unrolled: with k a constant in each copy, phase_deriv's switch and planar_deriv's jet
     * fold (the same operations) */
#pragma GCC unroll 4
    for (int k = 1; k < SCARA_PATH_ORDERS; ++k)
    {
        if (k >= n_orders)
        {
            q[k][0] = q[k][1] = q[k][2] = (scara_real_t)NAN; /* not asked for */
            continue;
        }
        /* r^(k) = J q^(k) + (terms in lower derivatives): solve with q^(k) = 0 first */
        q[k][0] = q[k][1] = SCARA_R(0.0);
        scara_real_t rest[2];
        planar_deriv(robot, &tr, k, q, rest);
        scara_real_t bx = r[k][0] - rest[0], by = r[k][1] - rest[1];
        q[k][0] = (j11 * bx - j01 * by) / det;
        q[k][1] = (-j10 * bx + j00 * by) / det;
        if (robot->model == SCARA_MODEL_RRP)
        {
            q[k][2] = -r[k][2];
        }
    }
}

scara_status_t scara_jpath_init(scara_jpath_t *jpath, const scara_robot_t *robot, const scara_path_t *path,
                                scara_real_t *fail_gamma)
{
    if (jpath == NULL || robot == NULL || path == NULL || robot->n_joints < 2 ||
        robot->n_joints > SCARA_MAX_JOINTS)
    {
        return SCARA_E_ARG;
    }
    memset(jpath, 0, sizeof *jpath);
    jpath->robot = robot;
    jpath->path = path;
    jpath->min_abs_sin_q2 = SCARA_R(1.0);
    jpath->min_reach = (scara_real_t)INFINITY;
    for (unsigned k = 0; k <= SCARA_JPATH_SCAN; ++k)
    {
        scara_real_t gamma = path->gamma_f * (scara_real_t)k / (scara_real_t)SCARA_JPATH_SCAN;
        scara_real_t r[SCARA_PATH_ORDERS][3], q[SCARA_MAX_JOINTS];
        scara_path_eval(path, gamma, r);
        scara_status_t st = scara_kin_ik(robot, r[0], path->elbow, q);
        scara_real_t reach = SCARA_SQRT(r[0][0] * r[0][0] + r[0][1] * r[0][1]);
        jpath->min_reach = reach < jpath->min_reach ? reach : jpath->min_reach;
        jpath->max_reach = reach > jpath->max_reach ? reach : jpath->max_reach;
        if (st == SCARA_OK || st == SCARA_E_SINGULAR)
        {
            scara_real_t s = SCARA_FABS(SCARA_SIN(q[1]));
            if (s < jpath->min_abs_sin_q2)
            {
                jpath->min_abs_sin_q2 = s;
                jpath->gamma_min_sin_q2 = gamma;
            }
        }
        if (st == SCARA_OK && k > 0)
        {
            /* shift by the multiple of 2 pi that keeps q1 continuous */
            scara_real_t prev = jpath->q1_scan[k - 1];
            scara_real_t two_pi = SCARA_R(2.0) * SCARA_PI;
            q[0] += two_pi * SCARA_FLOOR((prev - q[0]) / two_pi + SCARA_R(0.5));
            if (SCARA_FABS(q[0] - prev) > SCARA_JPATH_MAX_STEP)
            {
                st = SCARA_E_PATH;
            }
        }
        if (st != SCARA_OK)
        {
            if (fail_gamma != NULL)
            {
                *fail_gamma = gamma;
            }
            return st;
        }
        jpath->q1_scan[k] = q[0];
    }
    return SCARA_OK;
}

static scara_status_t jpath_eval(const scara_jpath_t *jpath, scara_real_t gamma, int n_orders,
                                 scara_jgeom_t *geom)
{
    const scara_path_t *path = jpath->path;
    if (!isfinite(gamma))
    {
        return SCARA_E_NONFINITE;
    }
    scara_path_eval(path, gamma, geom->r);
    planar_trig_t tr;
    scara_status_t st = ik_trig(jpath->robot, geom->r[0], path->elbow, geom->q[0], &tr);
    if (st != SCARA_OK)
    {
        return st;
    }
    scara_real_t pos = gamma / path->gamma_f * (scara_real_t)SCARA_JPATH_SCAN;
    pos = pos < SCARA_R(0.0) ? SCARA_R(0.0) : pos;
    pos = pos > (scara_real_t)SCARA_JPATH_SCAN ? (scara_real_t)SCARA_JPATH_SCAN : pos;
    scara_real_t ref = jpath->q1_scan[(unsigned)(pos + SCARA_R(0.5))];
    scara_real_t two_pi = SCARA_R(2.0) * SCARA_PI;
    /* within 3 rad of the table's branch the floor below is of a number in (0.02, 0.98), so 0:
     * the same bits (q + 2 pi 0, -0 included) without the division and the floor */
    const scara_real_t d = ref - geom->q[0][0];
    const scara_real_t turns =
        SCARA_FABS(d) < SCARA_R(3.0) ? SCARA_R(0.0) : SCARA_FLOOR(d / two_pi + SCARA_R(0.5));
    geom->q[0][0] += two_pi * turns;
    joint_jet(jpath->robot, tr, geom->r, geom->q, &geom->sin_q2, n_orders);
    return SCARA_OK;
}

scara_status_t scara_jpath_eval(const scara_jpath_t *jpath, scara_real_t gamma, scara_jgeom_t *geom)
{
    return jpath_eval(jpath, gamma, SCARA_PATH_ORDERS, geom);
}

scara_status_t scara_jpath_eval_values(const scara_jpath_t *jpath, scara_real_t gamma, scara_jgeom_t *geom)
{
    return jpath_eval(jpath, gamma, SCARA_PATH_ORDERS - 1, geom);
}

scara_status_t scara_jpath_eval_speed(const scara_jpath_t *jpath, scara_real_t gamma, scara_jgeom_t *geom)
{
    return jpath_eval(jpath, gamma, 2, geom);
}
