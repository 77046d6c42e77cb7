/* scara_cosim.c: see scara_cosim.h. */
#include "scara_cosim.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "scara_drive.h"
#include "scara_proto.h"
#include "scara_vtab.h"

#define HB_PERIOD_US 20000u

typedef struct cosim cosim_t;

typedef struct
{
    cosim_t *c;
    unsigned j;
} port_user_t;

/* The drive cores of one run and the host side around them. */
struct cosim
{
    scara_drive_t drv[SCARA_MAX_JOINTS];
    port_user_t users[SCARA_MAX_JOINTS]; /* the ports' user pointers */
    unsigned n;
    uint32_t period_us;
    uint32_t t0_us;    /* drive clock at tick 0 */
    uint32_t clock_us; /* the drives' clock now */
    uint32_t tick;     /* ticks done */
    uint8_t host_seq;
    double scale[SCARA_MAX_JOINTS];   /* rad (m) per count */
    int32_t counts[SCARA_MAX_JOINTS]; /* what the encoder reads at this tick */
    double u[SCARA_MAX_JOINTS];       /* V, the last output of each drive */
    int done[SCARA_MAX_JOINTS];       /* DONE seen */
    uint32_t done_crc[SCARA_MAX_JOINTS];
    uint16_t emcy[SCARA_MAX_JOINTS]; /* last non-zero EMCY code sent */
};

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

/* the host run token (protocol README, "ARM"): heartbeats, ARM and START all carry it */
#define COSIM_TOKEN 0x5A01u

static void rx_all(cosim_t *c, uint32_t id, const uint8_t *data, uint8_t len, uint32_t ts)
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

static void host_hb(cosim_t *c)
{
    scara_proto_host_hb_t hb;
    uint8_t b[8];
    memset(&hb, 0, sizeof hb);
    hb.host_seq = c->host_seq++;
    hb.host_token = COSIM_TOKEN; /* the run the drives are armed with */
    (void)scara_proto_host_hb_pack(b, &hb, sizeof b);
    rx_all(c, SCARA_PROTO_ID_HOST_HB, b, SCARA_PROTO_LEN_HOST_HB, 0u);
}

static void ctrl(cosim_t *c, uint32_t id, const scara_proto_ctrl_t *m, uint32_t ts)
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

/* Set up n drives (node j + 1, joint j) on the checked table h, load it, arm and start them so
 * that the next cosim_tick is tick 0. */
static scara_status_t cosim_init(cosim_t *c, const uint8_t *table, size_t len, const scara_vtab_header_t *hdr,
                                 const scara_motor_t motors[], unsigned n, uint32_t counts_per_rev, char *err,
                                 size_t errlen)
{
    const scara_vtab_header_t h = *hdr;
    memset(c, 0, sizeof *c);
    c->n = n;
    c->period_us = h.period_ns / 1000u;
    c->t0_us = 1000000u;
    c->clock_us = c->t0_us - 10u * c->period_us;
    for (unsigned j = 0; j < n; ++j)
    {
        c->users[j].c = c;
        c->users[j].j = j;
        c->scale[j] = 2.0 * 3.14159265358979323846 / ((double)counts_per_rev * motors[j].gear);
        scara_drive_config_t cfg;
        scara_drive_default_config(&cfg, (uint8_t)(j + 1u));
        cfg.joint = (uint8_t)j;
        cfg.period_us = c->period_us;
        cfg.late_us = c->period_us / 2u;
        cfg.v_limit_uv = (int32_t)(h.loop[j].u_sat_uv > 0x7FFFFFFFu ? 0x7FFFFFFFu : h.loop[j].u_sat_uv);
        const scara_drive_port_t port = {.user = &c->users[j],
                                         .now_us = p_now,
                                         .send = p_send,
                                         .output = p_out,
                                         .align_tick = NULL,
                                         .encoder = p_enc,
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
        m.arm_token = COSIM_TOKEN;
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
    m.start_token = COSIM_TOKEN;
    m.start_delay_us = c->period_us;
    ctrl(c, SCARA_PROTO_ID_CTRL_ALL, &m, c->clock_us);
    return SCARA_OK;
}

/* One tick: the encoders read q[j], every drive ticks, u[j] receives the voltage it applies
 * until the next tick; a host heartbeat every 20 ms while host_alive. */
static void cosim_tick(cosim_t *c, const double q[], double u[], int host_alive)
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

/* A failed step: the failure's fields into result, keeping its start and ends. */
static void copy_failure(scara_sim_result_t *result, const scara_sim_result_t *f)
{
    memcpy(result->failed_call, f->failed_call, sizeof result->failed_call);
    result->cvode_flag = f->cvode_flag;
    memcpy(result->cvode_flag_name, f->cvode_flag_name, sizeof result->cvode_flag_name);
    memcpy(result->message, f->message, sizeof result->message);
    result->fail_time = f->fail_time;
}

static void summarise(const cosim_t *c, const scara_vtab_header_t *h, double period,
                      scara_cosim_report_t *rep)
{
    rep->drives_ok = 1;
    for (unsigned j = 0; j < c->n; ++j)
    {
        const scara_drive_t *d = &c->drv[j];
        const scara_drive_loop_t *l = scara_drive_loop(d);
        scara_cosim_joint_t *o = &rep->joint[j];
        o->saturated_s = l != NULL ? l->sat_ticks * period : 0.0;
        o->error_peak = l != NULL ? (double)l->e_peak : (double)NAN;
        (void)snprintf(o->state, sizeof o->state, "%s", scara_drive_state_str(scara_drive_state(d)));
        o->running = scara_drive_state(d) == SCARA_DRV_RUNNING;
        o->fault = scara_drive_fault(d);
        o->emcy = c->emcy[j];
        o->done = c->done[j];
        o->done_crc = c->done_crc[j];
        o->done_crc_ok = c->done[j] && c->done_crc[j] == h->joint_crc[j];
        rep->drives_ok = rep->drives_ok && o->done_crc_ok && o->running;
    }
}

static void loop_errors(const cosim_t *c, double e[SCARA_MAX_JOINTS])
{
    for (unsigned j = 0; j < c->n; ++j)
    {
        const scara_drive_loop_t *l = scara_drive_loop(&c->drv[j]);
        e[j] = l != NULL ? (double)l->e_last : (double)NAN;
    }
}

scara_status_t scara_cosim_run(const uint8_t *table, size_t len, const scara_robot_t *robot,
                               const scara_motor_t plant_motors[], const scara_motor_t drive_motors[],
                               const scara_real_t q0[], const scara_real_t i0[], uint32_t counts_per_rev,
                               const scara_sim_opts_t *opts, scara_sim_observer_t observer, void *user,
                               scara_sim_result_t *result, scara_cosim_report_t *report)
{
    if (report == NULL)
    {
        return SCARA_E_ARG;
    }
    memset(report, 0, sizeof *report);
    char *msg = report->message;
    const size_t msglen = sizeof report->message;
    if (table == NULL || robot == NULL || plant_motors == NULL || drive_motors == NULL || q0 == NULL ||
        i0 == NULL || opts == NULL || result == NULL || counts_per_rev == 0u || robot->n_joints < 1u ||
        robot->n_joints > SCARA_MAX_JOINTS)
    {
        return refuse(msg, msglen, SCARA_E_ARG, "bad arguments");
    }
    memset(result, 0, sizeof *result);
    const unsigned n = robot->n_joints;
    scara_vtab_header_t h;
    if (scara_vtab_check(table, len, &h) != SCARA_OK || h.version != SCARA_VTAB_VERSION_2 || h.n_joints != n)
    {
        return refuse(msg, msglen, SCARA_E_FORMAT, "not a version-2 table of this arm");
    }
    const double period = (double)h.period_ns * 1e-9;
    /* the hold's work is settle_time / T ticks: bounded, whatever the period */
    const double hold = opts->settle_time / period;
    if (h.period_ns % 1000u != 0u || h.period_ns < 100000u || h.period_ns > 100000000u ||
        !(hold <= (double)SCARA_COSIM_MAX_TICKS))
    {
        (void)snprintf(msg, msglen,
                       "closed loop needs a period of whole microseconds from 100 us to 100 ms, and at "
                       "most %u ticks of hold (period %u ns, settle %g s)",
                       SCARA_COSIM_MAX_TICKS, (unsigned)h.period_ns, opts->settle_time);
        return SCARA_E_FORMAT;
    }
    cosim_t *c = malloc(sizeof *c);
    if (c == NULL)
    {
        return refuse(msg, msglen, SCARA_E_INTERNAL, "out of memory for the drive cores");
    }
    scara_status_t st = cosim_init(c, table, len, &h, drive_motors, n, counts_per_rev, msg, msglen);
    scara_sim_stepper_t *sp = NULL;
    if (st == SCARA_OK)
    {
        st = scara_sim_stepper_create(robot, plant_motors, q0, i0, opts, &sp);
        if (st != SCARA_OK)
        {
            (void)snprintf(msg, msglen, "the plant simulation refused its input: %s", scara_status_str(st));
        }
    }
    if (st != SCARA_OK)
    {
        free(c);
        return st;
    }
    report->n_samples = h.n_samples;
    /* at least the tick after the last sample: there the drives report DONE and start holding */
    uint64_t hold_ticks = (uint64_t)ceil(hold - 1e-9);
    report->hold_ticks = hold_ticks < 1u ? 1u : hold_ticks;
    const uint64_t ticks = h.n_samples + report->hold_ticks;
    double u[SCARA_MAX_JOINTS] = {0};
    scara_sim_point_t p;
    for (uint64_t k = 0; k <= ticks; ++k)
    {
        /* the state at tick k: the drives read it and decide the voltage of [kT, (k+1)T) */
        (void)scara_sim_stepper_point(sp, u, &p);
        if (k < ticks)
        {
            cosim_tick(c, p.q, u, 1);
            loop_errors(c, report->e);
            report->ticks = k + 1u;
            (void)scara_sim_stepper_point(sp, u, &p);
        }
        p.phase = k <= h.n_samples ? SCARA_SIM_PHASE_MOTION : SCARA_SIM_PHASE_SETTLE;
        if (k == 0)
        {
            result->start = p;
        }
        if (k == h.n_samples)
        {
            result->end_motion = p;
        }
        result->end_settle = p;
        if (observer != NULL && observer(&p, user) != 0)
        {
            result->stopped = 1;
            break;
        }
        if (k == ticks)
        {
            break;
        }
        st = scara_sim_stepper_step(sp, u, (double)(k + 1u) * period, NULL);
        if (st != SCARA_OK)
        {
            copy_failure(result, scara_sim_stepper_failure(sp));
            (void)snprintf(msg, msglen, "integrator failure at t = %.9g s: %s returned %s (%d)",
                           result->fail_time, result->failed_call, result->cvode_flag_name,
                           result->cvode_flag);
            break;
        }
    }
    (void)scara_sim_stepper_stats(sp, &result->stats);
    scara_sim_stepper_free(sp);
    summarise(c, &h, period, report);
    free(c);
    return st;
}
