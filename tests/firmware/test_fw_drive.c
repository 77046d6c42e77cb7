/* test_fw_drive.c: the drive core on its own, with an injected clock, frames and output. */
#include <string.h>

#include "fw_fake_port.h"
#include "fw_sim.h"
#include "scara_crc32c.h"
#include "scara_drive.h"
#include "scara_host.h"
#include "scara_proto.h"
#include "scara_vtab.h"
#include "unity.h"

/* ---- fake port --------------------------------------------------------------------------- */

static uint32_t clk;
static scara_frame_t txlog[4096];
static unsigned ntx;
static int16_t outs[40000];
static unsigned nout;
static unsigned nonzero_outside_running;
static scara_drive_t drv;
static uint8_t table[2 * 40000 + 128];
static uint32_t table_len;
static uint8_t blob[SCARA_DRIVE_BLOB_MAX];
static uint32_t blob_len, blob_crc_joint, n_samp;

static bool p_send(void *u, const scara_frame_t *f)
{
    (void)u;
    if (ntx < 4096u)
    {
        txlog[ntx++] = *f;
    }
    return true;
}
static void p_out(void *u, int16_t s, int32_t uv)
{
    (void)u;
    (void)uv;
    if (scara_drive_state(&drv) == SCARA_DRV_RUNNING)
    {
        if (nout < 40000u)
        {
            outs[nout++] = s;
        }
    }
    else if (s != 0)
    {
        nonzero_outside_running++;
    }
}

static void start_drive(uint8_t node)
{
    scara_drive_config_t cfg;
    scara_drive_port_t port = {
        .user = &clk, .now_us = fake_now_us, .send = p_send, .output = p_out, .align_tick = NULL};
    scara_drive_default_config(&cfg, node);
    clk = 5000000u;
    ntx = 0;
    nout = 0;
    nonzero_outside_running = 0;
    TEST_ASSERT_TRUE(scara_drive_init(&drv, &cfg, &port));
}

static void tick(unsigned n)
{
    for (unsigned i = 0; i < n; i++)
    {
        clk += 1000u;
        scara_drive_tick(&drv);
    }
}

/* the token of "our" host run in these tests */
#define TOKEN 0x4242u

static void host_hb(uint8_t seq)
{
    fake_host_hb(&drv, seq, TOKEN);
}

static void ctrl(uint8_t node, const scara_proto_ctrl_t *c)
{
    fake_ctrl(&drv, node == 0 ? SCARA_PROTO_ID_CTRL_ALL : SCARA_PROTO_FN_CTRL | node, c);
}

static void op(uint8_t node, uint8_t opcode, uint8_t sid, uint32_t arg32)
{
    scara_proto_ctrl_t c;
    memset(&c, 0, sizeof c);
    c.opcode = opcode;
    c.sid = sid;
    c.commit_crc = arg32;
    c.arm_crc = arg32;
    c.arm_token = TOKEN;
    c.query_what = (uint8_t)arg32;
    c.start_token = (uint16_t)arg32;
    c.start_delay_us = 2000u;
    ctrl(node, &c);
}

static void begin(uint8_t node, uint8_t sid, uint32_t len, uint8_t joint)
{
    scara_proto_ctrl_t c;
    memset(&c, 0, sizeof c);
    c.opcode = SCARA_OP_BEGIN;
    c.sid = sid;
    c.begin_len = len;
    c.begin_window = 32;
    c.begin_joint = joint;
    ctrl(node, &c);
}

static void data(uint8_t node, uint8_t sid, uint16_t seg, const uint8_t *src, uint32_t len)
{
    fake_data(&drv, node, seg, (uint8_t)(sid & 3u), src, len);
}

static void make(uint32_t n)
{
    uint32_t per = 0;
    table_len = sim_make_table(table, sizeof table, 2, n);
    TEST_ASSERT_TRUE(table_len > 0);
    blob_len = scara_host_make_blob(table, table_len, 0, blob, sizeof blob, &blob_crc_joint, &n_samp, &per);
    TEST_ASSERT_EQUAL_UINT32(64u + 2u * n, blob_len);
}

static void upload(uint8_t sid)
{
    begin(1, sid, blob_len, 0);
    for (uint16_t s = 0; s < (blob_len + 5) / 6 && scara_drive_state(&drv) == SCARA_DRV_LOADING; s++)
    {
        data(1, sid, s, blob, blob_len);
    }
    if (scara_drive_state(&drv) == SCARA_DRV_LOADING)
    {
        op(1, SCARA_OP_COMMIT, sid, scara_crc32c(0, blob, blob_len));
    }
}

static const scara_frame_t *last_status(uint8_t kind)
{
    for (unsigned i = ntx; i-- > 0;)
    {
        if ((txlog[i].id & 0x780u) == SCARA_PROTO_FN_STATUS && txlog[i].data[0] == kind)
        {
            return &txlog[i];
        }
    }
    return NULL;
}

static uint8_t last_err_code(void)
{
    const scara_frame_t *f = last_status(SCARA_KIND_ERR);
    return f == NULL ? 0u : f->data[3];
}

static void to_loaded(uint32_t n)
{
    start_drive(1);
    make(n);
    tick(1);
    host_hb(0);
    upload(7);
    TEST_ASSERT_EQUAL(SCARA_DRV_LOADED, scara_drive_state(&drv));
}

void setUp(void)
{
}
void tearDown(void)
{
}

/* ---- tests ------------------------------------------------------------------------------- */

static void test_fw_drive_BootsToIdleWithBootHeartbeat(void)
{
    start_drive(1);
    TEST_ASSERT_EQUAL(SCARA_DRV_BOOT, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_UINT32(SCARA_PROTO_FN_HB | 1u, txlog[0].id);
    TEST_ASSERT_EQUAL_UINT8(SCARA_ST_BOOT, txlog[0].data[0]);
    tick(1);
    TEST_ASSERT_EQUAL(SCARA_DRV_IDLE, scara_drive_state(&drv));
}

static void test_fw_drive_CleanRunPlaysTableBitForBit(void)
{
    scara_vtab_header_t h;
    to_loaded(3000);
    const scara_frame_t *ld = last_status(SCARA_KIND_LOADED);
    TEST_ASSERT_NOT_NULL(ld);
    op(1, SCARA_OP_ARM, 7, blob_crc_joint);
    TEST_ASSERT_EQUAL(SCARA_DRV_ARMED, scara_drive_state(&drv));
    op(0, SCARA_OP_START, 0, TOKEN);
    TEST_ASSERT_EQUAL(SCARA_DRV_RUNNING, scara_drive_state(&drv));
    for (unsigned i = 0; i < 3010u; i++)
    {
        if ((i % 20u) == 0u)
        {
            host_hb((uint8_t)(1u + i / 20u));
        }
        tick(1);
    }
    TEST_ASSERT_EQUAL(SCARA_DRV_DONE, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_UINT32(3000u, nout);
    TEST_ASSERT_EQUAL(SCARA_OK, scara_vtab_check(table, table_len, &h));
    for (uint32_t k = 0; k < 3000u; k++)
    {
        TEST_ASSERT_EQUAL_INT16(scara_vtab_sample(table, &h, 0, k), outs[k]);
    }
    const scara_frame_t *done = last_status(SCARA_KIND_DONE);
    TEST_ASSERT_NOT_NULL(done);
    scara_proto_status_t st;
    scara_proto_status_unpack(&st, done->data, 8);
    TEST_ASSERT_EQUAL_HEX32(h.joint_crc[0], st.done_played_crc);
    TEST_ASSERT_EQUAL_UINT32(0, nonzero_outside_running);
}

static void test_fw_drive_DuplicateBeginDoesNotReset(void)
{
    start_drive(1);
    make(1000);
    tick(1);
    begin(1, 9, blob_len, 0);
    for (uint16_t s = 0; s < 100; s++)
    {
        data(1, 9, s, blob, blob_len);
    }
    begin(1, 9, blob_len, 0); /* U2: same sid and length */
    TEST_ASSERT_EQUAL_UINT16(100, drv.next_seg);
    TEST_ASSERT_EQUAL_UINT32(1, scara_drive_counter(&drv, SCARA_CNT_CTRL_DUP));
}

/* Found by the fuzzer: a BEGIN with the session's id and length but another joint is no
 * repeat: it is refused (WRONG_JOINT) and the upload in progress goes on. */
static void test_fw_drive_RepeatedBeginForAnotherJointIsRefused(void)
{
    start_drive(1);
    make(1000);
    tick(1);
    begin(1, 9, blob_len, 0);
    for (uint16_t s = 0; s < 100; s++)
    {
        data(1, 9, s, blob, blob_len);
    }
    begin(1, 9, blob_len, 1);
    TEST_ASSERT_EQUAL_UINT8(SCARA_ERR_WRONG_JOINT, last_err_code());
    TEST_ASSERT_EQUAL(SCARA_DRV_LOADING, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_UINT16(100, drv.next_seg);
    TEST_ASSERT_EQUAL_UINT32(0, scara_drive_counter(&drv, SCARA_CNT_CTRL_DUP));
}

static void test_fw_drive_ConflictingDuplicateAbortsUpload(void)
{
    uint8_t other[SCARA_DRIVE_BLOB_MAX];
    start_drive(1);
    make(1000);
    tick(1);
    begin(1, 9, blob_len, 0);
    for (uint16_t s = 0; s < 50; s++)
    {
        data(1, 9, s, blob, blob_len);
    }
    data(1, 9, 20, blob, blob_len); /* same bytes: a plain duplicate */
    TEST_ASSERT_EQUAL_UINT32(1, scara_drive_counter(&drv, SCARA_CNT_SEG_DUP));
    memcpy(other, blob, blob_len);
    other[6 * 20 + 3] ^= 0x40u;
    data(1, 9, 20, other, blob_len); /* U5: different bytes */
    TEST_ASSERT_EQUAL(SCARA_DRV_IDLE, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_UINT8(SCARA_ERR_CONFLICTING_DUP, last_err_code());
    TEST_ASSERT_EQUAL_UINT32(1, scara_drive_counter(&drv, SCARA_CNT_SEQ_CONFLICT));
}

static void test_fw_drive_GapAnswersOneNack(void)
{
    start_drive(1);
    make(1000);
    tick(1);
    begin(1, 9, blob_len, 0);
    data(1, 9, 0, blob, blob_len);
    unsigned before = ntx;
    data(1, 9, 2, blob, blob_len);
    data(1, 9, 3, blob, blob_len);
    data(1, 9, 4, blob, blob_len);
    TEST_ASSERT_EQUAL_UINT(before + 1u, ntx); /* exactly one NACK for the missing segment */
    scara_proto_status_t st;
    scara_proto_status_unpack(&st, txlog[ntx - 1].data, 8);
    TEST_ASSERT_EQUAL_UINT8(SCARA_KIND_UPLOAD_ACK, st.kind);
    TEST_ASSERT_EQUAL_UINT16(1, st.ack_next_seg);
    TEST_ASSERT_EQUAL_UINT8(1, st.ack_nack);
    TEST_ASSERT_EQUAL_UINT32(3, scara_drive_counter(&drv, SCARA_CNT_SEG_GAP));
}

static void test_fw_drive_OldSessionDataIsStale(void)
{
    start_drive(1);
    make(500);
    tick(1);
    host_hb(0);
    begin(1, 5, blob_len, 0);
    data(1, 5, 0, blob, blob_len);
    begin(1, 6, blob_len, 0);      /* new session */
    data(1, 5, 0, blob, blob_len); /* R4: old tag */
    TEST_ASSERT_EQUAL_UINT32(1, scara_drive_counter(&drv, SCARA_CNT_SEG_STALE));
    TEST_ASSERT_EQUAL_UINT16(0, drv.next_seg);
    for (uint16_t s = 0; s < (blob_len + 5) / 6; s++)
    {
        data(1, 6, s, blob, blob_len);
    }
    op(1, SCARA_OP_COMMIT, 6, scara_crc32c(0, blob, blob_len));
    TEST_ASSERT_EQUAL(SCARA_DRV_LOADED, scara_drive_state(&drv));
}

static void test_fw_drive_StartBeforeArmRejected(void)
{
    to_loaded(200);
    op(0, SCARA_OP_START, 0, 1);
    TEST_ASSERT_EQUAL(SCARA_DRV_LOADED, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_UINT8(SCARA_ERR_BAD_STATE, last_err_code());
    tick(50);
    TEST_ASSERT_EQUAL_UINT(0, nout);
}

static void test_fw_drive_RepeatedCommandsAreIdempotent(void)
{
    to_loaded(200);
    op(1, SCARA_OP_COMMIT, 7, scara_crc32c(0, blob, blob_len)); /* COMMIT again */
    TEST_ASSERT_EQUAL(SCARA_DRV_LOADED, scara_drive_state(&drv));
    op(1, SCARA_OP_ARM, 7, blob_crc_joint);
    op(1, SCARA_OP_ARM, 7, blob_crc_joint);
    TEST_ASSERT_EQUAL(SCARA_DRV_ARMED, scara_drive_state(&drv));
    op(0, SCARA_OP_START, 0, TOKEN);
    tick(10);
    const uint32_t k = scara_drive_index(&drv);
    op(0, SCARA_OP_START, 0, TOKEN); /* U3: START x3 never restarts */
    op(0, SCARA_OP_START, 0, TOKEN);
    tick(1);
    TEST_ASSERT_EQUAL_UINT32(k + 1u, scara_drive_index(&drv));
    uint8_t nmt[2] = {SCARA_NMT_ABORT, 0};
    fake_rx(&drv, SCARA_PROTO_ID_NMT, nmt, 2);
    fake_rx(&drv, SCARA_PROTO_ID_NMT, nmt, 2);
    TEST_ASSERT_EQUAL(SCARA_DRV_FAULT, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_UINT32(1, scara_drive_counter(&drv, SCARA_CNT_FAULTS));
    TEST_ASSERT_EQUAL_UINT32(2, scara_drive_counter(&drv, SCARA_CNT_ABORTS));
    TEST_ASSERT_EQUAL_HEX16(SCARA_EMCY_ABORT, scara_drive_fault(&drv));
    host_hb(1);
    op(1, SCARA_OP_CLEAR_FAULT, 0, 0);
    op(1, SCARA_OP_CLEAR_FAULT, 0, 0);
    TEST_ASSERT_EQUAL(SCARA_DRV_IDLE, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_UINT32(0, nonzero_outside_running);
}

static void test_fw_drive_WrongLengthFramesCountedNoStateChange(void)
{
    const uint32_t ids[] = {SCARA_PROTO_ID_NMT, SCARA_PROTO_ID_HOST_HB, SCARA_PROTO_ID_CTRL_ALL,
                            SCARA_PROTO_FN_CTRL | 1u, SCARA_PROTO_FN_DATA | 1u};
    const uint8_t good[] = {SCARA_PROTO_LEN_NMT, SCARA_PROTO_LEN_HOST_HB, SCARA_PROTO_LEN_CTRL,
                            SCARA_PROTO_LEN_CTRL, SCARA_PROTO_LEN_DATA};
    uint8_t b[8] = {SCARA_NMT_ABORT, 0, 0, 0, 0, 0, 0, 0};
    to_loaded(100);
    uint32_t bad = 0;
    for (unsigned i = 0; i < 5; i++)
    {
        for (uint8_t len = 0; len <= 8; len++)
        {
            if (len == good[i])
            {
                continue;
            }
            b[0] = i == 0 ? SCARA_NMT_ABORT : SCARA_OP_CANCEL;
            fake_rx(&drv, ids[i], b, len);
            bad++;
        }
    }
    TEST_ASSERT_EQUAL(SCARA_DRV_LOADED, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_UINT32(bad, scara_drive_counter(&drv, SCARA_CNT_RX_BAD));
}

static void test_fw_drive_RtrAndEffIgnored(void)
{
    scara_frame_t f;
    to_loaded(100);
    memset(&f, 0, sizeof f);
    f.id = SCARA_PROTO_ID_NMT;
    f.len = 2;
    f.data[0] = SCARA_NMT_ABORT;
    f.flags = SCARA_FRAME_RTR;
    scara_drive_rx(&drv, &f);
    f.flags = SCARA_FRAME_EFF;
    scara_drive_rx(&drv, &f);
    TEST_ASSERT_EQUAL(SCARA_DRV_LOADED, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_UINT32(2, scara_drive_counter(&drv, SCARA_CNT_RX_BAD));
}

static void corrupt_upload(unsigned off, uint8_t value, bool unused)
{
    (void)unused;
    start_drive(1);
    make(300);
    tick(1);
    blob[off] = value;
    upload(3);
}

static void test_fw_drive_BadHeaderRejected(void)
{
    corrupt_upload(0, 'X', false); /* magic */
    TEST_ASSERT_EQUAL(SCARA_DRV_IDLE, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_UINT8(SCARA_ERR_BAD_HEADER, last_err_code());
    corrupt_upload(16, 0x41, false); /* period_ns != 1 ms */
    TEST_ASSERT_EQUAL_UINT8(SCARA_ERR_BAD_HEADER, last_err_code());
    corrupt_upload(12, 0x2D, false); /* n_samples disagrees with the upload length */
    TEST_ASSERT_EQUAL_UINT8(SCARA_ERR_BAD_HEADER, last_err_code());
    corrupt_upload(22, 0x7F, false); /* lsb_uv[0] huge: 0x7F0003E8 uV > 24 V limit */
    TEST_ASSERT_EQUAL_UINT8(SCARA_ERR_LIMIT, last_err_code());
    corrupt_upload(8, 4, false); /* n_joints beyond the format's maximum */
    TEST_ASSERT_EQUAL_UINT8(SCARA_ERR_BAD_HEADER, last_err_code());
    corrupt_upload(64 + 10, 0x55, false); /* a sample byte: joint CRC no longer matches */
    TEST_ASSERT_EQUAL_UINT8(SCARA_ERR_BAD_CRC, last_err_code());
    TEST_ASSERT_EQUAL(SCARA_DRV_IDLE, scara_drive_state(&drv));
}

static void test_fw_drive_WrongJointRejected(void)
{
    start_drive(1);
    make(100);
    tick(1);
    begin(1, 3, blob_len, 1); /* N2: joint 1 table for the joint-0 drive */
    TEST_ASSERT_EQUAL_UINT8(SCARA_ERR_WRONG_JOINT, last_err_code());
    TEST_ASSERT_EQUAL(SCARA_DRV_IDLE, scara_drive_state(&drv));
}

static void test_fw_drive_CommitCrcMismatchDiscards(void)
{
    start_drive(1);
    make(300);
    tick(1);
    begin(1, 4, blob_len, 0);
    for (uint16_t s = 0; s < (blob_len + 5) / 6; s++)
    {
        data(1, 4, s, blob, blob_len);
    }
    op(1, SCARA_OP_COMMIT, 4, 0xDEADBEEFu);
    TEST_ASSERT_EQUAL_UINT8(SCARA_ERR_CRC_MISMATCH, last_err_code());
    TEST_ASSERT_EQUAL(SCARA_DRV_IDLE, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_UINT32(1, scara_drive_counter(&drv, SCARA_CNT_CRC_ERRORS));
}

static void test_fw_drive_IncompleteCommitReportsFirstMissing(void)
{
    start_drive(1);
    make(300);
    tick(1);
    begin(1, 4, blob_len, 0);
    for (uint16_t s = 0; s < 40; s++)
    {
        data(1, 4, s, blob, blob_len);
    }
    op(1, SCARA_OP_COMMIT, 4, scara_crc32c(0, blob, blob_len));
    TEST_ASSERT_EQUAL_UINT8(SCARA_ERR_INCOMPLETE, last_err_code());
    TEST_ASSERT_EQUAL(SCARA_DRV_LOADING, scara_drive_state(&drv));
    scara_proto_status_t st;
    scara_proto_status_unpack(&st, last_status(SCARA_KIND_ERR)->data, 8);
    TEST_ASSERT_EQUAL_UINT32(40, st.err_detail);
}

static void test_fw_drive_ArmWithWrongCrcStaysLoaded(void)
{
    to_loaded(100);
    op(1, SCARA_OP_ARM, 7, blob_crc_joint ^ 1u);
    TEST_ASSERT_EQUAL(SCARA_DRV_LOADED, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_UINT8(SCARA_ERR_BAD_CRC, last_err_code());
}

static void test_fw_drive_SegmentBeyondTotalCounted(void)
{
    start_drive(1);
    make(100);
    tick(1);
    begin(1, 4, blob_len, 0);
    data(1, 4, 5000, blob, blob_len);
    TEST_ASSERT_EQUAL_UINT32(1, scara_drive_counter(&drv, SCARA_CNT_SEG_RANGE));
    TEST_ASSERT_EQUAL_UINT16(0, drv.next_seg);
}

static void test_fw_drive_ArmRequiresHostHeartbeat(void)
{
    start_drive(1);
    make(100);
    tick(1);
    upload(2);
    TEST_ASSERT_EQUAL(SCARA_DRV_LOADED, scara_drive_state(&drv));
    op(1, SCARA_OP_ARM, 2, blob_crc_joint);
    TEST_ASSERT_EQUAL_UINT8(SCARA_ERR_NOT_ALIVE, last_err_code());
    TEST_ASSERT_EQUAL(SCARA_DRV_LOADED, scara_drive_state(&drv));
}

static void test_fw_drive_ArmTimeoutReturnsToLoaded(void)
{
    to_loaded(100);
    op(1, SCARA_OP_ARM, 7, blob_crc_joint);
    for (unsigned i = 0; i < 5100u; i++)
    {
        if ((i % 20u) == 0u)
        {
            host_hb((uint8_t)(1u + i / 20u));
        }
        tick(1);
    }
    TEST_ASSERT_EQUAL(SCARA_DRV_LOADED, scara_drive_state(&drv)); /* S4 */
    TEST_ASSERT_EQUAL_UINT(0, nout);
}

static void test_fw_drive_HeartbeatLossFaultsWithinOneTick(void)
{
    to_loaded(3000);
    op(1, SCARA_OP_ARM, 7, blob_crc_joint);
    op(0, SCARA_OP_START, 0, TOKEN);
    const uint32_t last_hb = clk;
    unsigned ticks = 0;
    while (scara_drive_state(&drv) == SCARA_DRV_RUNNING && ticks < 1000u)
    {
        tick(1);
        ticks++;
    }
    TEST_ASSERT_EQUAL(SCARA_DRV_FAULT, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_HEX16(SCARA_EMCY_HB_LOST, scara_drive_fault(&drv));
    TEST_ASSERT_TRUE(clk - last_hb <= 60000u + 2000u); /* timeout + at most 2 ticks */
    TEST_ASSERT_EQUAL_UINT32(0, nonzero_outside_running);
    const scara_frame_t *f = &txlog[ntx - 1];
    TEST_ASSERT_EQUAL_UINT32(SCARA_PROTO_FN_EMCY | 1u, f->id);
}

/* Issue 12 item 7: lost host heartbeats are no fault while the silence stays short. */
static void test_fw_drive_HostHeartbeatGapsCountedNotFaulted(void)
{
    to_loaded(3000);
    op(1, SCARA_OP_ARM, 7, blob_crc_joint);
    op(0, SCARA_OP_START, 0, TOKEN);
    tick(10);
    host_hb(1);
    host_hb(2);
    tick(40);
    host_hb(5); /* two heartbeats lost: 40 ms of silence, below the 60 ms timeout */
    tick(40);
    host_hb(9);
    tick(10);
    TEST_ASSERT_EQUAL(SCARA_DRV_RUNNING, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_UINT32(2, scara_drive_counter(&drv, SCARA_CNT_HB_SEQ_GAPS));
}

/* Issue 12 item 2: once armed, only the arming run's heartbeats keep the drive going. */
static void test_fw_drive_ForeignHostHeartbeatsDoNotKeepRunDrive(void)
{
    to_loaded(3000);
    op(1, SCARA_OP_ARM, 7, blob_crc_joint);
    op(0, SCARA_OP_START, 0, TOKEN);
    tick(5);
    host_hb(1);
    const uint32_t last = clk;
    for (uint8_t i = 0; i < 20u && scara_drive_state(&drv) == SCARA_DRV_RUNNING; i++)
    {
        fake_host_hb(&drv, (uint8_t)(2u + i), TOKEN + 1u); /* the next numbers, another host run */
        tick(10);
    }
    TEST_ASSERT_EQUAL(SCARA_DRV_FAULT, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_HEX16(SCARA_EMCY_HB_LOST, scara_drive_fault(&drv));
    TEST_ASSERT_TRUE(clk - last <= 60000u + 10000u);
    TEST_ASSERT_TRUE(scara_drive_counter(&drv, SCARA_CNT_HB_FOREIGN) >= 5u);
    TEST_ASSERT_EQUAL_UINT32(0, nonzero_outside_running);
}

static void test_fw_drive_ArmRequiresTheArmingHostsHeartbeat(void)
{
    to_loaded(100);
    fake_host_hb(&drv, 3, TOKEN + 7u); /* the last heartbeat heard is another host's */
    op(1, SCARA_OP_ARM, 7, blob_crc_joint);
    TEST_ASSERT_EQUAL(SCARA_DRV_LOADED, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_UINT8(SCARA_ERR_NOT_ALIVE, last_err_code());
    host_hb(4);
    op(1, SCARA_OP_ARM, 7, blob_crc_joint);
    TEST_ASSERT_EQUAL(SCARA_DRV_ARMED, scara_drive_state(&drv));
}

static void test_fw_drive_StartWithAnotherTokenRefused(void)
{
    to_loaded(100);
    op(1, SCARA_OP_ARM, 7, blob_crc_joint);
    op(0, SCARA_OP_START, 0, TOKEN ^ 0x0100u);
    TEST_ASSERT_EQUAL(SCARA_DRV_ARMED, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_UINT8(SCARA_ERR_BAD_TOKEN, last_err_code());
    op(0, SCARA_OP_START, 0, TOKEN);
    TEST_ASSERT_EQUAL(SCARA_DRV_RUNNING, scara_drive_state(&drv));
}

/* START copies: each names the same instant; the first one received counts. */
static void test_fw_drive_LaterStartCopyNamesTheSameInstant(void)
{
    to_loaded(100);
    op(1, SCARA_OP_ARM, 7, blob_crc_joint);
    scara_proto_ctrl_t c;
    memset(&c, 0, sizeof c);
    c.opcode = SCARA_OP_START;
    c.start_token = TOKEN;
    clk += 4000u; /* copy 0 (delay 50 ms) was lost; copy 2 comes 4 ms later with 46 ms */
    const uint32_t due = clk + 46000u;
    c.start_delay_us = 46000u;
    ctrl(0, &c);
    TEST_ASSERT_EQUAL(SCARA_DRV_RUNNING, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_UINT32(due, drv.start_us);
    c.start_delay_us = 44000u; /* copy 3: ignored */
    clk += 2000u;
    ctrl(0, &c);
    TEST_ASSERT_EQUAL_UINT32(due, drv.start_us);
    TEST_ASSERT_EQUAL_UINT32(1, scara_drive_counter(&drv, SCARA_CNT_CTRL_DUP));
}

static void test_fw_drive_RxOverflowFaultsOnlyWhenActive(void)
{
    to_loaded(3000);
    scara_drive_bus_event(&drv, SCARA_BUS_RX_OVERFLOW); /* LOADED: counted, no fault */
    TEST_ASSERT_EQUAL(SCARA_DRV_LOADED, scara_drive_state(&drv));
    op(1, SCARA_OP_ARM, 7, blob_crc_joint);
    op(0, SCARA_OP_START, 0, TOKEN);
    tick(20);
    host_hb(1);
    TEST_ASSERT_TRUE(nout > 10u);
    const unsigned played = nout;
    scara_drive_bus_event(&drv, SCARA_BUS_RX_OVERFLOW); /* RUNNING: a command may be lost */
    TEST_ASSERT_EQUAL(SCARA_DRV_FAULT, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_HEX16(SCARA_EMCY_RX_OVERFLOW, scara_drive_fault(&drv));
    TEST_ASSERT_EQUAL_UINT32(2, scara_drive_counter(&drv, SCARA_CNT_RX_OVERFLOW));
    scara_proto_emcy_t e;
    scara_proto_emcy_unpack(&e, txlog[ntx - 1].data, 8);
    TEST_ASSERT_EQUAL_HEX16(SCARA_EMCY_RX_OVERFLOW, e.code);
    tick(10);
    TEST_ASSERT_EQUAL_UINT(played, nout); /* nothing more played */
    TEST_ASSERT_EQUAL_UINT32(0, nonzero_outside_running);
}

static void test_fw_drive_ErrorPassiveReportedOnceNotAFault(void)
{
    to_loaded(3000);
    op(1, SCARA_OP_ARM, 7, blob_crc_joint);
    op(0, SCARA_OP_START, 0, TOKEN);
    tick(5);
    host_hb(1);
    const unsigned before = ntx;
    scara_drive_bus_event(&drv, SCARA_BUS_PASSIVE);
    scara_drive_bus_event(&drv, SCARA_BUS_PASSIVE);
    TEST_ASSERT_EQUAL(SCARA_DRV_RUNNING, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_UINT(before + 1u, ntx); /* one EMCY for both */
    scara_proto_emcy_t e;
    scara_proto_emcy_unpack(&e, txlog[ntx - 1].data, 8);
    TEST_ASSERT_EQUAL_HEX16(SCARA_EMCY_ERROR_PASSIVE, e.code);
    TEST_ASSERT_EQUAL_UINT32(2, scara_drive_counter(&drv, SCARA_CNT_BUS_PASSIVE));
    tick(20); /* the heartbeat now carries FlagBusErr */
    scara_proto_hb_t hb;
    for (unsigned i = ntx; i-- > 0;)
    {
        if (txlog[i].id == (SCARA_PROTO_FN_HB | 1u))
        {
            scara_proto_hb_unpack(&hb, txlog[i].data, 8);
            break;
        }
    }
    TEST_ASSERT_EQUAL_UINT8(1, hb.flag_bus_err);
    TEST_ASSERT_EQUAL_UINT8(SCARA_ST_RUNNING, hb.state);
    host_hb(2);
    tick(10);
    TEST_ASSERT_EQUAL(SCARA_DRV_RUNNING, scara_drive_state(&drv));
}

/* Issue 12 item 6: the port stops the drive (SIGTERM): 0 V at once, FAULT, EMCY HALT. */
static void test_fw_drive_HaltAppliesZeroVoltsAndLatches(void)
{
    to_loaded(3000);
    op(1, SCARA_OP_ARM, 7, blob_crc_joint);
    op(0, SCARA_OP_START, 0, TOKEN);
    tick(30);
    host_hb(1);
    TEST_ASSERT_TRUE(drv.out_uv != 0);
    scara_drive_halt(&drv, 15u);
    TEST_ASSERT_EQUAL(SCARA_DRV_FAULT, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_HEX16(SCARA_EMCY_HALT, scara_drive_fault(&drv));
    TEST_ASSERT_EQUAL_INT32(0, drv.out_uv);
    scara_proto_emcy_t e;
    scara_proto_emcy_unpack(&e, txlog[ntx - 1].data, 8);
    TEST_ASSERT_EQUAL_HEX16(SCARA_EMCY_HALT, e.code);
    TEST_ASSERT_EQUAL_UINT32(15, e.detail);
    scara_drive_halt(&drv, 15u); /* twice: still 0 V, the cause kept */
    TEST_ASSERT_EQUAL_UINT32(1, scara_drive_counter(&drv, SCARA_CNT_FAULTS));
}

static void test_fw_drive_BusOffFaultsAndReportsRecovery(void)
{
    to_loaded(3000);
    op(1, SCARA_OP_ARM, 7, blob_crc_joint);
    op(0, SCARA_OP_START, 0, TOKEN);
    tick(10);
    host_hb(1);
    scara_drive_bus_event(&drv, SCARA_BUS_OFF);
    TEST_ASSERT_EQUAL(SCARA_DRV_FAULT, scara_drive_state(&drv));
    op(1, SCARA_OP_CLEAR_FAULT, 0, 0);
    TEST_ASSERT_EQUAL(SCARA_DRV_FAULT, scara_drive_state(&drv)); /* cause still present */
    scara_drive_bus_event(&drv, SCARA_BUS_ACTIVE);
    scara_proto_emcy_t e;
    scara_proto_emcy_unpack(&e, txlog[ntx - 1].data, 8);
    TEST_ASSERT_EQUAL_HEX16(SCARA_EMCY_BUS_OFF, e.code);
    TEST_ASSERT_EQUAL_UINT32(1, e.detail);
    TEST_ASSERT_EQUAL(SCARA_DRV_FAULT, scara_drive_state(&drv)); /* stays latched */
    op(1, SCARA_OP_CLEAR_FAULT, 0, 0);
    TEST_ASSERT_EQUAL(SCARA_DRV_IDLE, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_UINT32(1, scara_drive_counter(&drv, SCARA_CNT_BUS_OFF));
}

static void test_fw_drive_MissedTickFaults(void)
{
    to_loaded(3000);
    op(1, SCARA_OP_ARM, 7, blob_crc_joint);
    op(0, SCARA_OP_START, 0, TOKEN);
    tick(10);
    host_hb(1);
    clk += 1600u; /* one tick 1.6 ms late */
    tick(1);
    TEST_ASSERT_EQUAL(SCARA_DRV_FAULT, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_HEX16(SCARA_EMCY_MISSED_TICK, scara_drive_fault(&drv));
    TEST_ASSERT_EQUAL_UINT32(1, scara_drive_counter(&drv, SCARA_CNT_MISSED_TICKS));
}

static void test_fw_drive_OtherNodesFramesIgnored(void)
{
    start_drive(1);
    make(300);
    tick(1);
    host_hb(0);
    begin(1, 4, blob_len, 0);
    for (uint16_t s = 0; s < 10; s++)
    {
        data(1, 4, s, blob, blob_len);
    }
    begin(2, 4, blob_len, 1); /* N1: node 2's traffic */
    data(2, 4, 10, blob, blob_len);
    op(2, SCARA_OP_CANCEL, 4, 0);
    TEST_ASSERT_EQUAL(SCARA_DRV_LOADING, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_UINT16(10, drv.next_seg);
    TEST_ASSERT_EQUAL_UINT32(3, scara_drive_counter(&drv, SCARA_CNT_RX_FOREIGN));
}

static void test_fw_drive_AbortDuringUploadLatches(void)
{
    start_drive(2);
    make(300);
    tick(1);
    uint8_t nmt[2] = {SCARA_NMT_ABORT, 1}; /* addressed to node 1: not us */
    fake_rx(&drv, SCARA_PROTO_ID_NMT, nmt, 2);
    TEST_ASSERT_EQUAL(SCARA_DRV_IDLE, scara_drive_state(&drv));
    nmt[1] = 0; /* N5: broadcast */
    fake_rx(&drv, SCARA_PROTO_ID_NMT, nmt, 2);
    TEST_ASSERT_EQUAL(SCARA_DRV_FAULT, scara_drive_state(&drv));
    begin(2, 4, blob_len, 1);
    TEST_ASSERT_EQUAL_UINT8(SCARA_ERR_FAULTED, last_err_code());
}

static void test_fw_drive_UploadTimeoutReturnsToIdle(void)
{
    start_drive(1);
    make(300);
    tick(1);
    begin(1, 4, blob_len, 0);
    data(1, 4, 0, blob, blob_len);
    tick(1001);
    TEST_ASSERT_EQUAL(SCARA_DRV_IDLE, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_UINT8(SCARA_ERR_TIMEOUT, last_err_code());
    TEST_ASSERT_EQUAL_UINT32(1, scara_drive_counter(&drv, SCARA_CNT_UPLOAD_TIMEOUTS));
}

static void test_fw_drive_QueryCountersAndResetKeepsThem(void)
{
    start_drive(1);
    tick(1);
    uint8_t junk[3] = {1, 2, 3};
    fake_rx(&drv, SCARA_PROTO_ID_HOST_HB, junk, 3);
    ntx = 0;
    op(1, SCARA_OP_QUERY, 0, SCARA_QUERY_COUNTERS);
    TEST_ASSERT_EQUAL_UINT((unsigned)SCARA_CNT_LAST, ntx);
    scara_proto_status_t st;
    scara_proto_status_unpack(&st, txlog[SCARA_CNT_RX_BAD].data, 8);
    TEST_ASSERT_EQUAL_UINT8(SCARA_KIND_COUNTER, st.kind);
    TEST_ASSERT_EQUAL_UINT32(1, st.cnt_value);
    uint8_t nmt[2] = {SCARA_NMT_RESET, 1};
    fake_rx(&drv, SCARA_PROTO_ID_NMT, nmt, 2);
    TEST_ASSERT_EQUAL(SCARA_DRV_BOOT, scara_drive_state(&drv));
    TEST_ASSERT_EQUAL_UINT32(1, scara_drive_counter(&drv, SCARA_CNT_RX_BAD));
    TEST_ASSERT_TRUE(scara_drive_counter(&drv, SCARA_CNT_RX_FRAMES) >= 3u);
}

static void test_fw_drive_CapacityMaxAndOnePast(void)
{
    start_drive(1);
    tick(1);
    begin(1, 4, SCARA_DRIVE_BLOB_MAX, 0);
    TEST_ASSERT_EQUAL(SCARA_DRV_LOADING, scara_drive_state(&drv));
    begin(1, 5, SCARA_DRIVE_BLOB_MAX + 2u, 0);
    TEST_ASSERT_EQUAL_UINT8(SCARA_ERR_TOO_BIG, last_err_code());
}

static void test_fw_proto_GoldenFrames(void)
{
    /* the same bytes are asserted from the DBC by tests/py/test_can_dbc.py */
    scara_proto_ctrl_t c;
    uint8_t b[8];
    memset(&c, 0, sizeof c);
    c.opcode = SCARA_OP_BEGIN;
    c.sid = 0x21;
    c.begin_len = 30064u;
    c.begin_window = 64;
    c.begin_joint = 1;
    scara_proto_ctrl_pack(b, &c, 8);
    const uint8_t begin_bytes[8] = {0x10, 0x21, 0x70, 0x75, 0x00, 0x00, 0x40, 0x01};
    TEST_ASSERT_EQUAL_HEX8_ARRAY(begin_bytes, b, 8);
    scara_proto_data_t d;
    d.seg = 0x1234;
    d.tag = 2;
    d.data = 0x0000665544332211ull;
    scara_proto_data_pack(b, &d, 8);
    const uint8_t data_bytes[8] = {0x34, 0x92, 0x11, 0x22, 0x33, 0x44, 0x55, 0x66};
    TEST_ASSERT_EQUAL_HEX8_ARRAY(data_bytes, b, 8);
    scara_proto_hb_t hb;
    memset(&hb, 0, sizeof hb);
    hb.state = SCARA_ST_RUNNING;
    hb.seq = 9;
    hb.proto = 1;
    hb.flag_host_alive = 1;
    hb.fault = 0xFF05;
    scara_proto_hb_pack(b, &hb, 8);
    const uint8_t hb_bytes[6] = {0x05, 0x09, 0x01, 0x02, 0x05, 0xFF};
    TEST_ASSERT_EQUAL_HEX8_ARRAY(hb_bytes, b, 6);
    TEST_ASSERT_EQUAL_HEX32(0xE3069283u, scara_crc32c(0, "123456789", 9));
    TEST_ASSERT_EQUAL_HEX32(0x281u, SCARA_PROTO_FN_DATA | 1u);
    TEST_ASSERT_EQUAL_HEX32(0x000u, SCARA_PROTO_ID_NMT);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_fw_drive_BootsToIdleWithBootHeartbeat);
    RUN_TEST(test_fw_drive_CleanRunPlaysTableBitForBit);
    RUN_TEST(test_fw_drive_DuplicateBeginDoesNotReset);
    RUN_TEST(test_fw_drive_RepeatedBeginForAnotherJointIsRefused);
    RUN_TEST(test_fw_drive_ConflictingDuplicateAbortsUpload);
    RUN_TEST(test_fw_drive_GapAnswersOneNack);
    RUN_TEST(test_fw_drive_OldSessionDataIsStale);
    RUN_TEST(test_fw_drive_StartBeforeArmRejected);
    RUN_TEST(test_fw_drive_RepeatedCommandsAreIdempotent);
    RUN_TEST(test_fw_drive_WrongLengthFramesCountedNoStateChange);
    RUN_TEST(test_fw_drive_RtrAndEffIgnored);
    RUN_TEST(test_fw_drive_BadHeaderRejected);
    RUN_TEST(test_fw_drive_WrongJointRejected);
    RUN_TEST(test_fw_drive_CommitCrcMismatchDiscards);
    RUN_TEST(test_fw_drive_IncompleteCommitReportsFirstMissing);
    RUN_TEST(test_fw_drive_ArmWithWrongCrcStaysLoaded);
    RUN_TEST(test_fw_drive_SegmentBeyondTotalCounted);
    RUN_TEST(test_fw_drive_ArmRequiresHostHeartbeat);
    RUN_TEST(test_fw_drive_ArmTimeoutReturnsToLoaded);
    RUN_TEST(test_fw_drive_HeartbeatLossFaultsWithinOneTick);
    RUN_TEST(test_fw_drive_HostHeartbeatGapsCountedNotFaulted);
    RUN_TEST(test_fw_drive_ForeignHostHeartbeatsDoNotKeepRunDrive);
    RUN_TEST(test_fw_drive_ArmRequiresTheArmingHostsHeartbeat);
    RUN_TEST(test_fw_drive_StartWithAnotherTokenRefused);
    RUN_TEST(test_fw_drive_LaterStartCopyNamesTheSameInstant);
    RUN_TEST(test_fw_drive_RxOverflowFaultsOnlyWhenActive);
    RUN_TEST(test_fw_drive_ErrorPassiveReportedOnceNotAFault);
    RUN_TEST(test_fw_drive_HaltAppliesZeroVoltsAndLatches);
    RUN_TEST(test_fw_drive_BusOffFaultsAndReportsRecovery);
    RUN_TEST(test_fw_drive_MissedTickFaults);
    RUN_TEST(test_fw_drive_OtherNodesFramesIgnored);
    RUN_TEST(test_fw_drive_AbortDuringUploadLatches);
    RUN_TEST(test_fw_drive_UploadTimeoutReturnsToIdle);
    RUN_TEST(test_fw_drive_QueryCountersAndResetKeepsThem);
    RUN_TEST(test_fw_drive_CapacityMaxAndOnePast);
    RUN_TEST(test_fw_proto_GoldenFrames);
    return UNITY_END();
}
