/* fuzz_vtab.c: libFuzzer harness for the voltage table reader (lib/vtab/README.md).
 *
 *   clang -std=c11 -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined \
 *       -I lib/core -I lib/vtab tests/fuzz/fuzz_vtab.c lib/vtab/scara_vtab.c \
 *       lib/vtab/scara_crc32c.c lib/core/scara_status.c -lm -o build/fuzz/fuzz_vtab
 *   mkdir -p build/fuzz/corpus
 *   build/fuzz/fuzz_vtab -max_total_time=60 build/fuzz/corpus tests/fuzz/seeds
 *
 * Random bytes almost never pass the CRCs, so each input is checked twice: as it is, and with
 * its CRCs repaired (and, when the input's last bit is set, its max_abs fields too), which
 * lets mutations of the header and samples reach every later rule. Properties, each a trap:
 *   - no read outside the input, no undefined behaviour (the sanitizers);
 *   - a rejected table leaves *header untouched; with repaired CRCs, never SCARA_E_CRC;
 *   - check and header_decode agree on the header;
 *   - an accepted table: every sample reads back, |sample| <= max_abs, 0 outside the table,
 *     and writing its samples again gives exactly its bytes (one encoding per table);
 *   - quantize of the input's bytes as doubles: every accepted step within half an LSB.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "scara_crc32c.h"
#include "scara_vtab.h"

#define REQUIRE(cond)                                                                          \
    do                                                                                         \
    {                                                                                          \
        if (!(cond))                                                                           \
        {                                                                                      \
            __builtin_trap();                                                                  \
        }                                                                                      \
    } while (0)

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static uint32_t le32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
           ((uint32_t)p[3] << 24);
}

static void put32(uint8_t *p, uint32_t v)
{
    for (unsigned i = 0; i < 4u; i++)
    {
        p[i] = (uint8_t)((v >> (8u * i)) & 0xFFu);
    }
}

/* Make the CRCs (and optionally max_abs) right for whatever the header says. */
static void repair(uint8_t *b, size_t size, int fix_max_abs)
{
    if (size >= 68u && b[8] >= 1u && b[8] <= 3u)
    {
        uint32_t nj = b[8];
        uint64_t n = le32(b + 12);
        if (64u + 2u * nj * n + 4u == size)
        {
            for (uint32_t j = 0; j < nj; j++)
            {
                uint8_t *block = b + 64u + 2u * j * n;
                if (fix_max_abs)
                {
                    int32_t max = 0;
                    for (uint64_t k = 0; k < n; k++)
                    {
                        int32_t s = (int16_t)(uint16_t)(block[2u * k] | (block[2u * k + 1u] << 8));
                        int32_t a = s < 0 ? -s : s;
                        max = a > max ? a : max;
                    }
                    max = max > 32767 ? 32767 : max;
                    b[44u + 2u * j] = (uint8_t)(max & 0xFF);
                    b[45u + 2u * j] = (uint8_t)(max >> 8);
                }
                put32(b + 32u + 4u * j, scara_crc32c(0u, block, (size_t)(2u * n)));
            }
        }
    }
    if (size >= 4u)
    {
        put32(b + size - 4u, scara_crc32c(0u, b, size - 4u));
    }
}

static int same_header(const scara_vtab_header_t *a, const scara_vtab_header_t *b)
{
    int same = a->version == b->version && a->n_joints == b->n_joints &&
               a->n_samples == b->n_samples && a->period_ns == b->period_ns;
    for (unsigned j = 0; j < SCARA_VTAB_MAX_JOINTS; j++)
    {
        same = same && a->lsb_uv[j] == b->lsb_uv[j] && a->joint_crc[j] == b->joint_crc[j] &&
               a->max_abs[j] == b->max_abs[j];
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
    scara_vtab_header_t d;
    REQUIRE(scara_vtab_header_decode(b, &d) == SCARA_OK && same_header(&h, &d));
    REQUIRE(scara_vtab_file_size(&h) == size);

    int16_t *samples[SCARA_VTAB_MAX_JOINTS] = {NULL, NULL, NULL};
    for (unsigned j = 0; j < h.n_joints; j++)
    {
        samples[j] = malloc(sizeof(int16_t) * h.n_samples);
        REQUIRE(samples[j] != NULL);
        for (uint32_t k = 0; k < h.n_samples; k++)
        {
            int16_t s = scara_vtab_sample(b, &h, j, k);
            REQUIRE(s != INT16_MIN && (s < 0 ? -s : s) <= h.max_abs[j]);
            samples[j][k] = s;
        }
        REQUIRE(scara_vtab_sample(b, &h, j, h.n_samples) == 0);
    }
    REQUIRE(scara_vtab_sample(b, &h, h.n_joints, 0) == 0);

    /* Re-encode. max_abs in the file may be larger than the exact maximum (check allows it;
     * write always writes the exact one), so compare the rest, then max_abs as a bound. */
    uint8_t *again = malloc(size);
    REQUIRE(again != NULL);
    scara_vtab_header_t w = h;
    size_t len = 0;
    const int16_t *const rows[] = {samples[0], samples[1], samples[2]};
    REQUIRE(scara_vtab_write(&w, rows, again, size, &len) == SCARA_OK && len == size);
    for (unsigned j = 0; j < h.n_joints; j++)
    {
        REQUIRE(w.max_abs[j] <= h.max_abs[j] && w.joint_crc[j] == h.joint_crc[j]);
    }
    if (same_header(&w, &h))
    {
        REQUIRE(memcmp(again, b, size) == 0);
    }
    else
    {
        REQUIRE(memcmp(again, b, 44) == 0);                   /* up to max_abs */
        REQUIRE(memcmp(again + 50, b + 50, size - 54u) == 0); /* reserved and samples */
    }
    free(again);
    for (unsigned j = 0; j < SCARA_VTAB_MAX_JOINTS; j++)
    {
        free(samples[j]);
    }
    return SCARA_OK;
}

static void fuzz_quantize(const uint8_t *data, size_t size)
{
    enum { MAX_VALUES = 256 };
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
    if (size >= 4u)
    {
        REQUIRE(status != SCARA_E_CRC);
    }
    free(copy);

    fuzz_quantize(data, size);
    return 0;
}
