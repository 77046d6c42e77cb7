#include "scara_vtab.h"

#include <math.h>

#include "scara_config.h"
#include "scara_crc32c.h"

/* Byte offsets of the version-1 header (README.md, "Header"). */
#define OFF_MAGIC 0u
#define OFF_VERSION 4u
#define OFF_HEADER_SIZE 6u
#define OFF_N_JOINTS 8u
#define OFF_SAMPLE_FORMAT 9u
#define OFF_FLAGS 10u
#define OFF_N_SAMPLES 12u
#define OFF_PERIOD_NS 16u
#define OFF_LSB_UV 20u    /* u32[3] */
#define OFF_JOINT_CRC 32u /* u32[3] */
#define OFF_MAX_ABS 44u   /* i16[3] */
#define OFF_RESERVED 50u  /* 14 zero bytes up to the end of the header */

/* A table has a column for every joint a model can have, and the version-1 header has a slot
 * for each of them in every per-joint field. */
_Static_assert(SCARA_VTAB_MAX_JOINTS == SCARA_MAX_JOINTS,
               "SCARA_VTAB_MAX_JOINTS must equal the model's SCARA_MAX_JOINTS");
_Static_assert(OFF_JOINT_CRC - OFF_LSB_UV == 4u * SCARA_VTAB_MAX_JOINTS &&
                   OFF_MAX_ABS - OFF_JOINT_CRC == 4u * SCARA_VTAB_MAX_JOINTS &&
                   OFF_RESERVED - OFF_MAX_ABS == 2u * SCARA_VTAB_MAX_JOINTS,
               "the header's per-joint fields hold SCARA_VTAB_MAX_JOINTS entries");

#define SAMPLE_FORMAT_INT16 1u
/* Samples are symmetric: -32768 is not a valid sample, so that every |sample| fits max_abs. */
#define SAMPLE_MAX 32767
/* check() reads the samples in chunks of this many bytes (even: no sample is split). */
#define CHECK_CHUNK 64u

#if SCARA_VTAB_MAX_SAMPLES < 1 || SCARA_VTAB_MAX_SAMPLES > 715827870
#error "SCARA_VTAB_MAX_SAMPLES must be in 1..715827870 (the file size must fit 32 bits)"
#endif

static const uint8_t magic[4] = {SCARA_VTAB_MAGIC_0, SCARA_VTAB_MAGIC_1, SCARA_VTAB_MAGIC_2,
                                 SCARA_VTAB_MAGIC_3};

/* ---- little-endian fields, byte by byte (no alignment assumed) ---------------------------- */

static uint16_t get_u16(const uint8_t *p)
{
    return (uint16_t)((unsigned)p[0] | ((unsigned)p[1] << 8));
}

static uint32_t get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
           ((uint32_t)p[3] << 24);
}

static int16_t get_i16(const uint8_t *p)
{
    int32_t u = get_u16(p);
    return (int16_t)(u >= 0x8000 ? u - 0x10000 : u); /* no implementation-defined cast */
}

static void put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)(v >> 8);
}

static void put_u32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)((v >> 8) & 0xFFu);
    p[2] = (uint8_t)((v >> 16) & 0xFFu);
    p[3] = (uint8_t)(v >> 24);
}

static void put_i16(uint8_t *p, int16_t v)
{
    put_u16(p, (uint16_t)v); /* conversion to unsigned is defined: v mod 2^16 */
}

static int joints_ok(uint32_t n_joints)
{
    return n_joints >= 1u && n_joints <= SCARA_VTAB_MAX_JOINTS;
}

static int samples_ok(uint32_t n_samples)
{
    return n_samples >= 1u && n_samples <= SCARA_VTAB_MAX_SAMPLES;
}

/* ---- header ------------------------------------------------------------------------------ */

size_t scara_vtab_file_size(const scara_vtab_header_t *header)
{
    if (header == NULL || !joints_ok(header->n_joints) || !samples_ok(header->n_samples))
    {
        return 0;
    }
    return (size_t)SCARA_VTAB_HEADER_SIZE + 2u * (size_t)header->n_joints * header->n_samples +
           SCARA_VTAB_CRC_SIZE;
}

void scara_vtab_header_encode(const scara_vtab_header_t *header,
                              uint8_t out[SCARA_VTAB_HEADER_SIZE])
{
    if (header == NULL || out == NULL)
    {
        return;
    }
    for (unsigned i = 0; i < 4u; i++)
    {
        out[OFF_MAGIC + i] = magic[i];
    }
    put_u16(out + OFF_VERSION, header->version);
    put_u16(out + OFF_HEADER_SIZE, (uint16_t)SCARA_VTAB_HEADER_SIZE);
    out[OFF_N_JOINTS] = header->n_joints;
    out[OFF_SAMPLE_FORMAT] = (uint8_t)SAMPLE_FORMAT_INT16;
    put_u16(out + OFF_FLAGS, 0u);
    put_u32(out + OFF_N_SAMPLES, header->n_samples);
    put_u32(out + OFF_PERIOD_NS, header->period_ns);
    for (unsigned j = 0; j < SCARA_VTAB_MAX_JOINTS; j++)
    {
        put_u32(out + OFF_LSB_UV + 4u * j, header->lsb_uv[j]);
        put_u32(out + OFF_JOINT_CRC + 4u * j, header->joint_crc[j]);
        put_i16(out + OFF_MAX_ABS + 2u * j, header->max_abs[j]);
    }
    for (unsigned i = OFF_RESERVED; i < SCARA_VTAB_HEADER_SIZE; i++)
    {
        out[i] = 0u;
    }
}

scara_status_t scara_vtab_header_decode(const uint8_t in[SCARA_VTAB_HEADER_SIZE],
                                        scara_vtab_header_t *header)
{
    if (in == NULL || header == NULL)
    {
        return SCARA_E_ARG;
    }
    for (unsigned i = 0; i < 4u; i++)
    {
        if (in[OFF_MAGIC + i] != magic[i])
        {
            return SCARA_E_FORMAT;
        }
    }
    /* The version comes before every other field: a later version may lay them out anew. */
    scara_vtab_header_t h;
    h.version = get_u16(in + OFF_VERSION);
    if (h.version != SCARA_VTAB_VERSION)
    {
        return SCARA_E_VERSION;
    }
    if (get_u16(in + OFF_HEADER_SIZE) != SCARA_VTAB_HEADER_SIZE ||
        in[OFF_SAMPLE_FORMAT] != SAMPLE_FORMAT_INT16 || get_u16(in + OFF_FLAGS) != 0u)
    {
        return SCARA_E_FORMAT;
    }
    h.n_joints = in[OFF_N_JOINTS];
    h.n_samples = get_u32(in + OFF_N_SAMPLES);
    h.period_ns = get_u32(in + OFF_PERIOD_NS);
    if (!joints_ok(h.n_joints) || h.n_samples == 0u || h.period_ns == 0u)
    {
        return SCARA_E_FORMAT;
    }
    for (unsigned j = 0; j < SCARA_VTAB_MAX_JOINTS; j++)
    {
        h.lsb_uv[j] = get_u32(in + OFF_LSB_UV + 4u * j);
        h.joint_crc[j] = get_u32(in + OFF_JOINT_CRC + 4u * j);
        h.max_abs[j] = get_i16(in + OFF_MAX_ABS + 2u * j);
        int used = j < h.n_joints;
        if (used ? (h.lsb_uv[j] == 0u || h.max_abs[j] < 0)
                 : (h.lsb_uv[j] != 0u || h.joint_crc[j] != 0u || h.max_abs[j] != 0))
        {
            return SCARA_E_FORMAT;
        }
    }
    for (unsigned i = OFF_RESERVED; i < SCARA_VTAB_HEADER_SIZE; i++)
    {
        if (in[i] != 0u)
        {
            return SCARA_E_FORMAT;
        }
    }
    /* Well formed, but longer than this build accepts (the maximum is a build option). */
    if (!samples_ok(h.n_samples))
    {
        return SCARA_E_CAPACITY;
    }
    *header = h;
    return SCARA_OK;
}

/* ---- whole table ------------------------------------------------------------------------- */

scara_status_t scara_vtab_check(const uint8_t *buf, size_t len, scara_vtab_header_t *header)
{
    if (buf == NULL || header == NULL)
    {
        return SCARA_E_ARG;
    }
    /* A short file that does not even start like a table is not a table: say so, rather than
     * "truncated". */
    for (size_t i = 0; i < 4u && i < len; i++)
    {
        if (buf[OFF_MAGIC + i] != magic[i])
        {
            return SCARA_E_FORMAT;
        }
    }
    if (len < SCARA_VTAB_HEADER_SIZE)
    {
        return SCARA_E_TRUNCATED;
    }
    scara_vtab_header_t h;
    scara_status_t status = scara_vtab_header_decode(buf, &h);
    if (status != SCARA_OK)
    {
        return status;
    }
    size_t size = scara_vtab_file_size(&h);
    if (len < size)
    {
        return SCARA_E_TRUNCATED;
    }
    if (len > size)
    {
        return SCARA_E_FORMAT;
    }

    /* One pass: each chunk of a joint's samples feeds the file CRC, the joint CRC and the
     * |sample| maximum while it is in cache. */
    uint32_t file_crc = scara_crc32c(0u, buf, SCARA_VTAB_HEADER_SIZE);
    uint32_t joint_crc[SCARA_VTAB_MAX_JOINTS] = {0u, 0u, 0u};
    int32_t joint_max[SCARA_VTAB_MAX_JOINTS] = {0, 0, 0};
    const size_t joint_bytes = 2u * (size_t)h.n_samples;
    for (unsigned j = 0; j < h.n_joints; j++)
    {
        const uint8_t *p = buf + SCARA_VTAB_HEADER_SIZE + j * joint_bytes;
        for (size_t off = 0; off < joint_bytes; off += CHECK_CHUNK)
        {
            size_t n = joint_bytes - off < CHECK_CHUNK ? joint_bytes - off : CHECK_CHUNK;
            joint_crc[j] = scara_crc32c(joint_crc[j], p + off, n);
            file_crc = scara_crc32c(file_crc, p + off, n);
            for (size_t i = 0; i < n; i += 2u)
            {
                int32_t s = get_i16(p + off + i);
                int32_t a = s < 0 ? -s : s;
                joint_max[j] = a > joint_max[j] ? a : joint_max[j];
            }
        }
    }
    if (file_crc != get_u32(buf + size - SCARA_VTAB_CRC_SIZE))
    {
        return SCARA_E_CRC;
    }
    for (unsigned j = 0; j < h.n_joints; j++)
    {
        if (joint_crc[j] != h.joint_crc[j])
        {
            return SCARA_E_CRC;
        }
    }
    /* Both CRCs agree, so the writer itself broke the max_abs promise (or wrote -32768). */
    for (unsigned j = 0; j < h.n_joints; j++)
    {
        if (joint_max[j] > h.max_abs[j])
        {
            return SCARA_E_FORMAT;
        }
    }
    *header = h;
    return SCARA_OK;
}

int16_t scara_vtab_sample(const uint8_t *buf, const scara_vtab_header_t *header, unsigned joint,
                          uint32_t k)
{
    /* 0 V is the safe answer for anything outside the table, and matches playback: after the
     * last sample the drive outputs 0 V. The range checks also keep the offset from
     * overflowing for a header that was never checked. */
    if (buf == NULL || header == NULL || !joints_ok(header->n_joints) ||
        !samples_ok(header->n_samples) || joint >= header->n_joints || k >= header->n_samples)
    {
        return 0;
    }
    size_t index = (size_t)joint * header->n_samples + k;
    return get_i16(buf + SCARA_VTAB_HEADER_SIZE + 2u * index);
}

/* ---- writer ------------------------------------------------------------------------------ */

/* The quantisation of README.md "Quantisation": x = (v * 1e6) / lsb_uv in IEEE double, rounded
 * to nearest with ties away from zero. Returns the status for v, and the step in *q. */
static scara_status_t quantize_one(double v, double lsb, double *x, double *q)
{
    *x = 0.0;
    *q = 0.0;
    if (!isfinite(v))
    {
        return SCARA_E_NONFINITE;
    }
    *x = v * 1.0e6 / lsb;
    *q = round(*x); /* infinite when v * 1e6 overflowed; then out of range below */
    if (!(*q >= -(double)SAMPLE_MAX && *q <= (double)SAMPLE_MAX))
    {
        return SCARA_E_RANGE;
    }
    return SCARA_OK;
}

scara_status_t scara_vtab_quantize(const double *volts, uint32_t n, uint32_t lsb_uv, int16_t *out,
                                   double *max_err_v)
{
    if (volts == NULL || out == NULL || lsb_uv == 0u)
    {
        return SCARA_E_ARG;
    }
    const double lsb = (double)lsb_uv;
    double x = 0.0;
    double q = 0.0;
    /* Validate everything first, so that a failure leaves out[] untouched. */
    for (uint32_t k = 0; k < n; k++)
    {
        scara_status_t status = quantize_one(volts[k], lsb, &x, &q);
        if (status != SCARA_OK)
        {
            return status;
        }
    }
    double worst = 0.0;
    for (uint32_t k = 0; k < n; k++)
    {
        (void)quantize_one(volts[k], lsb, &x, &q);
        out[k] = (int16_t)q;
        double err = fabs(q - x);
        worst = err > worst ? err : worst;
    }
    if (max_err_v != NULL)
    {
        *max_err_v = worst * lsb * 1.0e-6;
    }
    return SCARA_OK;
}

scara_status_t scara_vtab_write(scara_vtab_header_t *header, const int16_t *const samples[],
                                uint8_t *out, size_t cap, size_t *len)
{
    if (len != NULL)
    {
        *len = 0;
    }
    if (header == NULL || samples == NULL || out == NULL || len == NULL ||
        !joints_ok(header->n_joints) || header->n_samples == 0u || header->period_ns == 0u)
    {
        return SCARA_E_ARG;
    }
    for (unsigned j = 0; j < SCARA_VTAB_MAX_JOINTS; j++)
    {
        int used = j < header->n_joints;
        if (used ? (header->lsb_uv[j] == 0u || samples[j] == NULL) : header->lsb_uv[j] != 0u)
        {
            return SCARA_E_ARG;
        }
    }
    if (!samples_ok(header->n_samples))
    {
        return SCARA_E_CAPACITY;
    }
    const size_t size = scara_vtab_file_size(header);
    if (cap < size)
    {
        return SCARA_E_CAPACITY;
    }

    /* Pass 1: the range and max_abs of every joint, before anything is written. */
    scara_vtab_header_t h = *header;
    h.version = (uint16_t)SCARA_VTAB_VERSION;
    for (unsigned j = 0; j < SCARA_VTAB_MAX_JOINTS; j++)
    {
        h.joint_crc[j] = 0u;
        h.max_abs[j] = 0;
    }
    for (unsigned j = 0; j < h.n_joints; j++)
    {
        int32_t max = 0;
        for (uint32_t k = 0; k < h.n_samples; k++)
        {
            int32_t s = samples[j][k];
            if (s < -SAMPLE_MAX)
            {
                return SCARA_E_RANGE; /* -32768: its magnitude would not fit max_abs */
            }
            int32_t a = s < 0 ? -s : s;
            max = a > max ? a : max;
        }
        h.max_abs[j] = (int16_t)max;
    }

    /* Pass 2: samples, their CRCs, the header, the file CRC. */
    const size_t joint_bytes = 2u * (size_t)h.n_samples;
    for (unsigned j = 0; j < h.n_joints; j++)
    {
        uint8_t *p = out + SCARA_VTAB_HEADER_SIZE + j * joint_bytes;
        for (uint32_t k = 0; k < h.n_samples; k++)
        {
            put_i16(p + 2u * (size_t)k, samples[j][k]);
        }
        h.joint_crc[j] = scara_crc32c(0u, p, joint_bytes);
    }
    scara_vtab_header_encode(&h, out);
    put_u32(out + size - SCARA_VTAB_CRC_SIZE,
            scara_crc32c(0u, out, size - SCARA_VTAB_CRC_SIZE));
    *header = h;
    *len = size;
    return SCARA_OK;
}
