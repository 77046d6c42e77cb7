/* cli.c: the command-line layer (cli.h): arguments, exit codes, output sets, text buffers. */
#define _GNU_SOURCE /* getopt_long, optind = 0 (full re-initialisation), O_NOCTTY */

#include "cli.h"

#include "atomic_file.h"

#include <errno.h>
#include <fcntl.h>
#include <getopt.h>
#include <limits.h>
#include <math.h>
#include <signal.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

/* ---- exit codes -------------------------------------------------------------------------- */

const char *cli_exit_str(int code)
{
    switch (code)
    {
    case CLI_OK:
        return "done";
    case CLI_USAGE:
        return "bad command line (unknown option, missing or malformed argument)";
    case CLI_INVALID_INPUT:
        return "an input file is invalid (task or table: the message names the field)";
    case CLI_REFUSED_PATH:
        return "path refused: unreachable or too close to a singularity";
    case CLI_INFEASIBLE:
        return "infeasible: no motion along the path satisfies the limits";
    case CLI_NOT_CONVERGED:
        return "not converged: no result that passes the checks";
    case CLI_IO:
        return "a file could not be read or written (nothing was replaced)";
    case CLI_CHECK_FAILED:
        return "the result was written but fails its check";
    case CLI_NO_NODE:
        return "a CAN node did not answer or speaks another protocol version";
    case CLI_TIMEOUT:
        return "a protocol step timed out";
    case CLI_BUS:
        return "CAN interface or bus error";
    case CLI_REJECTED:
        return "a drive rejected the table or a run step";
    case CLI_FAULT:
        return "a drive reported a fault, or the run was aborted";
    case CLI_MISMATCH:
        return "what was played differs from the table (CRC mismatch)";
    case CLI_INTERNAL:
        return "internal error (out of memory, a library failed)";
    case CLI_INTERRUPTED:
        return "interrupted (SIGINT or SIGTERM)";
    default:
        return "unknown exit code";
    }
}

cli_exit_t cli_exit_from_status(scara_status_t status)
{
    switch (status)
    {
    case SCARA_OK:
        return CLI_OK;
    case SCARA_E_UNREACHABLE:
    case SCARA_E_SINGULAR:
    case SCARA_E_PATH:
        return CLI_REFUSED_PATH;
    case SCARA_E_INFEASIBLE:
        return CLI_INFEASIBLE;
    case SCARA_E_NOT_CONVERGED:
        return CLI_NOT_CONVERGED;
    case SCARA_E_IO:
        return CLI_IO;
    case SCARA_E_ARG:
    case SCARA_E_NONFINITE:
    case SCARA_E_CAPACITY:
    case SCARA_E_FORMAT:
    case SCARA_E_VERSION:
    case SCARA_E_TRUNCATED:
    case SCARA_E_CRC:
    case SCARA_E_RANGE:
        return CLI_INVALID_INPUT;
    case SCARA_E_INTERNAL:
    case SCARA_STATUS_LAST:
        break;
    }
    return CLI_INTERNAL;
}

void cli_print_exit_codes(FILE *f, const int *codes)
{
    fputs("exit codes:\n", f);
    for (const int *c = codes; c != NULL && *c >= 0; ++c)
    {
        fprintf(f, "  %-4d %s\n", *c, cli_exit_str(*c));
    }
}

void cli_error(const char *prog, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "%s: ", prog);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
}

/* ---- numbers ----------------------------------------------------------------------------- */

int cli_parse_long(const char *text, long min, long max, long *out)
{
    if (text == NULL)
    {
        return -1;
    }
    const char *p = text + (text[0] == '+' || text[0] == '-');
    if (*p < '0' || *p > '9') /* refuses "", " 5", "0x" forms strtol would take */
    {
        return -1;
    }
    char *end = NULL;
    errno = 0;
    long v = strtol(text, &end, 10);
    if (errno == ERANGE || *end != '\0' || v < min || v > max)
    {
        return -1;
    }
    *out = v;
    return 0;
}

int cli_parse_real(const char *text, double min, double max, int min_open, double *out)
{
    if (text == NULL)
    {
        return -1;
    }
    const char *p = text + (text[0] == '+' || text[0] == '-');
    /* a digit or a point first: refuses "", " 1", "inf", "nan" and hex floats */
    if (!((*p >= '0' && *p <= '9') || (*p == '.' && p[1] >= '0' && p[1] <= '9')) ||
        (p[0] == '0' && (p[1] == 'x' || p[1] == 'X')))
    {
        return -1;
    }
    char *end = NULL;
    errno = 0;
    double v = strtod(text, &end);
    /* ERANGE: overflow ("1e999") or underflow ("1e-999"): neither is the number written */
    if (errno == ERANGE || *end != '\0' || !isfinite(v) || v < min || v > max || (min_open && v == min))
    {
        return -1;
    }
    *out = v;
    return 0;
}

/* ---- arguments --------------------------------------------------------------------------- */

#define MAX_OPTS    48
#define HELP_COLUMN 28

static void opt_label(const cli_opt_t *o, char *buf, size_t n)
{
    if (o->name != NULL)
    {
        (void)snprintf(buf, n, "--%s", o->name);
    }
    else
    {
        (void)snprintf(buf, n, "-%c", o->short_name);
    }
}

/* "10..200000", "(0, 1e+06]", "> 0", ">= 0.5" */
static void range_text(const cli_opt_t *o, char *buf, size_t n)
{
    if (o->kind == CLI_ARG_REAL)
    {
        if (isinf(o->max))
        {
            (void)snprintf(buf, n, "%s %g", o->min_open ? ">" : ">=", o->min);
        }
        else
        {
            (void)snprintf(buf, n, "%s%g, %g]", o->min_open ? "(" : "[", o->min, o->max);
        }
        return;
    }
    (void)snprintf(buf, n, "%ld..%ld", (long)o->min, (long)o->max);
}

static void choices_text(const cli_opt_t *o, char *buf, size_t n)
{
    size_t len = 0;
    buf[0] = '\0';
    for (const char *const *c = o->choices; c != NULL && *c != NULL && len < n; ++c)
    {
        int k = snprintf(buf + len, n - len, "%s%s", c == o->choices ? "" : ", ", *c);
        len += k > 0 ? (size_t)k : 0u;
    }
}

static void print_help(const cli_spec_t *s, FILE *f)
{
    fprintf(f, "usage: %s %s\n", s->prog, s->synopsis);
    if (s->description != NULL && s->description[0] != '\0')
    {
        fprintf(f, "\n%s", s->description);
        if (s->description[strlen(s->description) - 1] != '\n')
        {
            fputc('\n', f);
        }
    }
    fputs("\noptions:\n", f);
    for (unsigned i = 0; i <= s->n_opts; ++i)
    {
        static const cli_opt_t help = {
            "help", 'h', CLI_ARG_FLAG, NULL, "print this help and exit", NULL, 0, 0, 0, NULL, 0, NULL};
        const cli_opt_t *o = i < s->n_opts ? &s->opts[i] : &help;
        char left[96], extra[160] = "";
        int k = snprintf(left, sizeof left, "  %s%c%s%s%s%s%s", o->short_name ? "-" : " ",
                         o->short_name ? o->short_name : ' ', o->short_name && o->name ? "," : " ",
                         o->name ? " --" : "", o->name ? o->name : "", o->metavar ? " " : "",
                         o->metavar ? o->metavar : "");
        if (o->kind == CLI_ARG_INT || o->kind == CLI_ARG_REAL)
        {
            char r[64];
            range_text(o, r, sizeof r);
            (void)snprintf(extra, sizeof extra, " (%s%s)", o->kind == CLI_ARG_INT ? "whole number " : "", r);
        }
        else if (o->kind == CLI_ARG_LIST)
        {
            char r[64];
            range_text(o, r, sizeof r);
            const cli_list_t *l = o->value;
            (void)snprintf(extra, sizeof extra, " (up to %u%s, each %s)", l != NULL ? l->max_n : 0u,
                           l != NULL && l->unique ? " distinct" : "", r);
        }
        else if (o->kind == CLI_ARG_CHOICE)
        {
            char c[128];
            choices_text(o, c, sizeof c);
            (void)snprintf(extra, sizeof extra, " (%s)", c);
        }
        fputs(left, f);
        int pad = k < HELP_COLUMN ? HELP_COLUMN - k : 1;
        if (k >= HELP_COLUMN)
        {
            fprintf(f, "\n");
            pad = HELP_COLUMN;
        }
        /* the help text, continuation lines aligned, the range at its end */
        const char *h = o->help != NULL ? o->help : "";
        fprintf(f, "%*s", pad, "");
        for (; *h != '\0'; ++h)
        {
            fputc(*h, f);
            if (*h == '\n')
            {
                fprintf(f, "%*s", HELP_COLUMN, "");
            }
        }
        fprintf(f, "%s%s\n", o->required ? " (required)" : "", extra);
    }
    fputc('\n', f);
    cli_print_exit_codes(f, s->exit_codes);
}

static int usage_error(const cli_spec_t *s, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

static int usage_error(const cli_spec_t *s, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "%s: ", s->prog);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
    fprintf(stderr, "Try '%s --help'.\n", s->prog);
    return CLI_USAGE;
}

static int parse_list(const char *text, const cli_opt_t *o, cli_list_t *l)
{
    unsigned n = 0;
    const char *p = text;
    char item[32];
    for (;;)
    {
        const char *comma = strchr(p, ',');
        size_t len = comma != NULL ? (size_t)(comma - p) : strlen(p);
        long v = 0;
        if (n >= l->max_n || len == 0 || len >= sizeof item)
        {
            return -1;
        }
        memcpy(item, p, len);
        item[len] = '\0';
        if (cli_parse_long(item, (long)o->min, (long)o->max, &v) != 0)
        {
            return -1;
        }
        for (unsigned k = 0; l->unique && k < n; ++k)
        {
            if (l->v[k] == v)
            {
                return -1;
            }
        }
        l->v[n++] = v;
        if (comma == NULL)
        {
            break;
        }
        p = comma + 1;
    }
    l->n = n;
    return 0;
}

/* Store optarg for option o; returns CLI_CONTINUE or CLI_USAGE after the message. */
static int take_value(const cli_spec_t *s, const cli_opt_t *o, const char *arg)
{
    char label[64], r[64];
    opt_label(o, label, sizeof label);
    switch (o->kind)
    {
    case CLI_ARG_FLAG:
        if (o->value != NULL)
        {
            *(int *)o->value = 1;
        }
        break;
    case CLI_ARG_STRING:
        if (arg[0] == '\0')
        {
            return usage_error(s, "%s: empty %s", label, o->metavar != NULL ? o->metavar : "value");
        }
        *(const char **)o->value = arg;
        break;
    case CLI_ARG_INT:
    {
        long v = 0;
        if (cli_parse_long(arg, (long)o->min, (long)o->max, &v) != 0)
        {
            range_text(o, r, sizeof r);
            return usage_error(s, "%s: '%s' is not a whole number in %s", label, arg, r);
        }
        *(long *)o->value = v;
        break;
    }
    case CLI_ARG_REAL:
    {
        double v = 0;
        if (cli_parse_real(arg, o->min, o->max, o->min_open, &v) != 0)
        {
            range_text(o, r, sizeof r);
            return usage_error(s, "%s: '%s' is not a number %s%s", label, arg, isinf(o->max) ? "" : "in ", r);
        }
        *(double *)o->value = v;
        break;
    }
    case CLI_ARG_CHOICE:
        for (int k = 0; o->choices != NULL && o->choices[k] != NULL; ++k)
        {
            if (strcmp(arg, o->choices[k]) == 0)
            {
                *(int *)o->value = k;
                return CLI_CONTINUE;
            }
        }
        {
            char c[128];
            choices_text(o, c, sizeof c);
            return usage_error(s, "%s: '%s' is not one of %s", label, arg, c);
        }
    case CLI_ARG_LIST:
    {
        cli_list_t *l = o->value;
        if (parse_list(arg, o, l) != 0)
        {
            range_text(o, r, sizeof r);
            return usage_error(s, "%s: '%s' is not a list of at most %u%s whole numbers in %s", label, arg,
                               l->max_n, l->unique ? " distinct" : "", r);
        }
        break;
    }
    }
    return CLI_CONTINUE;
}

int cli_parse(const cli_spec_t *s, int argc, char **argv, char ***operands, int *n_operands)
{
    struct option lo[MAX_OPTS + 2];
    char shortopts[3 * MAX_OPTS + 8];
    int seen[MAX_OPTS];
    size_t ns = 0;
    if (s->n_opts > MAX_OPTS)
    {
        fprintf(stderr, "%s: internal error: more than %d options\n", s->prog, MAX_OPTS);
        return CLI_INTERNAL;
    }
    shortopts[ns++] = ':'; /* a missing value returns ':', not '?' */
    shortopts[ns++] = 'h';
    unsigned nl = 0;
    for (unsigned i = 0; i < s->n_opts; ++i)
    {
        const cli_opt_t *o = &s->opts[i];
        seen[i] = 0;
        if (o->name != NULL)
        {
            lo[nl].name = o->name;
            lo[nl].has_arg = o->kind == CLI_ARG_FLAG ? no_argument : required_argument;
            lo[nl].flag = NULL;
            lo[nl].val = 256 + (int)i;
            ++nl;
        }
        if (o->short_name != 0)
        {
            shortopts[ns++] = o->short_name;
            if (o->kind != CLI_ARG_FLAG)
            {
                shortopts[ns++] = ':';
            }
        }
    }
    shortopts[ns] = '\0';
    lo[nl] = (struct option){"help", no_argument, NULL, 'h'};
    lo[nl + 1] = (struct option){NULL, 0, NULL, 0};

    opterr = 0;
    optind = 0; /* glibc: start afresh (a second call in one process parses anew) */
    for (;;)
    {
        int c = getopt_long(argc, argv, shortopts, lo, NULL);
        if (c == -1)
        {
            break;
        }
        if (c == 'h')
        {
            print_help(s, stdout);
            return fflush(stdout) == 0 && !ferror(stdout) ? CLI_OK : CLI_IO;
        }
        const char *here = optind > 0 && optind <= argc ? argv[optind - 1] : "?";
        if (c == '?' || c == ':')
        {
            char label[64] = "";
            int idx = -1;
            if (optopt >= 256 && optopt < 256 + (int)s->n_opts)
            {
                idx = optopt - 256;
            }
            for (unsigned i = 0; idx < 0 && optopt > 0 && optopt < 256 && i < s->n_opts; ++i)
            {
                idx = s->opts[i].short_name == optopt ? (int)i : -1;
            }
            if (idx >= 0)
            {
                opt_label(&s->opts[idx], label, sizeof label);
            }
            if (c == ':')
            {
                const char *mv = idx >= 0 ? s->opts[idx].metavar : NULL;
                return usage_error(s, "%s needs a value%s%s", idx >= 0 ? label : here, mv ? " " : "",
                                   mv ? mv : "");
            }
            if (idx >= 0) /* a flag given a value: "--quiet=1" */
            {
                return usage_error(s, "%s takes no value ('%s')", label, here);
            }
            if (optopt > 0 && optopt < 256)
            {
                return usage_error(s, "unknown option '-%c'", optopt);
            }
            /* a long option that is unknown or an ambiguous abbreviation */
            size_t len = strcspn(here, "=");
            return usage_error(s, "unknown option '%.*s'", (int)len, here);
        }
        int idx = -1;
        if (c >= 256)
        {
            idx = c - 256;
        }
        for (unsigned i = 0; idx < 0 && i < s->n_opts; ++i)
        {
            idx = s->opts[i].short_name == c ? (int)i : -1;
        }
        if (idx < 0)
        {
            return usage_error(s, "unknown option '%s'", here);
        }
        const cli_opt_t *o = &s->opts[idx];
        int rc = take_value(s, o, o->kind == CLI_ARG_FLAG ? "" : optarg);
        if (rc != CLI_CONTINUE)
        {
            return rc;
        }
        seen[idx] = 1;
        if (o->given != NULL)
        {
            *o->given = 1;
        }
    }
    int n = argc - optind;
    if (n < (int)s->n_operands_min)
    {
        unsigned have = (unsigned)n;
        return usage_error(s, "missing %s", s->operands != NULL ? s->operands[have] : "operand");
    }
    if ((unsigned)n > s->n_operands_max)
    {
        return usage_error(s, "unexpected operand '%s'", argv[optind + (int)s->n_operands_max]);
    }
    for (unsigned i = 0; i < s->n_opts; ++i)
    {
        const cli_opt_t *o = &s->opts[i];
        if (o->required && !seen[i])
        {
            char label[64];
            if (o->short_name != 0)
            {
                (void)snprintf(label, sizeof label, "-%c", o->short_name);
            }
            else
            {
                opt_label(o, label, sizeof label);
            }
            return usage_error(s, "missing %s%s%s", label, o->metavar ? " " : "",
                               o->metavar ? o->metavar : "");
        }
    }
    *operands = argv + optind;
    *n_operands = n;
    return CLI_CONTINUE;
}

int cli_main(const cli_spec_t *spec, int argc, char **argv, cli_run_fn run, void *ctx)
{
    char **operands = NULL;
    int n_operands = 0;
    const int parsed = cli_parse(spec, argc, argv, &operands, &n_operands);
    return parsed != CLI_CONTINUE ? parsed : run(ctx, operands, n_operands);
}

/* ---- text -------------------------------------------------------------------------------- */

static int buf_reserve(cli_buf_t *b, size_t more)
{
    if (b->failed)
    {
        return -1;
    }
    if (more < b->cap - b->len)
    {
        return 0;
    }
    size_t cap = b->cap == 0 ? 4096u : b->cap;
    while (cap - b->len <= more)
    {
        if (cap > SIZE_MAX / 2u)
        {
            b->failed = 1;
            return -1;
        }
        cap *= 2u;
    }
    char *p = realloc(b->p, cap);
    if (p == NULL)
    {
        b->failed = 1;
        return -1;
    }
    b->p = p;
    b->cap = cap;
    return 0;
}

void cli_buf_printf(cli_buf_t *b, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(NULL, 0, fmt, ap);
    va_end(ap);
    if (n < 0 || buf_reserve(b, (size_t)n) != 0)
    {
        b->failed = 1;
        return;
    }
    va_start(ap, fmt);
    (void)vsnprintf(b->p + b->len, b->cap - b->len, fmt, ap);
    va_end(ap);
    b->len += (size_t)n;
}

void cli_buf_append(cli_buf_t *b, const void *data, size_t len)
{
    if (len == 0 || buf_reserve(b, len) != 0)
    {
        return;
    }
    memcpy(b->p + b->len, data, len);
    b->len += len;
    b->p[b->len] = '\0';
}

void cli_buf_free(cli_buf_t *b)
{
    free(b->p);
    b->p = NULL;
    b->len = b->cap = 0;
    b->failed = 0;
}

/* ---- outputs ----------------------------------------------------------------------------- */

#define MAX_LINKS 40 /* symbolic links followed, as the kernel's limit */

static int set_fail(cli_set_t *s, int code, const char *fmt, ...) __attribute__((format(printf, 3, 4)));

static int set_fail(cli_set_t *s, int code, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    (void)vsnprintf(s->err, sizeof s->err, fmt, ap);
    va_end(ap);
    s->code = code;
    return -1;
}

static char *dup_n(const char *p, size_t n)
{
    char *d = malloc(n + 1u);
    if (d != NULL)
    {
        memcpy(d, p, n);
        d[n] = '\0';
    }
    return d;
}

/* "dir/name" -> "dir"; "name" -> "."; "/name" -> "/" */
static char *dir_of(const char *path)
{
    const char *slash = strrchr(path, '/');
    if (slash == NULL)
    {
        return dup_n(".", 1);
    }
    return dup_n(path, slash == path ? 1u : (size_t)(slash - path));
}

static int write_all(int fd, const unsigned char *p, size_t len)
{
    while (len > 0)
    {
        ssize_t k = write(fd, p, len > (size_t)1 << 30 ? (size_t)1 << 30 : len);
        if (k < 0)
        {
            if (errno == EINTR)
            {
                continue;
            }
            return -1;
        }
        if (k == 0)
        {
            errno = EIO;
            return -1;
        }
        p += (size_t)k;
        len -= (size_t)k;
    }
    return 0;
}

/* Follow symbolic links from path to the file that is written (which may not exist yet). */
static char *resolve(cli_set_t *s, const char *given)
{
    char *p = dup_n(given, strlen(given));
    for (int hops = 0; p != NULL; ++hops)
    {
        struct stat st;
        if (lstat(p, &st) != 0 || !S_ISLNK(st.st_mode))
        {
            return p;
        }
        if (hops == MAX_LINKS)
        {
            free(p);
            set_fail(s, CLI_IO, "%s: cannot follow the link: %s", given, strerror(ELOOP));
            return NULL;
        }
        char link[PATH_MAX];
        ssize_t k = readlink(p, link, sizeof link - 1u);
        if (k < 0)
        {
            set_fail(s, CLI_IO, "%s: cannot read the link: %s", given, strerror(errno));
            free(p);
            return NULL;
        }
        link[k] = '\0';
        char *next = NULL;
        if (link[0] == '/')
        {
            next = dup_n(link, (size_t)k);
        }
        else
        {
            char *d = dir_of(p);
            if (d != NULL)
            {
                size_t dn = strlen(d);
                next = malloc(dn + (size_t)k + 2u);
                if (next != NULL)
                {
                    memcpy(next, d, dn);
                    next[dn] = '/';
                    memcpy(next + dn + 1, link, (size_t)k + 1u);
                }
                free(d);
            }
        }
        free(p);
        p = next;
    }
    set_fail(s, CLI_INTERNAL, "%s: out of memory", given);
    return NULL;
}

/* mkdir -p dir, remembering what it created. */
static int make_parents(cli_set_t *s, const char *given, const char *dir)
{
    struct stat st;
    if (stat(dir, &st) == 0)
    {
        if (S_ISDIR(st.st_mode))
        {
            return 0;
        }
        return set_fail(s, CLI_IO, "%s: cannot create the folder %s: %s", given, dir, strerror(ENOTDIR));
    }
    char *buf = dup_n(dir, strlen(dir));
    if (buf == NULL)
    {
        return set_fail(s, CLI_INTERNAL, "%s: out of memory", given);
    }
    for (char *p = buf + 1;; ++p)
    {
        if (*p != '/' && *p != '\0')
        {
            continue;
        }
        char saved = *p;
        *p = '\0';
        if (mkdir(buf, 0777) == 0)
        {
            if (s->n_made_dirs < sizeof s->made_dir / sizeof s->made_dir[0])
            {
                s->made_dir[s->n_made_dirs++] = dup_n(buf, strlen(buf));
            }
        }
        else if (errno != EEXIST || stat(buf, &st) != 0 || !S_ISDIR(st.st_mode))
        {
            int e = errno == EEXIST ? ENOTDIR : errno;
            set_fail(s, CLI_IO, "%s: cannot create the folder %s: %s", given, buf, strerror(e));
            free(buf);
            return -1;
        }
        if (saved == '\0')
        {
            break;
        }
        *p = saved;
    }
    free(buf);
    return 0;
}

static void release(cli_set_t *s, int failed)
{
    for (unsigned i = 0; i < s->n; ++i)
    {
        cli_set_slot_t *sl = &s->slot[i];
        if (sl->tmp != NULL && !sl->swapped)
        {
            (void)unlink(sl->tmp);
        }
        free(sl->tmp);
        free(sl->bak);
        free(sl->target);
    }
    /* the folders this set created, deepest first, if the set failed (and they are empty) */
    for (unsigned d = s->n_made_dirs; d-- > 0;)
    {
        if (failed)
        {
            (void)rmdir(s->made_dir[d]);
        }
        free(s->made_dir[d]);
    }
    s->n = 0;
    s->n_made_dirs = 0;
}

void cli_set_abandon(cli_set_t *s)
{
    release(s, 1);
}

/* Write the temporary of a regular target. */
static int stage_one(cli_set_t *s, cli_set_slot_t *sl, mode_t mode, const struct stat *old)
{
    char *d = dir_of(sl->target);
    const char *base = strrchr(sl->target, '/');
    base = base != NULL ? base + 1 : sl->target;
    size_t bn = strlen(base);
    bn = bn > 200u ? 200u : bn; /* ".NAME.tmp.XXXXXX" within NAME_MAX */
    static const char suffix[] = ".tmp.XXXXXX";
    size_t dn = d != NULL ? strlen(d) : 0u;
    sl->tmp = d != NULL ? malloc(dn + bn + sizeof suffix + 3u) : NULL;
    if (sl->tmp == NULL)
    {
        free(d);
        return set_fail(s, CLI_INTERNAL, "%s: out of memory", sl->given);
    }
    (void)snprintf(sl->tmp, dn + bn + sizeof suffix + 3u, "%s/.%.*s%s", d, (int)bn, base, suffix);
    free(d);
    int fd = mkstemp(sl->tmp);
    if (fd < 0)
    {
        int e = errno;
        free(sl->tmp);
        sl->tmp = NULL;
        return set_fail(s, CLI_IO, "%s: cannot create a temporary file beside it: %s", sl->given,
                        strerror(e));
    }
    const char *what = NULL;
    if (write_all(fd, sl->data, sl->len) != 0)
    {
        what = "cannot write";
    }
    else if (fchmod(fd, mode) != 0)
    {
        what = "cannot set the mode";
    }
    else if (fsync(fd) != 0)
    {
        what = "cannot write (sync)";
    }
    int e = errno;
    if (old != NULL && geteuid() == 0 && (old->st_uid != geteuid() || old->st_gid != getegid()))
    {
        (void)fchown(fd, old->st_uid, old->st_gid); /* root replacing someone's file keeps its owner */
    }
    if (close(fd) != 0 && what == NULL)
    {
        what = "cannot write (close)";
        e = errno;
    }
    if (what != NULL)
    {
        return set_fail(s, CLI_IO, "%s: %s: %s", sl->given, what, strerror(e));
    }
    return 0;
}

int cli_set_stage(cli_set_t *s, const cli_file_t *files, unsigned n)
{
    memset(s, 0, sizeof *s);
    if (n == 0 || n > CLI_SET_MAX)
    {
        return set_fail(s, CLI_INTERNAL, "%u files in one set (1..%u)", n, CLI_SET_MAX);
    }
    mode_t mask = umask(0);
    (void)umask(mask);
    struct stat st[CLI_SET_MAX];
    int exists[CLI_SET_MAX];
    for (unsigned i = 0; i < n; ++i)
    {
        cli_set_slot_t *sl = &s->slot[i];
        sl->given = files[i].path;
        sl->data = files[i].data;
        sl->len = files[i].len;
        s->n = i + 1u;
        if (sl->given == NULL || sl->given[0] == '\0' || strcmp(sl->given, "-") == 0 ||
            (sl->data == NULL && sl->len > 0))
        {
            set_fail(s, CLI_USAGE, "'%s': not a file name here", sl->given != NULL ? sl->given : "(null)");
            release(s, 1);
            return -1;
        }
        sl->target = resolve(s, sl->given);
        if (sl->target == NULL)
        {
            release(s, 1);
            return -1;
        }
        exists[i] = stat(sl->target, &st[i]) == 0;
        if (exists[i] && S_ISDIR(st[i].st_mode))
        {
            set_fail(s, CLI_IO, "%s: is a directory", sl->given);
            release(s, 1);
            return -1;
        }
        sl->special = exists[i] && !S_ISREG(st[i].st_mode);
        sl->existed = exists[i] && S_ISREG(st[i].st_mode);
        for (unsigned k = 0; k < i; ++k)
        {
            int same =
                strcmp(s->slot[k].target, sl->target) == 0 ||
                (exists[i] && exists[k] && st[i].st_dev == st[k].st_dev && st[i].st_ino == st[k].st_ino);
            /* two special targets may be the same device: /dev/null twice is fine */
            if (same && !(sl->special && s->slot[k].special))
            {
                set_fail(s, CLI_USAGE, "%s: the same file as %s: each output needs its own file", sl->given,
                         s->slot[k].given);
                release(s, 1);
                return -1;
            }
        }
    }
    for (unsigned i = 0; i < n; ++i)
    {
        cli_set_slot_t *sl = &s->slot[i];
        if (sl->special)
        {
            continue;
        }
        char *d = dir_of(sl->target);
        int rc = d == NULL ? set_fail(s, CLI_INTERNAL, "%s: out of memory", sl->given)
                           : make_parents(s, sl->given, d);
        free(d);
        mode_t mode = sl->existed ? (st[i].st_mode & 0777) : (0666 & ~mask);
        if (rc != 0 || stage_one(s, sl, mode, sl->existed ? &st[i] : NULL) != 0)
        {
            release(s, 1);
            return -1;
        }
    }
    return 0;
}

static int is_no_hard_link(int e)
{
    return e == EPERM || e == EXDEV || e == EMLINK || e == ENOSYS || e == EOPNOTSUPP;
}

/* Put the old set back after a failure in the swap; targets first swapped last restored. */
static void restore(cli_set_t *s)
{
    for (unsigned i = s->n; i-- > 0;)
    {
        cli_set_slot_t *sl = &s->slot[i];
        if (sl->bak != NULL)
        {
            if (sl->swapped || sl->bak_renamed)
            {
                (void)rename(sl->bak, sl->target); /* the old file back, atomically */
            }
            else
            {
                (void)unlink(sl->bak);
            }
        }
        else if (sl->swapped)
        {
            (void)unlink(sl->target); /* it did not exist before */
        }
        sl->swapped = 0;
    }
}

static void sync_dir_of(const char *path)
{
    char *d = dir_of(path);
    if (d == NULL)
    {
        return;
    }
    int fd = open(d, O_RDONLY | O_DIRECTORY);
    if (fd >= 0)
    {
        (void)fsync(fd); /* best effort: some file systems refuse fsync on a folder */
        (void)close(fd);
    }
    free(d);
}

int cli_set_commit(cli_set_t *s)
{
    /* 1. special targets: written into, with SIGPIPE off so that a closed FIFO is an error */
    struct sigaction ign, old_pipe;
    memset(&ign, 0, sizeof ign);
    ign.sa_handler = SIG_IGN;
    (void)sigaction(SIGPIPE, &ign, &old_pipe);
    int failed = 0;
    for (unsigned i = 0; i < s->n && !failed; ++i)
    {
        cli_set_slot_t *sl = &s->slot[i];
        if (!sl->special)
        {
            continue;
        }
        int fd = open(sl->target, O_WRONLY | O_NOCTTY);
        if (fd < 0)
        {
            failed = set_fail(s, CLI_IO, "%s: cannot open: %s", sl->given, strerror(errno));
            break;
        }
        int rc = write_all(fd, sl->data, sl->len);
        int e = errno;
        if (close(fd) != 0 && rc == 0)
        {
            rc = -1;
            e = errno;
        }
        if (rc != 0)
        {
            failed = set_fail(s, CLI_IO, "%s: cannot write: %s", sl->given, strerror(e));
        }
    }
    (void)sigaction(SIGPIPE, &old_pipe, NULL);
    /* 2. backups of the existing regular targets (hard links: the target stays in place) */
    for (unsigned i = 0; i < s->n && !failed; ++i)
    {
        cli_set_slot_t *sl = &s->slot[i];
        if (sl->special || !sl->existed)
        {
            continue;
        }
        size_t tn = strlen(sl->tmp);
        sl->bak = malloc(tn + 8u);
        if (sl->bak == NULL)
        {
            failed = set_fail(s, CLI_INTERNAL, "%s: out of memory", sl->given);
            break;
        }
        int rc = -1;
        for (unsigned k = 0; k < 100u && rc != 0; ++k)
        {
            (void)snprintf(sl->bak, tn + 8u, "%s.bak%u", sl->tmp, k);
            rc = link(sl->target, sl->bak);
            if (rc != 0 && errno != EEXIST)
            {
                break;
            }
        }
        if (rc != 0 && is_no_hard_link(errno))
        {
            /* no hard links here (e.g. vfat): the old file itself becomes the backup */
            rc = rename(sl->target, sl->bak);
            sl->bak_renamed = rc == 0;
        }
        if (rc != 0)
        {
            int e = errno;
            free(sl->bak);
            sl->bak = NULL;
            failed =
                set_fail(s, CLI_IO, "%s: cannot keep a backup of the old file: %s", sl->given, strerror(e));
        }
    }
    /* 3. the swap */
    for (unsigned i = 0; i < s->n && !failed; ++i)
    {
        cli_set_slot_t *sl = &s->slot[i];
        if (sl->special)
        {
            continue;
        }
        if (rename(sl->tmp, sl->target) != 0)
        {
            failed = set_fail(s, CLI_IO, "%s: cannot rename the new file into place: %s", sl->given,
                              strerror(errno));
            break;
        }
        sl->swapped = 1;
    }
    if (failed)
    {
        restore(s);
        release(s, 1);
        return -1;
    }
    for (unsigned i = 0; i < s->n; ++i)
    {
        cli_set_slot_t *sl = &s->slot[i];
        if (sl->bak != NULL)
        {
            (void)unlink(sl->bak);
        }
        if (!sl->special)
        {
            sync_dir_of(sl->target);
        }
    }
    release(s, 0);
    return 0;
}

int cli_write_set(const char *prog, const cli_file_t *files, unsigned n)
{
    static cli_set_t set; /* ~2 kB: not on the stack of every caller */
    if (cli_set_stage(&set, files, n) != 0 || cli_set_commit(&set) != 0)
    {
        cli_error(prog, "%s", set.err);
        return set.code;
    }
    return CLI_OK;
}

int cli_write_file(const char *prog, const char *path, const void *data, size_t len)
{
    if (path != NULL && strcmp(path, "-") == 0)
    {
        struct sigaction ign, old_pipe;
        memset(&ign, 0, sizeof ign);
        ign.sa_handler = SIG_IGN;
        (void)sigaction(SIGPIPE, &ign, &old_pipe);
        int rc = fflush(stdout) == 0 ? write_all(STDOUT_FILENO, data, len) : -1;
        int e = errno;
        (void)sigaction(SIGPIPE, &old_pipe, NULL);
        if (rc != 0)
        {
            cli_error(prog, "-: cannot write to standard output: %s", strerror(e));
            return CLI_IO;
        }
        return CLI_OK;
    }
    cli_file_t f = {path, data, len};
    return cli_write_set(prog, &f, 1);
}

/* ---- the former atomic_file.h, for programs not yet converted ---------------------------- */

int atomic_write_file(const char *path, const void *data, size_t len, char *err, size_t errlen)
{
    static cli_set_t set;
    cli_file_t f = {path, data, len};
    if (cli_set_stage(&set, &f, 1) != 0 || cli_set_commit(&set) != 0)
    {
        if (err != NULL && errlen > 0)
        {
            (void)snprintf(err, errlen, "%s", set.err);
        }
        return -1;
    }
    return 0;
}
