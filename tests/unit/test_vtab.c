/* test_vtab.c: CRC-32C and the voltage table format (lib/vtab/README.md).
 *
 * The golden table is the worked example of the README, written out byte by byte from the
 * spec; its three CRCs were computed with an independent CRC-32C implementation (the
 * crccheck Python package), not with this library.
 */
#include <math.h>
#include <string.h>

#include "scara_crc32c.h"
#include "scara_vtab.h"
#include "unity.h"

/* This Unity has no size_t assertion; every table size here is below 2^32. */
#define ASSERT_EQUAL_SIZE(expected, actual) TEST_ASSERT_EQUAL_UINT32((uint32_t)(expected), (uint32_t)(actual))

void setUp(void);
void tearDown(void);
void setUp(void)
{
}
void tearDown(void)
{
}

/* ---- fixtures ---------------------------------------------------------------------------- */

/* README "Worked example": 2 joints, 3 samples, 1 ms, joint 0 at 1 mV/LSB, joint 1 at
 * 0.5 mV/LSB. */
static const uint8_t golden[80] = {
    0x56, 0x54, 0x41, 0x42,             /*  0 magic "VTAB" */
    0x01, 0x00,                         /*  4 version 1 */
    0x40, 0x00,                         /*  6 header_size 64 */
    0x02,                               /*  8 n_joints 2 */
    0x01,                               /*  9 sample_format 1 (int16) */
    0x00, 0x00,                         /* 10 flags 0 */
    0x03, 0x00, 0x00, 0x00,             /* 12 n_samples 3 */
    0x40, 0x42, 0x0F, 0x00,             /* 16 period_ns 1000000 */
    0xE8, 0x03, 0x00, 0x00,             /* 20 lsb_uv[0] 1000 */
    0xF4, 0x01, 0x00, 0x00,             /* 24 lsb_uv[1] 500 */
    0x00, 0x00, 0x00, 0x00,             /* 28 lsb_uv[2] unused */
    0x27, 0x67, 0xCD, 0xDA,             /* 32 joint_crc[0] 0xDACD6727 */
    0xCB, 0x04, 0xA6, 0xA5,             /* 36 joint_crc[1] 0xA5A604CB */
    0x00, 0x00, 0x00, 0x00,             /* 40 joint_crc[2] unused */
    0xDC, 0x05,                         /* 44 max_abs[0] 1500 */
    0xFF, 0x7F,                         /* 46 max_abs[1] 32767 */
    0x00, 0x00,                         /* 48 max_abs[2] unused */
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, /* 50 reserved */
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, /*    reserved */
    0x00, 0x00,                         /*    reserved, up to 63 */
    0xDC, 0x05, 0x06, 0xFF, 0x00, 0x00, /* 64 joint 0: 1500, -250, 0 */
    0xC0, 0x5D, 0x01, 0x80, 0x01, 0x00, /* 70 joint 1: 24000, -32767, 1 */
    0x00, 0x64, 0x92, 0xEE,             /* 76 file CRC-32C 0xEE926400 */
};
static const int16_t golden_j0[3] = {1500, -250, 0};
static const int16_t golden_j1[3] = {24000, -32767, 1};

static scara_vtab_header_t golden_header(void)
{
    scara_vtab_header_t h;
    memset(&h, 0xA5, sizeof h); /* write() must fill or ignore everything else */
    h.n_joints = 2;
    h.n_samples = 3;
    h.period_ns = 1000000u;
    h.lsb_uv[0] = 1000u;
    h.lsb_uv[1] = 500u;
    h.lsb_uv[2] = 0u;
    h.version = SCARA_VTAB_VERSION; /* file_size needs it; write() sets it anyway */
    return h;
}

/* A copy of the golden table to damage. */
static uint8_t work[sizeof golden + 8];

static void load_golden(void)
{
    memset(work, 0, sizeof work);
    memcpy(work, golden, sizeof golden);
}

/* Recompute the trailing file CRC, so that a test sees only the fault it planted. */
static void reseal(uint8_t *buf, size_t len)
{
    uint32_t crc = scara_crc32c(0u, buf, len - 4u);
    for (unsigned i = 0; i < 4u; i++)
    {
        buf[len - 4u + i] = (uint8_t)((crc >> (8u * i)) & 0xFFu);
    }
}

static void put_le(uint8_t *p, uint32_t v, unsigned n)
{
    for (unsigned i = 0; i < n; i++)
    {
        p[i] = (uint8_t)((v >> (8u * i)) & 0xFFu);
    }
}

/* Plant a field value in the golden table, reseal, check. */
static scara_status_t check_with_field(unsigned offset, uint32_t value, unsigned n)
{
    scara_vtab_header_t h;
    load_golden();
    put_le(work + offset, value, n);
    reseal(work, sizeof golden);
    return scara_vtab_check(work, sizeof golden, &h);
}

/* Bit-at-a-time CRC-32C, the textbook definition, to compare the table-driven one with. */
static uint32_t crc32c_bitwise(const uint8_t *p, size_t n)
{
    uint32_t c = 0xFFFFFFFFu;
    for (size_t i = 0; i < n; i++)
    {
        c ^= p[i];
        for (int b = 0; b < 8; b++)
        {
            c = (c & 1u) ? (c >> 1) ^ 0x82F63B78u : c >> 1;
        }
    }
    return ~c;
}

static uint32_t lcg_state = 12345u;

static uint32_t lcg(void)
{
    lcg_state = lcg_state * 1664525u + 1013904223u;
    return lcg_state >> 8;
}

/* ---- CRC-32C ----------------------------------------------------------------------------- */

static void test_crc32c_ShouldGiveTheCheckValueFor123456789(void)
{
    TEST_ASSERT_EQUAL_HEX32(0xE3069283u, scara_crc32c(0u, "123456789", 9));
}

/* RFC 3720 (iSCSI), appendix B.4. */
static void test_crc32c_ShouldMatchTheIscsiTestVectors(void)
{
    uint8_t buf[32];
    memset(buf, 0x00, sizeof buf);
    TEST_ASSERT_EQUAL_HEX32(0x8A9136AAu, scara_crc32c(0u, buf, sizeof buf));
    memset(buf, 0xFF, sizeof buf);
    TEST_ASSERT_EQUAL_HEX32(0x62A8AB43u, scara_crc32c(0u, buf, sizeof buf));
    for (unsigned i = 0; i < 32u; i++)
    {
        buf[i] = (uint8_t)i;
    }
    TEST_ASSERT_EQUAL_HEX32(0x46DD794Eu, scara_crc32c(0u, buf, sizeof buf));
    for (unsigned i = 0; i < 32u; i++)
    {
        buf[i] = (uint8_t)(31u - i);
    }
    TEST_ASSERT_EQUAL_HEX32(0x113FDB5Cu, scara_crc32c(0u, buf, sizeof buf));
}

static void test_crc32c_ShouldMatchTheBitwiseDefinition(void)
{
    uint8_t buf[257];
    for (size_t i = 0; i < sizeof buf; i++)
    {
        buf[i] = (uint8_t)(lcg() & 0xFFu);
    }
    for (size_t n = 0; n <= sizeof buf; n++)
    {
        TEST_ASSERT_EQUAL_HEX32(crc32c_bitwise(buf, n), scara_crc32c(0u, buf, n));
    }
}

static void test_crc32c_ShouldChainAcrossSplits(void)
{
    const char *msg = "The quick brown fox jumps over the lazy dog";
    size_t n = strlen(msg);
    uint32_t whole = scara_crc32c(0u, msg, n);
    TEST_ASSERT_EQUAL_HEX32(0x22620404u, whole);
    for (size_t split = 0; split <= n; split++)
    {
        uint32_t c = scara_crc32c(scara_crc32c(0u, msg, split), msg + split, n - split);
        TEST_ASSERT_EQUAL_HEX32(whole, c);
    }
}

static void test_crc32c_ShouldLeaveTheCrcUnchangedForNoBytes(void)
{
    TEST_ASSERT_EQUAL_HEX32(0u, scara_crc32c(0u, NULL, 0));
    TEST_ASSERT_EQUAL_HEX32(0xE3069283u, scara_crc32c(0xE3069283u, NULL, 0));
    TEST_ASSERT_EQUAL_HEX32(0xE3069283u, scara_crc32c(0xE3069283u, "x", 0));
}

/* The CRC of a table including its own (little-endian) CRC is the CRC-32C residue. */
static void test_crc32c_ShouldGiveTheResidueOverAWholeTable(void)
{
    TEST_ASSERT_EQUAL_HEX32(0x48674BC7u, scara_crc32c(0u, golden, sizeof golden));
}

/* ---- header ------------------------------------------------------------------------------ */

static void test_vtab_file_size_ShouldFollowTheFormula(void)
{
    scara_vtab_header_t h = golden_header();
    ASSERT_EQUAL_SIZE(80, scara_vtab_file_size(&h));
    h.n_joints = 3;
    h.n_samples = SCARA_VTAB_MAX_SAMPLES;
    ASSERT_EQUAL_SIZE(64u + 6u * (size_t)SCARA_VTAB_MAX_SAMPLES + 4u, scara_vtab_file_size(&h));
}

static void test_vtab_file_size_ShouldBeZeroForAnInvalidHeader(void)
{
    scara_vtab_header_t h = golden_header();
    ASSERT_EQUAL_SIZE(0, scara_vtab_file_size(NULL));
    h.n_joints = 0;
    ASSERT_EQUAL_SIZE(0, scara_vtab_file_size(&h));
    h.n_joints = 4;
    ASSERT_EQUAL_SIZE(0, scara_vtab_file_size(&h));
    h = golden_header();
    h.n_samples = 0;
    ASSERT_EQUAL_SIZE(0, scara_vtab_file_size(&h));
    h.n_samples = SCARA_VTAB_MAX_SAMPLES + 1u;
    ASSERT_EQUAL_SIZE(0, scara_vtab_file_size(&h));
}

static void test_vtab_header_ShouldRoundTripThroughEncodeAndDecode(void)
{
    scara_vtab_header_t h;
    memset(&h, 0, sizeof h);
    h.version = SCARA_VTAB_VERSION;
    h.n_joints = 3;
    h.n_samples = 0x00012345u;
    h.period_ns = 0xFEDCBA98u;
    const uint32_t lsb[3] = {1u, 1000u, 0xFFFFFFFFu};
    const uint32_t crc[3] = {0x01020304u, 0xA0B0C0D0u, 0xFFFFFFFFu};
    const int16_t max_abs[3] = {0, 258, 32767};
    for (unsigned j = 0; j < 3u; j++)
    {
        h.lsb_uv[j] = lsb[j];
        h.joint_crc[j] = crc[j];
        h.max_abs[j] = max_abs[j];
    }
    uint8_t bytes[SCARA_VTAB_HEADER_SIZE];
    scara_vtab_header_encode(&h, bytes);
    TEST_ASSERT_EQUAL_HEX8(0x45, bytes[12]); /* n_samples, least significant byte first */
    TEST_ASSERT_EQUAL_HEX8(0x98, bytes[16]);
    TEST_ASSERT_EQUAL_HEX8(0xFE, bytes[19]);
    scara_vtab_header_t d;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_header_decode(bytes, &d));
    TEST_ASSERT_EQUAL_UINT16(h.version, d.version);
    TEST_ASSERT_EQUAL_UINT8(h.n_joints, d.n_joints);
    TEST_ASSERT_EQUAL_UINT32(h.n_samples, d.n_samples);
    TEST_ASSERT_EQUAL_UINT32(h.period_ns, d.period_ns);
    TEST_ASSERT_EQUAL_UINT32_ARRAY(h.lsb_uv, d.lsb_uv, 3);
    TEST_ASSERT_EQUAL_UINT32_ARRAY(h.joint_crc, d.joint_crc, 3);
    TEST_ASSERT_EQUAL_INT16_ARRAY(h.max_abs, d.max_abs, 3);
}

static void test_vtab_header_decode_ShouldRejectNullArguments(void)
{
    scara_vtab_header_t h;
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_vtab_header_decode(NULL, &h));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_vtab_header_decode(golden, NULL));
}

/* ---- golden ------------------------------------------------------------------------------ */

static void test_vtab_write_ShouldProduceTheGoldenBytes(void)
{
    scara_vtab_header_t h = golden_header();
    const int16_t *const samples[] = {golden_j0, golden_j1};
    uint8_t out[sizeof golden];
    size_t len = 0;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_write(&h, samples, out, sizeof out, &len));
    ASSERT_EQUAL_SIZE(sizeof golden, len);
    TEST_ASSERT_EQUAL_HEX8_ARRAY(golden, out, sizeof golden);
    /* ... and write() reports what it filled in */
    TEST_ASSERT_EQUAL_UINT16(1, h.version);
    TEST_ASSERT_EQUAL_HEX32(0xDACD6727u, h.joint_crc[0]);
    TEST_ASSERT_EQUAL_HEX32(0xA5A604CBu, h.joint_crc[1]);
    TEST_ASSERT_EQUAL_HEX32(0u, h.joint_crc[2]);
    TEST_ASSERT_EQUAL_INT16(1500, h.max_abs[0]);
    TEST_ASSERT_EQUAL_INT16(32767, h.max_abs[1]);
    TEST_ASSERT_EQUAL_INT16(0, h.max_abs[2]);
}

static void test_vtab_check_ShouldAcceptTheGoldenTable(void)
{
    scara_vtab_header_t h;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_check(golden, sizeof golden, &h));
    TEST_ASSERT_EQUAL_UINT16(1, h.version);
    TEST_ASSERT_EQUAL_UINT8(2, h.n_joints);
    TEST_ASSERT_EQUAL_UINT32(3, h.n_samples);
    TEST_ASSERT_EQUAL_UINT32(1000000u, h.period_ns);
    TEST_ASSERT_EQUAL_UINT32(1000u, h.lsb_uv[0]);
    TEST_ASSERT_EQUAL_UINT32(500u, h.lsb_uv[1]);
    TEST_ASSERT_EQUAL_UINT32(0u, h.lsb_uv[2]);
    TEST_ASSERT_EQUAL_HEX32(0xDACD6727u, h.joint_crc[0]);
    TEST_ASSERT_EQUAL_HEX32(0xA5A604CBu, h.joint_crc[1]);
    TEST_ASSERT_EQUAL_INT16(1500, h.max_abs[0]);
    TEST_ASSERT_EQUAL_INT16(32767, h.max_abs[1]);
    for (uint32_t k = 0; k < 3u; k++)
    {
        TEST_ASSERT_EQUAL_INT16(golden_j0[k], scara_vtab_sample(golden, &h, 0, k));
        TEST_ASSERT_EQUAL_INT16(golden_j1[k], scara_vtab_sample(golden, &h, 1, k));
    }
}

/* ---- write, then check ------------------------------------------------------------------- */

static int16_t big_samples[SCARA_VTAB_MAX_JOINTS][SCARA_VTAB_MAX_SAMPLES + 1u];
static uint8_t big_table[64u + 6u * ((size_t)SCARA_VTAB_MAX_SAMPLES + 1u) + 4u];

static void test_vtab_write_ThenCheck_ShouldRoundTripEverySample(void)
{
    const uint32_t lengths[] = {1u, 2u, 31u, 32u, 33u, 1000u};
    for (unsigned n_joints = 1; n_joints <= SCARA_VTAB_MAX_JOINTS; n_joints++)
    {
        for (size_t t = 0; t < sizeof lengths / sizeof lengths[0]; t++)
        {
            uint32_t n = lengths[t];
            for (unsigned j = 0; j < n_joints; j++)
            {
                for (uint32_t k = 0; k < n; k++)
                {
                    big_samples[j][k] = (int16_t)((int32_t)(lcg() % 65535u) - 32767);
                }
                big_samples[j][0] = (int16_t)(j == 1u ? -32767 : 32767); /* the extremes */
            }
            scara_vtab_header_t h;
            memset(&h, 0, sizeof h);
            h.n_joints = (uint8_t)n_joints;
            h.n_samples = n;
            h.period_ns = 250000u + n;
            for (unsigned j = 0; j < n_joints; j++)
            {
                h.lsb_uv[j] = 100u * (j + 1u);
            }
            const int16_t *const samples[] = {big_samples[0], big_samples[1], big_samples[2]};
            size_t len = 0;
            TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_write(&h, samples, big_table, sizeof big_table, &len));
            ASSERT_EQUAL_SIZE(scara_vtab_file_size(&h), len);
            scara_vtab_header_t d;
            TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_check(big_table, len, &d));
            TEST_ASSERT_EQUAL_UINT8(n_joints, d.n_joints);
            TEST_ASSERT_EQUAL_UINT32(n, d.n_samples);
            TEST_ASSERT_EQUAL_UINT32(h.period_ns, d.period_ns);
            TEST_ASSERT_EQUAL_UINT32_ARRAY(h.lsb_uv, d.lsb_uv, 3);
            TEST_ASSERT_EQUAL_UINT32_ARRAY(h.joint_crc, d.joint_crc, 3);
            TEST_ASSERT_EQUAL_INT16_ARRAY(h.max_abs, d.max_abs, 3);
            for (unsigned j = 0; j < n_joints; j++)
            {
                TEST_ASSERT_EQUAL_INT16(32767, d.max_abs[j]);
                for (uint32_t k = 0; k < n; k++)
                {
                    TEST_ASSERT_EQUAL_INT16(big_samples[j][k], scara_vtab_sample(big_table, &d, j, k));
                }
            }
        }
    }
}

/* Fill to the compile-time maximum, and one past it. */
static void test_vtab_write_ShouldWriteTheLargestTableAndNoLarger(void)
{
    scara_vtab_header_t h;
    memset(&h, 0, sizeof h);
    h.n_joints = 3;
    h.n_samples = SCARA_VTAB_MAX_SAMPLES;
    h.period_ns = 1000000u;
    h.lsb_uv[0] = h.lsb_uv[1] = h.lsb_uv[2] = 1000u;
    for (unsigned j = 0; j < 3u; j++)
    {
        for (uint32_t k = 0; k <= SCARA_VTAB_MAX_SAMPLES; k++)
        {
            big_samples[j][k] = (int16_t)((int32_t)(k % 2001u) - 1000);
        }
    }
    const int16_t *const samples[] = {big_samples[0], big_samples[1], big_samples[2]};
    size_t len = 0;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_write(&h, samples, big_table, sizeof big_table, &len));
    scara_vtab_header_t d;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_check(big_table, len, &d));
    TEST_ASSERT_EQUAL_INT16(1000, d.max_abs[2]);
    TEST_ASSERT_EQUAL_INT16(big_samples[2][SCARA_VTAB_MAX_SAMPLES - 1u],
                            scara_vtab_sample(big_table, &d, 2, SCARA_VTAB_MAX_SAMPLES - 1u));

    h.n_samples = SCARA_VTAB_MAX_SAMPLES + 1u;
    TEST_ASSERT_EQUAL_INT(SCARA_E_CAPACITY, scara_vtab_write(&h, samples, big_table, sizeof big_table, &len));
    ASSERT_EQUAL_SIZE(0, len);
    /* a reader built with the same maximum calls such a table too large, not malformed */
    TEST_ASSERT_EQUAL_INT(SCARA_E_CAPACITY, check_with_field(12, SCARA_VTAB_MAX_SAMPLES + 1u, 4));
}

/* ---- check: corruption ------------------------------------------------------------------- */

static void test_vtab_check_ShouldRejectEverySingleBitFlip(void)
{
    scara_vtab_header_t h;
    for (size_t bit = 0; bit < 8u * sizeof golden; bit++)
    {
        load_golden();
        work[bit / 8u] ^= (uint8_t)(1u << (bit % 8u));
        scara_status_t status = scara_vtab_check(work, sizeof golden, &h);
        if (status == SCARA_OK)
        {
            TEST_FAIL_MESSAGE("a single bit flip was accepted");
        }
    }
}

static void test_vtab_check_ShouldRejectTruncatedFiles(void)
{
    scara_vtab_header_t h;
    for (size_t len = 0; len < sizeof golden; len++)
    {
        TEST_ASSERT_EQUAL_INT(SCARA_E_TRUNCATED, scara_vtab_check(golden, len, &h));
    }
}

static void test_vtab_check_ShouldRejectExtraBytes(void)
{
    scara_vtab_header_t h;
    load_golden();
    for (size_t extra = 1; extra <= 8u; extra++)
    {
        TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, scara_vtab_check(work, sizeof golden + extra, &h));
    }
}

static void test_vtab_check_ShouldRejectWrongMagic(void)
{
    scara_vtab_header_t h;
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check_with_field(0, 0x56544142u, 4)); /* "BATV" */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check_with_field(3, 'b', 1));
    /* a short file that does not start with VTAB is not "truncated" */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, scara_vtab_check((const uint8_t *)"hello", 5, &h));
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, scara_vtab_check((const uint8_t *)"VX", 2, &h));
}

static void test_vtab_check_ShouldRejectWrongVersion(void)
{
    TEST_ASSERT_EQUAL_INT(SCARA_E_VERSION, check_with_field(4, 0u, 2));
    TEST_ASSERT_EQUAL_INT(SCARA_E_VERSION, check_with_field(4, 3u, 2));
    TEST_ASSERT_EQUAL_INT(SCARA_E_VERSION, check_with_field(4, 0x0100u, 2)); /* big-endian 1 */
    /* version 2 is known: an 80-byte file cannot hold its 192-byte header */
    TEST_ASSERT_EQUAL_INT(SCARA_E_TRUNCATED, check_with_field(4, 2u, 2));
}

static void test_vtab_check_ShouldRejectWrongHeaderSizeFormatOrFlags(void)
{
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check_with_field(6, 63u, 2));
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check_with_field(6, 0x4000u, 2));
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check_with_field(9, 0u, 1));
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check_with_field(9, 2u, 1));
    for (unsigned bit = 0; bit < 16u; bit++)
    {
        TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check_with_field(10, 1u << bit, 2));
    }
}

static void test_vtab_check_ShouldRejectNonZeroReserved(void)
{
    for (unsigned offset = 50; offset < 64u; offset++)
    {
        TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check_with_field(offset, 0x01u, 1));
        TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check_with_field(offset, 0x80u, 1));
    }
}

static void test_vtab_check_ShouldRejectZeroPeriod(void)
{
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check_with_field(16, 0u, 4));
}

static void test_vtab_check_ShouldRejectTooManyJoints(void)
{
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check_with_field(8, 4u, 1));
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check_with_field(8, 255u, 1));
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check_with_field(8, 0u, 1));
}

static void test_vtab_check_ShouldRejectZeroSamples(void)
{
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check_with_field(12, 0u, 4));
}

static void test_vtab_check_ShouldRejectAZeroLsbOfAUsedJoint(void)
{
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check_with_field(20, 0u, 4));
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check_with_field(24, 0u, 4));
}

static void test_vtab_check_ShouldRejectNonZeroUnusedJointSlots(void)
{
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check_with_field(28, 1000u, 4)); /* lsb_uv[2] */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check_with_field(40, 1u, 4));    /* joint_crc[2] */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check_with_field(48, 1u, 2));    /* max_abs[2] */
}

static void test_vtab_check_ShouldRejectANegativeMaxAbs(void)
{
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check_with_field(44, 0xFFFFu, 2));
}

static void test_vtab_check_ShouldRejectAWrongFileCrc(void)
{
    scara_vtab_header_t h;
    load_golden();
    work[76] ^= 0x01u;
    TEST_ASSERT_EQUAL_INT(SCARA_E_CRC, scara_vtab_check(work, sizeof golden, &h));
}

/* A changed sample under a resealed file CRC: only the joint CRC can see it. */
static void test_vtab_check_ShouldRejectAWrongJointCrc(void)
{
    TEST_ASSERT_EQUAL_INT(SCARA_E_CRC, check_with_field(66, 0xFF07u, 2)); /* -250 -> -249 */
    TEST_ASSERT_EQUAL_INT(SCARA_E_CRC, check_with_field(36, 0xA5A604CAu, 4));
}

static void test_vtab_check_ShouldRejectASampleAboveMaxAbs(void)
{
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check_with_field(44, 1499u, 2));
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check_with_field(46, 32766u, 2));
}

/* -32768 has no |value| in max_abs: a writer must never produce it. */
static void test_vtab_check_ShouldRejectMinus32768(void)
{
    scara_vtab_header_t h;
    load_golden();
    put_le(work + 70, 0x8000u, 2); /* joint 1, sample 0 */
    put_le(work + 36, scara_crc32c(0u, work + 70, 6), 4);
    reseal(work, sizeof golden);
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, scara_vtab_check(work, sizeof golden, &h));
}

static void test_vtab_check_ShouldRejectNullArguments(void)
{
    scara_vtab_header_t h;
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_vtab_check(NULL, sizeof golden, &h));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_vtab_check(golden, sizeof golden, NULL));
}

static void test_vtab_check_ShouldLeaveTheHeaderAloneOnFailure(void)
{
    scara_vtab_header_t h;
    memset(&h, 0x5A, sizeof h);
    scara_vtab_header_t before = h;
    TEST_ASSERT_EQUAL_INT(SCARA_E_TRUNCATED, scara_vtab_check(golden, sizeof golden - 1u, &h));
    TEST_ASSERT_EQUAL_MEMORY(&before, &h, sizeof h);
}

/* ---- sample ------------------------------------------------------------------------------ */

static void test_vtab_sample_ShouldReturnZeroOutsideTheTable(void)
{
    scara_vtab_header_t h;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_check(golden, sizeof golden, &h));
    TEST_ASSERT_EQUAL_INT16(0, scara_vtab_sample(golden, &h, 0, 3));
    TEST_ASSERT_EQUAL_INT16(0, scara_vtab_sample(golden, &h, 2, 0));
    TEST_ASSERT_EQUAL_INT16(0, scara_vtab_sample(golden, &h, 0, 0xFFFFFFFFu));
    TEST_ASSERT_EQUAL_INT16(0, scara_vtab_sample(NULL, &h, 0, 0));
    TEST_ASSERT_EQUAL_INT16(0, scara_vtab_sample(golden, NULL, 0, 0));
    h.n_samples = 0xFFFFFFFFu; /* an unchecked header must not make it read far away */
    TEST_ASSERT_EQUAL_INT16(0, scara_vtab_sample(golden, &h, 1, 0x7FFFFFFFu));
}

/* ---- quantize ---------------------------------------------------------------------------- */

static void test_vtab_quantize_ShouldBoundErrorByHalfAnLsb(void)
{
    enum
    {
        N = 4000
    };
    static double volts[N];
    static int16_t q[N];
    const uint32_t lsbs[] = {1u, 7u, 500u, 1000u, 1234567u};
    for (size_t t = 0; t < sizeof lsbs / sizeof lsbs[0]; t++)
    {
        double lsb_v = (double)lsbs[t] * 1e-6;
        for (int k = 0; k < N; k++)
        {
            volts[k] = ((double)(lcg() % 2000001u) / 1000000.0 - 1.0) * 32767.0 * lsb_v;
        }
        double max_err = -1.0;
        TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_quantize(volts, N, lsbs[t], q, &max_err));
        TEST_ASSERT_TRUE(max_err >= 0.0);
        TEST_ASSERT_TRUE(max_err <= 0.5 * lsb_v * (1.0 + 1e-12));
        double worst = 0.0;
        for (int k = 0; k < N; k++)
        {
            double err = fabs((double)q[k] * lsb_v - volts[k]);
            TEST_ASSERT_TRUE(err <= 0.5 * lsb_v * (1.0 + 1e-9));
            worst = err > worst ? err : worst;
        }
        TEST_ASSERT_DOUBLE_WITHIN(1e-9 * lsb_v, worst, max_err);
    }
}

/* At 1 V per LSB the scaled values below are exact in binary, so the ties are real ties. */
static void test_vtab_quantize_ShouldRoundHalfAwayFromZero(void)
{
    const double volts[] = {0.5, -0.5, 1.5, -1.5, 2.5, -2.5, 0.4999, -0.0, 0.0};
    const int16_t expect[] = {1, -1, 2, -2, 3, -3, 0, 0, 0};
    int16_t q[9];
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_quantize(volts, 9, 1000000u, q, NULL));
    TEST_ASSERT_EQUAL_INT16_ARRAY(expect, q, 9);
}

static void test_vtab_quantize_ShouldReportOutOfRange(void)
{
    int16_t q[1] = {123};
    double max_err = -1.0;
    /* 1 V per LSB: exact ties at +-32767.5 */
    const double ok[] = {32767.4999, -32767.4999, 32767.0, -32767.0};
    const int16_t ok_q[] = {32767, -32767, 32767, -32767};
    for (int i = 0; i < 4; i++)
    {
        TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_quantize(&ok[i], 1, 1000000u, q, NULL));
        TEST_ASSERT_EQUAL_INT16(ok_q[i], q[0]);
    }
    q[0] = 123;
    const double bad[] = {32767.5, -32767.5, 32768.0, -32768.0, 1e300, -1e300};
    for (int i = 0; i < 6; i++)
    {
        TEST_ASSERT_EQUAL_INT(SCARA_E_RANGE, scara_vtab_quantize(&bad[i], 1, 1000000u, q, &max_err));
        TEST_ASSERT_EQUAL_INT16(123, q[0]); /* nothing written on failure */
        TEST_ASSERT_EQUAL_DOUBLE(-1.0, max_err);
    }
    /* 1 mV per LSB: the int16 range is +-32.767 V */
    const double mv[] = {32.7674, 32.768, -33.0};
    const scara_status_t mv_status[] = {SCARA_OK, SCARA_E_RANGE, SCARA_E_RANGE};
    for (int i = 0; i < 3; i++)
    {
        TEST_ASSERT_EQUAL_INT(mv_status[i], scara_vtab_quantize(&mv[i], 1, 1000u, q, NULL));
    }
}

static void test_vtab_quantize_ShouldRejectNaN(void)
{
    int16_t q[3] = {7, 7, 7};
    const int16_t untouched[3] = {7, 7, 7};
    double v[3] = {1.0, 2.0, 3.0};
    const double bad[] = {(double)NAN, (double)INFINITY, -(double)INFINITY};
    for (int i = 0; i < 3; i++)
    {
        v[2] = bad[i];
        TEST_ASSERT_EQUAL_INT(SCARA_E_NONFINITE, scara_vtab_quantize(v, 3, 1000u, q, NULL));
        TEST_ASSERT_EQUAL_INT16_ARRAY(untouched, q, 3);
    }
}

static void test_vtab_quantize_ShouldRejectBadArguments(void)
{
    const double v[1] = {1.0};
    int16_t q[1];
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_vtab_quantize(NULL, 1, 1000u, q, NULL));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_vtab_quantize(v, 1, 1000u, NULL, NULL));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_vtab_quantize(v, 1, 0u, q, NULL));
    double max_err = -1.0;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_quantize(v, 0, 1000u, q, &max_err));
    TEST_ASSERT_EQUAL_DOUBLE(0.0, max_err);
}

/* ---- write: arguments -------------------------------------------------------------------- */

static void test_vtab_write_ShouldRefuseTooSmallBuffer(void)
{
    scara_vtab_header_t h = golden_header();
    const int16_t *const samples[] = {golden_j0, golden_j1};
    uint8_t out[sizeof golden];
    memset(out, 0xEE, sizeof out);
    size_t len = 99;
    TEST_ASSERT_EQUAL_INT(SCARA_E_CAPACITY, scara_vtab_write(&h, samples, out, sizeof golden - 1u, &len));
    ASSERT_EQUAL_SIZE(0, len);
    for (size_t i = 0; i < sizeof out; i++)
    {
        TEST_ASSERT_EQUAL_HEX8(0xEE, out[i]); /* nothing written */
    }
    TEST_ASSERT_EQUAL_INT(SCARA_E_CAPACITY, scara_vtab_write(&h, samples, out, 0, &len));
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_write(&h, samples, out, sizeof golden, &len));
    ASSERT_EQUAL_SIZE(sizeof golden, len);
}

static void test_vtab_write_ShouldRejectBadArgumentsOneAtATime(void)
{
    const int16_t *const samples[] = {golden_j0, golden_j1};
    const int16_t *const missing[] = {golden_j0, NULL};
    uint8_t out[sizeof golden];
    size_t len = 99;
    scara_vtab_header_t h = golden_header();
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_vtab_write(NULL, samples, out, sizeof out, &len));
    ASSERT_EQUAL_SIZE(0, len);
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_vtab_write(&h, NULL, out, sizeof out, &len));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_vtab_write(&h, samples, NULL, sizeof out, &len));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_vtab_write(&h, samples, out, sizeof out, NULL));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_vtab_write(&h, missing, out, sizeof out, &len));
    h.n_joints = 0;
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_vtab_write(&h, samples, out, sizeof out, &len));
    h = golden_header();
    h.n_joints = 4;
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_vtab_write(&h, samples, out, sizeof out, &len));
    h = golden_header();
    h.n_samples = 0;
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_vtab_write(&h, samples, out, sizeof out, &len));
    h = golden_header();
    h.period_ns = 0;
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_vtab_write(&h, samples, out, sizeof out, &len));
    h = golden_header();
    h.lsb_uv[1] = 0;
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_vtab_write(&h, samples, out, sizeof out, &len));
    h = golden_header();
    h.lsb_uv[2] = 1000u; /* an unused slot must stay zero */
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_vtab_write(&h, samples, out, sizeof out, &len));
    h = golden_header();
    scara_vtab_header_t before = h;
    const int16_t bad_j1[3] = {0, -32767 - 1, 0};
    const int16_t *const bad[] = {golden_j0, bad_j1};
    TEST_ASSERT_EQUAL_INT(SCARA_E_RANGE, scara_vtab_write(&h, bad, out, sizeof out, &len));
    TEST_ASSERT_EQUAL_MEMORY(&before, &h, sizeof h); /* header untouched on failure */
}

/* ---- version 2 ----------------------------------------------------------------------------- */

/* README "Version 2, worked example": 2 joints, 3 samples, 1 ms. Written byte by byte from the
 * spec by an independent script (struct packing, bitwise CRC-32C), not by this library. */
static const uint8_t golden2[220] = {
    0x56, 0x54, 0x41, 0x42, 0x02, 0x00, 0xC0, 0x00, 0x02, 0x02, 0x00, 0x00, 0x03, 0x00, 0x00, 0x00, 0x40,
    0x42, 0x0F, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xE8, 0x03,
    0x00, 0x00, 0x9E, 0x24, 0xF0, 0xA9, 0xDC, 0x05, 0x00, 0x00, 0x00, 0x2D, 0x31, 0x01, 0xE8, 0x03, 0x00,
    0x00, 0x20, 0xA1, 0x07, 0x00, 0x00, 0x00, 0x7A, 0x44, 0x00, 0x40, 0x9C, 0x45, 0x00, 0x00, 0xA0, 0x41,
    0x6F, 0x12, 0x03, 0x3A, 0x0A, 0xD7, 0x23, 0x3C, 0x00, 0x00, 0x00, 0x00, 0xF4, 0x01, 0x00, 0x00, 0xB6,
    0x3B, 0xC1, 0x20, 0xFF, 0x7F, 0x10, 0x04, 0x00, 0x36, 0x6E, 0x01, 0x40, 0x42, 0x0F, 0x00, 0xC0, 0xF2,
    0xFC, 0xFF, 0x00, 0x50, 0xC3, 0x46, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x16, 0x43, 0x6F, 0x12, 0x83,
    0x39, 0x0A, 0xD7, 0xA3, 0x3B, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0xC0, 0xE4, 0xD6, 0x55, 0xDC, 0x05, 0x64, 0x00, 0x06, 0xFF, 0xC8, 0x00, 0x00, 0x00, 0x00, 0x00,
    0xC0, 0x5D, 0x00, 0x80, 0x01, 0x80, 0xFF, 0x7F, 0x01, 0x00, 0x05, 0x00, 0xB6, 0xBB, 0xFC, 0x93,
};
static const int16_t g2_u0[3] = {1500, -250, 0};
static const int16_t g2_u1[3] = {24000, -32767, 1};
static const int32_t g2_q0[3] = {500100, 500300, 500300};
static const int32_t g2_q1[3] = {-232768, -200001, -199996};
static const int16_t g2_dq0[3] = {100, 200, 0};
static const int16_t g2_dq1[3] = {-32768, 32767, 5};

static scara_vtab_header_t golden2_header(void)
{
    scara_vtab_header_t h;
    memset(&h, 0, sizeof h);
    h.n_joints = 2;
    h.n_samples = 3;
    h.period_ns = 1000000u;
    h.lsb_uv[0] = 1000u;
    h.lsb_uv[1] = 500u;
    h.loop[0] = (scara_vtab_loop_t){.q_lsb_p = 1000u,
                                    .q0 = 500000,
                                    .u_sat_uv = 20000000u,
                                    .u_hold = 0,
                                    .safe_state = SCARA_VTAB_SAFE_COAST,
                                    .kp = 1000.0f,
                                    .ki = 5000.0f,
                                    .kd = 20.0f,
                                    .tau_d = 0.0005f,
                                    .e_max = 0.01f};
    h.loop[1] = (scara_vtab_loop_t){.q_lsb_p = 1000000u,
                                    .q0 = -200000,
                                    .u_sat_uv = 24000000u,
                                    .u_hold = 1040,
                                    .safe_state = SCARA_VTAB_SAFE_HOLD,
                                    .kp = 25000.0f,
                                    .ki = 0.0f,
                                    .kd = 150.0f,
                                    .tau_d = 0.00025f,
                                    .e_max = 0.005f};
    return h;
}

static uint8_t work2[sizeof golden2 + 8];

/* Recompute the joint CRCs (optional), the header CRC and the file CRC of work2, so that a test
 * sees only the fault it planted. */
static void reseal2(int joint_crcs)
{
    const uint32_t n = 3u;
    if (joint_crcs)
    {
        for (unsigned j = 0; j < 2u; j++)
        {
            put_le(work2 + 32u + 48u * j + 4u, scara_crc32c(0u, work2 + 192u + 4u * n * j, 4u * n), 4);
        }
    }
    put_le(work2 + 188u, scara_crc32c(0u, work2, 188u), 4);
    reseal(work2, sizeof golden2);
}

/* Plant a field (offset in the header), reseal every CRC, check. */
static scara_status_t check2_with_field(unsigned offset, uint32_t value, unsigned n)
{
    scara_vtab_header_t h;
    memcpy(work2, golden2, sizeof golden2);
    put_le(work2 + offset, value, n);
    reseal2(1);
    return scara_vtab_check(work2, sizeof golden2, &h);
}

static uint32_t f32_bits(float f)
{
    uint32_t u;
    memcpy(&u, &f, sizeof u);
    return u;
}

static void test_vtab_write_v2_ShouldProduceTheGoldenBytes(void)
{
    scara_vtab_header_t h = golden2_header();
    const int16_t *const u[] = {g2_u0, g2_u1};
    const int32_t *const q[] = {g2_q0, g2_q1};
    uint8_t out[sizeof golden2];
    size_t len = 0;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_write_v2(&h, u, q, out, sizeof out, &len));
    ASSERT_EQUAL_SIZE(sizeof golden2, len);
    TEST_ASSERT_EQUAL_HEX8_ARRAY(golden2, out, sizeof golden2);
    TEST_ASSERT_EQUAL_UINT16(2, h.version);
    TEST_ASSERT_EQUAL_HEX32(0xA9F0249Eu, h.joint_crc[0]);
    TEST_ASSERT_EQUAL_HEX32(0x20C13BB6u, h.joint_crc[1]);
    TEST_ASSERT_EQUAL_HEX32(0x55D6E4C0u, h.header_crc);
    TEST_ASSERT_EQUAL_INT16(1500, h.max_abs[0]);
    TEST_ASSERT_EQUAL_INT16(32767, h.max_abs[1]);
    ASSERT_EQUAL_SIZE(220, scara_vtab_file_size(&h));
}

static void test_vtab_check_v2_ShouldAcceptTheGoldenTable(void)
{
    scara_vtab_header_t h;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_check(golden2, sizeof golden2, &h));
    const scara_vtab_header_t want = golden2_header();
    TEST_ASSERT_EQUAL_UINT16(2, h.version);
    TEST_ASSERT_EQUAL_UINT8(2, h.n_joints);
    TEST_ASSERT_EQUAL_UINT32(3, h.n_samples);
    TEST_ASSERT_EQUAL_UINT32_ARRAY(want.lsb_uv, h.lsb_uv, 3);
    TEST_ASSERT_EQUAL_HEX32(0x55D6E4C0u, h.header_crc);
    for (unsigned j = 0; j < 2u; j++)
    {
        TEST_ASSERT_EQUAL_UINT32(want.loop[j].q_lsb_p, h.loop[j].q_lsb_p);
        TEST_ASSERT_EQUAL_INT32(want.loop[j].q0, h.loop[j].q0);
        TEST_ASSERT_EQUAL_UINT32(want.loop[j].u_sat_uv, h.loop[j].u_sat_uv);
        TEST_ASSERT_EQUAL_INT16(want.loop[j].u_hold, h.loop[j].u_hold);
        TEST_ASSERT_EQUAL_UINT8(want.loop[j].safe_state, h.loop[j].safe_state);
        TEST_ASSERT_EQUAL_HEX32(f32_bits(want.loop[j].kp), f32_bits(h.loop[j].kp));
        TEST_ASSERT_EQUAL_HEX32(f32_bits(want.loop[j].ki), f32_bits(h.loop[j].ki));
        TEST_ASSERT_EQUAL_HEX32(f32_bits(want.loop[j].kd), f32_bits(h.loop[j].kd));
        TEST_ASSERT_EQUAL_HEX32(f32_bits(want.loop[j].tau_d), f32_bits(h.loop[j].tau_d));
        TEST_ASSERT_EQUAL_HEX32(f32_bits(want.loop[j].e_max), f32_bits(h.loop[j].e_max));
    }
    for (uint32_t k = 0; k < 3u; k++)
    {
        TEST_ASSERT_EQUAL_INT16(g2_u0[k], scara_vtab_sample(golden2, &h, 0, k));
        TEST_ASSERT_EQUAL_INT16(g2_u1[k], scara_vtab_sample(golden2, &h, 1, k));
        TEST_ASSERT_EQUAL_INT16(g2_dq0[k], scara_vtab_dq(golden2, &h, 0, k));
        TEST_ASSERT_EQUAL_INT16(g2_dq1[k], scara_vtab_dq(golden2, &h, 1, k));
    }
    TEST_ASSERT_EQUAL_INT16(0, scara_vtab_dq(golden2, &h, 0, 3));
    TEST_ASSERT_EQUAL_INT16(0, scara_vtab_dq(golden2, &h, 2, 0));
    /* a version-1 table has no steps */
    scara_vtab_header_t h1;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_check(golden, sizeof golden, &h1));
    TEST_ASSERT_EQUAL_INT16(0, scara_vtab_dq(golden, &h1, 0, 0));
    TEST_ASSERT_EQUAL_UINT32(0u, h1.loop[0].q_lsb_p);
}

static void test_vtab_check_v2_ShouldRejectEverySingleBitFlip(void)
{
    scara_vtab_header_t h;
    for (size_t bit = 0; bit < 8u * sizeof golden2; bit++)
    {
        memcpy(work2, golden2, sizeof golden2);
        work2[bit / 8u] ^= (uint8_t)(1u << (bit % 8u));
        if (scara_vtab_check(work2, sizeof golden2, &h) == SCARA_OK)
        {
            TEST_FAIL_MESSAGE("a single bit flip was accepted");
        }
    }
}

static void test_vtab_check_v2_ShouldRejectTruncatedFiles(void)
{
    scara_vtab_header_t h;
    for (size_t len = 0; len < sizeof golden2; len++)
    {
        TEST_ASSERT_EQUAL_INT(SCARA_E_TRUNCATED, scara_vtab_check(golden2, len, &h));
    }
    memcpy(work2, golden2, sizeof golden2);
    work2[sizeof golden2] = 0;
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, scara_vtab_check(work2, sizeof golden2 + 1u, &h));
}

/* The header has its own CRC: a damaged field is SCARA_E_CRC even when the file CRC is right. */
static void test_vtab_check_v2_ShouldRejectAWrongHeaderCrc(void)
{
    scara_vtab_header_t h;
    memcpy(work2, golden2, sizeof golden2);
    work2[16] ^= 1u; /* period_ns */
    reseal(work2, sizeof golden2);
    TEST_ASSERT_EQUAL_INT(SCARA_E_CRC, scara_vtab_check(work2, sizeof golden2, &h));
    TEST_ASSERT_EQUAL_INT(SCARA_E_CRC, scara_vtab_header_decode_len(work2, 192u, &h));
}

/* The gap an audit found in the table fuzzer: the file CRC is right, a joint CRC is wrong. */
static void test_vtab_check_v2_ShouldRejectAWrongJointCrcUnderARightFileCrc(void)
{
    scara_vtab_header_t h;
    /* a record changed, header and file CRCs resealed, joint CRC left as it was */
    memcpy(work2, golden2, sizeof golden2);
    work2[192u + 4u] ^= 0x10u;
    reseal2(0);
    TEST_ASSERT_EQUAL_INT(SCARA_E_CRC, scara_vtab_check(work2, sizeof golden2, &h));
    /* a joint CRC field changed, header and file CRCs resealed */
    memcpy(work2, golden2, sizeof golden2);
    put_le(work2 + 32u + 4u, 0x12345678u, 4);
    reseal2(0);
    TEST_ASSERT_EQUAL_INT(SCARA_E_CRC, scara_vtab_check(work2, sizeof golden2, &h));
}

static void test_vtab_check_v2_ShouldRejectEachBadField(void)
{
    const unsigned s0 = 32u, s1 = 32u + 48u, s2 = 32u + 96u;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, check2_with_field(s0 + 44u, 0u, 1));            /* reseal is clean */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check2_with_field(6u, 64u, 2));           /* header_size */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check2_with_field(9u, 1u, 1));            /* sample_format */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check2_with_field(10u, 1u, 2));           /* flags */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check2_with_field(8u, 4u, 1));            /* n_joints */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check2_with_field(12u, 0u, 4));           /* n_samples */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check2_with_field(16u, 0u, 4));           /* period_ns */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check2_with_field(20u, 1u, 1));           /* reserved A */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check2_with_field(180u, 1u, 1));          /* reserved B */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check2_with_field(s2 + 20u, 1u, 1));      /* unused slot */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check2_with_field(s0 + 0u, 0u, 4));       /* lsb_uv 0 */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check2_with_field(s0 + 8u, 0x8000u, 2));  /* max_abs < 0 */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check2_with_field(s0 + 10u, 0x8000u, 2)); /* hold -32768 */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check2_with_field(s0 + 12u, 0u, 4));      /* u_sat 0 */
    /* the feed-forward must fit the loop's limit: 1500 mV > 1.499 V */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check2_with_field(s0 + 12u, 1499999u, 4));
    TEST_ASSERT_EQUAL_INT(SCARA_OK, check2_with_field(s0 + 12u, 1500000u, 4));
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check2_with_field(s1 + 12u, 519999u, 4));         /* hold 0.52 V */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check2_with_field(s0 + 16u, 0u, 4));              /* q_lsb 0 */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check2_with_field(s0 + 20u, 0x80000000u, 4));     /* q0 */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check2_with_field(s0 + 24u, f32_bits(-1.0f), 4)); /* kp */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check2_with_field(s0 + 28u, 0x7FC00000u, 4));     /* ki NaN */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check2_with_field(s0 + 32u, 0x7F800000u, 4));     /* kd inf */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check2_with_field(s0 + 36u, f32_bits(-1e-3f), 4));
    TEST_ASSERT_EQUAL_INT(SCARA_OK, check2_with_field(s0 + 24u, 0x80000000u, 4)); /* kp -0 ok */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check2_with_field(s0 + 40u, 0u, 4));    /* e_max 0 */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check2_with_field(s0 + 40u, 0x80000000u, 4));
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check2_with_field(s0 + 44u, 2u, 1)); /* safe_state */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check2_with_field(s0 + 45u, 1u, 1)); /* slot reserved */
    TEST_ASSERT_EQUAL_INT(SCARA_E_CAPACITY, check2_with_field(12u, SCARA_VTAB_MAX_SAMPLES + 1u, 4));
}

static void test_vtab_check_v2_ShouldRejectAPositionOutsideInt32(void)
{
    /* q0 = 2^31 - 1 - 99: joint 0's first step (+100) leaves the range */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, check2_with_field(32u + 20u, 2147483647u - 99u, 4));
    TEST_ASSERT_EQUAL_INT(SCARA_OK, check2_with_field(32u + 20u, 2147483647u - 300u, 4));
    /* joint 1 at q0 = -2^31 + 1 + 32767: its first step (-32768) reaches -2^31 */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT,
                          check2_with_field(32u + 48u + 20u, (uint32_t)(-2147483647 + 32767), 4));
}

static void test_vtab_check_v2_ShouldRejectASampleAboveMaxAbs(void)
{
    scara_vtab_header_t h;
    memcpy(work2, golden2, sizeof golden2);
    put_le(work2 + 192u + 4u, 1501u, 2); /* joint 0 sample 1 */
    reseal2(1);
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, scara_vtab_check(work2, sizeof golden2, &h));
    memcpy(work2, golden2, sizeof golden2);
    put_le(work2 + 192u + 12u + 4u, 0x8000u, 2); /* joint 1 sample 1: -32768 */
    reseal2(1);
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, scara_vtab_check(work2, sizeof golden2, &h));
}

static void test_vtab_header_decode_len_ShouldNeedTheWholeVersion2Header(void)
{
    scara_vtab_header_t h;
    ASSERT_EQUAL_SIZE(192, scara_vtab_header_size_needed(golden2, 6));
    ASSERT_EQUAL_SIZE(64, scara_vtab_header_size_needed(golden2, 5));
    ASSERT_EQUAL_SIZE(64, scara_vtab_header_size_needed(golden, sizeof golden));
    TEST_ASSERT_EQUAL_INT(SCARA_E_TRUNCATED, scara_vtab_header_decode(golden2, &h));
    TEST_ASSERT_EQUAL_INT(SCARA_E_TRUNCATED, scara_vtab_header_decode_len(golden2, 191u, &h));
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_header_decode_len(golden2, 192u, &h));
    TEST_ASSERT_EQUAL_UINT16(2, h.version);
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_header_decode_len(golden, 64u, &h));
    TEST_ASSERT_EQUAL_UINT16(1, h.version);
    uint8_t enc[192];
    scara_vtab_header_t g = golden2_header();
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_check(golden2, sizeof golden2, &g));
    scara_vtab_header_encode(&g, enc);
    TEST_ASSERT_EQUAL_HEX8_ARRAY(golden2, enc, 192);
}

static void test_vtab_blob_ShouldBeTheHeaderAndOneJointsRecords(void)
{
    uint8_t out[256];
    size_t len = 7;
    scara_vtab_header_t h;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_blob(golden2, sizeof golden2, 1, out, sizeof out, &len, &h));
    ASSERT_EQUAL_SIZE(192u + 12u, len);
    ASSERT_EQUAL_SIZE(len, scara_vtab_blob_size(&h));
    TEST_ASSERT_EQUAL_HEX8_ARRAY(golden2, out, 192);
    TEST_ASSERT_EQUAL_HEX8_ARRAY(golden2 + 204, out + 192, 12);
    TEST_ASSERT_EQUAL_HEX32(h.joint_crc[1], scara_crc32c(0u, out + 192, 12));
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_blob(golden, sizeof golden, 0, out, sizeof out, &len, NULL));
    ASSERT_EQUAL_SIZE(70, len);
    TEST_ASSERT_EQUAL_HEX8_ARRAY(golden, out, 70);
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG,
                          scara_vtab_blob(golden, sizeof golden, 2, out, sizeof out, &len, NULL));
    ASSERT_EQUAL_SIZE(0, len);
    TEST_ASSERT_EQUAL_INT(SCARA_E_CAPACITY,
                          scara_vtab_blob(golden2, sizeof golden2, 0, out, 203u, &len, NULL));
    TEST_ASSERT_EQUAL_INT(SCARA_E_TRUNCATED,
                          scara_vtab_blob(golden2, sizeof golden2 - 1u, 0, out, sizeof out, &len, NULL));
}

static void test_vtab_quantize_position_ShouldRoundToTheLsbAndRefuseOverflow(void)
{
    const double q[5] = {0.0, 1.5e-9, -1.5e-9, 2.4999e-9, -0.123456789};
    int32_t out[5] = {9, 9, 9, 9, 9};
    double err = -1.0;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_vtab_quantize_position(q, 5, 1000u, out, &err));
    TEST_ASSERT_EQUAL_INT32(0, out[0]);
    TEST_ASSERT_EQUAL_INT32(2, out[1]); /* 1.5 LSB: ties away from zero */
    TEST_ASSERT_EQUAL_INT32(-2, out[2]);
    TEST_ASSERT_EQUAL_INT32(2, out[3]);
    TEST_ASSERT_EQUAL_INT32(-123456789, out[4]);
    TEST_ASSERT_TRUE(err >= 0.0 && err <= 0.5e-9 * (1.0 + 1e-9));
    const double big[1] = {2.2}; /* 2.2e9 LSB of 1 nrad: beyond int32 */
    int32_t keep[1] = {7};
    TEST_ASSERT_EQUAL_INT(SCARA_E_RANGE, scara_vtab_quantize_position(big, 1, 1000u, keep, NULL));
    TEST_ASSERT_EQUAL_INT32(7, keep[0]);
    const double nan[1] = {NAN};
    TEST_ASSERT_EQUAL_INT(SCARA_E_NONFINITE, scara_vtab_quantize_position(nan, 1, 1000u, keep, NULL));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_vtab_quantize_position(q, 1, 0u, keep, NULL));
}

static void test_vtab_write_v2_ShouldRejectBadArgumentsOneAtATime(void)
{
    const int16_t *const u[] = {g2_u0, g2_u1};
    const int32_t *const q[] = {g2_q0, g2_q1};
    const int32_t *const q_missing[] = {g2_q0, NULL};
    uint8_t out[sizeof golden2];
    size_t len = 99;
    scara_vtab_header_t h = golden2_header();
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_vtab_write_v2(&h, u, NULL, out, sizeof out, &len));
    ASSERT_EQUAL_SIZE(0, len);
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_vtab_write_v2(&h, u, q_missing, out, sizeof out, &len));
    TEST_ASSERT_EQUAL_INT(SCARA_E_CAPACITY, scara_vtab_write_v2(&h, u, q, out, sizeof out - 1u, &len));
    h.loop[0].q_lsb_p = 0;
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_vtab_write_v2(&h, u, q, out, sizeof out, &len));
    h = golden2_header();
    h.loop[1].safe_state = 2;
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_vtab_write_v2(&h, u, q, out, sizeof out, &len));
    h = golden2_header();
    h.loop[0].kd = -1.0f;
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_vtab_write_v2(&h, u, q, out, sizeof out, &len));
    h = golden2_header();
    h.loop[0].tau_d = (float)NAN;
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_vtab_write_v2(&h, u, q, out, sizeof out, &len));
    h = golden2_header();
    h.loop[0].e_max = 0.0f;
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_vtab_write_v2(&h, u, q, out, sizeof out, &len));
    h = golden2_header();
    h.loop[0].u_sat_uv = 1499999u; /* below max_abs * lsb */
    TEST_ASSERT_EQUAL_INT(SCARA_E_RANGE, scara_vtab_write_v2(&h, u, q, out, sizeof out, &len));
    h = golden2_header();
    h.loop[1].u_hold = -32767 - 1;
    TEST_ASSERT_EQUAL_INT(SCARA_E_RANGE, scara_vtab_write_v2(&h, u, q, out, sizeof out, &len));
    h = golden2_header();
    const int32_t jump[3] = {500000 + 32768, 500300, 500300}; /* first step one past int16 */
    const int32_t *const q_jump[] = {jump, g2_q1};
    scara_vtab_header_t before = h;
    TEST_ASSERT_EQUAL_INT(SCARA_E_RANGE, scara_vtab_write_v2(&h, u, q_jump, out, sizeof out, &len));
    TEST_ASSERT_EQUAL_MEMORY(&before, &h, sizeof h);
    ASSERT_EQUAL_SIZE(0, len);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_crc32c_ShouldGiveTheCheckValueFor123456789);
    RUN_TEST(test_crc32c_ShouldMatchTheIscsiTestVectors);
    RUN_TEST(test_crc32c_ShouldMatchTheBitwiseDefinition);
    RUN_TEST(test_crc32c_ShouldChainAcrossSplits);
    RUN_TEST(test_crc32c_ShouldLeaveTheCrcUnchangedForNoBytes);
    RUN_TEST(test_crc32c_ShouldGiveTheResidueOverAWholeTable);
    RUN_TEST(test_vtab_file_size_ShouldFollowTheFormula);
    RUN_TEST(test_vtab_file_size_ShouldBeZeroForAnInvalidHeader);
    RUN_TEST(test_vtab_header_ShouldRoundTripThroughEncodeAndDecode);
    RUN_TEST(test_vtab_header_decode_ShouldRejectNullArguments);
    RUN_TEST(test_vtab_write_ShouldProduceTheGoldenBytes);
    RUN_TEST(test_vtab_check_ShouldAcceptTheGoldenTable);
    RUN_TEST(test_vtab_write_ThenCheck_ShouldRoundTripEverySample);
    RUN_TEST(test_vtab_write_ShouldWriteTheLargestTableAndNoLarger);
    RUN_TEST(test_vtab_check_ShouldRejectEverySingleBitFlip);
    RUN_TEST(test_vtab_check_ShouldRejectTruncatedFiles);
    RUN_TEST(test_vtab_check_ShouldRejectExtraBytes);
    RUN_TEST(test_vtab_check_ShouldRejectWrongMagic);
    RUN_TEST(test_vtab_check_ShouldRejectWrongVersion);
    RUN_TEST(test_vtab_check_ShouldRejectWrongHeaderSizeFormatOrFlags);
    RUN_TEST(test_vtab_check_ShouldRejectNonZeroReserved);
    RUN_TEST(test_vtab_check_ShouldRejectZeroPeriod);
    RUN_TEST(test_vtab_check_ShouldRejectTooManyJoints);
    RUN_TEST(test_vtab_check_ShouldRejectZeroSamples);
    RUN_TEST(test_vtab_check_ShouldRejectAZeroLsbOfAUsedJoint);
    RUN_TEST(test_vtab_check_ShouldRejectNonZeroUnusedJointSlots);
    RUN_TEST(test_vtab_check_ShouldRejectANegativeMaxAbs);
    RUN_TEST(test_vtab_check_ShouldRejectAWrongFileCrc);
    RUN_TEST(test_vtab_check_ShouldRejectAWrongJointCrc);
    RUN_TEST(test_vtab_check_ShouldRejectASampleAboveMaxAbs);
    RUN_TEST(test_vtab_check_ShouldRejectMinus32768);
    RUN_TEST(test_vtab_check_ShouldRejectNullArguments);
    RUN_TEST(test_vtab_check_ShouldLeaveTheHeaderAloneOnFailure);
    RUN_TEST(test_vtab_sample_ShouldReturnZeroOutsideTheTable);
    RUN_TEST(test_vtab_quantize_ShouldBoundErrorByHalfAnLsb);
    RUN_TEST(test_vtab_quantize_ShouldRoundHalfAwayFromZero);
    RUN_TEST(test_vtab_quantize_ShouldReportOutOfRange);
    RUN_TEST(test_vtab_quantize_ShouldRejectNaN);
    RUN_TEST(test_vtab_quantize_ShouldRejectBadArguments);
    RUN_TEST(test_vtab_write_ShouldRefuseTooSmallBuffer);
    RUN_TEST(test_vtab_write_ShouldRejectBadArgumentsOneAtATime);
    RUN_TEST(test_vtab_write_v2_ShouldProduceTheGoldenBytes);
    RUN_TEST(test_vtab_check_v2_ShouldAcceptTheGoldenTable);
    RUN_TEST(test_vtab_check_v2_ShouldRejectEverySingleBitFlip);
    RUN_TEST(test_vtab_check_v2_ShouldRejectTruncatedFiles);
    RUN_TEST(test_vtab_check_v2_ShouldRejectAWrongHeaderCrc);
    RUN_TEST(test_vtab_check_v2_ShouldRejectAWrongJointCrcUnderARightFileCrc);
    RUN_TEST(test_vtab_check_v2_ShouldRejectEachBadField);
    RUN_TEST(test_vtab_check_v2_ShouldRejectAPositionOutsideInt32);
    RUN_TEST(test_vtab_check_v2_ShouldRejectASampleAboveMaxAbs);
    RUN_TEST(test_vtab_header_decode_len_ShouldNeedTheWholeVersion2Header);
    RUN_TEST(test_vtab_blob_ShouldBeTheHeaderAndOneJointsRecords);
    RUN_TEST(test_vtab_quantize_position_ShouldRoundToTheLsbAndRefuseOverflow);
    RUN_TEST(test_vtab_write_v2_ShouldRejectBadArgumentsOneAtATime);
    return UNITY_END();
}
