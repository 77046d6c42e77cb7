/* test_fw_faults.c: the fault matrix (firmware/protocol/README.md, "Fault matrix"), run
 * in-process and deterministically: the real host engine and two real drive cores on the
 * simulated bus of fw_sim.c, with one injected fault per test.
 *
 * Invariants checked after every scenario (check()):
 *   I1 no non-zero output outside RUNNING, playback never goes backwards;
 *   I2 with no fault (or a recovered one) every applied sample equals the table, bit for bit,
 *      and the host reports success only with DONE CRC == table CRC;
 *   I3 after a fault, the output is 0 within 2 ticks (no non-zero output later than that);
 *   I4 faults are counted.
 */
#include <stdio.h>
#include <string.h>

#include "fw_sim.h"
#include "scara_proto.h"
#include "unity.h"

static uint8_t table[4 * 32768 + 256];
static uint32_t table_len;
static sim_t sim;
static scara_host_opts_t opt;

/* fault plan state */
static uint32_t hits;
static uint32_t param;
static int target = -5;

static unsigned fn_of(const scara_frame_t *f)
{
    return (f->id >> 7) & 15u;
}
static bool is_data(const scara_frame_t *f)
{
    return fn_of(f) == 5u;
}
static bool is_status(const scara_frame_t *f)
{
    return fn_of(f) == 3u;
}
static bool is_ctrl(const scara_frame_t *f)
{
    return fn_of(f) == 4u;
}
static bool is_host_frame(int sender)
{
    return sender == SIM_HOST;
}

void setUp(void)
{
    hits = 0;
    param = 0;
    target = -5;
}
void tearDown(void)
{
    sim_free(&sim);
}

static void setup(int n_drives, uint32_t n_samples, sim_fault_fn hook)
{
    table_len = sim_make_table(table, sizeof table, (unsigned)n_drives, n_samples);
    TEST_ASSERT_TRUE(table_len > 0u);
    sim_init(&sim, n_drives, table, table_len);
    sim.fault = hook;
    scara_host_default_opts(&opt);
    opt.sid_seed = 0x31;
}

static scara_host_result_t go(uint64_t budget_us)
{
    sim_start_host(&sim, &opt);
    return sim_run(&sim, sim.t + budget_us, true);
}

static void check(scara_host_result_t r)
{
    for (int i = 0; i < sim.n_drives; i++)
    {
        sim_drive_t *sd = &sim.d[i];
        TEST_ASSERT_EQUAL_UINT32_MESSAGE(0, sd->violations, "I1: output outside RUNNING");
        if (r == SCARA_HOST_OK)
        {
            TEST_ASSERT_TRUE_MESSAGE(sim_played_matches(&sim, i), "I2: played != table");
            TEST_ASSERT_EQUAL_HEX32(sim.host.node[i].cfg.table_crc, sim.host.node[i].played_crc);
            if (sim_table_version == 2u)
            {
                /* version 2: DONE sent, and the drive holds the last reference */
                TEST_ASSERT_TRUE(scara_drive_holding(&sd->drv));
            }
            else
            {
                TEST_ASSERT_EQUAL(SCARA_DRV_DONE, scara_drive_state(&sd->drv));
            }
        }
        else
        {
            TEST_ASSERT_NOT_EQUAL(SCARA_DRV_RUNNING, scara_drive_state(&sd->drv));
            TEST_ASSERT_TRUE_MESSAGE(sim_played_prefix_matches(&sim, i),
                                     "I2: a failed run played a sample that is not the table's");
            if (sd->fault_us != 0u && sd->nonzero_outputs > 0u)
            {
                TEST_ASSERT_TRUE_MESSAGE(sd->last_nonzero_us <= sd->fault_us + 2000u,
                                         "I3: output not safe within 2 ticks");
            }
            if (scara_drive_state(&sd->drv) == SCARA_DRV_FAULT)
            {
                TEST_ASSERT_TRUE(scara_drive_counter(&sd->drv, SCARA_CNT_FAULTS) >= 1u);
            }
        }
    }
}

/* run until drive 0 has played `k` samples (or the host finished) */
static scara_host_result_t run_until_index(uint32_t k)
{
    scara_host_result_t r = SCARA_HOST_PENDING;
    while (r == SCARA_HOST_PENDING && scara_drive_index(&sim.d[0].drv) < k)
    {
        r = sim_run(&sim, sim.t + 1000u, true);
    }
    return r;
}

/* ---- clean bus --------------------------------------------------------------------------- */

static uint32_t upload_frames, upload_bits, data_frames;
static uint64_t upload_end_us, upload_start_us;

static sim_action_t watch_upload(sim_t *s, int sender, int receiver, scara_frame_t *f)
{
    (void)sender;
    (void)f;
    if (receiver == SIM_HOST && s->host.phase != SCARA_HOST_PH_UPLOAD && upload_frames == 0u)
    {
        upload_frames = s->frames;
        upload_bits = (uint32_t)s->bus_bits;
        upload_end_us = s->t;
    }
    return SIM_DELIVER;
}

static void test_fw_faults_CleanTwoJoints15000BitExact(void)
{
    setup(2, 15000u, watch_upload);
    upload_frames = 0;
    upload_start_us = sim.t;
    scara_host_result_t r = go(30000000u);
    TEST_ASSERT_EQUAL(SCARA_HOST_OK, r);
    check(r);
    data_frames = sim.host.node[0].data_frames + sim.host.node[1].data_frames;
    const uint32_t segs = sim.host.node[0].n_segs + sim.host.node[1].n_segs;
    TEST_ASSERT_EQUAL_UINT32(segs, data_frames); /* no resend on a clean bus */
    const double extra = (double)(upload_frames - data_frames) / (double)data_frames;
    printf("clean 2x15000: upload %u frames (%u DATA, %.2f %% extra), bus %.3f s at 1 Mbit/s "
           "worst-case stuffing, wall (sim) %.3f s; max skew %u samples\n",
           upload_frames, data_frames, 100.0 * extra, upload_bits / 1e6,
           (double)(upload_end_us - upload_start_us) / 1e6, sim.host.max_skew_seen);
    TEST_ASSERT_TRUE(extra <= 0.05);
    /* a version-2 record is 4 bytes, twice version 1's: the same framing takes twice the time */
    TEST_ASSERT_TRUE(upload_bits <= 1500000u * sim_table_version);
    TEST_ASSERT_TRUE(sim.host.max_skew_seen <= 1u);
    for (int i = 0; i < 2; i++)
    {
        for (int c = SCARA_CNT_RX_BAD; c < SCARA_CNT_LAST; c++)
        {
            if (c == SCARA_CNT_RX_FOREIGN || c == SCARA_CNT_CTRL_DUP)
            {
                continue;
            }
            TEST_ASSERT_EQUAL_UINT32_MESSAGE(0, scara_drive_counter(&sim.d[i].drv, c),
                                             "error counter on a clean bus");
        }
        /* the START copies after the first are the only repeated commands */
        TEST_ASSERT_EQUAL_UINT32(opt.start_copies - 1u,
                                 scara_drive_counter(&sim.d[i].drv, SCARA_CNT_CTRL_DUP));
    }
}

/* ---- drops ------------------------------------------------------------------------------- */

static sim_action_t drop_one_data(sim_t *s, int sender, int receiver, scara_frame_t *f)
{
    (void)s;
    if (is_host_frame(sender) && receiver == 0 && is_data(f) && (f->id & 0x7F) == 1u)
    {
        const uint16_t seg = (uint16_t)(f->data[0] | ((f->data[1] & 0x3F) << 8));
        if (seg == param && hits++ == 0u)
        {
            return SIM_DROP;
        }
    }
    return SIM_DELIVER;
}

static void test_fw_faults_D1_DropOneDataMidWindow(void)
{
    setup(2, 2000u, drop_one_data);
    param = 37;
    scara_host_result_t r = go(10000000u);
    TEST_ASSERT_EQUAL(SCARA_HOST_OK, r);
    check(r);
    TEST_ASSERT_TRUE(sim.host.node[0].nacks >= 1u);
    TEST_ASSERT_TRUE(sim.host.node[0].resent >= 1u);
    TEST_ASSERT_TRUE(scara_drive_counter(&sim.d[0].drv, SCARA_CNT_SEG_GAP) >= 1u);
}

static void test_fw_faults_D2_DropLastData(void)
{
    setup(2, 2000u, drop_one_data);
    param = sim_table_version == 2u ? (192u + 8000u + 5u) / 6u - 1u : (64u + 4000u + 5u) / 6u - 1u;
    scara_host_result_t r = go(10000000u);
    TEST_ASSERT_EQUAL(SCARA_HOST_OK, r);
    check(r);
    TEST_ASSERT_TRUE(sim.host.node[0].ack_reqs >= 1u);
}

static sim_action_t drop_begin_and_ack(sim_t *s, int sender, int receiver, scara_frame_t *f)
{
    (void)s;
    if (is_host_frame(sender) && receiver == 0 && is_ctrl(f) && f->data[0] == SCARA_OP_BEGIN && hits == 0u)
    {
        hits++;
        return SIM_DROP;
    }
    if (sender == 0 && is_status(f) && f->data[0] == SCARA_KIND_UPLOAD_ACK && hits == 1u)
    {
        hits++;
        return SIM_DROP;
    }
    return SIM_DELIVER;
}

static void test_fw_faults_D3_DropBeginThenItsAck(void)
{
    setup(2, 1000u, drop_begin_and_ack);
    scara_host_result_t r = go(10000000u);
    TEST_ASSERT_EQUAL(SCARA_HOST_OK, r);
    check(r);
    TEST_ASSERT_EQUAL_UINT32(2, hits);
    TEST_ASSERT_TRUE(scara_drive_counter(&sim.d[0].drv, SCARA_CNT_CTRL_DUP) >= 1u);
}

static sim_action_t drop_acks(sim_t *s, int sender, int receiver, scara_frame_t *f)
{
    (void)s;
    (void)receiver;
    if (sender == 0 && is_status(f) && f->data[0] == SCARA_KIND_UPLOAD_ACK && hits < param &&
        (f->data[2] | f->data[3]) != 0u)
    {
        hits++;
        return SIM_DROP;
    }
    return SIM_DELIVER;
}

static void test_fw_faults_D4_DropAcksForThreeWindows(void)
{
    setup(2, 3000u, drop_acks);
    param = 6; /* acknowledgements come every half window */
    scara_host_result_t r = go(10000000u);
    TEST_ASSERT_EQUAL(SCARA_HOST_OK, r);
    check(r);
    TEST_ASSERT_TRUE(sim.host.node[0].ack_reqs >= 1u);
}

static void test_fw_faults_D4_AllAcksLostFailsInBoundedTime(void)
{
    setup(2, 3000u, drop_acks);
    param = 1000000;
    const uint64_t t0 = sim.t;
    scara_host_result_t r = go(20000000u);
    TEST_ASSERT_EQUAL(SCARA_HOST_E_TIMEOUT, r);
    check(r);
    TEST_ASSERT_TRUE(sim.t - t0 < 3000000u);
}

static sim_action_t drop_loaded(sim_t *s, int sender, int receiver, scara_frame_t *f)
{
    (void)s;
    (void)receiver;
    if (sender == 1 && is_status(f) && f->data[0] == SCARA_KIND_LOADED && hits++ == 0u)
    {
        return SIM_DROP;
    }
    return SIM_DELIVER;
}

static void test_fw_faults_D5_DropLoadedReply(void)
{
    setup(2, 1000u, drop_loaded);
    scara_host_result_t r = go(10000000u);
    TEST_ASSERT_EQUAL(SCARA_HOST_OK, r);
    check(r);
    TEST_ASSERT_TRUE(scara_drive_counter(&sim.d[1].drv, SCARA_CNT_CTRL_DUP) >= 1u);
}

static sim_action_t drop_random(sim_t *s, int sender, int receiver, scara_frame_t *f)
{
    (void)sender;
    (void)receiver;
    (void)f;
    return sim_rand(s) < param ? SIM_DROP : SIM_DELIVER;
}

/* Loss at the sender, as netem on a real vcan does: a frame is lost for every receiver. */
static bool shared_drop;
static sim_action_t drop_shared(sim_t *s, int sender, int receiver, scara_frame_t *f)
{
    (void)f;
    if (receiver == (sender == SIM_HOST ? 0 : SIM_HOST))
    {
        shared_drop = sim_rand(s) < param; /* decided at the frame's first receiver */
    }
    return shared_drop ? SIM_DROP : SIM_DELIVER;
}

/* One whole run (upload, arm, start, 2 x n_samples played, DONE) with every frame lost with
 * probability ppm / 1e6, independently per receiver (harsher than a loss at the sender, which
 * every receiver shares), within the streamer's default overall budget (30 s + the table). */
static sim_fault_fn loss_model = drop_random;

static scara_host_result_t random_loss_run(uint32_t ppm, uint32_t seed, uint32_t n_samples)
{
    setup(2, n_samples, loss_model);
    param = ppm;
    sim.rng = seed;
    opt.sid_seed = (uint8_t)(seed % 250u + 1u);
    const scara_host_result_t r = go(30000000u + 1000u * n_samples);
    check(r); /* completes, or fails cleanly; never a wrong sample, LOADED or DONE */
    return r;
}

/* Issue 12 item 7: whole runs at 5 % and 10 % loss, 40 seeds each. */
static void random_loss_seeds(uint32_t ppm, unsigned seeds, unsigned need)
{
    unsigned ok = 0;
    for (unsigned seed = 1; seed <= seeds; seed++)
    {
        const scara_host_result_t r = random_loss_run(ppm, 1000u * ppm / 10000u + seed, 15000u);
        if (r == SCARA_HOST_OK)
        {
            ok++;
        }
        else
        {
            printf("random loss %.0f %% seed %u: %s (%s, node %d)\n", ppm / 1e4, seed,
                   scara_host_result_str(r), sim.host.why ? sim.host.why : "", sim.host.why_node);
        }
        sim_free(&sim);
    }
    printf("random loss %.0f %% (%s): %u of %u whole runs (2 x 15000 samples) succeeded\n", ppm / 1e4,
           loss_model == drop_shared ? "at the sender" : "per receiver", ok, seeds);
    TEST_ASSERT_TRUE_MESSAGE(ok >= need, "too few whole runs succeeded");
}

static void test_fw_faults_D6_RandomLoss1Percent(void)
{
    TEST_ASSERT_EQUAL(SCARA_HOST_OK, random_loss_run(10000u, 1u, 2000u));
}
static void test_fw_faults_D6_WholeRunsSucceedAt5PercentLoss(void)
{
    random_loss_seeds(50000u, 40u, 39u);
}
static void test_fw_faults_D6_WholeRunsSucceedAt10PercentLoss(void)
{
    random_loss_seeds(100000u, 40u, 35u);
}
static void test_fw_faults_D6_WholeRunsSucceedAt10PercentLossAtTheSender(void)
{
    loss_model = drop_shared;
    random_loss_seeds(100000u, 40u, 35u);
    loss_model = drop_random;
}
static void test_fw_faults_D6_RandomLoss30PercentFailsCleanly(void)
{
    for (uint32_t seed = 1; seed <= 4u; seed++)
    {
        const scara_host_result_t r = random_loss_run(300000u, seed, 2000u);
        TEST_ASSERT_TRUE(r == SCARA_HOST_OK || r == SCARA_HOST_E_TIMEOUT || r == SCARA_HOST_E_FAULT ||
                         r == SCARA_HOST_E_UPLOAD);
        sim_free(&sim);
    }
}

static sim_action_t drop_start_to_1(sim_t *s, int sender, int receiver, scara_frame_t *f)
{
    (void)s;
    if (is_host_frame(sender) && receiver == 1 && is_ctrl(f) && f->data[0] == SCARA_OP_START)
    {
        return SIM_DROP;
    }
    return SIM_DELIVER;
}

static void test_fw_faults_D7_StartLostToOneNode(void)
{
    setup(2, 2000u, drop_start_to_1);
    scara_host_result_t r = go(10000000u);
    TEST_ASSERT_EQUAL(SCARA_HOST_E_TIMEOUT, r);
    check(r);
    TEST_ASSERT_EQUAL(SCARA_DRV_FAULT, scara_drive_state(&sim.d[0].drv)); /* ABORTed */
    TEST_ASSERT_EQUAL(SCARA_DRV_FAULT, scara_drive_state(&sim.d[1].drv));
    TEST_ASSERT_EQUAL_HEX16(SCARA_EMCY_ABORT, scara_drive_fault(&sim.d[0].drv));
}

/* D10: drive 2 takes START param microseconds later than drive 1 (as if its receipt had been
 * time-stamped that much later): both play their table correctly, param / 1000 samples apart. */
static sim_action_t late_start_to_1(sim_t *s, int sender, int receiver, scara_frame_t *f)
{
    (void)s;
    if (is_host_frame(sender) && receiver == 1 && is_ctrl(f) && f->data[0] == SCARA_OP_START)
    {
        scara_proto_ctrl_t c;
        TEST_ASSERT_EQUAL_INT(0, scara_proto_ctrl_unpack(&c, f->data, f->len));
        c.start_delay_us += param;
        TEST_ASSERT_TRUE(scara_proto_ctrl_pack(f->data, &c, sizeof f->data) > 0);
    }
    return SIM_DELIVER;
}

static void test_fw_faults_D10_HostAbortsWhenTheDrivesStartTooFarApart(void)
{
    /* 8 samples apart, twice the default limit of 4: the host ABORTs both drives as soon as it
     * has a RUN index from each (they report every 10 ms), long before the 2000-sample end */
    setup(2, 2000u, late_start_to_1);
    param = 8000u;
    TEST_ASSERT_EQUAL_UINT32(4u, opt.max_skew);
    scara_host_result_t r = go(10000000u);
    TEST_ASSERT_EQUAL(SCARA_HOST_E_FAULT, r);
    TEST_ASSERT_EQUAL_STRING("drives drifted apart", sim.host.why);
    check(r);
    /* the skew the host saw: 8 samples, give or take the one its extrapolation between two
     * RUN reports can be off by */
    TEST_ASSERT_UINT32_WITHIN(1u, 8u, sim.host.max_skew_seen);
    for (int i = 0; i < 2; i++)
    {
        /* neither drive failed on its own: both were stopped by the host's ABORT */
        TEST_ASSERT_EQUAL(SCARA_DRV_FAULT, scara_drive_state(&sim.d[i].drv));
        TEST_ASSERT_EQUAL_HEX16(SCARA_EMCY_ABORT, scara_drive_fault(&sim.d[i].drv));
        TEST_ASSERT_TRUE(sim.d[i].played_n < 100u);
    }
    TEST_ASSERT_UINT32_WITHIN(1u, 8u, sim.d[0].played_n - sim.d[1].played_n);
}

static void test_fw_faults_D10_HostPlaysOnWhenTheStartSkewIsWithinTheLimit(void)
{
    /* the same with 3 samples: within the limit of 4, the run completes */
    setup(2, 2000u, late_start_to_1);
    param = 3000u;
    scara_host_result_t r = go(10000000u);
    TEST_ASSERT_EQUAL(SCARA_HOST_OK, r);
    check(r);
    TEST_ASSERT_UINT32_WITHIN(1u, 3u, sim.host.max_skew_seen);
    TEST_ASSERT_TRUE(sim.host.max_skew_seen <= opt.max_skew);
}

static sim_action_t partition_host(sim_t *s, int sender, int receiver, scara_frame_t *f)
{
    (void)receiver;
    (void)f;
    if (param != 0u && is_host_frame(sender))
    {
        (void)s;
        return SIM_DROP;
    }
    return SIM_DELIVER;
}

static void test_fw_faults_D8_PartitionDuringRun(void)
{
    setup(2, 5000u, partition_host);
    sim_start_host(&sim, &opt);
    TEST_ASSERT_EQUAL(SCARA_HOST_PENDING, run_until_index(1000u));
    param = 1; /* from now on no host frame reaches a drive */
    const uint64_t cut = sim.t;
    scara_host_result_t r = sim_run(&sim, sim.t + 2000000u, true);
    TEST_ASSERT_NOT_EQUAL(SCARA_HOST_OK, r);
    check(r);
    for (int i = 0; i < 2; i++)
    {
        TEST_ASSERT_EQUAL(SCARA_DRV_FAULT, scara_drive_state(&sim.d[i].drv));
        TEST_ASSERT_EQUAL_HEX16(SCARA_EMCY_HB_LOST, scara_drive_fault(&sim.d[i].drv));
        /* the last host heartbeat came at most 20 ms before the cut */
        TEST_ASSERT_TRUE(sim.d[i].fault_us <= cut + 60000u + 2000u);
        TEST_ASSERT_TRUE(sim.d[i].last_nonzero_us <= sim.d[i].fault_us);
    }
}

static sim_action_t drop_drive_reports(sim_t *s, int sender, int receiver, scara_frame_t *f)
{
    (void)s;
    (void)f;
    if (param != 0u && sender == 1 && receiver == SIM_HOST)
    {
        return SIM_DROP;
    }
    return SIM_DELIVER;
}

static void test_fw_faults_D9_DriveReportsLost(void)
{
    setup(2, 5000u, drop_drive_reports);
    sim_start_host(&sim, &opt);
    TEST_ASSERT_EQUAL(SCARA_HOST_PENDING, run_until_index(500u));
    param = 1;
    const uint64_t cut = sim.t;
    scara_host_result_t r = sim_run(&sim, sim.t + 2000000u, true);
    TEST_ASSERT_EQUAL(SCARA_HOST_E_TIMEOUT, r);
    check(r);
    TEST_ASSERT_TRUE(sim.t - cut < 300000u);
    TEST_ASSERT_EQUAL_HEX16(SCARA_EMCY_ABORT, scara_drive_fault(&sim.d[0].drv));
}

/* ---- duplicates, reordering -------------------------------------------------------------- */

static sim_action_t dup_data(sim_t *s, int sender, int receiver, scara_frame_t *f)
{
    (void)s;
    (void)receiver;
    return is_host_frame(sender) && is_data(f) ? SIM_DUP : SIM_DELIVER;
}

static void test_fw_faults_U1_EveryDataTwice(void)
{
    setup(2, 2000u, dup_data);
    scara_host_result_t r = go(10000000u);
    TEST_ASSERT_EQUAL(SCARA_HOST_OK, r);
    check(r);
    TEST_ASSERT_TRUE(scara_drive_counter(&sim.d[0].drv, SCARA_CNT_SEG_DUP) >= 600u);
}

static sim_action_t dup_start(sim_t *s, int sender, int receiver, scara_frame_t *f)
{
    (void)s;
    (void)receiver;
    return is_host_frame(sender) && is_ctrl(f) && f->data[0] == SCARA_OP_START ? SIM_DUP : SIM_DELIVER;
}

static void test_fw_faults_U3_StartTwice(void)
{
    setup(2, 2000u, dup_start);
    scara_host_result_t r = go(10000000u);
    TEST_ASSERT_EQUAL(SCARA_HOST_OK, r);
    check(r);
    /* every copy arrives twice; only the first starts playback */
    TEST_ASSERT_EQUAL_UINT32(2u * opt.start_copies - 1u,
                             scara_drive_counter(&sim.d[0].drv, SCARA_CNT_CTRL_DUP));
}

static sim_action_t swap_data(sim_t *s, int sender, int receiver, scara_frame_t *f)
{
    (void)s;
    if (is_host_frame(sender) && receiver == 0 && is_data(f) && (f->id & 0x7F) == 1u)
    {
        const uint16_t seg = (uint16_t)(f->data[0] | ((f->data[1] & 0x3F) << 8));
        if (seg % 100u == 50u && hits < 5u)
        {
            hits++;
            return SIM_HOLD; /* delivered after the next frame: neighbours swapped */
        }
    }
    return SIM_DELIVER;
}

static void test_fw_faults_R1_SwapNeighbouringData(void)
{
    setup(2, 2000u, swap_data);
    scara_host_result_t r = go(10000000u);
    TEST_ASSERT_EQUAL(SCARA_HOST_OK, r);
    check(r);
    TEST_ASSERT_TRUE(sim.host.node[0].nacks >= 1u);
}

static sim_action_t late_ack(sim_t *s, int sender, int receiver, scara_frame_t *f)
{
    (void)s;
    if (sender == 0 && receiver == SIM_HOST && is_status(f) && f->data[0] == SCARA_KIND_UPLOAD_ACK &&
        hits++ == 3u)
    {
        return SIM_HOLD;
    }
    return SIM_DELIVER;
}

static void test_fw_faults_R2_StaleAckDeliveredLate(void)
{
    setup(2, 2000u, late_ack);
    scara_host_result_t r = go(10000000u);
    TEST_ASSERT_EQUAL(SCARA_HOST_OK, r);
    check(r);
}

/* ---- corruption -------------------------------------------------------------------------- */

static sim_action_t flip_data(sim_t *s, int sender, int receiver, scara_frame_t *f)
{
    (void)s;
    if (is_host_frame(sender) && receiver == 1 && is_data(f) && (f->id & 0x7F) == 2u)
    {
        const uint16_t seg = (uint16_t)(f->data[0] | ((f->data[1] & 0x3F) << 8));
        if (seg == 200u && hits++ == 0u)
        {
            f->data[5] ^= 0x08u; /* passes the CAN CRC: only the table CRC can catch it */
        }
    }
    return SIM_DELIVER;
}

static void test_fw_faults_C1_BitFlipInData(void)
{
    setup(2, 2000u, flip_data);
    scara_host_result_t r = go(10000000u);
    TEST_ASSERT_EQUAL(SCARA_HOST_OK, r);
    check(r);
    TEST_ASSERT_EQUAL_UINT32(1, scara_drive_counter(&sim.d[1].drv, SCARA_CNT_CRC_ERRORS));
    TEST_ASSERT_EQUAL_UINT32(2, sim.host.node[1].uploads);
}

static void test_fw_faults_C4_OverLimitTableRejected(void)
{
    setup(2, 500u, NULL);
    sim.d[0].drv.cfg.v_limit_uv = 10000000; /* 10 V drive, table reaches 20 V */
    scara_host_result_t r = go(10000000u);
    TEST_ASSERT_EQUAL(SCARA_HOST_E_UPLOAD, r);
    check(r);
    TEST_ASSERT_EQUAL_UINT32(0, sim.d[0].nonzero_outputs);
}

static void test_fw_faults_N2_WrongJointConfigured(void)
{
    setup(2, 500u, NULL);
    sim_start_host(&sim, &opt);
    sim.d[1].drv.cfg.joint = 0; /* node 2 thinks it is joint 0 */
    scara_host_result_t r = sim_run(&sim, sim.t + 10000000u, true);
    TEST_ASSERT_EQUAL(SCARA_HOST_E_UPLOAD, r);
    check(r);
}

/* ---- stalls, host death ------------------------------------------------------------------- */

static void test_fw_faults_S1_HostPausesMidUpload(void)
{
    setup(2, 3000u, NULL);
    sim_start_host(&sim, &opt);
    while (sim.host.node[0].acked < 300u)
    {
        sim_run(&sim, sim.t + 1000u, true);
    }
    sim.host_active = false; /* SIGSTOP */
    sim_run(&sim, sim.t + 1500000u, false);
    TEST_ASSERT_EQUAL(SCARA_DRV_IDLE, scara_drive_state(&sim.d[0].drv));
    TEST_ASSERT_EQUAL_UINT32(1, scara_drive_counter(&sim.d[0].drv, SCARA_CNT_UPLOAD_TIMEOUTS));
    sim.host_active = true; /* SIGCONT: the host restarts the upload with a new session */
    scara_host_result_t r = sim_run(&sim, sim.t + 20000000u, true);
    TEST_ASSERT_EQUAL(SCARA_HOST_OK, r);
    check(r);
}

static void test_fw_faults_S2_S3_HostDiesMidRunThenNewHostClears(void)
{
    setup(2, 5000u, NULL);
    sim_start_host(&sim, &opt);
    TEST_ASSERT_EQUAL(SCARA_HOST_PENDING, run_until_index(2000u));
    sim.host_active = false; /* SIGKILL: nothing more from the host, not even heartbeats */
    sim.host.txq_count = 0;
    sim.host_txq.count = 0;
    const uint64_t death = sim.t;
    sim_run(&sim, sim.t + 500000u, false);
    for (int i = 0; i < 2; i++)
    {
        sim_drive_t *sd = &sim.d[i];
        TEST_ASSERT_EQUAL(SCARA_DRV_FAULT, scara_drive_state(&sd->drv));
        TEST_ASSERT_EQUAL_HEX16(SCARA_EMCY_HB_LOST, scara_drive_fault(&sd->drv));
        TEST_ASSERT_TRUE(sd->fault_us <= death + 60000u + 2000u);
        TEST_ASSERT_TRUE(sd->last_nonzero_us <= sd->fault_us + 2000u);
        TEST_ASSERT_EQUAL_UINT32(0, sd->violations);
    }
    /* S3: a restarted host without --clear-faults refuses; with it, the run succeeds */
    opt.sid_seed = 0x40;
    sim_start_host(&sim, &opt);
    TEST_ASSERT_EQUAL(SCARA_HOST_E_FAULT, sim_run(&sim, sim.t + 2000000u, true));
    opt.clear_faults = true;
    opt.sid_seed = 0x50;
    for (int i = 0; i < 2; i++)
    {
        sim.d[i].played_n = 0;
        sim.d[i].fault_us = 0;
    }
    sim_start_host(&sim, &opt);
    scara_host_result_t r = sim_run(&sim, sim.t + 20000000u, true);
    TEST_ASSERT_EQUAL(SCARA_HOST_OK, r);
    check(r);
}

static void test_fw_faults_S7_MissedTick(void)
{
    setup(2, 3000u, NULL);
    sim_start_host(&sim, &opt);
    TEST_ASSERT_EQUAL(SCARA_HOST_PENDING, run_until_index(1000u));
    sim.d[1].skip_ticks = 1; /* one late tick on drive 2 */
    scara_host_result_t r = sim_run(&sim, sim.t + 2000000u, true);
    TEST_ASSERT_EQUAL(SCARA_HOST_E_FAULT, r);
    check(r);
    TEST_ASSERT_EQUAL_HEX16(SCARA_EMCY_MISSED_TICK, scara_drive_fault(&sim.d[1].drv));
    TEST_ASSERT_EQUAL_HEX16(SCARA_EMCY_ABORT, scara_drive_fault(&sim.d[0].drv));
}

/* ---- bus-off, reboot, wrong node ---------------------------------------------------------- */

static void test_fw_faults_B3_DriveBusOffDuringRun(void)
{
    setup(2, 3000u, NULL);
    sim_start_host(&sim, &opt);
    TEST_ASSERT_EQUAL(SCARA_HOST_PENDING, run_until_index(800u));
    scara_drive_bus_event(&sim.d[0].drv, SCARA_BUS_OFF);
    const uint64_t t_off = sim.t;
    sim.d[0].txq.count = 0; /* a bus-off controller sends nothing */
    sim_run(&sim, sim.t + 20000u, false);
    scara_drive_bus_event(&sim.d[0].drv, SCARA_BUS_ACTIVE); /* recovery: EMCY 0x8140 */
    scara_host_result_t r = sim_run(&sim, sim.t + 2000000u, true);
    TEST_ASSERT_EQUAL(SCARA_HOST_E_FAULT, r);
    check(r);
    TEST_ASSERT_EQUAL(SCARA_DRV_FAULT, scara_drive_state(&sim.d[0].drv));
    TEST_ASSERT_EQUAL_HEX16(SCARA_EMCY_BUS_OFF, scara_drive_fault(&sim.d[0].drv));
    TEST_ASSERT_TRUE(sim.d[0].last_nonzero_us <= t_off);
    TEST_ASSERT_EQUAL(SCARA_DRV_FAULT, scara_drive_state(&sim.d[1].drv)); /* host ABORTed it */
}

/* The host's controller goes bus-off mid-run: it can send nothing (no ABORT reaches the bus),
 * so the drives must stop on their own, by the host heartbeat timeout. */
static void test_fw_faults_B1_HostBusOffSendsNothingDrivesStopByTimeout(void)
{
    setup(2, 3000u, NULL);
    sim_start_host(&sim, &opt);
    TEST_ASSERT_EQUAL(SCARA_HOST_PENDING, run_until_index(300u));
    const uint64_t t_off = sim.t;
    sim.host_bus_off = true;
    sim.host_txq.count = 0; /* what was waiting in the controller is gone with bus-off */
    scara_host_bus_fault(&sim.host, "bus-off", sim.t);
    const scara_host_result_t r = sim_run(&sim, sim.t + 100000u, true);
    TEST_ASSERT_EQUAL(SCARA_HOST_E_BUS, r);
    sim_run(&sim, sim.t + 100000u, false);
    check(r);
    TEST_ASSERT_EQUAL_UINT32_MESSAGE(0, sim.host_tx_while_off, "a bus-off host kept sending");
    for (int i = 0; i < 2; i++)
    {
        TEST_ASSERT_EQUAL(SCARA_DRV_FAULT, scara_drive_state(&sim.d[i].drv));
        TEST_ASSERT_EQUAL_HEX16(SCARA_EMCY_HB_LOST, scara_drive_fault(&sim.d[i].drv));
        /* the last heartbeat left at most one host period before the bus-off */
        TEST_ASSERT_TRUE(sim.d[i].fault_us <= t_off + 60000u + 2000u);
    }
}

/* Issue 12 item 2: the host dies mid-run while another node keeps sending host heartbeats
 * with the next sequence numbers. Only the host run that armed the drives may keep them
 * running: they must stop within the heartbeat timeout. */
static void test_fw_faults_S4_ForeignHeartbeatsDoNotKeepDrivesRunning(void)
{
    setup(2, 5000u, NULL);
    sim_start_host(&sim, &opt);
    TEST_ASSERT_EQUAL(SCARA_HOST_PENDING, run_until_index(1000u));
    sim.host_active = false; /* SIGKILL */
    sim.host.txq_count = 0;
    sim.host_txq.count = 0;
    const uint64_t death = sim.t;
    uint8_t seq = sim.host.host_seq;
    for (int n = 0; n < 200; n++)
    { /* 2 s of an impostor's heartbeats, every 10 ms */
        scara_proto_host_hb_t hb;
        scara_frame_t f;
        memset(&hb, 0, sizeof hb);
        memset(&f, 0, sizeof f);
        hb.host_seq = seq++;
        f.id = SCARA_PROTO_ID_HOST_HB;
        f.len = SCARA_PROTO_LEN_HOST_HB;
        (void)scara_proto_host_hb_pack(f.data, &hb, sizeof f.data);
        sim_host_inject(&sim, &f);
        sim_run(&sim, sim.t + 10000u, false);
    }
    for (int i = 0; i < 2; i++)
    {
        sim_drive_t *sd = &sim.d[i];
        printf("S4 drive %d: %s, fault 0x%04x, played %u of 5000\n", i + 1,
               scara_drive_state_str(scara_drive_state(&sd->drv)), scara_drive_fault(&sd->drv), sd->played_n);
        TEST_ASSERT_EQUAL(SCARA_DRV_FAULT, scara_drive_state(&sd->drv));
        TEST_ASSERT_EQUAL_HEX16(SCARA_EMCY_HB_LOST, scara_drive_fault(&sd->drv));
        TEST_ASSERT_TRUE(sd->fault_us <= death + 60000u + 2000u);
        TEST_ASSERT_TRUE(sd->last_nonzero_us <= sd->fault_us + 2000u);
        TEST_ASSERT_TRUE(sim_played_prefix_matches(&sim, i));
    }
}

static void test_fw_faults_P1_DriveRebootsMidUpload(void)
{
    setup(2, 3000u, NULL);
    sim_start_host(&sim, &opt);
    while (sim.host.node[1].acked < 400u)
    {
        sim_run(&sim, sim.t + 1000u, true);
    }
    sim_reboot(&sim, 1);
    scara_host_result_t r = sim_run(&sim, sim.t + 20000000u, true);
    TEST_ASSERT_EQUAL(SCARA_HOST_OK, r);
    check(r);
    TEST_ASSERT_TRUE(sim.host.node[1].uploads >= 2u);
}

static void test_fw_faults_P1_DriveRebootsMidRun(void)
{
    setup(2, 3000u, NULL);
    sim_start_host(&sim, &opt);
    TEST_ASSERT_EQUAL(SCARA_HOST_PENDING, run_until_index(1000u));
    sim_reboot(&sim, 1);
    scara_host_result_t r = sim_run(&sim, sim.t + 2000000u, true);
    TEST_ASSERT_EQUAL(SCARA_HOST_E_FAULT, r);
    check(r);
}

static void test_fw_faults_N3_DuplicateNodeIdRefusedBeforeStart(void)
{
    setup(3, 1000u, NULL);
    sim.d[2].drv.cfg.node = 1; /* a third drive also answers as node 1 */
    sim.d[2].drv.cfg.joint = 0;
    sim_start_host(&sim, &opt);
    sim.host.n = 2; /* the host knows nodes 1 and 2 */
    scara_host_result_t r = sim_run(&sim, sim.t + 20000000u, true);
    printf("duplicate node id: %s (%s)\n", scara_host_result_str(r), sim.host.why ? sim.host.why : "");
    TEST_ASSERT_EQUAL(SCARA_HOST_E_NO_NODE, r);
    TEST_ASSERT_EQUAL_UINT32_MESSAGE(0, sim.start_frames, "START was sent");
    for (int i = 0; i < 3; i++)
    {
        TEST_ASSERT_EQUAL_UINT32(0, sim.d[i].violations);
        TEST_ASSERT_EQUAL_UINT32_MESSAGE(0, sim.d[i].nonzero_outputs, "a drive moved");
        TEST_ASSERT_EQUAL_UINT32(0, sim.d[i].played_n);
        TEST_ASSERT_NOT_EQUAL(SCARA_DRV_RUNNING, scara_drive_state(&sim.d[i].drv));
    }
}

/* ---- drive log records (issue 11 item 1) -------------------------------------------------- */

static uint32_t log_count[2], log_bad[2], run_frames, run_bits, run_log_frames;
static uint32_t log_dec;
static uint64_t run_t0, run_t1;

static sim_action_t watch_log(sim_t *s, int sender, int receiver, scara_frame_t *f)
{
    if (receiver != (sender == SIM_HOST ? 0 : SIM_HOST))
    {
        return SIM_DELIVER; /* count each frame once, at its first receiver */
    }
    if (s->host.phase == SCARA_HOST_PH_RUN)
    {
        run_t0 = run_frames == 0u ? s->t : run_t0;
        run_t1 = s->t;
        run_frames++;
        run_bits += 55u + 10u * f->len;
    }
    if ((f->id & SCARA_PROTO_FN_MASK) == SCARA_PROTO_FN_LOG && sender >= 0 && sender < 2)
    {
        scara_proto_log_t m;
        scara_vtab_header_t h;
        (void)scara_proto_log_unpack(&m, f->data, f->len);
        (void)scara_vtab_check(s->table, s->table_len, &h);
        const uint32_t k = log_count[sender] * log_dec; /* the n-th record is sample n * dec */
        const int16_t want = k < h.n_samples ? scara_vtab_sample(s->table, &h, (unsigned)sender, k) : 0;
        if (log_dec == 0u || m.log_seq != (uint8_t)(k / log_dec) || m.log_volt != want || m.log_pos != 0 ||
            m.log_curr != 0)
        {
            log_bad[sender]++;
        }
        log_count[sender]++;
        run_log_frames++;
    }
    return SIM_DELIVER;
}

/* With logging on, every record of both drives arrives in order, names its sample and carries
 * the applied voltage (1 mV per LSB in this table: LogVolt == the sample); the bus load while
 * playing is printed for the bus budget in firmware/protocol/README.md. */
static void test_fw_faults_L1_LogRecordsOfTwoDrivesWithinTheBusBudget(void)
{
    static const uint8_t decs[] = {0u, 1u, 2u, 5u};
    for (unsigned i = 0; i < 4u; i++)
    {
        const uint32_t n = 3000u;
        setup(2, n, watch_log);
        log_dec = decs[i];
        log_count[0] = log_count[1] = log_bad[0] = log_bad[1] = 0u;
        run_frames = run_bits = run_log_frames = 0u;
        opt.log_decimation = decs[i];
        const scara_host_result_t r = go(30000000u);
        TEST_ASSERT_EQUAL(SCARA_HOST_OK, r);
        check(r);
        for (int d = 0; d < 2; d++)
        {
            TEST_ASSERT_EQUAL_UINT32(decs[i] == 0u ? 0u : (n + decs[i] - 1u) / decs[i], log_count[d]);
            TEST_ASSERT_EQUAL_UINT32(0, log_bad[d]);
            TEST_ASSERT_EQUAL_UINT32(0, scara_drive_counter(&sim.d[d].drv, SCARA_CNT_TX_DROPPED));
        }
        /* the run phase: from START to the last DONE */
        const double secs = (double)(run_t1 - run_t0) * 1e-6;
        const double load = (double)run_bits / 1e6 / secs;
        printf("log budget, 2 drives, decimation %u: %.0f LOG frames/s, %.0f frames/s in all, "
               "bus load %.1f %% at 1 Mbit/s (worst-case stuffing)\n",
               decs[i], run_log_frames / secs, run_frames / secs, 100.0 * load);
        /* a budget with room for the upload of the next table and for faults to get through */
        TEST_ASSERT_TRUE(load < 0.40);
        sim_free(&sim);
    }
}

/* The whole matrix, once with version-1 tables (open loop) and once with version-2 tables
 * (closed loop with zero gains, so that every applied voltage is still the table's). */
static void run_matrix(void)
{
    RUN_TEST(test_fw_faults_CleanTwoJoints15000BitExact);
    RUN_TEST(test_fw_faults_D1_DropOneDataMidWindow);
    RUN_TEST(test_fw_faults_D2_DropLastData);
    RUN_TEST(test_fw_faults_D3_DropBeginThenItsAck);
    RUN_TEST(test_fw_faults_D4_DropAcksForThreeWindows);
    RUN_TEST(test_fw_faults_D4_AllAcksLostFailsInBoundedTime);
    RUN_TEST(test_fw_faults_D5_DropLoadedReply);
    RUN_TEST(test_fw_faults_D6_RandomLoss1Percent);
    RUN_TEST(test_fw_faults_D6_WholeRunsSucceedAt5PercentLoss);
    RUN_TEST(test_fw_faults_D6_WholeRunsSucceedAt10PercentLoss);
    RUN_TEST(test_fw_faults_D6_WholeRunsSucceedAt10PercentLossAtTheSender);
    RUN_TEST(test_fw_faults_D6_RandomLoss30PercentFailsCleanly);
    RUN_TEST(test_fw_faults_D7_StartLostToOneNode);
    RUN_TEST(test_fw_faults_D8_PartitionDuringRun);
    RUN_TEST(test_fw_faults_D9_DriveReportsLost);
    RUN_TEST(test_fw_faults_D10_HostAbortsWhenTheDrivesStartTooFarApart);
    RUN_TEST(test_fw_faults_D10_HostPlaysOnWhenTheStartSkewIsWithinTheLimit);
    RUN_TEST(test_fw_faults_U1_EveryDataTwice);
    RUN_TEST(test_fw_faults_U3_StartTwice);
    RUN_TEST(test_fw_faults_R1_SwapNeighbouringData);
    RUN_TEST(test_fw_faults_R2_StaleAckDeliveredLate);
    RUN_TEST(test_fw_faults_C1_BitFlipInData);
    RUN_TEST(test_fw_faults_C4_OverLimitTableRejected);
    RUN_TEST(test_fw_faults_N2_WrongJointConfigured);
    RUN_TEST(test_fw_faults_S1_HostPausesMidUpload);
    RUN_TEST(test_fw_faults_S2_S3_HostDiesMidRunThenNewHostClears);
    RUN_TEST(test_fw_faults_S4_ForeignHeartbeatsDoNotKeepDrivesRunning);
    RUN_TEST(test_fw_faults_S7_MissedTick);
    RUN_TEST(test_fw_faults_B3_DriveBusOffDuringRun);
    RUN_TEST(test_fw_faults_B1_HostBusOffSendsNothingDrivesStopByTimeout);
    RUN_TEST(test_fw_faults_P1_DriveRebootsMidUpload);
    RUN_TEST(test_fw_faults_P1_DriveRebootsMidRun);
    RUN_TEST(test_fw_faults_N3_DuplicateNodeIdRefusedBeforeStart);
}

int main(void)
{
    UNITY_BEGIN();
    sim_table_version = 1u;
    run_matrix();
    /* log records name the table's samples, which only a version-1 table applies as they are */
    RUN_TEST(test_fw_faults_L1_LogRecordsOfTwoDrivesWithinTheBusBudget);
    printf("-- the same matrix with version-2 tables --\n");
    sim_table_version = 2u;
    run_matrix();
    return UNITY_END();
}
