/* fuzz_vtab.c: libFuzzer harness for the voltage table reader (lib/vtab/README.md).
 *
 *   clang -std=c11 -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined \
 *       -I lib/core -I lib/vtab tests/fuzz/fuzz_vtab.c lib/vtab/scara_vtab.c \
 *       lib/vtab/scara_crc32c.c lib/core/scara_status.c -lm -o build/fuzz/fuzz_vtab
 *   mkdir -p build/fuzz/corpus
 *   build/fuzz/fuzz_vtab -max_total_time=60 build/fuzz/corpus tests/fuzz/seeds
 *
 * Versions 1 and 2 (lib/vtab/README.md "Version 2"). Random bytes almost never pass the CRCs,
 * so each input is checked three times: as it is; with its CRCs repaired (joint CRCs, the
 * version-2 header CRC, the file CRC; and, when the input's last bit is set, its max_abs and
 * version-2 u_sat_uv fields too), which lets mutations of the header and records reach every
 * later rule; and once more after one record byte of the repaired input is changed and only
 * the header and file CRCs are repaired again ("file CRC right, joint CRC wrong", which the
 * first two never produce). Properties, each a trap:
 *   - no read outside the input, no undefined behaviour (the sanitizers);
 *   - a rejected table leaves *header untouched; with repaired CRCs, never SCARA_E_CRC;
 *   - with a well-formed header of the right length and one joint block changed under right
 *     header and file CRCs: exactly SCARA_E_CRC;
 *   - check and header_decode_len agree on the header;
 *   - an accepted table: every sample (and version-2 step) reads back, |sample| <= max_abs,
 *     0 outside the table, every accumulated position within int32, and writing it again
 *     gives exactly its bytes (one encoding per table);
 *   - the blob of each joint is the header and that joint's block;
 *   - quantize of the input's bytes as doubles: every accepted step within half an LSB.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "scara_crc32c.h"
#include "scara_vtab.h"

#define REQUIRE(cond)                                                                                        \
    do                                                                                                       \
    {                                                                                                        \
        if (!(cond))                                                                                         \
        {                                                                                                    \
            __builtin_trap();                                                                                \
        }                                                                                                    \
    } while (0)

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static uint32_t le32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

static void put32(uint8_t *p, uint32_t v)
{
    for (unsigned i = 0; i < 4u; i++)
    {
        p[i] = (uint8_t)((v >> (8u * i)) & 0xFFu);
    }
}

static uint16_t le16(const uint8_t *p)
{
    return (uint16_t)(p[0] | (p[1] << 8));
}

/* Header size, record size and slot layout the input claims (0 when it is neither version). */
typedef struct
{
    size_t hs, rec;
    unsigned off_lsb, off_crc, off_max, stride; /* per-joint field offsets, slot stride */
} layout_t;

static layout_t layout_of(const uint8_t *b, size_t size)
{
    layout_t l = {0, 0, 0, 0, 0, 0};
    if (size >= 6u && le16(b + 4) == 1u)
    {
        l = (layout_t){64u, 2u, 20u, 32u, 44u, 0u};
    }
    else if (size >= 6u && le16(b + 4) == 2u)
    {
        l = (layout_t){192u, 4u, 32u, 36u, 40u, 48u};
    }
    return l;
}

static unsigned off_field(const layout_t *l, unsigned base, unsigned width, unsigned j)
{
    return l->stride != 0u ? base + l->stride * j : base + width * j;
}

/* Make the header CRC (version 2) and the file CRC right for whatever the bytes say. */
static void reseal_outer(uint8_t *b, size_t size)
{
    layout_t l = layout_of(b, size);
    if (l.hs == 192u && size >= 192u)
    {
        put32(b + 188, scara_crc32c(0u, b, 188u));
    }
    if (size >= 4u)
    {
        put32(b + size - 4u, scara_crc32c(0u, b, size - 4u));
    }
}

/* Does the input have the length its header says? Then its joint blocks are where l says. */
static int blocks_fit(const uint8_t *b, size_t size, const layout_t *l, uint64_t *n)
{
    if (l->hs == 0u || size < l->hs + 4u || b[8] < 1u || b[8] > 3u)
    {
        return 0;
    }
    *n = le32(b + 12);
    return l->hs + l->rec * b[8] * *n + 4u == size;
}

/* Make the CRCs (and optionally max_abs, u_sat_uv) right for whatever the header says. */
static void repair(uint8_t *b, size_t size, int fix_max_abs)
{
    layout_t l = layout_of(b, size);
    uint64_t n = 0;
    if (blocks_fit(b, size, &l, &n))
    {
        const uint32_t nj = b[8];
        for (uint32_t j = 0; j < nj; j++)
        {
            uint8_t *block = b + l.hs + l.rec * j * n;
            if (fix_max_abs)
            {
                int32_t max = 0;
                for (uint64_t k = 0; k < n; k++)
                {
                    int32_t s = (int16_t)le16(block + l.rec * k);
                    int32_t a = s < 0 ? -s : s;
                    max = a > max ? a : max;
                }
                max = max > 32767 ? 32767 : max;
                unsigned om = off_field(&l, l.off_max, 2u, j);
                b[om] = (uint8_t)(max & 0xFF);
                b[om + 1u] = (uint8_t)(max >> 8);
                if (l.stride != 0u)
                {
                    /* u_sat_uv >= max_abs * lsb_uv and >= |u_hold| * lsb_uv, when it fits */
                    uint8_t *slot = b + 32u + 48u * j;
                    int32_t hold = (int16_t)le16(slot + 10);
                    const int32_t hold_abs = hold < 0 ? -hold : hold;
                    uint64_t need = (uint64_t)(max > hold_abs ? max : hold_abs) * le32(slot);
                    if (need > le32(slot + 12) && need <= 0xFFFFFFFFu)
                    {
                        put32(slot + 12, (uint32_t)need);
                    }
                }
            }
            put32(b + off_field(&l, l.off_crc, 4u, j), scara_crc32c(0u, block, (size_t)(l.rec * n)));
        }
    }
    reseal_outer(b, size);
}

static int same_header(const scara_vtab_header_t *a, const scara_vtab_header_t *b)
{
    int same = a->version == b->version && a->n_joints == b->n_joints && a->n_samples == b->n_samples &&
               a->period_ns == b->period_ns && a->header_crc == b->header_crc;
    for (unsigned j = 0; j < SCARA_VTAB_MAX_JOINTS; j++)
    {
        same = same && a->lsb_uv[j] == b->lsb_uv[j] && a->joint_crc[j] == b->joint_crc[j] &&
               a->max_abs[j] == b->max_abs[j] && memcmp(&a->loop[j], &b->loop[j], sizeof a->loop[j]) == 0;
    }
    return same;
}

static scara_status_t check_one(const uint8_t *b, size_t size)
{
    scara_vtab_header_t h;
    memset(&h, 0x5A, sizeof h);
    scara_vtab_header_t untouched = h;
    scara_status_t status = scara_vtab_check(b, size, &h);
    if (status != SCARA_OK)
    {
        REQUIRE(memcmp(&h, &untouched, sizeof h) == 0);
        return status;
    }
    const int v2 = h.version == SCARA_VTAB_VERSION_2;
    REQUIRE(h.version == SCARA_VTAB_VERSION || v2);
    scara_vtab_header_t d;
    memset(&d, 0, sizeof d);
    REQUIRE(scara_vtab_header_decode_len(b, size, &d) == SCARA_OK && same_header(&h, &d));
    REQUIRE(scara_vtab_file_size(&h) == size);

    int16_t *samples[SCARA_VTAB_MAX_JOINTS] = {NULL, NULL, NULL};
    int32_t *q[SCARA_VTAB_MAX_JOINTS] = {NULL, NULL, NULL};
    for (unsigned j = 0; j < h.n_joints; j++)
    {
        samples[j] = malloc(sizeof(int16_t) * h.n_samples);
        q[j] = malloc(sizeof(int32_t) * h.n_samples);
        REQUIRE(samples[j] != NULL && q[j] != NULL);
        int64_t acc = h.loop[j].q0;
        for (uint32_t k = 0; k < h.n_samples; k++)
        {
            int16_t s = scara_vtab_sample(b, &h, j, k);
            REQUIRE(s != INT16_MIN && (s < 0 ? -s : s) <= h.max_abs[j]);
            samples[j][k] = s;
            int16_t dq = scara_vtab_dq(b, &h, j, k);
            REQUIRE(v2 || dq == 0);
            acc += dq;
            REQUIRE(acc >= -2147483647 && acc <= 2147483647);
            q[j][k] = (int32_t)acc;
        }
        REQUIRE(scara_vtab_sample(b, &h, j, h.n_samples) == 0);
        REQUIRE(scara_vtab_dq(b, &h, j, h.n_samples) == 0);
    }
    REQUIRE(scara_vtab_sample(b, &h, h.n_joints, 0) == 0);

    /* Re-encode. max_abs in the file may be larger than the exact maximum (check allows it;
     * write always writes the exact one), so compare the rest, then max_abs as a bound. */
    uint8_t *again = malloc(size);
    REQUIRE(again != NULL);
    scara_vtab_header_t w = h;
    size_t len = 0;
    const int16_t *const rows[] = {samples[0], samples[1], samples[2]};
    const int32_t *const qrows[] = {q[0], q[1], q[2]};
    REQUIRE((v2 ? scara_vtab_write_v2(&w, rows, qrows, again, size, &len)
                : scara_vtab_write(&w, rows, again, size, &len)) == SCARA_OK &&
            len == size);
    for (unsigned j = 0; j < h.n_joints; j++)
    {
        REQUIRE(w.max_abs[j] <= h.max_abs[j] && w.joint_crc[j] == h.joint_crc[j]);
    }
    if (same_header(&w, &h))
    {
        REQUIRE(memcmp(again, b, size) == 0);
    }
    else if (!v2)
    {
        REQUIRE(memcmp(again, b, 44) == 0);                   /* up to max_abs */
        REQUIRE(memcmp(again + 50, b + 50, size - 54u) == 0); /* reserved and samples */
    }
    else
    {
        /* only max_abs (slot offset 8) and so the header CRC and file CRC may differ */
        for (size_t i = 0; i < 188u; i++)
        {
            const int in_max_abs = i >= 32u && i < 176u && (i - 32u) % 48u >= 8u && (i - 32u) % 48u < 10u;
            REQUIRE(in_max_abs || again[i] == b[i]);
        }
        REQUIRE(memcmp(again + 192, b + 192, size - 196u) == 0);
    }
    free(again);

    /* each joint's blob: the header and that joint's block */
    const size_t blob_size = scara_vtab_blob_size(&h);
    uint8_t *blob = malloc(blob_size);
    REQUIRE(blob != NULL);
    for (unsigned j = 0; j < h.n_joints; j++)
    {
        REQUIRE(scara_vtab_blob(b, size, j, blob, blob_size, &len, NULL) == SCARA_OK && len == blob_size);
        const size_t hs = scara_vtab_header_size_of(h.version);
        REQUIRE(memcmp(blob, b, hs) == 0);
        REQUIRE(memcmp(blob + hs, b + scara_vtab_joint_offset(&h, j), blob_size - hs) == 0);
        REQUIRE(scara_crc32c(0u, blob + hs, blob_size - hs) == h.joint_crc[j]);
    }
    REQUIRE(scara_vtab_blob(b, size, h.n_joints, blob, blob_size, &len, NULL) == SCARA_E_ARG);
    free(blob);
    for (unsigned j = 0; j < SCARA_VTAB_MAX_JOINTS; j++)
    {
        free(samples[j]);
        free(q[j]);
    }
    return SCARA_OK;
}

/* "File CRC right, joint CRC wrong": change one byte of a joint block of the repaired input
 * (chosen by its first bytes), repair only the header and file CRCs. */
static void check_joint_crc_gap(uint8_t *b, size_t size, uint32_t pick)
{
    layout_t l = layout_of(b, size);
    uint64_t n = 0;
    scara_vtab_header_t h;
    if (!blocks_fit(b, size, &l, &n) || scara_vtab_header_decode_len(b, size, &h) != SCARA_OK ||
        scara_vtab_file_size(&h) != size)
    {
        return;
    }
    const size_t body = size - l.hs - 4u;
    b[l.hs + pick % body] ^= (uint8_t)(1u + (pick >> 24) % 255u);
    reseal_outer(b, size);
    REQUIRE(scara_vtab_header_decode_len(b, size, &h) == SCARA_OK); /* records: not covered */
    REQUIRE(scara_vtab_check(b, size, &h) == SCARA_E_CRC);
}

static void fuzz_quantize(const uint8_t *data, size_t size)
{
    enum
    {
        MAX_VALUES = 256
    };
    if (size < 4u)
    {
        return;
    }
    uint32_t lsb_uv = le32(data);
    size_t n = (size - 4u) / sizeof(double);
    n = n > MAX_VALUES ? MAX_VALUES : n;
    double volts[MAX_VALUES];
    int16_t out[MAX_VALUES];
    memcpy(volts, data + 4, n * sizeof(double));
    double max_err = -1.0;
    scara_status_t status = scara_vtab_quantize(volts, (uint32_t)n, lsb_uv, out, &max_err);
    if (lsb_uv == 0u)
    {
        REQUIRE(status == SCARA_E_ARG);
        return;
    }
    if (status != SCARA_OK)
    {
        REQUIRE(status == SCARA_E_NONFINITE || status == SCARA_E_RANGE);
        REQUIRE(max_err == -1.0);
        return;
    }
    REQUIRE(max_err >= 0.0 && max_err <= 0.5 * (double)lsb_uv * 1e-6 * (1.0 + 1e-12));
    for (size_t k = 0; k < n; k++)
    {
        double x = volts[k] * 1.0e6 / (double)lsb_uv;
        REQUIRE(out[k] >= -32767 && fabs((double)out[k] - x) <= 0.5);
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    (void)check_one(data, size);

    uint8_t *copy = malloc(size == 0 ? 1u : size);
    REQUIRE(copy != NULL);
    if (size > 0)
    {
        memcpy(copy, data, size);
    }
    repair(copy, size, size > 0 && (data[size - 1u] & 1u));
    scara_status_t status = check_one(copy, size);
    /* both CRCs can be right unless a version-2 file CRC overlaps the header CRC */
    if (size >= 4u && !(layout_of(copy, size).hs == 192u && size < 196u))
    {
        REQUIRE(status != SCARA_E_CRC);
    }
    check_joint_crc_gap(copy, size, size >= 4u ? le32(data) : 0u);
    free(copy);

    fuzz_quantize(data, size);
    return 0;
}
