/* scara_host.h: the host side of the drive CAN protocol (upload, arm, start, supervise).
 *
 * A pure protocol engine with the same discipline as the drive core: no I/O of its own, time
 * passed in, frames out through one send callback, frames in through scara_host_rx. scara-stream
 * (tools/cli) wraps it around a SocketCAN socket; the firmware tests run it in-process against drive
 * cores over a simulated, fault-injecting bus. Host code (may use 64-bit time), no heap.
 *
 * Sequence per run: QUERY/INFO (protocol version, state; CLEAR_FAULT if allowed) -> BEGIN ->
 * windowed DATA with go-back-N on NACK and ACK_REQ on silence -> COMMIT -> LOADED(crc) for
 * every node in parallel; then ARM(crc, run token) each, a broadcast START (a few copies, all
 * naming one instant), supervision (drive heartbeats, RUN status, index skew) and finally
 * DONE(played crc) == table crc for every node. The host heartbeat (every hb_period_us)
 * carries the run token: it is what keeps the armed drives going, and it stops when the run
 * ends. Any fault after ARM makes the engine broadcast ABORT (NMT, the highest-priority frame).
 *
 * Thread safety: none; one engine per thread. Size: 2.2 KB (sizeof scara_host_t on x86-64,
 * most of it the TX queue).
 */
#ifndef SCARA_HOST_H
#define SCARA_HOST_H

#include <stdbool.h>
#include <stdint.h>

#include "scara_frame.h"

#define SCARA_HOST_MAX_NODES 4u
#define SCARA_HOST_TXQ       64u

/* Results (scara-stream maps them onto the exit codes of tools/cli/cli_exit.h). */
typedef enum
{
    SCARA_HOST_OK = 0,
    SCARA_HOST_PENDING = 1,   /* still running */
    SCARA_HOST_E_NO_NODE = 3, /* a node never answered QUERY, or speaks another protocol version */
    SCARA_HOST_E_UPLOAD = 4,  /* the drive rejected the table (header, joint, limit, size), or
                                  the upload retries ran out */
    SCARA_HOST_E_TIMEOUT = 5, /* a step timed out (ACKs, ARM, START, DONE, drive heartbeats) */
    SCARA_HOST_E_BUS = 6,     /* bus-off or persistent transmit failure */
    SCARA_HOST_E_FAULT = 7,   /* a drive reported a fault or rejected a run step */
    SCARA_HOST_E_CRC = 8      /* DONE's played CRC (or LOADED's CRC) differs from the table's */
} scara_host_result_t;

typedef struct
{
    uint8_t node;
    uint8_t joint;
    const uint8_t *blob; /* 64-byte table header + this joint's samples; caller-owned */
    uint32_t len;
    uint32_t table_crc; /* header joint_crc[joint] == CRC-32C of the sample bytes */
    uint32_t n_samples;
} scara_host_node_cfg_t;

typedef struct
{
    uint32_t period_us;           /* drive tick (from the table) */
    uint32_t hb_period_us;        /* host heartbeat (10 ms: the DBC's HOST_HB cycle time) */
    uint8_t window;               /* requested upload window (64) */
    uint32_t ack_timeout_us;      /* no upload progress -> ACK_REQ (30 ms) */
    uint32_t max_ack_timeouts;    /* consecutive ACK_REQs before giving up (20) */
    uint32_t ctrl_retry_us;       /* resend interval of QUERY/BEGIN/COMMIT/ARM (100 ms) */
    uint32_t max_ctrl_tries;      /* (20) */
    uint32_t max_uploads;         /* upload attempts per node (new session id each, 4) */
    uint32_t start_delay_us;      /* START -> sample 0 (50 ms) */
    uint32_t start_copies;        /* START is sent this many times (5), ... */
    uint32_t start_copy_gap_us;   /* ... this far apart (2 ms), each naming the same instant */
    uint32_t drive_hb_timeout_us; /* drive heartbeat silence that aborts a run (200 ms) */
    uint32_t run_confirm_us;      /* sample 0's instant -> RUNNING seen from every node (100 ms) */
    uint32_t max_skew;            /* |k_i - k_j| in samples that aborts a run (4) */
    bool clear_faults;            /* CLEAR_FAULT a drive found in FAULT (else fail) */
    uint8_t sid_seed;             /* first session id (non-zero; e.g. from the clock) */
    uint8_t log_decimation;       /* > 0: the drives send a LOG record every this many samples
                                     while RUNNING (CTRL LOG with every ARM); 0: off (0) */
    uint16_t run_token;           /* this host run's token (non-zero, e.g. from the clock and the
                                     process id; 0: derived from sid_seed). Drives armed by this
                                     run obey only heartbeats and START carrying it. */
} scara_host_opts_t;

typedef enum
{
    SCARA_HOST_N_QUERY = 0,
    SCARA_HOST_N_CLEAR,
    SCARA_HOST_N_BEGIN,
    SCARA_HOST_N_UPLOAD,
    SCARA_HOST_N_COMMIT,
    SCARA_HOST_N_LOADED,
    SCARA_HOST_N_ARM,
    SCARA_HOST_N_ARMED,
    SCARA_HOST_N_RUN,
    SCARA_HOST_N_DONE
} scara_host_node_phase_t;

typedef struct
{
    scara_host_node_cfg_t cfg;
    scara_host_node_phase_t phase;
    uint8_t sid;
    uint16_t n_segs;
    uint16_t next_send;
    uint16_t acked;
    uint8_t credits;
    uint64_t last_progress_us;
    uint64_t last_ctrl_us;
    uint32_t ctrl_tries;
    uint32_t ack_timeouts;
    uint32_t uploads;
    /* what the drive said */
    bool hb_seen;
    uint8_t hb_state;
    uint8_t hb_seq;
    uint32_t hb_seq_errors;
    uint32_t armed_hbs; /* heartbeats seen in ARMED since ARM was acknowledged */
    uint16_t fault;
    uint64_t last_hb_us;
    uint32_t run_index;
    uint64_t run_rx_us;
    bool running_seen; /* RUN(RUNNING) or a RUNNING/DONE heartbeat since START */
    uint32_t loaded_crc;
    uint32_t played_crc;
    /* statistics */
    uint32_t data_frames; /* DATA frames sent, resends included */
    uint32_t resent;      /* DATA frames sent more than once */
    uint32_t nacks;
    uint32_t ack_reqs;
    uint32_t acks;
    uint32_t errs;
    uint64_t upload_t0_us, upload_t1_us;
    uint16_t high_water; /* highest segment sent so far in this session */
} scara_host_node_t;

/* Run phases; also the HostState of HOST_HB (scara_host.c checks they match the DBC). */
typedef enum
{
    SCARA_HOST_PH_UPLOAD = 0,
    SCARA_HOST_PH_ARM,
    SCARA_HOST_PH_RUN,
    SCARA_HOST_PH_END
} scara_host_phase_t;

typedef struct
{
    scara_host_opts_t opt;
    void *user;
    bool (*send)(void *user, const scara_frame_t *frame);
    unsigned n;
    scara_host_node_t node[SCARA_HOST_MAX_NODES];
    scara_host_phase_t phase;
    scara_host_result_t result;
    const char *why; /* static text for a failure (NULL while OK) */
    int why_node;    /* node id the failure concerns, 0 if none */
    uint8_t host_seq;
    scara_host_phase_t hb_phase; /* phase of the last host heartbeat */
    uint64_t t0_us;
    uint64_t last_hb_us;
    uint64_t start_us;   /* first START copy queued */
    uint32_t start_sent; /* START copies queued */
    uint16_t token;      /* the run token (HOST_HB, ARM, START) */
    uint32_t max_skew_seen;
    uint32_t tx_busy; /* send callback refusals (ENOBUFS and the like) */
    uint32_t frames_sent;
    scara_frame_t txq[SCARA_HOST_TXQ];
    unsigned txq_head, txq_count;
} scara_host_t;

void scara_host_default_opts(scara_host_opts_t *o);

/* Start a run over n nodes (1..SCARA_HOST_MAX_NODES); the blobs must outlive the engine. */
void scara_host_init(scara_host_t *e, const scara_host_opts_t *opt, const scara_host_node_cfg_t *nodes,
                     unsigned n, bool (*send)(void *user, const scara_frame_t *frame), void *user,
                     uint64_t now_us);

/* One received frame (any identifier). */
void scara_host_rx(scara_host_t *e, const scara_frame_t *f, uint64_t now_us);

/* Run timers and transmit; call often (at least every millisecond during an upload).
 * Returns the current result (SCARA_HOST_PENDING until the run ends). */
scara_host_result_t scara_host_poll(scara_host_t *e, uint64_t now_us);

/* The controller went bus-off or reported a fatal TX error: the run fails (SCARA_HOST_E_BUS)
 * and the engine sends nothing more (a bus-off controller cannot: what it had queued is
 * dropped, and no ABORT is tried). The drives stop by their host heartbeat timeout. */
void scara_host_bus_fault(scara_host_t *e, const char *why, uint64_t now_us);

/* Abort a run from outside (e.g. SIGINT): broadcast ABORT, result SCARA_HOST_E_FAULT. */
void scara_host_abort(scara_host_t *e, const char *why, uint64_t now_us);

/* Build a node's upload blob (scara_vtab_blob: the table file's header, 64 or 192 bytes, then
 * joint j's records). Returns the length, 0 on a bad table, joint or a cap too small. */
uint32_t scara_host_make_blob(const uint8_t *table, uint32_t table_len, unsigned joint, uint8_t *out,
                              uint32_t cap, uint32_t *table_crc, uint32_t *n_samples, uint32_t *period_us);

const char *scara_host_result_str(scara_host_result_t r);

#endif /* SCARA_HOST_H */
