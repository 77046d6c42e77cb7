/* selftest.c: an embedded table played through the drive's own protocol path (selftest.h). */
#include "selftest.h"

#include <string.h>

#include "board.h"
#include "scara_crc32c.h"
#include "scara_proto.h"
#include "scara_vtab.h"
#include "selftest_table.h"

#define FRAMES_PER_POLL 8u /* a 1 Mbit/s bus carries ~8 DATA frames per millisecond */
#define HOST_HB_US      SCARA_PROTO_HOST_HB_PERIOD_US /* the host heartbeat period (the DBC's) */
#define START_DELAY     2u                            /* periods between START and sample 0 */
#define SID             1u
#define TOKEN           0x5A17u
#define STACK_PAINT     0xA5A5A5A5u
#define BOOT_MAGIC      0x5E1F7E57u

typedef enum
{
    P_WAIT_IDLE,
    P_UPLOAD,
    P_RUN,
    P_FINISHED
} phase_t;

extern uint32_t _sstack, _estack;

/* .data and .bss probes: boot 1 dirties both before its warm reset; boot 2 must find them
 * re-initialised by the reset handler. The boot count itself lives in .noinit. */
static uint32_t data_probe = 0xC0DEDA7Au;
static uint32_t bss_probe;
__attribute__((section(".noinit"))) static uint32_t boot_magic, boot_count;

static struct
{
    scara_drive_t *drive;
    phase_t phase;
    scara_vtab_header_t hdr;
    uint32_t joint;
    uint32_t blob_len;
    uint16_t n_segs, seg;
    uint32_t blob_crc;
    uint8_t hb_seq;
    bool hb_started;
    uint32_t last_hb_us;
    uint32_t start_us;
    /* observed */
    uint32_t port_crc, n_played, outside_running;
    uint32_t loaded_crc, done_crc, n_tx;
    bool got_loaded, got_done;
    uint32_t ticks, fed;
} st;

static void semihost_exit(bool ok)
{
    /* SYS_EXIT with ADP_Stopped_ApplicationExit: QEMU exits 0; any other reason: 1 */
    register uint32_t r0 __asm("r0") = 0x18u;
    register uint32_t r1 __asm("r1") = ok ? 0x20026u : 0x20024u;
    __asm volatile("bkpt 0xAB" : : "r"(r0), "r"(r1) : "memory");
    for (;;)
    {
    }
}

static void line(const char *s)
{
    board_uart_puts("selftest: ");
    board_uart_puts(s);
}

static void finish(bool ok, const char *why)
{
    line(ok ? "end ok" : "end FAIL ");
    board_uart_puts(why);
    board_uart_puts("\n");
    st.phase = P_FINISHED;
    semihost_exit(ok);
}

static void rx(scara_drive_t *d, uint32_t id, const uint8_t *b, uint8_t len)
{
    scara_frame_t f;
    memset(&f, 0, sizeof f);
    f.id = id;
    f.len = len;
    memcpy(f.data, b, len);
    scara_drive_rx(d, &f); /* ts_us 0: the core stamps it with now_us */
}

static void ctrl(scara_drive_t *d, const scara_proto_ctrl_t *c)
{
    uint8_t b[8];
    (void)scara_proto_ctrl_pack(b, c, sizeof b);
    rx(d, SCARA_PROTO_FN_CTRL | st.drive->cfg.node, b, SCARA_PROTO_LEN_CTRL);
}

static void host_hb(scara_drive_t *d)
{
    scara_proto_host_hb_t hb;
    uint8_t b[8];
    memset(&hb, 0, sizeof hb);
    hb.host_seq = st.hb_seq;
    hb.host_token = TOKEN; /* the run token: the drive obeys only this host run once armed */
    st.hb_seq = (uint8_t)(st.hb_seq + 1u);
    st.last_hb_us = board_now_us(NULL);
    st.hb_started = true;
    (void)scara_proto_host_hb_pack(b, &hb, sizeof b);
    rx(d, SCARA_PROTO_ID_HOST_HB, b, SCARA_PROTO_LEN_HOST_HB);
}

/* Byte i of the blob of this drive: the file's header, then its joint's samples. */
static uint8_t blob_byte(uint32_t i)
{
    if (i < SCARA_VTAB_HEADER_SIZE)
    {
        return selftest_table[i];
    }
    return selftest_table[SCARA_VTAB_HEADER_SIZE + 2u * st.hdr.n_samples * st.joint +
                          (i - SCARA_VTAB_HEADER_SIZE)];
}

static void send_data(scara_drive_t *d)
{
    scara_proto_data_t m;
    uint8_t seg[SCARA_PROTO_SEG_BYTES], b[8];
    const uint32_t off = (uint32_t)st.seg * SCARA_PROTO_SEG_BYTES;
    const uint32_t nb = st.blob_len - off < SCARA_PROTO_SEG_BYTES ? st.blob_len - off : SCARA_PROTO_SEG_BYTES;
    memset(seg, 0, sizeof seg);
    for (uint32_t i = 0; i < nb; i++)
    {
        seg[i] = blob_byte(off + i);
    }
    st.blob_crc = scara_crc32c(st.blob_crc, seg, nb);
    m.seg = st.seg;
    m.tag = (uint8_t)(SID & 3u);
    m.data = 0u;
    for (uint32_t i = 0; i < SCARA_PROTO_SEG_BYTES; i++)
    {
        m.data |= (uint64_t)seg[i] << (8u * i);
    }
    (void)scara_proto_data_pack(b, &m, sizeof b);
    rx(d, SCARA_PROTO_FN_DATA | st.drive->cfg.node, b, SCARA_PROTO_LEN_DATA);
    st.seg++;
}

static uint32_t stack_used(void)
{
    const uint32_t *p = &_sstack;
    while (p < &_estack && *p == STACK_PAINT)
    {
        p++;
    }
    return (uint32_t)((uintptr_t)&_estack - (uintptr_t)p);
}

static void paint_stack(void)
{
    uint32_t here;
    __asm volatile("mov %0, sp" : "=r"(here));
    for (uint32_t *p = &_sstack; (uintptr_t)p < here - 64u; p++)
    {
        *p = STACK_PAINT;
    }
}

void selftest_begin(scara_drive_t *d, bool can_ok)
{
    const bool warm = boot_magic == BOOT_MAGIC;
    boot_count = warm ? boot_count + 1u : 1u;
    boot_magic = BOOT_MAGIC;
    const bool data_ok = data_probe == 0xC0DEDA7Au;
    const bool bss_ok = bss_probe == 0u;
    data_probe = 0u; /* dirty both: the next boot must find them re-initialised */
    bss_probe = 0xFFFFFFFFu;
    memset(&st, 0, sizeof st);
    st.drive = d;
    st.joint = d->cfg.joint;
    board_uart_init();
    line("boot=");
    board_uart_dec(boot_count);
    board_uart_puts(data_ok ? " data=ok" : " data=BAD");
    board_uart_puts(bss_ok ? " bss=ok" : " bss=BAD");
    board_uart_puts(can_ok ? " can=ok" : " can=absent");
    board_uart_puts(" node=");
    board_uart_dec(d->cfg.node);
    board_uart_puts(" joint=");
    board_uart_dec(st.joint);
    board_uart_puts("\n");
    if (!data_ok || !bss_ok)
    {
        finish(false, "reset handler did not initialise .data/.bss");
    }
    if (boot_count >= 2u)
    {
        finish(true, "");
    }
    /* the header only: the drive checks its joint's samples against the header's CRC as they
     * arrive, and a whole-file CRC here (200 KB: ~10 ms) would outlast the IWDG */
    if (SELFTEST_TABLE_SIZE < SCARA_VTAB_HEADER_SIZE ||
        scara_vtab_header_decode(selftest_table, &st.hdr) != SCARA_OK || st.joint >= st.hdr.n_joints)
    {
        finish(false, "embedded table: bad header or no such joint");
    }
    st.blob_len = SCARA_VTAB_HEADER_SIZE + 2u * st.hdr.n_samples;
    st.n_segs = (uint16_t)((st.blob_len + SCARA_PROTO_SEG_BYTES - 1u) / SCARA_PROTO_SEG_BYTES);
    st.phase = P_WAIT_IDLE;
    paint_stack();
}

static void report_done(void)
{
    scara_drive_t *d = st.drive;
    line("done samples=");
    board_uart_dec(st.n_played);
    board_uart_puts(" port_crc=");
    board_uart_hex32(st.port_crc);
    board_uart_puts(" core_crc=");
    board_uart_hex32(scara_drive_played_crc(d));
    board_uart_puts(" done_crc=");
    board_uart_hex32(st.got_done ? st.done_crc : 0u);
    board_uart_puts(" outside_running=");
    board_uart_dec(st.outside_running);
    board_uart_puts(" ticks=");
    board_uart_dec(st.ticks);
    board_uart_puts(" fed=");
    board_uart_dec(st.fed);
    board_uart_puts(" state=");
    board_uart_puts(scara_drive_state_str(scara_drive_state(d)));
    board_uart_puts(" fault=");
    board_uart_hex32(scara_drive_fault(d));
    board_uart_puts(" stack=");
    board_uart_dec(stack_used());
    board_uart_puts("\n");
}

void selftest_poll(scara_drive_t *d)
{
    const uint32_t now = board_now_us(NULL);
    if (st.hb_started && st.phase != P_FINISHED && (uint32_t)(now - st.last_hb_us) >= HOST_HB_US)
    {
        host_hb(d);
    }
    switch (st.phase)
    {
    case P_WAIT_IDLE:
        if (scara_drive_state(d) == SCARA_DRV_IDLE)
        {
            scara_proto_ctrl_t c;
            host_hb(d);
            memset(&c, 0, sizeof c);
            c.opcode = SCARA_OP_BEGIN;
            c.sid = SID;
            c.begin_len = st.blob_len;
            c.begin_window = (uint8_t)SCARA_DRIVE_MAX_WINDOW;
            c.begin_joint = (uint8_t)st.joint;
            ctrl(d, &c);
            if (scara_drive_state(d) != SCARA_DRV_LOADING)
            {
                finish(false, "BEGIN refused");
            }
            st.phase = P_UPLOAD;
        }
        break;
    case P_UPLOAD:
        for (unsigned i = 0; i < FRAMES_PER_POLL && st.seg < st.n_segs; i++)
        {
            send_data(d);
        }
        if (st.seg == st.n_segs)
        {
            scara_proto_ctrl_t c;
            memset(&c, 0, sizeof c);
            c.opcode = SCARA_OP_COMMIT;
            c.sid = SID;
            c.commit_crc = st.blob_crc;
            ctrl(d, &c);
            if (scara_drive_state(d) != SCARA_DRV_LOADED || !st.got_loaded)
            {
                finish(false, "COMMIT did not load the table");
            }
            line("loaded crc=");
            board_uart_hex32(st.loaded_crc);
            board_uart_puts("\n");
            memset(&c, 0, sizeof c);
            c.opcode = SCARA_OP_ARM;
            c.sid = SID;
            c.arm_crc = st.hdr.joint_crc[st.joint];
            c.arm_token = TOKEN;
            ctrl(d, &c);
            if (scara_drive_state(d) != SCARA_DRV_ARMED)
            {
                finish(false, "ARM refused");
            }
            memset(&c, 0, sizeof c);
            c.opcode = SCARA_OP_START;
            c.start_token = TOKEN;
            c.start_delay_us = START_DELAY * st.drive->cfg.period_us;
            ctrl(d, &c);
            if (scara_drive_state(d) != SCARA_DRV_RUNNING)
            {
                finish(false, "START refused");
            }
            st.start_us = now;
            st.phase = P_RUN;
        }
        break;
    case P_RUN:
    {
        const scara_drive_state_t s = scara_drive_state(d);
        if (s == SCARA_DRV_DONE || s == SCARA_DRV_FAULT)
        {
            report_done();
            if (s != SCARA_DRV_DONE)
            {
                finish(false, "the drive faulted");
            }
            line("reset\n");
            board_system_reset(); /* boot 2 checks what the reset handler re-initialised */
        }
        if ((uint32_t)(now - st.start_us) / 1000u > st.hdr.n_samples + 1000u)
        {
            report_done();
            finish(false, "playback did not end");
        }
        break;
    }
    case P_FINISHED:
    default:
        break;
    }
}

void selftest_tick(bool fed)
{
    st.ticks++;
    st.fed += fed ? 1u : 0u;
}

bool selftest_send(void *user, const scara_frame_t *f)
{
    (void)user;
    st.n_tx++;
    if ((f->id & SCARA_PROTO_FN_MASK) == SCARA_PROTO_FN_STATUS)
    {
        scara_proto_status_t s;
        (void)scara_proto_status_unpack(&s, f->data, f->len);
        if (s.kind == SCARA_KIND_LOADED)
        {
            st.got_loaded = true;
            st.loaded_crc = s.ld_crc;
        }
        else if (s.kind == SCARA_KIND_DONE)
        {
            st.got_done = true;
            st.done_crc = s.done_played_crc;
        }
    }
    return true;
}

void selftest_output(void *user, int16_t sample, int32_t uv)
{
    if (st.drive != NULL && scara_drive_state(st.drive) == SCARA_DRV_RUNNING)
    {
        const uint8_t le[2] = {(uint8_t)((uint16_t)sample & 0xFFu), (uint8_t)((uint16_t)sample >> 8)};
        st.port_crc = scara_crc32c(st.port_crc, le, 2u);
        st.n_played++;
    }
    else if (sample != 0 || uv != 0)
    {
        st.outside_running++;
    }
    board_output(user, sample, uv);
}
