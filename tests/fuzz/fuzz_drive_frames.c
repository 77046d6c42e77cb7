/* fuzz_drive_frames.c: libFuzzer harness for the drive core's frame handling.
 *
 * The input is a program: each op byte selects a random frame (identifier from the ones the
 * drive listens to, random length, flags and payload), a tick, a time jump, a bus event, a
 * well-formed "valid run" macro (BEGIN, DATA, COMMIT, host heartbeat, ARM, START) so the fuzzer
 * reaches LOADED/ARMED/RUNNING, or a "corrupt run" that uploads the table with one defect
 * (a header field, the period, the LSB, a sample over max_abs, a sample under a stale CRC, a
 * wrong COMMIT CRC, a length mismatch, the wrong joint) and requires the matching rejection.
 *
 * After every op the invariants are asserted:
 *   - no non-zero output outside RUNNING; in RUNNING, sample k is sample k of the table this
 *     harness built (its own copy, not the drive's buffer) whenever the drive announced that
 *     table as LOADED (a table the fuzzer assembled itself must at least play its own CRC);
 *   - a corrupt upload is answered with its own ERR code, is discarded and never loaded;
 *   - the state is valid and a fault is latched exactly in FAULT;
 *   - counters never decrease; the TX queue stays within bounds.
 * Seeds: tests/fuzz/seeds-drive (tests/fuzz/make_drive_seeds.py writes them).
 * Build: clang -fsanitize=fuzzer,address,undefined (firmware/firmware.mk, `make fuzz-drive`).
 */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "scara_crc32c.h"
#include "scara_drive.h"
#include "scara_proto.h"
#include "scara_vtab.h"

#define N_SAMPLES 48u /* 19 DATA frames a table: short uploads keep executions fast */
#define TOKEN     0x4242u
#define BLOB_LEN  (SCARA_VTAB_HEADER_SIZE + 2u * N_SAMPLES)

static scara_drive_t drv;
static uint32_t clk;
static int16_t col[N_SAMPLES]; /* the table, as this harness built it */
static uint8_t table[BLOB_LEN + 4u];
static uint8_t blob[BLOB_LEN];
static uint32_t blob_crc, joint_crc;
static uint8_t sid = 1;
static uint8_t hb_seq;
/* what the drive said */
static uint32_t errs_seen; /* bit n: an ERR with ErrCode n was sent */
static uint32_t done_crc;
static int done_seen;

static void check(int cond)
{
    if (!cond)
    {
        abort();
    }
}

static uint32_t p_now(void *u)
{
    (void)u;
    return clk;
}

static bool p_send(void *u, const scara_frame_t *f)
{
    (void)u;
    check(f->len <= 8u);
    if ((clk & 7u) == 0u)
    {
        return false; /* sometimes refuse, to exercise the TX queue */
    }
    if ((f->id & SCARA_PROTO_FN_MASK) == SCARA_PROTO_FN_STATUS)
    {
        scara_proto_status_t st;
        (void)scara_proto_status_unpack(&st, f->data, f->len);
        if (st.kind == SCARA_KIND_ERR && st.err_code < 32u)
        {
            errs_seen |= 1u << st.err_code;
        }
        else if (st.kind == SCARA_KIND_DONE)
        {
            done_crc = st.done_played_crc;
            done_seen = 1;
        }
    }
    return true;
}

static void p_out(void *u, int16_t s, int32_t uv)
{
    (void)u;
    const scara_drive_state_t st = scara_drive_state(&drv);
    if (st != SCARA_DRV_RUNNING)
    {
        check(s == 0 && uv == 0);
        return;
    }
    const uint32_t k = scara_drive_index(&drv);
    check(k < drv.n_samples);
    if (drv.table_crc == joint_crc)
    {
        /* the drive verified this harness's table: compare with the harness's own copy */
        check(k < N_SAMPLES && s == col[k]);
        check(uv == (int32_t)s * 1000);
    }
}

static void rx(uint32_t id, const uint8_t *d, uint8_t len, uint8_t flags)
{
    scara_frame_t f;
    memset(&f, 0, sizeof f);
    f.id = id;
    f.len = len;
    f.flags = flags;
    memcpy(f.data, d, len > 8u ? 8u : len);
    scara_drive_rx(&drv, &f);
}

static void ctrl(scara_proto_ctrl_t *c)
{
    uint8_t b[8];
    scara_proto_ctrl_pack(b, c, 8);
    rx(c->opcode == SCARA_OP_START ? SCARA_PROTO_ID_CTRL_ALL : SCARA_PROTO_FN_CTRL | 1u, b, 8, 0);
}

static void host_hb(void)
{
    scara_proto_host_hb_t hb;
    uint8_t b[8];
    memset(&hb, 0, sizeof hb);
    hb.host_seq = hb_seq++;
    hb.host_token = TOKEN;
    scara_proto_host_hb_pack(b, &hb, 8);
    rx(SCARA_PROTO_ID_HOST_HB, b, SCARA_PROTO_LEN_HOST_HB, 0);
}

static void upload(const uint8_t *src, uint32_t len, uint8_t joint, uint32_t commit_crc, uint8_t upto)
{
    scara_proto_ctrl_t c;
    memset(&c, 0, sizeof c);
    sid = (uint8_t)(sid % 250u + 1u);
    host_hb();
    c.opcode = SCARA_OP_BEGIN;
    c.sid = sid;
    c.begin_len = len;
    c.begin_window = 16;
    c.begin_joint = joint;
    ctrl(&c);
    const uint16_t segs = (uint16_t)((len + 5u) / 6u);
    const uint16_t stop = upto < 200u ? (uint16_t)(segs * upto / 200u) : segs;
    for (uint16_t s = 0; s < stop; s++)
    {
        scara_proto_data_t m;
        uint8_t b[8];
        m.seg = s;
        m.tag = (uint8_t)(sid & 3u);
        m.data = 0;
        for (uint32_t i = 0; i < 6u && 6u * s + i < len; i++)
        {
            m.data |= (uint64_t)src[6u * s + i] << (8u * i);
        }
        scara_proto_data_pack(b, &m, 8);
        rx(SCARA_PROTO_FN_DATA | 1u, b, 8, 0);
    }
    c.opcode = SCARA_OP_COMMIT;
    c.commit_crc = commit_crc;
    ctrl(&c);
}

static void arm_and_start(uint8_t param)
{
    scara_proto_ctrl_t c;
    memset(&c, 0, sizeof c);
    c.sid = sid;
    c.opcode = SCARA_OP_ARM;
    c.arm_crc = joint_crc;
    c.arm_token = TOKEN;
    ctrl(&c);
    c.opcode = SCARA_OP_START;
    c.start_token = TOKEN;
    c.start_delay_us = 1000u * (param & 3u);
    ctrl(&c);
}

static void valid_run(uint8_t upto)
{
    upload(blob, BLOB_LEN, 0, blob_crc, upto);
    arm_and_start(upto);
}

static void put_u32(uint8_t *p, uint32_t v)
{
    for (unsigned i = 0; i < 4u; i++)
    {
        p[i] = (uint8_t)(v >> (8u * i));
    }
}

/* The table uploaded with one defect; the drive must answer with that defect's ERR code and
 * must not load it. */
static void corrupt_run(uint8_t kind, uint8_t p)
{
    static uint8_t bad[BLOB_LEN];
    memcpy(bad, blob, BLOB_LEN);
    uint32_t len = BLOB_LEN;
    uint8_t joint = 0;
    uint8_t want = 0;
    const unsigned at = SCARA_VTAB_HEADER_SIZE + 2u * (p % N_SAMPLES); /* one sample */
    switch (kind % 8u)
    {
    case 0: /* period_ns (offset 16) is not the drive's tick */
        put_u32(&bad[16], 1000000u + 1u + p);
        want = SCARA_ERR_BAD_HEADER;
        break;
    case 1: /* lsb_uv[0] (offset 20): max_abs * lsb beyond the drive's 24 V */
        put_u32(&bad[20], 24000000u / 1000u * 1000u + 1000u * (1u + p));
        want = SCARA_ERR_LIMIT;
        break;
    case 2: /* a sample over max_abs, the joint CRC made to match it */
        bad[at] = 0xFF;
        bad[at + 1u] = 0x7F; /* 32767 */
        put_u32(&bad[32], scara_crc32c(0, &bad[SCARA_VTAB_HEADER_SIZE], 2u * N_SAMPLES));
        want = SCARA_ERR_LIMIT;
        break;
    case 3: /* a sample changed under the header's joint CRC */
        bad[at] ^= (uint8_t)(1u + (p & 0x7Fu));
        want = SCARA_ERR_BAD_CRC;
        break;
    case 4: /* COMMIT names another blob CRC */
        want = SCARA_ERR_CRC_MISMATCH;
        break;
    case 5: /* n_samples (offset 12) disagrees with the length */
        put_u32(&bad[12], N_SAMPLES - 1u - (p % 8u));
        want = SCARA_ERR_BAD_HEADER;
        break;
    case 6: /* a table for another joint */
        joint = (uint8_t)(1u + p % 2u);
        want = SCARA_ERR_WRONG_JOINT;
        break;
    default: /* a reserved header byte (50..63) is not zero */
        bad[50u + p % 14u] = (uint8_t)(1u + (p >> 4));
        want = SCARA_ERR_BAD_HEADER;
        break;
    }
    const scara_drive_state_t before = scara_drive_state(&drv);
    const bool accepts_begin = before == SCARA_DRV_IDLE || before == SCARA_DRV_LOADING ||
                               before == SCARA_DRV_LOADED || before == SCARA_DRV_DONE;
    const uint32_t commit = kind % 8u == 4u ? blob_crc ^ (1u + p) : scara_crc32c(0, bad, len);
    errs_seen = 0u;
    const uint32_t table_before = drv.table_crc;
    /* the BEGIN repeats the upload in progress when that one has this session's id, length and
     * joint (the fuzzer opens such uploads with its own frames): the drive then keeps the
     * segments it has, and a corrupt segment that disagrees with one of them is refused as a
     * conflicting duplicate before the defect itself is seen; either way nothing is loaded */
    const bool repeat = before == SCARA_DRV_LOADING && drv.sid == (uint8_t)(sid % 250u + 1u) &&
                        drv.total_len == len && drv.cfg.joint == joint;
    upload(bad, len, joint, commit, 200u);
    const scara_drive_state_t after = scara_drive_state(&drv);
    if (kind % 8u == 6u && before == SCARA_DRV_LOADING)
    {
        /* the BEGIN is refused for its joint, but its DATA (the good table: only the joint of
         * the BEGIN is wrong) go to the upload in progress when it has the same session tag
         * (2 bits): that upload then fails its checks, or, opened with this very session id
         * and length, completes with the good table */
        check(after == SCARA_DRV_LOADING || after == SCARA_DRV_IDLE ||
              (after == SCARA_DRV_LOADED && drv.table_crc == joint_crc));
    }
    else if (!accepts_begin || kind % 8u == 6u)
    {
        /* BEGIN refused (state, or joint): the drive is as it was, its table included */
        check(after == before && drv.table_crc == table_before);
    }
    else
    {
        check(after == SCARA_DRV_IDLE && !drv.loaded); /* the upload was discarded */
    }
    if (accepts_begin && (clk & 7u) != 0u)
    {
        /* (when p_send refuses, the ERR waits in the TX queue) */
        check((errs_seen & (1u << want)) != 0u ||
              (repeat && (errs_seen & (1u << SCARA_ERR_CONFLICTING_DUP)) != 0u));
    }
}

static void setup_once(void)
{
    static int done;
    if (done)
    {
        return;
    }
    done = 1;
    const int16_t *cols[1] = {col};
    for (uint32_t k = 0; k < N_SAMPLES; k++)
    {
        col[k] = (int16_t)((int32_t)(k * 97u % 2001u) - 1000);
    }
    scara_vtab_header_t h;
    memset(&h, 0, sizeof h);
    h.n_joints = 1;
    h.n_samples = N_SAMPLES;
    h.period_ns = 1000000u;
    h.lsb_uv[0] = 1000u;
    size_t len = 0;
    if (scara_vtab_write(&h, cols, table, sizeof table, &len) != SCARA_OK)
    {
        abort();
    }
    memcpy(blob, table, sizeof blob);
    blob_crc = scara_crc32c(0, blob, sizeof blob);
    joint_crc = h.joint_crc[0];
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static const uint32_t ids[] = {SCARA_PROTO_ID_NMT,       SCARA_PROTO_ID_CTRL_ALL,
                                   SCARA_PROTO_ID_HOST_HB,   SCARA_PROTO_FN_CTRL | 1u,
                                   SCARA_PROTO_FN_DATA | 1u, SCARA_PROTO_FN_CTRL | 2u,
                                   SCARA_PROTO_FN_DATA | 2u, 0x181u};
    setup_once();
    scara_drive_config_t cfg;
    scara_drive_port_t port = {
        .user = NULL, .now_us = p_now, .send = p_send, .output = p_out, .align_tick = NULL};
    scara_drive_default_config(&cfg, 1);
    clk = 0xFFFF0000u; /* near the wrap of the 32-bit clock */
    hb_seq = 0;
    sid = 1; /* every input starts from the same state: the first upload is session 2 */
    done_seen = 0;
    check(scara_drive_init(&drv, &cfg, &port));
    uint32_t prev[SCARA_CNT_LAST] = {0};
    size_t i = 0;
    while (i < size)
    {
        const uint8_t op = data[i++];
        switch (op & 15u)
        {
        case 0:
        case 1:
        case 2:
        case 3:
        case 4:
        case 5:
        {
            uint8_t b[8] = {0};
            const uint8_t len = i < size ? (uint8_t)(data[i++] % 10u) : 8u;
            for (unsigned j = 0; j < 8u && i < size; j++)
            {
                b[j] = data[i++];
            }
            const uint8_t flags = (op & 0x80u) != 0u ? (uint8_t)((op >> 4) & 7u) : 0u;
            rx(ids[(op >> 4) & 7u], b, len > 8u ? 8u : len, flags);
            break;
        }
        case 6:
        case 7:
        case 8:
            clk += 1000u;
            scara_drive_tick(&drv);
            break;
        case 9:
            clk += (uint32_t)(i < size ? data[i++] : 1u) * 997u;
            scara_drive_tick(&drv);
            break;
        case 10:
            if (((op >> 4) & 7u) == 4u)
            {
                scara_drive_halt(&drv, op); /* the port stops the drive (a signal) */
            }
            else
            {
                scara_drive_bus_event(&drv, (scara_bus_event_t)((op >> 4) & 3u));
            }
            break;
        case 11:
            valid_run(i < size ? data[i++] : 200u);
            break;
        case 12:
            host_hb();
            break;
        case 13: /* many ticks with heartbeats: play a good part of the table */
            for (unsigned t = 0; t < 40u; t++)
            {
                clk += 1000u;
                if ((t % 10u) == 0u)
                {
                    host_hb();
                }
                scara_drive_tick(&drv);
            }
            break;
        case 14:
        {
            const uint8_t kind = i < size ? data[i++] : 0u;
            const uint8_t p = i < size ? data[i++] : 0u;
            corrupt_run(kind, p);
            break;
        }
        default:
            clk += (uint32_t)op;
            break;
        }
        /* invariants */
        const scara_drive_state_t st = scara_drive_state(&drv);
        check((unsigned)st <= (unsigned)SCARA_DRV_FAULT);
        check((st == SCARA_DRV_FAULT) == (scara_drive_fault(&drv) != 0u));
        check(drv.txq.count <= SCARA_DRIVE_TXQ);
        check(scara_drive_index(&drv) <= drv.n_samples || st != SCARA_DRV_RUNNING);
        if (done_seen)
        {
            /* DONE reports the CRC of what was played: the verified table's */
            check(done_crc == drv.table_crc);
            done_seen = 0;
        }
        for (unsigned c = 0; c < (unsigned)SCARA_CNT_LAST; c++)
        {
            const uint32_t v = scara_drive_counter(&drv, (scara_drive_counter_t)c);
            check(v >= prev[c]);
            prev[c] = v;
        }
    }
    return 0;
}
