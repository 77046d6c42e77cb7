/* board.c: the STM32F4 registers behind board.h (RM0090 and the Cortex-M4 generic user guide
 * for the addresses and bits). */
#include "board.h"

#include "cm_clock.h"

#define REG(a) (*(volatile uint32_t *)(a))

#define RCC_AHB1ENR    REG(0x40023830u)
#define RCC_APB1ENR    REG(0x40023840u)
#define RCC_APB2ENR    REG(0x40023844u)
#define RCC_AHB1_GPIOA (1u << 0)
#define RCC_AHB1_GPIOB (1u << 1)

#define GPIOA         0x40020000u
#define GPIOB         0x40020400u
#define GPIO_MODER(p) REG((p) + 0x00u)
#define GPIO_BSRR(p)  REG((p) + 0x18u)
#define GPIO_AFRH(p)  REG((p) + 0x24u)
#define MODE_OUT      1u
#define MODE_AF       2u
#define PWM_PIN       8u /* PA8, TIM1_CH1 */
#define DIR_PIN       0u /* PB0 */

#define TIM1       0x40010000u
#define TIM1_CR1   REG(TIM1 + 0x00u)
#define TIM1_EGR   REG(TIM1 + 0x14u)
#define TIM1_CCMR1 REG(TIM1 + 0x18u)
#define TIM1_CCER  REG(TIM1 + 0x20u)
#define TIM1_ARR   REG(TIM1 + 0x2Cu)
#define TIM1_CCR1  REG(TIM1 + 0x34u)
#define TIM1_BDTR  REG(TIM1 + 0x44u)

#define USART1     0x40011000u
#define USART1_SR  REG(USART1 + 0x00u)
#define USART1_DR  REG(USART1 + 0x04u)
#define USART1_BRR REG(USART1 + 0x08u)
#define USART1_CR1 REG(USART1 + 0x0Cu)

#define IWDG            0x40003000u
#define IWDG_KR         REG(IWDG + 0x00u)
#define IWDG_PR         REG(IWDG + 0x04u)
#define IWDG_RLR        REG(IWDG + 0x08u)
#define IWDG_SR         REG(IWDG + 0x0Cu)
#define IWDG_KEY_START  0xCCCCu
#define IWDG_KEY_UNLOCK 0x5555u
#define IWDG_KEY_FEED   0xAAAAu
#define DBGMCU_APB1_FZ  REG(0xE0042008u)

#define CAN1        0x40006400u
#define CAN_MCR     REG(CAN1 + 0x000u)
#define CAN_MSR     REG(CAN1 + 0x004u)
#define CAN_TSR     REG(CAN1 + 0x008u)
#define CAN_RF0R    REG(CAN1 + 0x00Cu)
#define CAN_IER     REG(CAN1 + 0x014u)
#define CAN_ESR     REG(CAN1 + 0x018u)
#define CAN_BTR     REG(CAN1 + 0x01Cu)
#define CAN_TIR(m)  REG(CAN1 + 0x180u + 0x10u * (m))
#define CAN_TDTR(m) REG(CAN1 + 0x184u + 0x10u * (m))
#define CAN_TDLR(m) REG(CAN1 + 0x188u + 0x10u * (m))
#define CAN_TDHR(m) REG(CAN1 + 0x18Cu + 0x10u * (m))
#define CAN_RI0R    REG(CAN1 + 0x1B0u)
#define CAN_RDT0R   REG(CAN1 + 0x1B4u)
#define CAN_RDL0R   REG(CAN1 + 0x1B8u)
#define CAN_RDH0R   REG(CAN1 + 0x1BCu)
#define CAN_FMR     REG(CAN1 + 0x200u)
#define CAN_FS1R    REG(CAN1 + 0x20Cu)
#define CAN_FA1R    REG(CAN1 + 0x21Cu)
#define CAN_F0R1    REG(CAN1 + 0x240u)
#define CAN_F0R2    REG(CAN1 + 0x244u)
/* Entering initialisation waits for the frame on the bus to end (< 160 us at 1 Mbit/s),
 * leaving it for 11 recessive bits (11 us): 1 ms is ample, and far below the IWDG timeout. */
#define CAN_WAIT_US 1000u

#define SYST_CSR       REG(0xE000E010u)
#define SYST_RVR       REG(0xE000E014u)
#define SYST_CVR       REG(0xE000E018u)
#define SCB_ICSR       REG(0xE000ED04u)
#define SCB_AIRCR      REG(0xE000ED0Cu)
#define SCB_SHPR3      REG(0xE000ED20u)
#define ICSR_PENDSTSET (1u << 26)
#define NVIC_ISER0     REG(0xE000E100u)
#define NVIC_IPR(n)    (*(volatile uint8_t *)(0xE000E400u + (n)))
#define IRQ_CAN1_RX0   20u
/* 4 priority bits (upper nibble): SysTick 0 (highest) preempts the CAN interrupt (1), so the
 * millisecond count is current in it except during exception entry (cm_clock.h). */
#define PRIO_SYSTICK   0x00u
#define PRIO_CAN       0x10u

#define RXQ 16u
static volatile scara_frame_t rxq[RXQ];
static volatile uint32_t rx_head, rx_tail, rx_overflow;
static volatile uint32_t ms_ticks, ticks_pending;

static void pin_mode(uint32_t port, uint32_t pin, uint32_t mode)
{
    GPIO_MODER(port) = (GPIO_MODER(port) & ~(3u << (2u * pin))) | (mode << (2u * pin));
}

static void pin_low(uint32_t port, uint32_t pin)
{
    GPIO_BSRR(port) = 1u << (pin + 16u);
}

void board_outputs_off_at_reset(void)
{
    RCC_AHB1ENR |= RCC_AHB1_GPIOA | RCC_AHB1_GPIOB;
    (void)RCC_AHB1ENR;       /* read back: the GPIO clocks are running before the first GPIO write */
    pin_low(GPIOA, PWM_PIN); /* output latch low first, then the pin becomes an output */
    pin_low(GPIOB, DIR_PIN);
    pin_mode(GPIOA, PWM_PIN, MODE_OUT);
    pin_mode(GPIOB, DIR_PIN, MODE_OUT);
}

void board_safe_output(void)
{
    TIM1_CCR1 = 0u;
    pin_low(GPIOA, PWM_PIN);
    pin_mode(GPIOA, PWM_PIN, MODE_OUT); /* the pin leaves the timer: low whatever TIM1 does */
}

void board_init(void)
{
    RCC_APB2ENR |= (1u << 0) | (1u << 4); /* TIM1, USART1 */
    (void)RCC_APB2ENR;
    /* PWM at duty 0 before PA8 is handed to the timer (it stays low throughout) */
    TIM1_ARR = BOARD_PWM_TOP;
    TIM1_CCR1 = 0u;
    TIM1_CCMR1 = (6u << 4) | (1u << 3); /* PWM mode 1, preload */
    TIM1_CCER = 1u;                     /* CC1 output, active high */
    TIM1_EGR = 1u;                      /* load ARR and CCR1 now */
    TIM1_BDTR = 1u << 15;               /* main output enable */
    TIM1_CR1 = 1u;
    GPIO_AFRH(GPIOA) = (GPIO_AFRH(GPIOA) & ~0xFu) | 0x1u; /* PA8 AF1 = TIM1_CH1 */
    pin_mode(GPIOA, PWM_PIN, MODE_AF);

    SCB_SHPR3 = (SCB_SHPR3 & 0x00FFFFFFu) | ((uint32_t)PRIO_SYSTICK << 24);
    NVIC_IPR(IRQ_CAN1_RX0) = PRIO_CAN;
    SYST_RVR = BOARD_SYSTICK_RELOAD;
    SYST_CVR = 0u;
    SYST_CSR = 7u; /* core clock, interrupt, enable */

    DBGMCU_APB1_FZ |= 1u << 12; /* the IWDG stops while a debugger halts the core */
    IWDG_KR = IWDG_KEY_START;
    IWDG_KR = IWDG_KEY_UNLOCK;
    IWDG_PR = BOARD_IWDG_PRESCALER_CODE;
    IWDG_RLR = BOARD_IWDG_RELOAD;
    const uint32_t t0 = board_now_us(NULL);
    while ((IWDG_SR & 3u) != 0u && (uint32_t)(board_now_us(NULL) - t0) < 1000u)
    {
        /* PR and RLR reach the LSI domain within 5 LSI periods (< 0.3 ms) */
    }
    IWDG_KR = IWDG_KEY_FEED;
}

static bool wait_msr_inak(bool set)
{
    const uint32_t t0 = board_now_us(NULL);
    while ((uint32_t)(board_now_us(NULL) - t0) < CAN_WAIT_US)
    {
        if (((CAN_MSR & 1u) != 0u) == set)
        {
            return true;
        }
    }
    return false;
}

bool board_can_init(void)
{
    RCC_APB1ENR |= 1u << 25; /* CAN1 */
    (void)RCC_APB1ENR;
    GPIO_AFRH(GPIOB) = (GPIO_AFRH(GPIOB) & ~0xFFu) | 0x99u; /* PB8/PB9 AF9 = CAN1 */
    pin_mode(GPIOB, 8u, MODE_AF);
    pin_mode(GPIOB, 9u, MODE_AF);
    CAN_MCR = (1u << 0) | (1u << 6) | (1u << 2); /* INRQ, ABOM, TXFP (FIFO order) */
    if (!wait_msr_inak(true))
    {
        return false;
    }
    CAN_BTR = (2u << 0) | (10u << 16) | (1u << 20) | (0u << 24); /* 42 MHz / 3 / 14 tq */
    CAN_FMR |= 1u; /* filter init: one 32-bit mask filter, accept all standard frames */
    CAN_FS1R |= 1u;
    CAN_F0R1 = 0u;
    CAN_F0R2 = 0u;
    CAN_FA1R |= 1u;
    CAN_FMR &= ~1u;
    CAN_IER = 1u << 1; /* FIFO0 message pending */
    CAN_MCR &= ~1u;
    if (!wait_msr_inak(false))
    {
        return false;
    }
    NVIC_ISER0 = 1u << IRQ_CAN1_RX0;
    return true;
}

bool board_take_tick(uint32_t *backlog)
{
    bool taken = false;
    __asm volatile("cpsid i" ::: "memory");
    if (ticks_pending != 0u)
    {
        ticks_pending--;
        taken = true;
    }
    *backlog = ticks_pending;
    __asm volatile("cpsie i" ::: "memory");
    return taken;
}

void board_wdg_feed(void)
{
    IWDG_KR = IWDG_KEY_FEED;
}

bool board_can_rx(scara_frame_t *f)
{
    if (rx_tail == rx_head)
    {
        return false;
    }
    const volatile scara_frame_t *q = &rxq[rx_tail];
    f->id = q->id;
    f->len = q->len;
    f->flags = q->flags;
    for (unsigned i = 0; i < 8u; i++)
    {
        f->data[i] = q->data[i];
    }
    f->ts_us = q->ts_us;
    rx_tail = (rx_tail + 1u) % RXQ;
    return true;
}

uint32_t board_can_rx_overflows(void)
{
    return rx_overflow;
}

bool board_can_bus_off(void)
{
    return (CAN_ESR & (1u << 2)) != 0u;
}

/* ---- the clock --------------------------------------------------------------------------- */

static uint32_t hw_ms(void *user)
{
    (void)user;
    return ms_ticks;
}

static uint32_t hw_cvr(void *user)
{
    (void)user;
    return SYST_CVR;
}

static bool hw_pending(void *user)
{
    (void)user;
    return (SCB_ICSR & ICSR_PENDSTSET) != 0u;
}

static const cm_clock_hw_t systick_clock = {NULL, hw_ms, hw_cvr, hw_pending};

uint32_t board_now_us(void *user)
{
    (void)user;
    return cm_clock_us(&systick_clock, BOARD_SYSTICK_RELOAD, BOARD_CORE_HZ / 1000000u);
}

/* ---- port callbacks ---------------------------------------------------------------------- */

bool board_can_send(void *user, const scara_frame_t *f)
{
    (void)user;
    const uint32_t tsr = CAN_TSR;
    for (uint32_t m = 0; m < 3u; m++)
    {
        if ((tsr & (1u << (26u + m))) != 0u)
        { /* TME: mailbox m empty */
            uint32_t lo = 0, hi = 0;
            for (uint32_t i = 0; i < 4u; i++)
            {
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

void board_output(void *user, int16_t sample, int32_t uv)
{
    (void)user;
    (void)sample;
    const uint32_t mv = (uint32_t)(uv < 0 ? -uv : uv) / 1000u;
    if (uv < 0)
    {
        GPIO_BSRR(GPIOB) = 1u << DIR_PIN;
    }
    else
    {
        pin_low(GPIOB, DIR_PIN);
    }
    /* in millivolts: 24000 mV * 4199 fits 32 bits (no 64-bit division in the image) */
    const uint32_t duty = mv * BOARD_PWM_TOP / BOARD_VBUS_MV;
    TIM1_CCR1 = duty < BOARD_PWM_TOP ? duty : BOARD_PWM_TOP;
}

/* ---- interrupts -------------------------------------------------------------------------- */

void systick_handler(void)
{
    ms_ticks++;
    ticks_pending++;
}

void can1_rx0_handler(void)
{
    while ((CAN_RF0R & 3u) != 0u)
    {
        const uint32_t next = (rx_head + 1u) % RXQ;
        if (next == rx_tail)
        {
            rx_overflow++;
        }
        else
        {
            volatile scara_frame_t *f = &rxq[rx_head];
            const uint32_t ri = CAN_RI0R, lo = CAN_RDL0R, hi = CAN_RDH0R;
            f->flags = (uint8_t)(((ri & 4u) != 0u ? SCARA_FRAME_EFF : 0u) |
                                 ((ri & 2u) != 0u ? SCARA_FRAME_RTR : 0u));
            f->id = (ri & 4u) != 0u ? (ri >> 3) : (ri >> 21);
            f->len = (uint8_t)(CAN_RDT0R & 0xFu);
            for (uint32_t i = 0; i < 4u; i++)
            {
                f->data[i] = (uint8_t)(lo >> (8u * i));
                f->data[4u + i] = (uint8_t)(hi >> (8u * i));
            }
            f->ts_us = board_now_us(NULL);
            rx_head = next;
        }
        if ((CAN_RF0R & (1u << 4)) != 0u)
        {
            rx_overflow++; /* hardware FIFO overrun */
        }
        CAN_RF0R = (1u << 5) | (1u << 4); /* release the mailbox, clear FOVR */
    }
}

/* ---- debug UART and reset ---------------------------------------------------------------- */

void board_uart_init(void)
{
    GPIO_AFRH(GPIOA) = (GPIO_AFRH(GPIOA) & ~0xF0u) | 0x70u; /* PA9 AF7 = USART1_TX */
    pin_mode(GPIOA, 9u, MODE_AF);
    USART1_BRR = (45u << 4) | 9u;        /* 84 MHz / (16 * 45.5625) = 115200 baud */
    USART1_CR1 = (1u << 13) | (1u << 3); /* UE, TE */
}

static void uart_putc(char c)
{
    while ((USART1_SR & (1u << 7)) == 0u)
    { /* TXE */
    }
    USART1_DR = (uint32_t)(uint8_t)c;
}

void board_uart_puts(const char *s)
{
    for (; *s != '\0'; s++)
    {
        uart_putc(*s);
    }
}

void board_uart_hex32(uint32_t v)
{
    static const char hex[] = "0123456789ABCDEF";
    uart_putc('0');
    uart_putc('x');
    for (int sh = 28; sh >= 0; sh -= 4)
    {
        uart_putc(hex[(v >> (unsigned)sh) & 0xFu]);
    }
}

void board_uart_dec(uint32_t v)
{
    char b[10];
    unsigned n = 0;
    do
    {
        b[n++] = (char)('0' + v % 10u);
        v /= 10u;
    } while (v != 0u);
    while (n > 0u)
    {
        uart_putc(b[--n]);
    }
}

void board_system_reset(void)
{
    __asm volatile("dsb" ::: "memory");
    SCB_AIRCR = (0x05FAu << 16) | (1u << 2); /* VECTKEY, SYSRESETREQ */
    __asm volatile("dsb" ::: "memory");
    for (;;)
    {
    }
}
