/* lib/sim: the CVODE forward simulation (host, double only; links SUNDIALS).
 *
 * Tolerances, with their reasons:
 *   SIM_ENERGY_REL   1e-6  relative energy residual. The energy integrals are CVODE states
 *                          (rtol 1e-9, atol 1e-9 J); measured residuals are ~1e-9 relative.
 *                          The smallest term a wrong model would drop (contact dissipation
 *                          here) is > 1e-3 of the total, so 1e-6 separates the two by 1000x.
 *   SIM_REST_TOL     1e-12 rad: at rest with zero input the exact solution is constant; only
 *                          rounding can move it.
 *   SIM_HOLD_TOL     1e-9 m: holding current against gravity, the exact solution is constant;
 *                          CVODE's absolute tolerance on q is 1e-10.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "scara_kin.h"
#include "scara_sim.h"
#include "support.h"
#include "unity.h"

#define SIM_ENERGY_REL 1e-6
#define SIM_REST_TOL   1e-12
#define SIM_HOLD_TOL   1e-9

void setUp(void)
{
}
void tearDown(void)
{
}

#define N_SAMP 400
#define PERIOD 1e-3
static double volts_buf[3][N_SAMP];

/* A chirp of a few volts on every joint: moves the arm back and forth through zero speed. */
static void fill_chirp(unsigned n, double amp)
{
    for (unsigned j = 0; j < n; ++j)
    {
        for (unsigned k = 0; k < N_SAMP; ++k)
        {
            double t = k * PERIOD;
            volts_buf[j][k] = amp * sin(2 * 3.14159265358979323846 * (2.0 + 10.0 * t) * t + j);
        }
    }
}

static scara_sim_drive_t drive_of(unsigned n)
{
    scara_sim_drive_t d = {{volts_buf[0], volts_buf[1], volts_buf[2]}, n, N_SAMP, PERIOD};
    return d;
}

static void start_q(const scara_robot_t *rb, scara_real_t q[3])
{
    q[0] = 0.3;
    q[1] = 1.2;
    q[2] = rb->n_joints == 3 ? 0.2 : 0.0;
}

static double energy_scale(const scara_sim_point_t *p)
{
    return fabs(p->e_in) + fabs(p->e_copper) + fabs(p->e_friction) + fabs(p->e_contact) + fabs(p->e_kin) +
           fabs(p->e_pot) + fabs(p->e_ind);
}

static void test_sim_ShouldBalanceEnergyForTheThesisArm(void)
{
    scara_robot_t rb;
    scara_motor_t m[3];
    fixture_thesis_robot(&rb, m);
    rb.contact = SCARA_CONTACT_COULOMB;
    rb.mu = 0.2;
    rb.fn = 5.0; /* more contact than the task so that its term is visible */
    rb.eps_t = 1e-3;
    fill_chirp(2, 6.0);
    scara_sim_drive_t d = drive_of(2);
    scara_sim_opts_t o;
    scara_sim_opts_default(&o);
    o.settle_time = 0.2;
    scara_real_t q0[3], i0[3] = {0};
    start_q(&rb, q0);
    scara_sim_result_t res;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_sim_run(&rb, m, q0, i0, &d, &o, NULL, NULL, &res));
    const scara_sim_point_t *p = &res.end_motion;
    TEST_ASSERT_TRUE(p->e_contact > 1e-3 * energy_scale(p));
    TEST_ASSERT_TRUE(p->e_friction > 1e-3 * energy_scale(p));
    TEST_ASSERT_TRUE(p->e_kin > 1e-4 * energy_scale(p)); /* still moving at t_f */
    double r = scara_sim_energy_residual(&res.start, p);
    TEST_ASSERT_TRUE(fabs(r) <= SIM_ENERGY_REL * energy_scale(p));
    r = scara_sim_energy_residual(&res.start, &res.end_settle);
    TEST_ASSERT_TRUE(fabs(r) <= SIM_ENERGY_REL * energy_scale(&res.end_settle));
}

static void test_sim_ShouldBalanceEnergyForTheRrpArmWithGravityAndLinearHold(void)
{
    scara_robot_t rb;
    scara_motor_t m[3];
    fixture_rrp_robot(&rb, m);
    fill_chirp(3, 3.0);
    scara_real_t q0[3], i0[3];
    start_q(&rb, q0);
    scara_sim_rest_current(&rb, m, q0, i0);
    for (unsigned k = 0; k < N_SAMP; ++k)
    {
        volts_buf[2][k] += m[2].r * i0[2]; /* chirp about the holding voltage */
    }
    scara_sim_drive_t d = drive_of(3);
    scara_sim_opts_t o;
    scara_sim_opts_default(&o);
    o.hold = SCARA_SIM_HOLD_LINEAR;
    o.settle[0] = o.settle[1] = o.settle[2] = SCARA_SIM_SETTLE_HOLD_LAST;
    scara_sim_result_t res;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_sim_run(&rb, m, q0, i0, &d, &o, NULL, NULL, &res));
    const scara_sim_point_t *p = &res.end_settle;
    TEST_ASSERT_TRUE(fabs(p->e_pot - res.start.e_pot) > 1e-3 * energy_scale(p));
    TEST_ASSERT_TRUE(fabs(scara_sim_energy_residual(&res.start, p)) <= SIM_ENERGY_REL * energy_scale(p));
}

static void test_sim_ShouldBalanceEnergyWithAnAlgebraicCurrent(void)
{
    scara_robot_t rb;
    scara_motor_t m[3];
    fixture_thesis_robot(&rb, m);
    m[1].l = 0; /* joint 2 has no inductance: I = (U - Kb N qd) / R */
    fill_chirp(2, 6.0);
    scara_sim_drive_t d = drive_of(2);
    scara_sim_opts_t o;
    scara_sim_opts_default(&o);
    scara_real_t q0[3], i0[3] = {0};
    start_q(&rb, q0);
    scara_sim_result_t res;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_sim_run(&rb, m, q0, i0, &d, &o, NULL, NULL, &res));
    const scara_sim_point_t *p = &res.end_motion;
    double expect = (p->u[1] - m[1].kb * m[1].gear * p->qd[1]) / m[1].r;
    TEST_ASSERT_TRUE(test_close(expect, p->i[1], 1e-12, 1e-3));
    TEST_ASSERT_TRUE(p->e_ind == 0.5 * m[0].l * p->i[0] * p->i[0]); /* joint 2 stores nothing */
    TEST_ASSERT_TRUE(fabs(scara_sim_energy_residual(&res.start, p)) <= SIM_ENERGY_REL * energy_scale(p));
}

static void test_sim_ShouldStayAtRestWithZeroVoltage(void)
{
    scara_robot_t rb;
    scara_motor_t m[3];
    fixture_thesis_robot(&rb, m);
    memset(volts_buf, 0, sizeof volts_buf);
    scara_sim_drive_t d = drive_of(2);
    scara_sim_opts_t o;
    scara_sim_opts_default(&o);
    scara_real_t q0[3], i0[3] = {0};
    start_q(&rb, q0);
    scara_sim_result_t res;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_sim_run(&rb, m, q0, i0, &d, &o, NULL, NULL, &res));
    for (int j = 0; j < 2; ++j)
    {
        TEST_ASSERT_TRUE(fabs(res.end_settle.q[j] - q0[j]) <= SIM_REST_TOL);
    }
    TEST_ASSERT_EQUAL_INT(0, (int)res.stats.restarts); /* nothing changes: no restart */
}

static void test_sim_ShouldHoldAGravityAxisWithTheRestCurrent(void)
{
    scara_robot_t rb;
    scara_motor_t m[3];
    fixture_rrp_robot(&rb, m);
    scara_real_t q0[3], i0[3];
    start_q(&rb, q0);
    scara_sim_rest_current(&rb, m, q0, i0);
    TEST_ASSERT_TRUE(i0[2] < 0); /* G3 = -m3 g: the motor pulls up (d is positive down) */
    for (unsigned j = 0; j < 3; ++j)
    {
        for (unsigned k = 0; k < N_SAMP; ++k)
        {
            volts_buf[j][k] = m[j].r * i0[j];
        }
    }
    scara_sim_drive_t d = drive_of(3);
    scara_sim_opts_t o;
    scara_sim_opts_default(&o);
    o.settle[0] = o.settle[1] = o.settle[2] = SCARA_SIM_SETTLE_HOLD_LAST;
    scara_sim_result_t res;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_sim_run(&rb, m, q0, i0, &d, &o, NULL, NULL, &res));
    TEST_ASSERT_TRUE(fabs(res.end_settle.q[2] - q0[2]) <= SIM_HOLD_TOL);
    /* and with 0 V after the table, as the drive does, it falls (d grows) */
    o.settle[0] = o.settle[1] = o.settle[2] = SCARA_SIM_SETTLE_ZERO;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_sim_run(&rb, m, q0, i0, &d, &o, NULL, NULL, &res));
    TEST_ASSERT_TRUE(fabs(res.end_motion.q[2] - q0[2]) <= SIM_HOLD_TOL);
    TEST_ASSERT_TRUE(res.end_settle.q[2] - q0[2] > 1e-3);
}

/* The zero-order hold: sample k applies from k T on; output points at every boundary, and
 * every period during the settle phase (interpolated, not boundaries). */
typedef struct
{
    int bad;
    unsigned count;
} zoh_check_t;

static int check_zoh(const scara_sim_point_t *p, void *user)
{
    zoh_check_t *c = user;
    long k = lround(p->t / PERIOD);
    if (fabs(p->t - k * PERIOD) > 1e-12 || (k <= N_SAMP && !p->boundary))
    {
        c->bad++;
    }
    double want = k < N_SAMP ? volts_buf[0][k] : 0.0;
    double want_left = k == 0 ? 0.0 : k <= N_SAMP ? volts_buf[0][k - 1] : 0.0;
    if (p->u[0] != want || p->u_left[0] != want_left)
    {
        c->bad++;
    }
    c->count++;
    return 0;
}

static void test_sim_ShouldPlaySampleKFromKTAndZeroAfterTheTable(void)
{
    scara_robot_t rb;
    scara_motor_t m[3];
    fixture_thesis_robot(&rb, m);
    fill_chirp(2, 5.0);
    scara_sim_drive_t d = drive_of(2);
    scara_sim_opts_t o;
    scara_sim_opts_default(&o);
    o.settle_time = 20 * PERIOD;
    scara_real_t q0[3], i0[3] = {0};
    start_q(&rb, q0);
    scara_sim_result_t res;
    zoh_check_t c = {0, 0};
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_sim_run(&rb, m, q0, i0, &d, &o, check_zoh, &c, &res));
    TEST_ASSERT_EQUAL_INT(0, c.bad);
    TEST_ASSERT_EQUAL_UINT(N_SAMP + 20 + 1, c.count);
    TEST_ASSERT_EQUAL_DOUBLE(N_SAMP * PERIOD, res.end_motion.t);
    TEST_ASSERT_EQUAL_INT(SCARA_SIM_PHASE_MOTION, res.end_motion.phase);
}

static void test_sim_ShouldReportACvodeFailureWithItsFlagName(void)
{
    scara_robot_t rb;
    scara_motor_t m[3];
    fixture_thesis_robot(&rb, m);
    fill_chirp(2, 5.0);
    scara_sim_drive_t d = drive_of(2);
    scara_sim_opts_t o;
    scara_sim_opts_default(&o);
    o.max_steps = 1;
    scara_real_t q0[3], i0[3] = {0};
    start_q(&rb, q0);
    scara_sim_result_t res;
    TEST_ASSERT_EQUAL_INT(SCARA_E_NOT_CONVERGED, scara_sim_run(&rb, m, q0, i0, &d, &o, NULL, NULL, &res));
    TEST_ASSERT_EQUAL_STRING("CV_TOO_MUCH_WORK", res.cvode_flag_name);
    TEST_ASSERT_EQUAL_STRING("CVode", res.failed_call);
    TEST_ASSERT_TRUE(strlen(res.message) > 0);
}

static void test_sim_ShouldRefuseBadArguments(void)
{
    scara_robot_t rb;
    scara_motor_t m[3];
    fixture_thesis_robot(&rb, m);
    fill_chirp(2, 5.0);
    scara_sim_drive_t d = drive_of(3); /* the robot has 2 joints */
    scara_sim_opts_t o;
    scara_sim_opts_default(&o);
    scara_real_t q0[3], i0[3] = {0};
    start_q(&rb, q0);
    scara_sim_result_t res;
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_sim_run(&rb, m, q0, i0, &d, &o, NULL, NULL, &res));
    d = drive_of(2);
    volts_buf[1][7] = NAN;
    TEST_ASSERT_EQUAL_INT(SCARA_E_NONFINITE, scara_sim_run(&rb, m, q0, i0, &d, &o, NULL, NULL, &res));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_sim_run(NULL, m, q0, i0, &d, &o, NULL, NULL, &res));
}

static void test_sim_ShouldFindTheNearestPointOfThePath(void)
{
    scara_path_t path;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_path_init_spiral(&path, 3.490658503988659, 1));
    for (int k = 1; k < 20; ++k)
    {
        double g = 3.49 * k / 20.0;
        scara_real_t r[SCARA_PATH_ORDERS][3];
        scara_path_eval(&path, g, r);
        double len = hypot(r[1][0], r[1][1]);
        double nx = -r[1][1] / len, ny = r[1][0] / len, off = 1e-4 * (k % 2 ? 1 : -1);
        double p[3] = {r[0][0] + off * nx, r[0][1] + off * ny, 0};
        double guess = g + 0.02; /* start off the foot point, as a moving tip does */
        double dist = scara_sim_path_nearest(&path, 1, p, &guess);
        TEST_ASSERT_DOUBLE_WITHIN(1e-12, 1e-4, dist);
        TEST_ASSERT_DOUBLE_WITHIN(1e-9, g, guess);
    }
    /* beyond the end: the end point is nearest */
    double gf = path.gamma_f, guess = gf - 0.01;
    scara_real_t r[SCARA_PATH_ORDERS][3];
    scara_path_eval(&path, gf + 0.05, r);
    double p[3] = {r[0][0], r[0][1], 0};
    (void)scara_sim_path_nearest(&path, 1, p, &guess);
    TEST_ASSERT_EQUAL_DOUBLE(gf, guess);
}

static void test_sim_ShouldParseAndApplyPerturbations(void)
{
    scara_sim_perturb_t p;
    char err[200];
    TEST_ASSERT_EQUAL_INT(
        SCARA_OK, scara_sim_perturb_parse("inertia=+10%,friction=-20%,R=+5%,Kt=-5%", &p, err, sizeof err));
    TEST_ASSERT_DOUBLE_WITHIN(1e-15, 0.1, p.inertia);
    TEST_ASSERT_DOUBLE_WITHIN(1e-15, -0.2, p.friction);
    TEST_ASSERT_DOUBLE_WITHIN(1e-15, 0.05, p.r);
    TEST_ASSERT_DOUBLE_WITHIN(1e-15, -0.05, p.kt);
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_sim_perturb_parse("", &p, err, sizeof err));
    TEST_ASSERT_EQUAL_DOUBLE(0.0, p.inertia);
    const char *bad[] = {"inertia=10", "mass=+1%", "R=+5%,", "R=+5%;L=1%", "R=-100%", "R=abc%"};
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; ++k)
    {
        TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, scara_sim_perturb_parse(bad[k], &p, err, sizeof err));
        TEST_ASSERT_TRUE(strlen(err) > 0);
    }
    scara_robot_t rb;
    scara_motor_t m[3];
    fixture_thesis_robot(&rb, m);
    double zz1r = rb.zz1r, fs = rb.fs[0], kb = m[1].kb, kt = m[1].kt;
    TEST_ASSERT_EQUAL_INT(SCARA_OK,
                          scara_sim_perturb_parse("inertia=+10%,friction=-20%,Km=+5%", &p, err, sizeof err));
    scara_sim_perturb_apply(&p, &rb, m);
    TEST_ASSERT_DOUBLE_WITHIN(1e-12, 1.1 * zz1r, rb.zz1r);
    TEST_ASSERT_DOUBLE_WITHIN(1e-12, 0.8 * fs, rb.fs[0]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-12, 1.05 * kb, m[1].kb);
    TEST_ASSERT_DOUBLE_WITHIN(1e-12, 1.05 * kt, m[1].kt);
}

/* The stepping API, one sample a step, is the same integration as scara_sim_run (same restarts,
 * same stop times): the two agree to rounding, far below the integrator's tolerance. */
typedef struct
{
    scara_sim_point_t pts[N_SAMP + 1];
    unsigned n;
} run_points_t;

static int keep_boundaries(const scara_sim_point_t *p, void *user)
{
    run_points_t *r = user;
    if (p->boundary && p->phase == SCARA_SIM_PHASE_MOTION && r->n <= N_SAMP)
    {
        r->pts[r->n++] = *p;
    }
    return 0;
}

static void test_sim_stepper_ShouldReproduceTheRunSampleBySample(void)
{
    scara_robot_t rb;
    scara_motor_t m[3];
    fixture_thesis_robot(&rb, m);
    fill_chirp(2, 6.0);
    scara_sim_drive_t d = drive_of(2);
    scara_sim_opts_t o;
    scara_sim_opts_default(&o);
    o.settle_time = 0.0;
    scara_real_t q0[3], i0[3] = {0};
    start_q(&rb, q0);
    static run_points_t ref;
    ref.n = 0;
    static scara_sim_result_t res;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_sim_run(&rb, m, q0, i0, &d, &o, keep_boundaries, &ref, &res));
    TEST_ASSERT_EQUAL_UINT(N_SAMP + 1u, ref.n);
    scara_sim_stepper_t *st = NULL;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_sim_stepper_create(&rb, m, q0, i0, &o, &st));
    double worst = 0.0;
    for (unsigned k = 0; k < N_SAMP; ++k)
    {
        const double u[2] = {volts_buf[0][k], volts_buf[1][k]};
        scara_sim_point_t p;
        TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_sim_stepper_point(st, u, &p));
        TEST_ASSERT_EQUAL_DOUBLE(ref.pts[k].t, p.t);
        for (unsigned j = 0; j < 2u; ++j)
        {
            worst = fmax(worst, fabs(p.q[j] - ref.pts[k].q[j]));
            TEST_ASSERT_EQUAL_DOUBLE(ref.pts[k].u[j], p.u[j]);
            TEST_ASSERT_EQUAL_DOUBLE(ref.pts[k].u_left[j], p.u_left[j]);
            TEST_ASSERT_DOUBLE_WITHIN(1e-9, ref.pts[k].di_left[j], p.di_left[j]);
        }
        TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_sim_stepper_step(st, u, (k + 1) * PERIOD, NULL));
    }
    /* same steps and restarts: identical up to rounding (1e-12 rad is 100x below atol_q) */
    TEST_ASSERT_TRUE(worst <= 1e-12);
    scara_sim_stats_t stats;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_sim_stepper_stats(st, &stats));
    TEST_ASSERT_EQUAL_INT32((int32_t)res.stats.restarts, (int32_t)stats.restarts);
    scara_sim_point_t end;
    const double u_last[2] = {volts_buf[0][N_SAMP - 1], volts_buf[1][N_SAMP - 1]};
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_sim_stepper_point(st, u_last, &end));
    TEST_ASSERT_DOUBLE_WITHIN(SIM_ENERGY_REL * energy_scale(&end), 0.0,
                              scara_sim_energy_residual(&ref.pts[0], &end));
    /* refusals */
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_sim_stepper_step(st, u_last, end.t, NULL));
    const double bad[2] = {NAN, 0.0};
    TEST_ASSERT_EQUAL_INT(SCARA_E_NONFINITE, scara_sim_stepper_step(st, bad, end.t + PERIOD, NULL));
    scara_sim_stepper_free(st);
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_sim_stepper_create(&rb, m, q0, i0, &o, NULL));
    o.rtol = 0.0;
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_sim_stepper_create(&rb, m, q0, i0, &o, &st));
    TEST_ASSERT_NULL(st);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_sim_ShouldBalanceEnergyForTheThesisArm);
    RUN_TEST(test_sim_ShouldBalanceEnergyForTheRrpArmWithGravityAndLinearHold);
    RUN_TEST(test_sim_ShouldBalanceEnergyWithAnAlgebraicCurrent);
    RUN_TEST(test_sim_ShouldStayAtRestWithZeroVoltage);
    RUN_TEST(test_sim_ShouldHoldAGravityAxisWithTheRestCurrent);
    RUN_TEST(test_sim_ShouldPlaySampleKFromKTAndZeroAfterTheTable);
    RUN_TEST(test_sim_ShouldReportACvodeFailureWithItsFlagName);
    RUN_TEST(test_sim_ShouldRefuseBadArguments);
    RUN_TEST(test_sim_ShouldFindTheNearestPointOfThePath);
    RUN_TEST(test_sim_ShouldParseAndApplyPerturbations);
    RUN_TEST(test_sim_stepper_ShouldReproduceTheRunSampleBySample);
    return UNITY_END();
}
