/* main.c: the drive on an STM32F4-like Cortex-M4 (bxCAN1 on PB8/PB9, SysTick 1 kHz,
 * TIM1 channel 1 PWM + a direction pin as the H-bridge).
 *
 * Bare-metal, register level, no vendor HAL. Contexts: the CAN1 RX0 interrupt copies frames
 * into a ring; SysTick counts ticks; the main loop feeds both into the pure core in order,
 * so the core is never re-entered. Assumes the system clock is already 168 MHz (APB1
 * 42 MHz); clock-tree set-up is board specific and not part of this proof of build.
 */
#include <stdbool.h>
#include <stdint.h>
#include <string.h>

#include "board.h"
#include "scara_drive.h"

#define REG(a) (*(volatile uint32_t *)(a))
#define CORE_HZ 168000000u
#define RCC_AHB1ENR REG(0x40023830u)
#define RCC_APB1ENR REG(0x40023840u)
#define RCC_APB2ENR REG(0x40023844u)
#define GPIOB_MODER REG(0x40020400u)
#define GPIOB_AFRH REG(0x40020424u)
#define GPIOA_MODER REG(0x40020000u)
#define GPIOA_BSRR REG(0x40020018u)
#define TIM1_BASE 0x40010000u
#define TIM1_CR1 REG(TIM1_BASE + 0x00u)
#define TIM1_CCMR1 REG(TIM1_BASE + 0x18u)
#define TIM1_CCER REG(TIM1_BASE + 0x20u)
#define TIM1_ARR REG(TIM1_BASE + 0x2Cu)
#define TIM1_CCR1 REG(TIM1_BASE + 0x34u)
#define TIM1_BDTR REG(TIM1_BASE + 0x44u)
#define CAN1 0x40006400u
#define CAN_MCR REG(CAN1 + 0x000u)
#define CAN_MSR REG(CAN1 + 0x004u)
#define CAN_TSR REG(CAN1 + 0x008u)
#define CAN_RF0R REG(CAN1 + 0x00Cu)
#define CAN_IER REG(CAN1 + 0x014u)
#define CAN_ESR REG(CAN1 + 0x018u)
#define CAN_BTR REG(CAN1 + 0x01Cu)
#define CAN_TIR(m) REG(CAN1 + 0x180u + 0x10u * (m))
#define CAN_TDTR(m) REG(CAN1 + 0x184u + 0x10u * (m))
#define CAN_TDLR(m) REG(CAN1 + 0x188u + 0x10u * (m))
#define CAN_TDHR(m) REG(CAN1 + 0x18Cu + 0x10u * (m))
#define CAN_RI0R REG(CAN1 + 0x1B0u)
#define CAN_RDT0R REG(CAN1 + 0x1B4u)
#define CAN_RDL0R REG(CAN1 + 0x1B8u)
#define CAN_RDH0R REG(CAN1 + 0x1BCu)
#define CAN_FMR REG(CAN1 + 0x200u)
#define CAN_FA1R REG(CAN1 + 0x21Cu)
#define CAN_FS1R REG(CAN1 + 0x20Cu)
#define CAN_F0R1 REG(CAN1 + 0x240u)
#define CAN_F0R2 REG(CAN1 + 0x244u)
#define SYST_CSR REG(0xE000E010u)
#define SYST_RVR REG(0xE000E014u)
#define SYST_CVR REG(0xE000E018u)
#define NVIC_ISER0 REG(0xE000E100u)
#define PWM_TOP 4199u /* 40 kHz at 168 MHz */
#define VBUS_UV 24000000

#ifndef DRIVE_NODE
#define DRIVE_NODE 1u /* set per board at build time, e.g. -DDRIVE_NODE=2u */
#endif

#define RXQ 16u
static volatile scara_frame_t rxq[RXQ];
static volatile uint32_t rx_head, rx_tail, rx_overflow;
static volatile uint32_t ms_ticks, ticks_pending;
static scara_drive_t drive;

static uint32_t b_now(void *user)
{
    (void)user;
    uint32_t ms, cvr;
    do {
        ms = ms_ticks;
        cvr = SYST_CVR;
    } while (ms != ms_ticks);
    return ms * 1000u + (SYST_RVR - cvr) / (CORE_HZ / 1000000u);
}

static bool b_send(void *user, const scara_frame_t *f)
{
    (void)user;
    const uint32_t tsr = CAN_TSR;
    for (uint32_t m = 0; m < 3u; m++) {
        if ((tsr & (1u << (26u + m))) != 0u) {
            uint32_t lo = 0, hi = 0;
            for (uint32_t i = 0; i < 4u; i++) {
                lo |= (uint32_t)f->data[i] << (8u * i);
                hi |= (uint32_t)f->data[4u + i] << (8u * i);
            }
            CAN_TDTR(m) = f->len;
            CAN_TDLR(m) = lo;
            CAN_TDHR(m) = hi;
            CAN_TIR(m) = (f->id << 21) | 1u; /* standard id, TXRQ */
            return true;
        }
    }
    return false;
}

static void b_output(void *user, int16_t sample, int32_t uv)
{
    (void)user;
    (void)sample;
    const uint32_t mag = (uint32_t)(uv < 0 ? -uv : uv);
    GPIOA_BSRR = uv < 0 ? (1u << 8) : (1u << (8 + 16)); /* direction pin PA8 */
    TIM1_CCR1 = (uint32_t)(((uint64_t)mag * PWM_TOP) / (uint32_t)VBUS_UV);
}

void board_safe_output(void)
{
    TIM1_CCR1 = 0u;
}

void systick_handler(void)
{
    ms_ticks++;
    ticks_pending++;
}

void can1_rx0_handler(void)
{
    while ((CAN_RF0R & 3u) != 0u) {
        const uint32_t next = (rx_head + 1u) % RXQ;
        if (next == rx_tail) {
            rx_overflow++;
        } else {
            volatile scara_frame_t *f = &rxq[rx_head];
            const uint32_t ri = CAN_RI0R, lo = CAN_RDL0R, hi = CAN_RDH0R;
            f->flags = (uint8_t)(((ri & 4u) != 0u ? SCARA_FRAME_EFF : 0u) |
                                 ((ri & 2u) != 0u ? SCARA_FRAME_RTR : 0u));
            f->id = (ri & 4u) != 0u ? (ri >> 3) : (ri >> 21);
            f->len = (uint8_t)(CAN_RDT0R & 0xFu);
            for (uint32_t i = 0; i < 4u; i++) {
                f->data[i] = (uint8_t)(lo >> (8u * i));
                f->data[4u + i] = (uint8_t)(hi >> (8u * i));
            }
            f->ts_us = b_now(NULL);
            rx_head = next;
        }
        if ((CAN_RF0R & (1u << 4)) != 0u) {
            rx_overflow++; /* hardware FIFO overrun */
        }
        CAN_RF0R = (1u << 5) | (1u << 4); /* release the mailbox, clear FOVR */
    }
}

static void board_init(void)
{
    RCC_AHB1ENR |= 3u;          /* GPIOA, GPIOB */
    RCC_APB1ENR |= 1u << 25;    /* CAN1 */
    RCC_APB2ENR |= 1u;          /* TIM1 */
    GPIOB_MODER = (GPIOB_MODER & ~(0xFu << 16)) | (0xAu << 16); /* PB8/PB9 alternate */
    GPIOB_AFRH = (GPIOB_AFRH & ~0xFFu) | 0x99u;                /* AF9 = CAN1 */
    GPIOA_MODER = (GPIOA_MODER & ~(3u << 16)) | (1u << 16);     /* PA8 output */
    TIM1_ARR = PWM_TOP;
    TIM1_CCR1 = 0u;
    TIM1_CCMR1 = 6u << 4;       /* PWM mode 1 */
    TIM1_CCER = 1u;
    TIM1_BDTR = 1u << 15;       /* main output enable */
    TIM1_CR1 = 1u;
    /* bxCAN: init mode, automatic bus-off recovery, 1 Mbit/s at 42 MHz (3 tq prescale...) */
    CAN_MCR = (1u << 0) | (1u << 6) | (1u << 2); /* INRQ, ABOM, TXFP (FIFO order) */
    while ((CAN_MSR & 1u) == 0u) {
    }
    CAN_BTR = (2u << 0) | (10u << 16) | (1u << 20) | (0u << 24); /* 42 MHz / 3 / 14 tq */
    CAN_FMR |= 1u;              /* filter init: one 32-bit mask filter, accept all std */
    CAN_FS1R |= 1u;
    CAN_F0R1 = 0u;
    CAN_F0R2 = 0u;
    CAN_FA1R |= 1u;
    CAN_FMR &= ~1u;
    CAN_IER = 1u << 1;          /* FIFO0 message pending */
    CAN_MCR &= ~1u;
    while ((CAN_MSR & 1u) != 0u) {
    }
    NVIC_ISER0 = 1u << 20;      /* CAN1_RX0 */
    SYST_RVR = CORE_HZ / 1000u - 1u;
    SYST_CVR = 0u;
    SYST_CSR = 7u;              /* core clock, interrupt, enable */
}

int main(void)
{
    scara_drive_config_t cfg;
    const scara_drive_port_t port = {NULL, b_now, b_send, b_output, NULL};
    board_init();
    scara_drive_default_config(&cfg, DRIVE_NODE);
    (void)scara_drive_init(&drive, &cfg, &port);
    uint32_t seen_overflow = 0;
    bool bus_off = false;
    for (;;) {
        while (rx_tail != rx_head) {
            scara_frame_t f;
            memcpy(&f, (const void *)&rxq[rx_tail], sizeof f);
            rx_tail = (rx_tail + 1u) % RXQ;
            scara_drive_rx(&drive, &f);
        }
        if (rx_overflow != seen_overflow) {
            seen_overflow = rx_overflow;
            scara_drive_bus_event(&drive, SCARA_BUS_RX_OVERFLOW);
        }
        const bool boff = (CAN_ESR & (1u << 2)) != 0u;
        if (boff != bus_off) {
            bus_off = boff;
            scara_drive_bus_event(&drive, boff ? SCARA_BUS_OFF : SCARA_BUS_ACTIVE);
        }
        while (ticks_pending != 0u) {
            __asm volatile("cpsid i");
            ticks_pending--;
            __asm volatile("cpsie i");
            scara_drive_tick(&drive);
        }
        __asm volatile("wfi");
    }
}
