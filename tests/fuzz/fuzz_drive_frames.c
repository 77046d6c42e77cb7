/* fuzz_drive_frames.c: libFuzzer harness for the drive core's frame handling.
 *
 * The input is a program: each op byte selects a random frame (identifier from the ones the
 * drive listens to, random length, flags and payload), a tick, a time jump, a bus event, or
 * a well-formed "valid run" macro (BEGIN, DATA, COMMIT, host heartbeat, ARM, START) so the
 * fuzzer reaches LOADED/ARMED/RUNNING. After every op the invariants are asserted:
 *   - no non-zero output outside RUNNING, and in RUNNING sample k equals table[k];
 *   - the state is valid and a fault is latched exactly in FAULT;
 *   - counters never decrease; the TX queue stays within bounds.
 * Build: clang -fsanitize=fuzzer,address,undefined (see firmware/firmware.mk `make fuzz`).
 */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "scara_crc32c.h"
#include "scara_drive.h"
#include "scara_proto.h"
#include "scara_vtab.h"

#define N_SAMPLES 300u

static scara_drive_t drv;
static uint32_t clk;
static uint8_t blob[SCARA_VTAB_HEADER_SIZE + 2u * N_SAMPLES];
static uint8_t table[SCARA_VTAB_HEADER_SIZE + 2u * N_SAMPLES + 4u];
static uint32_t blob_crc, joint_crc;
static uint8_t sid = 1;
static uint8_t hb_seq;

static void check(int cond)
{
    if (!cond) {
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
    return (clk & 7u) != 0u; /* sometimes refuse, to exercise the TX queue */
}
static void p_out(void *u, int16_t s, int32_t uv)
{
    (void)u;
    const scara_drive_state_t st = scara_drive_state(&drv);
    if (st != SCARA_DRV_RUNNING) {
        check(s == 0 && uv == 0);
        return;
    }
    const uint32_t k = scara_drive_index(&drv);
    check(k < drv.n_samples);
    const uint8_t *p = &drv.blob[SCARA_VTAB_HEADER_SIZE + 2u * k];
    check(s == (int16_t)(uint16_t)(p[0] | (p[1] << 8)));
    check(uv == (int32_t)s * drv.lsb_uv);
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
    uint8_t b[2] = {0, hb_seq++};
    rx(SCARA_PROTO_ID_HOST_HB, b, 2, 0);
}

static void valid_run(uint8_t upto)
{
    scara_proto_ctrl_t c;
    memset(&c, 0, sizeof c);
    sid = (uint8_t)(sid % 250u + 1u);
    host_hb();
    c.opcode = SCARA_OP_BEGIN;
    c.sid = sid;
    c.begin_len = sizeof blob;
    c.begin_window = 16;
    c.begin_joint = 0;
    ctrl(&c);
    const uint16_t segs = (uint16_t)((sizeof blob + 5u) / 6u);
    const uint16_t stop = upto < 200u ? (uint16_t)(segs * upto / 200u) : segs;
    for (uint16_t s = 0; s < stop; s++) {
        scara_proto_data_t m;
        uint8_t b[8];
        m.seg = s;
        m.tag = (uint8_t)(sid & 3u);
        m.data = 0;
        for (uint32_t i = 0; i < 6u && 6u * s + i < sizeof blob; i++) {
            m.data |= (uint64_t)blob[6u * s + i] << (8u * i);
        }
        scara_proto_data_pack(b, &m, 8);
        rx(SCARA_PROTO_FN_DATA | 1u, b, 8, 0);
    }
    c.opcode = SCARA_OP_COMMIT;
    c.commit_crc = blob_crc;
    ctrl(&c);
    c.opcode = SCARA_OP_ARM;
    c.arm_crc = joint_crc;
    ctrl(&c);
    c.opcode = SCARA_OP_START;
    c.start_token = (uint16_t)(upto * 7u);
    c.start_delay = (uint16_t)(upto & 3u);
    ctrl(&c);
}

static void setup_once(void)
{
    static int done;
    if (done) {
        return;
    }
    done = 1;
    static int16_t col[N_SAMPLES];
    const int16_t *cols[1] = {col};
    for (uint32_t k = 0; k < N_SAMPLES; k++) {
        col[k] = (int16_t)((int32_t)(k * 97u % 2001u) - 1000);
    }
    scara_vtab_header_t h;
    memset(&h, 0, sizeof h);
    h.n_joints = 1;
    h.n_samples = N_SAMPLES;
    h.period_ns = 1000000u;
    h.lsb_uv[0] = 1000u;
    size_t len = 0;
    if (scara_vtab_write(&h, cols, table, sizeof table, &len) != SCARA_OK) {
        abort();
    }
    memcpy(blob, table, sizeof blob);
    blob_crc = scara_crc32c(0, blob, sizeof blob);
    joint_crc = h.joint_crc[0];
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static const uint32_t ids[] = {SCARA_PROTO_ID_NMT, SCARA_PROTO_ID_CTRL_ALL,
                                   SCARA_PROTO_ID_HOST_HB, SCARA_PROTO_FN_CTRL | 1u,
                                   SCARA_PROTO_FN_DATA | 1u, SCARA_PROTO_FN_CTRL | 2u,
                                   SCARA_PROTO_FN_DATA | 2u, 0x181u};
    setup_once();
    scara_drive_config_t cfg;
    scara_drive_port_t port = {.user = NULL, .now_us = p_now, .send = p_send, .output = p_out, .align_tick = NULL};
    scara_drive_default_config(&cfg, 1);
    clk = 0xFFFF0000u; /* near the wrap of the 32-bit clock */
    hb_seq = 0;
    check(scara_drive_init(&drv, &cfg, &port));
    uint32_t prev[SCARA_CNT_LAST] = {0};
    size_t i = 0;
    while (i < size) {
        const uint8_t op = data[i++];
        switch (op & 15u) {
        case 0: case 1: case 2: case 3: case 4: case 5: {
            uint8_t b[8] = {0};
            const uint8_t len = i < size ? (uint8_t)(data[i++] % 10u) : 8u;
            for (unsigned j = 0; j < 8u && i < size; j++) {
                b[j] = data[i++];
            }
            const uint8_t flags = (op & 0x80u) != 0u ? (uint8_t)((op >> 4) & 7u) : 0u;
            rx(ids[(op >> 4) & 7u], b, len > 8u ? 8u : len, flags);
            break;
        }
        case 6: case 7: case 8:
            clk += 1000u;
            scara_drive_tick(&drv);
            break;
        case 9:
            clk += (uint32_t)(i < size ? data[i++] : 1u) * 997u;
            scara_drive_tick(&drv);
            break;
        case 10:
            scara_drive_bus_event(&drv, (scara_bus_event_t)((op >> 4) & 3u));
            break;
        case 11:
            valid_run(i < size ? data[i++] : 200u);
            break;
        case 12:
            host_hb();
            break;
        case 13: /* many ticks with heartbeats: play a good part of the table */
            for (unsigned t = 0; t < 40u; t++) {
                clk += 1000u;
                if ((t % 20u) == 0u) {
                    host_hb();
                }
                scara_drive_tick(&drv);
            }
            break;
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
        for (unsigned c = 0; c < (unsigned)SCARA_CNT_LAST; c++) {
            const uint32_t v = scara_drive_counter(&drv, (scara_drive_counter_t)c);
            check(v >= prev[c]);
            prev[c] = v;
        }
    }
    return 0;
}
