/* scara-stream: upload a voltage table to the joint drives over SocketCAN and play it.
 *
 *   scara-stream TABLE.vtab --if vcan0 --nodes 1,2 [--joints 0,1] [--window 64]
 *                [--clear-faults] [--start-delay MS] [--max-skew N] [--hb-timeout-ms MS]
 *                [--timeout S] [--log-decimation N] [--report FILE.json|-] [--quiet]
 *
 * Node i of --nodes plays joint i (or the --joints list). The protocol engine is
 * firmware/host/scara_host.c (the same code the firmware tests run against simulated drives);
 * this file is the Linux I/O around it: the SocketCAN socket (firmware/port/linux), ENOBUFS
 * back-pressure (a refused write is retried after a short wait, never dropped), a 1 ms poll
 * loop that also produces the host heartbeat, progress on stderr and a report.
 *
 * The report (--report) is JSON, written whole or not at all: a regular file is replaced
 * atomically; a special file (/dev/null, a FIFO, a terminal) is written into, never replaced;
 * "-" is stdout. Its folder is checked before the run, so a 15 s run is not wasted on a path
 * that cannot be written; a write that fails at the end is reported and changes the exit code.
 *
 * Exit codes: 0 ok (every DONE CRC equals the table's), 1 usage, 2 table, socket or report
 * file error, 3 no node / protocol mismatch, 4 upload rejected, 5 timeout, 6 bus-off / bus
 * error, 7 drive fault or abort, 8 CRC mismatch.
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

#include "atomic_file.h"
#include "scara_host.h"
#include "scara_proto.h"
#include "scara_socketcan.h"
#include "scara_vtab.h"

#define PROG "scara-stream"
#define EXIT_USAGE 1
#define EXIT_IO 2 /* table, socket or report file; the engine's results are 0 and 3..8 */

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
    unsigned n_nodes;
    long nodes[SCARA_HOST_MAX_NODES];
    unsigned n_joints;
    long joints[SCARA_HOST_MAX_NODES];
    scara_host_opts_t opt;
    double timeout_s;
    bool quiet;
} args_t;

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

static void usage(FILE *out)
{
    fprintf(out,
            "usage: " PROG " TABLE.vtab --if IFACE --nodes 1,2 [--joints 0,1] [--window W]\n"
            "       [--clear-faults] [--start-delay MS] [--max-skew N] [--hb-timeout-ms MS]\n"
            "       [--timeout S] [--log-decimation N] [--report FILE.json|-] [--quiet]\n"
            "Upload TABLE to the drives (node i plays joint i, or --joints) and play it.\n"
            "  --nodes      1..%u distinct CAN node ids, 1..%u\n"
            "  --joints     one distinct table joint (0-based) per node\n"
            "  --window     upload window in segments, 2..%u (64)\n"
            "  --start-delay  START to sample 0, 1..10000 ms (50)\n"
            "  --max-skew   largest index difference between drives, 1..100000 samples (4)\n"
            "  --hb-timeout-ms  drive heartbeat silence that fails the run, 10..60000 (200)\n"
            "  --timeout    overall limit in seconds (30 + the table's duration)\n"
            "  --log-decimation  drive log records (LOG_Nn) every N samples while playing,\n"
            "               0..255 (0: off); record them with python -m can.logger\n"
            "  --report     write a JSON report (regular files are replaced atomically)\n"
            "exit: 0 ok, 1 usage, 2 table/socket/report file, 3 no node, 4 upload rejected,\n"
            "      5 timeout, 6 bus error, 7 drive fault, 8 CRC mismatch\n",
            SCARA_HOST_MAX_NODES, SCARA_PROTO_MAX_NODE, 128u);
}

/* A whole decimal number in lo..hi, or a message naming the option. */
static bool arg_long(const char *opt, const char *v, long lo, long hi, long *out)
{
    char *end = NULL;
    errno = 0;
    const long x = strtol(v, &end, 10);
    if (v[0] == '\0' || *end != '\0' || errno == ERANGE) {
        fprintf(stderr, PROG ": %s '%s': not a whole number\n", opt, v);
        return false;
    }
    if (x < lo || x > hi) {
        fprintf(stderr, PROG ": %s %ld: out of range %ld..%ld\n", opt, x, lo, hi);
        return false;
    }
    *out = x;
    return true;
}

/* A comma-separated list of 1..max distinct whole numbers in lo..hi. */
static bool arg_list(const char *opt, const char *v, long lo, long hi, long *out, unsigned max,
                     unsigned *n)
{
    char buf[256];
    if (strlen(v) >= sizeof buf) {
        fprintf(stderr, PROG ": %s: list too long\n", opt);
        return false;
    }
    memcpy(buf, v, strlen(v) + 1u);
    *n = 0u;
    char *save = NULL;
    const char *sep = ",";
    if (buf[0] == '\0' || buf[0] == ',' || buf[strlen(buf) - 1u] == ',' || strstr(buf, ",,")) {
        fprintf(stderr, PROG ": %s '%s': empty entry\n", opt, v);
        return false;
    }
    for (char *tok = strtok_r(buf, sep, &save); tok != NULL; tok = strtok_r(NULL, sep, &save)) {
        if (*n >= max) {
            fprintf(stderr, PROG ": %s '%s': at most %u entries\n", opt, v, max);
            return false;
        }
        long x;
        if (!arg_long(opt, tok, lo, hi, &x)) {
            return false;
        }
        for (unsigned i = 0; i < *n; i++) {
            if (out[i] == x) {
                fprintf(stderr, PROG ": %s '%s': %ld given twice\n", opt, v, x);
                return false;
            }
        }
        out[(*n)++] = x;
    }
    return true;
}

/* 0 ok, 1 usage error (message printed), -1 --help was printed. */
static int parse_args(int argc, char **argv, args_t *a)
{
    enum { O_IF = 256, O_NODES, O_JOINTS, O_WINDOW, O_START_DELAY, O_MAX_SKEW, O_HB, O_TIMEOUT,
           O_REPORT, O_LOG, O_CLEAR, O_QUIET, O_HELP };
    static const struct option longopts[] = {
        {"if", required_argument, NULL, O_IF},
        {"nodes", required_argument, NULL, O_NODES},
        {"joints", required_argument, NULL, O_JOINTS},
        {"window", required_argument, NULL, O_WINDOW},
        {"start-delay", required_argument, NULL, O_START_DELAY},
        {"max-skew", required_argument, NULL, O_MAX_SKEW},
        {"hb-timeout-ms", required_argument, NULL, O_HB},
        {"timeout", required_argument, NULL, O_TIMEOUT},
        {"report", required_argument, NULL, O_REPORT},
        {"log-decimation", required_argument, NULL, O_LOG},
        {"clear-faults", no_argument, NULL, O_CLEAR},
        {"quiet", no_argument, NULL, O_QUIET},
        {"help", no_argument, NULL, O_HELP},
        {NULL, 0, NULL, 0},
    };
    memset(a, 0, sizeof *a);
    scara_host_default_opts(&a->opt);
    opterr = 0;
    optind = 1;
    int c;
    long x;
    while ((c = getopt_long(argc, argv, ":h", longopts, NULL)) != -1) {
        switch (c) {
        case O_IF:
            a->ifname = optarg;
            break;
        case O_NODES:
            if (!arg_list("--nodes", optarg, 1, (long)SCARA_PROTO_MAX_NODE, a->nodes,
                          SCARA_HOST_MAX_NODES, &a->n_nodes)) {
                return 1;
            }
            break;
        case O_JOINTS:
            if (!arg_list("--joints", optarg, 0, (long)SCARA_VTAB_MAX_JOINTS - 1, a->joints,
                          SCARA_HOST_MAX_NODES, &a->n_joints)) {
                return 1;
            }
            break;
        case O_WINDOW:
            if (!arg_long("--window", optarg, 2, 128, &x)) {
                return 1;
            }
            a->opt.window = (uint8_t)x;
            break;
        case O_START_DELAY:
            if (!arg_long("--start-delay", optarg, 1, 10000, &x)) {
                return 1;
            }
            a->opt.start_delay_us = 1000u * (uint32_t)x;
            break;
        case O_MAX_SKEW:
            if (!arg_long("--max-skew", optarg, 1, 100000, &x)) {
                return 1;
            }
            a->opt.max_skew = (uint32_t)x;
            break;
        case O_HB:
            if (!arg_long("--hb-timeout-ms", optarg, 10, 60000, &x)) {
                return 1;
            }
            a->opt.drive_hb_timeout_us = 1000u * (uint32_t)x;
            break;
        case O_TIMEOUT: {
            char *end = NULL;
            a->timeout_s = strtod(optarg, &end);
            if (optarg[0] == '\0' || *end != '\0' || !isfinite(a->timeout_s) ||
                a->timeout_s <= 0.0 || a->timeout_s > 86400.0) {
                fprintf(stderr, PROG ": --timeout '%s': not a number of seconds in (0, 86400]\n",
                        optarg);
                return 1;
            }
            break;
        }
        case O_REPORT:
            a->report = optarg;
            break;
        case O_LOG:
            if (!arg_long("--log-decimation", optarg, 0, 255, &x)) {
                return 1;
            }
            a->opt.log_decimation = (uint8_t)x;
            break;
        case O_CLEAR:
            a->opt.clear_faults = true;
            break;
        case O_QUIET:
            a->quiet = true;
            break;
        case 'h':
        case O_HELP:
            usage(stdout);
            return -1;
        case ':':
            fprintf(stderr, PROG ": %s needs a value\n", argv[optind - 1]);
            return 1;
        case '?':
        default:
            fprintf(stderr, PROG ": unknown option '%s'\n", argv[optind - 1]);
            return 1;
        }
    }
    for (int i = optind; i < argc; i++) {
        if (a->table != NULL) {
            fprintf(stderr, PROG ": more than one table given ('%s' and '%s')\n", a->table,
                    argv[i]);
            return 1;
        }
        a->table = argv[i];
    }
    const char *missing = a->table == NULL     ? "TABLE.vtab"
                          : a->ifname == NULL  ? "--if IFACE"
                          : a->n_nodes == 0u   ? "--nodes"
                                               : NULL;
    if (missing != NULL) {
        fprintf(stderr, PROG ": missing %s (see --help)\n", missing);
        return 1;
    }
    if (a->n_joints != 0u && a->n_joints != a->n_nodes) {
        fprintf(stderr, PROG ": --joints has %u entries, --nodes %u\n", a->n_joints, a->n_nodes);
        return 1;
    }
    return 0;
}

/* ---- the table --------------------------------------------------------------------------- */

static uint8_t *read_file(const char *path, uint32_t *len)
{
    /* no table is larger than this (lib/vtab): a longer file is refused without reading on */
    const size_t limit = SCARA_VTAB_HEADER_SIZE + 2u * SCARA_VTAB_MAX_JOINTS *
                         (size_t)SCARA_VTAB_MAX_SAMPLES + 4u;
    FILE *f = fopen(path, "rb");
    if (f == NULL) {
        fprintf(stderr, PROG ": cannot read %s: %s\n", path, strerror(errno));
        return NULL;
    }
    size_t cap = 0, n = 0;
    uint8_t *buf = NULL;
    const char *problem = NULL;
    while (problem == NULL) {
        if (n == cap) {
            if (cap > limit) {
                problem = "larger than any table";
                break;
            }
            cap = cap == 0u ? 65536u : 2u * cap;
            uint8_t *bigger = realloc(buf, cap);
            if (bigger == NULL) {
                problem = "out of memory";
                break;
            }
            buf = bigger;
        }
        const size_t got = fread(buf + n, 1, cap - n, f);
        n += got;
        if (got == 0u) {
            problem = ferror(f) ? strerror(errno) : NULL;
            break;
        }
    }
    fclose(f);
    if (problem == NULL && n > limit) {
        problem = "larger than any table";
    }
    if (problem != NULL) {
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
    for (; s != NULL && *s != '\0'; s++) {
        const unsigned char ch = (unsigned char)*s;
        if (ch == '"' || ch == '\\') {
            fprintf(out, "\\%c", ch);
        } else if (ch < 0x20u) {
            fprintf(out, "\\u%04x", ch);
        } else {
            fputc(ch, out);
        }
    }
    fputc('"', out);
}

/* The report's destination, checked before the run: false (and a message) if it cannot be
 * written. A special file is only written into, so there is nothing to check beforehand. */
static bool report_writable(const char *path)
{
    struct stat st;
    if (strcmp(path, "-") == 0) {
        return true;
    }
    if (stat(path, &st) == 0) {
        if (S_ISDIR(st.st_mode)) {
            fprintf(stderr, PROG ": --report %s: is a folder\n", path);
            return false;
        }
        if (!S_ISREG(st.st_mode)) {
            return true;
        }
    } else if (errno != ENOENT) {
        fprintf(stderr, PROG ": --report %s: %s\n", path, strerror(errno));
        return false;
    }
    char *copy = strdup(path);
    if (copy == NULL) {
        fprintf(stderr, PROG ": out of memory\n");
        return false;
    }
    const char *dir = dirname(copy);
    const bool ok = access(dir, W_OK) == 0;
    if (!ok) {
        fprintf(stderr, PROG ": --report %s: cannot write into %s: %s\n", path, dir,
                strerror(errno));
    }
    free(copy);
    return ok;
}

static int write_into(FILE *f, const char *path, const char *buf, size_t len, bool close_it)
{
    const bool ok = fwrite(buf, 1, len, f) == len;
    const bool flushed = close_it ? fclose(f) == 0 : fflush(f) == 0;
    if (!ok || !flushed) {
        fprintf(stderr, PROG ": --report %s: write failed: %s\n", path, strerror(errno));
        return -1;
    }
    return 0;
}

/* Replace a regular file atomically; write into a special file; "-" is stdout. */
static int write_report_file(const char *path, const char *buf, size_t len)
{
    struct stat st;
    if (strcmp(path, "-") == 0) {
        return write_into(stdout, "-", buf, len, false);
    }
    if (stat(path, &st) == 0 && !S_ISREG(st.st_mode)) {
        FILE *f = fopen(path, "w");
        if (f == NULL) {
            fprintf(stderr, PROG ": --report %s: %s\n", path, strerror(errno));
            return -1;
        }
        return write_into(f, path, buf, len, true);
    }
    char err[512];
    if (atomic_write_file(path, buf, len, err, sizeof err) != 0) {
        fprintf(stderr, PROG ": --report %s\n", err);
        return -1;
    }
    return 0;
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
    for (unsigned i = 0; i < e->n; i++) {
        const scara_host_node_t *n = &e->node[i];
        if (n->upload_t0_us != 0u && n->upload_t0_us < t0) {
            t0 = n->upload_t0_us;
        }
        if (n->upload_t1_us > t1) {
            t1 = n->upload_t1_us;
        }
        t.data += n->data_frames;
        t.resent += n->resent;
    }
    t.upload_s = t1 > t0 ? (double)(t1 - t0) / 1e6 : 0.0;
    return t;
}

static void summary(FILE *out, const scara_host_t *e, int code, const char *why, const io_t *io,
                    double wall_s)
{
    const totals_t t = totals(e);
    fprintf(out, PROG ": %s%s%s (exit %d)\n",
            code == EXIT_IO ? "not run" : scara_host_result_str(e->result),
            why != NULL ? ": " : "", why != NULL ? why : "", code);
    if (e->why_node != 0) {
        fprintf(out, "  concerning node %d\n", e->why_node);
    }
    if (code == EXIT_IO) {
        return;
    }
    fprintf(out, "  upload %.3f s, %" PRIu32 " DATA frames (%" PRIu32 " resent), %.0f frames/s; "
                 "%" PRIu32 " frames sent, %" PRIu64 " ENOBUFS waits, %" PRIu64
                 " error frames; max skew %" PRIu32 " samples; wall %.3f s\n",
            t.upload_s, t.data, t.resent, t.upload_s > 0 ? t.data / t.upload_s : 0.0,
            e->frames_sent, io->enobufs, io->can.err_frames, e->max_skew_seen, wall_s);
    for (unsigned i = 0; i < e->n; i++) {
        const scara_host_node_t *n = &e->node[i];
        fprintf(out, "  node %u joint %u: table crc 0x%08" PRIx32 ", played crc 0x%08" PRIx32
                     " %s; %" PRIu32 " uploads, %" PRIu32 " nacks, %" PRIu32 " ack requests, %" PRIu32
                     " acks, %" PRIu32 " errors\n",
                n->cfg.node, n->cfg.joint, n->cfg.table_crc, n->played_crc,
                n->played_crc == n->cfg.table_crc ? "(match)" : "(MISMATCH)", n->uploads,
                n->nacks, n->ack_reqs, n->acks, n->errs);
    }
}

static void report_json(FILE *out, const scara_host_t *e, int code, const char *why,
                        const io_t *io, double wall_s)
{
    const totals_t t = totals(e);
    fprintf(out, "{\"result\": ");
    json_str(out, code == EXIT_IO ? "not run" : scara_host_result_str(e->result));
    fprintf(out, ", \"exit\": %d, \"why\": ", code);
    json_str(out, why);
    fprintf(out, ", \"why_node\": %d, \"upload_s\": %.6f, \"data_frames\": %" PRIu32
                 ", \"resent\": %" PRIu32 ", \"frames_sent\": %" PRIu32 ", \"enobufs\": %" PRIu64
                 ", \"error_frames\": %" PRIu64 ", \"max_skew\": %" PRIu32
                 ", \"wall_s\": %.6f, \"nodes\": [",
            e->why_node, t.upload_s, t.data, t.resent, e->frames_sent, io->enobufs,
            io->can.err_frames, e->max_skew_seen, wall_s);
    for (unsigned i = 0; i < e->n; i++) {
        const scara_host_node_t *n = &e->node[i];
        fprintf(out, "%s{\"node\": %u, \"joint\": %u, \"n_samples\": %" PRIu32
                     ", \"segments\": %u, \"table_crc\": %" PRIu32 ", \"played_crc\": %" PRIu32
                     ", \"uploads\": %" PRIu32 ", \"data_frames\": %" PRIu32 ", \"resent\": %" PRIu32
                     ", \"nacks\": %" PRIu32 ", \"ack_reqs\": %" PRIu32 ", \"acks\": %" PRIu32
                     ", \"errors\": %" PRIu32 ", \"upload_s\": %.6f}",
                i ? ", " : "", n->cfg.node, n->cfg.joint, n->cfg.n_samples, n->n_segs,
                n->cfg.table_crc, n->played_crc, n->uploads, n->data_frames, n->resent, n->nacks,
                n->ack_reqs, n->acks, n->errs,
                n->upload_t1_us > n->upload_t0_us
                    ? (double)(n->upload_t1_us - n->upload_t0_us) / 1e6
                    : 0.0);
    }
    fprintf(out, "]}\n");
}

/* 0, or -1 with a message printed. */
static int write_report(const char *path, const scara_host_t *e, int code, const char *why,
                        const io_t *io, double wall_s)
{
    char *buf = NULL;
    size_t len = 0;
    FILE *m = open_memstream(&buf, &len);
    if (m == NULL) {
        fprintf(stderr, PROG ": --report %s: %s\n", path, strerror(errno));
        return -1;
    }
    report_json(m, e, code, why, io, wall_s);
    const bool ok = fclose(m) == 0;
    const int rc = ok ? write_report_file(path, buf, len) : -1;
    if (!ok) {
        fprintf(stderr, PROG ": --report %s: out of memory\n", path);
    }
    free(buf);
    return rc;
}

/* ---- the run ----------------------------------------------------------------------------- */

static bool io_send(void *user, const scara_frame_t *f)
{
    io_t *io = user;
    const int e = scara_socketcan_send(&io->can, f);
    if (e == 0) {
        return true;
    }
    if (e == ENOBUFS || e == EAGAIN) {
        io->enobufs++; /* queue full: the engine keeps the frame; we wait a little */
    } else {
        io->other_tx_errors++;
    }
    return false;
}

static void on_events(scara_host_t *e, unsigned ev, uint64_t t)
{
    if ((ev & SCARA_SOCKETCAN_EV_BUS_OFF) != 0u) {
        fprintf(stderr, PROG ": controller is bus-off\n");
        scara_host_bus_fault(e, "bus-off", t);
    } else if ((ev & SCARA_SOCKETCAN_EV_NO_ACK) != 0u) {
        fprintf(stderr, PROG ": no node acknowledges our frames (drives powered?)\n");
    } else if ((ev & SCARA_SOCKETCAN_EV_RESTARTED) != 0u) {
        fprintf(stderr, PROG ": controller restarted\n");
    } else if ((ev & SCARA_SOCKETCAN_EV_TX_TIMEOUT) != 0u) {
        fprintf(stderr, PROG ": transmit timeout\n");
    } else if ((ev & (SCARA_SOCKETCAN_EV_PASSIVE | SCARA_SOCKETCAN_EV_WARNING)) != 0u) {
        fprintf(stderr, PROG ": controller reports errors (warning or passive)\n");
    }
}

static void progress(const scara_host_t *e)
{
    fprintf(stderr, PROG ": %-6s",
            e->phase == SCARA_HOST_PH_UPLOAD ? "upload" : e->phase == SCARA_HOST_PH_ARM ? "arm"
                                                                                      : "run");
    for (unsigned i = 0; i < e->n; i++) {
        const scara_host_node_t *n = &e->node[i];
        if (e->phase == SCARA_HOST_PH_UPLOAD) {
            fprintf(stderr, "  node %u %3u%%", n->cfg.node, 100u * n->acked / n->n_segs);
        } else {
            fprintf(stderr, "  node %u k=%" PRIu32, n->cfg.node, n->run_index);
        }
    }
    fprintf(stderr, "\n");
}

static void run(scara_host_t *engine, io_t *io, const args_t *a, uint64_t t_begin)
{
    uint64_t next_progress = t_begin + 250000u;
    scara_host_result_t r = SCARA_HOST_PENDING;
    while (r == SCARA_HOST_PENDING) {
        r = scara_host_poll(engine, mono_us());
        if (r != SCARA_HOST_PENDING) {
            break;
        }
        struct pollfd pf = {io->can.fd, POLLIN, 0};
        if (poll(&pf, 1, 1) > 0 && (pf.revents & POLLIN) != 0) { /* 1 ms cadence */
            scara_frame_t f;
            uint64_t t;
            unsigned ev;
            while (scara_socketcan_recv(&io->can, &f, &t, &ev) == 1) {
                if (ev != 0u) {
                    on_events(engine, ev, t);
                }
                if ((f.flags & SCARA_FRAME_ERR) == 0u) {
                    scara_host_rx(engine, &f, t);
                }
            }
        }
        const uint64_t now = mono_us();
        if (interrupted) {
            scara_host_abort(engine, "interrupted", now);
        } else if ((double)(now - t_begin) / 1e6 > a->timeout_s) {
            scara_host_abort(engine, "overall timeout", now);
            engine->result = SCARA_HOST_E_TIMEOUT;
        }
        if (io->other_tx_errors > 1000u) {
            scara_host_bus_fault(engine, "persistent transmit errors (interface down?)", now);
        }
        if (!a->quiet && now >= next_progress) {
            next_progress = now + 250000u;
            progress(engine);
        }
    }
    /* flush what the engine still has queued (ABORT on failure) */
    for (int i = 0; i < 50 && engine->txq_count > 0u; i++) {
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
    if (pa != 0) {
        return pa < 0 ? 0 : EXIT_USAGE;
    }
    int code = EXIT_IO;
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
    if (table == NULL) {
        goto out;
    }
    const scara_status_t st = scara_vtab_check(table, table_len, &h);
    if (st != SCARA_OK) {
        fprintf(stderr, PROG ": %s is not a valid table: %s\n", a.table, scara_status_str(st));
        goto out;
    }
    if (a.report != NULL && !report_writable(a.report)) {
        goto out;
    }
    scara_host_node_cfg_t cfg[SCARA_HOST_MAX_NODES];
    uint32_t period_us = 1000u, max_n = 0;
    for (unsigned i = 0; i < a.n_nodes; i++) {
        const long j = a.n_joints != 0u ? a.joints[i] : (long)i;
        if (j >= (long)h.n_joints) {
            fprintf(stderr, PROG ": %s has %u joint%s: no joint %ld for node %ld%s\n", a.table,
                    h.n_joints, h.n_joints == 1u ? "" : "s", j, a.nodes[i],
                    a.n_joints != 0u ? " (--joints)" : " (give --joints)");
            code = EXIT_USAGE;
            goto out;
        }
        const uint32_t cap = SCARA_VTAB_HEADER_SIZE + 2u * h.n_samples;
        if (cap > SCARA_VTAB_HEADER_SIZE + SCARA_PROTO_SEG_BYTES * SCARA_PROTO_MAX_SEGS) {
            fprintf(stderr, PROG ": %s: %" PRIu32 " samples per joint, more than one upload "
                            "can carry\n", a.table, h.n_samples);
            goto out;
        }
        blobs[i] = malloc(cap);
        if (blobs[i] == NULL) {
            fprintf(stderr, PROG ": out of memory\n");
            goto out;
        }
        cfg[i].node = (uint8_t)a.nodes[i];
        cfg[i].joint = (uint8_t)j;
        cfg[i].blob = blobs[i];
        cfg[i].len = scara_host_make_blob(table, table_len, (unsigned)j, blobs[i], cap,
                                          &cfg[i].table_crc, &cfg[i].n_samples, &period_us);
        max_n = cfg[i].n_samples > max_n ? cfg[i].n_samples : max_n;
    }
    a.opt.period_us = period_us;
    a.opt.sid_seed = (uint8_t)((t_begin / 1000u) % 250u + 1u);
    /* this run's token: unlike any other host process's, so only this one keeps the drives
     * it arms going */
    a.opt.run_token = (uint16_t)(((t_begin ^ ((uint64_t)getpid() << 5)) % 0xFFFFu) + 1u);
    if (a.timeout_s <= 0) {
        a.timeout_s = 30.0 + (double)max_n * period_us / 1e6;
    }
    const scara_socketcan_filter_t flt[3] = {
        /* drive -> host functions only: EMCY 0x080+n, STATUS 0x180+n, HB 0x700+n */
        {SCARA_PROTO_FN_EMCY, SCARA_PROTO_FN_MASK},
        {SCARA_PROTO_FN_STATUS, SCARA_PROTO_FN_MASK},
        {SCARA_PROTO_FN_HB, SCARA_PROTO_FN_MASK},
    };
    scara_host_init(&engine, &a.opt, cfg, a.n_nodes, io_send, &io, t_begin);
    if (scara_socketcan_open(&io.can, a.ifname, flt, 3u, false, why_buf, sizeof why_buf) != 0) {
        why = why_buf; /* said by the summary below */
        code = EXIT_IO;
    } else {
        struct sigaction sa;
        memset(&sa, 0, sizeof sa);
        sa.sa_handler = on_signal;
        sigaction(SIGINT, &sa, NULL);
        sigaction(SIGTERM, &sa, NULL);
        run(&engine, &io, &a, t_begin);
        code = (int)engine.result;
        why = engine.why;
    }
    const double wall = (double)(mono_us() - t_begin) / 1e6;
    if (!a.quiet || code != 0) {
        summary(stderr, &engine, code, why, &io, wall);
    }
    if (a.report != NULL && write_report(a.report, &engine, code, why, &io, wall) != 0 &&
        code == 0) {
        code = EXIT_IO; /* the run went well but its record is missing: say so */
    }
out:
    scara_socketcan_close(&io.can);
    for (unsigned i = 0; i < SCARA_HOST_MAX_NODES; i++) {
        free(blobs[i]);
    }
    free(table);
    return code;
}
