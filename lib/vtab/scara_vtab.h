/* scara_vtab.h: the voltage lookup table format (versions 1 and 2), reader and writer.
 *
 * The format is specified in lib/vtab/README.md. In short: a little-endian header (64 bytes in
 * version 1, 192 in version 2), then n_joints blocks of n_samples records (joint-major: all of
 * joint 0, then joint 1, ...), then a CRC-32C of everything before it. Sample k of joint j is
 * played during [k period, (k+1) period); its voltage is sample * lsb_uv[j] microvolts.
 *   version 1: a record is one int16 voltage; the drive plays it open loop, 0 V after the end.
 *   version 2: a record is an int16 feed-forward voltage and an int16 position increment; the
 *              header adds, per joint, the start position, the position LSB, the loop gains,
 *              the voltage the loop may use, the hold voltage after the end, the following-
 *              error limit and the safe state on a fault, and its own CRC. The drive closes a
 *              position loop around the feed-forward (firmware/core/scara_ctrl.h).
 *
 * Fixed-size, no heap, no stdio: the same code runs in the host tools and on the drive.
 * Buffers are owned by the caller; nothing is kept after a call returns.
 */
#ifndef SCARA_VTAB_H
#define SCARA_VTAB_H

#include <stddef.h>
#include <stdint.h>

#include "scara_status.h"

#define SCARA_VTAB_MAGIC_0         'V'
#define SCARA_VTAB_MAGIC_1         'T'
#define SCARA_VTAB_MAGIC_2         'A'
#define SCARA_VTAB_MAGIC_3         'B'
#define SCARA_VTAB_VERSION         1u   /* open-loop voltages */
#define SCARA_VTAB_VERSION_2       2u   /* feed-forward voltage + position reference, loop parameters */
#define SCARA_VTAB_HEADER_SIZE     64u  /* version 1 */
#define SCARA_VTAB_V2_HEADER_SIZE  192u /* version 2 */
#define SCARA_VTAB_MAX_HEADER_SIZE SCARA_VTAB_V2_HEADER_SIZE
#define SCARA_VTAB_CRC_SIZE        4u
#define SCARA_VTAB_MAX_JOINTS      3u
/* Largest sample count per joint a reader accepts (e.g. 1 kHz for 10 minutes). */
#ifndef SCARA_VTAB_MAX_SAMPLES
#define SCARA_VTAB_MAX_SAMPLES 600000u
#endif

/* Safe state of a joint after a fault (version 2; version 1 always coasts). */
#define SCARA_VTAB_SAFE_COAST 0u /* 0 V: the axis coasts (no load holds it) */
#define SCARA_VTAB_SAFE_HOLD  1u /* keep regulating the position of the fault instant (gravity) */

/* Version 2: what the drive's loop needs for one joint (README.md "Version 2"). Positions are
 * in joint units (rad, or m for a prismatic joint), voltages in V at the motor. */
typedef struct
{
    uint32_t q_lsb_p;   /* position LSB in 1e-12 rad (or m), >= 1 */
    int32_t q0;         /* start reference q_ref[-1] = q0 q_lsb (the position at t = 0) */
    uint32_t u_sat_uv;  /* the loop's voltage limit, uV: |U| never exceeds it; >= 1 */
    int16_t u_hold;     /* feed-forward after the end, in lsb_uv steps, -32767..32767 */
    uint8_t safe_state; /* SCARA_VTAB_SAFE_* */
    /* The controller (firmware/core/scara_ctrl.h): PID with a first-order derivative filter.
     * Finite, >= 0. kp V/rad, ki V/(rad s), kd V s/rad, tau_d s (0: unfiltered difference). */
    float kp, ki, kd, tau_d;
    float e_max; /* following-error limit, rad (or m), > 0: beyond it the drive faults */
} scara_vtab_loop_t;

typedef struct
{
    uint16_t version;                          /* SCARA_VTAB_VERSION or SCARA_VTAB_VERSION_2 */
    uint8_t n_joints;                          /* 1 .. SCARA_VTAB_MAX_JOINTS */
    uint32_t n_samples;                        /* per joint, 1 .. SCARA_VTAB_MAX_SAMPLES */
    uint32_t period_ns;                        /* sample period, > 0 */
    uint32_t lsb_uv[SCARA_VTAB_MAX_JOINTS];    /* microvolts per LSB, > 0 (1000 = 1 mV) */
    uint32_t joint_crc[SCARA_VTAB_MAX_JOINTS]; /* CRC-32C of each joint's sample bytes */
    int16_t max_abs[SCARA_VTAB_MAX_JOINTS];    /* largest |sample| of each joint */
    /* version 2 only (all zero for version 1) */
    uint32_t header_crc; /* CRC-32C of header bytes 0 .. 187 */
    scara_vtab_loop_t loop[SCARA_VTAB_MAX_JOINTS];
} scara_vtab_header_t;

/* Header size of a version: 64 (1), 192 (2), 0 for any other version. */
size_t scara_vtab_header_size_of(uint16_t version);

/* Bytes per record: 2 (version 1: the voltage), 4 (version 2: voltage, position step); 0 for
 * an unknown version. */
size_t scara_vtab_record_size(uint16_t version);

/* Total file size for a header: header_size + record_size n_joints n_samples + 4; 0 if header
 * is NULL, or its version, n_joints or n_samples is out of range. Here (and in the joint and
 * blob sizes below) a version of 0, a struct filled by hand, counts as version 1. */
size_t scara_vtab_file_size(const scara_vtab_header_t *header);

/* Header <-> bytes. encode writes header_size_of(version) bytes (64 or 192) of the fields as
 * they are, the version-2 header CRC computed over them (NULL or an unknown version: does
 * nothing). decode checks magic (SCARA_E_FORMAT), version (SCARA_E_VERSION), that len covers
 * that version's header (SCARA_E_TRUNCATED), the version-2 header CRC (SCARA_E_CRC), and field
 * ranges, unused joint slots and reserved bytes being zero (SCARA_E_FORMAT); a well-formed
 * n_samples above SCARA_VTAB_MAX_SAMPLES gives SCARA_E_CAPACITY. *header is written only on
 * success. scara_vtab_header_decode(in, h) is scara_vtab_header_decode_len(in, 64, h): enough
 * for version 1 only (a version-2 header then gives SCARA_E_TRUNCATED). */
void scara_vtab_header_encode(const scara_vtab_header_t *header, uint8_t *out);
scara_status_t scara_vtab_header_decode_len(const uint8_t *in, size_t len, scara_vtab_header_t *header);
scara_status_t scara_vtab_header_decode(const uint8_t in[SCARA_VTAB_HEADER_SIZE],
                                        scara_vtab_header_t *header);

/* How many header bytes the table starting at in needs, from its first len bytes: the
 * version's header size once magic and version are in (len >= 6), otherwise
 * SCARA_VTAB_HEADER_SIZE. A receiver decodes the header once it holds that many bytes. */
size_t scara_vtab_header_size_needed(const uint8_t *in, size_t len);

/* Validate a whole table in memory: header, exact length (SCARA_E_TRUNCATED if shorter,
 * SCARA_E_FORMAT if longer), file CRC and every joint CRC (SCARA_E_CRC), |sample| <= max_abs
 * (SCARA_E_FORMAT; so -32768 never passes) and, in version 2, every accumulated position in
 * int32 (SCARA_E_FORMAT). The order and the reasons are in README.md. On success *header is
 * filled, on failure it is untouched. Cost: one pass over len bytes. */
scara_status_t scara_vtab_check(const uint8_t *buf, size_t len, scara_vtab_header_t *header);

/* Sample k of joint j of a checked table (the record's little-endian int16 voltage). 0 for
 * NULL arguments and for joint or k outside the table (0 V is also what a version-1 drive
 * plays after the last sample). */
int16_t scara_vtab_sample(const uint8_t *buf, const scara_vtab_header_t *header, unsigned joint, uint32_t k);

/* Version 2: the position step of record k of joint j (q_ref[k] = q_ref[k-1] + dq[k], in q_lsb
 * steps, q_ref[-1] = q0). 0 for a version-1 table, NULL arguments, joint or k outside. */
int16_t scara_vtab_dq(const uint8_t *buf, const scara_vtab_header_t *header, unsigned joint, uint32_t k);

/* Byte offset of joint j's block of records in the file (and the size of the block):
 * header_size + j record_size n_samples. 0 for a bad header or joint. */
size_t scara_vtab_joint_offset(const scara_vtab_header_t *header, unsigned joint);
size_t scara_vtab_joint_bytes(const scara_vtab_header_t *header);

/* ---- one joint's upload blob (host -> drive, firmware/protocol/README.md "Upload") -------- */

/* The blob a drive playing joint j receives: the table's whole header followed by joint j's
 * block of records, header_size + record_size n_samples bytes (scara_vtab_blob_size).
 * scara_vtab_blob checks the table (scara_vtab_check's statuses; SCARA_E_ARG for a joint the
 * table does not have or NULL pointers), then copies the blob into out (SCARA_E_CAPACITY if
 * cap is too small). *len is 0 on failure; *header (may be NULL) receives the checked header. */
size_t scara_vtab_blob_size(const scara_vtab_header_t *header);
scara_status_t scara_vtab_blob(const uint8_t *table, size_t table_len, unsigned joint, uint8_t *out,
                               size_t cap, size_t *len, scara_vtab_header_t *header);

/* Round volts[k] to the nearest LSB of lsb_uv microvolts (ties away from zero; README.md
 * "Quantisation"). SCARA_E_RANGE if a value does not fit -32767..32767, SCARA_E_NONFINITE for
 * NaN/inf, SCARA_E_ARG for NULL volts/out or lsb_uv 0; on failure nothing is written.
 * *max_err_v (may be NULL) receives the largest |quantised - exact| in volts, at most half an
 * LSB. */
scara_status_t scara_vtab_quantize(const double *volts, uint32_t n, uint32_t lsb_uv, int16_t *out,
                                   double *max_err_v);

/* Write a complete table into out (capacity cap bytes): fills header->version, joint_crc and
 * max_abs from samples[j][0 .. n_samples-1], then encodes header, samples and CRC. *len gets
 * the size. SCARA_E_CAPACITY if cap is too small or n_samples > SCARA_VTAB_MAX_SAMPLES,
 * SCARA_E_ARG for NULL pointers and bad header fields (lsb_uv of unused joints must be 0),
 * SCARA_E_RANGE for a sample of -32768. On failure *len is 0, out and *header untouched. */
scara_status_t scara_vtab_write(scara_vtab_header_t *header, const int16_t *const samples[], uint8_t *out,
                                size_t cap, size_t *len);

/* Round positions q[k] (rad or m) to steps of q_lsb_p * 1e-12 (ties away from zero, as
 * scara_vtab_quantize): x = (q * 1e12) / q_lsb_p in IEEE double. SCARA_E_RANGE if a value does
 * not fit int32 (-2147483647 .. 2147483647), SCARA_E_NONFINITE, SCARA_E_ARG as quantize; on
 * failure nothing is written. *max_err (may be NULL): the largest |quantised - exact|, in rad
 * (or m), at most half an LSB. */
scara_status_t scara_vtab_quantize_position(const double *q, uint32_t n, uint32_t q_lsb_p, int32_t *out,
                                            double *max_err);

/* Write a version-2 table: header supplies n_joints, n_samples, period_ns, lsb_uv and loop[j]
 * (q0, q_lsb_p, u_sat_uv, u_hold, safe_state, gains, e_max; unused slots must be zero);
 * u[j][k] are the feed-forward samples and q[j][k] the absolute position references in q_lsb
 * steps, k < n_samples (q[j][k] is the reference for the measurement at the end of interval k:
 * README.md "Version 2"). The writer stores dq[k] = q[k] - q[k-1] (q[-1] = q0) and fills
 * version, joint_crc, max_abs and header_crc. Statuses as scara_vtab_write, and SCARA_E_ARG for
 * a loop field out of its range, SCARA_E_RANGE for a step dq outside int16, a sample or u_hold
 * of -32768, or max_abs lsb_uv or |u_hold| lsb_uv above u_sat_uv. On failure *len is 0, out
 * and *header untouched. u and q must not overlap out. */
scara_status_t scara_vtab_write_v2(scara_vtab_header_t *header, const int16_t *const u[],
                                   const int32_t *const q[], uint8_t *out, size_t cap, size_t *len);

#endif /* SCARA_VTAB_H */
