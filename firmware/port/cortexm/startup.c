/* startup.c: vector table and reset handler for the Cortex-M4 port (no libc start files).
 *
 * Every reset (power-on, IWDG, SYSRESETREQ; the CAN NMT reset is a soft reset inside the
 * core) enters reset_handler, which drives the bridge to 0 V before anything else: a
 * watchdog reset of a hung main loop means 0 V, and the voltage stays 0 until the drive core
 * is RUNNING again.
 */
#include <stdint.h>
#include <string.h>

#include "board.h"

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
int main(void);
void reset_handler(void);
void default_handler(void);

void reset_handler(void)
{
    board_outputs_off_at_reset(); /* first: no RAM, no clocks beyond the GPIO ports */
    memcpy(&_sdata, &_sidata, (size_t)((uintptr_t)&_edata - (uintptr_t)&_sdata));
    memset(&_sbss, 0, (size_t)((uintptr_t)&_ebss - (uintptr_t)&_sbss));
    /* CP10/CP11 full access: the FPU is on before any float instruction */
    *(volatile uint32_t *)0xE000ED88u |= (0xFu << 20);
    __asm volatile("dsb\n\tisb" ::: "memory");
    (void)main();
    for (;;)
    {
    }
}

void default_handler(void)
{
    board_safe_output(); /* any unexpected exception: 0 V, then the watchdog resets */
    for (;;)
    {
    }
}

typedef void (*vector_t)(void);
/* 16 system vectors + the peripheral IRQs up to CAN1_RX0 (IRQ 20) */
__attribute__((section(".isr_vector"), used)) static const vector_t vectors[16 + 21] = {
    (vector_t)(uintptr_t)&_estack,
    reset_handler,
    default_handler,
    default_handler,
    default_handler,
    default_handler,
    default_handler,
    0,
    0,
    0,
    0,
    default_handler,
    default_handler,
    0,
    default_handler,
    systick_handler,
    [16 + 20] = can1_rx0_handler,
};
