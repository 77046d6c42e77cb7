/* tick_bench.c: a host build of the drive core for `valgrind --tool=callgrind`: loads a
 * 15000-sample table through the real frame path, then plays it; tools/bench/bench_can.py
 * divides the instructions inside scara_drive_tick by the number of ticks.
 *
 *   tick_bench        a version-1 table (open loop)
 *   tick_bench v2     a version-2 table (closed loop on an encoder that follows the reference
 *                     with a few counts of error), plus 2000 ticks of the hold after the end
 *                     (ticks counted until the hold is over, STOP ends it) */
#include <stdio.h>
#include <string.h>

#include "fw_fake_port.h"
#include "scara_crc32c.h"
#include "scara_drive.h"
#include "scara_proto.h"

#define N 15000u
static scara_drive_t drv;
static uint32_t clk = 1000000u;
static uint8_t blob[192u + 4u * N];
static volatile int32_t sink;

static int32_t enc_counts;
static bool p_enc(void *u, int32_t *c)
{
    (void)u;
    *c = enc_counts;
    return true;
}
static bool p_send(void *u, const scara_frame_t *f)
{
    (void)u;
    sink += f->data[0];
    return true;
}
static void p_out(void *u, int16_t s, int32_t uv)
{
    (void)u;
    sink += s + uv;
}

static void ctrl(const scara_proto_ctrl_t *c)
{
    fake_ctrl(&drv, c->opcode == SCARA_OP_START ? SCARA_PROTO_ID_CTRL_ALL : SCARA_PROTO_FN_CTRL | 1u, c);
}

int main(int argc, char **argv)
{
    const bool v2 = argc > 1 && strcmp(argv[1], "v2") == 0;
    static int16_t col[N];
    static int32_t qcol[N];
    const int16_t *cols[1] = {col};
    const int32_t *qcols[1] = {qcol};
    static uint8_t table[192u + 4u * N + 4u];
    for (uint32_t k = 0; k < N; k++)
    {
        col[k] = (int16_t)((int32_t)(k * 37u % 40001u) - 20000);
        qcol[k] = (int32_t)(k * 7u); /* 7 nrad a tick */
    }
    scara_vtab_header_t h;
    memset(&h, 0, sizeof h);
    h.n_joints = 1;
    h.n_samples = N;
    h.period_ns = 1000000u;
    h.lsb_uv[0] = 1000u;
    h.loop[0] = (scara_vtab_loop_t){.q_lsb_p = 1000u,
                                    .q0 = 0,
                                    .u_sat_uv = 24000000u,
                                    .u_hold = 0,
                                    .safe_state = SCARA_VTAB_SAFE_COAST,
                                    .kp = 30000.0f,
                                    .ki = 100000.0f,
                                    .kd = 300.0f,
                                    .tau_d = 0.0005f,
                                    .e_max = 0.1f};
    size_t len = 0;
    if ((v2 ? scara_vtab_write_v2(&h, cols, qcols, table, sizeof table, &len)
            : scara_vtab_write(&h, cols, table, sizeof table, &len)) != SCARA_OK)
    {
        return 1;
    }
    const size_t blob_len = scara_vtab_blob_size(&h);
    memcpy(blob, table, blob_len);
    scara_drive_config_t cfg;
    scara_drive_port_t port = {.user = &clk,
                               .now_us = fake_now_us,
                               .send = p_send,
                               .output = p_out,
                               .align_tick = NULL,
                               .encoder = p_enc,
                               .counts_per_rev = 16384u,
                               .gear = 60.0f};
    scara_drive_default_config(&cfg, 1);
    scara_drive_init(&drv, &cfg, &port);
    scara_drive_tick(&drv);
    uint8_t hb[SCARA_PROTO_LEN_HOST_HB] = {0, 0, 1, 0}; /* HostToken 1 */
    fake_rx(&drv, SCARA_PROTO_ID_HOST_HB, hb, SCARA_PROTO_LEN_HOST_HB);
    scara_proto_ctrl_t c;
    memset(&c, 0, sizeof c);
    c.opcode = SCARA_OP_BEGIN;
    c.sid = 1;
    c.begin_len = (uint32_t)blob_len;
    c.begin_window = 64;
    ctrl(&c);
    for (uint16_t s = 0; s < (blob_len + 5u) / 6u; s++)
    {
        fake_data(&drv, 1u, s, 1u, blob, (uint32_t)blob_len);
    }
    c.opcode = SCARA_OP_COMMIT;
    c.commit_crc = scara_crc32c(0, blob, blob_len);
    ctrl(&c);
    c.opcode = SCARA_OP_ARM;
    c.arm_crc = h.joint_crc[0];
    c.arm_token = 1;
    ctrl(&c);
    c.opcode = SCARA_OP_START;
    c.start_token = 1;
    c.start_delay_us = 1000;
    ctrl(&c);
    unsigned ticks = 0;
    unsigned hold_ticks = 0;
    const double counts_per_nrad = 16384.0 * 60.0 / 6.283185307179586 * 1e-9;
    while (scara_drive_state(&drv) == SCARA_DRV_RUNNING)
    {
        clk += 1000u;
        if ((ticks % 20u) == 0u)
        {
            hb[1]++;
            fake_rx(&drv, SCARA_PROTO_ID_HOST_HB, hb, SCARA_PROTO_LEN_HOST_HB);
        }
        /* an encoder a few counts off the reference */
        const uint32_t k = scara_drive_index(&drv);
        enc_counts = (int32_t)((double)(7u * (k < N ? k : N)) * counts_per_nrad) + (int32_t)(k % 5u) - 2;
        scara_drive_tick(&drv);
        ticks++;
        if (scara_drive_holding(&drv) && ++hold_ticks == 2000u)
        {
            c.opcode = SCARA_OP_STOP;
            ctrl(&c);
        }
    }
    printf("ticks %u state %s played_crc 0x%08x table 0x%08x%s\n", ticks,
           scara_drive_state_str(scara_drive_state(&drv)), scara_drive_played_crc(&drv), h.joint_crc[0],
           v2 ? " (version 2, closed loop, with 2000 hold ticks)" : "");
    return scara_drive_played_crc(&drv) == h.joint_crc[0] ? 0 : 1;
}
