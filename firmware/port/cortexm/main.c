/* main.c: the drive on an STM32F4-like Cortex-M4 (board.h: pins, clocks, contexts).
 *
 * The main loop is the only caller of the drive core: it hands over the frames the CAN
 * interrupt queued, then the controller events, then one scara_drive_tick() per SysTick
 * period, feeding the independent watchdog only after a healthy tick (cm_wdg.h), and sleeps
 * until the next interrupt. A loop that hangs stops feeding; the IWDG then resets the MCU,
 * and the reset handler drives 0 V (startup.c).
 *
 * SCARA_FW_SELFTEST (the QEMU image, `make firmware-qemu`): QEMU models no bxCAN, so
 * selftest.c stands in for the bus: it uploads an embedded table through scara_drive_rx()
 * with the protocol's frames, takes the drive's frames instead of the CAN mailboxes, and
 * reports the played samples over the UART.
 */
#include <stdbool.h>
#include <stdint.h>

#include "board.h"
#include "cm_wdg.h"
#include "scara_drive.h"
#if defined(SCARA_FW_SELFTEST)
#include "selftest.h"
#define PORT_SEND   selftest_send
#define PORT_OUTPUT selftest_output
#else
#define PORT_SEND   board_can_send
#define PORT_OUTPUT board_output
#endif

#ifndef DRIVE_NODE
#define DRIVE_NODE 1u /* set per board at build time, e.g. -DDRIVE_NODE=2u */
#endif

static scara_drive_t drive;

int main(void)
{
    scara_drive_config_t cfg;
    const scara_drive_port_t port = {.now_us = board_now_us, .send = PORT_SEND, .output = PORT_OUTPUT};
    board_init();
    const bool can_ok = board_can_init();
    scara_drive_default_config(&cfg, DRIVE_NODE);
    (void)scara_drive_init(&drive, &cfg, &port);
#if defined(SCARA_FW_SELFTEST)
    selftest_begin(&drive, can_ok);
#else
    if (!can_ok)
    {
        scara_drive_bus_event(&drive, SCARA_BUS_OFF); /* no bus: latched fault, 0 V */
    }
#endif
    uint32_t seen_overflow = 0;
    bool bus_off = false;
    for (;;)
    {
        scara_frame_t f;
        while (board_can_rx(&f))
        {
            scara_drive_rx(&drive, &f);
        }
#if defined(SCARA_FW_SELFTEST)
        selftest_poll(&drive);
#endif
        const uint32_t overflow = board_can_rx_overflows();
        if (overflow != seen_overflow)
        {
            seen_overflow = overflow;
            scara_drive_bus_event(&drive, SCARA_BUS_RX_OVERFLOW);
        }
        const bool boff = can_ok && board_can_bus_off();
        if (boff != bus_off)
        {
            bus_off = boff;
            scara_drive_bus_event(&drive, boff ? SCARA_BUS_OFF : SCARA_BUS_ACTIVE);
        }
        uint32_t backlog;
        while (board_take_tick(&backlog))
        {
            const cm_wdg_view_t before = cm_wdg_view(&drive);
            scara_drive_tick(&drive);
            const cm_wdg_view_t after = cm_wdg_view(&drive);
            const bool healthy = cm_wdg_healthy_tick(&before, &after, backlog);
            if (healthy)
            {
                board_wdg_feed();
            }
#if defined(SCARA_FW_SELFTEST)
            selftest_tick(healthy);
#endif
        }
        __asm volatile("wfi");
    }
}
