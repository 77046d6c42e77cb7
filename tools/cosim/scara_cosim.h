/* scara_cosim.h: a version-2 table played in closed loop by the drive cores of every joint,
 * tick by tick, against the CVODE plant (host only; scara-sim and the Python binding).
 *
 * Each joint gets a real drive core (firmware/core/scara_drive.c, the code the drives run),
 * with a port whose clock is the simulation's, whose encoder reads the plant's joint position
 * quantised to whole counts (floor(q / scale), scale = 2 pi / (counts_per_rev * gear)), and
 * whose output is the plant's voltage. The table is loaded from memory
 * (scara_drive_load_table); the host side is emulated with real frames: host heartbeats every
 * 20 ms, ARM with the joint CRC, one broadcast START one tick before sample 0. Tick k happens
 * at plant time k T: the drive reads q(k T) and returns the voltage it applies on
 * [k T, (k + 1) T), over which the plant is integrated (scara_sim_stepper_step). After the
 * table's n_samples ticks the drives report DONE and hold the last reference; the hold lasts
 * ceil(opts->settle_time / T) ticks (at least one).
 *
 * Not a library module (it links firmware and lib/sim): tools/ only (libscara_cosim). The
 * drive cores live on the heap for the run (one 64 KiB table buffer each); no globals: runs
 * in separate threads are independent.
 */
#ifndef SCARA_COSIM_H
#define SCARA_COSIM_H

#include <stddef.h>
#include <stdint.h>

#include "scara_config.h"
#include "scara_robot.h"
#include "scara_sim.h"
#include "scara_status.h"

#define SCARA_COSIM_DEFAULT_CPR 16384u    /* 4096-line encoder, 4 edges a line */
#define SCARA_COSIM_MAX_TICKS   10000000u /* bound on the hold's ticks (settle_time / T) */

/* One joint's drive at the end of a run. */
typedef struct
{
    double saturated_s; /* time its output was clipped at u_sat (ticks x T), s */
    double error_peak;  /* largest |q_ref - q| its loop saw, rad (m) */
    char state[12];     /* its state (scara_drive_state_str): "RUNNING" while holding */
    int running;        /* state RUNNING */
    uint16_t fault;     /* scara_drive_fault (0: none) */
    uint16_t emcy;      /* last non-zero EMCY code it sent (0: none) */
    int done;           /* it sent DONE */
    uint32_t done_crc;  /* the played CRC of its DONE */
    int done_crc_ok;    /* DONE sent with the table's joint CRC */
} scara_cosim_joint_t;

typedef struct
{
    /* During the run, at every observer call: each drive's position error (q_ref - q, rad or
     * m, the loop's e_last) computed at that tick; NaN for a joint without a loop. */
    double e[SCARA_MAX_JOINTS];
    uint32_t n_samples;  /* the table's */
    uint64_t hold_ticks; /* ticks after the table */
    uint64_t ticks;      /* ticks run */
    scara_cosim_joint_t joint[SCARA_MAX_JOINTS];
    int drives_ok;     /* every drive sent DONE with its CRC and is RUNNING (holding) */
    char message[256]; /* on a status other than SCARA_OK: why */
} scara_cosim_report_t;

/* Play the version-2 table (len bytes) on the plant (robot, plant_motors: perturbed as the
 * caller wishes) from rest at q0 with currents i0. The drives are configured from the table
 * (period, u_sat as the voltage limit) and from drive_motors (the gear of each encoder: the
 * nominal motors), with counts_per_rev counts per motor turn. Of opts: rtol, atol_*,
 * max_steps, max_step (the plant's integration) and settle_time (the hold).
 *
 * observer (may be NULL) sees one point at every tick k = 0 .. n_samples + hold_ticks, at
 * t = k T: q, qd, i at the tick, u_left / di_left under the previous tick's voltage, u / di
 * under the voltage the drives just decided (except at the last point, where no tick runs);
 * phase MOTION for k <= n_samples, SETTLE after; report->e holds the drives' errors of that
 * tick. Returning non-zero stops the run (result->stopped = 1, SCARA_OK).
 *
 * result receives start (t = 0), end_motion (t = n_samples T), end_settle (the last point),
 * the integrator's statistics, and on SCARA_E_NOT_CONVERGED CVODE's failure; report the
 * drives' summary. Statuses (report->message says why): SCARA_OK; SCARA_E_ARG (NULL,
 * counts_per_rev 0, a joint count the robot does not have); SCARA_E_FORMAT (not a valid
 * version-2 table of this arm, a period the drives cannot tick: whole microseconds from
 * 100 us to 100 ms, or more than SCARA_COSIM_MAX_TICKS ticks of hold); the status of
 * scara_drive_load_table when a drive refuses the table; SCARA_E_NONFINITE (q0, i0);
 * SCARA_E_INTERNAL (out of memory, a drive that does not arm, SUNDIALS could not start);
 * SCARA_E_NOT_CONVERGED (CVODE failed; result names the call and flag). */
scara_status_t scara_cosim_run(const uint8_t *table, size_t len, const scara_robot_t *robot,
                               const scara_motor_t plant_motors[], const scara_motor_t drive_motors[],
                               const scara_real_t q0[], const scara_real_t i0[], uint32_t counts_per_rev,
                               const scara_sim_opts_t *opts, scara_sim_observer_t observer, void *user,
                               scara_sim_result_t *result, scara_cosim_report_t *report);

#endif /* SCARA_COSIM_H */
