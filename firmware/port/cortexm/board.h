/* board.h: the Cortex-M4 port's hardware (STM32F405/407-like), register level, no vendor HAL.
 *
 * Pins: the H-bridge is driven by PWM on PA8 (TIM1_CH1, AF1, 40 kHz) and a direction pin
 * PB0; bxCAN1 on PB8 (RX) / PB9 (TX), AF9; a debug UART, USART1 TX on PA9 (AF7, 115200 8N1;
 * QEMU's first serial port). The board must pull PA8 low in hardware (the pin floats from
 * power-on until the reset handler drives it).
 *
 * Clocks: the system clock is assumed to be 168 MHz (APB1 42 MHz, APB2 84 MHz) when main()
 * runs; the clock tree set-up (HSE crystal, PLL, flash wait states) is board specific and
 * not part of this port. QEMU's netduinoplus2 runs SysTick at 168 MHz without it.
 *
 * Contexts: SysTick (highest priority) counts milliseconds and pending ticks; the CAN1 RX0
 * interrupt (one level below) copies frames into a ring with a receive timestamp; the main
 * loop feeds both into the drive core, so the core is never re-entered.
 */
#ifndef BOARD_H
#define BOARD_H

#include <stdbool.h>
#include <stdint.h>

#include "scara_drive.h"

#define BOARD_CORE_HZ             168000000u
#define BOARD_SYSTICK_RELOAD      (BOARD_CORE_HZ / 1000u - 1u) /* one interrupt per millisecond */
#define BOARD_PWM_TOP             4199u                        /* 40 kHz at 168 MHz */
#define BOARD_VBUS_MV             24000u                       /* bridge supply: 100 % duty */
/* board_output: PWM duty CCR1 = min(floor(floor(|uV| / 1000) * PWM_TOP / VBUS_MV), PWM_TOP),
 * PB0 high for a negative voltage. */
/* IWDG: LSI / 4, reload 39: 160 LSI periods, 5 ms at 32 kHz (3.4 ms .. 9.4 ms over the
 * LSI's 17-47 kHz): more than three 1 ms ticks, less than a tenth of the host heartbeat
 * timeout, so a hung main loop is reset to 0 V well before the host would notice. */
#define BOARD_IWDG_PRESCALER_CODE 0u /* /4 */
#define BOARD_IWDG_RELOAD         39u

/* Reset handler, first thing: PA8 and PB0 driven low as plain outputs (0 V) before .data,
 * .bss, the clocks or the timers are set up. Uses no RAM. */
void board_outputs_off_at_reset(void);
/* Any unexpected exception: PWM duty 0 and PA8 taken from the timer and driven low. */
void board_safe_output(void);

/* Clocks, pins, TIM1 PWM at duty 0, SysTick 1 kHz, priorities, and the IWDG started
 * (it must then be fed, board_wdg_feed, within BOARD_IWDG_* or the MCU resets). */
void board_init(void);
/* bxCAN1 at 1 Mbit/s, accepting every standard frame into FIFO 0, its interrupt on. False
 * if the controller does not leave initialisation mode (no transceiver or bus stuck
 * dominant; or no controller, as in QEMU): the waits are bounded. */
bool board_can_init(void);
/* True (and *backlog = the periods still waiting after this one) if a SysTick period is
 * waiting to be ticked; takes it. */
bool board_take_tick(uint32_t *backlog);
/* Reload the IWDG. Call only from a healthy tick (cm_wdg.h). */
void board_wdg_feed(void);
/* Frames the CAN interrupt queued; false when the ring is empty. */
bool board_can_rx(scara_frame_t *f);
/* Frames lost in the receive path (ring full or FIFO overrun) since boot, and bus-off. */
uint32_t board_can_rx_overflows(void);
bool board_can_bus_off(void);

/* scara_drive_port_t callbacks (user is unused). */
uint32_t board_now_us(void *user);
bool board_can_send(void *user, const scara_frame_t *f);
void board_output(void *user, int16_t sample, int32_t microvolts);

/* Debug UART, polled, transmit only. */
void board_uart_init(void);
void board_uart_puts(const char *s);
void board_uart_hex32(uint32_t v); /* "0x%08X" */
void board_uart_dec(uint32_t v);

/* System reset through the SCB (the same reset vector an IWDG reset takes). */
void board_system_reset(void);

/* Interrupt handlers (startup.c's vector table). */
void systick_handler(void);
void can1_rx0_handler(void);

#endif /* BOARD_H */
