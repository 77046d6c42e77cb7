#include "scara_vtab.h"

#include <math.h>
#include <string.h>

#include "scara_config.h"
#include "scara_crc32c.h"

/* Byte offsets of the version-1 header (README.md, "Header"). Version 2 keeps 0 .. 19. */
#define OFF_MAGIC         0u
#define OFF_VERSION       4u
#define OFF_HEADER_SIZE   6u
#define OFF_N_JOINTS      8u
#define OFF_SAMPLE_FORMAT 9u
#define OFF_FLAGS         10u
#define OFF_N_SAMPLES     12u
#define OFF_PERIOD_NS     16u
#define OFF_LSB_UV        20u /* u32[3] */
#define OFF_JOINT_CRC     32u /* u32[3] */
#define OFF_MAX_ABS       44u /* i16[3] */
#define OFF_RESERVED      50u /* 14 zero bytes up to the end of the header */

/* A table has a column for every joint a model can have, and the version-1 header has a slot
 * for each of them in every per-joint field. */
_Static_assert(SCARA_VTAB_MAX_JOINTS == SCARA_MAX_JOINTS,
               "SCARA_VTAB_MAX_JOINTS must equal the model's SCARA_MAX_JOINTS");
_Static_assert(OFF_JOINT_CRC - OFF_LSB_UV == 4u * SCARA_VTAB_MAX_JOINTS &&
                   OFF_MAX_ABS - OFF_JOINT_CRC == 4u * SCARA_VTAB_MAX_JOINTS &&
                   OFF_RESERVED - OFF_MAX_ABS == 2u * SCARA_VTAB_MAX_JOINTS,
               "the header's per-joint fields hold SCARA_VTAB_MAX_JOINTS entries");

/* Version 2 (README.md, "Version 2"): reserved 20 .. 31, a 48-byte slot per joint from 32,
 * reserved 176 .. 187, the header CRC at 188. */
#define V2_OFF_RESERVED_A 20u
#define V2_OFF_SLOTS      32u
#define V2_SLOT_SIZE      48u
#define V2_OFF_RESERVED_B 176u
#define V2_OFF_HEADER_CRC 188u
/* within a slot */
#define S_LSB_UV          0u
#define S_JOINT_CRC       4u
#define S_MAX_ABS         8u
#define S_U_HOLD          10u
#define S_U_SAT_UV        12u
#define S_Q_LSB           16u
#define S_Q0              20u
#define S_KP              24u
#define S_KI              28u
#define S_KD              32u
#define S_TAU_D           36u
#define S_E_MAX           40u
#define S_SAFE            44u
#define S_RESERVED        45u /* 3 zero bytes */

#define SAMPLE_FORMAT_INT16    1u /* version 1: int16 voltage */
#define SAMPLE_FORMAT_INT16_DQ 2u /* version 2: int16 voltage, int16 position step */
/* Samples are symmetric: -32768 is not a valid sample, so that every |sample| fits max_abs. */
#define SAMPLE_MAX             32767
/* Positions are symmetric too: |q| <= 2^31 - 1. */
#define POSITION_MAX           2147483647
/* check() reads the records in chunks of this many bytes (a multiple of 4: no record is split). */
#define CHECK_CHUNK            64u

#if SCARA_VTAB_MAX_SAMPLES < 1 || SCARA_VTAB_MAX_SAMPLES > 357913940
#error "SCARA_VTAB_MAX_SAMPLES must be in 1..357913940 (the file size must fit 32 bits)"
#endif
_Static_assert(sizeof(float) == 4u, "the version-2 gains are IEEE-754 binary32");
_Static_assert(V2_OFF_SLOTS + SCARA_VTAB_MAX_JOINTS * V2_SLOT_SIZE == V2_OFF_RESERVED_B,
               "version-2 slots end where the second reserved block starts");
_Static_assert(V2_OFF_HEADER_CRC + 4u == SCARA_VTAB_V2_HEADER_SIZE, "header CRC last");

static const uint8_t magic[4] = {SCARA_VTAB_MAGIC_0, SCARA_VTAB_MAGIC_1, SCARA_VTAB_MAGIC_2,
                                 SCARA_VTAB_MAGIC_3};

/* ---- little-endian fields, byte by byte (no alignment assumed) ---------------------------- */

static uint16_t get_u16(const uint8_t *p)
{
    return (uint16_t)((unsigned)p[0] | ((unsigned)p[1] << 8));
}

static uint32_t get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

static int16_t get_i16(const uint8_t *p)
{
    int32_t u = get_u16(p);
    return (int16_t)(u >= 0x8000 ? u - 0x10000 : u); /* no implementation-defined cast */
}

static int32_t get_i32(const uint8_t *p)
{
    uint32_t u = get_u32(p);
    /* two's complement without an implementation-defined conversion */
    return u >= 0x80000000u ? (int32_t)(u - 0x80000000u) - 0x7FFFFFFF - 1 : (int32_t)u;
}

static float get_f32(const uint8_t *p)
{
    uint32_t u = get_u32(p);
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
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

static void put_i32(uint8_t *p, int32_t v)
{
    put_u32(p, (uint32_t)v);
}

static void put_f32(uint8_t *p, float f)
{
    uint32_t u;
    memcpy(&u, &f, sizeof u);
    put_u32(p, u);
}

/* Finite and >= 0 (-0.0 included), judged on the bits: no libm on the drive. */
static int f32_bits_nonneg_finite(uint32_t u)
{
    return (u & 0x7F800000u) != 0x7F800000u && (u == 0x80000000u || (u & 0x80000000u) == 0u);
}

static int f32_nonneg_finite(float f)
{
    uint32_t u;
    memcpy(&u, &f, sizeof u);
    return f32_bits_nonneg_finite(u);
}

static int joints_ok(uint32_t n_joints)
{
    return n_joints >= 1u && n_joints <= SCARA_VTAB_MAX_JOINTS;
}

static int samples_ok(uint32_t n_samples)
{
    return n_samples >= 1u && n_samples <= SCARA_VTAB_MAX_SAMPLES;
}

static int magic_ok(const uint8_t *in, size_t len)
{
    for (size_t i = 0; i < 4u && i < len; i++)
    {
        if (in[OFF_MAGIC + i] != magic[i])
        {
            return 0;
        }
    }
    return 1;
}

/* ---- header ------------------------------------------------------------------------------ */

size_t scara_vtab_header_size_of(uint16_t version)
{
    return version == SCARA_VTAB_VERSION     ? (size_t)SCARA_VTAB_HEADER_SIZE
           : version == SCARA_VTAB_VERSION_2 ? (size_t)SCARA_VTAB_V2_HEADER_SIZE
                                             : 0u;
}

size_t scara_vtab_record_size(uint16_t version)
{
    return version == SCARA_VTAB_VERSION ? 2u : version == SCARA_VTAB_VERSION_2 ? 4u : 0u;
}

/* The version a header struct describes: 0 (a struct filled by hand, as before version 2
 * existed) counts as 1. Only for sizes; a file's version 0 is still rejected. */
static uint16_t struct_version(const scara_vtab_header_t *header)
{
    return header->version == 0u ? (uint16_t)SCARA_VTAB_VERSION : header->version;
}

size_t scara_vtab_file_size(const scara_vtab_header_t *header)
{
    if (header == NULL || !joints_ok(header->n_joints) || !samples_ok(header->n_samples) ||
        scara_vtab_record_size(struct_version(header)) == 0u)
    {
        return 0;
    }
    return scara_vtab_header_size_of(struct_version(header)) +
           scara_vtab_joint_bytes(header) * header->n_joints + SCARA_VTAB_CRC_SIZE;
}

size_t scara_vtab_joint_bytes(const scara_vtab_header_t *header)
{
    if (header == NULL || !samples_ok(header->n_samples))
    {
        return 0;
    }
    return scara_vtab_record_size(struct_version(header)) * (size_t)header->n_samples;
}

size_t scara_vtab_joint_offset(const scara_vtab_header_t *header, unsigned joint)
{
    if (header == NULL || !joints_ok(header->n_joints) || joint >= header->n_joints ||
        scara_vtab_joint_bytes(header) == 0u)
    {
        return 0;
    }
    return scara_vtab_header_size_of(struct_version(header)) + joint * scara_vtab_joint_bytes(header);
}

size_t scara_vtab_header_size_needed(const uint8_t *in, size_t len)
{
    if (in == NULL || len < 6u || !magic_ok(in, len))
    {
        return SCARA_VTAB_HEADER_SIZE;
    }
    size_t size = scara_vtab_header_size_of(get_u16(in + OFF_VERSION));
    return size != 0u ? size : SCARA_VTAB_HEADER_SIZE;
}

static void encode_v1(const scara_vtab_header_t *header, uint8_t *out)
{
    put_u16(out + OFF_HEADER_SIZE, (uint16_t)SCARA_VTAB_HEADER_SIZE);
    out[OFF_SAMPLE_FORMAT] = (uint8_t)SAMPLE_FORMAT_INT16;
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

static void encode_v2(const scara_vtab_header_t *header, uint8_t *out)
{
    put_u16(out + OFF_HEADER_SIZE, (uint16_t)SCARA_VTAB_V2_HEADER_SIZE);
    out[OFF_SAMPLE_FORMAT] = (uint8_t)SAMPLE_FORMAT_INT16_DQ;
    for (unsigned i = V2_OFF_RESERVED_A; i < V2_OFF_SLOTS; i++)
    {
        out[i] = 0u;
    }
    for (unsigned j = 0; j < SCARA_VTAB_MAX_JOINTS; j++)
    {
        uint8_t *s = out + V2_OFF_SLOTS + V2_SLOT_SIZE * j;
        const scara_vtab_loop_t *l = &header->loop[j];
        put_u32(s + S_LSB_UV, header->lsb_uv[j]);
        put_u32(s + S_JOINT_CRC, header->joint_crc[j]);
        put_i16(s + S_MAX_ABS, header->max_abs[j]);
        put_i16(s + S_U_HOLD, l->u_hold);
        put_u32(s + S_U_SAT_UV, l->u_sat_uv);
        put_u32(s + S_Q_LSB, l->q_lsb_p);
        put_i32(s + S_Q0, l->q0);
        put_f32(s + S_KP, l->kp);
        put_f32(s + S_KI, l->ki);
        put_f32(s + S_KD, l->kd);
        put_f32(s + S_TAU_D, l->tau_d);
        put_f32(s + S_E_MAX, l->e_max);
        s[S_SAFE] = l->safe_state;
        s[S_RESERVED] = 0u;
        s[S_RESERVED + 1u] = 0u;
        s[S_RESERVED + 2u] = 0u;
    }
    for (unsigned i = V2_OFF_RESERVED_B; i < V2_OFF_HEADER_CRC; i++)
    {
        out[i] = 0u;
    }
    put_u32(out + V2_OFF_HEADER_CRC, scara_crc32c(0u, out, V2_OFF_HEADER_CRC));
}

void scara_vtab_header_encode(const scara_vtab_header_t *header, uint8_t *out)
{
    if (header == NULL || out == NULL || scara_vtab_header_size_of(header->version) == 0u)
    {
        return;
    }
    for (unsigned i = 0; i < 4u; i++)
    {
        out[OFF_MAGIC + i] = magic[i];
    }
    put_u16(out + OFF_VERSION, header->version);
    out[OFF_N_JOINTS] = header->n_joints;
    put_u16(out + OFF_FLAGS, 0u);
    put_u32(out + OFF_N_SAMPLES, header->n_samples);
    put_u32(out + OFF_PERIOD_NS, header->period_ns);
    if (header->version == SCARA_VTAB_VERSION)
    {
        encode_v1(header, out);
    }
    else
    {
        encode_v2(header, out); /* last: the header CRC covers everything before it */
    }
}

/* Version 1 fields after the version (rules 5-9 of README.md). h NULL: judge only; else (only
 * called on a header already judged good) fill it. No header struct on the stack: the drive
 * decodes deep in its receive path on a 768-byte stack. */
static scara_status_t decode_v1(const uint8_t *in, scara_vtab_header_t *h)
{
    if (get_u16(in + OFF_HEADER_SIZE) != SCARA_VTAB_HEADER_SIZE ||
        in[OFF_SAMPLE_FORMAT] != SAMPLE_FORMAT_INT16 || get_u16(in + OFF_FLAGS) != 0u)
    {
        return SCARA_E_FORMAT;
    }
    const uint8_t n_joints = in[OFF_N_JOINTS];
    if (!joints_ok(n_joints) || get_u32(in + OFF_N_SAMPLES) == 0u || get_u32(in + OFF_PERIOD_NS) == 0u)
    {
        return SCARA_E_FORMAT;
    }
    for (unsigned j = 0; j < SCARA_VTAB_MAX_JOINTS; j++)
    {
        const uint32_t lsb = get_u32(in + OFF_LSB_UV + 4u * j);
        const uint32_t crc = get_u32(in + OFF_JOINT_CRC + 4u * j);
        const int16_t max_abs = get_i16(in + OFF_MAX_ABS + 2u * j);
        int used = j < n_joints;
        if (used ? (lsb == 0u || max_abs < 0) : (lsb != 0u || crc != 0u || max_abs != 0))
        {
            return SCARA_E_FORMAT;
        }
        if (h != NULL)
        {
            h->lsb_uv[j] = lsb;
            h->joint_crc[j] = crc;
            h->max_abs[j] = max_abs;
        }
    }
    for (unsigned i = OFF_RESERVED; i < SCARA_VTAB_HEADER_SIZE; i++)
    {
        if (in[i] != 0u)
        {
            return SCARA_E_FORMAT;
        }
    }
    if (h != NULL)
    {
        h->n_joints = n_joints;
        h->n_samples = get_u32(in + OFF_N_SAMPLES);
        h->period_ns = get_u32(in + OFF_PERIOD_NS);
    }
    return SCARA_OK;
}

/* One used version-2 slot: every field in its range (README.md, "Version 2", rule 9). */
static int slot_v2_ok(const uint8_t *s)
{
    const uint64_t lsb = get_u32(s + S_LSB_UV);
    const int32_t max_abs = get_i16(s + S_MAX_ABS);
    const int32_t hold = get_i16(s + S_U_HOLD);
    const uint64_t sat = get_u32(s + S_U_SAT_UV);
    const uint32_t e_max = get_u32(s + S_E_MAX);
    int ok = lsb >= 1u && max_abs >= 0 && hold != -32768 && sat >= 1u && get_u32(s + S_Q_LSB) >= 1u &&
             get_i32(s + S_Q0) != INT32_MIN && s[S_SAFE] <= SCARA_VTAB_SAFE_HOLD && s[S_RESERVED] == 0u &&
             s[S_RESERVED + 1u] == 0u && s[S_RESERVED + 2u] == 0u;
    for (unsigned g = S_KP; g <= S_TAU_D; g += 4u)
    {
        ok = ok && f32_bits_nonneg_finite(get_u32(s + g));
    }
    /* e_max > 0: non-negative finite and not +0 or -0 */
    ok = ok && f32_bits_nonneg_finite(e_max) && (e_max & 0x7FFFFFFFu) != 0u;
    /* the feed-forward alone must fit the loop's voltage */
    const uint64_t hold_abs = (uint64_t)(hold < 0 ? -hold : hold);
    ok = ok && (uint64_t)max_abs * lsb <= sat && hold_abs * lsb <= sat;
    return ok;
}

/* Version 2 fields after the version and the header CRC (rules 7v-10v of README.md); h as in
 * decode_v1. */
static scara_status_t decode_v2(const uint8_t *in, scara_vtab_header_t *h)
{
    if (get_u16(in + OFF_HEADER_SIZE) != SCARA_VTAB_V2_HEADER_SIZE ||
        in[OFF_SAMPLE_FORMAT] != SAMPLE_FORMAT_INT16_DQ || get_u16(in + OFF_FLAGS) != 0u)
    {
        return SCARA_E_FORMAT;
    }
    const uint8_t n_joints = in[OFF_N_JOINTS];
    if (!joints_ok(n_joints) || get_u32(in + OFF_N_SAMPLES) == 0u || get_u32(in + OFF_PERIOD_NS) == 0u)
    {
        return SCARA_E_FORMAT;
    }
    for (unsigned j = 0; j < SCARA_VTAB_MAX_JOINTS; j++)
    {
        const uint8_t *s = in + V2_OFF_SLOTS + V2_SLOT_SIZE * j;
        if (j < n_joints)
        {
            if (!slot_v2_ok(s))
            {
                return SCARA_E_FORMAT;
            }
        }
        else
        {
            for (unsigned i = 0; i < V2_SLOT_SIZE; i++)
            {
                if (s[i] != 0u)
                {
                    return SCARA_E_FORMAT;
                }
            }
        }
        if (h == NULL)
        {
            continue;
        }
        scara_vtab_loop_t *l = &h->loop[j];
        h->lsb_uv[j] = get_u32(s + S_LSB_UV);
        h->joint_crc[j] = get_u32(s + S_JOINT_CRC);
        h->max_abs[j] = get_i16(s + S_MAX_ABS);
        l->u_hold = get_i16(s + S_U_HOLD);
        l->u_sat_uv = get_u32(s + S_U_SAT_UV);
        l->q_lsb_p = get_u32(s + S_Q_LSB);
        l->q0 = get_i32(s + S_Q0);
        l->kp = get_f32(s + S_KP);
        l->ki = get_f32(s + S_KI);
        l->kd = get_f32(s + S_KD);
        l->tau_d = get_f32(s + S_TAU_D);
        l->e_max = get_f32(s + S_E_MAX);
        l->safe_state = s[S_SAFE];
    }
    for (unsigned i = V2_OFF_RESERVED_A; i < V2_OFF_SLOTS; i++)
    {
        if (in[i] != 0u)
        {
            return SCARA_E_FORMAT;
        }
    }
    for (unsigned i = V2_OFF_RESERVED_B; i < V2_OFF_HEADER_CRC; i++)
    {
        if (in[i] != 0u)
        {
            return SCARA_E_FORMAT;
        }
    }
    if (h != NULL)
    {
        h->n_joints = n_joints;
        h->n_samples = get_u32(in + OFF_N_SAMPLES);
        h->period_ns = get_u32(in + OFF_PERIOD_NS);
        h->header_crc = get_u32(in + V2_OFF_HEADER_CRC);
    }
    return SCARA_OK;
}

scara_status_t scara_vtab_header_decode_len(const uint8_t *in, size_t len, scara_vtab_header_t *header)
{
    if (in == NULL || header == NULL)
    {
        return SCARA_E_ARG;
    }
    if (!magic_ok(in, len))
    {
        return SCARA_E_FORMAT;
    }
    if (len < SCARA_VTAB_HEADER_SIZE)
    {
        return SCARA_E_TRUNCATED;
    }
    /* The version comes before every other field: a later version may lay them out anew. */
    const uint16_t version = get_u16(in + OFF_VERSION);
    const size_t size = scara_vtab_header_size_of(version);
    if (size == 0u)
    {
        return SCARA_E_VERSION;
    }
    if (len < size)
    {
        return SCARA_E_TRUNCATED;
    }
    scara_status_t status;
    if (version == SCARA_VTAB_VERSION)
    {
        status = decode_v1(in, NULL);
    }
    else if (scara_crc32c(0u, in, V2_OFF_HEADER_CRC) != get_u32(in + V2_OFF_HEADER_CRC))
    {
        /* the header has its own CRC: a damaged field is corruption, not a bad writer */
        status = SCARA_E_CRC;
    }
    else
    {
        status = decode_v2(in, NULL);
    }
    if (status != SCARA_OK)
    {
        return status;
    }
    /* Well formed, but longer than this build accepts (the maximum is a build option). */
    if (!samples_ok(get_u32(in + OFF_N_SAMPLES)))
    {
        return SCARA_E_CAPACITY;
    }
    /* judged good: now fill the caller's header (untouched on every failure above) */
    memset(header, 0, sizeof *header);
    header->version = version;
    return version == SCARA_VTAB_VERSION ? decode_v1(in, header) : decode_v2(in, header);
}

scara_status_t scara_vtab_header_decode(const uint8_t in[SCARA_VTAB_HEADER_SIZE], scara_vtab_header_t *header)
{
    return scara_vtab_header_decode_len(in, SCARA_VTAB_HEADER_SIZE, header);
}

/* ---- whole table ------------------------------------------------------------------------- */

scara_status_t scara_vtab_check(const uint8_t *buf, size_t len, scara_vtab_header_t *header)
{
    if (buf == NULL || header == NULL)
    {
        return SCARA_E_ARG;
    }
    /* A short file that does not even start like a table is not a table: say so, rather than
     * "truncated" (decode_len checks the magic before the length). */
    scara_vtab_header_t h;
    scara_status_t status = scara_vtab_header_decode_len(buf, len, &h);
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

    /* One pass: each chunk of a joint's records feeds the file CRC, the joint CRC, the
     * |sample| maximum and (version 2) the position range while it is in cache. */
    const size_t hs = scara_vtab_header_size_of(h.version);
    const size_t rec = scara_vtab_record_size(h.version);
    uint32_t file_crc = scara_crc32c(0u, buf, hs);
    uint32_t joint_crc[SCARA_VTAB_MAX_JOINTS] = {0u, 0u, 0u};
    int32_t joint_max[SCARA_VTAB_MAX_JOINTS] = {0, 0, 0};
    int q_ok = 1;
    const size_t joint_bytes = scara_vtab_joint_bytes(&h);
    for (unsigned j = 0; j < h.n_joints; j++)
    {
        const uint8_t *p = buf + hs + j * joint_bytes;
        int64_t q = h.loop[j].q0;
        for (size_t off = 0; off < joint_bytes; off += CHECK_CHUNK)
        {
            size_t n = joint_bytes - off < CHECK_CHUNK ? joint_bytes - off : CHECK_CHUNK;
            joint_crc[j] = scara_crc32c(joint_crc[j], p + off, n);
            file_crc = scara_crc32c(file_crc, p + off, n);
            for (size_t i = 0; i < n; i += rec)
            {
                int32_t s = get_i16(p + off + i);
                int32_t a = s < 0 ? -s : s;
                joint_max[j] = a > joint_max[j] ? a : joint_max[j];
                if (rec == 4u)
                {
                    q += get_i16(p + off + i + 2u);
                    q_ok = q_ok && q >= -POSITION_MAX && q <= POSITION_MAX;
                }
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
    /* Both CRCs agree, so the writer itself broke the max_abs promise (or wrote -32768), or
     * wrote steps that leave the position range. */
    for (unsigned j = 0; j < h.n_joints; j++)
    {
        if (joint_max[j] > h.max_abs[j])
        {
            return SCARA_E_FORMAT;
        }
    }
    if (!q_ok)
    {
        return SCARA_E_FORMAT;
    }
    *header = h;
    return SCARA_OK;
}

/* Byte offset of record k of joint j, or 0 if there is none. The range checks also keep the
 * offset from overflowing for a header that was never checked. */
static size_t record_offset(const uint8_t *buf, const scara_vtab_header_t *header, unsigned joint, uint32_t k)
{
    if (buf == NULL || header == NULL || !joints_ok(header->n_joints) || !samples_ok(header->n_samples) ||
        joint >= header->n_joints || k >= header->n_samples ||
        scara_vtab_record_size(struct_version(header)) == 0u)
    {
        return 0;
    }
    return scara_vtab_joint_offset(header, joint) + scara_vtab_record_size(struct_version(header)) * k;
}

int16_t scara_vtab_sample(const uint8_t *buf, const scara_vtab_header_t *header, unsigned joint, uint32_t k)
{
    /* 0 V is the safe answer for anything outside the table. */
    const size_t off = record_offset(buf, header, joint, k);
    return off != 0u ? get_i16(buf + off) : 0;
}

int16_t scara_vtab_dq(const uint8_t *buf, const scara_vtab_header_t *header, unsigned joint, uint32_t k)
{
    const size_t off = record_offset(buf, header, joint, k);
    return off != 0u && header->version == SCARA_VTAB_VERSION_2 ? get_i16(buf + off + 2u) : 0;
}

/* ---- one joint's blob -------------------------------------------------------------------- */

size_t scara_vtab_blob_size(const scara_vtab_header_t *header)
{
    const size_t bytes = scara_vtab_joint_bytes(header);
    return bytes == 0u ? 0u : scara_vtab_header_size_of(struct_version(header)) + bytes;
}

scara_status_t scara_vtab_blob(const uint8_t *table, size_t table_len, unsigned joint, uint8_t *out,
                               size_t cap, size_t *len, scara_vtab_header_t *header)
{
    if (len != NULL)
    {
        *len = 0;
    }
    if (table == NULL || out == NULL || len == NULL)
    {
        return SCARA_E_ARG;
    }
    scara_vtab_header_t h;
    scara_status_t status = scara_vtab_check(table, table_len, &h);
    if (status != SCARA_OK)
    {
        return status;
    }
    if (joint >= h.n_joints)
    {
        return SCARA_E_ARG;
    }
    const size_t hs = scara_vtab_header_size_of(h.version);
    const size_t size = scara_vtab_blob_size(&h);
    if (cap < size)
    {
        return SCARA_E_CAPACITY;
    }
    memcpy(out, table, hs);
    memcpy(out + hs, table + scara_vtab_joint_offset(&h, joint), size - hs);
    *len = size;
    if (header != NULL)
    {
        *header = h;
    }
    return SCARA_OK;
}

/* ---- writer ------------------------------------------------------------------------------ */

/* The quantisation of README.md "Quantisation": x = (v * scale) / lsb in IEEE double, rounded
 * to nearest with ties away from zero; |q| <= max. Returns the status for v, the step in *q. */
static scara_status_t quantize_one(double v, double scale, double lsb, double max, double *x, double *q)
{
    *x = 0.0;
    *q = 0.0;
    if (!isfinite(v))
    {
        return SCARA_E_NONFINITE;
    }
    *x = v * scale / lsb;
    *q = round(*x); /* infinite when v * scale overflowed; then out of range below */
    if (!(*q >= -max && *q <= max))
    {
        return SCARA_E_RANGE;
    }
    return SCARA_OK;
}

/* Both quantisers: every value validated first, so that a failure leaves the output untouched;
 * then written to out16 (voltage steps) or out32 (position steps), whichever is given. *worst is
 * the largest |q - x| in steps. */
static scara_status_t quantize_all(const double *in, uint32_t n, double scale, double lsb, double max,
                                   int16_t *out16, int32_t *out32, double *worst)
{
    double x = 0.0;
    double q = 0.0;
    for (uint32_t k = 0; k < n; k++)
    {
        scara_status_t status = quantize_one(in[k], scale, lsb, max, &x, &q);
        if (status != SCARA_OK)
        {
            return status;
        }
    }
    *worst = 0.0;
    for (uint32_t k = 0; k < n; k++)
    {
        (void)quantize_one(in[k], scale, lsb, max, &x, &q);
        if (out16 != NULL)
        {
            out16[k] = (int16_t)q;
        }
        else
        {
            out32[k] = (int32_t)q;
        }
        double err = fabs(q - x);
        *worst = err > *worst ? err : *worst;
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
    double worst = 0.0;
    scara_status_t status =
        quantize_all(volts, n, 1.0e6, (double)lsb_uv, (double)SAMPLE_MAX, out, NULL, &worst);
    if (status == SCARA_OK && max_err_v != NULL)
    {
        *max_err_v = worst * (double)lsb_uv * 1.0e-6;
    }
    return status;
}

scara_status_t scara_vtab_quantize_position(const double *q_in, uint32_t n, uint32_t q_lsb_p, int32_t *out,
                                            double *max_err)
{
    if (q_in == NULL || out == NULL || q_lsb_p == 0u)
    {
        return SCARA_E_ARG;
    }
    double worst = 0.0;
    scara_status_t status =
        quantize_all(q_in, n, 1.0e12, (double)q_lsb_p, (double)POSITION_MAX, NULL, out, &worst);
    if (status == SCARA_OK && max_err != NULL)
    {
        *max_err = worst * (double)q_lsb_p * 1.0e-12;
    }
    return status;
}

/* Arguments shared by both writers: pointers, joint count, sample count, period, LSBs; rows[j]
 * (and rows2[j] when rows2 is not NULL) must be given for every used joint. */
static scara_status_t check_write_args(const scara_vtab_header_t *header, const uint8_t *out,
                                       const size_t *len, int rows_given)
{
    if (header == NULL || !rows_given || out == NULL || len == NULL || !joints_ok(header->n_joints) ||
        header->n_samples == 0u || header->period_ns == 0u)
    {
        return SCARA_E_ARG;
    }
    for (unsigned j = 0; j < SCARA_VTAB_MAX_JOINTS; j++)
    {
        int used = j < header->n_joints;
        if (used ? header->lsb_uv[j] == 0u : header->lsb_uv[j] != 0u)
        {
            return SCARA_E_ARG;
        }
    }
    return samples_ok(header->n_samples) ? SCARA_OK : SCARA_E_CAPACITY;
}

/* The exact max |sample| of one joint; SCARA_E_RANGE for -32768. */
static scara_status_t max_abs_of(const int16_t *u, uint32_t n, int16_t *max_abs)
{
    int32_t max = 0;
    for (uint32_t k = 0; k < n; k++)
    {
        int32_t s = u[k];
        if (s < -SAMPLE_MAX)
        {
            return SCARA_E_RANGE; /* -32768: its magnitude would not fit max_abs */
        }
        int32_t a = s < 0 ? -s : s;
        max = a > max ? a : max;
    }
    *max_abs = (int16_t)max;
    return SCARA_OK;
}

scara_status_t scara_vtab_write(scara_vtab_header_t *header, const int16_t *const samples[], uint8_t *out,
                                size_t cap, size_t *len)
{
    if (len != NULL)
    {
        *len = 0;
    }
    int given = samples != NULL;
    for (unsigned j = 0; given && header != NULL && joints_ok(header->n_joints) && j < header->n_joints; j++)
    {
        given = samples[j] != NULL;
    }
    scara_status_t status = check_write_args(header, out, len, given);
    if (status != SCARA_OK)
    {
        return status;
    }
    scara_vtab_header_t h;
    memset(&h, 0, sizeof h);
    h.version = (uint16_t)SCARA_VTAB_VERSION;
    h.n_joints = header->n_joints;
    h.n_samples = header->n_samples;
    h.period_ns = header->period_ns;
    memcpy(h.lsb_uv, header->lsb_uv, sizeof h.lsb_uv);
    const size_t size = scara_vtab_file_size(&h);
    if (cap < size)
    {
        return SCARA_E_CAPACITY;
    }

    /* Pass 1: the range and max_abs of every joint, before anything is written. */
    for (unsigned j = 0; j < h.n_joints; j++)
    {
        status = max_abs_of(samples[j], h.n_samples, &h.max_abs[j]);
        if (status != SCARA_OK)
        {
            return status;
        }
    }

    /* Pass 2: samples, their CRCs, the header, the file CRC. */
    const size_t joint_bytes = scara_vtab_joint_bytes(&h);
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
    put_u32(out + size - SCARA_VTAB_CRC_SIZE, scara_crc32c(0u, out, size - SCARA_VTAB_CRC_SIZE));
    *header = h;
    *len = size;
    return SCARA_OK;
}

static int loop_fields_ok(const scara_vtab_loop_t *l)
{
    return l->q_lsb_p >= 1u && l->u_sat_uv >= 1u && l->q0 != INT32_MIN &&
           l->safe_state <= SCARA_VTAB_SAFE_HOLD && f32_nonneg_finite(l->kp) && f32_nonneg_finite(l->ki) &&
           f32_nonneg_finite(l->kd) && f32_nonneg_finite(l->tau_d) && f32_nonneg_finite(l->e_max) &&
           l->e_max > 0.0f;
}

scara_status_t scara_vtab_write_v2(scara_vtab_header_t *header, const int16_t *const u[],
                                   const int32_t *const q[], uint8_t *out, size_t cap, size_t *len)
{
    if (len != NULL)
    {
        *len = 0;
    }
    int given = u != NULL && q != NULL;
    for (unsigned j = 0; given && header != NULL && joints_ok(header->n_joints) && j < header->n_joints; j++)
    {
        given = u[j] != NULL && q[j] != NULL;
    }
    scara_status_t status = check_write_args(header, out, len, given);
    if (status != SCARA_OK)
    {
        return status;
    }
    scara_vtab_header_t h;
    memset(&h, 0, sizeof h);
    h.version = (uint16_t)SCARA_VTAB_VERSION_2;
    h.n_joints = header->n_joints;
    h.n_samples = header->n_samples;
    h.period_ns = header->period_ns;
    for (unsigned j = 0; j < h.n_joints; j++)
    {
        if (!loop_fields_ok(&header->loop[j]))
        {
            return SCARA_E_ARG;
        }
        h.lsb_uv[j] = header->lsb_uv[j];
        h.loop[j] = header->loop[j]; /* unused slots stay zero */
    }
    const size_t size = scara_vtab_file_size(&h);
    if (cap < size)
    {
        return SCARA_E_CAPACITY;
    }

    /* Pass 1: ranges, max_abs, steps, before anything is written. */
    for (unsigned j = 0; j < h.n_joints; j++)
    {
        const scara_vtab_loop_t *l = &h.loop[j];
        status = max_abs_of(u[j], h.n_samples, &h.max_abs[j]);
        if (status != SCARA_OK)
        {
            return status;
        }
        const int32_t hold = l->u_hold;
        if (hold < -SAMPLE_MAX || (uint64_t)h.max_abs[j] * h.lsb_uv[j] > l->u_sat_uv ||
            (uint64_t)(hold < 0 ? -hold : hold) * h.lsb_uv[j] > l->u_sat_uv)
        {
            return SCARA_E_RANGE;
        }
        int64_t prev = l->q0;
        for (uint32_t k = 0; k < h.n_samples; k++)
        {
            const int64_t step = (int64_t)q[j][k] - prev;
            if (q[j][k] == INT32_MIN || step < INT16_MIN || step > INT16_MAX)
            {
                return SCARA_E_RANGE;
            }
            prev = q[j][k];
        }
    }

    /* Pass 2: records, their CRCs, the header (with its CRC), the file CRC. */
    const size_t joint_bytes = scara_vtab_joint_bytes(&h);
    for (unsigned j = 0; j < h.n_joints; j++)
    {
        uint8_t *p = out + SCARA_VTAB_V2_HEADER_SIZE + j * joint_bytes;
        int32_t prev = h.loop[j].q0;
        for (uint32_t k = 0; k < h.n_samples; k++)
        {
            put_i16(p + 4u * (size_t)k, u[j][k]);
            put_i16(p + 4u * (size_t)k + 2u, (int16_t)(q[j][k] - prev));
            prev = q[j][k];
        }
        h.joint_crc[j] = scara_crc32c(0u, p, joint_bytes);
    }
    scara_vtab_header_encode(&h, out);
    h.header_crc = get_u32(out + V2_OFF_HEADER_CRC);
    put_u32(out + size - SCARA_VTAB_CRC_SIZE, scara_crc32c(0u, out, size - SCARA_VTAB_CRC_SIZE));
    *header = h;
    *len = size;
    return SCARA_OK;
}
