/* scara-stream: upload a voltage table to the joint drives over SocketCAN and play it.
 *
 *   scara-stream TABLE.vtab --if vcan0 --nodes 1,2 [--joints 0,1] [--window 64]
 *                [--clear-faults] [--start-delay TICKS] [--max-skew N]
 *                [--timeout S] [--report FILE.json] [--quiet]
 *
 * Node i of --nodes plays joint i (or the --joints list). The protocol engine is
 * tools/can/stream_engine.c (the same code the firmware tests run against simulated drives);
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
#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include "../can/stream_engine.h"

typedef struct
{
    int sock;
    uint64_t enobufs;
    uint64_t other_tx_errors;
    uint64_t err_frames;
} io_t;

static volatile sig_atomic_t interrupted;

static void on_signal(int sig)
{
    (void)sig;
    interrupted = 1;
}

static uint64_t mono_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000u + (uint64_t)ts.tv_nsec / 1000u;
}

static bool io_send(void *user, const scara_frame_t *f)
{
    io_t *io = user;
    struct can_frame cf;
    memset(&cf, 0, sizeof cf);
    cf.can_id = f->id & CAN_SFF_MASK;
    cf.len = f->len;
    memcpy(cf.data, f->data, f->len);
    if (write(io->sock, &cf, sizeof cf) == (ssize_t)sizeof cf) {
        return true;
    }
    if (errno == ENOBUFS || errno == EAGAIN) {
        io->enobufs++; /* queue full: the engine keeps the frame; we wait a little */
    } else {
        io->other_tx_errors++;
    }
    return false;
}

static int open_can(const char *ifname)
{
    const int s = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (s < 0) {
        perror("scara-stream: socket(PF_CAN)");
        return -1;
    }
    struct ifreq ifr;
    memset(&ifr, 0, sizeof ifr);
    snprintf(ifr.ifr_name, sizeof ifr.ifr_name, "%s", ifname);
    if (ioctl(s, SIOCGIFINDEX, &ifr) < 0) {
        fprintf(stderr, "scara-stream: no interface %s: %s\n", ifname, strerror(errno));
        close(s);
        return -1;
    }
    /* drive -> host functions only: EMCY 0x080+n, STATUS 0x180+n, HB 0x700+n */
    const canid_t m = 0x780u | CAN_EFF_FLAG | CAN_RTR_FLAG;
    struct can_filter flt[3] = {{0x080u, m}, {0x180u, m}, {0x700u, m}};
    (void)setsockopt(s, SOL_CAN_RAW, CAN_RAW_FILTER, flt, sizeof flt);
    can_err_mask_t em = CAN_ERR_TX_TIMEOUT | CAN_ERR_CRTL | CAN_ERR_ACK | CAN_ERR_BUSOFF |
                        CAN_ERR_RESTARTED;
    (void)setsockopt(s, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &em, sizeof em);
    int rcv = 1 << 20, one = 1;
    (void)setsockopt(s, SOL_SOCKET, SO_RCVBUF, &rcv, sizeof rcv);
    (void)setsockopt(s, SOL_SOCKET, SO_TIMESTAMPNS, &one, sizeof one); /* for the skew check */
    struct sockaddr_can addr;
    memset(&addr, 0, sizeof addr);
    addr.can_family = AF_CAN;
    addr.can_ifindex = ifr.ifr_ifindex;
    if (bind(s, (struct sockaddr *)&addr, sizeof addr) < 0) {
        perror("scara-stream: bind");
        close(s);
        return -1;
    }
    return s;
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

static void on_error_frame(se_t *e, io_t *io, const struct can_frame *cf, uint64_t t)
{
    io->err_frames++;
    if ((cf->can_id & CAN_ERR_BUSOFF) != 0u) {
        fprintf(stderr, "scara-stream: controller is bus-off\n");
        se_bus_fault(e, "bus-off", t);
    } else if ((cf->can_id & CAN_ERR_ACK) != 0u) {
        fprintf(stderr, "scara-stream: no node acknowledges our frames (drives powered?)\n");
    } else if ((cf->can_id & CAN_ERR_RESTARTED) != 0u) {
        fprintf(stderr, "scara-stream: controller restarted\n");
    } else if ((cf->can_id & CAN_ERR_CRTL) != 0u) {
        fprintf(stderr, "scara-stream: controller warning (data[1]=0x%02x)\n", cf->data[1]);
    } else if ((cf->can_id & CAN_ERR_TX_TIMEOUT) != 0u) {
        fprintf(stderr, "scara-stream: transmit timeout\n");
    }
}

static void report(FILE *out, const se_t *e, const io_t *io, double wall_s, bool json)
{
    uint64_t t0 = UINT64_MAX, t1 = 0;
    uint32_t data = 0, resent = 0;
    for (unsigned i = 0; i < e->n; i++) {
        const se_node_t *n = &e->node[i];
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
        fprintf(out, "scara-stream: %s%s%s (exit %d)\n", se_result_str(e->result),
                e->why != NULL ? ": " : "", e->why != NULL ? e->why : "", (int)e->result);
        if (e->why_node != 0) {
            fprintf(out, "  concerning node %d\n", e->why_node);
        }
        fprintf(out, "  upload %.3f s, %u DATA frames (%u resent), %.0f frames/s; %u frames sent, "
                     "%" PRIu64 " ENOBUFS waits, %" PRIu64 " error frames; max skew %u samples; "
                     "wall %.3f s\n",
                up_s, data, resent, up_s > 0 ? data / up_s : 0.0, e->frames_sent, io->enobufs,
                io->err_frames, e->max_skew_seen, wall_s);
        for (unsigned i = 0; i < e->n; i++) {
            const se_node_t *n = &e->node[i];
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
            se_result_str(e->result), (int)e->result, e->why != NULL ? e->why : "", e->why_node,
            up_s, data, resent, e->frames_sent, io->enobufs, io->err_frames, e->max_skew_seen,
            wall_s);
    for (unsigned i = 0; i < e->n; i++) {
        const se_node_t *n = &e->node[i];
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
    long nodes[SE_MAX_NODES], joints[SE_MAX_NODES];
    int n_nodes = 0, n_joints = 0;
    se_opts_t opt;
    se_default_opts(&opt);
    double timeout_s = 0;
    bool quiet = false;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (strcmp(a, "--if") == 0 && v) { ifname = v; i++; }
        else if (strcmp(a, "--nodes") == 0 && v) { n_nodes = parse_list(v, nodes, SE_MAX_NODES); i++; }
        else if (strcmp(a, "--joints") == 0 && v) { n_joints = parse_list(v, joints, SE_MAX_NODES); i++; }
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
    se_node_cfg_t cfg[SE_MAX_NODES];
    uint8_t *blobs[SE_MAX_NODES] = {NULL};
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
                                      : se_make_blob(table, table_len, (unsigned)j, blobs[i], table_len,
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
    io.sock = open_can(ifname);
    if (io.sock < 0) {
        return 2;
    }
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);

    static se_t engine;
    const uint64_t t_begin = mono_us();
    se_init(&engine, &opt, cfg, (unsigned)n_nodes, io_send, &io, t_begin);
    uint64_t next_progress = t_begin + 250000u;
    se_result_t r = SE_PENDING;
    while (r == SE_PENDING) {
        const uint64_t busy_before = engine.tx_busy;
        r = se_poll(&engine, mono_us());
        if (r != SE_PENDING) {
            break;
        }
        struct pollfd pf = {io.sock, POLLIN, 0};
        /* 1 ms cadence; after a refused write wait briefly for the queue to drain */
        const int wait_ms = engine.tx_busy != busy_before ? 1 : 1;
        if (poll(&pf, 1, wait_ms) > 0 && (pf.revents & POLLIN) != 0) {
            for (;;) {
                struct can_frame cf;
                char ctrl[CMSG_SPACE(sizeof(struct timespec)) + 64];
                struct iovec iov = {&cf, sizeof cf};
                struct msghdr msg;
                memset(&msg, 0, sizeof msg);
                msg.msg_iov = &iov;
                msg.msg_iovlen = 1;
                msg.msg_control = ctrl;
                msg.msg_controllen = sizeof ctrl;
                const ssize_t n = recvmsg(io.sock, &msg, MSG_DONTWAIT);
                if (n != (ssize_t)sizeof cf) {
                    break;
                }
                uint64_t t = mono_us();
                for (struct cmsghdr *cm = CMSG_FIRSTHDR(&msg); cm; cm = CMSG_NXTHDR(&msg, cm)) {
                    if (cm->cmsg_level == SOL_SOCKET && cm->cmsg_type == SCM_TIMESTAMPNS) {
                        struct timespec rt, now_rt;
                        memcpy(&rt, CMSG_DATA(cm), sizeof rt);
                        clock_gettime(CLOCK_REALTIME, &now_rt);
                        const int64_t age = ((int64_t)now_rt.tv_sec - (int64_t)rt.tv_sec) * 1000000 +
                                            ((int64_t)now_rt.tv_nsec - (int64_t)rt.tv_nsec) / 1000;
                        if (age > 0 && age < 1000000) {
                            t -= (uint64_t)age; /* kernel receive time on the monotonic clock */
                        }
                    }
                }
                if ((cf.can_id & CAN_ERR_FLAG) != 0u) {
                    on_error_frame(&engine, &io, &cf, t);
                    continue;
                }
                scara_frame_t f;
                memset(&f, 0, sizeof f);
                f.id = cf.can_id & CAN_SFF_MASK;
                f.flags = (uint8_t)(((cf.can_id & CAN_EFF_FLAG) ? SCARA_FRAME_EFF : 0u) |
                                    ((cf.can_id & CAN_RTR_FLAG) ? SCARA_FRAME_RTR : 0u));
                f.len = cf.len > 8u ? 8u : cf.len;
                memcpy(f.data, cf.data, f.len);
                se_rx(&engine, &f, t);
            }
        }
        const uint64_t now = mono_us();
        if (interrupted) {
            se_abort(&engine, "interrupted", now);
        } else if ((double)(now - t_begin) / 1e6 > timeout_s) {
            se_abort(&engine, "overall timeout", now);
            engine.result = SE_E_TIMEOUT;
        }
        if (io.other_tx_errors > 1000u) {
            se_bus_fault(&engine, "persistent transmit errors (interface down?)", now);
        }
        if (!quiet && now >= next_progress) {
            next_progress = now + 250000u;
            fprintf(stderr, "scara-stream: %-6s",
                    engine.phase == SE_PH_UPLOAD ? "upload" : engine.phase == SE_PH_ARM ? "arm"
                                                                                        : "run");
            for (unsigned i = 0; i < engine.n; i++) {
                const se_node_t *n = &engine.node[i];
                if (engine.phase == SE_PH_UPLOAD) {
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
        (void)se_poll(&engine, mono_us());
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
    close(io.sock);
    for (int i = 0; i < n_nodes; i++) {
        free(blobs[i]);
    }
    free(table);
    return (int)engine.result;
}
