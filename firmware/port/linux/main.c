/* scara-drive: the drive core on Linux ("sim-drive"): SocketCAN raw socket + timerfd.
 *
 *   scara-drive --node N --if vcan0 [--log FILE] [--joint J] [--period-us 1000]
 *               [--tick-slack-us 500] [--hb-timeout-ms 60] [--exit-on-done] [--rt] [--quiet]
 *
 * One process is one drive: it plays its joint of an uploaded table on its own 1 kHz timerfd
 * tick (re-phased to the broadcast START, so drives on one machine tick together). The
 * "motor output" is a log: every applied voltage is one line
 *     O <t_us> <state> <k> <sample> <microvolts>
 * and the last line is "END ..." with the final state, fault and counters.
 *
 * Controller events: CAN error frames (bus-off, restarted, controller warnings) and the
 * socket's SO_RXQ_OVFL drop counter become scara_drive_bus_event() calls.
 * --tick-slack-us sets how late a tick may be before it is a missed-tick fault; ticks that a
 * late wake-up skipped are caught up at once (timerfd counts them), so the playback index
 * stays tied to the clock. Exit: 0 on SIGINT/SIGTERM or DONE (--exit-on-done), 3 if it
 * ended in FAULT with --exit-on-done, 2 on usage or socket errors.
 */
#include <errno.h>
#include <fcntl.h>
#include <inttypes.h>
#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <sched.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <sys/timerfd.h>
#include <time.h>
#include <unistd.h>

#include "scara_drive.h"
#include "scara_proto.h"

typedef struct
{
    int sock;
    int tfd;
    FILE *log;
    scara_drive_t *drv;
    uint32_t period_us;
    uint64_t tx_busy;
    uint32_t last_drops;
} port_ctx_t;

static volatile sig_atomic_t stop_flag;
static scara_drive_t drive; /* the one drive of this process (a .bss object, as on the MCU) */

static void on_signal(int sig)
{
    (void)sig;
    stop_flag = 1;
}

static uint64_t mono_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000u + (uint64_t)ts.tv_nsec / 1000u;
}

static uint32_t p_now(void *user)
{
    (void)user;
    return (uint32_t)mono_us();
}

static bool p_send(void *user, const scara_frame_t *f)
{
    port_ctx_t *c = user;
    struct can_frame cf;
    memset(&cf, 0, sizeof cf);
    cf.can_id = f->id & CAN_SFF_MASK;
    cf.len = f->len;
    memcpy(cf.data, f->data, f->len);
    const ssize_t n = write(c->sock, &cf, sizeof cf);
    if (n != (ssize_t)sizeof cf) {
        c->tx_busy++; /* ENOBUFS / EAGAIN: the core keeps the frame and retries */
        return false;
    }
    return true;
}

static void p_output(void *user, int16_t sample, int32_t uv)
{
    port_ctx_t *c = user;
    if (c->log != NULL) {
        fprintf(c->log, "O %" PRIu64 " %s %" PRIu32 " %d %" PRId32 "\n", mono_us(),
                scara_drive_state_str(scara_drive_state(c->drv)), scara_drive_index(c->drv),
                (int)sample, uv);
    }
}

static void p_align(void *user, uint32_t t_us)
{
    port_ctx_t *c = user;
    const uint64_t now = mono_us();
    const uint64_t at = now + (uint64_t)(int64_t)(int32_t)(t_us - (uint32_t)now);
    struct itimerspec its;
    memset(&its, 0, sizeof its);
    its.it_value.tv_sec = (time_t)(at / 1000000u);
    its.it_value.tv_nsec = (long)((at % 1000000u) * 1000u);
    its.it_interval.tv_nsec = (long)c->period_us * 1000L;
    if (its.it_value.tv_sec == 0 && its.it_value.tv_nsec == 0) {
        its.it_value.tv_nsec = 1;
    }
    (void)timerfd_settime(c->tfd, TFD_TIMER_ABSTIME, &its, NULL);
}

static void usage(void)
{
    fprintf(stderr, "usage: scara-drive --node N --if IFACE [--log FILE] [--joint J]\n"
                    "       [--period-us US] [--tick-slack-us US] [--hb-timeout-ms MS]\n"
                    "       [--exit-on-done] [--rt] [--quiet]\n");
}

static int open_can(const char *ifname, uint8_t node)
{
    const int s = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (s < 0) {
        perror("scara-drive: socket(PF_CAN)");
        return -1;
    }
    struct ifreq ifr;
    memset(&ifr, 0, sizeof ifr);
    snprintf(ifr.ifr_name, sizeof ifr.ifr_name, "%s", ifname);
    if (ioctl(s, SIOCGIFINDEX, &ifr) < 0) {
        fprintf(stderr, "scara-drive: no interface %s: %s\n", ifname, strerror(errno));
        close(s);
        return -1;
    }
    /* exact-id filters (kernel fast path): only what this node must see */
    const canid_t mask = CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG;
    struct can_filter flt[5] = {
        {SCARA_PROTO_ID_NMT, mask},
        {SCARA_PROTO_ID_CTRL_ALL, mask},
        {SCARA_PROTO_ID_HOST_HB, mask},
        {SCARA_PROTO_FN_CTRL | node, mask},
        {SCARA_PROTO_FN_DATA | node, mask},
    };
    (void)setsockopt(s, SOL_CAN_RAW, CAN_RAW_FILTER, flt, sizeof flt);
    can_err_mask_t em = CAN_ERR_BUSOFF | CAN_ERR_CRTL | CAN_ERR_RESTARTED;
    (void)setsockopt(s, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &em, sizeof em);
    int one = 1;
    (void)setsockopt(s, SOL_SOCKET, SO_RXQ_OVFL, &one, sizeof one);
    /* kernel receive timestamps: every drive sees the same stamp for one broadcast frame,
     * whatever its own wake-up latency, which is what aligns their START */
    (void)setsockopt(s, SOL_SOCKET, SO_TIMESTAMPNS, &one, sizeof one);
    int rcv = 1 << 20;
    (void)setsockopt(s, SOL_SOCKET, SO_RCVBUF, &rcv, sizeof rcv);
    struct sockaddr_can addr;
    memset(&addr, 0, sizeof addr);
    addr.can_family = AF_CAN;
    addr.can_ifindex = ifr.ifr_ifindex;
    if (bind(s, (struct sockaddr *)&addr, sizeof addr) < 0) {
        perror("scara-drive: bind");
        close(s);
        return -1;
    }
    (void)fcntl(s, F_SETFL, O_NONBLOCK);
    return s;
}

static void on_error_frame(port_ctx_t *c, const struct can_frame *cf)
{
    if ((cf->can_id & CAN_ERR_BUSOFF) != 0u) {
        scara_drive_bus_event(c->drv, SCARA_BUS_OFF);
    }
    if ((cf->can_id & CAN_ERR_RESTARTED) != 0u) {
        scara_drive_bus_event(c->drv, SCARA_BUS_ACTIVE);
    }
    if ((cf->can_id & CAN_ERR_CRTL) != 0u) {
        const uint8_t d1 = cf->data[1];
        if ((d1 & (CAN_ERR_CRTL_RX_OVERFLOW | CAN_ERR_CRTL_TX_OVERFLOW)) != 0u) {
            scara_drive_bus_event(c->drv, SCARA_BUS_RX_OVERFLOW);
        }
        if ((d1 & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE)) != 0u) {
            scara_drive_bus_event(c->drv, SCARA_BUS_PASSIVE);
        }
#ifdef CAN_ERR_CRTL_ACTIVE
        if ((d1 & CAN_ERR_CRTL_ACTIVE) != 0u) {
            scara_drive_bus_event(c->drv, SCARA_BUS_ACTIVE);
        }
#endif
    }
}

static void drain_socket(port_ctx_t *c)
{
    for (;;) {
        struct can_frame cf;
        char ctrl[CMSG_SPACE(sizeof(uint32_t)) + CMSG_SPACE(sizeof(struct timespec)) + 64];
        uint32_t ts_us = 0;
        struct iovec iov = {&cf, sizeof cf};
        struct msghdr msg;
        memset(&msg, 0, sizeof msg);
        msg.msg_iov = &iov;
        msg.msg_iovlen = 1;
        msg.msg_control = ctrl;
        msg.msg_controllen = sizeof ctrl;
        const ssize_t n = recvmsg(c->sock, &msg, MSG_DONTWAIT);
        if (n < (ssize_t)sizeof cf) {
            return;
        }
        for (struct cmsghdr *cm = CMSG_FIRSTHDR(&msg); cm != NULL; cm = CMSG_NXTHDR(&msg, cm)) {
            if (cm->cmsg_level == SOL_SOCKET && cm->cmsg_type == SO_RXQ_OVFL) {
                uint32_t drops;
                memcpy(&drops, CMSG_DATA(cm), sizeof drops);
                if (drops != c->last_drops) {
                    c->last_drops = drops;
                    scara_drive_bus_event(c->drv, SCARA_BUS_RX_OVERFLOW);
                }
            } else if (cm->cmsg_level == SOL_SOCKET && cm->cmsg_type == SCM_TIMESTAMPNS) {
                struct timespec rt, now_rt;
                memcpy(&rt, CMSG_DATA(cm), sizeof rt);
                clock_gettime(CLOCK_REALTIME, &now_rt);
                const uint64_t mono = mono_us();
                const int64_t age = ((int64_t)now_rt.tv_sec - (int64_t)rt.tv_sec) * 1000000 +
                                    ((int64_t)now_rt.tv_nsec - (int64_t)rt.tv_nsec) / 1000;
                if (age >= 0 && age < 1000000) {
                    ts_us = (uint32_t)(mono - (uint64_t)age);
                }
            }
        }
        if ((cf.can_id & CAN_ERR_FLAG) != 0u) {
            on_error_frame(c, &cf);
            continue;
        }
        scara_frame_t f;
        memset(&f, 0, sizeof f);
        f.id = cf.can_id & ((cf.can_id & CAN_EFF_FLAG) != 0u ? CAN_EFF_MASK : CAN_SFF_MASK);
        f.flags = (uint8_t)(((cf.can_id & CAN_EFF_FLAG) != 0u ? SCARA_FRAME_EFF : 0u) |
                            ((cf.can_id & CAN_RTR_FLAG) != 0u ? SCARA_FRAME_RTR : 0u));
        f.len = cf.len > 8u ? 8u : cf.len;
        memcpy(f.data, cf.data, f.len);
        f.ts_us = ts_us != 0u ? ts_us : p_now(c);
        scara_drive_rx(c->drv, &f);
    }
}

static void summary(FILE *out, const scara_drive_t *d, const port_ctx_t *c)
{
    fprintf(out, "END node=%u state=%s fault=0x%04x k=%" PRIu32 " played_crc=0x%08" PRIx32
                 " tx_busy=%" PRIu64 " rx_drops=%" PRIu32,
            d->cfg.node, scara_drive_state_str(scara_drive_state(d)), scara_drive_fault(d),
            scara_drive_index(d), scara_drive_played_crc(d), c->tx_busy, c->last_drops);
    static const char *const names[SCARA_CNT_LAST] = {
        "rx_frames", "rx_bad", "rx_foreign", "seg_dup", "seg_gap", "seg_stale", "seg_range",
        "seq_conflict", "crc_errors", "hb_timeouts", "hb_seq_gaps", "bus_off", "bus_passive",
        "rx_overflow", "missed_ticks", "aborts", "faults", "tx_dropped", "upload_timeouts",
        "ctrl_dup", "ctrl_rejected"};
    for (int i = 0; i < SCARA_CNT_LAST; i++) {
        fprintf(out, " %s=%" PRIu32, names[i], scara_drive_counter(d, (scara_drive_counter_t)i));
    }
    fprintf(out, "\n");
}

int main(int argc, char **argv)
{
    long node = -1, joint = -1, period = 1000, slack = -1, hb_ms = 60;
    const char *ifname = NULL, *log_path = NULL;
    bool exit_on_done = false, quiet = false, rt = false;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (strcmp(a, "--node") == 0 && v) { node = strtol(v, NULL, 0); i++; }
        else if (strcmp(a, "--if") == 0 && v) { ifname = v; i++; }
        else if (strcmp(a, "--log") == 0 && v) { log_path = v; i++; }
        else if (strcmp(a, "--joint") == 0 && v) { joint = strtol(v, NULL, 0); i++; }
        else if (strcmp(a, "--period-us") == 0 && v) { period = strtol(v, NULL, 0); i++; }
        else if (strcmp(a, "--tick-slack-us") == 0 && v) { slack = strtol(v, NULL, 0); i++; }
        else if (strcmp(a, "--hb-timeout-ms") == 0 && v) { hb_ms = strtol(v, NULL, 0); i++; }
        else if (strcmp(a, "--exit-on-done") == 0) { exit_on_done = true; }
        else if (strcmp(a, "--quiet") == 0) { quiet = true; }
        else if (strcmp(a, "--rt") == 0) { rt = true; }
        else if (strcmp(a, "-h") == 0 || strcmp(a, "--help") == 0) { usage(); return 0; }
        else { usage(); return 2; }
    }
    if (node < 1 || node > (long)SCARA_PROTO_MAX_NODE || ifname == NULL || period < 100 ||
        hb_ms < 1) {
        usage();
        return 2;
    }
    scara_drive_config_t cfg;
    scara_drive_default_config(&cfg, (uint8_t)node);
    if (joint >= 0) {
        cfg.joint = (uint8_t)joint;
    }
    cfg.period_us = (uint32_t)period;
    cfg.late_us = slack >= 0 ? (uint32_t)slack : (uint32_t)period / 2u;
    cfg.hb_timeout_us = (uint32_t)hb_ms * 1000u;

    port_ctx_t ctx;
    memset(&ctx, 0, sizeof ctx);
    ctx.period_us = cfg.period_us;
    ctx.drv = &drive;
    ctx.sock = open_can(ifname, (uint8_t)node);
    if (ctx.sock < 0) {
        return 2;
    }
    if (log_path != NULL) {
        ctx.log = fopen(log_path, "w");
        if (ctx.log == NULL) {
            perror("scara-drive: log");
            return 2;
        }
        /* a large buffer: the log must not make the tick loop wait for slow file systems */
        static char logbuf[4 << 20];
        (void)setvbuf(ctx.log, logbuf, _IOFBF, sizeof logbuf);
    }
    ctx.tfd = timerfd_create(CLOCK_MONOTONIC, TFD_NONBLOCK);
    struct itimerspec its;
    memset(&its, 0, sizeof its);
    its.it_value.tv_nsec = (long)cfg.period_us * 1000L;
    its.it_interval.tv_nsec = (long)cfg.period_us * 1000L;
    if (ctx.tfd < 0 || timerfd_settime(ctx.tfd, 0, &its, NULL) < 0) {
        perror("scara-drive: timerfd");
        return 2;
    }
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);

    if (rt) { /* best effort: real-time priority for the tick loop */
        struct sched_param sp = {.sched_priority = 50};
        if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0 && !quiet) {
            perror("scara-drive: SCHED_FIFO (continuing without)");
        }
    }
    scara_drive_port_t port = {&ctx, p_now, p_send, p_output, p_align};
    if (!scara_drive_init(&drive, &cfg, &port)) {
        fprintf(stderr, "scara-drive: bad configuration\n");
        return 2;
    }
    if (!quiet) {
        fprintf(stderr, "scara-drive: node %ld joint %u on %s, tick %ld us\n", node, cfg.joint,
                ifname, period);
    }
    int rc = 0;
    uint64_t end_at = 0;
    while (!stop_flag) {
        struct pollfd pf[2] = {{ctx.sock, POLLIN, 0}, {ctx.tfd, POLLIN, 0}};
        if (poll(pf, 2, 100) < 0 && errno != EINTR) {
            perror("scara-drive: poll");
            rc = 2;
            break;
        }
        if ((pf[0].revents & POLLIN) != 0) {
            drain_socket(&ctx);
        }
        if ((pf[1].revents & POLLIN) != 0) {
            uint64_t n = 0;
            if (read(ctx.tfd, &n, sizeof n) == (ssize_t)sizeof n) {
                for (uint64_t i = 0; i < n && i < 1000u; i++) {
                    scara_drive_tick(&drive);
                }
            }
        }
        if (exit_on_done) {
            const scara_drive_state_t st = scara_drive_state(&drive);
            if ((st == SCARA_DRV_DONE || st == SCARA_DRV_FAULT) && end_at == 0u) {
                end_at = mono_us() + 200000u; /* let DONE/EMCY and heartbeats go out */
            }
            if (end_at != 0u && mono_us() >= end_at) {
                rc = scara_drive_state(&drive) == SCARA_DRV_FAULT ? 3 : 0;
                break;
            }
        }
    }
    if (ctx.log != NULL) {
        summary(ctx.log, &drive, &ctx);
        fclose(ctx.log);
    }
    if (!quiet) {
        summary(stderr, &drive, &ctx);
    }
    close(ctx.sock);
    close(ctx.tfd);
    return rc;
}
