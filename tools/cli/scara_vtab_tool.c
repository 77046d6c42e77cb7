/* scara-vtab-tool: inspect a voltage table (lib/vtab/README.md), embed it in firmware, or
 * export it as CSV.
 *
 *   scara-vtab-tool info TABLE.vtab
 *   scara-vtab-tool export-c TABLE.vtab -o OUT.h --name NAME
 *   scara-vtab-tool csv TABLE.vtab -o OUT.csv
 *
 * Exit status: 0 done; 1 usage or i/o error; 2 TABLE.vtab is not a valid table (one line
 * "TABLE.vtab: reason" on stderr). Outputs are written atomically (atomic_file.h): on any
 * failure nothing is left at OUT.
 */
#define _POSIX_C_SOURCE 200809L

#include <errno.h>
#include <inttypes.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "atomic_file.h"
#include "scara_crc32c.h"
#include "scara_status.h"
#include "scara_vtab.h"

#define EXIT_USAGE 1
#define EXIT_IO 1
#define EXIT_BAD_TABLE 2

static const char usage_text[] =
    "usage: scara-vtab-tool info TABLE.vtab\n"
    "       scara-vtab-tool export-c TABLE.vtab -o OUT.h --name NAME\n"
    "       scara-vtab-tool csv TABLE.vtab -o OUT.csv\n";

static int usage_error(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fputs("scara-vtab-tool: ", stderr);
    vfprintf(stderr, fmt, ap);
    fputs("\n", stderr);
    va_end(ap);
    fputs(usage_text, stderr);
    return EXIT_USAGE;
}

/* ---- a growing text buffer --------------------------------------------------------------- */

typedef struct
{
    char *p;
    size_t len;
    size_t cap;
    int failed; /* out of memory: later appends do nothing */
} text_t;

static void text_printf(text_t *t, const char *fmt, ...)
{
    if (t->failed)
    {
        return;
    }
    for (;;)
    {
        va_list ap;
        va_start(ap, fmt);
        size_t room = t->cap - t->len;
        int n = vsnprintf(t->p == NULL ? NULL : t->p + t->len, room, fmt, ap);
        va_end(ap);
        if (n < 0)
        {
            t->failed = 1;
            return;
        }
        if ((size_t)n < room)
        {
            t->len += (size_t)n;
            return;
        }
        size_t cap = t->cap == 0 ? 4096u : t->cap;
        while (cap - t->len <= (size_t)n)
        {
            cap *= 2u;
        }
        char *p = realloc(t->p, cap);
        if (p == NULL)
        {
            t->failed = 1;
            return;
        }
        t->p = p;
        t->cap = cap;
    }
}

/* ---- numbers printed exactly ------------------------------------------------------------- */

/* Room for any int64 as a fixed-point decimal: sign, 20 digits, point, NUL. */
#define FIXED_LEN 48

/* value / 10^decimals as a decimal string, exactly (no binary floating point on the way). */
static void format_fixed(char *out, size_t n, int64_t value, unsigned decimals)
{
    uint64_t scale = 1;
    for (unsigned i = 0; i < decimals; i++)
    {
        scale *= 10u;
    }
    uint64_t mag = value < 0 ? (uint64_t)(-(value + 1)) + 1u : (uint64_t)value;
    (void)snprintf(out, n, "%s%" PRIu64 ".%0*" PRIu64, value < 0 ? "-" : "", mag / scale,
                   (int)decimals, mag % scale);
}

/* Sample s of a joint with lsb_uv microvolts per LSB, in volts with 6 decimals. */
static void format_volts(char *out, size_t n, int16_t s, uint32_t lsb_uv)
{
    format_fixed(out, n, (int64_t)s * (int64_t)lsb_uv, 6);
}

/* ---- reading and explaining -------------------------------------------------------------- */

typedef struct
{
    uint8_t *buf;
    size_t len;
    scara_vtab_header_t h;
} table_t;

static uint32_t le32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
           ((uint32_t)p[3] << 24);
}

static unsigned le16(const uint8_t *p)
{
    return (unsigned)p[0] | ((unsigned)p[1] << 8);
}

/* The first malformed header field, in the order scara_vtab_header_decode checks them. */
static void header_fault(const uint8_t *b, char *out, size_t n)
{
    unsigned nj = b[8];
    const char *why = NULL;
    if (le16(b + 6) != SCARA_VTAB_HEADER_SIZE)
    {
        why = "header_size is not 64";
    }
    else if (b[9] != 1u)
    {
        why = "sample_format is not 1 (int16)";
    }
    else if (le16(b + 10) != 0u)
    {
        why = "flags are not zero";
    }
    else if (nj < 1u || nj > SCARA_VTAB_MAX_JOINTS)
    {
        why = "n_joints is not 1..3";
    }
    else if (le32(b + 12) == 0u)
    {
        why = "n_samples is zero";
    }
    else if (le32(b + 16) == 0u)
    {
        why = "period_ns is zero";
    }
    for (unsigned j = 0; why == NULL && j < SCARA_VTAB_MAX_JOINTS; j++)
    {
        uint32_t lsb = le32(b + 20u + 4u * j);
        uint32_t crc = le32(b + 32u + 4u * j);
        unsigned max_abs = le16(b + 44u + 2u * j);
        if (j < nj && (lsb == 0u || max_abs >= 0x8000u))
        {
            (void)snprintf(out, n, "malformed header: %s of joint %u",
                           lsb == 0u ? "zero lsb_uv" : "negative max_abs", j);
            return;
        }
        if (j >= nj && (lsb != 0u || crc != 0u || max_abs != 0u))
        {
            (void)snprintf(out, n, "malformed header: the slot of unused joint %u is not zero", j);
            return;
        }
    }
    (void)snprintf(out, n, "malformed header: %s",
                   why != NULL ? why : "reserved bytes 50..63 are not zero");
}

/* Name the first fault the reader found, in the order scara_vtab_check looks for it. */
static void explain(const uint8_t *b, size_t len, scara_status_t status, char *out, size_t n)
{
    scara_vtab_header_t h;
    int have_header = len >= SCARA_VTAB_HEADER_SIZE && scara_vtab_header_decode(b, &h) == SCARA_OK;
    size_t size = have_header ? scara_vtab_file_size(&h) : 0;
    switch (status)
    {
    case SCARA_E_TRUNCATED:
        if (!have_header)
        {
            (void)snprintf(out, n, "truncated: %zu bytes, shorter than the %u-byte header", len,
                           SCARA_VTAB_HEADER_SIZE);
        }
        else
        {
            (void)snprintf(out, n, "truncated: %zu bytes, the header says %zu", len, size);
        }
        return;
    case SCARA_E_VERSION:
        (void)snprintf(out, n, "unsupported version %u (this reader knows version %u)",
                       le16(b + 4), SCARA_VTAB_VERSION);
        return;
    case SCARA_E_CAPACITY:
        (void)snprintf(out, n, "%" PRIu32 " samples per joint, more than this build's maximum %u",
                       le32(b + 12), SCARA_VTAB_MAX_SAMPLES);
        return;
    case SCARA_E_CRC:
    {
        if (!have_header)
        {
            break;
        }
        uint32_t stored = le32(b + size - 4u);
        uint32_t computed = scara_crc32c(0u, b, size - 4u);
        if (stored != computed)
        {
            (void)snprintf(out, n,
                           "checksum mismatch: file CRC-32C is 0x%08" PRIX32
                           ", the table says 0x%08" PRIX32,
                           computed, stored);
            return;
        }
        for (unsigned j = 0; j < h.n_joints; j++)
        {
            computed = scara_crc32c(0u, b + 64u + 2u * (size_t)j * h.n_samples,
                                    2u * (size_t)h.n_samples);
            if (computed != h.joint_crc[j])
            {
                (void)snprintf(out, n,
                               "checksum mismatch: joint %u samples have CRC-32C 0x%08" PRIX32
                               ", the header says 0x%08" PRIX32,
                               j, computed, h.joint_crc[j]);
                return;
            }
        }
        break;
    }
    case SCARA_E_FORMAT:
    {
        if (len < 4u || memcmp(b, "VTAB", 4) != 0)
        {
            (void)snprintf(out, n, "not a voltage table (it does not start with \"VTAB\")");
            return;
        }
        if (!have_header)
        {
            header_fault(b, out, n);
            return;
        }
        if (len > size)
        {
            (void)snprintf(out, n, "%zu extra byte%s after the end of the table (%zu bytes)",
                           len - size, len - size == 1u ? "" : "s", size);
            return;
        }
        for (unsigned j = 0; j < h.n_joints; j++)
        {
            for (uint32_t k = 0; k < h.n_samples; k++)
            {
                int32_t s = scara_vtab_sample(b, &h, j, k);
                if ((s < 0 ? -s : s) > h.max_abs[j])
                {
                    (void)snprintf(out, n,
                                   "joint %u sample %" PRIu32 " is %" PRId32
                                   ", beyond max_abs %d",
                                   j, k, s, h.max_abs[j]);
                    return;
                }
            }
        }
        break;
    }
    case SCARA_OK:
    case SCARA_E_ARG:
    case SCARA_E_NONFINITE:
    case SCARA_E_UNREACHABLE:
    case SCARA_E_SINGULAR:
    case SCARA_E_PATH:
    case SCARA_E_RANGE:
    case SCARA_E_IO:
    case SCARA_E_INFEASIBLE:
    case SCARA_E_NOT_CONVERGED:
    case SCARA_E_INTERNAL:
    case SCARA_STATUS_LAST:
        break;
    }
    (void)snprintf(out, n, "%s", scara_status_str(status));
}

/* Read and check path. Returns 0, or the exit status after printing one line. */
static int load_table(const char *path, table_t *t)
{
    memset(t, 0, sizeof *t);
    FILE *f = fopen(path, "rb");
    if (f == NULL)
    {
        fprintf(stderr, "%s: cannot open: %s\n", path, strerror(errno));
        return EXIT_IO;
    }
    struct stat st;
    if (fstat(fileno(f), &st) != 0 || !S_ISREG(st.st_mode))
    {
        fprintf(stderr, "%s: not a regular file\n", path);
        fclose(f);
        return EXIT_IO;
    }
    scara_vtab_header_t largest;
    memset(&largest, 0, sizeof largest);
    largest.n_joints = SCARA_VTAB_MAX_JOINTS;
    largest.n_samples = SCARA_VTAB_MAX_SAMPLES;
    size_t max_size = scara_vtab_file_size(&largest);
    if ((uintmax_t)st.st_size > (uintmax_t)max_size)
    {
        fprintf(stderr, "%s: %jd bytes, larger than any table (at most %zu bytes)\n", path,
                (intmax_t)st.st_size, max_size);
        fclose(f);
        return EXIT_BAD_TABLE;
    }
    size_t len = (size_t)st.st_size;
    t->buf = malloc(len == 0 ? 1u : len);
    if (t->buf == NULL)
    {
        fprintf(stderr, "%s: out of memory\n", path);
        fclose(f);
        return EXIT_IO;
    }
    size_t got = fread(t->buf, 1, len, f);
    int read_failed = ferror(f) || got != len;
    fclose(f);
    if (read_failed)
    {
        fprintf(stderr, "%s: cannot read\n", path);
        free(t->buf);
        t->buf = NULL;
        return EXIT_IO;
    }
    t->len = len;
    scara_status_t status = scara_vtab_check(t->buf, len, &t->h);
    if (status != SCARA_OK)
    {
        char why[256];
        explain(t->buf, len, status, why, sizeof why);
        fprintf(stderr, "%s: %s\n", path, why);
        free(t->buf);
        t->buf = NULL;
        return EXIT_BAD_TABLE;
    }
    return 0;
}

static int save_text(const char *path, text_t *t)
{
    if (t->failed)
    {
        fprintf(stderr, "%s: out of memory\n", path);
        free(t->p);
        return EXIT_IO;
    }
    char err[512];
    int rc = atomic_write_file(path, t->p, t->len, err, sizeof err);
    free(t->p);
    if (rc != 0)
    {
        fprintf(stderr, "%s\n", err);
        return EXIT_IO;
    }
    return 0;
}

/* ---- commands ---------------------------------------------------------------------------- */

static int cmd_info(const char *path)
{
    table_t t;
    int rc = load_table(path, &t);
    if (rc != 0)
    {
        return rc;
    }
    const scara_vtab_header_t *h = &t.h;
    char duration[FIXED_LEN];
    format_fixed(duration, sizeof duration, (int64_t)((uint64_t)h->n_samples * h->period_ns),
                 9);
    printf("%s: voltage table version %u, %zu bytes\n", path, (unsigned)h->version, t.len);
    printf("  joints     %u\n", (unsigned)h->n_joints);
    printf("  samples    %" PRIu32 " per joint\n", h->n_samples);
    printf("  period     %" PRIu32 " ns (%.6g Hz)\n", h->period_ns, 1e9 / (double)h->period_ns);
    printf("  duration   %s s, then 0 V\n", duration);
    printf("  file CRC   0x%08" PRIX32 "\n", le32(t.buf + t.len - 4u));
    printf("  joint  lsb_uv      max_abs  min_V            max_V            CRC-32C\n");
    for (unsigned j = 0; j < h->n_joints; j++)
    {
        int16_t lo = INT16_MAX;
        int16_t hi = INT16_MIN;
        for (uint32_t k = 0; k < h->n_samples; k++)
        {
            int16_t s = scara_vtab_sample(t.buf, h, j, k);
            lo = s < lo ? s : lo;
            hi = s > hi ? s : hi;
        }
        char vlo[FIXED_LEN];
        char vhi[FIXED_LEN];
        format_volts(vlo, sizeof vlo, lo, h->lsb_uv[j]);
        format_volts(vhi, sizeof vhi, hi, h->lsb_uv[j]);
        printf("  %-5u  %-10" PRIu32 "  %-7d  %-15s  %-15s  0x%08" PRIX32 "\n", j, h->lsb_uv[j],
               h->max_abs[j], vlo, vhi, h->joint_crc[j]);
    }
    free(t.buf);
    return 0;
}

static int is_identifier(const char *s)
{
    if (s == NULL || !((s[0] >= 'A' && s[0] <= 'Z') || (s[0] >= 'a' && s[0] <= 'z') || s[0] == '_'))
    {
        return 0;
    }
    for (const char *p = s; *p != '\0'; p++)
    {
        char c = *p;
        if (!((c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') ||
              c == '_'))
        {
            return 0;
        }
    }
    return strlen(s) <= 200u;
}

static void upper(char *dst, const char *src)
{
    for (; *src != '\0'; src++, dst++)
    {
        *dst = (*src >= 'a' && *src <= 'z') ? (char)(*src - 'a' + 'A') : *src;
    }
    *dst = '\0';
}

static int cmd_export_c(const char *path, const char *out, const char *name)
{
    table_t t;
    int rc = load_table(path, &t);
    if (rc != 0)
    {
        return rc;
    }
    const scara_vtab_header_t *h = &t.h;
    char macro[256];
    upper(macro, name);
    text_t s = {NULL, 0, 0, 0};
    text_printf(&s,
                "/* %s.h: generated by scara-vtab-tool export-c; do not edit.\n"
                " * The voltage table %s: ",
                name, path);
    text_printf(&s,
                "%u joint(s) x %" PRIu32 " samples, period %" PRIu32
                " ns, file CRC-32C 0x%08" PRIX32 ".\n",
                (unsigned)h->n_joints, h->n_samples, h->period_ns, le32(t.buf + t.len - 4u));
    text_printf(&s, " * Format: lib/vtab/README.md. Check it with scara_vtab_check() before use.\n"
                    " * Defines a static array: include this header in one .c file only.\n"
                    " */\n");
    text_printf(&s, "#ifndef %s_H\n#define %s_H\n\n#include <stdint.h>\n\n", macro, macro);
    text_printf(&s, "#define %s_SIZE %zuu\n\n", macro, t.len);
    text_printf(&s, "static const uint8_t %s[%s_SIZE] = {\n", name, macro);
    for (size_t i = 0; i < t.len; i++)
    {
        text_printf(&s, "%s0x%02X,%s", i % 12u == 0 ? "    " : "", t.buf[i],
                    (i % 12u == 11u || i + 1u == t.len) ? "\n" : " ");
    }
    text_printf(&s, "};\n\n#endif /* %s_H */\n", macro);
    free(t.buf);
    return save_text(out, &s);
}

static int cmd_csv(const char *path, const char *out)
{
    table_t t;
    int rc = load_table(path, &t);
    if (rc != 0)
    {
        return rc;
    }
    const scara_vtab_header_t *h = &t.h;
    text_t s = {NULL, 0, 0, 0};
    text_printf(&s, "t_s");
    for (unsigned j = 0; j < h->n_joints; j++)
    {
        text_printf(&s, ",u%u_V", j);
    }
    text_printf(&s, "\n");
    for (uint32_t k = 0; k < h->n_samples && !s.failed; k++)
    {
        char field[FIXED_LEN];
        format_fixed(field, sizeof field, (int64_t)((uint64_t)k * h->period_ns), 9);
        text_printf(&s, "%s", field);
        for (unsigned j = 0; j < h->n_joints; j++)
        {
            format_volts(field, sizeof field, scara_vtab_sample(t.buf, h, j, k), h->lsb_uv[j]);
            text_printf(&s, ",%s", field);
        }
        text_printf(&s, "\n");
    }
    free(t.buf);
    return save_text(out, &s);
}

/* ---- main -------------------------------------------------------------------------------- */

int main(int argc, char **argv)
{
    if (argc >= 2 && (strcmp(argv[1], "-h") == 0 || strcmp(argv[1], "--help") == 0))
    {
        fputs(usage_text, stdout);
        return 0;
    }
    if (argc < 3)
    {
        return usage_error("missing %s", argc < 2 ? "command" : "TABLE.vtab");
    }
    const char *cmd = argv[1];
    const char *table = NULL;
    const char *out = NULL;
    const char *name = NULL;
    for (int i = 2; i < argc; i++)
    {
        const char *a = argv[i];
        if (strcmp(a, "-o") == 0 || strcmp(a, "--name") == 0)
        {
            if (i + 1 >= argc)
            {
                return usage_error("%s needs a value", a);
            }
            if (a[1] == 'o')
            {
                out = argv[++i];
            }
            else
            {
                name = argv[++i];
            }
        }
        else if (a[0] == '-' && a[1] != '\0')
        {
            return usage_error("unknown option %s", a);
        }
        else if (table == NULL)
        {
            table = a;
        }
        else
        {
            return usage_error("unexpected argument %s", a);
        }
    }
    if (table == NULL)
    {
        return usage_error("missing TABLE.vtab");
    }
    if (strcmp(cmd, "info") == 0)
    {
        if (out != NULL || name != NULL)
        {
            return usage_error("info takes no -o or --name");
        }
        return cmd_info(table);
    }
    if (strcmp(cmd, "export-c") == 0)
    {
        if (out == NULL || name == NULL)
        {
            return usage_error("export-c needs -o OUT.h and --name NAME");
        }
        if (!is_identifier(name))
        {
            return usage_error("--name %s is not a C identifier", name);
        }
        return cmd_export_c(table, out, name);
    }
    if (strcmp(cmd, "csv") == 0)
    {
        if (out == NULL || name != NULL)
        {
            return usage_error("csv needs -o OUT.csv (and no --name)");
        }
        return cmd_csv(table, out);
    }
    return usage_error("unknown command %s", cmd);
}
