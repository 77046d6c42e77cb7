#include "support.h"

#include <math.h>
#include <string.h>

void fixture_thesis_robot(scara_robot_t *robot, scara_motor_t motors[SCARA_MAX_JOINTS])
{
    memset(robot, 0, sizeof *robot);
    robot->model = SCARA_MODEL_2R;
    robot->n_joints = 2;
    robot->l1 = SCARA_R(0.21);
    robot->l2 = SCARA_R(0.30);
    robot->zz1r = SCARA_R(3.70);
    robot->zz2 = SCARA_R(0.08);
    robot->l1mx2 = SCARA_R(0.136);
    robot->l1my2 = SCARA_R(-0.011);
    robot->fv[0] = SCARA_R(0.07);
    robot->fv[1] = SCARA_R(0.013);
    robot->fs[0] = SCARA_R(0.62);
    robot->fs[1] = SCARA_R(0.17);
    robot->eps_v = SCARA_R(0.02);
    robot->contact = SCARA_CONTACT_COULOMB;
    robot->mu = SCARA_R(0.2);
    robot->fn = SCARA_R(0.1);
    robot->eps_t = SCARA_R(0.001);
    memset(motors, 0, sizeof(scara_motor_t) * SCARA_MAX_JOINTS);
    motors[0] = (scara_motor_t){SCARA_R(3.0), SCARA_R(0.005), SCARA_R(0.08), SCARA_R(0.08), SCARA_R(60.0)};
    motors[1] = (scara_motor_t){SCARA_R(4.0), SCARA_R(0.005), SCARA_R(0.06), SCARA_R(0.06), SCARA_R(30.0)};
}

void fixture_rrp_robot(scara_robot_t *robot, scara_motor_t motors[SCARA_MAX_JOINTS])
{
    memset(robot, 0, sizeof *robot);
    robot->model = SCARA_MODEL_RRP;
    robot->n_joints = 3;
    robot->l1 = SCARA_R(1.0);
    robot->l2 = SCARA_R(1.0);
    robot->m3 = SCARA_R(1.0);
    robot->g = SCARA_R(9.81);
    const scara_link_t links[2] = {{SCARA_R(1.0), SCARA_R(0.5), SCARA_R(1.0) / SCARA_R(12.0)},
                                   {SCARA_R(1.0), SCARA_R(0.5), SCARA_R(1.0) / SCARA_R(12.0)}};
    const scara_real_t gears[3] = {SCARA_R(50.0), SCARA_R(30.0), SCARA_R(628.0)};
    const scara_real_t rotor[3] = {SCARA_R(1e-5), SCARA_R(1e-5), SCARA_R(2e-6)};
    (void)scara_robot_from_links(robot, links, rotor, gears);
    for (int j = 0; j < 3; ++j)
    {
        robot->fv[j] = SCARA_R(0.05);
        robot->fs[j] = SCARA_R(0.3);
    }
    robot->eps_v = SCARA_R(0.02);
    robot->contact = SCARA_CONTACT_COULOMB;
    robot->mu = SCARA_R(0.3);
    robot->fn = SCARA_R(2.0);
    robot->eps_t = SCARA_R(0.001);
    for (int j = 0; j < 3; ++j)
    {
        motors[j] = (scara_motor_t){SCARA_R(2.0), SCARA_R(0.003), SCARA_R(0.1), SCARA_R(0.1), gears[j]};
    }
}

void fixture_path(int index, int rrp, scara_path_t *path)
{
    const scara_real_t k = rrp ? SCARA_R(3.0) : SCARA_R(1.0);
    const scara_real_t z = rrp ? SCARA_R(-0.2) : SCARA_R(0.0);
    switch (index)
    {
    case 0:
        (void)scara_path_init_spiral(path, SCARA_R(3.490658503988659), 1);
        break;
    case 1:
    {
        const scara_real_t p0[3] = {k * SCARA_R(0.40), k * SCARA_R(-0.10), z};
        const scara_real_t p1[3] = {k * SCARA_R(0.15), k * SCARA_R(0.35), rrp ? SCARA_R(-0.3) : z};
        (void)scara_path_init_line(path, p0, p1, -1);
        break;
    }
    case 2:
    {
        const scara_real_t c[3] = {k * SCARA_R(0.2), SCARA_R(0.0), z};
        (void)scara_path_init_arc(path, c, k * SCARA_R(0.15), SCARA_R(-1.5707963267948966),
                                  SCARA_R(1.5707963267948966), 1);
        break;
    }
    default:
    {
        const scara_real_t pts[5 * 3] = {k * SCARA_R(0.30),  k * SCARA_R(-0.20), z,
                                         k * SCARA_R(0.38),  k * SCARA_R(0.00),  rrp ? SCARA_R(-0.25) : z,
                                         k * SCARA_R(0.25),  k * SCARA_R(0.18),  rrp ? SCARA_R(-0.35) : z,
                                         k * SCARA_R(0.05),  k * SCARA_R(0.30),  rrp ? SCARA_R(-0.30) : z,
                                         k * SCARA_R(-0.15), k * SCARA_R(0.25),  z};
        (void)scara_path_init_spline(path, pts, 5, 1);
        break;
    }
    }
}

double test_rng_uniform(test_rng_t *rng, double lo, double hi)
{
    /* xorshift64*: reproducible across runs and platforms */
    rng->state ^= rng->state >> 12;
    rng->state ^= rng->state << 25;
    rng->state ^= rng->state >> 27;
    uint64_t x = rng->state * 2685821657736338717ull;
    return lo + (hi - lo) * (double)(x >> 11) * (1.0 / 9007199254740992.0);
}

int test_close(double a, double b, double tol, double scale)
{
    double m = fabs(a) > fabs(b) ? fabs(a) : fabs(b);
    m = m > scale ? m : scale;
    return fabs(a - b) <= tol * m;
}
