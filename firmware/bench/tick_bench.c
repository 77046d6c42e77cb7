/* tick_bench.c: a host build of the drive core for `valgrind --tool=callgrind`: loads a
 * 15000-sample table through the real frame path, then plays it; tools/bench/bench_can.py
 * divides the instructions inside scara_drive_tick by the number of ticks. */
#include <stdio.h>
#include <string.h>

#include "scara_crc32c.h"
#include "scara_drive.h"
#include "scara_proto.h"

#define N 15000u
static scara_drive_t drv;
static uint32_t clk = 1000000u;
static uint8_t blob[64u + 2u * N];
static volatile int32_t sink;

static uint32_t p_now(void *u) { (void)u; return clk; }
static bool p_send(void *u, const scara_frame_t *f) { (void)u; sink += f->data[0]; return true; }
static void p_out(void *u, int16_t s, int32_t uv) { (void)u; sink += s + uv; }

static void rx(uint32_t id, const uint8_t *b, uint8_t len)
{
    scara_frame_t f;
    memset(&f, 0, sizeof f);
    f.id = id;
    f.len = len;
    memcpy(f.data, b, len);
    scara_drive_rx(&drv, &f);
}

static void ctrl(scara_proto_ctrl_t *c)
{
    uint8_t b[8];
    scara_proto_ctrl_pack(b, c, 8);
    rx(c->opcode == SCARA_OP_START ? SCARA_PROTO_ID_CTRL_ALL : SCARA_PROTO_FN_CTRL | 1u, b, 8);
}

int main(void)
{
    static int16_t col[N];
    const int16_t *cols[1] = {col};
    static uint8_t table[64u + 2u * N + 4u];
    for (uint32_t k = 0; k < N; k++) {
        col[k] = (int16_t)((int32_t)(k * 37u % 40001u) - 20000);
    }
    scara_vtab_header_t h;
    memset(&h, 0, sizeof h);
    h.n_joints = 1;
    h.n_samples = N;
    h.period_ns = 1000000u;
    h.lsb_uv[0] = 1000u;
    size_t len = 0;
    if (scara_vtab_write(&h, cols, table, sizeof table, &len) != SCARA_OK) {
        return 1;
    }
    memcpy(blob, table, sizeof blob);
    scara_drive_config_t cfg;
    scara_drive_port_t port = {NULL, p_now, p_send, p_out, NULL};
    scara_drive_default_config(&cfg, 1);
    scara_drive_init(&drv, &cfg, &port);
    scara_drive_tick(&drv);
    uint8_t hb[SCARA_PROTO_LEN_HOST_HB] = {0, 0, 1, 0}; /* HostToken 1 */
    rx(SCARA_PROTO_ID_HOST_HB, hb, SCARA_PROTO_LEN_HOST_HB);
    scara_proto_ctrl_t c;
    memset(&c, 0, sizeof c);
    c.opcode = SCARA_OP_BEGIN; c.sid = 1; c.begin_len = sizeof blob; c.begin_window = 64;
    ctrl(&c);
    for (uint16_t s = 0; s < (sizeof blob + 5u) / 6u; s++) {
        scara_proto_data_t m;
        uint8_t b[8];
        m.seg = s; m.tag = 1; m.data = 0;
        for (uint32_t i = 0; i < 6u && 6u * s + i < sizeof blob; i++) {
            m.data |= (uint64_t)blob[6u * s + i] << (8u * i);
        }
        scara_proto_data_pack(b, &m, 8);
        rx(SCARA_PROTO_FN_DATA | 1u, b, 8);
    }
    c.opcode = SCARA_OP_COMMIT; c.commit_crc = scara_crc32c(0, blob, sizeof blob); ctrl(&c);
    c.opcode = SCARA_OP_ARM; c.arm_crc = h.joint_crc[0]; c.arm_token = 1; ctrl(&c);
    c.opcode = SCARA_OP_START; c.start_token = 1; c.start_delay_us = 1000; ctrl(&c);
    unsigned ticks = 0;
    while (scara_drive_state(&drv) == SCARA_DRV_RUNNING) {
        clk += 1000u;
        if ((ticks % 20u) == 0u) {
            hb[1]++;
            rx(SCARA_PROTO_ID_HOST_HB, hb, SCARA_PROTO_LEN_HOST_HB);
        }
        scara_drive_tick(&drv);
        ticks++;
    }
    printf("ticks %u state %s played_crc 0x%08x table 0x%08x\n", ticks,
           scara_drive_state_str(scara_drive_state(&drv)), scara_drive_played_crc(&drv),
           h.joint_crc[0]);
    return scara_drive_played_crc(&drv) == h.joint_crc[0] ? 0 : 1;
}
