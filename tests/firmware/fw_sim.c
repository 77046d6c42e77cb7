/* fw_sim.c: see fw_sim.h. Test support code (host only; it may allocate). */
#include "fw_sim.h"

#include <stdlib.h>
#include <string.h>

#include "scara_proto.h"
#include "scara_vtab.h"

static uint8_t *blobs[SIM_MAX_DRIVES];
unsigned sim_table_version = 1u;

static void q_push(sim_queue_t *q, const scara_frame_t *f)
{
    q->q[(q->head + q->count) % SIM_QCAP] = *f;
    q->count++;
}

static bool q_full(const sim_queue_t *q)
{
    return q->count >= SIM_QCAP;
}

uint32_t sim_rand(sim_t *s)
{
    s->rng = s->rng * 1103515245u + 12345u;
    return (s->rng >> 8) % 1000000u;
}

/* ---- drive port -------------------------------------------------------------------------- */

static uint32_t drv_now(void *user)
{
    sim_drive_t *sd = user;
    return (uint32_t)((int64_t)sd->sim->t + sd->clock_offset_us);
}

static bool drv_send(void *user, const scara_frame_t *f)
{
    sim_drive_t *sd = user;
    if (sd->txq.count >= 8u)
    {
        return false; /* like three mailboxes plus a small driver queue */
    }
    q_push(&sd->txq, f);
    return true;
}

static void drv_output(void *user, int16_t sample, int32_t uv)
{
    sim_drive_t *sd = user;
    const scara_drive_state_t st = scara_drive_state(&sd->drv);
    (void)uv;
    if (sample != 0)
    {
        sd->nonzero_outputs++;
        sd->last_nonzero_us = sd->sim->t;
    }
    if (st != SCARA_DRV_RUNNING)
    {
        if (sample != 0)
        {
            sd->violations++; /* non-zero output outside RUNNING */
        }
        return;
    }
    const uint32_t k = scara_drive_index(&sd->drv);
    if (k >= sd->sim->table_samples)
    {
        return; /* a version-2 drive holding after the table: not a played sample */
    }
    if (k < sd->played_cap)
    {
        if (k + 1u > sd->played_n)
        {
            sd->played_n = k + 1u;
        }
        else if (k + 1u < sd->played_n)
        {
            sd->violations++; /* playback went backwards */
        }
        sd->played[k] = sample;
    }
    sd->last_sample = sample;
}

static bool drv_encoder(void *user, int32_t *counts)
{
    (void)user;
    *counts = 0; /* the fault matrix plays with zero gains: the position does not matter */
    return true;
}

static void drv_align(void *user, uint32_t t_us)
{
    sim_drive_t *sd = user;
    sd->next_tick_us = (uint64_t)((int64_t)t_us - sd->clock_offset_us);
    (void)0;
}

/* ---- host port --------------------------------------------------------------------------- */

static bool host_send(void *user, const scara_frame_t *f)
{
    sim_t *s = user;
    if (s->host_bus_off)
    {
        s->host_tx_while_off++;
        return false; /* a bus-off controller transmits nothing */
    }
    if (q_full(&s->host_txq) || s->host_txq.count >= 64u)
    {
        return false; /* back-pressure, like ENOBUFS */
    }
    q_push(&s->host_txq, f);
    return true;
}

/* ---- set-up ------------------------------------------------------------------------------ */

uint32_t sim_make_table(uint8_t *buf, uint32_t cap, unsigned n_joints, uint32_t n_samples)
{
    static int16_t col[SCARA_VTAB_MAX_JOINTS][40000];
    const int16_t *cols[SCARA_VTAB_MAX_JOINTS];
    scara_vtab_header_t h;
    size_t len = 0;
    memset(&h, 0, sizeof h);
    h.n_joints = (uint8_t)n_joints;
    h.n_samples = n_samples;
    h.period_ns = 1000000u;
    for (unsigned j = 0; j < n_joints; j++)
    {
        h.lsb_uv[j] = 1000u;
        for (uint32_t k = 0; k < n_samples; k++)
        {
            /* a ramp-and-fold pattern that exercises both signs and every byte value */
            int32_t v = (int32_t)((k * (37u + 11u * j) + 977u * j) % 40001u) - 20000;
            if (k == 0u || k + 1u == n_samples)
            {
                v = 0;
            }
            col[j][k] = (int16_t)v;
        }
        cols[j] = col[j];
    }
    if (sim_table_version == 2u)
    {
        static int32_t q[SCARA_VTAB_MAX_JOINTS][40000];
        const int32_t *qcols[SCARA_VTAB_MAX_JOINTS];
        for (unsigned j = 0; j < n_joints; j++)
        {
            for (uint32_t k = 0; k < n_samples; k++)
            {
                q[j][k] = (int32_t)k + 1;
            }
            qcols[j] = q[j];
            h.loop[j] = (scara_vtab_loop_t){.q_lsb_p = 1000u,
                                            .q0 = 0,
                                            .u_sat_uv = 24000000u,
                                            .u_hold = 0,
                                            .safe_state = SCARA_VTAB_SAFE_COAST,
                                            .kp = 0.0f,
                                            .ki = 0.0f,
                                            .kd = 0.0f,
                                            .tau_d = 0.0f,
                                            .e_max = 1.0f};
        }
        if (scara_vtab_write_v2(&h, cols, qcols, buf, cap, &len) != SCARA_OK)
        {
            return 0u;
        }
        return (uint32_t)len;
    }
    if (scara_vtab_write(&h, cols, buf, cap, &len) != SCARA_OK)
    {
        return 0u;
    }
    return (uint32_t)len;
}

void sim_init(sim_t *s, int n_drives, const uint8_t *table, uint32_t table_len)
{
    memset(s, 0, sizeof *s);
    s->n_drives = n_drives;
    s->host_poll_us = 100u;
    s->rng = 12345u;
    s->table = table;
    s->table_len = table_len;
    scara_vtab_header_t th;
    s->table_samples = scara_vtab_check(table, table_len, &th) == SCARA_OK ? th.n_samples : 0u;
    s->t = 1000000u; /* start at 1 s so that "time 0" is never special */
    for (int i = 0; i < n_drives; i++)
    {
        sim_drive_t *sd = &s->d[i];
        scara_drive_config_t cfg;
        scara_drive_port_t port = {.user = sd,
                                   .now_us = drv_now,
                                   .send = drv_send,
                                   .output = drv_output,
                                   .align_tick = drv_align,
                                   .encoder = drv_encoder,
                                   .counts_per_rev = 16384u,
                                   .gear = 60.0f};
        sd->sim = s;
        sd->idx = i;
        sd->clock_offset_us = 7777 * (i + 1); /* unrelated clocks */
        sd->next_tick_us = s->t + 137u * (unsigned)(i + 1);
        sd->played_cap = SCARA_DRIVE_MAX_SAMPLES;
        sd->played = calloc(sd->played_cap, sizeof(int16_t));
        scara_drive_default_config(&cfg, (uint8_t)(i + 1));
        (void)scara_drive_init(&sd->drv, &cfg, &port);
    }
}

void sim_reboot(sim_t *s, int i)
{
    sim_drive_t *sd = &s->d[i];
    const scara_drive_config_t cfg = sd->drv.cfg;
    const scara_drive_port_t port = sd->drv.port;
    (void)scara_drive_init(&sd->drv, &cfg, &port);
}

void sim_start_host(sim_t *s, const scara_host_opts_t *opt)
{
    scara_host_node_cfg_t nodes[SIM_MAX_DRIVES];
    for (int i = 0; i < s->n_drives; i++)
    {
        const scara_drive_config_t *cfg = &s->d[i].drv.cfg;
        uint32_t period_us = 0;
        if (blobs[i] == NULL)
        {
            blobs[i] = malloc(SCARA_DRIVE_BLOB_MAX);
        }
        nodes[i].node = cfg->node;
        nodes[i].joint = cfg->joint;
        nodes[i].blob = blobs[i];
        nodes[i].len =
            scara_host_make_blob(s->table, s->table_len, cfg->joint, blobs[i], SCARA_DRIVE_BLOB_MAX,
                                 &nodes[i].table_crc, &nodes[i].n_samples, &period_us);
    }
    scara_host_init(&s->host, opt, nodes, (unsigned)s->n_drives, host_send, s, s->t);
    s->host_active = true;
    s->host_started = true;
}

void sim_free(sim_t *s)
{
    for (int i = 0; i < s->n_drives; i++)
    {
        free(s->d[i].played);
        s->d[i].played = NULL;
    }
}

void sim_host_inject(sim_t *s, const scara_frame_t *f)
{
    q_push(&s->host_txq, f);
}

bool sim_played_prefix_matches(const sim_t *s, int i)
{
    const sim_drive_t *sd = &s->d[i];
    scara_vtab_header_t h;
    if (scara_vtab_check(s->table, s->table_len, &h) != SCARA_OK || sd->played_n > h.n_samples)
    {
        return false;
    }
    for (uint32_t k = 0; k < sd->played_n; k++)
    {
        if (sd->played[k] != scara_vtab_sample(s->table, &h, sd->drv.cfg.joint, k))
        {
            return false;
        }
    }
    return true;
}

bool sim_played_matches(const sim_t *s, int i)
{
    const sim_drive_t *sd = &s->d[i];
    scara_vtab_header_t h;
    if (scara_vtab_check(s->table, s->table_len, &h) != SCARA_OK)
    {
        return false;
    }
    const unsigned j = sd->drv.cfg.joint;
    if (sd->played_n != h.n_samples)
    {
        return false;
    }
    for (uint32_t k = 0; k < h.n_samples; k++)
    {
        if (sd->played[k] != scara_vtab_sample(s->table, &h, j, k))
        {
            return false;
        }
    }
    return true;
}

/* ---- the bus ----------------------------------------------------------------------------- */

static void deliver(sim_t *s, int sender, int receiver, const scara_frame_t *f0)
{
    scara_frame_t f = *f0;
    sim_action_t a = s->fault != NULL ? s->fault(s, sender, receiver, &f) : SIM_DELIVER;
    if (a == SIM_DROP)
    {
        return;
    }
    scara_frame_t *held = receiver == SIM_HOST ? &s->host_held : &s->d[receiver].held;
    bool *has_held = receiver == SIM_HOST ? &s->host_has_held : &s->d[receiver].has_held;
    if (a == SIM_HOLD && !*has_held)
    {
        *held = f;
        *has_held = true;
        return;
    }
    const int times = a == SIM_DUP ? 2 : 1;
    for (int r = 0; r < times + (*has_held ? 1 : 0); r++)
    {
        const scara_frame_t *g = r < times ? &f : held;
        scara_frame_t h = *g;
        if (receiver == SIM_HOST)
        {
            if (s->host_active)
            {
                scara_host_rx(&s->host, &h, s->t);
            }
        }
        else
        {
            sim_drive_t *sd = &s->d[receiver];
            h.ts_us = drv_now(sd);
            scara_drive_rx(&sd->drv, &h);
        }
    }
    *has_held = false;
}

static void bus_step(sim_t *s)
{
    /* arbitration: the lowest identifier among the queue heads wins */
    int winner = -2;
    uint32_t best = 0xFFFFFFFFu;
    if (s->host_txq.count > 0u)
    {
        best = s->host_txq.q[s->host_txq.head].id;
        winner = SIM_HOST;
    }
    for (int i = 0; i < s->n_drives; i++)
    {
        sim_queue_t *q = &s->d[i].txq;
        if (q->count > 0u && q->q[q->head].id < best)
        {
            best = q->q[q->head].id;
            winner = i;
        }
    }
    if (winner == -2)
    {
        return;
    }
    sim_queue_t *q = winner == SIM_HOST ? &s->host_txq : &s->d[winner].txq;
    const scara_frame_t f = q->q[q->head];
    q->head = (q->head + 1u) % SIM_QCAP;
    q->count--;
    const uint32_t bits = 55u + 10u * f.len; /* worst-case stuffing, 11-bit id, with IFS */
    s->bus_bits += bits;
    s->frames++;
    s->frames_by_fn[(f.id >> 7) & 15u]++;
    if (f.id == SCARA_PROTO_ID_CTRL_ALL && f.data[0] == SCARA_OP_START)
    {
        s->start_frames++;
    }
    s->bus_free_us = s->t + bits; /* 1 bit = 1 us at 1 Mbit/s */
    if (winner != SIM_HOST)
    {
        deliver(s, winner, SIM_HOST, &f);
    }
    for (int i = 0; i < s->n_drives; i++)
    {
        if (i != winner)
        {
            deliver(s, winner, i, &f);
        }
    }
}

static bool any_tx(const sim_t *s)
{
    if (s->host_txq.count > 0u)
    {
        return true;
    }
    for (int i = 0; i < s->n_drives; i++)
    {
        if (s->d[i].txq.count > 0u)
        {
            return true;
        }
    }
    return false;
}

scara_host_result_t sim_run(sim_t *s, uint64_t t_end_us, bool stop_on_result)
{
    uint64_t next_poll = s->t;
    scara_host_result_t r = s->host_started ? s->host.result : SCARA_HOST_PENDING;
    while (s->t < t_end_us)
    {
        /* events at time t */
        if (s->t >= s->bus_free_us && any_tx(s))
        {
            bus_step(s);
        }
        for (int i = 0; i < s->n_drives; i++)
        {
            sim_drive_t *sd = &s->d[i];
            if (!sd->tick_paused && s->t >= sd->next_tick_us)
            {
                sd->next_tick_us += sd->drv.cfg.period_us;
                if (sd->skip_ticks > 0)
                {
                    sd->skip_ticks--;
                }
                else
                {
                    scara_drive_tick(&sd->drv);
                }
                if (scara_drive_state(&sd->drv) == SCARA_DRV_FAULT && sd->fault_us == 0u)
                {
                    sd->fault_us = s->t;
                }
            }
            if (scara_drive_state(&sd->drv) == SCARA_DRV_FAULT && sd->fault_us == 0u)
            {
                sd->fault_us = s->t;
            }
        }
        if (s->host_started && s->host_active && s->t >= next_poll)
        {
            r = scara_host_poll(&s->host, s->t);
            next_poll = s->t + s->host_poll_us;
            if (stop_on_result && r != SCARA_HOST_PENDING)
            {
                /* let the last frames (ABORT) reach the drives */
                const uint64_t tail = s->t + 5000u;
                while (s->t < tail)
                {
                    if (s->t >= s->bus_free_us && any_tx(s))
                    {
                        bus_step(s);
                    }
                    for (int i = 0; i < s->n_drives; i++)
                    {
                        sim_drive_t *sd = &s->d[i];
                        if (!sd->tick_paused && s->t >= sd->next_tick_us)
                        {
                            sd->next_tick_us += sd->drv.cfg.period_us;
                            scara_drive_tick(&sd->drv);
                        }
                        if (scara_drive_state(&sd->drv) == SCARA_DRV_FAULT && sd->fault_us == 0u)
                        {
                            sd->fault_us = s->t;
                        }
                    }
                    s->t += 10u;
                }
                return r;
            }
        }
        /* next event */
        uint64_t nt = t_end_us;
        if (any_tx(s) && s->bus_free_us > s->t && s->bus_free_us < nt)
        {
            nt = s->bus_free_us;
        }
        if (any_tx(s) && s->bus_free_us <= s->t)
        {
            nt = s->t + 1u;
        }
        for (int i = 0; i < s->n_drives; i++)
        {
            if (!s->d[i].tick_paused && s->d[i].next_tick_us < nt)
            {
                nt = s->d[i].next_tick_us > s->t ? s->d[i].next_tick_us : s->t + 1u;
            }
        }
        if (s->host_started && s->host_active && next_poll < nt)
        {
            nt = next_poll > s->t ? next_poll : s->t + 1u;
        }
        s->t = nt;
    }
    return r;
}
