/* scara-stream: upload a voltage table to the joint drives over SocketCAN and play it.
 *
 *   scara-stream TABLE.vtab --if vcan0 --nodes 1,2 [--joints 1,2] [--window 64]
 *                [--clear-faults] [--start-delay MS] [--max-skew N] [--hb-timeout-ms MS]
 *                [--timeout S] [--log-decimation N] [--report FILE.json|-] [--quiet]
 *
 * Node i of --nodes plays table joint i (1-based), or the i-th of --joints. The command line,
 * the exit codes and the report file go through the CLI layer (tools/cli/cli.h). The protocol engine is
 * firmware/host/scara_host.c (the same code the firmware tests run against simulated drives);
 * this file is the Linux I/O around it: the SocketCAN socket (firmware/port/linux), ENOBUFS
 * back-pressure (a refused write is retried after a short wait, never dropped), a 1 ms poll
 * loop that also produces the host heartbeat, progress on stderr and a report.
 *
 * The report (--report) is JSON, written whole or not at all by cli_write_file: a regular
 * file is replaced atomically; a special file (/dev/null, a FIFO, a terminal) is written into,
 * never replaced; "-" is stdout. Its destination is checked before the run, so a 15 s run is
 * not wasted on a path that cannot be written; a write that fails at the end is reported and
 * makes the exit code CLI_IO. Exit codes: cli_exit.h (the run's result mapped by exit_of).
 */
#define _GNU_SOURCE /* POSIX clocks, sigaction, getopt_long, open_memstream under -std=c11 */
#include <errno.h>
#include <getopt.h>
#include <inttypes.h>
#include <libgen.h>
#include <math.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "cli.h"
#include "scara_host.h"
#include "scara_proto.h"
#include "scara_socketcan.h"
#include "scara_vtab.h"

#define PROG "scara-stream"

typedef struct
{
    scara_socketcan_t can;
    uint64_t enobufs;
    uint64_t other_tx_errors;
} io_t;

typedef struct
{
    const char *table;
    const char *ifname;
    const char *report;
    cli_list_t nodes;
    cli_list_t joints; /* 1-based */
    scara_host_opts_t opt;
    double timeout_s;
    int quiet;
} args_t;

/* The engine's result as this program's exit code (cli_exit.h). */
static int exit_of(scara_host_result_t r, bool interrupted_run)
{
    switch (r)
    {
    case SCARA_HOST_OK:
        return CLI_OK;
    case SCARA_HOST_E_NO_NODE:
        return CLI_NO_NODE;
    case SCARA_HOST_E_UPLOAD:
        return CLI_REJECTED;
    case SCARA_HOST_E_TIMEOUT:
        return CLI_TIMEOUT;
    case SCARA_HOST_E_BUS:
        return CLI_BUS;
    case SCARA_HOST_E_FAULT:
        return interrupted_run ? CLI_INTERRUPTED : CLI_FAULT;
    case SCARA_HOST_E_CRC:
        return CLI_MISMATCH;
    case SCARA_HOST_PENDING:
    default:
        return CLI_INTERNAL;
    }
}

static volatile sig_atomic_t interrupted;

static void on_signal(int sig)
{
    (void)sig;
    interrupted = 1;
}

static uint64_t mono_us(void)
{
    return scara_socketcan_mono_us();
}

/* ---- arguments --------------------------------------------------------------------------- */

/* CLI_CONTINUE, or the exit code (after --help or a message). */
static int parse_args(int argc, char **argv, args_t *a)
{
    static const char *const operands[] = {"TABLE.vtab"};
    static const int codes[] = {CLI_OK,      CLI_USAGE,    CLI_INVALID_INPUT, CLI_IO,
                                CLI_NO_NODE, CLI_TIMEOUT,  CLI_BUS,           CLI_REJECTED,
                                CLI_FAULT,   CLI_MISMATCH, CLI_INTERRUPTED,   -1};
    long window = 64, start_ms = 50, skew = 4, hb_ms = 200, log_dec = 0;
    int clear = 0;
    memset(a, 0, sizeof *a);
    a->nodes.max_n = SCARA_HOST_MAX_NODES;
    a->nodes.unique = 1;
    a->joints.max_n = SCARA_HOST_MAX_NODES;
    a->joints.unique = 1;
    const cli_opt_t opts[] = {
        {"if", 0, CLI_ARG_STRING, "IFACE", "SocketCAN interface", &a->ifname, 0, 0, 0, NULL, 1, NULL},
        {"nodes", 0, CLI_ARG_LIST, "N,...", "the drives' CAN node ids", &a->nodes, 1, SCARA_PROTO_MAX_NODE, 0,
         NULL, 1, NULL},
        {"joints", 0, CLI_ARG_LIST, "J,...", "the table joint each node plays (default 1, 2, ...)",
         &a->joints, 1, SCARA_VTAB_MAX_JOINTS, 0, NULL, 0, NULL},
        {"window", 0, CLI_ARG_INT, "W", "upload window in segments (64)", &window, 2, 128, 0, NULL, 0, NULL},
        {"start-delay", 0, CLI_ARG_INT, "MS", "START to sample 0 (50 ms)", &start_ms, 1, 10000, 0, NULL, 0,
         NULL},
        {"max-skew", 0, CLI_ARG_INT, "N", "largest index difference between drives (4)", &skew, 1, 100000, 0,
         NULL, 0, NULL},
        {"hb-timeout-ms", 0, CLI_ARG_INT, "MS", "drive heartbeat silence that fails the run (200)", &hb_ms,
         10, 60000, 0, NULL, 0, NULL},
        {"timeout", 0, CLI_ARG_REAL, "S", "overall limit (30 s + the table's duration)", &a->timeout_s, 0,
         86400, 1, NULL, 0, NULL},
        {"log-decimation", 0, CLI_ARG_INT, "N",
         "drive log records (LOG_Nn) every N samples while playing\n(0: off); record them with "
         "python -m can.logger",
         &log_dec, 0, 255, 0, NULL, 0, NULL},
        {"report", 0, CLI_ARG_STRING, "FILE.json|-", "write a JSON report (replaced whole)", &a->report, 0, 0,
         0, NULL, 0, NULL},
        {"clear-faults", 0, CLI_ARG_FLAG, NULL, "clear a drive found in FAULT", &clear, 0, 0, 0, NULL, 0,
         NULL},
        {"quiet", 'q', CLI_ARG_FLAG, NULL, "no progress; the summary only on failure", &a->quiet, 0, 0, 0,
         NULL, 0, NULL},
    };
    const cli_spec_t spec = {
        PROG,
        "TABLE.vtab --if IFACE --nodes N,... [options]",
        "Upload a voltage table to the joint drives over SocketCAN and play it: node i plays\n"
        "table joint i (or the i-th of --joints); success means every drive played the table\n"
        "bit for bit (its DONE CRC equals the table's).\n",
        opts,
        sizeof opts / sizeof opts[0],
        operands,
        1,
        1,
        codes};
    scara_host_default_opts(&a->opt);
    char **ops = NULL;
    int n_ops = 0;
    const int rc = cli_parse(&spec, argc, argv, &ops, &n_ops);
    if (rc != CLI_CONTINUE)
    {
        return rc;
    }
    a->table = ops[0];
    a->opt.clear_faults = clear != 0;
    a->opt.window = (uint8_t)window;
    a->opt.start_delay_us = 1000u * (uint32_t)start_ms;
    a->opt.max_skew = (uint32_t)skew;
    a->opt.drive_hb_timeout_us = 1000u * (uint32_t)hb_ms;
    a->opt.log_decimation = (uint8_t)log_dec;
    if (a->joints.n != 0u && a->joints.n != a->nodes.n)
    {
        cli_error(PROG, "--joints has %u entries, --nodes %u", a->joints.n, a->nodes.n);
        return CLI_USAGE;
    }
    return CLI_CONTINUE;
}

/* ---- the table --------------------------------------------------------------------------- */

static uint8_t *read_file(const char *path, uint32_t *len)
{
    /* no table is larger than this (lib/vtab): a longer file is refused without reading on */
    const size_t limit =
        SCARA_VTAB_HEADER_SIZE + 2u * SCARA_VTAB_MAX_JOINTS * (size_t)SCARA_VTAB_MAX_SAMPLES + 4u;
    FILE *f = fopen(path, "rb");
    if (f == NULL)
    {
        fprintf(stderr, PROG ": cannot read %s: %s\n", path, strerror(errno));
        return NULL;
    }
    size_t cap = 0, n = 0;
    uint8_t *buf = NULL;
    const char *problem = NULL;
    while (problem == NULL)
    {
        if (n == cap)
        {
            if (cap > limit)
            {
                problem = "larger than any table";
                break;
            }
            cap = cap == 0u ? 65536u : 2u * cap;
            uint8_t *bigger = realloc(buf, cap);
            if (bigger == NULL)
            {
                problem = "out of memory";
                break;
            }
            buf = bigger;
        }
        const size_t got = fread(buf + n, 1, cap - n, f);
        n += got;
        if (got == 0u)
        {
            problem = ferror(f) ? strerror(errno) : NULL;
            break;
        }
    }
    fclose(f);
    if (problem == NULL && n > limit)
    {
        problem = "larger than any table";
    }
    if (problem != NULL)
    {
        fprintf(stderr, PROG ": cannot read %s: %s\n", path, problem);
        free(buf);
        return NULL;
    }
    *len = (uint32_t)n;
    return buf;
}

/* ---- report ------------------------------------------------------------------------------ */

static void json_str(FILE *out, const char *s)
{
    fputc('"', out);
    for (; s != NULL && *s != '\0'; s++)
    {
        const unsigned char ch = (unsigned char)*s;
        if (ch == '"' || ch == '\\')
        {
            fprintf(out, "\\%c", ch);
        }
        else if (ch < 0x20u)
        {
            fprintf(out, "\\u%04x", ch);
        }
        else
        {
            fputc(ch, out);
        }
    }
    fputc('"', out);
}

/* The report's destination, checked before the run: false (and a message) if it cannot be
 * written. cli_write_file creates missing folders, so the nearest existing one must be a
 * writable folder; a special file is only written into, so there is nothing to check. */
static bool report_writable(const char *path)
{
    struct stat st;
    if (strcmp(path, "-") == 0)
    {
        return true;
    }
    if (stat(path, &st) == 0)
    {
        if (S_ISDIR(st.st_mode))
        {
            cli_error(PROG, "--report %s: is a folder", path);
            return false;
        }
        if (!S_ISREG(st.st_mode))
        {
            return true;
        }
    }
    char *copy = strdup(path);
    if (copy == NULL)
    {
        cli_error(PROG, "out of memory");
        return false;
    }
    char *dir = dirname(copy);
    while (stat(dir, &st) != 0 && strcmp(dir, "/") != 0 && strcmp(dir, ".") != 0)
    {
        dir = dirname(dir); /* a folder cli_write_file will create */
    }
    bool ok = stat(dir, &st) == 0 && S_ISDIR(st.st_mode);
    if (!ok)
    {
        cli_error(PROG, "--report %s: %s is not a folder", path, dir);
    }
    else if (access(dir, W_OK) != 0)
    {
        cli_error(PROG, "--report %s: cannot write into %s: %s", path, dir, strerror(errno));
        ok = false;
    }
    free(copy);
    return ok;
}

typedef struct
{
    double upload_s;
    uint32_t data, resent;
} totals_t;

static totals_t totals(const scara_host_t *e)
{
    totals_t t = {0.0, 0u, 0u};
    uint64_t t0 = UINT64_MAX, t1 = 0;
    for (unsigned i = 0; i < e->n; i++)
    {
        const scara_host_node_t *n = &e->node[i];
        if (n->upload_t0_us != 0u && n->upload_t0_us < t0)
        {
            t0 = n->upload_t0_us;
        }
        if (n->upload_t1_us > t1)
        {
            t1 = n->upload_t1_us;
        }
        t.data += n->data_frames;
        t.resent += n->resent;
    }
    t.upload_s = t1 > t0 ? (double)(t1 - t0) / 1e6 : 0.0;
    return t;
}

static void summary(FILE *out, const scara_host_t *e, bool ran, int code, const char *why, const io_t *io,
                    double wall_s)
{
    const totals_t t = totals(e);
    fprintf(out, PROG ": %s%s%s (exit %d)\n", ran ? scara_host_result_str(e->result) : "not run",
            why != NULL ? ": " : "", why != NULL ? why : "", code);
    if (e->why_node != 0)
    {
        fprintf(out, "  concerning node %d\n", e->why_node);
    }
    if (!ran)
    {
        return;
    }
    fprintf(out,
            "  upload %.3f s, %" PRIu32 " DATA frames (%" PRIu32 " resent), %.0f frames/s; "
            "%" PRIu32 " frames sent, %" PRIu64 " ENOBUFS waits, %" PRIu64 " error frames; max skew %" PRIu32
            " samples; wall %.3f s\n",
            t.upload_s, t.data, t.resent, t.upload_s > 0 ? t.data / t.upload_s : 0.0, e->frames_sent,
            io->enobufs, io->can.err_frames, e->max_skew_seen, wall_s);
    for (unsigned i = 0; i < e->n; i++)
    {
        const scara_host_node_t *n = &e->node[i];
        fprintf(out,
                "  node %u joint %u: table crc 0x%08" PRIx32 ", played crc 0x%08" PRIx32 " %s; %" PRIu32
                " uploads, %" PRIu32 " nacks, %" PRIu32 " ack requests, %" PRIu32 " acks, %" PRIu32
                " errors\n",
                n->cfg.node, n->cfg.joint + 1u, n->cfg.table_crc, n->played_crc,
                n->played_crc == n->cfg.table_crc ? "(match)" : "(MISMATCH)", n->uploads, n->nacks,
                n->ack_reqs, n->acks, n->errs);
    }
}

/* The report; "joint" is 1-based, as everywhere in the programs. */
static void report_json(FILE *out, const scara_host_t *e, bool ran, int code, const char *why, const io_t *io,
                        double wall_s)
{
    const totals_t t = totals(e);
    fprintf(out, "{\"result\": ");
    json_str(out, ran ? scara_host_result_str(e->result) : "not run");
    fprintf(out, ", \"exit\": %d, \"why\": ", code);
    json_str(out, why);
    fprintf(out,
            ", \"why_node\": %d, \"upload_s\": %.6f, \"data_frames\": %" PRIu32 ", \"resent\": %" PRIu32
            ", \"frames_sent\": %" PRIu32 ", \"enobufs\": %" PRIu64 ", \"error_frames\": %" PRIu64
            ", \"max_skew\": %" PRIu32 ", \"wall_s\": %.6f, \"nodes\": [",
            e->why_node, t.upload_s, t.data, t.resent, e->frames_sent, io->enobufs, io->can.err_frames,
            e->max_skew_seen, wall_s);
    for (unsigned i = 0; i < e->n; i++)
    {
        const scara_host_node_t *n = &e->node[i];
        fprintf(out,
                "%s{\"node\": %u, \"joint\": %u, \"n_samples\": %" PRIu32
                ", \"segments\": %u, \"table_crc\": %" PRIu32 ", \"played_crc\": %" PRIu32
                ", \"uploads\": %" PRIu32 ", \"data_frames\": %" PRIu32 ", \"resent\": %" PRIu32
                ", \"nacks\": %" PRIu32 ", \"ack_reqs\": %" PRIu32 ", \"acks\": %" PRIu32
                ", \"errors\": %" PRIu32 ", \"upload_s\": %.6f}",
                i ? ", " : "", n->cfg.node, n->cfg.joint + 1u, n->cfg.n_samples, n->n_segs, n->cfg.table_crc,
                n->played_crc, n->uploads, n->data_frames, n->resent, n->nacks, n->ack_reqs, n->acks, n->errs,
                n->upload_t1_us > n->upload_t0_us ? (double)(n->upload_t1_us - n->upload_t0_us) / 1e6 : 0.0);
    }
    fprintf(out, "]}\n");
}

/* 0, or -1 with a message printed. */
static int write_report(const char *path, const scara_host_t *e, bool ran, int code, const char *why,
                        const io_t *io, double wall_s)
{
    char *buf = NULL;
    size_t len = 0;
    FILE *m = open_memstream(&buf, &len);
    if (m == NULL)
    {
        cli_error(PROG, "--report %s: %s", path, strerror(errno));
        return -1;
    }
    report_json(m, e, ran, code, why, io, wall_s);
    const bool ok = fclose(m) == 0;
    const int rc = ok ? cli_write_file(PROG, path, buf, len) : CLI_INTERNAL;
    if (!ok)
    {
        cli_error(PROG, "--report %s: out of memory", path);
    }
    free(buf);
    return rc == CLI_OK ? 0 : -1;
}

/* ---- the run ----------------------------------------------------------------------------- */

static bool io_send(void *user, const scara_frame_t *f)
{
    io_t *io = user;
    const int e = scara_socketcan_send(&io->can, f);
    if (e == 0)
    {
        return true;
    }
    if (e == ENOBUFS || e == EAGAIN)
    {
        io->enobufs++; /* queue full: the engine keeps the frame; we wait a little */
    }
    else
    {
        io->other_tx_errors++;
    }
    return false;
}

static void on_events(scara_host_t *e, unsigned ev, uint64_t t)
{
    if ((ev & SCARA_SOCKETCAN_EV_BUS_OFF) != 0u)
    {
        fprintf(stderr, PROG ": controller is bus-off\n");
        scara_host_bus_fault(e, "bus-off", t);
    }
    else if ((ev & SCARA_SOCKETCAN_EV_NO_ACK) != 0u)
    {
        fprintf(stderr, PROG ": no node acknowledges our frames (drives powered?)\n");
    }
    else if ((ev & SCARA_SOCKETCAN_EV_RESTARTED) != 0u)
    {
        fprintf(stderr, PROG ": controller restarted\n");
    }
    else if ((ev & SCARA_SOCKETCAN_EV_TX_TIMEOUT) != 0u)
    {
        fprintf(stderr, PROG ": transmit timeout\n");
    }
    else if ((ev & (SCARA_SOCKETCAN_EV_PASSIVE | SCARA_SOCKETCAN_EV_WARNING)) != 0u)
    {
        fprintf(stderr, PROG ": controller reports errors (warning or passive)\n");
    }
}

static void progress(const scara_host_t *e)
{
    fprintf(stderr, PROG ": %-6s",
            e->phase == SCARA_HOST_PH_UPLOAD ? "upload"
            : e->phase == SCARA_HOST_PH_ARM  ? "arm"
                                             : "run");
    for (unsigned i = 0; i < e->n; i++)
    {
        const scara_host_node_t *n = &e->node[i];
        if (e->phase == SCARA_HOST_PH_UPLOAD)
        {
            fprintf(stderr, "  node %u %3u%%", n->cfg.node, 100u * n->acked / n->n_segs);
        }
        else
        {
            fprintf(stderr, "  node %u k=%" PRIu32, n->cfg.node, n->run_index);
        }
    }
    fprintf(stderr, "\n");
}

static void run(scara_host_t *engine, io_t *io, const args_t *a, uint64_t t_begin)
{
    uint64_t next_progress = t_begin + 250000u;
    scara_host_result_t r = SCARA_HOST_PENDING;
    while (r == SCARA_HOST_PENDING)
    {
        r = scara_host_poll(engine, mono_us());
        if (r != SCARA_HOST_PENDING)
        {
            break;
        }
        struct pollfd pf = {io->can.fd, POLLIN, 0};
        if (poll(&pf, 1, 1) > 0 && (pf.revents & POLLIN) != 0)
        { /* 1 ms cadence */
            scara_frame_t f;
            uint64_t t;
            unsigned ev;
            while (scara_socketcan_recv(&io->can, &f, &t, &ev) == 1)
            {
                if (ev != 0u)
                {
                    on_events(engine, ev, t);
                }
                if ((f.flags & SCARA_FRAME_ERR) == 0u)
                {
                    scara_host_rx(engine, &f, t);
                }
            }
        }
        const uint64_t now = mono_us();
        if (interrupted)
        {
            scara_host_abort(engine, "interrupted", now);
        }
        else if ((double)(now - t_begin) / 1e6 > a->timeout_s)
        {
            scara_host_abort(engine, "overall timeout", now);
            engine->result = SCARA_HOST_E_TIMEOUT;
        }
        if (io->other_tx_errors > 1000u)
        {
            scara_host_bus_fault(engine, "persistent transmit errors (interface down?)", now);
        }
        if (!a->quiet && now >= next_progress)
        {
            next_progress = now + 250000u;
            progress(engine);
        }
    }
    /* flush what the engine still has queued (ABORT on failure) */
    for (int i = 0; i < 50 && engine->txq_count > 0u; i++)
    {
        (void)scara_host_poll(engine, mono_us());
        struct timespec ms = {0, 1000000L};
        nanosleep(&ms, NULL);
    }
}

int main(int argc, char **argv)
{
    static args_t a;
    static scara_host_t engine;
    const int pa = parse_args(argc, argv, &a);
    if (pa != CLI_CONTINUE)
    {
        return pa;
    }
    int code = CLI_IO;
    bool ran = false;
    const char *why = NULL;
    char why_buf[300];
    uint8_t *table = NULL;
    uint8_t *blobs[SCARA_HOST_MAX_NODES] = {NULL};
    io_t io;
    memset(&io, 0, sizeof io);
    io.can.fd = -1;
    const uint64_t t_begin = mono_us();

    uint32_t table_len = 0;
    scara_vtab_header_t h;
    table = read_file(a.table, &table_len);
    if (table == NULL)
    {
        goto out;
    }
    const scara_status_t st = scara_vtab_check(table, table_len, &h);
    if (st != SCARA_OK)
    {
        cli_error(PROG, "%s is not a valid table: %s", a.table, scara_status_str(st));
        code = CLI_INVALID_INPUT;
        goto out;
    }
    if (a.report != NULL && !report_writable(a.report))
    {
        goto out;
    }
    scara_host_node_cfg_t cfg[SCARA_HOST_MAX_NODES];
    uint32_t period_us = 1000u, max_n = 0;
    for (unsigned i = 0; i < a.nodes.n; i++)
    {
        const long j = a.joints.n != 0u ? a.joints.v[i] : (long)i + 1; /* 1-based */
        if (j > (long)h.n_joints)
        {
            cli_error(PROG, "%s has %u joint%s: no joint %ld for node %ld%s", a.table, h.n_joints,
                      h.n_joints == 1u ? "" : "s", j, a.nodes.v[i],
                      a.joints.n != 0u ? " (--joints)" : " (give --joints)");
            code = CLI_USAGE;
            goto out;
        }
        /* the blob's size is lib/vtab's (header + records of either version); the segment
         * index bounds the whole blob, header included */
        const size_t cap = scara_vtab_blob_size(&h);
        if (cap > (size_t)SCARA_PROTO_SEG_BYTES * SCARA_PROTO_MAX_SEGS)
        {
            cli_error(PROG,
                      "%s: %" PRIu32 " samples per joint, a %zu-byte upload (one upload "
                      "carries at most %u bytes)",
                      a.table, h.n_samples, cap, SCARA_PROTO_SEG_BYTES * SCARA_PROTO_MAX_SEGS);
            code = CLI_INVALID_INPUT;
            goto out;
        }
        blobs[i] = malloc(cap);
        if (blobs[i] == NULL)
        {
            cli_error(PROG, "out of memory");
            code = CLI_INTERNAL;
            goto out;
        }
        cfg[i].node = (uint8_t)a.nodes.v[i];
        cfg[i].joint = (uint8_t)(j - 1);
        cfg[i].blob = blobs[i];
        cfg[i].len = scara_host_make_blob(table, table_len, (unsigned)(j - 1), blobs[i], (uint32_t)cap,
                                          &cfg[i].table_crc, &cfg[i].n_samples, &period_us);
        if (cfg[i].len == 0u)
        { /* never upload an empty blob: the table was checked above */
            cli_error(PROG, "%s: joint %ld's upload could not be cut from the table", a.table, j);
            code = CLI_INTERNAL;
            goto out;
        }
        max_n = cfg[i].n_samples > max_n ? cfg[i].n_samples : max_n;
    }
    a.opt.period_us = period_us;
    a.opt.sid_seed = (uint8_t)((t_begin / 1000u) % 250u + 1u);
    /* this run's token: unlike any other host process's, so only this one keeps the drives
     * it arms going */
    a.opt.run_token = (uint16_t)(((t_begin ^ ((uint64_t)getpid() << 5)) % 0xFFFFu) + 1u);
    if (a.timeout_s <= 0)
    {
        a.timeout_s = 30.0 + (double)max_n * period_us / 1e6;
    }
    const scara_socketcan_filter_t flt[3] = {
        /* drive -> host functions only: EMCY 0x080+n, STATUS 0x180+n, HB 0x700+n */
        {SCARA_PROTO_FN_EMCY, SCARA_PROTO_FN_MASK},
        {SCARA_PROTO_FN_STATUS, SCARA_PROTO_FN_MASK},
        {SCARA_PROTO_FN_HB, SCARA_PROTO_FN_MASK},
    };
    scara_host_init(&engine, &a.opt, cfg, a.nodes.n, io_send, &io, t_begin);
    if (scara_socketcan_open(&io.can, a.ifname, flt, 3u, false, why_buf, sizeof why_buf) != 0)
    {
        why = why_buf; /* said by the summary below */
        code = CLI_BUS;
    }
    else
    {
        struct sigaction sa;
        memset(&sa, 0, sizeof sa);
        sa.sa_handler = on_signal;
        sigaction(SIGINT, &sa, NULL);
        sigaction(SIGTERM, &sa, NULL);
        run(&engine, &io, &a, t_begin);
        ran = true;
        code = exit_of(engine.result, interrupted != 0);
        why = engine.why;
    }
    const double wall = (double)(mono_us() - t_begin) / 1e6;
    if (!a.quiet || code != CLI_OK)
    {
        summary(stderr, &engine, ran, code, why, &io, wall);
    }
    if (a.report != NULL && write_report(a.report, &engine, ran, code, why, &io, wall) != 0 && code == CLI_OK)
    {
        code = CLI_IO; /* the run went well but its record is missing: say so */
    }
out:
    scara_socketcan_close(&io.can);
    for (unsigned i = 0; i < SCARA_HOST_MAX_NODES; i++)
    {
        free(blobs[i]);
    }
    free(table);
    return code;
}
