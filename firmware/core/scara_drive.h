/* scara_drive.h: the drive's protocol core (one joint, one CAN node).
 *
 * Pure C11: no heap, no OS calls, no stdio, no globals. Time, CAN transmission and the motor
 * voltage output are reached only through the scara_drive_port_t function pointers; received
 * frames and bus events are pushed in by the port. The whole state, including the table
 * buffer, lives in one caller-allocated scara_drive_t (a static object on a microcontroller).
 *
 * States (the HB State signal of firmware/protocol/scara_can.dbc):
 *
 *   BOOT -> IDLE -> LOADING -> LOADED -> ARMED -> RUNNING -> DONE
 *                      ^          |  ^      |        |         |
 *                      +-- BEGIN -+  +-STOP-+--------+   ARM (replay)
 *   any state -> FAULT (latched; CLEAR_FAULT -> IDLE once the cause is gone)
 *
 * Host supervision: ARM binds the drive to one host run (ArmToken); from then on only that
 * run's heartbeats (HOST_HB HostToken) and START (StartToken) count. The host is judged by the
 * time since its last heartbeat (cfg.hb_timeout_us), never by gaps in its sequence numbers,
 * so lost heartbeats cost nothing until they add up to a real silence.
 *
 * The output is non-zero only in RUNNING, and in FAULT on a joint whose version-2 table asks
 * for the hold safe state; every other state, and every transition out of RUNNING, drives 0 V
 * (coast) through port.output before the call that caused it returns.
 *
 * Tables: version 1 plays open loop, sample k at tick k, then DONE at 0 V. Version 2 closes a
 * position loop on the encoder (scara_ctrl.h; lib/vtab/README.md "Version 2"): at tick k it
 * applies sat(U_ff[k] + feedback computed at tick k-1), reads the encoder, and computes the
 * feedback for tick k+1 from the reference of that instant. At the end it sends DONE but stays
 * RUNNING, holding the last reference with the table's u_hold as feed-forward, until STOP,
 * ABORT or a host timeout (scara_drive_holding()). A following error beyond the table's e_max
 * or an encoder read failure is a fault. On any fault a joint whose table says
 * SCARA_VTAB_SAFE_HOLD keeps regulating the position measured at the fault (its gravity load
 * must not fall) as long as its encoder reads, its ticks come on time and the error stays
 * within e_max; STOP, CLEAR_FAULT or an NMT reset releases it to 0 V. Every other joint
 * coasts.
 *
 * Calling contract: the port serialises all calls (e.g. a main loop that drains an RX ring
 * filled by the CAN ISR, and calls scara_drive_tick once per timer period). Every call is
 * O(1) except nothing: the table CRC and limit checks run incrementally per DATA frame.
 */
#ifndef SCARA_DRIVE_H
#define SCARA_DRIVE_H

#include <stdbool.h>
#include <stdint.h>

#include "scara_ctrl.h"
#include "scara_frame.h"
#include "scara_vtab.h"

/* Largest version-1 table a drive holds (samples of its one joint). RAM = 64 + 2 * this bytes;
 * a version-2 table (192-byte header, 4 bytes a sample) fits SCARA_DRIVE_MAX_SAMPLES_V2. */
#ifndef SCARA_DRIVE_MAX_SAMPLES
#define SCARA_DRIVE_MAX_SAMPLES 32768u
#endif
#define SCARA_DRIVE_BLOB_MAX       (SCARA_VTAB_HEADER_SIZE + 2u * SCARA_DRIVE_MAX_SAMPLES)
#define SCARA_DRIVE_MAX_SAMPLES_V2 ((SCARA_DRIVE_BLOB_MAX - SCARA_VTAB_V2_HEADER_SIZE) / 4u)
/* Largest upload window (segments in flight) the drive grants. */
#ifndef SCARA_DRIVE_MAX_WINDOW
#define SCARA_DRIVE_MAX_WINDOW 128u
#endif
/* Frames the core can queue when port.send refuses (power of two). */
#ifndef SCARA_DRIVE_TXQ
#define SCARA_DRIVE_TXQ 32u
#endif

_Static_assert(SCARA_DRIVE_MAX_SAMPLES >= 64u && SCARA_DRIVE_MAX_SAMPLES <= 49000u,
               "the 14-bit segment index caps an upload at 98304 bytes");
_Static_assert((SCARA_DRIVE_TXQ & (SCARA_DRIVE_TXQ - 1u)) == 0u, "TXQ must be a power of two");
_Static_assert(SCARA_DRIVE_MAX_WINDOW >= 2u && SCARA_DRIVE_MAX_WINDOW <= 255u, "window range");

typedef enum
{
    SCARA_DRV_BOOT = 0,
    SCARA_DRV_IDLE = 1,
    SCARA_DRV_LOADING = 2,
    SCARA_DRV_LOADED = 3,
    SCARA_DRV_ARMED = 4,
    SCARA_DRV_RUNNING = 5,
    SCARA_DRV_DONE = 6,
    SCARA_DRV_FAULT = 7
} scara_drive_state_t;

/* Controller events the port reports. */
typedef enum
{
    SCARA_BUS_ACTIVE = 0,     /* error active again (after warning/passive or bus-off recovery) */
    SCARA_BUS_PASSIVE = 1,    /* error passive: reported, not a fault */
    SCARA_BUS_OFF = 2,        /* bus-off: latched fault */
    SCARA_BUS_RX_OVERFLOW = 3 /* frames were lost in the receive path */
} scara_bus_event_t;

/* Monotonic diagnostic counters (never decremented, wrap at 2^32), readable over CAN with
 * QUERY COUNTERS in this order (CntIndex; the DBC's value table names them, and
 * scara_drive.c checks the two agree). */
typedef enum
{
    SCARA_CNT_RX_FRAMES = 0, /* frames handed to scara_drive_rx */
    SCARA_CNT_RX_BAD,        /* wrong length, RTR or EFF on one of our identifiers */
    SCARA_CNT_RX_FOREIGN,    /* frames for other nodes or functions (ignored) */
    SCARA_CNT_SEG_DUP,       /* DATA segment already held, same bytes */
    SCARA_CNT_SEG_GAP,       /* DATA segment ahead of the next expected one */
    SCARA_CNT_SEG_STALE,     /* DATA of another session, outside the window or state */
    SCARA_CNT_SEG_RANGE,     /* DATA segment index beyond the announced length */
    SCARA_CNT_SEQ_CONFLICT,  /* DATA segment re-sent with different bytes */
    SCARA_CNT_CRC_ERRORS,    /* COMMIT/ARM CRC or table joint CRC mismatch */
    SCARA_CNT_HB_TIMEOUTS,   /* host heartbeat lost */
    SCARA_CNT_HB_SEQ_GAPS,   /* host heartbeat sequence jumps (lost heartbeats; not a fault) */
    SCARA_CNT_BUS_OFF,
    SCARA_CNT_BUS_PASSIVE,
    SCARA_CNT_RX_OVERFLOW,
    SCARA_CNT_MISSED_TICKS,
    SCARA_CNT_ABORTS,
    SCARA_CNT_FAULTS,     /* entries into FAULT */
    SCARA_CNT_TX_DROPPED, /* frames lost because the TX queue was full */
    SCARA_CNT_UPLOAD_TIMEOUTS,
    SCARA_CNT_CTRL_DUP,      /* repeated commands answered idempotently */
    SCARA_CNT_CTRL_REJECTED, /* commands answered with ERR */
    SCARA_CNT_HB_FOREIGN,    /* host heartbeats of another host run while armed or running */
    SCARA_CNT_LAST
} scara_drive_counter_t;

/* The port: everything the core needs from the outside world. */
typedef struct
{
    void *user; /* passed back to every callback */
    /* Free-running microsecond clock (wraps at 2^32; intervals must stay below 35 min). */
    uint32_t (*now_us)(void *user);
    /* Queue one frame for transmission; false if there is no room now (the core retries). */
    bool (*send)(void *user, const scara_frame_t *frame);
    /* Apply a motor voltage: sample in table LSB and the same in microvolts. */
    void (*output)(void *user, int16_t sample, int32_t microvolts);
    /* Optional (may be NULL): make the next tick happen at t_us and then every period, so
     * that all drives playing after one broadcast START tick in phase. */
    void (*align_tick)(void *user, uint32_t t_us);
    /* Optional (NULL: version-2 tables are refused): the joint's position encoder, read at the
     * tick. Writes the counts (signed, growing with the joint position) and returns true, or
     * false when it cannot read (a fault). Count c means a joint position in
     * [c, c + 1) * 2 pi / (counts_per_rev * gear) rad (m for a prismatic joint, gear in rad/m):
     * floor(position / scale), as a quadrature counter homed at joint position 0 gives; the
     * drive takes the middle of that interval. */
    bool (*encoder)(void *user, int32_t *counts);
    uint32_t counts_per_rev; /* encoder counts per motor revolution (e.g. 4 x 4096 lines) */
    float gear;              /* motor rad per joint rad (or per m), > 0 */
} scara_drive_port_t;

/* The port's current input, optional (set with scara_drive_set_sensors; NULL reads as 0):
 * the measured armature current in milliamperes, read with port.user once per log record (the
 * position a record carries is port.encoder's). Kept apart from scara_drive_port_t so that a
 * port without it needs no change. */
typedef struct
{
    int32_t (*current_ma)(void *user);
} scara_drive_sensors_t;

/* Closed-loop playback of a version-2 table (scara_ctrl.h), part of scara_drive_t. */
typedef struct
{
    bool active;        /* the loaded table is version 2 */
    bool holding;       /* RUNNING past the table's end, holding its last reference */
    bool fault_hold;    /* FAULT with the hold safe state: regulating r_hold */
    uint8_t safe_state; /* SCARA_VTAB_SAFE_* of the loaded table */
    scara_ctrl_gains_t gains;
    scara_ctrl_state_t st;
    float q_lsb;     /* rad (m) per position LSB */
    float enc_scale; /* rad (m) per encoder count */
    float lsb_v;     /* V per table LSB */
    float e_max;     /* following-error limit */
    float u_hold;    /* feed-forward after the end, V */
    int32_t q0;      /* start reference, position LSB */
    int32_t q_acc;   /* reference for the next measurement, position LSB */
    float r_hold;    /* fault hold reference, rad (m) */
    float u_next;    /* voltage of the next tick, V */
    /* this run (since START) */
    float e_last;       /* last error, rad (m) */
    float e_peak;       /* largest |error| */
    uint32_t sat_ticks; /* ticks whose output was clipped at u_sat */
} scara_drive_loop_t;

typedef struct
{
    uint8_t node;               /* CAN node 1..126 */
    uint8_t joint;              /* table joint this drive plays, 0 .. SCARA_VTAB_MAX_JOINTS-1 */
    uint32_t period_us;         /* tick period; a table's period_ns must equal 1000 * this */
    uint32_t late_us;           /* a RUNNING tick later than period + late_us is a missed tick */
    uint32_t hb_timeout_us;     /* host heartbeat silence that faults ARMED/RUNNING (60 ms) */
    uint32_t alive_timeout_us;  /* silence after which the host counts as gone otherwise (1 s) */
    uint32_t upload_timeout_us; /* LOADING with no upload frame -> IDLE (1 s) */
    uint32_t arm_timeout_us;    /* ARMED without START -> LOADED (5 s) */
    uint32_t hb_idle_us;        /* own heartbeat period when not ARMED/RUNNING (100 ms) */
    uint32_t hb_active_us;      /* own heartbeat period when ARMED/RUNNING (20 ms) */
    uint32_t run_status_us;     /* RUN status period while RUNNING (10 ms) */
    int32_t v_limit_uv;         /* hardware limit: max_abs * lsb_uv must not exceed it */
} scara_drive_config_t;

/* A queued frame: the drive only sends 11-bit data frames, so 12 bytes instead of a whole
 * scara_frame_t (this keeps the RAM beside the table within 2 KiB on the Cortex-M4). */
typedef struct
{
    uint16_t id;
    uint8_t len;
    uint8_t data[8];
} scara_drive_txf_t;

typedef struct
{
    scara_drive_txf_t q[SCARA_DRIVE_TXQ];
    uint8_t head;
    uint8_t count;
} scara_drive_txq_t;

typedef struct
{
    scara_drive_config_t cfg;
    scara_drive_port_t port;
    scara_drive_sensors_t sensors;
    scara_drive_state_t state;
    uint16_t fault; /* latched EMCY code, 0 if none */
    uint32_t cnt[SCARA_CNT_LAST];

    /* upload session */
    uint8_t sid;
    uint8_t window;
    uint8_t ack_every;
    bool nack_sent;
    bool header_ok;
    bool loaded; /* a verified table is in buf */
    uint32_t total_len;
    uint16_t n_segs;
    uint16_t next_seg;
    uint32_t blob_crc;          /* CRC-32C of blob[0 .. 6 next_seg) */
    uint32_t sample_crc;        /* CRC-32C of the sample bytes received so far */
    int32_t max_abs_seen;       /* largest |sample| received */
    scara_vtab_header_t header; /* the upload's, decoded once it is in (64 or 192 bytes); kept
                                    here, not on the stack: the receive path runs deep */
    uint32_t last_upload_us;

    /* playback */
    const uint8_t *tab; /* the joint's records: in blob, or a caller's table */
    uint32_t n_samples;
    uint32_t table_crc; /* header.joint_crc[joint], verified */
    int32_t lsb_uv;
    uint32_t k; /* next sample to play */
    uint32_t played_crc;
    uint16_t token;
    uint32_t start_us; /* when sample 0 is due (START time + delay) */
    bool tick_valid;
    uint32_t last_tick_us;
    uint32_t armed_us;
    uint32_t last_run_status_us;

    /* supervision: the host run that armed the drive (its token) is the only one whose
     * heartbeats keep it ARMED or RUNNING */
    bool host_seen;
    bool host_alive;
    uint8_t host_seq;
    uint16_t host_token; /* HostToken of the last heartbeat accepted */
    uint16_t run_token;  /* ArmToken of the run armed (ARMED/RUNNING only) */
    uint32_t host_hb_us;
    uint8_t hb_seq;
    uint32_t last_hb_us;
    bool bus_off;
    bool bus_passive_seen;
    bool bad_len_reported;
    uint8_t last_result_kind; /* SCARA_KIND_LOADED or _DONE, 0 if none */

    /* log records (CTRL LOG): one LOG frame every log_decimation ticks, 0 = off */
    uint8_t log_decimation;
    bool log_always;    /* also outside RUNNING */
    uint32_t log_ticks; /* ticks since logging was switched on (outside RUNNING) */
    int32_t out_uv;     /* the voltage applied now */

    scara_drive_loop_t loop;

    scara_drive_txq_t txq;
    uint8_t blob[SCARA_DRIVE_BLOB_MAX];
} scara_drive_t;

/* Fill *cfg with the defaults above for node (joint = node - 1, 1 ms tick, 24 V limit). */
void scara_drive_default_config(scara_drive_config_t *cfg, uint8_t node);

/* Initialise (power-on): state BOOT, output 0 V, boot-up heartbeat sent; the first tick moves
 * to IDLE. cfg and port are copied. Counters start at zero. Returns false (and leaves the
 * drive in FAULT-free BOOT doing nothing) if cfg or port is unusable. */
bool scara_drive_init(scara_drive_t *d, const scara_drive_config_t *cfg, const scara_drive_port_t *port);

/* Give the drive its measuring inputs (copied; survives an NMT reset, not scara_drive_init).
 * NULL clears them. */
void scara_drive_set_sensors(scara_drive_t *d, const scara_drive_sensors_t *sensors);

/* Load a whole table file (lib/vtab/README.md, e.g. embedded with scara-vtab-tool export-c)
 * from memory, with the checks an upload gets (scara_vtab_check, then this drive's joint,
 * capacity, period, voltage limit, encoder for version 2): the drive is then LOADED as after a
 * COMMIT, and ARM (crc = the joint's CRC) and START play it. The table is used in place, not
 * copied: it must stay unchanged while loaded (until the next BEGIN, load, CLEAR_FAULT or
 * reset). Allowed in IDLE, LOADED and DONE. Statuses: SCARA_OK; SCARA_E_ARG (NULL, another
 * state, the table has no joint for this drive, version 2 without an encoder); the statuses
 * of scara_vtab_check; SCARA_E_CAPACITY (more samples than this drive holds); SCARA_E_FORMAT
 * (period differs from the tick); SCARA_E_RANGE (voltage above cfg.v_limit_uv). On failure
 * nothing changes. Cost: one pass over the table (the one call that is not O(1)). */
scara_status_t scara_drive_load_table(scara_drive_t *d, const uint8_t *table, size_t len);

/* One received frame (any identifier; frames for others are counted and ignored). */
void scara_drive_rx(scara_drive_t *d, const scara_frame_t *frame);

/* The periodic tick (once per cfg.period_us): plays one sample while RUNNING, runs the
 * timeouts, sends heartbeats and RUN status, retries queued frames. */
void scara_drive_tick(scara_drive_t *d);

/* A controller event (bus-off, error passive, recovery, RX overflow). */
void scara_drive_bus_event(scara_drive_t *d, scara_bus_event_t ev);

/* The port itself stops the drive (a signal, a shutdown, a local stop input): 0 V at once,
 * FAULT latched with EMCY SCARA_EMCY_HALT (detail passed through), announced on the bus.
 * Safe to call in any state and more than once. */
void scara_drive_halt(scara_drive_t *d, uint32_t detail);

/* Read-only accessors. */
scara_drive_state_t scara_drive_state(const scara_drive_t *d);
uint16_t scara_drive_fault(const scara_drive_t *d);
uint32_t scara_drive_counter(const scara_drive_t *d, scara_drive_counter_t c);
/* Sample index that the next RUNNING tick plays (== n_samples after DONE). */
uint32_t scara_drive_index(const scara_drive_t *d);
/* CRC-32C of the table records played so far in this run (version 1: the applied samples;
 * version 2: the records consumed, so both equal the joint CRC at the end). */
uint32_t scara_drive_played_crc(const scara_drive_t *d);
/* Version 2: RUNNING past the end of the table, holding its last reference. */
bool scara_drive_holding(const scara_drive_t *d);
/* Version 2: the loop's state (NULL for a version-1 table). */
const scara_drive_loop_t *scara_drive_loop(const scara_drive_t *d);
/* Short name of a state, never NULL. */
const char *scara_drive_state_str(scara_drive_state_t s);

#endif /* SCARA_DRIVE_H */
