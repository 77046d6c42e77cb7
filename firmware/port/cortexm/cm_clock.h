/* cm_clock.h: the Cortex-M port's microsecond clock (scara_drive_port_t.now_us).
 *
 * Time is the millisecond count kept by the SysTick handler plus the cycles the SysTick
 * down-counter has run since its last reload. Read naively (count, then counter) it is ~1 ms
 * early whenever the counter has reloaded but its interrupt has not run yet: inside an
 * interrupt of equal or higher priority (the CAN receive interrupt timestamping START), with
 * interrupts masked, or in the few cycles of exception entry latency. That 1 ms is a sample
 * of start skew between drives (issue 12 item 11). cm_clock_us() closes the race by reading
 * the SysTick pending bit (ICSR.PENDSTSET) after the counter: if it is set, the reload it
 * stands for is counted here and the counter is read again, after that reload.
 *
 * The registers are reached through the callbacks below, so that the same function runs on
 * the target (register reads) and on the host against a cycle model of SysTick
 * (tests/firmware/test_fw_cortexm.c). No state, no globals; callable from any context.
 */
#ifndef CM_CLOCK_H
#define CM_CLOCK_H

#include <stdbool.h>
#include <stdint.h>

typedef struct
{
    void *user;                  /* passed back to each callback */
    uint32_t (*ms)(void *user);  /* the millisecond count, incremented by the SysTick handler */
    uint32_t (*cvr)(void *user); /* SYST_CVR: reload, reload-1, ..., 1, 0 (interrupt), reload */
    bool (*pending)(void *user); /* ICSR.PENDSTSET: a SysTick interrupt is pending */
} cm_clock_hw_t;

/* Microseconds since the count was 0: ms * 1000 + the cycles since the last interrupt
 * (0 when CVR is 0, reload + 1 - CVR otherwise) / cycles_per_us. reload is SYST_RVR, with
 * (reload + 1) == 1000 * cycles_per_us (one interrupt per millisecond). Wraps at 2^32 us.
 * Exact to the microsecond (floor) at some instant between the first and the last register
 * read, provided no more than one interrupt is pending at a time (the handler runs within
 * 1 ms). */
uint32_t cm_clock_us(const cm_clock_hw_t *hw, uint32_t reload, uint32_t cycles_per_us);

#endif /* CM_CLOCK_H */
