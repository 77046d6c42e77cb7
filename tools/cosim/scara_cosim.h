/* scara_cosim.h: the drive cores of every joint, run tick by tick against a simulated plant
 * (host only; used by scara-sim for version-2 tables).
 *
 * Each joint gets a real drive core (firmware/core/scara_drive.c, the code the drives run),
 * with a port whose clock is the simulation's, whose encoder reads the plant's joint position
 * quantised to whole counts (floor(q / scale), scale = 2 pi / (counts_per_rev * gear)), and
 * whose output is the plant's voltage. The table is loaded from memory
 * (scara_drive_load_table); the host side is emulated with real frames: host heartbeats every
 * 20 ms, ARM with the joint CRC, one broadcast START one tick before sample 0. Tick k happens
 * at plant time k T: the drive reads q(k T) and returns the voltage it applies on
 * [k T, (k + 1) T), which the caller integrates (scara_sim_stepper_step).
 *
 * Not a library module (it links firmware and lib/vtab): tools/ only. No heap; the struct is
 * large (one 64 KiB table buffer per drive): make it static.
 */
#ifndef SCARA_COSIM_H
#define SCARA_COSIM_H

#include <stddef.h>
#include <stdint.h>

#include "scara_config.h"
#include "scara_drive.h"
#include "scara_motor.h"
#include "scara_status.h"

#define SCARA_COSIM_DEFAULT_CPR 16384u /* 4096-line encoder, 4 edges a line */

typedef struct
{
    scara_drive_t drv[SCARA_MAX_JOINTS];
    unsigned n;
    uint32_t period_us;
    uint32_t t0_us;            /* drive clock at tick 0 */
    uint32_t clock_us;         /* the drives' clock now */
    uint32_t tick;             /* ticks done */
    uint8_t host_seq;
    double scale[SCARA_MAX_JOINTS];   /* rad (m) per count */
    int32_t counts[SCARA_MAX_JOINTS]; /* what the encoder reads at this tick */
    double u[SCARA_MAX_JOINTS];       /* V, the last output of each drive */
    int done[SCARA_MAX_JOINTS];       /* DONE seen */
    uint32_t done_crc[SCARA_MAX_JOINTS];
    uint16_t emcy[SCARA_MAX_JOINTS];  /* last non-zero EMCY code sent */
} scara_cosim_t;

/* Set up n drives (node j + 1, joint j; tick = the table's period, a whole number of
 * microseconds from 100 us to 100 ms; voltage limit = the table's u_sat) with an encoder of
 * counts_per_rev counts per motor turn on gear motors[j].gear, load the table, arm and start
 * them so that the next scara_cosim_tick is tick 0. On failure err says why:
 * SCARA_E_ARG (NULL, n, counts_per_rev 0), SCARA_E_FORMAT (not a version-2 table, or a
 * period the drives cannot tick), or the status of scara_drive_load_table. */
scara_status_t scara_cosim_init(scara_cosim_t *c, const uint8_t *table, size_t len,
                                const scara_motor_t motors[], unsigned n, uint32_t counts_per_rev,
                                char *err, size_t errlen);

/* One tick: the encoders read q[j] (rad or m), every drive ticks, u[j] receives the voltage it
 * applies until the next tick. A host heartbeat goes out every 20 ms while host_alive. */
void scara_cosim_tick(scara_cosim_t *c, const double q[], double u[], int host_alive);

#endif /* SCARA_COSIM_H */
