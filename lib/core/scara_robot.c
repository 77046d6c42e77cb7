/* scara_robot.c: limits reset and base parameters from physical links (model.md sec. 2). */
#include "scara_robot.h"

void scara_limits_clear(scara_limits_t *limits)
{
    unsigned i;
    if (limits == 0)
    {
        return;
    }
    for (i = 0; i < SCARA_MAX_JOINTS; ++i)
    {
        limits->u_max[i] = SCARA_NO_LIMIT;
        limits->i_max[i] = SCARA_NO_LIMIT;
        limits->di_max[i] = SCARA_NO_LIMIT;
        limits->i_rms_max[i] = SCARA_NO_LIMIT;
        limits->qd_max[i] = SCARA_NO_LIMIT;
        limits->q_min[i] = -SCARA_NO_LIMIT;
        limits->q_max[i] = SCARA_NO_LIMIT;
        limits->qdd_max[i] = SCARA_NO_LIMIT;
        limits->qddd_max[i] = SCARA_NO_LIMIT;
    }
}

/* Finite and >= 0 (x - x is NaN for infinities and NaN, so this needs no isfinite). */
static int nonneg_finite(scara_real_t x)
{
    return x - x == SCARA_R(0.0) && x >= SCARA_R(0.0);
}

scara_status_t scara_robot_from_links(scara_robot_t *robot, const scara_link_t links[2],
                                      const scara_real_t *rotor_inertia, const scara_real_t *gears)
{
    scara_real_t m1, a1, m2, a2, l1, l2;
    scara_real_t zz1r, zz2, l1mx2;
    scara_real_t ia[SCARA_MAX_JOINTS] = {0};
    unsigned n, i;

    if (robot == 0 || links == 0 || (rotor_inertia != 0 && gears == 0))
    {
        return SCARA_E_ARG;
    }
    n = robot->model == SCARA_MODEL_RRP ? 3u : 2u;
    if ((robot->model != SCARA_MODEL_2R && robot->model != SCARA_MODEL_RRP) || robot->n_joints != n)
    {
        return SCARA_E_ARG;
    }
    l1 = robot->l1;
    l2 = robot->l2;
    if (!nonneg_finite(l1) || !nonneg_finite(l2) || l1 == SCARA_R(0.0) || l2 == SCARA_R(0.0))
    {
        return SCARA_E_ARG;
    }
    for (i = 0; i < 2; ++i)
    {
        if (!nonneg_finite(links[i].mass) || !nonneg_finite(links[i].com) || !nonneg_finite(links[i].izz))
        {
            return SCARA_E_ARG;
        }
    }
    if (robot->model == SCARA_MODEL_RRP && !nonneg_finite(robot->m3))
    {
        return SCARA_E_ARG;
    }
    if (rotor_inertia != 0)
    {
        for (i = 0; i < n; ++i)
        {
            if (!nonneg_finite(rotor_inertia[i]) || !nonneg_finite(gears[i]))
            {
                return SCARA_E_ARG;
            }
            /* The rotor turns N times faster than the joint: J_m N^2 at the joint. */
            ia[i] = rotor_inertia[i] * gears[i] * gears[i];
            if (!nonneg_finite(ia[i]))
            {
                return SCARA_E_ARG;
            }
        }
    }

    m1 = links[0].mass;
    a1 = links[0].com;
    m2 = links[1].mass;
    a2 = links[1].com;
    zz1r = links[0].izz + m1 * a1 * a1 + m2 * l1 * l1;
    zz2 = links[1].izz + m2 * a2 * a2;
    l1mx2 = l1 * m2 * a2;
    if (robot->model == SCARA_MODEL_RRP)
    {
        /* The mass on joint 3 sits at the tip of link 2 (model.md sec. 2). */
        zz1r += robot->m3 * l1 * l1;
        zz2 += robot->m3 * l2 * l2;
        l1mx2 += l1 * robot->m3 * l2;
    }

    /* Write only on success, so that a failed call leaves the robot as it was. */
    robot->zz1r = zz1r;
    robot->zz2 = zz2;
    robot->l1mx2 = l1mx2;
    robot->l1my2 = SCARA_R(0.0); /* centre of mass on the link axis */
    for (i = 0; i < SCARA_MAX_JOINTS; ++i)
    {
        robot->ia[i] = ia[i];
    }
    return SCARA_OK;
}
