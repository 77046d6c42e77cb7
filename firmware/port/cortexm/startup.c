/* startup.c: vector table and reset handler for the Cortex-M4 port (no libc start files). */
#include <stdint.h>
#include <string.h>

#include "board.h"

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
int main(void);
void reset_handler(void);
void default_handler(void);

void reset_handler(void)
{
    memcpy(&_sdata, &_sidata, (size_t)((uintptr_t)&_edata - (uintptr_t)&_sdata));
    memset(&_sbss, 0, (size_t)((uintptr_t)&_ebss - (uintptr_t)&_sbss));
    /* CP10/CP11 full access: the FPU is on before any float instruction */
    *(volatile uint32_t *)0xE000ED88u |= (0xFu << 20);
    (void)main();
    for (;;) {
    }
}

void default_handler(void)
{
    board_safe_output(); /* any unexpected exception: 0 V, then wait for the watchdog */
    for (;;) {
    }
}

typedef void (*vector_t)(void);
/* 16 system vectors + the peripheral IRQs up to CAN1_RX0 (IRQ 20) */
__attribute__((section(".isr_vector"), used)) static const vector_t vectors[16 + 21] = {
    (vector_t)(uintptr_t)&_estack, reset_handler, default_handler, default_handler,
    default_handler, default_handler, default_handler, 0, 0, 0, 0,
    default_handler, default_handler, 0, default_handler, systick_handler,
    [16 + 20] = can1_rx0_handler,
};
