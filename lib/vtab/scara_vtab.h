/* scara_vtab.h: the voltage lookup table format (version 1), reader and writer.
 *
 * The format is specified in lib/vtab/README.md. In short: a 64-byte little-endian header,
 * then n_joints blocks of n_samples int16 voltages (joint-major: all of joint 0, then joint 1,
 * ...), then a CRC-32C of everything before it. Sample k of joint j is played during
 * [k period, (k+1) period); the voltage is sample * lsb_uv[j] microvolts.
 *
 * Fixed-size, no heap, no stdio: the same code runs in the host tools and on the drive.
 * Buffers are owned by the caller; nothing is kept after a call returns.
 */
#ifndef SCARA_VTAB_H
#define SCARA_VTAB_H

#include <stddef.h>
#include <stdint.h>

#include "scara_status.h"

#define SCARA_VTAB_MAGIC_0 'V'
#define SCARA_VTAB_MAGIC_1 'T'
#define SCARA_VTAB_MAGIC_2 'A'
#define SCARA_VTAB_MAGIC_3 'B'
#define SCARA_VTAB_VERSION 1u
#define SCARA_VTAB_HEADER_SIZE 64u
#define SCARA_VTAB_CRC_SIZE 4u
#define SCARA_VTAB_MAX_JOINTS 3u
/* Largest sample count per joint a reader accepts (e.g. 1 kHz for 10 minutes). */
#ifndef SCARA_VTAB_MAX_SAMPLES
#define SCARA_VTAB_MAX_SAMPLES 600000u
#endif

typedef struct
{
    uint16_t version;                          /* SCARA_VTAB_VERSION */
    uint8_t n_joints;                          /* 1 .. SCARA_VTAB_MAX_JOINTS */
    uint32_t n_samples;                        /* per joint, 1 .. SCARA_VTAB_MAX_SAMPLES */
    uint32_t period_ns;                        /* sample period, > 0 */
    uint32_t lsb_uv[SCARA_VTAB_MAX_JOINTS];    /* microvolts per LSB, > 0 (1000 = 1 mV) */
    uint32_t joint_crc[SCARA_VTAB_MAX_JOINTS]; /* CRC-32C of each joint's sample bytes */
    int16_t max_abs[SCARA_VTAB_MAX_JOINTS];    /* largest |sample| of each joint */
} scara_vtab_header_t;

/* Total file size for a header: 64 + 2 n_joints n_samples + 4; 0 if header is NULL or
 * n_joints or n_samples is out of range. */
size_t scara_vtab_file_size(const scara_vtab_header_t *header);

/* Header <-> 64 bytes. encode writes the fields as they are (NULL: does nothing). decode
 * checks magic (SCARA_E_FORMAT), version (SCARA_E_VERSION), and field ranges, unused joint
 * slots and reserved bytes being zero (SCARA_E_FORMAT); a well-formed n_samples above
 * SCARA_VTAB_MAX_SAMPLES gives SCARA_E_CAPACITY. *header is written only on success. */
void scara_vtab_header_encode(const scara_vtab_header_t *header,
                              uint8_t out[SCARA_VTAB_HEADER_SIZE]);
scara_status_t scara_vtab_header_decode(const uint8_t in[SCARA_VTAB_HEADER_SIZE],
                                        scara_vtab_header_t *header);

/* Validate a whole table in memory: header, exact length (SCARA_E_TRUNCATED if shorter,
 * SCARA_E_FORMAT if longer), file CRC and every joint CRC (SCARA_E_CRC), and |sample| <=
 * max_abs (SCARA_E_FORMAT; so -32768 never passes). The order and the reasons are in
 * README.md. On success *header is filled, on failure it is untouched. Cost: one pass over
 * len bytes. */
scara_status_t scara_vtab_check(const uint8_t *buf, size_t len, scara_vtab_header_t *header);

/* Sample k of joint j of a checked table (little-endian int16). 0 for NULL arguments and for
 * joint or k outside the table (0 V is also what the drive plays after the last sample). */
int16_t scara_vtab_sample(const uint8_t *buf, const scara_vtab_header_t *header, unsigned joint,
                          uint32_t k);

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
scara_status_t scara_vtab_write(scara_vtab_header_t *header, const int16_t *const samples[],
                                uint8_t *out, size_t cap, size_t *len);

#endif /* SCARA_VTAB_H */
