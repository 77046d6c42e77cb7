/* test_fw_loop.c: the drive's closed loop (firmware/core/scara_ctrl.[ch], version-2 playback
 * in scara_drive.c).
 *
 * The controller's step and ramp responses are compared with closed forms of its transfer
 * function C(z) = Kp + Ki T / (1 - z^-1) + Kd (1 - a) / T (1 - z^-1) / (1 - a z^-1), derived
 * by hand in double precision, and the drive's closed loop (delay, plant, controller) with the
 * closed-loop transfer function built here by polynomial arithmetic from C(z), the tick of
 * delay and the exact ZOH model of a double integrator. Tolerances are relative to single
 * precision: the drive computes in float (2^-24 = 6e-8 per operation), so a few hundred
 * operations stay within 1e-5.
 */
#include <math.h>
#include <string.h>

#include "fw_fake_port.h"
#include "scara_crc32c.h"
#include "scara_ctrl.h"
#include "scara_drive.h"
#include "scara_proto.h"
#include "scara_vtab.h"
#include "unity.h"

#define T_S       1e-3
#define FLOAT_TOL 1e-5 /* relative: float arithmetic over a few hundred steps */

void setUp(void);
void tearDown(void);
void setUp(void)
{
}
void tearDown(void)
{
}

/* ---- the controller alone ------------------------------------------------------------------- */

static scara_ctrl_gains_t gains(double kp, double ki, double kd, double tau, double u_sat)
{
    scara_ctrl_gains_t g;
    TEST_ASSERT_TRUE(
        scara_ctrl_init(&g, (float)kp, (float)ki, (float)kd, (float)tau, (float)T_S, (float)u_sat));
    return g;
}

static void assert_close(double want, double got, double scale, const char *what)
{
    if (!(fabs(want - got) <= FLOAT_TOL * scale))
    {
        char msg[160];
        snprintf(msg, sizeof msg, "%s: want %.9g, got %.9g", what, want, got);
        TEST_FAIL_MESSAGE(msg);
    }
}

static void test_ctrl_step_ShouldFollowTheTransferFunction(void)
{
    const double kp = 40.0, ki = 300.0, kd = 0.8, tau = 4e-4, E = 0.01;
    const double a = tau / (tau + T_S);
    scara_ctrl_gains_t g = gains(kp, ki, kd, tau, 1e9);
    scara_ctrl_state_t s;
    scara_ctrl_reset(&s);
    for (int k = 0; k < 300; k++)
    {
        /* step: P = Kp E, I = Ki T E (k + 1), D = Kd (1 - a) / T E a^k */
        const double want = kp * E + ki * T_S * E * (k + 1) + kd * (1.0 - a) / T_S * E * pow(a, k);
        const float got = scara_ctrl_step(&g, &s, (float)E, 0.0f, NULL);
        assert_close(want, got, fabs(want) + kd / T_S * E, "step");
    }
}

static void test_ctrl_ramp_ShouldFollowTheTransferFunction(void)
{
    const double kp = 25.0, ki = 120.0, kd = 0.5, tau = 1e-3, r = 1e-4;
    const double a = tau / (tau + T_S);
    scara_ctrl_gains_t g = gains(kp, ki, kd, tau, 1e9);
    scara_ctrl_state_t s;
    scara_ctrl_reset(&s);
    for (int k = 0; k < 300; k++)
    {
        /* ramp e_k = r k: P = Kp r k, I = Ki T r k (k + 1) / 2, D = Kd r (1 - a^k) / T */
        const double want = kp * r * k + ki * T_S * r * k * (k + 1) / 2.0 + kd * r * (1.0 - pow(a, k)) / T_S;
        const float got = scara_ctrl_step(&g, &s, (float)(r * k), 0.0f, NULL);
        assert_close(want, got, fabs(want) + 1.0, "ramp");
    }
}

static void test_ctrl_ShouldAddTheFeedForwardAndDifferenceWithoutFilter(void)
{
    scara_ctrl_gains_t g = gains(10.0, 0.0, 0.2, 0.0, 100.0);
    scara_ctrl_state_t s;
    scara_ctrl_reset(&s);
    /* tau_d = 0: D = Kd (e_k - e_{k-1}) / T, no memory */
    float u = scara_ctrl_step(&g, &s, 0.01f, 1.5f, NULL);
    assert_close(1.5 + 10.0 * 0.01 + 0.2 * 0.01 / T_S, u, 5.0, "first");
    u = scara_ctrl_step(&g, &s, 0.01f, -0.5f, NULL);
    assert_close(-0.5 + 10.0 * 0.01, u, 5.0, "second");
}

static void test_ctrl_ShouldNeverExceedTheLimit(void)
{
    uint32_t rng = 1u;
    for (int seed = 0; seed < 50; seed++)
    {
        scara_ctrl_gains_t g = gains(1e4, 1e5, 100.0, 5e-4, 20.0);
        scara_ctrl_state_t s;
        scara_ctrl_reset(&s);
        for (int k = 0; k < 2000; k++)
        {
            rng = rng * 1664525u + 1013904223u;
            const float e = ((float)(rng >> 8) / 16777216.0f - 0.5f) * 0.02f;
            const float ff = ((float)(rng & 0xFFu) - 128.0f) * 0.2f; /* up to +-25.6 V */
            bool sat = false;
            const float u = scara_ctrl_step(&g, &s, e, ff, &sat);
            TEST_ASSERT_TRUE(u <= 20.0f && u >= -20.0f);
            TEST_ASSERT_TRUE(sat == (fabsf(u) == 20.0f) || !sat);
            TEST_ASSERT_TRUE(fabsf(s.integ) <= 20.0f);
        }
    }
}

/* Anti-windup: saturated for a long time, the output must leave the limit as soon as the error
 * reverses, where a free integrator would keep it saturated for ~ (time saturated) more. */
static void test_ctrl_antiwindup_ShouldLeaveSaturationAtOnce(void)
{
    const double kp = 100.0, ki = 2000.0, u_sat = 10.0;
    scara_ctrl_gains_t g = gains(kp, ki, 0.0, 0.0, u_sat);
    scara_ctrl_state_t s;
    scara_ctrl_reset(&s);
    bool sat = false;
    float u = 0.0f;
    for (int k = 0; k < 500; k++)
    {
        u = scara_ctrl_step(&g, &s, 0.2f, 0.0f, &sat); /* Kp e alone is 20 V: saturated */
        TEST_ASSERT_TRUE(sat);
        TEST_ASSERT_EQUAL_FLOAT(10.0f, u);
    }
    TEST_ASSERT_EQUAL_FLOAT(0.0f, s.integ); /* it never started to integrate */
    /* a free integrator would now hold Ki T e 500 = 200 V */
    u = scara_ctrl_step(&g, &s, -0.01f, 0.0f, &sat);
    TEST_ASSERT_FALSE(sat);
    assert_close(kp * -0.01 + ki * T_S * -0.01, u, 1.0, "after saturation");
}

static void test_ctrl_init_ShouldRefuseBadValues(void)
{
    scara_ctrl_gains_t g;
    TEST_ASSERT_FALSE(scara_ctrl_init(&g, -1.0f, 0, 0, 0, 1e-3f, 1.0f));
    TEST_ASSERT_FALSE(scara_ctrl_init(&g, 1.0f, -1e-9f, 0, 0, 1e-3f, 1.0f));
    TEST_ASSERT_FALSE(scara_ctrl_init(&g, 1.0f, 0, 0, -1e-4f, 1e-3f, 1.0f));
    TEST_ASSERT_FALSE(scara_ctrl_init(&g, 1.0f, 0, (float)NAN, 0, 1e-3f, 1.0f));
    TEST_ASSERT_FALSE(scara_ctrl_init(&g, (float)INFINITY, 0, 0, 0, 1e-3f, 1.0f));
    TEST_ASSERT_FALSE(scara_ctrl_init(&g, 1.0f, 0, 0, 0, 0.0f, 1.0f));
    TEST_ASSERT_FALSE(scara_ctrl_init(&g, 1.0f, 0, 0, 0, 1e-3f, 0.0f));
    TEST_ASSERT_FALSE(scara_ctrl_init(NULL, 1.0f, 0, 0, 0, 1e-3f, 1.0f));
}

/* ---- the drive with a simulated plant ------------------------------------------------------- */

/* The plant: a double integrator qdd = g_acc (U - u_dist), integrated exactly over each tick
 * with U held (ZOH), and an encoder of counts_per_rev counts per motor turn on a gear. */
typedef struct
{
    double q, v;   /* rad, rad/s */
    double g_acc;  /* rad/s^2 per V */
    double u_dist; /* V: a constant load (gravity), or 0 */
    double u;      /* the voltage being applied */
    double scale;  /* rad per count */
    bool encoder_broken;
    bool frozen; /* a plant that does not move (following error) */
} plant_t;

static plant_t plant;
static scara_drive_t drv;
static uint32_t clk;
static unsigned nonzero_outside;
static scara_frame_t last_done;
static bool done_seen;
static uint16_t emcy_code;

static bool p_send(void *u, const scara_frame_t *f)
{
    (void)u;
    if ((f->id & 0x780u) == SCARA_PROTO_FN_STATUS && f->data[0] == SCARA_KIND_DONE)
    {
        last_done = *f;
        done_seen = true;
    }
    if ((f->id & 0x780u) == SCARA_PROTO_FN_EMCY)
    {
        emcy_code = (uint16_t)(f->data[0] | (f->data[1] << 8));
    }
    return true;
}

static void p_out(void *u, int16_t s, int32_t uv)
{
    (void)u;
    (void)s;
    plant.u = (double)uv * 1e-6;
    const scara_drive_state_t st = scara_drive_state(&drv);
    if (uv != 0 && st != SCARA_DRV_RUNNING && st != SCARA_DRV_FAULT)
    {
        nonzero_outside++;
    }
}

static bool p_enc(void *u, int32_t *counts)
{
    (void)u;
    if (plant.encoder_broken)
    {
        return false;
    }
    *counts = (int32_t)floor(plant.q / plant.scale); /* the port contract: a counter's floor */
    return true;
}

static void plant_step(void)
{
    if (plant.frozen)
    {
        return;
    }
    const double acc = plant.g_acc * (plant.u - plant.u_dist);
    plant.q += plant.v * T_S + 0.5 * acc * T_S * T_S;
    plant.v += acc * T_S;
}

static uint8_t host_seq;

/* The host run token: heartbeats, ARM and START carry it (protocol README, "ARM"). */
#define RUN_TOKEN 0x2A01u

static void host_hb(void)
{
    fake_host_hb(&drv, host_seq++, RUN_TOKEN);
}

static void ctrl_op(uint8_t opcode, uint32_t arg)
{
    scara_proto_ctrl_t c;
    memset(&c, 0, sizeof c);
    c.opcode = opcode;
    c.arm_crc = arg;
    c.arm_token = RUN_TOKEN;
    c.start_token = RUN_TOKEN; /* START's arg is unused: the token is the run's */
    c.start_delay_us = 1000u;  /* one tick */
    fake_ctrl(&drv, opcode == SCARA_OP_START ? SCARA_PROTO_ID_CTRL_ALL : SCARA_PROTO_FN_CTRL | 1u, &c);
}

/* One tick at the drive, then the plant over the tick; the host heartbeat every 20 ticks while
 * host_alive. */
static bool host_alive = true;
static unsigned ticks_run;

static void run_ticks(unsigned n)
{
    for (unsigned i = 0; i < n; i++)
    {
        clk += 1000u;
        if (host_alive && (ticks_run % 20u) == 0u)
        {
            host_hb();
        }
        scara_drive_tick(&drv);
        plant_step();
        ticks_run++;
    }
}

static void drive_up(bool with_encoder)
{
    scara_drive_config_t cfg;
    scara_drive_port_t port = {.user = &clk,
                               .now_us = fake_now_us,
                               .send = p_send,
                               .output = p_out,
                               .align_tick = NULL,
                               .encoder = with_encoder ? p_enc : NULL,
                               .counts_per_rev = 1u << 20,
                               .gear = 1000.0f};
    scara_drive_default_config(&cfg, 1);
    clk = 3000000u;
    nonzero_outside = 0;
    done_seen = false;
    emcy_code = 0;
    host_alive = true;
    ticks_run = 0;
    memset(&plant, 0, sizeof plant);
    plant.g_acc = 1000.0;
    plant.scale = 6.283185307179586 / ((double)(1u << 20) * 1000.0); /* 6e-9 rad a count */
    TEST_ASSERT_TRUE(scara_drive_init(&drv, &cfg, &port));
    run_ticks(2);
}

#define NMAX 4000u
static int16_t u_ff[NMAX];
static int32_t q_ref[NMAX];
static uint8_t table[192u + 4u * NMAX + 4u];
static size_t table_len;
static scara_vtab_header_t th;

/* A version-2 table of n samples: u_ff = u_hold, q_ref[k] = qr(k) in 0.1-urad LSB; gains as given. */
#define Q_LSB 1e-7
static void make_table(uint32_t n, double (*qr)(uint32_t), double kp, double ki, double kd, double tau,
                       uint8_t safe, int16_t u_hold, double e_max)
{
    for (uint32_t k = 0; k < n; k++)
    {
        u_ff[k] = u_hold; /* the feed-forward carries the known load (gravity) throughout */
        q_ref[k] = (int32_t)lround(qr(k) / Q_LSB);
    }
    memset(&th, 0, sizeof th);
    th.n_joints = 1;
    th.n_samples = n;
    th.period_ns = 1000000u;
    th.lsb_uv[0] = 1000u;
    th.loop[0] = (scara_vtab_loop_t){.q_lsb_p = 100000u,
                                     .q0 = 0,
                                     .u_sat_uv = 20000000u,
                                     .u_hold = u_hold,
                                     .safe_state = safe,
                                     .kp = (float)kp,
                                     .ki = (float)ki,
                                     .kd = (float)kd,
                                     .tau_d = (float)tau,
                                     .e_max = (float)e_max};
    const int16_t *const u[] = {u_ff};
    const int32_t *const q[] = {q_ref};
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_write_v2(&th, u, q, table, sizeof table, &table_len));
}

static void load_and_start(void)
{
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_drive_load_table(&drv, table, table_len));
    TEST_ASSERT_EQUAL(SCARA_DRV_LOADED, scara_drive_state(&drv));
    host_hb();
    ctrl_op(SCARA_OP_ARM, th.joint_crc[0]);
    TEST_ASSERT_EQUAL(SCARA_DRV_ARMED, scara_drive_state(&drv));
    ctrl_op(SCARA_OP_START, 7u);
    TEST_ASSERT_EQUAL(SCARA_DRV_RUNNING, scara_drive_state(&drv));
}

/* ---- polynomials in z^-1 for the reference closed loop ---- */

typedef struct
{
    double c[8];
    int n; /* degree + 1 */
} poly_t;

static poly_t pmul(poly_t a, poly_t b)
{
    poly_t r;
    memset(&r, 0, sizeof r);
    r.n = a.n + b.n - 1;
    for (int i = 0; i < a.n; i++)
    {
        for (int j = 0; j < b.n; j++)
        {
            r.c[i + j] += a.c[i] * b.c[j];
        }
    }
    return r;
}

static poly_t padd(poly_t a, poly_t b)
{
    poly_t r;
    memset(&r, 0, sizeof r);
    r.n = a.n > b.n ? a.n : b.n;
    for (int i = 0; i < r.n; i++)
    {
        r.c[i] = (i < a.n ? a.c[i] : 0.0) + (i < b.n ? b.c[i] : 0.0);
    }
    return r;
}

static poly_t p2(double c0, double c1)
{
    poly_t r = {{c0, c1}, 2};
    return r;
}

static poly_t p3(double c0, double c1, double c2)
{
    poly_t r = {{c0, c1, c2}, 3};
    return r;
}

/* Q/R = z^-1 C P / (1 + z^-1 C P), C = Cn/Cd, P = Pn/Pd: num = z^-1 Cn Pn, den = Cd Pd + num. */
static void closed_loop(double kp, double ki, double kd, double tau, double g_acc, poly_t *num, poly_t *den)
{
    const double a = tau / (tau + T_S), c = kd * (1.0 - a) / T_S;
    poly_t cd = pmul(p2(1.0, -1.0), p2(1.0, -a));
    poly_t cn = padd(padd(pmul(p2(kp, -kp), p2(1.0, -a)), p2(ki * T_S, -ki * T_S * a)), p3(c, -2.0 * c, c));
    /* exact ZOH double integrator: (g T^2 / 2) (z^-1 + z^-2) / (1 - z^-1)^2 */
    poly_t pn = p3(0.0, 0.5 * g_acc * T_S * T_S, 0.5 * g_acc * T_S * T_S);
    poly_t pd = p3(1.0, -2.0, 1.0);
    *num = pmul(p2(0.0, 1.0), pmul(cn, pn));
    *den = padd(pmul(cd, pd), *num);
}

/* y = num/den applied to x (zero initial state), den.c[0] = 1. */
static void filter(const poly_t *num, const poly_t *den, const double *x, double *y, unsigned n)
{
    for (unsigned k = 0; k < n; k++)
    {
        double s = 0.0;
        for (int i = 0; i < num->n; i++)
        {
            s += (k >= (unsigned)i) ? num->c[i] * x[k - (unsigned)i] : 0.0;
        }
        for (int i = 1; i < den->n; i++)
        {
            s -= (k >= (unsigned)i) ? den->c[i] * y[k - (unsigned)i] : 0.0;
        }
        y[k] = s / den->c[0];
    }
}

static double step_ref(uint32_t k)
{
    (void)k;
    return 1e-3; /* r[0] = q0 = 0, r[k >= 1] = 1 mrad: a step at tick 1 */
}

static double ramp_ref(uint32_t k)
{
    return 2e-6 * (double)(k + 1u); /* r[k] = 2 urad k: a ramp of 2 mrad/s */
}

static void check_loop_against_transfer_function(double (*qr)(uint32_t), double scale)
{
    const double kp = 8.0, ki = 40.0, kd = 0.15, tau = 3e-4;
    const unsigned n = 600;
    drive_up(true);
    make_table(n, qr, kp, ki, kd, tau, SCARA_VTAB_SAFE_COAST, 0, 1.0);
    load_and_start();
    static double r[700], want[700], got[700];
    poly_t num, den;
    closed_loop(kp, ki, kd, tau, plant.g_acc, &num, &den);
    r[0] = 0.0;
    for (unsigned k = 1; k < n; k++)
    {
        r[k] = (double)q_ref[k - 1] * Q_LSB;
    }
    filter(&num, &den, r, want, n);
    for (unsigned k = 0; k < n; k++)
    {
        got[k] = plant.q; /* q(k T), what the drive measures at tick k */
        run_ticks(1);
    }
    double worst = 0.0;
    for (unsigned k = 0; k < n; k++)
    {
        worst = fmax(worst, fabs(got[k] - want[k]));
    }
    printf("closed loop vs transfer function: worst |dq| %.3g rad (%.2g of the scale)\n", worst,
           worst / scale);
    for (unsigned k = 0; k < n; k++)
    {
        /* The drive computes in float and applies whole microvolts: +-0.5 uV through the
         * loop's load gain 1/Kp = 0.125 rad/V is +-6e-8 rad; float adds ~1e-5 of the scale. */
        if (!(fabs(got[k] - want[k]) <= 2e-5 * scale + 1e-7))
        {
            char msg[120];
            snprintf(msg, sizeof msg, "tick %u: q %.9g, transfer function %.9g", k, got[k], want[k]);
            TEST_FAIL_MESSAGE(msg);
        }
    }
    TEST_ASSERT_EQUAL_UINT32(0u, scara_drive_loop(&drv)->sat_ticks);
}

static void test_loop_step_ShouldMatchTheClosedLoopTransferFunction(void)
{
    check_loop_against_transfer_function(step_ref, 1e-3);
    TEST_ASSERT_DOUBLE_WITHIN(1e-6, 1e-3, plant.q); /* settled on the reference */
}

static void test_loop_ramp_ShouldMatchTheClosedLoopTransferFunction(void)
{
    check_loop_against_transfer_function(ramp_ref, 1.2e-3);
}

/* ---- hold, safe state, faults ------------------------------------------------------------- */

static double move_ref(uint32_t k)
{
    const double s = (double)k / 400.0;
    return 0.01 * (s >= 1.0 ? 1.0 : s * s * (3.0 - 2.0 * s)); /* 10 mrad in 0.4 s, then still */
}

static void test_loop_ShouldHoldTheLastReferenceAfterTheEndUntilStop(void)
{
    drive_up(true);
    plant.u_dist = 0.02; /* a load the feed-forward does not know (20 rad/s^2 here) */
    make_table(500, move_ref, 8.0, 40.0, 0.15, 3e-4, SCARA_VTAB_SAFE_COAST, 0, 0.01);
    load_and_start();
    run_ticks(500 + 1);
    TEST_ASSERT_TRUE(done_seen);
    const uint32_t played = (uint32_t)last_done.data[4] | ((uint32_t)last_done.data[5] << 8) |
                            ((uint32_t)last_done.data[6] << 16) | ((uint32_t)last_done.data[7] << 24);
    TEST_ASSERT_EQUAL_HEX32(th.joint_crc[0], played);
    TEST_ASSERT_EQUAL_HEX32(th.joint_crc[0], scara_drive_played_crc(&drv));
    run_ticks(2000); /* 2 s of hold */
    TEST_ASSERT_EQUAL(SCARA_DRV_RUNNING, scara_drive_state(&drv));
    TEST_ASSERT_TRUE(scara_drive_holding(&drv));
    TEST_ASSERT_EQUAL_UINT32(500u, scara_drive_index(&drv));
    /* the integrator has taken the load: on the reference within 4 encoder counts (the loop
     * hunts by a count or two around a quantised reading, half a count of which is the cell) */
    TEST_ASSERT_DOUBLE_WITHIN(4.0 * plant.scale, 0.01, plant.q);
    TEST_ASSERT_DOUBLE_WITHIN(1e-3, 0.02, plant.u);
    ctrl_op(SCARA_OP_STOP, 0);
    TEST_ASSERT_EQUAL(SCARA_DRV_LOADED, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_DOUBLE(0.0, plant.u);
    TEST_ASSERT_EQUAL_UINT(0u, nonzero_outside);
}

static void test_loop_ShouldHoldAGravityJointThroughAHostTimeout(void)
{
    drive_up(true);
    plant.u_dist = 0.52;
    make_table(500, move_ref, 8.0, 40.0, 0.15, 3e-4, SCARA_VTAB_SAFE_HOLD, 520, 0.01);
    load_and_start();
    run_ticks(700);
    host_alive = false; /* the host goes away during the hold */
    unsigned waited = 0;
    while (scara_drive_state(&drv) != SCARA_DRV_FAULT && waited++ < 200u)
    {
        run_ticks(1);
    }
    TEST_ASSERT_EQUAL(SCARA_DRV_FAULT, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_HEX16(SCARA_EMCY_HB_LOST, scara_drive_fault(&drv));
    const double q_fault = plant.q;
    TEST_ASSERT_DOUBLE_WITHIN(1e-5, 0.01, q_fault); /* near the end of the motion */
    run_ticks(2000);
    /* held at the position of the fault instant, not fallen: within 4 encoder counts (as above) */
    TEST_ASSERT_DOUBLE_WITHIN(4.0 * plant.scale, q_fault, plant.q);
    TEST_ASSERT_DOUBLE_WITHIN(1e-3, 0.52, plant.u);
    ctrl_op(SCARA_OP_STOP, 0); /* the host releases it */
    TEST_ASSERT_EQUAL_DOUBLE(0.0, plant.u);
    run_ticks(10);
    TEST_ASSERT_EQUAL_DOUBLE(0.0, plant.u);
    TEST_ASSERT_EQUAL(SCARA_DRV_FAULT, scara_drive_state(&drv));
}

static void test_loop_ShouldCoastAJointWithoutHoldOnAFault(void)
{
    drive_up(true);
    make_table(500, move_ref, 8.0, 40.0, 0.15, 3e-4, SCARA_VTAB_SAFE_COAST, 0, 0.01);
    load_and_start();
    run_ticks(200);
    host_alive = false;
    run_ticks(62);
    TEST_ASSERT_EQUAL(SCARA_DRV_FAULT, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_DOUBLE(0.0, plant.u);
    run_ticks(100);
    TEST_ASSERT_EQUAL_DOUBLE(0.0, plant.u);
}

static void test_loop_ShouldFaultAndCoastOnAFollowingError(void)
{
    drive_up(true);
    plant.frozen = true; /* the joint is stuck */
    make_table(500, move_ref, 8.0, 40.0, 0.15, 3e-4, SCARA_VTAB_SAFE_HOLD, 0, 1e-3);
    load_and_start();
    run_ticks(400);
    TEST_ASSERT_EQUAL(SCARA_DRV_FAULT, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_HEX16(SCARA_EMCY_FOLLOWING, scara_drive_fault(&drv));
    TEST_ASSERT_EQUAL_HEX16(SCARA_EMCY_FOLLOWING, emcy_code);
    TEST_ASSERT_EQUAL_DOUBLE(0.0, plant.u); /* a loop fault never holds */
    /* it faulted at the first tick k whose reference r[k] = q_ref[k - 1] is beyond 1 mrad */
    uint32_t k_fault = 1;
    while ((double)q_ref[k_fault - 1u] * Q_LSB <= 1e-3)
    {
        k_fault++;
    }
    TEST_ASSERT_EQUAL_UINT32(k_fault, scara_drive_index(&drv));
}

static void test_loop_ShouldFaultAndCoastWhenTheEncoderFails(void)
{
    drive_up(true);
    make_table(500, move_ref, 8.0, 40.0, 0.15, 3e-4, SCARA_VTAB_SAFE_HOLD, 0, 0.01);
    load_and_start();
    run_ticks(100);
    plant.encoder_broken = true;
    run_ticks(1);
    TEST_ASSERT_EQUAL(SCARA_DRV_FAULT, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_HEX16(SCARA_EMCY_ENCODER, scara_drive_fault(&drv));
    TEST_ASSERT_EQUAL_DOUBLE(0.0, plant.u);
}

static void test_loop_ShouldNeverApplyMoreThanUSat(void)
{
    drive_up(true);
    plant.frozen = true;
    make_table(300, move_ref, 10000.0, 0.0, 0.0, 0.0, SCARA_VTAB_SAFE_COAST, 0, 0.05);
    load_and_start();
    double peak = 0.0;
    for (int i = 0; i < 300; i++)
    {
        run_ticks(1);
        peak = fmax(peak, fabs(plant.u));
    }
    TEST_ASSERT_EQUAL(SCARA_DRV_RUNNING, scara_drive_state(&drv));
    TEST_ASSERT_DOUBLE_WITHIN(1e-6, 20.0, peak); /* 10000 V/rad * 10 mrad = 100 V, clipped */
    /* Kp e > 20 V from e > 2 mrad: from the 89th tick of the 300 */
    TEST_ASSERT_TRUE(scara_drive_loop(&drv)->sat_ticks > 150u);
}

/* ---- loading ------------------------------------------------------------------------------ */

static void test_load_table_ShouldRefuseWhatAnUploadRefuses(void)
{
    drive_up(false);
    make_table(100, move_ref, 8.0, 40.0, 0.15, 3e-4, SCARA_VTAB_SAFE_COAST, 0, 0.01);
    /* version 2 needs an encoder */
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_drive_load_table(&drv, table, table_len));
    TEST_ASSERT_EQUAL(SCARA_DRV_IDLE, scara_drive_state(&drv));
    drive_up(true);
    table[200] ^= 1u; /* a record changed */
    TEST_ASSERT_EQUAL_INT(SCARA_E_CRC, scara_drive_load_table(&drv, table, table_len));
    table[200] ^= 1u;
    TEST_ASSERT_EQUAL_INT(SCARA_E_TRUNCATED, scara_drive_load_table(&drv, table, table_len - 1u));
    TEST_ASSERT_EQUAL(SCARA_DRV_IDLE, scara_drive_state(&drv));
    /* another period */
    th.period_ns = 2000000u;
    const int16_t *const u[] = {u_ff};
    const int32_t *const q[] = {q_ref};
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_write_v2(&th, u, q, table, sizeof table, &table_len));
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, scara_drive_load_table(&drv, table, table_len));
    /* a loop limit above the drive's 24 V */
    th.period_ns = 1000000u;
    th.loop[0].u_sat_uv = 30000000u;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_write_v2(&th, u, q, table, sizeof table, &table_len));
    TEST_ASSERT_EQUAL_INT(SCARA_E_RANGE, scara_drive_load_table(&drv, table, table_len));
    /* another joint only */
    th.loop[0].u_sat_uv = 20000000u;
    TEST_ASSERT_EQUAL(SCARA_DRV_IDLE, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_drive_load_table(NULL, table, table_len));
}

static void test_load_table_ShouldPlayAVersion1TableOpenLoop(void)
{
    static int16_t v1[300];
    static uint8_t t1[64u + 600u + 4u];
    for (unsigned k = 0; k < 300u; k++)
    {
        v1[k] = (int16_t)((int)(k * 37u % 2001u) - 1000);
    }
    scara_vtab_header_t h;
    memset(&h, 0, sizeof h);
    h.n_joints = 1;
    h.n_samples = 300;
    h.period_ns = 1000000u;
    h.lsb_uv[0] = 1000u;
    const int16_t *const cols[] = {v1};
    size_t len = 0;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_write(&h, cols, t1, sizeof t1, &len));
    drive_up(true);
    plant.frozen = true;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_drive_load_table(&drv, t1, len));
    TEST_ASSERT_NULL(scara_drive_loop(&drv));
    host_hb();
    ctrl_op(SCARA_OP_ARM, h.joint_crc[0]);
    ctrl_op(SCARA_OP_START, 9u);
    for (unsigned k = 0; k < 300u; k++)
    {
        run_ticks(1);
        /* the applied voltage is the table's sample, whatever the (frozen) encoder says */
        TEST_ASSERT_EQUAL_INT32((int32_t)v1[k] * 1000, (int32_t)lround(plant.u * 1e6));
    }
    run_ticks(1);
    TEST_ASSERT_EQUAL(SCARA_DRV_DONE, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_DOUBLE(0.0, plant.u);
    TEST_ASSERT_EQUAL_HEX32(h.joint_crc[0], scara_drive_played_crc(&drv));
}

/* The upload path: a version-2 blob through DATA frames; max_abs judges the voltage half of each
 * record only (steps of 30000 LSB next to voltages of at most 10). */
static void test_upload_v2_ShouldLoadThroughFramesAndJudgeOnlyTheVoltages(void)
{
    drive_up(true);
    for (uint32_t k = 0; k < 200u; k++)
    {
        u_ff[k] = (int16_t)(k % 21u) - 10;
        q_ref[k] = (int32_t)(30000u * (k + 1u));
    }
    memset(&th, 0, sizeof th);
    th.n_joints = 2;
    th.n_samples = 200;
    th.period_ns = 1000000u;
    th.lsb_uv[0] = th.lsb_uv[1] = 1000u;
    for (unsigned j = 0; j < 2u; j++)
    {
        th.loop[j] = (scara_vtab_loop_t){
            .q_lsb_p = 1000u, .q0 = 0, .u_sat_uv = 20000000u, .kp = 1.0f, .e_max = 100.0f};
    }
    const int16_t *const u[] = {u_ff, u_ff};
    const int32_t *const q[] = {q_ref, q_ref};
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_write_v2(&th, u, q, table, sizeof table, &table_len));
    static uint8_t blob[SCARA_DRIVE_BLOB_MAX];
    size_t blen = 0;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_blob(table, table_len, 0, blob, sizeof blob, &blen, NULL));
    host_hb();
    scara_proto_ctrl_t c;
    memset(&c, 0, sizeof c);
    c.opcode = SCARA_OP_BEGIN;
    c.sid = 5;
    c.begin_len = (uint32_t)blen;
    c.begin_window = 128;
    fake_ctrl(&drv, SCARA_PROTO_FN_CTRL | 1u, &c);
    TEST_ASSERT_EQUAL(SCARA_DRV_LOADING, scara_drive_state(&drv));
    for (uint16_t s = 0; s < (blen + 5u) / 6u; s++)
    {
        fake_data(&drv, 1u, s, 5u & 3u, blob, (uint32_t)blen);
    }
    memset(&c, 0, sizeof c);
    c.opcode = SCARA_OP_COMMIT;
    c.sid = 5;
    c.commit_crc = scara_crc32c(0u, blob, blen);
    fake_ctrl(&drv, SCARA_PROTO_FN_CTRL | 1u, &c);
    TEST_ASSERT_EQUAL(SCARA_DRV_LOADED, scara_drive_state(&drv));
    TEST_ASSERT_NOT_NULL(scara_drive_loop(&drv));
    ctrl_op(SCARA_OP_ARM, th.joint_crc[0]);
    TEST_ASSERT_EQUAL(SCARA_DRV_ARMED, scara_drive_state(&drv));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_ctrl_step_ShouldFollowTheTransferFunction);
    RUN_TEST(test_ctrl_ramp_ShouldFollowTheTransferFunction);
    RUN_TEST(test_ctrl_ShouldAddTheFeedForwardAndDifferenceWithoutFilter);
    RUN_TEST(test_ctrl_ShouldNeverExceedTheLimit);
    RUN_TEST(test_ctrl_antiwindup_ShouldLeaveSaturationAtOnce);
    RUN_TEST(test_ctrl_init_ShouldRefuseBadValues);
    RUN_TEST(test_loop_step_ShouldMatchTheClosedLoopTransferFunction);
    RUN_TEST(test_loop_ramp_ShouldMatchTheClosedLoopTransferFunction);
    RUN_TEST(test_loop_ShouldHoldTheLastReferenceAfterTheEndUntilStop);
    RUN_TEST(test_loop_ShouldHoldAGravityJointThroughAHostTimeout);
    RUN_TEST(test_loop_ShouldCoastAJointWithoutHoldOnAFault);
    RUN_TEST(test_loop_ShouldFaultAndCoastOnAFollowingError);
    RUN_TEST(test_loop_ShouldFaultAndCoastWhenTheEncoderFails);
    RUN_TEST(test_loop_ShouldNeverApplyMoreThanUSat);
    RUN_TEST(test_load_table_ShouldRefuseWhatAnUploadRefuses);
    RUN_TEST(test_load_table_ShouldPlayAVersion1TableOpenLoop);
    RUN_TEST(test_upload_v2_ShouldLoadThroughFramesAndJudgeOnlyTheVoltages);
    return UNITY_END();
}
