/* scara_cosim.c: see scara_cosim.h. */
#include "scara_cosim.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "scara_proto.h"
#include "scara_vtab.h"

#define HB_PERIOD_US 20000u

typedef struct
{
    scara_cosim_t *c;
    unsigned j;
} port_user_t;

static port_user_t users[SCARA_MAX_JOINTS]; /* the ports' user pointers (one co-simulation) */

static uint32_t p_now(void *user)
{
    const port_user_t *pu = user;
    return pu->c->clock_us;
}

static bool p_send(void *user, const scara_frame_t *f)
{
    const port_user_t *pu = user;
    const uint32_t fn = f->id & SCARA_PROTO_FN_MASK;
    if (fn == SCARA_PROTO_FN_STATUS && f->data[0] == SCARA_KIND_DONE)
    {
        scara_proto_status_t st;
        (void)scara_proto_status_unpack(&st, f->data, f->len);
        pu->c->done[pu->j] = 1;
        pu->c->done_crc[pu->j] = st.done_played_crc;
    }
    else if (fn == SCARA_PROTO_FN_EMCY)
    {
        const uint16_t code = (uint16_t)(f->data[0] | (f->data[1] << 8));
        if (code != 0u)
        {
            pu->c->emcy[pu->j] = code;
        }
    }
    return true; /* the bus is ideal here: the drive's frames go nowhere */
}

static void p_out(void *user, int16_t sample, int32_t microvolts)
{
    const port_user_t *pu = user;
    (void)sample;
    pu->c->u[pu->j] = (double)microvolts * 1e-6;
}

static bool p_enc(void *user, int32_t *counts)
{
    const port_user_t *pu = user;
    *counts = pu->c->counts[pu->j];
    return true;
}

static void rx_all(scara_cosim_t *c, uint32_t id, const uint8_t *data, uint8_t len, uint32_t ts)
{
    scara_frame_t f;
    memset(&f, 0, sizeof f);
    f.id = id;
    f.len = len;
    f.ts_us = ts;
    memcpy(f.data, data, len);
    for (unsigned j = 0; j < c->n; ++j)
    {
        if (id == SCARA_PROTO_ID_HOST_HB || id == SCARA_PROTO_ID_CTRL_ALL ||
            (id & SCARA_PROTO_NODE_MASK) == j + 1u)
        {
            scara_drive_rx(&c->drv[j], &f);
        }
    }
}

static void host_hb(scara_cosim_t *c)
{
    scara_proto_host_hb_t hb;
    uint8_t b[8];
    memset(&hb, 0, sizeof hb);
    hb.host_seq = c->host_seq++;
    (void)scara_proto_host_hb_pack(b, &hb, sizeof b);
    rx_all(c, SCARA_PROTO_ID_HOST_HB, b, SCARA_PROTO_LEN_HOST_HB, 0u);
}

static void ctrl(scara_cosim_t *c, uint32_t id, const scara_proto_ctrl_t *m, uint32_t ts)
{
    uint8_t b[8];
    (void)scara_proto_ctrl_pack(b, m, sizeof b);
    rx_all(c, id, b, SCARA_PROTO_LEN_CTRL, ts);
}

static scara_status_t refuse(char *err, size_t errlen, scara_status_t st, const char *msg)
{
    if (err != NULL && errlen > 0)
    {
        (void)snprintf(err, errlen, "%s", msg);
    }
    return st;
}

scara_status_t scara_cosim_init(scara_cosim_t *c, const uint8_t *table, size_t len,
                                const scara_motor_t motors[], unsigned n, uint32_t counts_per_rev,
                                char *err, size_t errlen)
{
    scara_vtab_header_t h;
    if (c == NULL || table == NULL || motors == NULL || n < 1u || n > SCARA_MAX_JOINTS ||
        counts_per_rev == 0u)
    {
        return refuse(err, errlen, SCARA_E_ARG, "bad arguments");
    }
    if (scara_vtab_check(table, len, &h) != SCARA_OK || h.version != SCARA_VTAB_VERSION_2 ||
        h.n_joints != n)
    {
        return refuse(err, errlen, SCARA_E_FORMAT, "not a version-2 table of this arm");
    }
    if (h.period_ns % 1000u != 0u || h.period_ns < 100000u || h.period_ns > 100000000u)
    {
        return refuse(err, errlen, SCARA_E_FORMAT,
                      "the drives tick in whole microseconds from 100 us to 100 ms: the "
                      "table's period is not one of those");
    }
    memset(c, 0, sizeof *c);
    c->n = n;
    c->period_us = h.period_ns / 1000u;
    c->t0_us = 1000000u;
    c->clock_us = c->t0_us - 10u * c->period_us;
    for (unsigned j = 0; j < n; ++j)
    {
        users[j].c = c;
        users[j].j = j;
        c->scale[j] = 2.0 * 3.14159265358979323846 / ((double)counts_per_rev * motors[j].gear);
        scara_drive_config_t cfg;
        scara_drive_default_config(&cfg, (uint8_t)(j + 1u));
        cfg.joint = (uint8_t)j;
        cfg.period_us = c->period_us;
        cfg.late_us = c->period_us / 2u;
        cfg.v_limit_uv = (int32_t)(h.loop[j].u_sat_uv > 0x7FFFFFFFu ? 0x7FFFFFFFu
                                                                     : h.loop[j].u_sat_uv);
        const scara_drive_port_t port = {.user = &users[j], .now_us = p_now, .send = p_send,
                                         .output = p_out, .align_tick = NULL, .encoder = p_enc,
                                         .counts_per_rev = counts_per_rev,
                                         .gear = (float)motors[j].gear};
        if (!scara_drive_init(&c->drv[j], &cfg, &port))
        {
            return refuse(err, errlen, SCARA_E_ARG, "drive configuration refused");
        }
        scara_drive_tick(&c->drv[j]); /* BOOT -> IDLE */
        const scara_status_t st = scara_drive_load_table(&c->drv[j], table, len);
        if (st != SCARA_OK)
        {
            (void)snprintf(err, errlen, "joint %u's drive refused the table: %s", j + 1u,
                           scara_status_str(st));
            return st;
        }
    }
    host_hb(c);
    scara_proto_ctrl_t m;
    for (unsigned j = 0; j < n; ++j)
    {
        memset(&m, 0, sizeof m);
        m.opcode = SCARA_OP_ARM;
        m.arm_crc = h.joint_crc[j];
        ctrl(c, SCARA_PROTO_FN_CTRL | (j + 1u), &m, 0u);
        if (scara_drive_state(&c->drv[j]) != SCARA_DRV_ARMED)
        {
            (void)snprintf(err, errlen, "joint %u's drive did not arm", j + 1u);
            return SCARA_E_INTERNAL;
        }
    }
    /* START received one tick before sample 0, with a delay of one tick */
    c->clock_us = c->t0_us - c->period_us;
    memset(&m, 0, sizeof m);
    m.opcode = SCARA_OP_START;
    m.start_token = 0x5A01u;
    m.start_delay = 1u;
    ctrl(c, SCARA_PROTO_ID_CTRL_ALL, &m, c->clock_us);
    return SCARA_OK;
}

void scara_cosim_tick(scara_cosim_t *c, const double q[], double u[], int host_alive)
{
    c->clock_us = c->t0_us + c->tick * c->period_us;
    if (host_alive && (uint64_t)c->tick * c->period_us % HB_PERIOD_US < c->period_us)
    {
        host_hb(c);
    }
    for (unsigned j = 0; j < c->n; ++j)
    {
        c->counts[j] = (int32_t)floor(q[j] / c->scale[j]);
        scara_drive_tick(&c->drv[j]);
        u[j] = c->u[j];
    }
    c->tick++;
}
