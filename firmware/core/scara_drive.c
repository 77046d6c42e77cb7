/* scara_drive.c: the drive protocol core. See scara_drive.h and firmware/protocol/README.md. */
#include "scara_drive.h"

#include <stddef.h>
#include <string.h>

#include "scara_crc32c.h"
#include "scara_proto.h"

/* No number written twice: the states and counters are the DBC's value tables. */
_Static_assert(SCARA_DRV_BOOT == SCARA_ST_BOOT && SCARA_DRV_IDLE == SCARA_ST_IDLE &&
                   SCARA_DRV_LOADING == SCARA_ST_LOADING && SCARA_DRV_LOADED == SCARA_ST_LOADED &&
                   SCARA_DRV_ARMED == SCARA_ST_ARMED && SCARA_DRV_RUNNING == SCARA_ST_RUNNING &&
                   SCARA_DRV_DONE == SCARA_ST_DONE && SCARA_DRV_FAULT == SCARA_ST_FAULT,
               "scara_drive_state_t must match the DBC's State values");
_Static_assert(SCARA_CNT_RX_FRAMES == SCARA_CAN_STATUS_N1_CNT_INDEX_RX_FRAMES_CHOICE &&
                   SCARA_CNT_CRC_ERRORS == SCARA_CAN_STATUS_N1_CNT_INDEX_CRC_ERRORS_CHOICE &&
                   SCARA_CNT_HB_SEQ_GAPS == SCARA_CAN_STATUS_N1_CNT_INDEX_HB_SEQ_GAPS_CHOICE &&
                   SCARA_CNT_MISSED_TICKS == SCARA_CAN_STATUS_N1_CNT_INDEX_MISSED_TICKS_CHOICE &&
                   SCARA_CNT_CTRL_REJECTED == SCARA_CAN_STATUS_N1_CNT_INDEX_CTRL_REJECTED_CHOICE &&
                   SCARA_CNT_HB_FOREIGN == SCARA_CAN_STATUS_N1_CNT_INDEX_HB_FOREIGN_CHOICE &&
                   SCARA_CNT_LAST == SCARA_CAN_STATUS_N1_CNT_INDEX_HB_FOREIGN_CHOICE + 1u,
               "scara_drive_counter_t must match the DBC's CntIndex values");

/* Longest START delay accepted: sample 0 is never scheduled further out than this. */
#define MAX_START_DELAY_US 10000000u

/* ---- small helpers ----------------------------------------------------------------------- */

static uint32_t now(const scara_drive_t *d)
{
    return d->port.now_us(d->port.user);
}

static bool elapsed(uint32_t t_now, uint32_t since, uint32_t interval)
{
    return (uint32_t)(t_now - since) >= interval;
}

static bool active_state(scara_drive_state_t s)
{
    return s == SCARA_DRV_ARMED || s == SCARA_DRV_RUNNING;
}

static void count(scara_drive_t *d, scara_drive_counter_t c)
{
    d->cnt[c]++;
}

static void txq_drain(scara_drive_t *d)
{
    while (d->txq.count > 0u)
    {
        const scara_drive_txf_t *c = &d->txq.q[d->txq.head];
        scara_frame_t f;
        memset(&f, 0, sizeof f);
        f.id = c->id;
        f.len = c->len;
        memcpy(f.data, c->data, sizeof f.data);
        if (!d->port.send(d->port.user, &f))
        {
            return;
        }
        d->txq.head = (uint8_t)((d->txq.head + 1u) & (SCARA_DRIVE_TXQ - 1u));
        d->txq.count--;
    }
}

static void tx(scara_drive_t *d, uint32_t fn, const uint8_t *data, uint8_t len)
{
    if (d->txq.count == 0u)
    {
        scara_frame_t f;
        memset(&f, 0, sizeof f);
        f.id = fn | d->cfg.node;
        f.len = len;
        memcpy(f.data, data, len);
        if (d->port.send(d->port.user, &f))
        {
            return;
        }
    }
    if (d->txq.count >= SCARA_DRIVE_TXQ)
    {
        count(d, SCARA_CNT_TX_DROPPED);
        return;
    }
    scara_drive_txf_t *q = &d->txq.q[(d->txq.head + d->txq.count) & (SCARA_DRIVE_TXQ - 1u)];
    memset(q, 0, sizeof *q);
    q->id = (uint16_t)(fn | d->cfg.node);
    q->len = len;
    memcpy(q->data, data, len);
    d->txq.count++;
}

static void send_status(scara_drive_t *d, const scara_proto_status_t *st)
{
    uint8_t b[8];
    (void)scara_proto_status_pack(b, st, sizeof b);
    tx(d, SCARA_PROTO_FN_STATUS, b, SCARA_PROTO_LEN_STATUS);
}

static void send_err(scara_drive_t *d, uint8_t code, uint32_t detail)
{
    scara_proto_status_t st;
    memset(&st, 0, sizeof st);
    st.kind = SCARA_KIND_ERR;
    st.err_sid = d->sid;
    st.err_state = (uint8_t)d->state;
    st.err_code = code;
    st.err_detail = detail;
    count(d, SCARA_CNT_CTRL_REJECTED);
    send_status(d, &st);
}

#define ACK_NACK  0x01u /* AckNack: a gap was seen, resend from AckNextSeg (go-back-N) */
#define ACK_REPLY 0x04u /* AckReply: answer to ACK_REQ or to a repeated BEGIN */

static void send_ack(scara_drive_t *d, uint8_t flags)
{
    scara_proto_status_t st;
    memset(&st, 0, sizeof st);
    st.kind = SCARA_KIND_UPLOAD_ACK;
    st.ack_sid = d->sid;
    st.ack_next_seg = d->next_seg;
    st.ack_credits = d->window;
    st.ack_nack = (flags & ACK_NACK) != 0u ? 1u : 0u;
    st.ack_complete = d->next_seg == d->n_segs ? 1u : 0u;
    st.ack_reply = (flags & ACK_REPLY) != 0u ? 1u : 0u;
    st.ack_state = (uint8_t)d->state;
    st.ack_dup = (uint8_t)(d->cnt[SCARA_CNT_SEG_DUP] & 0xFFu);
    send_status(d, &st);
}

static void send_run(scara_drive_t *d)
{
    scara_proto_status_t st;
    memset(&st, 0, sizeof st);
    st.kind = SCARA_KIND_RUN;
    st.run_token = (uint8_t)(d->token & 0xFFu);
    st.run_state = (uint8_t)d->state;
    st.run_fault = d->fault != 0u ? 1u : 0u;
    st.run_index = d->k;
    d->last_run_status_us = now(d);
    send_status(d, &st);
}

static void send_loaded(scara_drive_t *d)
{
    scara_proto_status_t st;
    memset(&st, 0, sizeof st);
    st.kind = SCARA_KIND_LOADED;
    st.ld_sid = d->sid;
    st.ld_state = (uint8_t)d->state;
    st.ld_joint = d->cfg.joint;
    st.ld_crc = d->table_crc;
    send_status(d, &st);
}

static void send_done(scara_drive_t *d)
{
    scara_proto_status_t st;
    memset(&st, 0, sizeof st);
    st.kind = SCARA_KIND_DONE;
    st.done_sid = d->sid;
    st.done_state = (uint8_t)d->state;
    st.done_joint = d->cfg.joint;
    st.done_played_crc = d->played_crc;
    send_status(d, &st);
}

static void send_info(scara_drive_t *d)
{
    scara_proto_status_t st;
    memset(&st, 0, sizeof st);
    st.kind = SCARA_KIND_INFO;
    st.info_proto = SCARA_PROTO_VERSION;
    st.info_state = (uint8_t)d->state;
    st.info_joint = d->cfg.joint;
    st.info_capacity = SCARA_DRIVE_MAX_SAMPLES;
    send_status(d, &st);
}

static void send_counters(scara_drive_t *d)
{
    scara_proto_status_t st;
    memset(&st, 0, sizeof st);
    st.kind = SCARA_KIND_COUNTER;
    for (unsigned i = 0; i < (unsigned)SCARA_CNT_LAST; i++)
    {
        st.cnt_index = (uint8_t)i;
        st.cnt_value = d->cnt[i];
        send_status(d, &st);
    }
}

static void send_hb(scara_drive_t *d)
{
    scara_proto_hb_t hb;
    uint8_t b[8];
    hb.state = (uint8_t)d->state;
    hb.seq = d->hb_seq;
    d->hb_seq = (uint8_t)(d->hb_seq + 1u);
    hb.proto = SCARA_PROTO_VERSION;
    hb.flag_fault = d->fault != 0u ? 1u : 0u;
    hb.flag_host_alive = d->host_alive ? 1u : 0u;
    hb.flag_loaded = d->loaded ? 1u : 0u;
    hb.flag_bus_err = d->bus_passive_seen ? 1u : 0u;
    hb.fault = d->fault;
    (void)scara_proto_hb_pack(b, &hb, sizeof b);
    d->last_hb_us = now(d);
    tx(d, SCARA_PROTO_FN_HB, b, SCARA_PROTO_LEN_HB);
}

static void send_emcy(scara_drive_t *d, uint16_t code, uint32_t detail)
{
    scara_proto_emcy_t e;
    uint8_t b[8];
    e.code = code;
    e.err_reg = code != 0u ? 0x11u : 0u; /* generic + communication, CiA 301 1001h bits */
    e.state = (uint8_t)d->state;
    e.detail = detail;
    (void)scara_proto_emcy_pack(b, &e, sizeof b);
    tx(d, SCARA_PROTO_FN_EMCY, b, SCARA_PROTO_LEN_EMCY);
}

static void safe_output(scara_drive_t *d)
{
    d->out_uv = 0;
    d->port.output(d->port.user, 0, 0);
}

/* Every transition goes through here: outputs are zeroed unless entering RUNNING (or FAULT
 * with the hold safe state, decided by the caller), and the heartbeat announces the new state
 * at once. */
static void enter(scara_drive_t *d, scara_drive_state_t s)
{
    const bool changed = s != d->state;
    d->state = s;
    if (s != SCARA_DRV_RUNNING)
    {
        d->loop.holding = false;
    }
    if (s != SCARA_DRV_FAULT)
    {
        d->loop.fault_hold = false;
    }
    if (s != SCARA_DRV_RUNNING && !d->loop.fault_hold)
    {
        safe_output(d); /* the output never outlives RUNNING, but for a gravity hold */
    }
    if (changed)
    {
        send_hb(d);
    }
}

static bool loop_fault_holds(scara_drive_t *d, uint16_t code);

static void fault(scara_drive_t *d, uint16_t code, uint32_t detail)
{
    if (d->state == SCARA_DRV_FAULT)
    {
        if (!d->loop.fault_hold)
        {
            safe_output(d);
        }
        return; /* the first cause stays latched */
    }
    count(d, SCARA_CNT_FAULTS);
    d->fault = code;
    d->loop.fault_hold = loop_fault_holds(d, code);
    if (!d->loop.fault_hold)
    {
        d->tick_valid = false;
    }
    enter(d, SCARA_DRV_FAULT);
    send_emcy(d, code, detail);
}

static void drop_upload(scara_drive_t *d)
{
    d->loaded = false;
    d->loop.active = false;
    d->header_ok = false;
    d->n_segs = 0u;
    d->next_seg = 0u;
    d->total_len = 0u;
    d->last_result_kind = 0u;
}

/* An upload error: answer ERR, discard the upload, back to IDLE (0 V throughout). */
static void fail_upload(scara_drive_t *d, uint8_t code, uint32_t detail)
{
    send_err(d, code, detail);
    drop_upload(d);
    enter(d, SCARA_DRV_IDLE);
}

/* ---- upload ------------------------------------------------------------------------------ */

/* The drive's own conditions on a well-formed table header (for an upload and for a table
 * loaded from memory): 0 if it can play joint cfg.joint, else an ERR code with its detail. */
static uint8_t header_refusal(const scara_drive_t *d, const scara_vtab_header_t *h, uint32_t *detail)
{
    const unsigned j = d->cfg.joint;
    const bool v2 = h->version == SCARA_VTAB_VERSION_2;
    const uint32_t cap = v2 ? SCARA_DRIVE_MAX_SAMPLES_V2 : SCARA_DRIVE_MAX_SAMPLES;
    const uint64_t limit = (uint64_t)d->cfg.v_limit_uv;
    if (h->n_joints <= j)
    {
        *detail = h->n_joints;
        return SCARA_ERR_WRONG_JOINT;
    }
    if (h->n_samples > cap)
    {
        *detail = h->n_samples;
        return SCARA_ERR_TOO_BIG;
    }
    if (h->period_ns != 1000u * d->cfg.period_us)
    {
        *detail = 3u;
        return SCARA_ERR_BAD_HEADER;
    }
    if (v2 && (d->port.encoder == NULL || d->loop.enc_scale <= 0.0f))
    {
        *detail = 4u; /* a version-2 table needs the encoder */
        return SCARA_ERR_BAD_HEADER;
    }
    if (h->lsb_uv[j] == 0u || h->lsb_uv[j] > limit || h->max_abs[j] < 0 ||
        (uint64_t)(uint16_t)h->max_abs[j] * h->lsb_uv[j] > limit || (v2 && h->loop[j].u_sat_uv > limit))
    {
        *detail = h->lsb_uv[j];
        return SCARA_ERR_LIMIT;
    }
    *detail = 0u;
    return 0u;
}

static bool loop_setup(scara_drive_t *d, const scara_vtab_header_t *h);

static void check_header(scara_drive_t *d)
{
    scara_vtab_header_t *h = &d->header;
    const size_t hs = scara_vtab_header_size_needed(d->blob, SCARA_VTAB_HEADER_SIZE);
    uint32_t detail = 0u;
    uint8_t why = 0u;
    if (scara_vtab_header_decode_len(d->blob, hs, h) != SCARA_OK)
    {
        fail_upload(d, SCARA_ERR_BAD_HEADER, 1u);
    }
    else if ((why = header_refusal(d, h, &detail)) != 0u)
    {
        fail_upload(d, why, detail);
    }
    else if (scara_vtab_blob_size(h) != d->total_len)
    {
        fail_upload(d, SCARA_ERR_BAD_HEADER, 2u);
    }
    else if (!loop_setup(d, h))
    {
        fail_upload(d, SCARA_ERR_BAD_HEADER, 5u);
    }
    else
    {
        d->header_ok = true;
    }
}

static void on_begin(scara_drive_t *d, const scara_proto_ctrl_t *c)
{
    switch (d->state)
    {
    case SCARA_DRV_IDLE:
    case SCARA_DRV_LOADED:
    case SCARA_DRV_DONE:
    case SCARA_DRV_LOADING:
        break;
    case SCARA_DRV_FAULT:
        send_err(d, SCARA_ERR_FAULTED, d->fault);
        return;
    case SCARA_DRV_BOOT:
    case SCARA_DRV_ARMED:
    case SCARA_DRV_RUNNING:
    default:
        send_err(d, SCARA_ERR_BAD_STATE, SCARA_OP_BEGIN);
        return;
    }
    if (d->state == SCARA_DRV_LOADING && c->sid == d->sid && c->begin_len == d->total_len &&
        c->begin_joint == d->cfg.joint)
    {
        count(d, SCARA_CNT_CTRL_DUP); /* repeated BEGIN: re-acknowledge, never reset */
        d->last_upload_us = now(d);
        send_ack(d, ACK_REPLY);
        return;
    }
    if (c->sid == 0u)
    {
        send_err(d, SCARA_ERR_BAD_SID, 0u);
        return;
    }
    if (c->begin_joint != d->cfg.joint)
    {
        send_err(d, SCARA_ERR_WRONG_JOINT, c->begin_joint);
        return;
    }
    if (c->begin_len > SCARA_DRIVE_BLOB_MAX)
    {
        send_err(d, SCARA_ERR_TOO_BIG, SCARA_DRIVE_BLOB_MAX);
        return;
    }
    if (c->begin_len < SCARA_VTAB_HEADER_SIZE + 2u || (c->begin_len & 1u) != 0u)
    {
        send_err(d, SCARA_ERR_BAD_HEADER, c->begin_len);
        return;
    }
    drop_upload(d);
    d->sid = c->sid;
    d->total_len = c->begin_len;
    d->n_segs = (uint16_t)((c->begin_len + SCARA_PROTO_SEG_BYTES - 1u) / SCARA_PROTO_SEG_BYTES);
    d->window = (uint8_t)(c->begin_window < 2u                       ? 2u
                          : c->begin_window > SCARA_DRIVE_MAX_WINDOW ? SCARA_DRIVE_MAX_WINDOW
                                                                     : c->begin_window);
    d->ack_every = (uint8_t)(d->window / 2u);
    d->nack_sent = false;
    d->blob_crc = 0u;
    d->sample_crc = 0u;
    d->max_abs_seen = 0;
    d->last_upload_us = now(d);
    enter(d, SCARA_DRV_LOADING);
    send_ack(d, ACK_REPLY);
}

static void on_data(scara_drive_t *d, const scara_frame_t *f)
{
    scara_proto_data_t m;
    uint8_t bytes[SCARA_PROTO_SEG_BYTES];
    (void)scara_proto_data_unpack(&m, f->data, f->len);
    if (d->state != SCARA_DRV_LOADING || m.tag != (d->sid & 3u))
    {
        count(d, SCARA_CNT_SEG_STALE);
        return;
    }
    if (m.seg >= d->n_segs)
    {
        count(d, SCARA_CNT_SEG_RANGE);
        return;
    }
    const uint32_t off = (uint32_t)m.seg * SCARA_PROTO_SEG_BYTES;
    const uint32_t left = d->total_len - off;
    const uint32_t nb = left < SCARA_PROTO_SEG_BYTES ? left : SCARA_PROTO_SEG_BYTES;
    for (unsigned i = 0; i < SCARA_PROTO_SEG_BYTES; i++)
    {
        bytes[i] = (uint8_t)((m.data >> (8u * i)) & 0xFFu);
    }
    d->last_upload_us = now(d);
    if (m.seg < d->next_seg)
    {
        if (memcmp(&d->blob[off], bytes, nb) == 0)
        {
            count(d, SCARA_CNT_SEG_DUP);
        }
        else
        {
            count(d, SCARA_CNT_SEQ_CONFLICT);
            fail_upload(d, SCARA_ERR_CONFLICTING_DUP, m.seg);
        }
        return;
    }
    if (m.seg > d->next_seg)
    {
        if ((uint32_t)(m.seg - d->next_seg) >= d->window)
        {
            count(d, SCARA_CNT_SEG_STALE);
            return;
        }
        count(d, SCARA_CNT_SEG_GAP);
        if (!d->nack_sent)
        {
            d->nack_sent = true; /* once per missing segment: go-back-N */
            send_ack(d, ACK_NACK);
        }
        return;
    }
    /* in order: store, extend the CRCs and the limit check */
    memcpy(&d->blob[off], bytes, nb);
    d->blob_crc = scara_crc32c(d->blob_crc, bytes, nb);
    /* the version (bytes 4..5, in segment 0) says where the records start and how long they
     * are: 64 and 2 (version 1), 192 and 4 (version 2, whose voltage is a record's first half) */
    const uint32_t hs = (uint32_t)scara_vtab_header_size_needed(d->blob, off + nb);
    const uint32_t rec = hs == SCARA_VTAB_V2_HEADER_SIZE ? 4u : 2u;
    for (uint32_t i = 0; i < nb; i += 2u)
    {
        const uint32_t at = off + i;
        if (at >= hs)
        {
            if ((at - hs) % rec == 0u)
            {
                const int16_t s = (int16_t)(uint16_t)(d->blob[at] | (uint16_t)(d->blob[at + 1u] << 8));
                const int32_t a = s < 0 ? -(int32_t)s : (int32_t)s;
                if (a > d->max_abs_seen)
                {
                    d->max_abs_seen = a;
                }
            }
            d->sample_crc = scara_crc32c(d->sample_crc, &d->blob[at], 2u);
        }
    }
    d->next_seg++;
    d->nack_sent = false;
    if (!d->header_ok && off + nb >= hs)
    {
        check_header(d);
        if (d->state != SCARA_DRV_LOADING)
        {
            return;
        }
    }
    if (d->next_seg == d->n_segs || (d->next_seg % d->ack_every) == 0u)
    {
        send_ack(d, 0u);
    }
}

/* ---- closed loop (version-2 tables; scara_ctrl.h, lib/vtab/README.md "Version 2") ----------- */

static int16_t rec_i16(const uint8_t *p)
{
    return (int16_t)(uint16_t)(p[0] | (uint16_t)(p[1] << 8));
}

/* The loop's constants from a checked header (false: gains the controller refuses, which the
 * table format already excludes). They take effect when the table is ready (loop.active). */
static bool loop_setup(scara_drive_t *d, const scara_vtab_header_t *h)
{
    const unsigned j = d->cfg.joint;
    const scara_vtab_loop_t *l = &h->loop[j];
    scara_drive_loop_t *lp = &d->loop;
    lp->active = false;
    if (h->version != SCARA_VTAB_VERSION_2)
    {
        return true;
    }
    const float period = (float)d->cfg.period_us * 1e-6f;
    if (!scara_ctrl_init(&lp->gains, l->kp, l->ki, l->kd, l->tau_d, period, (float)l->u_sat_uv * 1e-6f))
    {
        return false;
    }
    lp->q_lsb = (float)l->q_lsb_p * 1e-12f;
    lp->lsb_v = (float)h->lsb_uv[j] * 1e-6f;
    lp->e_max = l->e_max;
    lp->u_hold = (float)l->u_hold * lp->lsb_v;
    lp->q0 = l->q0;
    lp->safe_state = l->safe_state;
    return true;
}

/* A verified table becomes the one to play: records at tab (in blob, or in place); the loop's
 * constants were set by loop_setup. */
static void table_ready(scara_drive_t *d, uint16_t version, uint32_t n_samples, uint32_t crc, uint32_t lsb_uv,
                        const uint8_t *tab)
{
    d->tab = tab;
    d->n_samples = n_samples;
    d->table_crc = crc;
    d->lsb_uv = (int32_t)lsb_uv;
    d->loop.active = version == SCARA_VTAB_VERSION_2;
    d->loaded = true;
    d->last_result_kind = SCARA_KIND_LOADED;
    enter(d, SCARA_DRV_LOADED);
}

static bool read_position(scara_drive_t *d, float *q)
{
    int32_t counts = 0;
    if (d->port.encoder == NULL || !d->port.encoder(d->port.user, &counts))
    {
        return false;
    }
    /* count c covers [c, c + 1) counts of position (a quadrature counter's floor): its middle
     * is the estimate, so the quantisation adds no bias */
    *q = ((float)counts + 0.5f) * d->loop.enc_scale;
    return true;
}

/* Apply volts: the port gets them in microvolts and in table LSB (rounded, for its log). */
static void output_volts(scara_drive_t *d, float u)
{
    const float uv = u * 1e6f;
    const int32_t micro = (int32_t)(uv >= 0.0f ? uv + 0.5f : uv - 0.5f);
    const int32_t lsb = d->lsb_uv > 0 ? d->lsb_uv : 1;
    d->out_uv = micro;
    int32_t sample = (micro >= 0 ? micro + lsb / 2 : micro - lsb / 2) / lsb;
    sample = sample > 32767 ? 32767 : sample < -32767 ? -32767 : sample;
    d->port.output(d->port.user, (int16_t)sample, micro);
}

/* START: the reference starts at q0, the first tick plays U_ff[0] alone. */
static void loop_start(scara_drive_t *d)
{
    scara_drive_loop_t *lp = &d->loop;
    scara_ctrl_reset(&lp->st);
    lp->q_acc = lp->q0;
    lp->holding = false;
    lp->e_last = 0.0f;
    lp->e_peak = 0.0f;
    lp->sat_ticks = 0u;
    const float u0 = (float)rec_i16(d->tab) * lp->lsb_v;
    const float lim = lp->gains.u_sat;
    lp->u_next = u0 > lim ? lim : u0 < -lim ? -lim : u0;
}

/* Measure, judge the following error, compute the next tick's voltage. false: a fault was
 * raised (encoder or following error). */
static bool loop_update(scara_drive_t *d, float r, float u_ff_next)
{
    scara_drive_loop_t *lp = &d->loop;
    float q = 0.0f;
    if (!read_position(d, &q))
    {
        fault(d, SCARA_EMCY_ENCODER, d->k);
        return false;
    }
    const float e = r - q;
    const float e_abs = e < 0.0f ? -e : e;
    lp->e_last = e;
    lp->e_peak = e_abs > lp->e_peak ? e_abs : lp->e_peak;
    if (!(e_abs <= lp->e_max))
    {
        fault(d, SCARA_EMCY_FOLLOWING, d->k);
        return false;
    }
    bool sat = false;
    lp->u_next = scara_ctrl_step(&lp->gains, &lp->st, e, u_ff_next, &sat);
    lp->sat_ticks += sat ? 1u : 0u;
    return true;
}

static void log_emit(scara_drive_t *d, uint32_t k_applied, bool running);

/* Logging off costs one test per tick: the record itself is built out of line. */
static inline void log_tick(scara_drive_t *d, uint32_t k_applied, bool running)
{
    if (d->log_decimation != 0u)
    {
        log_emit(d, k_applied, running);
    }
}

/* One RUNNING tick of a version-2 table (sample k, or the hold after the end). */
static void play_loop(scara_drive_t *d, uint32_t t)
{
    scara_drive_loop_t *lp = &d->loop;
    output_volts(d, lp->u_next);
    const float r = (float)lp->q_acc * lp->q_lsb; /* the reference for this instant */
    if (d->k < d->n_samples)
    {
        const uint8_t *p = d->tab + 4u * d->k;
        d->played_crc = scara_crc32c(d->played_crc, p, 4u);
        const float u_ff_next = d->k + 1u < d->n_samples ? (float)rec_i16(p + 4) * lp->lsb_v : lp->u_hold;
        if (!loop_update(d, r, u_ff_next))
        {
            return;
        }
        log_tick(d, d->k, true);
        lp->q_acc += rec_i16(p + 2);
        d->k++;
        if (elapsed(t, d->last_run_status_us, d->cfg.run_status_us))
        {
            send_run(d);
        }
        return;
    }
    if (!lp->holding)
    {
        lp->holding = true; /* the table has ended: DONE, and hold its last reference */
        d->last_result_kind = SCARA_KIND_DONE;
        send_done(d);
    }
    if (loop_update(d, r, lp->u_hold) && elapsed(t, d->last_run_status_us, d->cfg.run_status_us))
    {
        send_run(d);
    }
}

/* Entering FAULT: does this joint keep holding? Only with a version-2 table that asks for it,
 * while it was playing, and never for a fault of the loop itself (encoder, following error,
 * late tick: the loop cannot be trusted then). */
static bool loop_fault_holds(scara_drive_t *d, uint16_t code)
{
    scara_drive_loop_t *lp = &d->loop;
    float q = 0.0f;
    if (!lp->active || lp->safe_state != SCARA_VTAB_SAFE_HOLD || d->state != SCARA_DRV_RUNNING ||
        code == SCARA_EMCY_ENCODER || code == SCARA_EMCY_FOLLOWING || code == SCARA_EMCY_MISSED_TICK ||
        !read_position(d, &q))
    {
        return false;
    }
    lp->r_hold = q;
    return true;
}

/* A FAULT tick while holding: as the hold after the end, around the position of the fault. */
static void loop_fault_tick(scara_drive_t *d, uint32_t t)
{
    scara_drive_loop_t *lp = &d->loop;
    float q = 0.0f;
    const bool late = d->tick_valid && (uint32_t)(t - d->last_tick_us) > d->cfg.period_us + d->cfg.late_us;
    d->last_tick_us = t;
    d->tick_valid = true;
    if (late || !read_position(d, &q))
    {
        lp->fault_hold = false; /* the loop cannot be trusted any more: coast */
        safe_output(d);
        return;
    }
    output_volts(d, lp->u_next);
    const float e = lp->r_hold - q;
    if (!((e < 0.0f ? -e : e) <= lp->e_max))
    {
        lp->fault_hold = false;
        safe_output(d);
        return;
    }
    lp->u_next = scara_ctrl_step(&lp->gains, &lp->st, e, lp->u_hold, NULL);
}

static void on_commit(scara_drive_t *d, const scara_proto_ctrl_t *c)
{
    if (d->state == SCARA_DRV_LOADED && c->sid == d->sid)
    {
        count(d, SCARA_CNT_CTRL_DUP);
        send_loaded(d); /* idempotent */
        return;
    }
    if (d->state != SCARA_DRV_LOADING)
    {
        send_err(d, SCARA_ERR_BAD_STATE, SCARA_OP_COMMIT);
        return;
    }
    if (c->sid != d->sid)
    {
        send_err(d, SCARA_ERR_BAD_SID, c->sid);
        return;
    }
    if (d->next_seg != d->n_segs)
    {
        send_err(d, SCARA_ERR_INCOMPLETE, d->next_seg);
        return;
    }
    if (c->commit_crc != d->blob_crc)
    {
        count(d, SCARA_CNT_CRC_ERRORS);
        fail_upload(d, SCARA_ERR_CRC_MISMATCH, d->blob_crc);
        return;
    }
    const unsigned j = d->cfg.joint;
    if (d->sample_crc != d->header.joint_crc[j])
    {
        count(d, SCARA_CNT_CRC_ERRORS);
        fail_upload(d, SCARA_ERR_BAD_CRC, d->sample_crc);
        return;
    }
    if (d->max_abs_seen > (int32_t)d->header.max_abs[j])
    {
        fail_upload(d, SCARA_ERR_LIMIT, (uint32_t)d->max_abs_seen);
        return;
    }
    table_ready(d, d->header.version, d->header.n_samples, d->sample_crc, d->header.lsb_uv[j],
                &d->blob[scara_vtab_header_size_of(d->header.version)]);
    send_loaded(d);
}

/* ---- commands ---------------------------------------------------------------------------- */

static void on_arm(scara_drive_t *d, const scara_proto_ctrl_t *c)
{
    if (d->state == SCARA_DRV_ARMED && c->arm_crc == d->table_crc && c->arm_token == d->run_token)
    {
        count(d, SCARA_CNT_CTRL_DUP);
        send_run(d);
        return;
    }
    if (d->state != SCARA_DRV_LOADED && d->state != SCARA_DRV_DONE)
    {
        send_err(d, d->state == SCARA_DRV_FAULT ? SCARA_ERR_FAULTED : SCARA_ERR_BAD_STATE, SCARA_OP_ARM);
        return;
    }
    if (c->arm_crc != d->table_crc)
    {
        count(d, SCARA_CNT_CRC_ERRORS);
        send_err(d, SCARA_ERR_BAD_CRC, d->table_crc); /* stays LOADED */
        return;
    }
    if (c->arm_token == 0u)
    {
        send_err(d, SCARA_ERR_BAD_TOKEN, 0u);
        return;
    }
    /* the arming host must be the one whose heartbeat the drive hears */
    if (!d->host_alive || d->host_token != c->arm_token)
    {
        send_err(d, SCARA_ERR_NOT_ALIVE, d->host_token);
        return;
    }
    d->run_token = c->arm_token;
    d->last_result_kind = SCARA_KIND_LOADED; /* a DONE of an earlier run says nothing now */
    d->armed_us = now(d);
    d->host_hb_us = d->armed_us; /* the ARM itself is a sign of life of that host run */
    d->k = 0u;
    d->played_crc = 0u;
    enter(d, SCARA_DRV_ARMED);
    send_run(d);
}

/* START names sample 0's instant relative to its own receipt; repeated copies (same token)
 * name the same instant, and only the first one received counts. */
static void on_start(scara_drive_t *d, const scara_proto_ctrl_t *c, uint32_t t_rx)
{
    if ((d->state == SCARA_DRV_RUNNING || d->state == SCARA_DRV_DONE) && c->start_token == d->token)
    {
        count(d, SCARA_CNT_CTRL_DUP); /* never restarts playback */
        return;
    }
    if (d->state != SCARA_DRV_ARMED)
    {
        send_err(d, SCARA_ERR_BAD_STATE, SCARA_OP_START);
        return;
    }
    if (c->start_token != d->run_token)
    {
        send_err(d, SCARA_ERR_BAD_TOKEN, c->start_token); /* stays ARMED */
        return;
    }
    if (c->start_delay_us > MAX_START_DELAY_US)
    {
        send_err(d, SCARA_ERR_BAD_STATE, c->start_delay_us);
        return;
    }
    const uint32_t delay = c->start_delay_us == 0u ? d->cfg.period_us : c->start_delay_us;
    d->token = c->start_token;
    d->start_us = t_rx + delay;
    d->k = 0u;
    d->played_crc = 0u;
    d->tick_valid = false;
    if (d->loop.active)
    {
        loop_start(d);
    }
    if (d->port.align_tick != NULL)
    {
        d->port.align_tick(d->port.user, d->start_us);
    }
    enter(d, SCARA_DRV_RUNNING);
    send_run(d);
}

static void on_clear(scara_drive_t *d)
{
    if (d->state != SCARA_DRV_FAULT)
    {
        count(d, SCARA_CNT_CTRL_DUP);
        send_info(d);
        return;
    }
    if (d->bus_off)
    {
        send_err(d, SCARA_ERR_FAULTED, d->fault);
        return;
    }
    if (!d->host_alive)
    {
        send_err(d, SCARA_ERR_NOT_ALIVE, d->fault);
        return;
    }
    d->fault = SCARA_EMCY_NONE;
    d->bad_len_reported = false;
    drop_upload(d);
    enter(d, SCARA_DRV_IDLE);
    send_emcy(d, SCARA_EMCY_NONE, 0u);
    send_info(d);
}

/* ---- log records (identification) --------------------------------------------------------- */

/* CTRL LOG: LogDecimation 0 switches the records off; LogAlways extends them to every state.
 * Answered with INFO so the host sees it took effect. */
static void on_log(scara_drive_t *d, const scara_proto_ctrl_t *c)
{
    d->log_decimation = c->log_decimation;
    d->log_always = c->log_always != 0u;
    d->log_ticks = 0u;
    send_info(d);
}

/* The position a log record carries: the port's encoder (0 without one, or if it cannot read:
 * the record is for identification, the loop judges the encoder itself). */
static int32_t log_counts(const scara_drive_t *d)
{
    int32_t counts = 0;
    if (d->port.encoder != NULL && !d->port.encoder(d->port.user, &counts))
    {
        counts = 0;
    }
    return counts;
}

/* One LOG record at this tick if it is due: in RUNNING for every log_decimation-th sample
 * (LogSeq counts those samples, so a record names the sample it was taken with); outside
 * RUNNING (log_always) every log_decimation-th tick. */
static void log_emit(scara_drive_t *d, uint32_t k_applied, bool running)
{
    const uint32_t n = running ? k_applied : d->log_ticks++;
    if ((!running && !d->log_always) || n % d->log_decimation != 0u)
    {
        return;
    }
    scara_proto_log_t m;
    uint8_t b[8];
    const int32_t pos = log_counts(d);
    const int32_t ma = d->sensors.current_ma != NULL ? d->sensors.current_ma(d->port.user) : 0;
    const int32_t mv = d->out_uv / 1000;
    m.log_seq = (uint8_t)((n / d->log_decimation) & 0xFFu);
    /* the low 24 bits, as a signed 24-bit value: the reader unwraps them */
    m.log_pos = (int32_t)((uint32_t)pos << 8) / 256;
    m.log_volt = (int16_t)(mv > INT16_MAX ? INT16_MAX : mv < -INT16_MAX ? -INT16_MAX : mv);
    m.log_curr = (int16_t)(ma > INT16_MAX ? INT16_MAX : ma < -INT16_MAX ? -INT16_MAX : ma);
    (void)scara_proto_log_pack(b, &m, sizeof b);
    tx(d, SCARA_PROTO_FN_LOG, b, SCARA_PROTO_LEN_LOG);
}

static void on_ctrl(scara_drive_t *d, const scara_frame_t *f, bool broadcast)
{
    scara_proto_ctrl_t c;
    (void)scara_proto_ctrl_unpack(&c, f->data, f->len);
    if (broadcast && c.opcode != SCARA_OP_START && c.opcode != SCARA_OP_STOP && c.opcode != SCARA_OP_QUERY)
    {
        count(d, SCARA_CNT_RX_FOREIGN); /* uploads are unicast only */
        return;
    }
    switch (c.opcode)
    {
    case SCARA_OP_BEGIN:
        on_begin(d, &c);
        break;
    case SCARA_OP_COMMIT:
        on_commit(d, &c);
        break;
    case SCARA_OP_ARM:
        on_arm(d, &c);
        break;
    case SCARA_OP_START:
        on_start(d, &c, f->ts_us != 0u ? f->ts_us : now(d));
        break;
    case SCARA_OP_STOP:
        if (active_state(d->state))
        {
            enter(d, SCARA_DRV_LOADED);
            send_run(d);
        }
        else if (d->state == SCARA_DRV_FAULT && d->loop.fault_hold)
        {
            d->loop.fault_hold = false; /* the host releases a gravity hold: 0 V, stays FAULT */
            safe_output(d);
        }
        else
        {
            count(d, SCARA_CNT_CTRL_DUP);
        }
        break;
    case SCARA_OP_CLEAR_FAULT:
        on_clear(d);
        break;
    case SCARA_OP_QUERY:
        if (c.query_what == SCARA_QUERY_COUNTERS)
        {
            send_counters(d);
        }
        else if (c.query_what == SCARA_QUERY_RESULT && d->last_result_kind == SCARA_KIND_DONE)
        {
            send_done(d);
        }
        else if (c.query_what == SCARA_QUERY_RESULT && d->last_result_kind == SCARA_KIND_LOADED)
        {
            send_loaded(d);
        }
        else
        {
            send_info(d);
        }
        break;
    case SCARA_OP_ACK_REQ:
        if (d->state == SCARA_DRV_LOADING && c.sid == d->sid)
        {
            d->last_upload_us = now(d);
            send_ack(d, (uint8_t)(ACK_REPLY | (d->nack_sent ? ACK_NACK : 0u)));
        }
        else
        {
            send_err(d, SCARA_ERR_BAD_STATE, SCARA_OP_ACK_REQ);
        }
        break;
    case SCARA_OP_LOG:
        on_log(d, &c);
        break;
    case SCARA_OP_CANCEL:
        if (d->state == SCARA_DRV_LOADING && c.sid == d->sid)
        {
            drop_upload(d);
            enter(d, SCARA_DRV_IDLE);
            send_info(d);
        }
        else
        {
            send_err(d, SCARA_ERR_BAD_STATE, SCARA_OP_CANCEL);
        }
        break;
    default:
        count(d, SCARA_CNT_RX_BAD);
        break;
    }
}

/* Only time supervises the host: a heartbeat refreshes it; a gap in the sequence is counted
 * (lost frames) but is no fault. Armed or running, only the arming run's heartbeats count. */
static void on_host_hb(scara_drive_t *d, const scara_frame_t *f)
{
    scara_proto_host_hb_t hb;
    (void)scara_proto_host_hb_unpack(&hb, f->data, f->len);
    if (active_state(d->state) && hb.host_token != d->run_token)
    {
        count(d, SCARA_CNT_HB_FOREIGN);
        return;
    }
    if (d->host_seen && hb.host_token == d->host_token)
    {
        const uint8_t gap = (uint8_t)(hb.host_seq - (uint8_t)(d->host_seq + 1u));
        if (gap == 0xFFu)
        {
            return; /* the same heartbeat twice */
        }
        if (gap != 0u)
        {
            count(d, SCARA_CNT_HB_SEQ_GAPS);
        }
    }
    d->host_seen = true;
    d->host_alive = true;
    d->host_seq = hb.host_seq;
    d->host_token = hb.host_token;
    d->host_hb_us = now(d);
}

static void on_nmt(scara_drive_t *d, const scara_frame_t *f)
{
    scara_proto_nmt_t m;
    (void)scara_proto_nmt_unpack(&m, f->data, f->len);
    if (m.nmt_node != 0u && m.nmt_node != d->cfg.node)
    {
        count(d, SCARA_CNT_RX_FOREIGN);
        return;
    }
    if (m.nmt_cmd == SCARA_NMT_ABORT)
    {
        count(d, SCARA_CNT_ABORTS);
        fault(d, SCARA_EMCY_ABORT, m.nmt_node);
    }
    else if (m.nmt_cmd == SCARA_NMT_RESET)
    {
        /* soft reset: like power-on, but the monotonic counters survive */
        uint32_t keep[SCARA_CNT_LAST];
        const scara_drive_config_t cfg = d->cfg;
        const scara_drive_port_t port = d->port;
        const scara_drive_sensors_t sensors = d->sensors;
        memcpy(keep, d->cnt, sizeof keep);
        (void)scara_drive_init(d, &cfg, &port);
        memcpy(d->cnt, keep, sizeof keep);
        d->sensors = sensors;
    }
    else
    {
        count(d, SCARA_CNT_RX_BAD);
    }
}

/* ---- public API -------------------------------------------------------------------------- */

void scara_drive_default_config(scara_drive_config_t *cfg, uint8_t node)
{
    memset(cfg, 0, sizeof *cfg);
    cfg->node = node;
    cfg->joint = (uint8_t)(node > 0u ? node - 1u : 0u);
    cfg->period_us = 1000u;
    cfg->late_us = 500u;
    cfg->hb_timeout_us = 60000u;
    cfg->alive_timeout_us = 1000000u;
    cfg->upload_timeout_us = 1000000u;
    cfg->arm_timeout_us = 5000000u;
    cfg->hb_idle_us = SCARA_PROTO_HB_IDLE_PERIOD_US;
    cfg->hb_active_us = 20000u;
    cfg->run_status_us = 10000u;
    cfg->v_limit_uv = 24000000;
}

bool scara_drive_init(scara_drive_t *d, const scara_drive_config_t *cfg, const scara_drive_port_t *port)
{
    if (d == NULL || cfg == NULL || port == NULL || port->now_us == NULL || port->send == NULL ||
        port->output == NULL || cfg->node == 0u || cfg->node > SCARA_PROTO_MAX_NODE ||
        cfg->joint >= SCARA_VTAB_MAX_JOINTS || cfg->period_us == 0u || cfg->v_limit_uv <= 0)
    {
        return false;
    }
    if (port->encoder != NULL &&
        (port->counts_per_rev == 0u || !(port->gear > 0.0f) || !(port->gear < 1e30f)))
    {
        return false;
    }
    /* the table buffer is not cleared: it is only read after a verified upload */
    memset(d, 0, offsetof(scara_drive_t, blob));
    d->cfg = *cfg;
    d->port = *port;
    if (port->encoder != NULL)
    {
        /* 2 pi / (counts per motor turn * gear): rad (m) per count */
        d->loop.enc_scale = 6.283185307f / ((float)port->counts_per_rev * port->gear);
    }
    d->state = SCARA_DRV_BOOT;
    safe_output(d);
    send_hb(d); /* boot-up heartbeat */
    return true;
}

void scara_drive_set_sensors(scara_drive_t *d, const scara_drive_sensors_t *sensors)
{
    if (sensors != NULL)
    {
        d->sensors = *sensors;
    }
    else
    {
        memset(&d->sensors, 0, sizeof d->sensors);
    }
}

void scara_drive_rx(scara_drive_t *d, const scara_frame_t *f)
{
    count(d, SCARA_CNT_RX_FRAMES);
    const uint32_t id = f->id & 0x7FFu;
    const uint32_t fn = id & SCARA_PROTO_FN_MASK;
    const bool ours = id == SCARA_PROTO_ID_NMT || id == SCARA_PROTO_ID_HOST_HB ||
                      id == SCARA_PROTO_ID_CTRL_ALL ||
                      ((fn == SCARA_PROTO_FN_CTRL || fn == SCARA_PROTO_FN_DATA) &&
                       (id & SCARA_PROTO_NODE_MASK) == d->cfg.node);
    if (!ours || (f->flags & SCARA_FRAME_ERR) != 0u)
    {
        count(d, SCARA_CNT_RX_FOREIGN);
        txq_drain(d);
        return;
    }
    uint8_t want = SCARA_PROTO_LEN_CTRL;
    if (id == SCARA_PROTO_ID_NMT)
    {
        want = SCARA_PROTO_LEN_NMT;
    }
    else if (id == SCARA_PROTO_ID_HOST_HB)
    {
        want = SCARA_PROTO_LEN_HOST_HB;
    }
    if ((f->flags & (SCARA_FRAME_EFF | SCARA_FRAME_RTR)) != 0u || f->len != want)
    {
        count(d, SCARA_CNT_RX_BAD);
        if (!d->bad_len_reported)
        {
            d->bad_len_reported = true;
            send_emcy(d, SCARA_EMCY_BAD_LENGTH, id);
        }
        txq_drain(d);
        return;
    }
    if (id == SCARA_PROTO_ID_NMT)
    {
        on_nmt(d, f);
    }
    else if (id == SCARA_PROTO_ID_HOST_HB)
    {
        on_host_hb(d, f);
    }
    else if (fn == SCARA_PROTO_FN_DATA)
    {
        on_data(d, f);
    }
    else
    {
        on_ctrl(d, f, id == SCARA_PROTO_ID_CTRL_ALL);
    }
    txq_drain(d);
}

static void play(scara_drive_t *d, uint32_t t)
{
    if (!d->tick_valid)
    {
        /* waiting for sample 0: due at start_us (half a period of tolerance either way) */
        if ((int32_t)(t - d->start_us) < -(int32_t)(d->cfg.period_us / 2u))
        {
            return;
        }
        d->tick_valid = true;
    }
    else if ((uint32_t)(t - d->last_tick_us) > d->cfg.period_us + d->cfg.late_us)
    {
        count(d, SCARA_CNT_MISSED_TICKS);
        fault(d, SCARA_EMCY_MISSED_TICK, d->k);
        return;
    }
    d->last_tick_us = t;
    if (d->loop.active)
    {
        play_loop(d, t);
        return;
    }
    if (d->k < d->n_samples)
    {
        const uint8_t *p = d->tab + 2u * d->k;
        const int16_t s = (int16_t)(uint16_t)(p[0] | (uint16_t)(p[1] << 8));
        d->out_uv = (int32_t)s * d->lsb_uv;
        d->port.output(d->port.user, s, d->out_uv);
        d->played_crc = scara_crc32c(d->played_crc, p, 2u);
        log_tick(d, d->k, true);
        d->k++;
        if (elapsed(t, d->last_run_status_us, d->cfg.run_status_us))
        {
            send_run(d);
        }
    }
    else
    {
        d->last_result_kind = SCARA_KIND_DONE;
        enter(d, SCARA_DRV_DONE);
        send_done(d);
    }
}

void scara_drive_tick(scara_drive_t *d)
{
    const uint32_t t = now(d);
    const scara_drive_state_t s = d->state;
    if (s == SCARA_DRV_RUNNING)
    {
        play(d, t);
    }
    else
    {
        if (s == SCARA_DRV_FAULT && d->loop.fault_hold)
        {
            loop_fault_tick(d, t);
        }
        else if (s == SCARA_DRV_BOOT)
        {
            enter(d, SCARA_DRV_IDLE);
        }
        log_tick(d, 0u, false);
    }
    /* supervision */
    if (d->host_alive)
    {
        const uint32_t limit = active_state(d->state) ? d->cfg.hb_timeout_us : d->cfg.alive_timeout_us;
        if (elapsed(t, d->host_hb_us, limit + 1u))
        {
            d->host_alive = false;
            count(d, SCARA_CNT_HB_TIMEOUTS);
            if (active_state(d->state))
            {
                fault(d, SCARA_EMCY_HB_LOST, (uint32_t)(t - d->host_hb_us));
            }
        }
    }
    if (d->state == SCARA_DRV_LOADING && elapsed(t, d->last_upload_us, d->cfg.upload_timeout_us))
    {
        count(d, SCARA_CNT_UPLOAD_TIMEOUTS);
        fail_upload(d, SCARA_ERR_TIMEOUT, d->next_seg);
    }
    else if (d->state == SCARA_DRV_ARMED && elapsed(t, d->armed_us, d->cfg.arm_timeout_us))
    {
        enter(d, SCARA_DRV_LOADED);
        send_run(d);
    }
    if (elapsed(t, d->last_hb_us, active_state(d->state) ? d->cfg.hb_active_us : d->cfg.hb_idle_us))
    {
        send_hb(d);
    }
    if (d->txq.count != 0u)
    {
        txq_drain(d);
    }
}

void scara_drive_bus_event(scara_drive_t *d, scara_bus_event_t ev)
{
    switch (ev)
    {
    case SCARA_BUS_OFF:
        count(d, SCARA_CNT_BUS_OFF);
        d->bus_off = true;
        fault(d, SCARA_EMCY_BUS_OFF, 0u);
        break;
    case SCARA_BUS_ACTIVE:
        if (d->bus_off)
        {
            d->bus_off = false;
            send_emcy(d, SCARA_EMCY_BUS_OFF, 1u); /* "recovered from bus-off" */
        }
        break;
    case SCARA_BUS_PASSIVE:
        count(d, SCARA_CNT_BUS_PASSIVE);
        if (!d->bus_passive_seen)
        {
            d->bus_passive_seen = true;
            send_emcy(d, SCARA_EMCY_ERROR_PASSIVE, 0u);
        }
        break;
    case SCARA_BUS_RX_OVERFLOW:
        count(d, SCARA_CNT_RX_OVERFLOW);
        if (active_state(d->state))
        {
            fault(d, SCARA_EMCY_RX_OVERFLOW, 0u); /* a command may have been lost */
        }
        break;
    default:
        break;
    }
    txq_drain(d);
}

void scara_drive_halt(scara_drive_t *d, uint32_t detail)
{
    fault(d, SCARA_EMCY_HALT, detail); /* 0 V first; already FAULT: 0 V again, cause kept */
    txq_drain(d);
}

scara_drive_state_t scara_drive_state(const scara_drive_t *d)
{
    return d->state;
}

uint16_t scara_drive_fault(const scara_drive_t *d)
{
    return d->fault;
}

uint32_t scara_drive_counter(const scara_drive_t *d, scara_drive_counter_t c)
{
    return (unsigned)c < (unsigned)SCARA_CNT_LAST ? d->cnt[c] : 0u;
}

uint32_t scara_drive_index(const scara_drive_t *d)
{
    return d->k;
}

uint32_t scara_drive_played_crc(const scara_drive_t *d)
{
    return d->played_crc;
}

bool scara_drive_holding(const scara_drive_t *d)
{
    return d->state == SCARA_DRV_RUNNING && d->loop.holding;
}

const scara_drive_loop_t *scara_drive_loop(const scara_drive_t *d)
{
    return d->loop.active ? &d->loop : NULL;
}

scara_status_t scara_drive_load_table(scara_drive_t *d, const uint8_t *table, size_t len)
{
    if (d == NULL || table == NULL ||
        (d->state != SCARA_DRV_IDLE && d->state != SCARA_DRV_LOADED && d->state != SCARA_DRV_DONE))
    {
        return SCARA_E_ARG;
    }
    scara_vtab_header_t h;
    const scara_status_t st = scara_vtab_check(table, len, &h);
    if (st != SCARA_OK)
    {
        return st;
    }
    uint32_t detail = 0u;
    switch (header_refusal(d, &h, &detail))
    {
    case 0u:
        break;
    case SCARA_ERR_TOO_BIG:
        return SCARA_E_CAPACITY;
    case SCARA_ERR_LIMIT:
        return SCARA_E_RANGE;
    case SCARA_ERR_BAD_HEADER:
        return detail == 4u ? SCARA_E_ARG : SCARA_E_FORMAT;
    default:
        return SCARA_E_ARG;
    }
    drop_upload(d);
    const unsigned j = d->cfg.joint;
    (void)loop_setup(d, &h);
    table_ready(d, h.version, h.n_samples, h.joint_crc[j], h.lsb_uv[j],
                table + scara_vtab_joint_offset(&h, j));
    return SCARA_OK;
}

const char *scara_drive_state_str(scara_drive_state_t s)
{
    static const char *const names[] = {"BOOT",  "IDLE",    "LOADING", "LOADED",
                                        "ARMED", "RUNNING", "DONE",    "FAULT"};
    return (unsigned)s < 8u ? names[s] : "?";
}
