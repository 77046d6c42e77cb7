/* scara_host.c: host protocol engine. See scara_host.h and firmware/protocol/README.md. */
#include "scara_host.h"

#include <string.h>

#include "scara_crc32c.h"
#include "scara_proto.h"
#include "scara_vtab.h"

_Static_assert(SCARA_HOST_PH_UPLOAD == SCARA_HOST_ST_UPLOAD && SCARA_HOST_PH_ARM == SCARA_HOST_ST_ARM &&
                   SCARA_HOST_PH_RUN == SCARA_HOST_ST_RUN && SCARA_HOST_PH_END == SCARA_HOST_ST_END,
               "scara_host_phase_t must match the DBC's HostState values");

/* ABORT goes out this many times: one lost copy must not leave a drive to its timeout. */
#define ABORT_COPIES 3u

/* ---- transmit ---------------------------------------------------------------------------- */

static void flush(scara_host_t *e)
{
    while (e->txq_count > 0u)
    {
        if (!e->send(e->user, &e->txq[e->txq_head]))
        {
            e->tx_busy++;
            return;
        }
        e->frames_sent++;
        e->txq_head = (e->txq_head + 1u) % SCARA_HOST_TXQ;
        e->txq_count--;
    }
}

static void queue(scara_host_t *e, uint32_t id, const uint8_t *data, uint8_t len)
{
    if (e->txq_count >= SCARA_HOST_TXQ)
    {
        e->tx_busy++;
        return; /* control frames are all retried by their timers */
    }
    scara_frame_t *f = &e->txq[(e->txq_head + e->txq_count) % SCARA_HOST_TXQ];
    memset(f, 0, sizeof *f);
    f->id = id;
    f->len = len;
    memcpy(f->data, data, len);
    e->txq_count++;
    flush(e);
}

static void send_ctrl(scara_host_t *e, uint8_t node, const scara_proto_ctrl_t *c)
{
    uint8_t b[8];
    (void)scara_proto_ctrl_pack(b, c, sizeof b);
    queue(e, node == 0u ? SCARA_PROTO_ID_CTRL_ALL : (SCARA_PROTO_FN_CTRL | node), b, SCARA_PROTO_LEN_CTRL);
}

static void ctrl_simple(scara_host_t *e, scara_host_node_t *n, uint8_t op, uint8_t what)
{
    scara_proto_ctrl_t c;
    memset(&c, 0, sizeof c);
    c.opcode = op;
    c.sid = n->sid;
    c.query_what = what;
    send_ctrl(e, n->cfg.node, &c);
}

static void send_abort(scara_host_t *e)
{
    scara_proto_nmt_t m;
    uint8_t b[8];
    m.nmt_cmd = SCARA_NMT_ABORT;
    m.nmt_node = 0u; /* every node */
    (void)scara_proto_nmt_pack(b, &m, sizeof b);
    for (unsigned i = 0; i < ABORT_COPIES; i++)
    {
        queue(e, SCARA_PROTO_ID_NMT, b, SCARA_PROTO_LEN_NMT);
    }
}

static void send_host_hb(scara_host_t *e, uint64_t t)
{
    scara_proto_host_hb_t hb;
    uint8_t b[8];
    hb.host_state = (uint8_t)e->phase;
    hb.host_seq = e->host_seq++;
    hb.host_token = e->token;
    (void)scara_proto_host_hb_pack(b, &hb, sizeof b);
    e->last_hb_us = t;
    queue(e, SCARA_PROTO_ID_HOST_HB, b, SCARA_PROTO_LEN_HOST_HB);
}

static bool send_data(scara_host_t *e, scara_host_node_t *n, uint16_t seg)
{
    scara_proto_data_t m;
    scara_frame_t f;
    const uint32_t off = (uint32_t)seg * SCARA_PROTO_SEG_BYTES;
    m.seg = seg;
    m.tag = (uint8_t)(n->sid & 3u);
    m.data = 0u;
    for (uint32_t i = 0; i < SCARA_PROTO_SEG_BYTES && off + i < n->cfg.len; i++)
    {
        m.data |= (uint64_t)n->cfg.blob[off + i] << (8u * i);
    }
    memset(&f, 0, sizeof f);
    f.id = SCARA_PROTO_FN_DATA | n->cfg.node;
    f.len = SCARA_PROTO_LEN_DATA;
    (void)scara_proto_data_pack(f.data, &m, sizeof f.data);
    if (!e->send(e->user, &f))
    {
        e->tx_busy++;
        return false;
    }
    e->frames_sent++;
    n->data_frames++;
    if (seg < n->high_water)
    {
        n->resent++;
    }
    else
    {
        n->high_water = (uint16_t)(seg + 1u);
    }
    return true;
}

/* ---- failure ----------------------------------------------------------------------------- */

static void fail(scara_host_t *e, scara_host_result_t r, const char *why, int node)
{
    if (e->phase == SCARA_HOST_PH_END)
    {
        return;
    }
    if (r == SCARA_HOST_E_BUS)
    {
        e->txq_count = 0u; /* a bus-off controller sends nothing, not even ABORT */
    }
    else if (e->phase == SCARA_HOST_PH_ARM || e->phase == SCARA_HOST_PH_RUN)
    {
        send_abort(e); /* something may be armed or moving */
    }
    else
    {
        for (unsigned i = 0; i < e->n; i++)
        {
            if (e->node[i].phase == SCARA_HOST_N_UPLOAD || e->node[i].phase == SCARA_HOST_N_COMMIT)
            {
                ctrl_simple(e, &e->node[i], SCARA_OP_CANCEL, 0u);
            }
        }
    }
    e->phase = SCARA_HOST_PH_END;
    e->result = r;
    e->why = why;
    e->why_node = node;
}

static void next_sid(scara_host_node_t *n)
{
    n->sid = (uint8_t)(n->sid + 1u);
    if (n->sid == 0u)
    {
        n->sid = 1u;
    }
}

static void restart_upload(scara_host_t *e, scara_host_node_t *n, uint64_t t, const char *why)
{
    if (n->uploads >= e->opt.max_uploads)
    {
        fail(e, SCARA_HOST_E_UPLOAD, why, n->cfg.node);
        return;
    }
    next_sid(n);
    n->phase = SCARA_HOST_N_BEGIN;
    n->ctrl_tries = 0u;
    n->last_ctrl_us = t - e->opt.ctrl_retry_us; /* send at once */
    n->acked = 0u;
    n->next_send = 0u;
    n->high_water = 0u;
}

/* ---- receive ----------------------------------------------------------------------------- */

static scara_host_node_t *find(scara_host_t *e, uint32_t node)
{
    for (unsigned i = 0; i < e->n; i++)
    {
        if (e->node[i].cfg.node == node)
        {
            return &e->node[i];
        }
    }
    return NULL;
}

static void on_ack(scara_host_t *e, scara_host_node_t *n, const scara_proto_status_t *s, uint64_t t)
{
    if (s->ack_sid != n->sid || (n->phase != SCARA_HOST_N_BEGIN && n->phase != SCARA_HOST_N_UPLOAD))
    {
        return;
    }
    n->acks++;
    if (n->phase == SCARA_HOST_N_BEGIN)
    {
        n->phase = SCARA_HOST_N_UPLOAD;
        n->upload_t0_us = t;
        n->acked = s->ack_next_seg;
        n->next_send = s->ack_next_seg;
    }
    n->credits = s->ack_credits < 2u ? 2u : s->ack_credits;
    if (s->ack_next_seg < n->acked)
    {
        return; /* a stale, late acknowledgement: acknowledgements only move forward */
    }
    if (s->ack_next_seg > n->acked || s->ack_reply != 0u)
    {
        n->last_progress_us = t;
        n->ack_timeouts = 0u;
    }
    n->acked = s->ack_next_seg;
    if (s->ack_nack != 0u || s->ack_reply != 0u || n->next_send < n->acked)
    {
        if (s->ack_nack != 0u)
        {
            n->nacks++;
        }
        n->next_send = n->acked; /* go back to the first missing segment */
    }
    if (n->acked >= n->n_segs)
    {
        n->phase = SCARA_HOST_N_COMMIT;
        n->upload_t1_us = t;
        n->ctrl_tries = 0u;
        n->last_ctrl_us = t - e->opt.ctrl_retry_us;
    }
    (void)e;
}

static void on_err(scara_host_t *e, scara_host_node_t *n, const scara_proto_status_t *s, uint64_t t)
{
    n->errs++;
    switch (s->err_code)
    {
    case SCARA_ERR_NOT_ALIVE:
        return; /* the drive has not seen our heartbeat yet: the retry timer resends */
    case SCARA_ERR_INCOMPLETE:
        if (n->phase == SCARA_HOST_N_COMMIT && s->err_sid == n->sid)
        {
            n->phase = SCARA_HOST_N_UPLOAD;
            n->acked = (uint16_t)s->err_detail;
            n->next_send = (uint16_t)s->err_detail;
            n->last_progress_us = t;
        }
        return;
    case SCARA_ERR_CRC_MISMATCH:
    case SCARA_ERR_CONFLICTING_DUP:
    case SCARA_ERR_TIMEOUT:
    case SCARA_ERR_BAD_SID:
        if (e->phase == SCARA_HOST_PH_UPLOAD && n->phase >= SCARA_HOST_N_BEGIN &&
            n->phase <= SCARA_HOST_N_COMMIT)
        {
            restart_upload(e, n, t, "upload kept failing (CRC, sequence or timeout)");
        }
        return;
    case SCARA_ERR_BAD_HEADER:
    case SCARA_ERR_WRONG_JOINT:
    case SCARA_ERR_LIMIT:
    case SCARA_ERR_TOO_BIG:
        fail(e, SCARA_HOST_E_UPLOAD, "drive rejected the table (header, joint, limit or size)", n->cfg.node);
        return;
    case SCARA_ERR_BAD_CRC:
        fail(e, SCARA_HOST_E_CRC, "drive's CRC of the table differs", n->cfg.node);
        return;
    case SCARA_ERR_BAD_TOKEN:
        fail(e, SCARA_HOST_E_FAULT, "drive refused the run token (armed by another host?)", n->cfg.node);
        return;
    case SCARA_ERR_FAULTED:
        fail(e, SCARA_HOST_E_FAULT, "drive is in FAULT", n->cfg.node);
        return;
    case SCARA_ERR_BAD_STATE:
    default:
        if (e->phase == SCARA_HOST_PH_UPLOAD &&
            (n->phase == SCARA_HOST_N_UPLOAD || n->phase == SCARA_HOST_N_COMMIT))
        {
            /* the drive dropped our session (e.g. its upload timeout while we were stopped) */
            restart_upload(e, n, t, "drive keeps dropping the upload session");
        }
        else if (e->phase == SCARA_HOST_PH_ARM || e->phase == SCARA_HOST_PH_RUN)
        {
            fail(e, SCARA_HOST_E_FAULT, "drive refused a run step (bad state)", n->cfg.node);
        }
        return;
    }
}

static void on_status(scara_host_t *e, scara_host_node_t *n, const scara_frame_t *f, uint64_t t)
{
    scara_proto_status_t s;
    (void)scara_proto_status_unpack(&s, f->data, f->len);
    switch (s.kind)
    {
    case SCARA_KIND_UPLOAD_ACK:
        on_ack(e, n, &s, t);
        break;
    case SCARA_KIND_INFO:
        if (n->phase == SCARA_HOST_N_QUERY || n->phase == SCARA_HOST_N_CLEAR)
        {
            if (s.info_proto != SCARA_PROTO_VERSION)
            {
                fail(e, SCARA_HOST_E_NO_NODE, "drive speaks another protocol version", n->cfg.node);
            }
            else if (s.info_joint != n->cfg.joint)
            {
                fail(e, SCARA_HOST_E_UPLOAD, "drive is configured for another joint", n->cfg.node);
            }
            else if (64u + 2u * (uint64_t)s.info_capacity < n->cfg.len)
            {
                /* capacity counts version-1 samples: a 64 + 2 capacity byte buffer */
                fail(e, SCARA_HOST_E_UPLOAD, "table longer than the drive's buffer", n->cfg.node);
            }
            else if (s.info_state == SCARA_ST_FAULT)
            {
                if (!e->opt.clear_faults)
                {
                    fail(e, SCARA_HOST_E_FAULT, "drive is in FAULT (use --clear-faults)", n->cfg.node);
                }
                else if (n->phase == SCARA_HOST_N_QUERY)
                {
                    n->phase = SCARA_HOST_N_CLEAR;
                    n->ctrl_tries = 0u;
                    n->last_ctrl_us = t - e->opt.ctrl_retry_us;
                }
            }
            else if (s.info_state == SCARA_ST_ARMED || s.info_state == SCARA_ST_RUNNING)
            {
                fail(e, SCARA_HOST_E_FAULT, "drive is armed or running another table", n->cfg.node);
            }
            else
            {
                restart_upload(e, n, t, "upload restarted too often (drive reboots?)");
            }
        }
        break;
    case SCARA_KIND_LOADED:
        if (n->phase == SCARA_HOST_N_COMMIT && s.ld_sid == n->sid)
        {
            if (s.ld_crc != n->cfg.table_crc)
            {
                fail(e, SCARA_HOST_E_CRC, "LOADED CRC differs from the table's", n->cfg.node);
            }
            else
            {
                n->loaded_crc = s.ld_crc;
                n->phase = SCARA_HOST_N_LOADED;
            }
        }
        break;
    case SCARA_KIND_RUN:
        if (n->phase == SCARA_HOST_N_ARM && s.run_state == SCARA_ST_ARMED)
        {
            n->phase = SCARA_HOST_N_ARMED;
        }
        else if (n->phase == SCARA_HOST_N_RUN)
        {
            if (s.run_state == SCARA_ST_RUNNING)
            {
                n->running_seen = true;
                n->run_index = s.run_index;
                n->run_rx_us = t;
            }
            else if (s.run_state != SCARA_ST_DONE && s.run_state != SCARA_ST_ARMED)
            {
                /* (ARMED: a report from before START reached the drive; the START
                 * confirmation timeout decides about that drive) */
                fail(e, SCARA_HOST_E_FAULT, "drive left RUNNING", n->cfg.node);
            }
        }
        else if (n->phase == SCARA_HOST_N_ARMED && s.run_state == SCARA_ST_LOADED)
        {
            fail(e, SCARA_HOST_E_TIMEOUT, "drive disarmed (ARM timeout) before START", n->cfg.node);
        }
        break;
    case SCARA_KIND_DONE:
        if (n->phase == SCARA_HOST_N_RUN)
        {
            n->played_crc = s.done_played_crc;
            n->phase = SCARA_HOST_N_DONE;
        }
        break;
    case SCARA_KIND_ERR:
        on_err(e, n, &s, t);
        break;
    default:
        break;
    }
}

static void on_hb(scara_host_t *e, scara_host_node_t *n, const scara_frame_t *f, uint64_t t)
{
    scara_proto_hb_t hb;
    (void)scara_proto_hb_unpack(&hb, f->data, f->len);
    const uint8_t delta = (uint8_t)(hb.seq - n->hb_seq);
    if (n->hb_seen && hb.state != SCARA_ST_BOOT && (delta == 0u || delta > 128u))
    {
        /* a counter that repeats or runs backwards: two drives share this node id (lost
         * heartbeats only make it jump forwards) */
        if (++n->hb_seq_errors >= 2u && e->phase != SCARA_HOST_PH_RUN)
        {
            fail(e, SCARA_HOST_E_NO_NODE, "heartbeat sequence interleaves: duplicate node id?", n->cfg.node);
        }
    }
    if (hb.state == SCARA_ST_DONE && n->phase == SCARA_HOST_N_RUN && n->hb_state != SCARA_ST_DONE)
    {
        n->last_ctrl_us = t - e->opt.ctrl_retry_us; /* DONE report lost? ask at once */
    }
    if (hb.state == SCARA_ST_ARMED && n->phase == SCARA_HOST_N_ARMED)
    {
        n->armed_hbs++;
    }
    if ((hb.state == SCARA_ST_RUNNING || hb.state == SCARA_ST_DONE) && n->phase == SCARA_HOST_N_RUN)
    {
        n->running_seen = true; /* START confirmed, even if every RUN status was lost */
    }
    n->hb_seen = true;
    n->hb_seq = hb.seq;
    n->hb_state = hb.state;
    n->fault = hb.fault;
    n->last_hb_us = t;
    if (hb.state == SCARA_ST_BOOT)
    {
        /* the drive rebooted: an upload restarts cleanly, a run cannot continue */
        if (e->phase == SCARA_HOST_PH_UPLOAD && n->phase > SCARA_HOST_N_QUERY)
        {
            n->phase = SCARA_HOST_N_QUERY;
            n->ctrl_tries = 0u;
            n->last_ctrl_us = t - e->opt.ctrl_retry_us;
        }
        else if (e->phase == SCARA_HOST_PH_ARM || e->phase == SCARA_HOST_PH_RUN)
        {
            fail(e, SCARA_HOST_E_FAULT, "drive rebooted during the run", n->cfg.node);
        }
    }
    else if (hb.state == SCARA_ST_FAULT && n->phase != SCARA_HOST_N_QUERY && n->phase != SCARA_HOST_N_CLEAR)
    {
        fail(e, SCARA_HOST_E_FAULT, "drive entered FAULT", n->cfg.node);
    }
}

void scara_host_rx(scara_host_t *e, const scara_frame_t *f, uint64_t now_us)
{
    if ((f->flags & (SCARA_FRAME_EFF | SCARA_FRAME_RTR | SCARA_FRAME_ERR)) != 0u)
    {
        return;
    }
    const uint32_t id = f->id & 0x7FFu;
    const uint32_t fn = id & SCARA_PROTO_FN_MASK;
    scara_host_node_t *n = find(e, id & SCARA_PROTO_NODE_MASK);
    if (n == NULL || e->phase == SCARA_HOST_PH_END)
    {
        return;
    }
    if (fn == SCARA_PROTO_FN_STATUS && f->len == SCARA_PROTO_LEN_STATUS)
    {
        on_status(e, n, f, now_us);
    }
    else if (fn == SCARA_PROTO_FN_HB && f->len == SCARA_PROTO_LEN_HB)
    {
        on_hb(e, n, f, now_us);
    }
    else if (id >= SCARA_PROTO_FN_EMCY + 1u && id <= SCARA_PROTO_FN_EMCY + SCARA_PROTO_MAX_NODE &&
             f->len == SCARA_PROTO_LEN_EMCY)
    {
        scara_proto_emcy_t m;
        (void)scara_proto_emcy_unpack(&m, f->data, f->len);
        if (m.code != SCARA_EMCY_NONE && m.code != SCARA_EMCY_ERROR_PASSIVE &&
            m.code != SCARA_EMCY_BAD_LENGTH && !(m.code == SCARA_EMCY_BUS_OFF && m.detail == 1u) &&
            n->phase != SCARA_HOST_N_QUERY && n->phase != SCARA_HOST_N_CLEAR)
        {
            n->fault = m.code;
            fail(e, SCARA_HOST_E_FAULT, "drive sent an emergency", n->cfg.node);
        }
    }
    flush(e);
}

/* ---- timers ------------------------------------------------------------------------------ */

static bool retry_due(scara_host_t *e, scara_host_node_t *n, uint64_t t)
{
    if (t - n->last_ctrl_us < e->opt.ctrl_retry_us)
    {
        return false;
    }
    if (n->ctrl_tries >= e->opt.max_ctrl_tries)
    {
        fail(e, n->phase == SCARA_HOST_N_QUERY ? SCARA_HOST_E_NO_NODE : SCARA_HOST_E_TIMEOUT,
             n->phase == SCARA_HOST_N_QUERY ? "no answer to QUERY" : "no answer to a command", n->cfg.node);
        return false;
    }
    n->ctrl_tries++;
    n->last_ctrl_us = t;
    return true;
}

static void poll_upload(scara_host_t *e, uint64_t t)
{
    bool all_loaded = true;
    for (unsigned i = 0; i < e->n && e->phase == SCARA_HOST_PH_UPLOAD; i++)
    {
        scara_host_node_t *n = &e->node[i];
        scara_proto_ctrl_t c;
        memset(&c, 0, sizeof c);
        c.sid = n->sid;
        switch (n->phase)
        {
        case SCARA_HOST_N_QUERY:
            if (retry_due(e, n, t))
            {
                ctrl_simple(e, n, SCARA_OP_QUERY, SCARA_QUERY_INFO);
            }
            break;
        case SCARA_HOST_N_CLEAR:
            if (retry_due(e, n, t))
            {
                ctrl_simple(e, n, SCARA_OP_CLEAR_FAULT, 0u);
                n->phase = SCARA_HOST_N_QUERY; /* the INFO answer decides what comes next */
                n->last_ctrl_us = t;
            }
            break;
        case SCARA_HOST_N_BEGIN:
            if (retry_due(e, n, t))
            {
                if (n->ctrl_tries == 1u)
                {
                    n->uploads++;
                }
                c.opcode = SCARA_OP_BEGIN;
                c.begin_len = n->cfg.len;
                c.begin_window = e->opt.window;
                c.begin_joint = n->cfg.joint;
                send_ctrl(e, n->cfg.node, &c);
                n->last_progress_us = t;
            }
            break;
        case SCARA_HOST_N_UPLOAD:
            if (t - n->last_progress_us >= e->opt.ack_timeout_us)
            {
                if (++n->ack_timeouts > e->opt.max_ack_timeouts)
                {
                    fail(e, SCARA_HOST_E_TIMEOUT, "upload acknowledgements stopped", n->cfg.node);
                    break;
                }
                n->ack_reqs++;
                n->last_progress_us = t;
                ctrl_simple(e, n, SCARA_OP_ACK_REQ, 0u);
            }
            break;
        case SCARA_HOST_N_COMMIT:
            if (retry_due(e, n, t))
            {
                c.opcode = SCARA_OP_COMMIT;
                c.commit_crc = scara_crc32c(0u, n->cfg.blob, n->cfg.len);
                send_ctrl(e, n->cfg.node, &c);
            }
            break;
        case SCARA_HOST_N_LOADED:
        case SCARA_HOST_N_ARM:
        case SCARA_HOST_N_ARMED:
        case SCARA_HOST_N_RUN:
        case SCARA_HOST_N_DONE:
        default:
            break;
        }
        if (n->phase != SCARA_HOST_N_LOADED)
        {
            all_loaded = false;
        }
    }
    if (e->phase != SCARA_HOST_PH_UPLOAD)
    {
        return;
    }
    /* DATA: round robin over the nodes, one frame each per pass, while windows allow */
    bool sent = true;
    while (sent && e->txq_count == 0u)
    {
        sent = false;
        for (unsigned i = 0; i < e->n; i++)
        {
            scara_host_node_t *n = &e->node[i];
            if (n->phase != SCARA_HOST_N_UPLOAD || n->next_send >= n->n_segs ||
                (uint32_t)(n->next_send - n->acked) >= n->credits)
            {
                continue;
            }
            if (!send_data(e, n, n->next_send))
            {
                return; /* back-pressure: try again on the next poll */
            }
            n->next_send++;
            sent = true;
        }
    }
    if (all_loaded)
    {
        e->phase = SCARA_HOST_PH_ARM;
        for (unsigned i = 0; i < e->n; i++)
        {
            e->node[i].phase = SCARA_HOST_N_ARM;
            e->node[i].ctrl_tries = 0u;
            e->node[i].last_ctrl_us = t - e->opt.ctrl_retry_us;
        }
    }
}

/* START is one broadcast frame, so that every drive sees it at one bit time; a lost copy
 * would leave a drive ARMED, so copies follow every start_copy_gap_us. Each names the same
 * instant (sample 0 at start_us + start_delay_us): its delay is shortened by its own lateness.
 * A drive takes the first copy it gets and ignores the others (same token). */
static void send_start_copies(scara_host_t *e, uint64_t t)
{
    while (e->start_sent < e->opt.start_copies &&
           t - e->start_us >= (uint64_t)e->start_sent * e->opt.start_copy_gap_us)
    {
        const uint64_t late = e->start_sent == 0u ? 0u : t - e->start_us;
        e->start_sent++;
        if (late != 0u && late + e->opt.period_us >= e->opt.start_delay_us)
        {
            e->start_sent = e->opt.start_copies; /* too close to sample 0 for another copy */
            return;
        }
        scara_proto_ctrl_t c;
        memset(&c, 0, sizeof c);
        c.opcode = SCARA_OP_START;
        c.start_token = e->token;
        c.start_delay_us = (uint32_t)(e->opt.start_delay_us - late);
        send_ctrl(e, 0u, &c);
    }
}

static void poll_arm(scara_host_t *e, uint64_t t)
{
    bool all = true;
    for (unsigned i = 0; i < e->n && e->phase == SCARA_HOST_PH_ARM; i++)
    {
        scara_host_node_t *n = &e->node[i];
        if (n->phase == SCARA_HOST_N_ARM)
        {
            all = false;
            if (retry_due(e, n, t))
            {
                scara_proto_ctrl_t c;
                memset(&c, 0, sizeof c);
                if (e->opt.log_decimation != 0u)
                {
                    /* before every ARM attempt, so that the run it arms is logged */
                    c.opcode = SCARA_OP_LOG;
                    c.sid = n->sid;
                    c.log_decimation = e->opt.log_decimation;
                    send_ctrl(e, n->cfg.node, &c);
                    memset(&c, 0, sizeof c);
                }
                c.opcode = SCARA_OP_ARM;
                c.sid = n->sid;
                c.arm_crc = n->cfg.table_crc;
                c.arm_token = e->token;
                send_ctrl(e, n->cfg.node, &c);
            }
        }
    }
    for (unsigned i = 0; i < e->n && all; i++)
    {
        /* START only after two ARMED heartbeats from every node: a duplicate node id shows up
         * as an interleaved counter before anything moves */
        all = e->node[i].armed_hbs >= 2u;
    }
    if (all && e->phase == SCARA_HOST_PH_ARM)
    {
        e->start_us = t;
        e->start_sent = 0u;
        e->phase = SCARA_HOST_PH_RUN;
        for (unsigned i = 0; i < e->n; i++)
        {
            e->node[i].phase = SCARA_HOST_N_RUN;
            e->node[i].ctrl_tries = 0u;
            e->node[i].last_ctrl_us = t;
        }
        send_start_copies(e, t);
    }
}

/* Drive heartbeat silence that fails a run: a drive past its table (DONE) beats at the idle
 * rate, so a lost DONE report must not look like a dead drive. */
static uint64_t drive_hb_limit(const scara_host_t *e, const scara_host_node_t *n)
{
    if (n->hb_state == SCARA_ST_ARMED || n->hb_state == SCARA_ST_RUNNING)
    {
        return e->opt.drive_hb_timeout_us;
    }
    return (uint64_t)e->opt.drive_hb_timeout_us + 3u * SCARA_PROTO_HB_IDLE_PERIOD_US;
}

static void poll_run(scara_host_t *e, uint64_t t)
{
    bool all_done = true;
    send_start_copies(e, t);
    const uint64_t span =
        (uint64_t)e->opt.start_delay_us + (uint64_t)e->opt.period_us * e->node[0].cfg.n_samples;
    for (unsigned i = 0; i < e->n && e->phase == SCARA_HOST_PH_RUN; i++)
    {
        scara_host_node_t *n = &e->node[i];
        if (n->phase == SCARA_HOST_N_DONE)
        {
            continue;
        }
        all_done = false;
        if (!n->running_seen && t - e->start_us > (uint64_t)e->opt.run_confirm_us + e->opt.start_delay_us)
        {
            fail(e, SCARA_HOST_E_TIMEOUT, "drive did not confirm START", n->cfg.node);
        }
        else if (t - n->last_hb_us > drive_hb_limit(e, n))
        {
            fail(e, SCARA_HOST_E_TIMEOUT, "drive heartbeat lost during the run", n->cfg.node);
        }
        else if ((n->hb_state == SCARA_ST_DONE || t - e->start_us > span + 200000u) && retry_due(e, n, t))
        {
            ctrl_simple(e, n, SCARA_OP_QUERY, SCARA_QUERY_RESULT); /* DONE lost: ask again */
        }
    }
    if (e->phase != SCARA_HOST_PH_RUN)
    {
        return;
    }
    /* index skew: extrapolate each drive's last RUN index to now */
    uint64_t lo = UINT64_MAX, hi = 0u;
    unsigned m = 0u;
    for (unsigned i = 0; i < e->n; i++)
    {
        scara_host_node_t *n = &e->node[i];
        if (n->phase == SCARA_HOST_N_RUN && n->running_seen && n->run_index > 0u &&
            n->run_index < n->cfg.n_samples)
        {
            const uint64_t k = n->run_index + (t - n->run_rx_us) / e->opt.period_us;
            lo = k < lo ? k : lo;
            hi = k > hi ? k : hi;
            m++;
        }
    }
    if (m >= 2u)
    {
        const uint32_t skew = (uint32_t)(hi - lo);
        if (skew > e->max_skew_seen)
        {
            e->max_skew_seen = skew;
        }
        if (skew > e->opt.max_skew)
        {
            fail(e, SCARA_HOST_E_FAULT, "drives drifted apart", 0);
            return;
        }
    }
    if (all_done)
    {
        e->phase = SCARA_HOST_PH_END;
        e->result = SCARA_HOST_OK;
        for (unsigned i = 0; i < e->n; i++)
        {
            if (e->node[i].played_crc != e->node[i].cfg.table_crc)
            {
                e->result = SCARA_HOST_E_CRC;
                e->why = "played CRC differs from the table's";
                e->why_node = e->node[i].cfg.node;
            }
        }
    }
}

/* The host heartbeat: every hb_period_us once something is armed or moving (it is what keeps
 * a drive going); during the upload, where it only tells the drives a host exists, every
 * UPLOAD_HB_FACTOR periods, to leave the bus to the DATA frames. A change of phase sends one
 * at once, so an armed drive never waits a slow period for it. */
#define UPLOAD_HB_FACTOR 5u

static void poll_host_hb(scara_host_t *e, uint64_t t)
{
    if (e->phase == SCARA_HOST_PH_END)
    {
        return;
    }
    const uint64_t period = e->phase == SCARA_HOST_PH_UPLOAD
                                ? (uint64_t)UPLOAD_HB_FACTOR * e->opt.hb_period_us
                                : e->opt.hb_period_us;
    if (t - e->last_hb_us >= period || e->phase != e->hb_phase)
    {
        e->hb_phase = e->phase;
        send_host_hb(e, t);
    }
}

scara_host_result_t scara_host_poll(scara_host_t *e, uint64_t now_us)
{
    poll_host_hb(e, now_us);
    switch (e->phase)
    {
    case SCARA_HOST_PH_UPLOAD:
        poll_upload(e, now_us);
        break;
    case SCARA_HOST_PH_ARM:
        poll_arm(e, now_us);
        break;
    case SCARA_HOST_PH_RUN:
        poll_run(e, now_us);
        break;
    case SCARA_HOST_PH_END:
    default:
        break;
    }
    flush(e);
    return e->phase == SCARA_HOST_PH_END ? e->result : SCARA_HOST_PENDING;
}

void scara_host_bus_fault(scara_host_t *e, const char *why, uint64_t now_us)
{
    (void)now_us;
    fail(e, SCARA_HOST_E_BUS, why, 0);
}

void scara_host_abort(scara_host_t *e, const char *why, uint64_t now_us)
{
    (void)now_us;
    if (e->phase == SCARA_HOST_PH_UPLOAD)
    {
        send_abort(e); /* fail() only aborts once something may be armed */
    }
    fail(e, SCARA_HOST_E_FAULT, why, 0);
}

/* ---- setup ------------------------------------------------------------------------------- */

void scara_host_default_opts(scara_host_opts_t *o)
{
    memset(o, 0, sizeof *o);
    o->period_us = 1000u;
    o->hb_period_us = SCARA_PROTO_HOST_HB_PERIOD_US;
    o->window = 64u;
    o->ack_timeout_us = 30000u;
    o->max_ack_timeouts = 20u;
    o->ctrl_retry_us = 100000u;
    o->max_ctrl_tries = 20u;
    o->max_uploads = 4u;
    o->start_delay_us = 50000u;
    o->start_copies = 5u;
    o->start_copy_gap_us = 2000u;
    o->drive_hb_timeout_us = 200000u;
    o->run_confirm_us = 100000u;
    o->max_skew = 4u;
    o->sid_seed = 1u;
}

void scara_host_init(scara_host_t *e, const scara_host_opts_t *opt, const scara_host_node_cfg_t *nodes,
                     unsigned n, bool (*send)(void *user, const scara_frame_t *frame), void *user,
                     uint64_t now_us)
{
    memset(e, 0, sizeof *e);
    e->opt = *opt;
    e->send = send;
    e->user = user;
    e->n = n > SCARA_HOST_MAX_NODES ? SCARA_HOST_MAX_NODES : n;
    e->t0_us = now_us;
    e->last_hb_us = now_us;
    e->hb_phase = SCARA_HOST_PH_END; /* the first poll sends a heartbeat */
    e->result = SCARA_HOST_PENDING;
    e->token = opt->run_token != 0u ? opt->run_token : (uint16_t)(0x5A00u | opt->sid_seed);
    for (unsigned i = 0; i < e->n; i++)
    {
        scara_host_node_t *nd = &e->node[i];
        nd->cfg = nodes[i];
        nd->phase = SCARA_HOST_N_QUERY;
        nd->sid = (uint8_t)(opt->sid_seed == 0u ? 1u : opt->sid_seed);
        nd->n_segs = (uint16_t)((nodes[i].len + SCARA_PROTO_SEG_BYTES - 1u) / SCARA_PROTO_SEG_BYTES);
        nd->credits = 2u;
        nd->last_ctrl_us = now_us - opt->ctrl_retry_us;
        nd->last_hb_us = now_us;
    }
}

/* The one place where a table is cut into a drive's upload blob (scara-stream and the fault
 * matrix both use it). */
uint32_t scara_host_make_blob(const uint8_t *table, uint32_t table_len, unsigned joint, uint8_t *out,
                              uint32_t cap, uint32_t *table_crc, uint32_t *n_samples, uint32_t *period_us)
{
    /* the blob is lib/vtab's definition (scara_vtab_blob), shared with the drive */
    scara_vtab_header_t h;
    size_t len = 0;
    if (scara_vtab_blob(table, table_len, joint, out, cap, &len, &h) != SCARA_OK)
    {
        return 0u;
    }
    *table_crc = h.joint_crc[joint];
    *n_samples = h.n_samples;
    *period_us = h.period_ns / 1000u;
    return (uint32_t)len;
}

const char *scara_host_result_str(scara_host_result_t r)
{
    switch (r)
    {
    case SCARA_HOST_OK:
        return "ok";
    case SCARA_HOST_PENDING:
        return "pending";
    case SCARA_HOST_E_NO_NODE:
        return "no node / protocol mismatch";
    case SCARA_HOST_E_UPLOAD:
        return "upload rejected";
    case SCARA_HOST_E_TIMEOUT:
        return "timeout";
    case SCARA_HOST_E_BUS:
        return "bus error";
    case SCARA_HOST_E_FAULT:
        return "drive fault";
    case SCARA_HOST_E_CRC:
        return "CRC mismatch";
    default:
        return "unknown";
    }
}
