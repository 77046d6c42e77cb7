/* fw_sim.h: a deterministic in-process CAN bus for the firmware tests.
 *
 * One host engine (firmware/host/scara_host) and up to four drive cores share a simulated
 * classic-CAN bus at 1 Mbit/s: frames wait in per-node queues, the lowest identifier wins
 * arbitration, each frame occupies the bus for its worst-case stuffed length (55 + 10 n bits),
 * and a fault hook decides per receiver whether a frame is delivered, dropped, duplicated,
 * corrupted or held back (reordered). Time is event driven (microseconds), so a 15 s run
 * takes a fraction of a second. Every drive output is checked against the invariants:
 * non-zero only in RUNNING, sample k equal to table[k], no output after a fault.
 */
#ifndef FW_SIM_H
#define FW_SIM_H

#include <stdbool.h>
#include <stdint.h>

#include "scara_drive.h"
#include "scara_host.h"

#define SIM_MAX_DRIVES 4
#define SIM_QCAP       256
#define SIM_HOST       (-1)

typedef enum
{
    SIM_DELIVER = 0,
    SIM_DROP,
    SIM_DUP,
    SIM_HOLD
} sim_action_t;

struct sim;
/* Called once per (frame, receiver); may modify *f (corruption). receiver is a drive index
 * or SIM_HOST; sender likewise. */
typedef sim_action_t (*sim_fault_fn)(struct sim *s, int sender, int receiver, scara_frame_t *f);

typedef struct
{
    scara_frame_t q[SIM_QCAP];
    unsigned head, count;
} sim_queue_t;

typedef struct
{
    scara_drive_t drv;
    int idx;
    struct sim *sim;
    sim_queue_t txq;
    int64_t clock_offset_us; /* drive clock = sim time + offset */
    uint64_t next_tick_us;   /* sim time */
    bool tick_paused;
    int skip_ticks;     /* > 0: the next n ticks are not delivered (missed-tick test) */
    scara_frame_t held; /* a frame held back for reordering */
    bool has_held;
    /* invariant bookkeeping */
    int16_t *played; /* played[k] as applied */
    uint32_t played_cap;
    uint32_t played_n;   /* highest k + 1 applied */
    uint32_t violations; /* invariant violations seen */
    uint32_t nonzero_outputs;
    uint64_t last_nonzero_us;
    uint64_t fault_us; /* sim time of the first entry into FAULT */
    int16_t last_sample;
} sim_drive_t;

typedef struct sim
{
    uint64_t t;
    scara_host_t host;
    bool host_active; /* polled and receiving (false = dead or stopped) */
    bool host_started;
    bool host_bus_off;          /* the host's controller is bus-off: nothing it sends reaches the bus */
    uint32_t host_tx_while_off; /* send attempts while bus-off */
    sim_queue_t host_txq;
    scara_frame_t host_held;
    bool host_has_held;
    int n_drives;
    sim_drive_t d[SIM_MAX_DRIVES];
    uint64_t bus_free_us;
    uint32_t host_poll_us;
    sim_fault_fn fault;
    void *fault_ctx;
    uint32_t rng;
    /* statistics */
    uint64_t bus_bits; /* worst-case bits of every frame put on the bus */
    uint32_t frames;   /* frames put on the bus */
    uint32_t frames_by_fn[16];
    uint32_t start_frames; /* broadcast START frames put on the bus */
    const uint8_t *table;  /* the .vtab being played (for the bit-exact check) */
    uint32_t table_len;
    uint32_t table_samples; /* its n_samples (a version-2 drive keeps outputting after them) */
} sim_t;

/* A two-joint (or n-joint) table in a static buffer: sample k of joint j is a deterministic
 * pattern with |v| <= 20000 LSB of 1 mV. Returns the table length. In version sim_table_version
 * (1 by default; 2: the same voltages as feed-forward, a position reference moving 1 nrad a
 * tick, loop gains 0 so that the drive applies exactly the feed-forward, coast on faults). */
extern unsigned sim_table_version;
uint32_t sim_make_table(uint8_t *buf, uint32_t cap, unsigned n_joints, uint32_t n_samples);

/* Set up drives 1..n (node i+1, joint i) and the host engine (not started yet). */
void sim_init(sim_t *s, int n_drives, const uint8_t *table, uint32_t table_len);
/* Start the host engine with opts over all drives (blobs built from the table). */
void sim_start_host(sim_t *s, const scara_host_opts_t *opt);
/* Advance simulated time to t_end or until the host finishes (if stop_on_result). */
scara_host_result_t sim_run(sim_t *s, uint64_t t_end_us, bool stop_on_result);
/* A deterministic pseudo-random number in [0, 1e6). */
uint32_t sim_rand(sim_t *s);
/* Compare drive i's applied samples with the table, bit for bit; true if all n match. */
bool sim_played_matches(const sim_t *s, int i);
/* Compare what drive i applied so far (samples 0 .. played_n-1) with the table: true if every
 * applied sample equals the table's (a failed run must still never play a wrong sample). */
bool sim_played_prefix_matches(const sim_t *s, int i);
/* Reboot drive i (power cycle: counters too). */
void sim_reboot(sim_t *s, int i);
/* Inject a frame as if sent by the host (goes through the bus and the fault hook). */
void sim_host_inject(sim_t *s, const scara_frame_t *f);
void sim_free(sim_t *s);

#endif /* FW_SIM_H */
