/* scara-drive: the drive core on Linux ("sim-drive"): SocketCAN raw socket + timerfd.
 *
 *   scara-drive --node N --if vcan0 [--log FILE] [--joint J] [--period-us 1000]
 *               [--plant SPEC [--encoder-cpr N]]
 *               [--tick-slack-us 500] [--hb-timeout-ms 60] [--exit-on-done] [--rt] [--quiet]
 *
 * One process is one drive: it plays its joint of an uploaded table on its own 1 kHz timerfd
 * tick (re-phased to the broadcast START, so drives on one machine tick together). The
 * "motor output" is a log: every applied voltage is one line
 *     O <t_us> <state> <k> <sample> <microvolts>
 * the instant START names for sample 0 is a line "A <t_us>", and the last line is "END ..."
 * with the final state, fault and counters.
 *
 * Controller events: CAN error frames (bus-off, restarted, controller warnings) and the
 * socket's SO_RXQ_OVFL drop counter become scara_drive_bus_event() calls.
 * --tick-slack-us sets how late a tick may be before it is a missed-tick fault; ticks that a
 * late wake-up skipped are caught up at once (timerfd counts them), so the playback index
 * stays tied to the clock. SIGINT/SIGTERM stop the drive through scara_drive_halt (0 V, EMCY
 * HALT) before the process ends. The command line and the exit codes are the CLI layer's
 * (tools/cli/cli.h, cli_exit.h): 0 after DONE (--exit-on-done), 1 usage, 6 log file, 10 the
 * CAN socket, 12 ended in FAULT (--exit-on-done), 14 timer, 130 stopped by SIGINT/SIGTERM.
 */
#include <errno.h>
#include <inttypes.h>
#include <math.h>
#include <poll.h>
#include <sched.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/timerfd.h>
#include <time.h>
#include <unistd.h>

#include "cli.h"
#include "scara_drive.h"
#include "scara_proto.h"
#include "scara_socketcan.h"
#include "sim_plant.h"

typedef struct
{
    scara_socketcan_t can;
    int tfd;
    FILE *log;
    scara_drive_t *drv;
    uint32_t period_us;
    uint64_t tx_busy;
    sim_plant_t plant; /* --plant: a simulated joint behind the encoder */
    int has_plant;
} port_ctx_t;

static volatile sig_atomic_t stop_flag;
static scara_drive_t drive; /* the one drive of this process (a .bss object, as on the MCU) */

static void on_signal(int sig)
{
    stop_flag = sig;
}

static uint64_t mono_us(void)
{
    return scara_socketcan_mono_us();
}

static uint32_t p_now(void *user)
{
    (void)user;
    return (uint32_t)mono_us();
}

static bool p_send(void *user, const scara_frame_t *f)
{
    port_ctx_t *c = user;
    if (scara_socketcan_send(&c->can, f) != 0)
    {
        c->tx_busy++; /* ENOBUFS / EAGAIN: the core keeps the frame and retries */
        return false;
    }
    return true;
}

static void p_output(void *user, int16_t sample, int32_t uv)
{
    port_ctx_t *c = user;
    if (c->has_plant && scara_drive_state(c->drv) == SCARA_DRV_RUNNING)
    {
        /* a tick: the plant has run one period under the previous voltage; then the new one */
        if (!c->plant.started)
        {
            const scara_drive_loop_t *l = scara_drive_loop(c->drv);
            sim_plant_start(&c->plant, l != NULL ? (double)l->q0 * (double)l->q_lsb : 0.0);
        }
        else
        {
            sim_plant_step(&c->plant, (double)c->period_us * 1e-6);
        }
        c->plant.u = (double)uv * 1e-6;
    }
    if (c->log != NULL)
    {
        fprintf(c->log, "O %" PRIu64 " %s %" PRIu32 " %d %" PRId32 "\n", mono_us(),
                scara_drive_state_str(scara_drive_state(c->drv)), scara_drive_index(c->drv), (int)sample, uv);
    }
}

static bool p_encoder(void *user, int32_t *counts)
{
    port_ctx_t *c = user;
    *counts = sim_plant_counts(&c->plant);
    if (c->log != NULL)
    {
        fprintf(c->log, "P %" PRIu64 " %" PRIu32 " %.12g %" PRId32 "\n", mono_us(), scara_drive_index(c->drv),
                c->plant.q, *counts);
    }
    return true;
}

/* The plant's armature current, for the drive's log records (mA). */
static int32_t p_current(void *user)
{
    const port_ctx_t *c = user;
    return (int32_t)lround(c->plant.i * 1000.0);
}

static void p_align(void *user, uint32_t t_us)
{
    port_ctx_t *c = user;
    const uint64_t now = mono_us();
    const uint64_t at = now + (uint64_t)(int64_t)(int32_t)(t_us - (uint32_t)now);
    if (c->log != NULL)
    {
        fprintf(c->log, "A %" PRIu64 "\n", at); /* when sample 0 is due (START's instant) */
    }
    struct itimerspec its;
    memset(&its, 0, sizeof its);
    its.it_value.tv_sec = (time_t)(at / 1000000u);
    its.it_value.tv_nsec = (long)((at % 1000000u) * 1000u);
    its.it_interval.tv_nsec = (long)c->period_us * 1000L;
    if (its.it_value.tv_sec == 0 && its.it_value.tv_nsec == 0)
    {
        its.it_value.tv_nsec = 1;
    }
    (void)timerfd_settime(c->tfd, TFD_TIMER_ABSTIME, &its, NULL);
}

static int open_can(port_ctx_t *c, const char *ifname, uint8_t node)
{
    /* exact identifiers (the kernel's fast path): only what this node must see */
    const uint32_t exact = 0x7FFu;
    const scara_socketcan_filter_t flt[5] = {
        {SCARA_PROTO_ID_NMT, exact},         {SCARA_PROTO_ID_CTRL_ALL, exact},
        {SCARA_PROTO_ID_HOST_HB, exact},     {SCARA_PROTO_FN_CTRL | node, exact},
        {SCARA_PROTO_FN_DATA | node, exact},
    };
    char err[256];
    if (scara_socketcan_open(&c->can, ifname, flt, 5u, true, err, sizeof err) != 0)
    {
        fprintf(stderr, "scara-drive: %s\n", err);
        return -1;
    }
    return 0;
}

static void on_events(port_ctx_t *c, unsigned ev)
{
    if ((ev & SCARA_SOCKETCAN_EV_BUS_OFF) != 0u)
    {
        scara_drive_bus_event(c->drv, SCARA_BUS_OFF);
    }
    if ((ev & (SCARA_SOCKETCAN_EV_RESTARTED | SCARA_SOCKETCAN_EV_ACTIVE)) != 0u)
    {
        scara_drive_bus_event(c->drv, SCARA_BUS_ACTIVE);
    }
    if ((ev & SCARA_SOCKETCAN_EV_RX_OVERFLOW) != 0u)
    {
        scara_drive_bus_event(c->drv, SCARA_BUS_RX_OVERFLOW);
    }
    if ((ev & SCARA_SOCKETCAN_EV_PASSIVE) != 0u)
    {
        scara_drive_bus_event(c->drv, SCARA_BUS_PASSIVE);
    }
}

static void drain_socket(port_ctx_t *c)
{
    scara_frame_t f;
    uint64_t t;
    unsigned ev;
    while (scara_socketcan_recv(&c->can, &f, &t, &ev) == 1)
    {
        on_events(c, ev);
        if ((f.flags & SCARA_FRAME_ERR) != 0u)
        {
            continue;
        }
        f.ts_us = (uint32_t)t;
        scara_drive_rx(c->drv, &f);
    }
}

static void summary(FILE *out, const scara_drive_t *d, const port_ctx_t *c)
{
    fprintf(out,
            "END node=%u state=%s fault=0x%04x k=%" PRIu32 " played_crc=0x%08" PRIx32 " tx_busy=%" PRIu64
            " rx_drops=%" PRIu32,
            d->cfg.node, scara_drive_state_str(scara_drive_state(d)), scara_drive_fault(d),
            scara_drive_index(d), scara_drive_played_crc(d), c->tx_busy, c->can.rx_drops);
    static const char *const names[SCARA_CNT_LAST] = {
        "rx_frames",       "rx_bad",       "rx_foreign",    "seg_dup",     "seg_gap",     "seg_stale",
        "seg_range",       "seq_conflict", "crc_errors",    "hb_timeouts", "hb_seq_gaps", "bus_off",
        "bus_passive",     "rx_overflow",  "missed_ticks",  "aborts",      "faults",      "tx_dropped",
        "upload_timeouts", "ctrl_dup",     "ctrl_rejected", "hb_foreign"};
    for (int i = 0; i < SCARA_CNT_LAST; i++)
    {
        fprintf(out, " %s=%" PRIu32, names[i], scara_drive_counter(d, (scara_drive_counter_t)i));
    }
    fprintf(out, "\n");
}

int main(int argc, char **argv)
{
    static const int codes[] = {CLI_OK,    CLI_USAGE,    CLI_IO,          CLI_BUS,
                                CLI_FAULT, CLI_INTERNAL, CLI_INTERRUPTED, -1};
    long node = 0, joint = 0, period = 1000, slack = -1, hb_ms = 60;
    const char *ifname = NULL, *log_path = NULL;
    const char *plant_spec = NULL;
    long cpr = 16384;
    int exit_on_done = 0, quiet = 0, rt = 0;
    const cli_opt_t opts[] = {
        {"node", 0, CLI_ARG_INT, "N", "CAN node id", &node, 1, SCARA_PROTO_MAX_NODE, 0, NULL, 1, NULL},
        {"if", 0, CLI_ARG_STRING, "IFACE", "SocketCAN interface", &ifname, 0, 0, 0, NULL, 1, NULL},
        {"joint", 0, CLI_ARG_INT, "J", "the table joint it plays (default: N)", &joint, 1,
         SCARA_VTAB_MAX_JOINTS, 0, NULL, 0, NULL},
        {"log", 0, CLI_ARG_STRING, "FILE", "write every applied voltage (O lines) and the end", &log_path, 0,
         0, 0, NULL, 0, NULL},
        {"period-us", 0, CLI_ARG_INT, "US", "tick period (1000)", &period, 100, 1000000, 0, NULL, 0, NULL},
        {"tick-slack-us", 0, CLI_ARG_INT, "US", "how late a tick may be (half a period)", &slack, 0, 10000000,
         0, NULL, 0, NULL},
        {"hb-timeout-ms", 0, CLI_ARG_INT, "MS", "host heartbeat silence that faults a run (60)", &hb_ms, 1,
         60000, 0, NULL, 0, NULL},
        {"plant", 0, CLI_ARG_STRING, "SPEC",
         "a simulated joint behind the encoder (sim_plant.h):\nJ=..,Fv=..,Fs=..,eps=..,R=..,L=..,"
         "Kt=..,Kb=..,N=..,G=..; its position is\nlogged as 'P t k q counts' lines, its current "
         "goes in\nlog records",
         &plant_spec, 0, 0, 0, NULL, 0, NULL},
        {"encoder-cpr", 0, CLI_ARG_INT, "N", "the plant's encoder counts per motor turn (16384)", &cpr, 1,
         0x7FFFFFFF, 0, NULL, 0, NULL},
        {"exit-on-done", 0, CLI_ARG_FLAG, NULL, "exit after DONE or a fault", &exit_on_done, 0, 0, 0, NULL, 0,
         NULL},
        {"rt", 0, CLI_ARG_FLAG, NULL, "real-time priority for the tick loop (best effort)", &rt, 0, 0, 0,
         NULL, 0, NULL},
        {"quiet", 'q', CLI_ARG_FLAG, NULL, "no start line and no summary on stderr", &quiet, 0, 0, 0, NULL, 0,
         NULL},
    };
    const cli_spec_t spec = {
        "scara-drive",
        "--node N --if IFACE [options]",
        "One drive (a CAN node) on a SocketCAN interface: it takes an uploaded table and plays\n"
        "its joint on its own 1 kHz tick. SIGINT/SIGTERM stop it at 0 V (EMCY HALT).\n",
        opts,
        sizeof opts / sizeof opts[0],
        NULL,
        0,
        0,
        codes};
    char **ops = NULL;
    int n_ops = 0;
    const int pa = cli_parse(&spec, argc, argv, &ops, &n_ops);
    if (pa != CLI_CONTINUE)
    {
        return pa;
    }
    scara_drive_config_t cfg;
    scara_drive_default_config(&cfg, (uint8_t)node);
    if (joint > 0)
    {
        cfg.joint = (uint8_t)(joint - 1); /* 1-based on the command line, 0-based in the table */
    }
    cfg.period_us = (uint32_t)period;
    cfg.late_us = slack >= 0 ? (uint32_t)slack : (uint32_t)period / 2u;
    cfg.hb_timeout_us = (uint32_t)hb_ms * 1000u;

    static port_ctx_t ctx;
    int rc = CLI_BUS;
    ctx.period_us = cfg.period_us;
    ctx.drv = &drive;
    ctx.can.fd = -1;
    ctx.tfd = -1;
    if (plant_spec != NULL)
    {
        char perr[256];
        if (cpr < 1 || cpr > 0x7FFFFFFFL ||
            sim_plant_parse(plant_spec, (uint32_t)cpr, &ctx.plant, perr, sizeof perr) != 0)
        {
            fprintf(stderr, "scara-drive: %s\n", perr);
            return CLI_USAGE;
        }
        ctx.has_plant = 1;
    }
    if (open_can(&ctx, ifname, (uint8_t)node) != 0)
    {
        goto out;
    }
    if (log_path != NULL)
    {
        ctx.log = fopen(log_path, "w");
        if (ctx.log == NULL)
        {
            fprintf(stderr, "scara-drive: --log %s: %s\n", log_path, strerror(errno));
            rc = CLI_IO;
            goto out;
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
    if (ctx.tfd < 0 || timerfd_settime(ctx.tfd, 0, &its, NULL) < 0)
    {
        fprintf(stderr, "scara-drive: timerfd: %s\n", strerror(errno));
        rc = CLI_INTERNAL;
        goto out;
    }
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);

    if (rt)
    { /* best effort: real-time priority for the tick loop */
        struct sched_param sp = {.sched_priority = 50};
        if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0 && !quiet)
        {
            perror("scara-drive: SCHED_FIFO (continuing without)");
        }
    }
    scara_drive_port_t port = {.user = &ctx,
                               .now_us = p_now,
                               .send = p_send,
                               .output = p_output,
                               .align_tick = p_align,
                               .encoder = ctx.has_plant ? p_encoder : NULL,
                               .counts_per_rev = (uint32_t)cpr,
                               .gear = (float)ctx.plant.n};
    if (!scara_drive_init(&drive, &cfg, &port))
    {
        fprintf(stderr, "scara-drive: bad configuration\n");
        rc = CLI_INTERNAL;
        goto out;
    }
    if (ctx.has_plant)
    {
        const scara_drive_sensors_t sensors = {p_current};
        scara_drive_set_sensors(&drive, &sensors); /* the plant's current in log records */
    }
    if (!quiet)
    {
        fprintf(stderr, "scara-drive: node %ld joint %u on %s, tick %ld us\n", node, cfg.joint + 1u, ifname,
                period);
    }
    rc = CLI_OK;
    uint64_t end_at = 0;
    bool finished = false;
    while (!stop_flag)
    {
        struct pollfd pf[2] = {{ctx.can.fd, POLLIN, 0}, {ctx.tfd, POLLIN, 0}};
        if (poll(pf, 2, 100) < 0 && errno != EINTR)
        {
            perror("scara-drive: poll");
            rc = CLI_INTERNAL;
            break;
        }
        if ((pf[0].revents & POLLIN) != 0)
        {
            drain_socket(&ctx);
        }
        if ((pf[1].revents & POLLIN) != 0)
        {
            uint64_t n = 0;
            if (read(ctx.tfd, &n, sizeof n) == (ssize_t)sizeof n)
            {
                for (uint64_t i = 0; i < n && i < 1000u; i++)
                {
                    scara_drive_tick(&drive);
                }
            }
        }
        if (exit_on_done)
        {
            const scara_drive_state_t st = scara_drive_state(&drive);
            if ((st == SCARA_DRV_DONE || st == SCARA_DRV_FAULT || scara_drive_holding(&drive)) &&
                end_at == 0u)
            {
                end_at = mono_us() + 200000u; /* let DONE/EMCY and heartbeats go out */
            }
            if (end_at != 0u && mono_us() >= end_at)
            {
                rc = scara_drive_state(&drive) == SCARA_DRV_FAULT ? CLI_FAULT : CLI_OK;
                finished = true;
                break;
            }
        }
    }
    if (!finished)
    {
        /* a signal (or an error) ends the process: the motor must not keep its last voltage */
        scara_drive_halt(&drive, (uint32_t)stop_flag);
        if (stop_flag != 0)
        {
            rc = CLI_INTERRUPTED;
        }
    }
    if (ctx.log != NULL)
    {
        summary(ctx.log, &drive, &ctx);
    }
    if (!quiet)
    {
        summary(stderr, &drive, &ctx);
    }
out:
    if (ctx.log != NULL && fclose(ctx.log) != 0 && (rc == CLI_OK || rc == CLI_INTERRUPTED))
    {
        fprintf(stderr, "scara-drive: --log %s: %s\n", log_path, strerror(errno));
        rc = CLI_IO;
    }
    scara_socketcan_close(&ctx.can);
    if (ctx.tfd >= 0)
    {
        close(ctx.tfd);
    }
    return rc;
}
