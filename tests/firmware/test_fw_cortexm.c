/* test_fw_cortexm.c: the Cortex-M port's pure parts on the host (QEMU runs the rest:
 * tests/py/test_cortexm_qemu.py).
 *
 * cm_clock: the microsecond clock against a cycle model of SysTick (counter, reload,
 * pending bit, the handler's millisecond count, exception entry latency, a reader that the
 * handler can or cannot preempt), at every cycle around the reloads. cm_wdg: the watchdog
 * feeding policy, on synthetic ticks and on the real drive core playing a table.
 */
#include <string.h>

#include "cm_clock.h"
#include "cm_wdg.h"
#include "fw_fake_port.h"
#include "scara_crc32c.h"
#include "scara_drive.h"
#include "scara_proto.h"
#include "scara_vtab.h"
#include "unity.h"

void setUp(void)
{
}
void tearDown(void)
{
}

/* ---- a cycle model of SysTick ------------------------------------------------------------ */

#define CYC_PER_US 168u
#define RELOAD     (1000u * CYC_PER_US - 1u) /* board.h: 168 MHz, one interrupt per ms */
#define PERIOD     (RELOAD + 1u)

typedef struct
{
    uint64_t t;           /* cycles since the counter started; interrupt m is due at m PERIOD */
    uint64_t serviced;    /* interrupts the handler has run for */
    uint32_t ms0;         /* the handler's count before the first interrupt (to test its wrap) */
    uint32_t access;      /* cycles per register access */
    uint32_t latency;     /* cycles from the counter reaching 0 to the handler's increment */
    bool masked;          /* the reader runs where SysTick cannot preempt it (an ISR) */
    uint64_t first, last; /* time of the first and the last register access of one read */
    unsigned reads;
} systick_t;

static void advance(systick_t *m)
{
    m->t += m->access;
    if (m->reads++ == 0u)
    {
        m->first = m->t;
    }
    m->last = m->t;
    /* the handler preempts the reader once its entry latency has passed */
    while (!m->masked && (m->serviced + 1u) * PERIOD + m->latency <= m->t)
    {
        m->serviced++;
    }
}

static uint32_t m_ms(void *u)
{
    systick_t *m = u;
    advance(m);
    return m->ms0 + (uint32_t)m->serviced;
}

static uint32_t m_cvr(void *u)
{
    systick_t *m = u;
    advance(m);
    const uint32_t phase = (uint32_t)(m->t % PERIOD);
    return phase == 0u ? 0u : PERIOD - phase;
}

static bool m_pending(void *u)
{
    systick_t *m = u;
    advance(m);
    return m->t >= (m->serviced + 1u) * PERIOD; /* reached 0 and not yet serviced */
}

/* The true clock at cycle t, in the units cm_clock_us returns (wrapping like it). */
static uint32_t true_us(const systick_t *m, uint64_t t)
{
    return m->ms0 * 1000u + (uint32_t)(t / CYC_PER_US);
}

/* The clock read of firmware/port/cortexm/main.c before the fix (issue 12 item 11): the count
 * re-read until stable, then the counter, pending bit ignored. Kept to prove that the model
 * shows the race; it is not used by the firmware. */
static uint32_t old_clock_us(const cm_clock_hw_t *hw)
{
    uint32_t ms, cvr;
    do
    {
        ms = hw->ms(hw->user);
        cvr = hw->cvr(hw->user);
    } while (ms != hw->ms(hw->user));
    return ms * 1000u + (RELOAD - cvr) / CYC_PER_US;
}

/* The model at cycle t, about to read. A reader in thread mode (masked = false) has seen
 * every interrupt that was due. A reader inside an interrupt that SysTick cannot preempt
 * (masked = true) began isr_age cycles ago: the interrupts due since then are pending. */
static systick_t model_at(uint64_t t, uint32_t access, uint32_t latency, bool masked, uint32_t isr_age,
                          uint32_t ms0)
{
    systick_t m;
    memset(&m, 0, sizeof m);
    m.t = t;
    m.ms0 = ms0;
    m.access = access;
    m.latency = latency;
    m.masked = masked;
    const uint64_t seen_until = masked ? (t > isr_age ? t - isr_age : 0u) : t;
    while ((m.serviced + 1u) * PERIOD + latency <= seen_until)
    {
        m.serviced++;
    }
    return m;
}

/* Sweep every cycle in [-W, +W] around the first three reloads, each access cost 1..6 cycles,
 * entry latencies 0..14 cycles (the M4's is 12), in thread mode and inside an interrupt that
 * SysTick cannot preempt and that began 0, 37, 400 or 5000 cycles before the read: the result
 * must be the true time at some instant of the read. */
static unsigned sweep(uint32_t (*read)(const cm_clock_hw_t *), uint32_t ms0, int32_t *worst_err)
{
    static const uint32_t ages[] = {0u, 37u, 400u, 5000u};
    const int64_t W = 400;
    unsigned bad = 0;
    *worst_err = 0;
    for (uint64_t reload = 1; reload <= 3u; reload++)
    {
        for (int64_t dt = -W; dt <= W; dt++)
        {
            for (uint32_t access = 1; access <= 6u; access++)
            {
                for (uint32_t latency = 0; latency <= 14u; latency += 2u)
                {
                    for (unsigned ctx = 0; ctx <= 4u; ctx++)
                    {
                        const bool masked = ctx > 0u;
                        systick_t m = model_at((uint64_t)((int64_t)(reload * PERIOD) + dt), access, latency,
                                               masked, masked ? ages[ctx - 1u] : 0u, ms0);
                        const cm_clock_hw_t hw = {&m, m_ms, m_cvr, m_pending};
                        const uint32_t got = read(&hw);
                        const uint32_t lo = true_us(&m, m.first), hi = true_us(&m, m.last);
                        if ((uint32_t)(got - lo) > (uint32_t)(hi - lo))
                        {
                            const int32_t err = (int32_t)(got - lo);
                            bad++;
                            if (err < *worst_err)
                            {
                                *worst_err = err;
                            }
                        }
                    }
                }
            }
        }
    }
    return bad;
}

static uint32_t read_fixed(const cm_clock_hw_t *hw)
{
    return cm_clock_us(hw, RELOAD, CYC_PER_US);
}

static void test_cm_clock_ShouldReadTheTrueTime_AtEveryCycleAroundAReload(void)
{
    int32_t worst;
    const unsigned bad = sweep(read_fixed, 0u, &worst);
    TEST_ASSERT_EQUAL_UINT_MESSAGE(0u, bad, "reads outside the instants they were taken at");
}

static void test_cm_clock_ShouldWrapAt2To32Microseconds(void)
{
    /* ms0 * 1000 crosses 2^32 within the sweep: the result wraps like a uint32 clock */
    int32_t worst;
    TEST_ASSERT_EQUAL_UINT(0u, sweep(read_fixed, 4294966u, &worst));
}

static void test_race_model_ShouldMakeTheOldReadOneMillisecondEarly_WhenAnInterruptHoldsTheReload(void)
{
    /* the model reproduces issue 12 item 11: without the pending bit, a read inside an ISR
     * just after a reload is early by about one millisecond */
    int32_t worst;
    const unsigned bad = sweep(old_clock_us, 0u, &worst);
    TEST_ASSERT_GREATER_THAN_UINT(0u, bad);
    TEST_ASSERT_INT32_WITHIN(2, -1000, worst);
    /* the CAN interrupt began 100 cycles before the reload and reads 50 cycles after it */
    systick_t m = model_at(2u * PERIOD + 50u, 2u, 12u, true, 150u, 0u);
    const cm_clock_hw_t hw = {&m, m_ms, m_cvr, m_pending};
    const uint32_t old = old_clock_us(&hw);
    TEST_ASSERT_UINT32_WITHIN(1u, 1000u, true_us(&m, m.first) - old);
    m = model_at(2u * PERIOD + 50u, 2u, 12u, true, 150u, 0u);
    const uint32_t fixed = cm_clock_us(&hw, RELOAD, CYC_PER_US);
    TEST_ASSERT_UINT32_WITHIN(1u, true_us(&m, m.first), fixed);
}

static void test_cm_clock_ShouldNotCountAReloadTwice_WhenTheHandlerRunsDuringTheRead(void)
{
    /* thread mode, the handler preempting between the reads at every possible point */
    for (uint32_t latency = 0; latency <= 40u; latency++)
    {
        for (int64_t dt = -60; dt <= 60; dt++)
        {
            systick_t m = model_at((uint64_t)((int64_t)PERIOD + dt), 5u, latency, false, 0u, 7u);
            const cm_clock_hw_t hw = {&m, m_ms, m_cvr, m_pending};
            const uint32_t got = cm_clock_us(&hw, RELOAD, CYC_PER_US);
            TEST_ASSERT_TRUE(got >= true_us(&m, m.first) && got <= true_us(&m, m.last));
        }
    }
}

/* ---- the watchdog policy on synthetic ticks ---------------------------------------------- */

static cm_wdg_view_t view(scara_drive_state_t s, uint32_t k, uint32_t n)
{
    const cm_wdg_view_t v = {s, k, n};
    return v;
}

static bool judge(cm_wdg_view_t before, cm_wdg_view_t after, uint32_t backlog)
{
    return cm_wdg_healthy_tick(&before, &after, backlog);
}

static void test_cm_wdg_ShouldFeed_WhenTheLoopKeepsUpOutsideRunning(void)
{
    const scara_drive_state_t states[] = {SCARA_DRV_BOOT,   SCARA_DRV_IDLE,  SCARA_DRV_LOADING,
                                          SCARA_DRV_LOADED, SCARA_DRV_ARMED, SCARA_DRV_DONE,
                                          SCARA_DRV_FAULT};
    for (unsigned i = 0; i < sizeof states / sizeof states[0]; i++)
    {
        TEST_ASSERT_TRUE(judge(view(states[i], 17u, 100u), view(states[i], 17u, 100u), 0u));
        TEST_ASSERT_TRUE(judge(view(states[i], 17u, 100u), view(states[i], 17u, 100u), CM_WDG_MAX_BACKLOG));
    }
}

static void test_cm_wdg_ShouldNotFeed_WhenTheLoopFallsBehind(void)
{
    TEST_ASSERT_FALSE(
        judge(view(SCARA_DRV_IDLE, 0u, 0u), view(SCARA_DRV_IDLE, 0u, 0u), CM_WDG_MAX_BACKLOG + 1u));
    TEST_ASSERT_FALSE(judge(view(SCARA_DRV_RUNNING, 5u, 100u), view(SCARA_DRV_RUNNING, 6u, 100u), 50u));
    TEST_ASSERT_TRUE(judge(view(SCARA_DRV_RUNNING, 6u, 100u), view(SCARA_DRV_RUNNING, 7u, 100u), 0u));
}

static void test_cm_wdg_ShouldNotFeed_WhenATickDoesNotPlayItsSample(void)
{
    /* mid-table: the index must advance by one, or the drive leave RUNNING */
    TEST_ASSERT_TRUE(judge(view(SCARA_DRV_RUNNING, 1u, 100u), view(SCARA_DRV_RUNNING, 2u, 100u), 0u));
    TEST_ASSERT_FALSE(judge(view(SCARA_DRV_RUNNING, 2u, 100u), view(SCARA_DRV_RUNNING, 2u, 100u), 0u));
    TEST_ASSERT_FALSE(judge(view(SCARA_DRV_RUNNING, 2u, 100u), view(SCARA_DRV_RUNNING, 4u, 100u), 0u));
    TEST_ASSERT_TRUE(judge(view(SCARA_DRV_RUNNING, 2u, 100u), view(SCARA_DRV_FAULT, 2u, 100u), 0u));
    TEST_ASSERT_TRUE(judge(view(SCARA_DRV_RUNNING, 99u, 100u), view(SCARA_DRV_RUNNING, 100u, 100u), 0u));
}

static void test_cm_wdg_ShouldFeed_WhenRunningWithNothingDue(void)
{
    /* waiting for sample 0 after START, and holding the last reference past the end (a
     * version-2 table): RUNNING, the index stays */
    TEST_ASSERT_TRUE(judge(view(SCARA_DRV_RUNNING, 0u, 100u), view(SCARA_DRV_RUNNING, 0u, 100u), 0u));
    TEST_ASSERT_TRUE(judge(view(SCARA_DRV_RUNNING, 0u, 100u), view(SCARA_DRV_RUNNING, 1u, 100u), 0u));
    TEST_ASSERT_TRUE(judge(view(SCARA_DRV_RUNNING, 100u, 100u), view(SCARA_DRV_RUNNING, 100u, 100u), 0u));
}

/* ---- the watchdog policy on the real drive core ------------------------------------------ */

#define N_SAMPLES 500u
static uint32_t clk;
static scara_drive_t drv;
static uint8_t table[64u + 2u * 2u * N_SAMPLES + 4u];
static uint8_t blob[64u + 2u * N_SAMPLES];

static bool p_send(void *u, const scara_frame_t *f)
{
    (void)u;
    (void)f;
    return true;
}
static void p_out(void *u, int16_t s, int32_t uv)
{
    (void)u;
    (void)s;
    (void)uv;
}

static void ctrl(const scara_proto_ctrl_t *c)
{
    fake_ctrl(&drv, SCARA_PROTO_FN_CTRL | 1u, c);
}

#define RUN_TOKEN 9u /* the host run of these tests (HOST_HB, ARM, START) */

static void host_hb(uint8_t seq)
{
    fake_host_hb(&drv, seq, RUN_TOKEN);
}

/* A drive with a 2-joint, N_SAMPLES table loaded, armed and started (joint 0). */
static void start_playing(void)
{
    static int16_t col[2][N_SAMPLES];
    const int16_t *cols[2] = {col[0], col[1]};
    scara_vtab_header_t h;
    size_t len = 0;
    memset(&h, 0, sizeof h);
    h.n_joints = 2;
    h.n_samples = N_SAMPLES;
    h.period_ns = 1000000u;
    h.lsb_uv[0] = h.lsb_uv[1] = 1000u;
    for (uint32_t k = 0; k < N_SAMPLES; k++)
    {
        col[0][k] = (int16_t)((int32_t)(k * 97u % 2001u) - 1000);
        col[1][k] = (int16_t)(-col[0][k]);
    }
    TEST_ASSERT_EQUAL(SCARA_OK, scara_vtab_write(&h, cols, table, sizeof table, &len));
    memcpy(blob, table, 64u);
    memcpy(blob + 64u, table + 64u, 2u * N_SAMPLES);

    scara_drive_config_t cfg;
    const scara_drive_port_t port = {
        .user = &clk, .now_us = fake_now_us, .send = p_send, .output = p_out, .align_tick = NULL};
    scara_drive_default_config(&cfg, 1u);
    clk = 1000000u;
    TEST_ASSERT_TRUE(scara_drive_init(&drv, &cfg, &port));
    clk += 1000u;
    scara_drive_tick(&drv);
    host_hb(0);
    scara_proto_ctrl_t c;
    memset(&c, 0, sizeof c);
    c.opcode = SCARA_OP_BEGIN;
    c.sid = 3;
    c.begin_len = sizeof blob;
    c.begin_window = 64;
    ctrl(&c);
    for (uint16_t s = 0; s < (sizeof blob + 5u) / 6u; s++)
    {
        fake_data(&drv, 1u, s, 3u, blob, sizeof blob);
    }
    memset(&c, 0, sizeof c);
    c.opcode = SCARA_OP_COMMIT;
    c.sid = 3;
    c.commit_crc = scara_crc32c(0u, blob, sizeof blob);
    ctrl(&c);
    TEST_ASSERT_EQUAL(SCARA_DRV_LOADED, scara_drive_state(&drv));
    memset(&c, 0, sizeof c);
    c.opcode = SCARA_OP_ARM;
    c.sid = 3;
    c.arm_crc = h.joint_crc[0];
    c.arm_token = RUN_TOKEN;
    ctrl(&c);
    memset(&c, 0, sizeof c);
    c.opcode = SCARA_OP_START;
    c.start_token = RUN_TOKEN;
    c.start_delay_us = 3000u;
    ctrl(&c);
    TEST_ASSERT_EQUAL(SCARA_DRV_RUNNING, scara_drive_state(&drv));
}

static void test_cm_wdg_ShouldFeedEveryTick_WhenTheCorePlaysATableToTheEnd(void)
{
    start_playing();
    unsigned ticks = 0, unfed = 0;
    for (uint8_t seq = 1; scara_drive_state(&drv) == SCARA_DRV_RUNNING && ticks < 2u * N_SAMPLES; ticks++)
    {
        if (ticks % 20u == 0u)
        {
            host_hb(seq++);
        }
        clk += 1000u;
        const cm_wdg_view_t before = cm_wdg_view(&drv);
        scara_drive_tick(&drv);
        const cm_wdg_view_t after = cm_wdg_view(&drv);
        unfed += cm_wdg_healthy_tick(&before, &after, 0u) ? 0u : 1u;
    }
    TEST_ASSERT_EQUAL(SCARA_DRV_DONE, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_UINT32(N_SAMPLES, scara_drive_index(&drv));
    TEST_ASSERT_EQUAL_UINT(0u, unfed);
    TEST_ASSERT_TRUE(ticks > N_SAMPLES); /* the wait for sample 0 and DONE were judged too */
}

static bool tick_and_judge(uint32_t advance_us, uint32_t backlog)
{
    clk += advance_us;
    const cm_wdg_view_t before = cm_wdg_view(&drv);
    scara_drive_tick(&drv);
    const cm_wdg_view_t after = cm_wdg_view(&drv);
    return cm_wdg_healthy_tick(&before, &after, backlog);
}

static void test_cm_wdg_ShouldStopFeeding_WhenTheMainLoopStallsMidRun(void)
{
    start_playing();
    for (unsigned i = 0; i < 100u; i++)
    {
        if (i % 20u == 0u)
        {
            host_hb((uint8_t)(1u + i / 20u));
        }
        TEST_ASSERT_TRUE(tick_and_judge(1000u, 0u));
    }
    TEST_ASSERT_TRUE(scara_drive_index(&drv) > 0u);
    /* the loop was away for 3 periods: SysTick counted them, the next pass finds a backlog */
    TEST_ASSERT_FALSE(tick_and_judge(3000u, 2u));
    /* the core saw the late tick too: FAULT, 0 V; a loop that keeps up again may feed */
    TEST_ASSERT_EQUAL(SCARA_DRV_FAULT, scara_drive_state(&drv));
    TEST_ASSERT_TRUE(tick_and_judge(1000u, 0u));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_cm_clock_ShouldReadTheTrueTime_AtEveryCycleAroundAReload);
    RUN_TEST(test_cm_clock_ShouldWrapAt2To32Microseconds);
    RUN_TEST(test_race_model_ShouldMakeTheOldReadOneMillisecondEarly_WhenAnInterruptHoldsTheReload);
    RUN_TEST(test_cm_clock_ShouldNotCountAReloadTwice_WhenTheHandlerRunsDuringTheRead);
    RUN_TEST(test_cm_wdg_ShouldFeed_WhenTheLoopKeepsUpOutsideRunning);
    RUN_TEST(test_cm_wdg_ShouldNotFeed_WhenTheLoopFallsBehind);
    RUN_TEST(test_cm_wdg_ShouldNotFeed_WhenATickDoesNotPlayItsSample);
    RUN_TEST(test_cm_wdg_ShouldFeed_WhenRunningWithNothingDue);
    RUN_TEST(test_cm_wdg_ShouldFeedEveryTick_WhenTheCorePlaysATableToTheEnd);
    RUN_TEST(test_cm_wdg_ShouldStopFeeding_WhenTheMainLoopStallsMidRun);
    return UNITY_END();
}
