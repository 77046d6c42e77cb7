/* scara-stream: upload a voltage table to the joint drives over SocketCAN and play it.
 *
 *   scara-stream TABLE.vtab --if vcan0 --nodes 1,2 [--joints 0,1] [--window 64]
 *                [--clear-faults] [--start-delay TICKS] [--max-skew N]
 *                [--timeout S] [--report FILE.json] [--quiet]
 *
 * Node i of --nodes plays joint i (or the --joints list). The protocol engine is
 * firmware/host/scara_host.c (the same code the firmware tests run against simulated drives);
 * this file is the Linux I/O around it: a raw CAN socket with kernel filters, error frames,
 * ENOBUFS back-pressure (a refused write is retried after a short wait, never dropped),
 * a 1 ms poll loop that also produces the host heartbeat, progress on stderr and a report.
 *
 * Exit codes: 0 ok (every DONE CRC equals the table's), 1 usage, 2 table or socket error,
 * 3 no node / protocol mismatch, 4 upload rejected, 5 timeout, 6 bus-off / bus error,
 * 7 drive fault or abort, 8 CRC mismatch.
 */
#define _GNU_SOURCE /* POSIX clocks, sigaction, SocketCAN ioctls under -std=c11 */
#include <errno.h>
#include <inttypes.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "scara_host.h"
#include "scara_proto.h"
#include "scara_socketcan.h"

typedef struct
{
    scara_socketcan_t can;
    uint64_t enobufs;
    uint64_t other_tx_errors;
} io_t;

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

static int open_can(io_t *io, const char *ifname)
{
    /* drive -> host functions only: EMCY 0x080+n, STATUS 0x180+n, HB 0x700+n */
    const scara_socketcan_filter_t flt[3] = {
        {SCARA_PROTO_FN_EMCY, SCARA_PROTO_FN_MASK},
        {SCARA_PROTO_FN_STATUS, SCARA_PROTO_FN_MASK},
        {SCARA_PROTO_FN_HB, SCARA_PROTO_FN_MASK},
    };
    char err[256];
    if (scara_socketcan_open(&io->can, ifname, flt, 3u, false, err, sizeof err) != 0) {
        fprintf(stderr, "scara-stream: %s\n", err);
        return -1;
    }
    return 0;
}

static int parse_list(const char *s, long *out, int max)
{
    int n = 0;
    char *end = NULL;
    while (*s != '\0' && n < max) {
        out[n++] = strtol(s, &end, 0);
        if (end == s) {
            return -1;
        }
        s = *end == ',' ? end + 1 : end;
        if (*end != ',' && *end != '\0') {
            return -1;
        }
    }
    return n;
}

static void usage(void)
{
    fprintf(stderr,
            "usage: scara-stream TABLE.vtab --if IFACE --nodes 1,2 [--joints 0,1] [--window W]\n"
            "       [--clear-faults] [--start-delay TICKS] [--max-skew N] [--timeout S]\n"
            "       [--report FILE.json] [--quiet]\n"
            "exit: 0 ok, 1 usage, 2 table/socket, 3 no node, 4 upload rejected, 5 timeout,\n"
            "      6 bus error, 7 drive fault, 8 CRC mismatch\n");
}

static uint8_t *read_file(const char *path, uint32_t *len)
{
    FILE *f = fopen(path, "rb");
    if (f == NULL) {
        return NULL;
    }
    uint8_t *buf = NULL;
    if (fseek(f, 0, SEEK_END) == 0) {
        const long n = ftell(f);
        if (n > 0 && n < (1L << 26) && fseek(f, 0, SEEK_SET) == 0) {
            buf = malloc((size_t)n);
            if (buf != NULL && fread(buf, 1, (size_t)n, f) != (size_t)n) {
                free(buf);
                buf = NULL;
            }
            *len = (uint32_t)n;
        }
    }
    fclose(f);
    return buf;
}

static void on_events(scara_host_t *e, unsigned ev, uint64_t t)
{
    if ((ev & SCARA_SOCKETCAN_EV_BUS_OFF) != 0u) {
        fprintf(stderr, "scara-stream: controller is bus-off\n");
        scara_host_bus_fault(e, "bus-off", t);
    } else if ((ev & SCARA_SOCKETCAN_EV_NO_ACK) != 0u) {
        fprintf(stderr, "scara-stream: no node acknowledges our frames (drives powered?)\n");
    } else if ((ev & SCARA_SOCKETCAN_EV_RESTARTED) != 0u) {
        fprintf(stderr, "scara-stream: controller restarted\n");
    } else if ((ev & SCARA_SOCKETCAN_EV_TX_TIMEOUT) != 0u) {
        fprintf(stderr, "scara-stream: transmit timeout\n");
    } else if ((ev & (SCARA_SOCKETCAN_EV_PASSIVE | SCARA_SOCKETCAN_EV_WARNING)) != 0u) {
        fprintf(stderr, "scara-stream: controller reports errors (warning or passive)\n");
    }
}

static void report(FILE *out, const scara_host_t *e, const io_t *io, double wall_s, bool json)
{
    uint64_t t0 = UINT64_MAX, t1 = 0;
    uint32_t data = 0, resent = 0;
    for (unsigned i = 0; i < e->n; i++) {
        const scara_host_node_t *n = &e->node[i];
        if (n->upload_t0_us != 0u && n->upload_t0_us < t0) {
            t0 = n->upload_t0_us;
        }
        if (n->upload_t1_us > t1) {
            t1 = n->upload_t1_us;
        }
        data += n->data_frames;
        resent += n->resent;
    }
    const double up_s = t1 > t0 ? (double)(t1 - t0) / 1e6 : 0.0;
    if (!json) {
        fprintf(out, "scara-stream: %s%s%s (exit %d)\n", scara_host_result_str(e->result),
                e->why != NULL ? ": " : "", e->why != NULL ? e->why : "", (int)e->result);
        if (e->why_node != 0) {
            fprintf(out, "  concerning node %d\n", e->why_node);
        }
        fprintf(out, "  upload %.3f s, %u DATA frames (%u resent), %.0f frames/s; %u frames sent, "
                     "%" PRIu64 " ENOBUFS waits, %" PRIu64 " error frames; max skew %u samples; "
                     "wall %.3f s\n",
                up_s, data, resent, up_s > 0 ? data / up_s : 0.0, e->frames_sent, io->enobufs,
                io->can.err_frames, e->max_skew_seen, wall_s);
        for (unsigned i = 0; i < e->n; i++) {
            const scara_host_node_t *n = &e->node[i];
            fprintf(out, "  node %u joint %u: table crc 0x%08" PRIx32 ", played crc 0x%08" PRIx32
                         " %s; %u uploads, %u nacks, %u ack requests, %u acks, %u errors\n",
                    n->cfg.node, n->cfg.joint, n->cfg.table_crc, n->played_crc,
                    n->played_crc == n->cfg.table_crc ? "(match)" : "(MISMATCH)", n->uploads,
                    n->nacks, n->ack_reqs, n->acks, n->errs);
        }
        return;
    }
    fprintf(out, "{\"result\": \"%s\", \"exit\": %d, \"why\": \"%s\", \"why_node\": %d, "
                 "\"upload_s\": %.6f, \"data_frames\": %u, \"resent\": %u, \"frames_sent\": %u, "
                 "\"enobufs\": %" PRIu64 ", \"error_frames\": %" PRIu64 ", \"max_skew\": %u, "
                 "\"wall_s\": %.6f, \"nodes\": [",
            scara_host_result_str(e->result), (int)e->result, e->why != NULL ? e->why : "", e->why_node,
            up_s, data, resent, e->frames_sent, io->enobufs, io->can.err_frames, e->max_skew_seen,
            wall_s);
    for (unsigned i = 0; i < e->n; i++) {
        const scara_host_node_t *n = &e->node[i];
        fprintf(out, "%s{\"node\": %u, \"joint\": %u, \"n_samples\": %" PRIu32
                     ", \"segments\": %u, \"table_crc\": %" PRIu32 ", \"played_crc\": %" PRIu32
                     ", \"uploads\": %u, \"data_frames\": %u, \"resent\": %u, \"nacks\": %u, "
                     "\"ack_reqs\": %u, \"acks\": %u, \"errors\": %u, \"upload_s\": %.6f}",
                i ? ", " : "", n->cfg.node, n->cfg.joint, n->cfg.n_samples, n->n_segs,
                n->cfg.table_crc, n->played_crc, n->uploads, n->data_frames, n->resent, n->nacks,
                n->ack_reqs, n->acks, n->errs,
                n->upload_t1_us > n->upload_t0_us ? (double)(n->upload_t1_us - n->upload_t0_us) / 1e6
                                                  : 0.0);
    }
    fprintf(out, "]}\n");
}

int main(int argc, char **argv)
{
    const char *path = NULL, *ifname = NULL, *report_path = NULL;
    long nodes[SCARA_HOST_MAX_NODES], joints[SCARA_HOST_MAX_NODES];
    int n_nodes = 0, n_joints = 0;
    scara_host_opts_t opt;
    scara_host_default_opts(&opt);
    double timeout_s = 0;
    bool quiet = false;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (strcmp(a, "--if") == 0 && v) { ifname = v; i++; }
        else if (strcmp(a, "--nodes") == 0 && v) { n_nodes = parse_list(v, nodes, SCARA_HOST_MAX_NODES); i++; }
        else if (strcmp(a, "--joints") == 0 && v) { n_joints = parse_list(v, joints, SCARA_HOST_MAX_NODES); i++; }
        else if (strcmp(a, "--window") == 0 && v) { opt.window = (uint8_t)strtol(v, NULL, 0); i++; }
        else if (strcmp(a, "--start-delay") == 0 && v) { opt.start_delay_ticks = (uint16_t)strtol(v, NULL, 0); i++; }
        else if (strcmp(a, "--max-skew") == 0 && v) { opt.max_skew = (uint32_t)strtol(v, NULL, 0); i++; }
        else if (strcmp(a, "--hb-timeout-ms") == 0 && v) { opt.drive_hb_timeout_us = 1000u * (uint32_t)strtol(v, NULL, 0); i++; }
        else if (strcmp(a, "--timeout") == 0 && v) { timeout_s = strtod(v, NULL); i++; }
        else if (strcmp(a, "--report") == 0 && v) { report_path = v; i++; }
        else if (strcmp(a, "--clear-faults") == 0) { opt.clear_faults = true; }
        else if (strcmp(a, "--quiet") == 0) { quiet = true; }
        else if (strcmp(a, "-h") == 0 || strcmp(a, "--help") == 0) { usage(); return 0; }
        else if (a[0] != '-' && path == NULL) { path = a; }
        else { usage(); return 1; }
    }
    if (path == NULL || ifname == NULL || n_nodes <= 0 || (n_joints != 0 && n_joints != n_nodes) ||
        opt.window < 2u) {
        usage();
        return 1;
    }
    uint32_t table_len = 0;
    uint8_t *table = read_file(path, &table_len);
    if (table == NULL) {
        fprintf(stderr, "scara-stream: cannot read %s\n", path);
        return 2;
    }
    scara_host_node_cfg_t cfg[SCARA_HOST_MAX_NODES];
    uint8_t *blobs[SCARA_HOST_MAX_NODES] = {NULL};
    uint32_t period_us = 1000u, max_n = 0;
    for (int i = 0; i < n_nodes; i++) {
        const long j = n_joints ? joints[i] : i;
        if (nodes[i] < 1 || nodes[i] > 126 || j < 0 || j > 2) {
            usage();
            return 1;
        }
        blobs[i] = malloc(table_len);
        cfg[i].node = (uint8_t)nodes[i];
        cfg[i].joint = (uint8_t)j;
        cfg[i].blob = blobs[i];
        cfg[i].len = blobs[i] == NULL ? 0u
                                      : scara_host_make_blob(table, table_len, (unsigned)j, blobs[i], table_len,
                                                     &cfg[i].table_crc, &cfg[i].n_samples, &period_us);
        if (cfg[i].len == 0u) {
            fprintf(stderr, "scara-stream: %s is not a valid table with joint %ld\n", path, j);
            return 2;
        }
        if (cfg[i].len > 64u + 2u * 49000u) {
            fprintf(stderr, "scara-stream: joint %ld has more samples than one upload can carry\n", j);
            return 2;
        }
        max_n = cfg[i].n_samples > max_n ? cfg[i].n_samples : max_n;
    }
    opt.period_us = period_us;
    opt.sid_seed = (uint8_t)((mono_us() / 1000u) % 250u + 1u);
    if (timeout_s <= 0) {
        timeout_s = 30.0 + (double)max_n * period_us / 1e6;
    }
    io_t io;
    memset(&io, 0, sizeof io);
    if (open_can(&io, ifname) != 0) {
        return 2;
    }
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);

    static scara_host_t engine;
    const uint64_t t_begin = mono_us();
    scara_host_init(&engine, &opt, cfg, (unsigned)n_nodes, io_send, &io, t_begin);
    uint64_t next_progress = t_begin + 250000u;
    scara_host_result_t r = SCARA_HOST_PENDING;
    while (r == SCARA_HOST_PENDING) {
        r = scara_host_poll(&engine, mono_us());
        if (r != SCARA_HOST_PENDING) {
            break;
        }
        struct pollfd pf = {io.can.fd, POLLIN, 0};
        if (poll(&pf, 1, 1) > 0 && (pf.revents & POLLIN) != 0) { /* 1 ms cadence */
            scara_frame_t f;
            uint64_t t;
            unsigned ev;
            while (scara_socketcan_recv(&io.can, &f, &t, &ev) == 1) {
                if (ev != 0u) {
                    on_events(&engine, ev, t);
                }
                if ((f.flags & SCARA_FRAME_ERR) == 0u) {
                    scara_host_rx(&engine, &f, t);
                }
            }
        }
        const uint64_t now = mono_us();
        if (interrupted) {
            scara_host_abort(&engine, "interrupted", now);
        } else if ((double)(now - t_begin) / 1e6 > timeout_s) {
            scara_host_abort(&engine, "overall timeout", now);
            engine.result = SCARA_HOST_E_TIMEOUT;
        }
        if (io.other_tx_errors > 1000u) {
            scara_host_bus_fault(&engine, "persistent transmit errors (interface down?)", now);
        }
        if (!quiet && now >= next_progress) {
            next_progress = now + 250000u;
            fprintf(stderr, "scara-stream: %-6s",
                    engine.phase == SCARA_HOST_PH_UPLOAD ? "upload" : engine.phase == SCARA_HOST_PH_ARM ? "arm"
                                                                                        : "run");
            for (unsigned i = 0; i < engine.n; i++) {
                const scara_host_node_t *n = &engine.node[i];
                if (engine.phase == SCARA_HOST_PH_UPLOAD) {
                    fprintf(stderr, "  node %u %3u%%", n->cfg.node, 100u * n->acked / n->n_segs);
                } else {
                    fprintf(stderr, "  node %u k=%" PRIu32, n->cfg.node, n->run_index);
                }
            }
            fprintf(stderr, "\n");
        }
    }
    /* flush what the engine still has queued (ABORT on failure) */
    for (int i = 0; i < 50 && engine.txq_count > 0u; i++) {
        (void)scara_host_poll(&engine, mono_us());
        struct timespec ms = {0, 1000000L};
        nanosleep(&ms, NULL);
    }
    const double wall = (double)(mono_us() - t_begin) / 1e6;
    report(stderr, &engine, &io, wall, false);
    if (report_path != NULL) {
        FILE *f = fopen(report_path, "w");
        if (f != NULL) {
            report(f, &engine, &io, wall, true);
            fclose(f);
        }
    }
    scara_socketcan_close(&io.can);
    for (int i = 0; i < n_nodes; i++) {
        free(blobs[i]);
    }
    free(table);
    return (int)engine.result;
}
