/* scara-vtab-tool: inspect a voltage table (lib/vtab/README.md), embed it in firmware, or
 * export it as CSV.
 *
 *   scara-vtab-tool info TABLE.vtab
 *   scara-vtab-tool export-c TABLE.vtab -o OUT.h --name NAME
 *   scara-vtab-tool csv TABLE.vtab -o OUT.csv
 *
 * Exit codes (cli_exit.h): 0 done, 1 usage, 2 TABLE.vtab is not a valid table (one line
 * "TABLE.vtab: reason" on stderr), 6 a file could not be read or written. Outputs follow
 * cli.h: replaced whole or not at all, special files written into, "-o -" for stdout.
 * Joints are numbered from 1 in every message and column.
 */
#define _POSIX_C_SOURCE 200809L

#include <errno.h>
#include <inttypes.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "cli.h"
#include "scara_crc32c.h"
#include "scara_status.h"
#include "scara_vtab.h"

#define PROG "scara-vtab-tool"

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
    (void)snprintf(out, n, "%s%" PRIu64 ".%0*" PRIu64, value < 0 ? "-" : "", mag / scale, (int)decimals,
                   mag % scale);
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
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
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
                           lsb == 0u ? "zero lsb_uv" : "negative max_abs", j + 1u);
            return;
        }
        if (j >= nj && (lsb != 0u || crc != 0u || max_abs != 0u))
        {
            (void)snprintf(out, n, "malformed header: the slot of unused joint %u is not zero", j + 1u);
            return;
        }
    }
    (void)snprintf(out, n, "malformed header: %s", why != NULL ? why : "reserved bytes 50..63 are not zero");
}

/* Name the first fault the reader found, in the order scara_vtab_check looks for it. */
static void explain(const uint8_t *b, size_t len, scara_status_t status, char *out, size_t n)
{
    scara_vtab_header_t h;
    int have_header = scara_vtab_header_decode_len(b, len, &h) == SCARA_OK;
    size_t size = have_header ? scara_vtab_file_size(&h) : 0;
    const int v2 = len >= 6u && le16(b + 4) == SCARA_VTAB_VERSION_2;
    switch (status)
    {
    case SCARA_E_TRUNCATED:
        if (!have_header)
        {
            (void)snprintf(out, n, "truncated: %zu bytes, shorter than the %u-byte header", len,
                           v2 ? SCARA_VTAB_V2_HEADER_SIZE : SCARA_VTAB_HEADER_SIZE);
        }
        else
        {
            (void)snprintf(out, n, "truncated: %zu bytes, the header says %zu", len, size);
        }
        return;
    case SCARA_E_VERSION:
        (void)snprintf(out, n, "unsupported version %u (this reader knows versions %u and %u)", le16(b + 4),
                       SCARA_VTAB_VERSION, SCARA_VTAB_VERSION_2);
        return;
    case SCARA_E_CAPACITY:
        (void)snprintf(out, n, "%" PRIu32 " samples per joint, more than this build's maximum %u",
                       le32(b + 12), SCARA_VTAB_MAX_SAMPLES);
        return;
    case SCARA_E_CRC:
    {
        if (!have_header)
        {
            if (v2 && len >= SCARA_VTAB_V2_HEADER_SIZE)
            {
                (void)snprintf(out, n,
                               "checksum mismatch: header CRC-32C is 0x%08" PRIX32
                               ", the header says 0x%08" PRIX32,
                               scara_crc32c(0u, b, 188u), le32(b + 188));
                return;
            }
            break;
        }
        uint32_t stored = le32(b + size - 4u);
        uint32_t computed = scara_crc32c(0u, b, size - 4u);
        if (stored != computed)
        {
            (void)snprintf(out, n,
                           "checksum mismatch: file CRC-32C is 0x%08" PRIX32 ", the table says 0x%08" PRIX32,
                           computed, stored);
            return;
        }
        for (unsigned j = 0; j < h.n_joints; j++)
        {
            computed = scara_crc32c(0u, b + scara_vtab_joint_offset(&h, j), scara_vtab_joint_bytes(&h));
            if (computed != h.joint_crc[j])
            {
                (void)snprintf(out, n,
                               "checksum mismatch: joint %u samples have CRC-32C 0x%08" PRIX32
                               ", the header says 0x%08" PRIX32,
                               j + 1u, computed, h.joint_crc[j]);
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
        if (!have_header && v2)
        {
            (void)snprintf(out, n, "malformed version-2 header (lib/vtab/README.md, rules 7v-10v)");
            return;
        }
        if (!have_header)
        {
            header_fault(b, out, n);
            return;
        }
        if (len > size)
        {
            (void)snprintf(out, n, "%zu extra byte%s after the end of the table (%zu bytes)", len - size,
                           len - size == 1u ? "" : "s", size);
            return;
        }
        for (unsigned j = 0; j < h.n_joints; j++)
        {
            for (uint32_t k = 0; k < h.n_samples; k++)
            {
                int32_t s = scara_vtab_sample(b, &h, j, k);
                if ((s < 0 ? -s : s) > h.max_abs[j])
                {
                    (void)snprintf(out, n, "joint %u sample %" PRIu32 " is %" PRId32 ", beyond max_abs %d",
                                   j + 1u, k, s, h.max_abs[j]);
                    return;
                }
            }
        }
        if (v2)
        {
            (void)snprintf(out, n, "a position reference leaves the int32 range");
            return;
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
        return CLI_IO;
    }
    struct stat st;
    if (fstat(fileno(f), &st) != 0 || !S_ISREG(st.st_mode))
    {
        fprintf(stderr, "%s: not a regular file\n", path);
        fclose(f);
        return CLI_IO;
    }
    scara_vtab_header_t largest;
    memset(&largest, 0, sizeof largest);
    largest.version = SCARA_VTAB_VERSION_2;
    largest.n_joints = SCARA_VTAB_MAX_JOINTS;
    largest.n_samples = SCARA_VTAB_MAX_SAMPLES;
    size_t max_size = scara_vtab_file_size(&largest);
    if ((uintmax_t)st.st_size > (uintmax_t)max_size)
    {
        fprintf(stderr, "%s: %jd bytes, larger than any table (at most %zu bytes)\n", path,
                (intmax_t)st.st_size, max_size);
        fclose(f);
        return CLI_INVALID_INPUT;
    }
    size_t len = (size_t)st.st_size;
    t->buf = malloc(len == 0 ? 1u : len);
    if (t->buf == NULL)
    {
        fprintf(stderr, "%s: out of memory\n", path);
        fclose(f);
        return CLI_INTERNAL;
    }
    size_t got = fread(t->buf, 1, len, f);
    int read_failed = ferror(f) || got != len;
    fclose(f);
    if (read_failed)
    {
        fprintf(stderr, "%s: cannot read\n", path);
        free(t->buf);
        t->buf = NULL;
        return CLI_IO;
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
        return CLI_INVALID_INPUT;
    }
    return 0;
}

static int save_text(const char *path, cli_buf_t *t)
{
    int rc = CLI_OK;
    if (t->failed)
    {
        cli_error(PROG, "%s: out of memory", path);
        rc = CLI_INTERNAL;
    }
    else
    {
        rc = cli_write_file(PROG, path, t->p, t->len);
    }
    cli_buf_free(t);
    return rc;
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
    format_fixed(duration, sizeof duration, (int64_t)((uint64_t)h->n_samples * h->period_ns), 9);
    printf("%s: voltage table version %u, %zu bytes\n", path, (unsigned)h->version, t.len);
    printf("  joints     %u\n", (unsigned)h->n_joints);
    printf("  samples    %" PRIu32 " per joint\n", h->n_samples);
    printf("  period     %" PRIu32 " ns (%.6g Hz)\n", h->period_ns, 1e9 / (double)h->period_ns);
    printf("  duration   %s s, then %s\n", duration,
           h->version == SCARA_VTAB_VERSION_2 ? "the last reference held (closed loop)" : "0 V");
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
        printf("  %-5u  %-10" PRIu32 "  %-7d  %-15s  %-15s  0x%08" PRIX32 "\n", j + 1u, h->lsb_uv[j],
               h->max_abs[j], vlo, vhi, h->joint_crc[j]);
    }
    if (h->version == SCARA_VTAB_VERSION_2)
    {
        printf("  header CRC 0x%08" PRIX32 "\n", h->header_crc);
        printf("  joint  q_lsb_p     q0           kp          ki          kd          tau_d_s     "
               "e_max       u_sat_V     u_hold_V    safe\n");
        for (unsigned j = 0; j < h->n_joints; j++)
        {
            const scara_vtab_loop_t *l = &h->loop[j];
            char sat[FIXED_LEN];
            char hold[FIXED_LEN];
            format_fixed(sat, sizeof sat, (int64_t)l->u_sat_uv, 6);
            format_volts(hold, sizeof hold, l->u_hold, h->lsb_uv[j]);
            printf("  %-5u  %-10" PRIu32 "  %-11" PRId32 "  %-10.6g  %-10.6g  %-10.6g  %-10.6g  "
                   "%-10.6g  %-10s  %-10s  %s\n",
                   j + 1u, l->q_lsb_p, l->q0, (double)l->kp, (double)l->ki, (double)l->kd, (double)l->tau_d,
                   (double)l->e_max, sat, hold, l->safe_state == SCARA_VTAB_SAFE_HOLD ? "hold" : "coast");
        }
    }
    free(t.buf);
    return 0;
}

/* The C keywords of C11 and C23: a table name must not be one. */
static const char *const c_keywords[] = {
    "alignas",       "alignof",  "auto",     "bool",         "break",  "case",    "char",   "const",
    "constexpr",     "continue", "default",  "do",           "double", "else",    "enum",   "extern",
    "false",         "float",    "for",      "goto",         "if",     "inline",  "int",    "long",
    "nullptr",       "register", "restrict", "return",       "short",  "signed",  "sizeof", "static",
    "static_assert", "struct",   "switch",   "thread_local", "true",   "typedef", "typeof", "typeof_unqual",
    "union",         "unsigned", "void",     "volatile",     "while",  NULL};

/* NULL if name can be the table's array in the generated header, else why not. Besides the
 * keywords this refuses what the header's own context reserves: a leading underscore (the
 * implementation's, and every _Keyword), a "_t" suffix (POSIX types, e.g. uint8_t of
 * <stdint.h>), names without a lowercase letter (the macro style of <stdint.h>: INT8_MAX), main. */
static const char *identifier_fault(const char *s)
{
    static const char not_ident[] = "is not a C identifier (a letter first, then letters, digits or _)";
    if (!((s[0] >= 'A' && s[0] <= 'Z') || (s[0] >= 'a' && s[0] <= 'z') || s[0] == '_'))
    {
        return not_ident;
    }
    int lower = 0;
    for (const char *p = s; *p != '\0'; p++)
    {
        char c = *p;
        if (!((c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_'))
        {
            return not_ident;
        }
        lower |= c >= 'a' && c <= 'z';
    }
    size_t n = strlen(s);
    if (n > 200u)
    {
        return "is longer than 200 characters";
    }
    for (const char *const *k = c_keywords; *k != NULL; k++)
    {
        if (strcmp(s, *k) == 0)
        {
            return "is a C keyword";
        }
    }
    if (s[0] == '_')
    {
        return "starts with an underscore (reserved for the C implementation)";
    }
    if (n >= 2u && strcmp(s + n - 2u, "_t") == 0)
    {
        return "ends in _t (reserved for types, e.g. uint8_t of <stdint.h>)";
    }
    if (!lower)
    {
        return "has no lowercase letter (the macro names of <stdint.h> look like that)";
    }
    if (strcmp(s, "main") == 0)
    {
        return "is main (the program's entry point)";
    }
    return NULL;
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
    cli_buf_t s = CLI_BUF_INIT;
    cli_buf_printf(&s,
                   "/* %s.h: generated by scara-vtab-tool export-c; do not edit.\n"
                   " * The voltage table %s: ",
                   name, path);
    cli_buf_printf(
        &s, "%u joint(s) x %" PRIu32 " samples, period %" PRIu32 " ns, file CRC-32C 0x%08" PRIX32 ".\n",
        (unsigned)h->n_joints, h->n_samples, h->period_ns, le32(t.buf + t.len - 4u));
    cli_buf_printf(&s, " * Format: lib/vtab/README.md. Check it with scara_vtab_check() before use.\n"
                       " * Defines a static array: include this header in one .c file only.\n"
                       " */\n");
    cli_buf_printf(&s, "#ifndef %s_H\n#define %s_H\n\n#include <stdint.h>\n\n", macro, macro);
    cli_buf_printf(&s, "#define %s_SIZE %zuu\n\n", macro, t.len);
    cli_buf_printf(&s, "static const uint8_t %s[%s_SIZE] = {\n", name, macro);
    for (size_t i = 0; i < t.len; i++)
    {
        cli_buf_printf(&s, "%s0x%02X,%s", i % 12u == 0 ? "    " : "", t.buf[i],
                       (i % 12u == 11u || i + 1u == t.len) ? "\n" : " ");
    }
    cli_buf_printf(&s, "};\n\n#endif /* %s_H */\n", macro);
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
    cli_buf_t s = CLI_BUF_INIT;
    cli_buf_printf(&s, "t_s");
    const int v2 = h->version == SCARA_VTAB_VERSION_2;
    for (unsigned j = 0; j < h->n_joints; j++)
    {
        cli_buf_printf(&s, ",U%u_V", j + 1u); /* cli.h's header style: quantity, joint, unit */
    }
    /* version 2: q_ref[k], the reference at the end of sample k's interval, exact decimals of
     * q LSB * 1e-12 (rad, or m on a prismatic joint: the unit is the joint's) */
    for (unsigned j = 0; v2 && j < h->n_joints; j++)
    {
        cli_buf_printf(&s, ",qref%u", j + 1u);
    }
    cli_buf_printf(&s, "\n");
    int64_t q[SCARA_VTAB_MAX_JOINTS];
    for (unsigned j = 0; j < SCARA_VTAB_MAX_JOINTS; j++)
    {
        q[j] = h->loop[j].q0;
    }
    for (uint32_t k = 0; k < h->n_samples && !s.failed; k++)
    {
        char field[FIXED_LEN];
        format_fixed(field, sizeof field, (int64_t)((uint64_t)k * h->period_ns), 9);
        cli_buf_printf(&s, "%s", field);
        for (unsigned j = 0; j < h->n_joints; j++)
        {
            format_volts(field, sizeof field, scara_vtab_sample(t.buf, h, j, k), h->lsb_uv[j]);
            cli_buf_printf(&s, ",%s", field);
        }
        for (unsigned j = 0; v2 && j < h->n_joints; j++)
        {
            q[j] += scara_vtab_dq(t.buf, h, j, k);
            format_fixed(field, sizeof field, q[j] * (int64_t)h->loop[j].q_lsb_p, 12);
            cli_buf_printf(&s, ",%s", field);
        }
        cli_buf_printf(&s, "\n");
    }
    free(t.buf);
    return save_text(out, &s);
}

/* ---- main -------------------------------------------------------------------------------- */

static const char *const operands[] = {"COMMAND", "TABLE.vtab"};
static const int exit_codes[] = {CLI_OK, CLI_USAGE, CLI_INVALID_INPUT, CLI_IO, CLI_INTERNAL, -1};

typedef struct
{
    const char *out, *name; /* -o, --name */
} args_t;

static int run(void *ctx, char **ops, int n_ops)
{
    (void)n_ops; /* two: the spec says so */
    const args_t *arg = ctx;
    const char *out = arg->out, *name = arg->name;
    const char *cmd = ops[0], *table = ops[1];
    if (strcmp(cmd, "info") == 0)
    {
        if (out != NULL || name != NULL)
        {
            cli_error(PROG, "info takes no -o or --name");
            return CLI_USAGE;
        }
        return cmd_info(table);
    }
    if (strcmp(cmd, "export-c") == 0)
    {
        if (out == NULL || name == NULL)
        {
            cli_error(PROG, "export-c: missing %s", out == NULL ? "-o OUT.h" : "--name NAME");
            return CLI_USAGE;
        }
        const char *why = identifier_fault(name);
        if (why != NULL)
        {
            cli_error(PROG, "--name: '%s' %s", name, why);
            return CLI_USAGE;
        }
        return cmd_export_c(table, out, name);
    }
    if (strcmp(cmd, "csv") == 0)
    {
        if (out == NULL || name != NULL)
        {
            cli_error(PROG, "%s", out == NULL ? "csv: missing -o OUT.csv" : "csv takes no --name");
            return CLI_USAGE;
        }
        return cmd_csv(table, out);
    }
    cli_error(PROG, "unknown command '%s' (info, export-c or csv)", cmd);
    return CLI_USAGE;
}

int main(int argc, char **argv)
{
    args_t arg = {NULL, NULL};
    const cli_opt_t opts[] = {
        {"output", 'o', CLI_ARG_STRING, "OUT", "export-c, csv: the file to write (- for stdout)", &arg.out, 0,
         0, 0, NULL, 0, NULL},
        {"name", 0, CLI_ARG_STRING, "NAME", "export-c: the array's name (a C identifier)", &arg.name, 0, 0, 0,
         NULL, 0, NULL},
    };
    const cli_spec_t spec = {
        PROG,
        "info TABLE.vtab\n"
        "       " PROG " export-c TABLE.vtab -o OUT.h --name NAME\n"
        "       " PROG " csv TABLE.vtab -o OUT.csv",
        "info      the header, per-joint volts and CRCs on stdout\n"
        "export-c  a C header with the file's bytes as static const uint8_t NAME[NAME_SIZE]\n"
        "csv       one row per sample: t_s,U1_V,U2_V,... (exact decimal renderings)\n"
        "Outputs are replaced whole or not at all (tools/cli/cli.h). Format: lib/vtab/README.md.\n",
        opts,
        sizeof opts / sizeof opts[0],
        operands,
        2,
        2,
        exit_codes};
    return cli_main(&spec, argc, argv, run, &arg);
}
