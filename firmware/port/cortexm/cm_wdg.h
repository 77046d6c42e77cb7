/* cm_wdg.h: when the Cortex-M port may feed its independent watchdog (IWDG).
 *
 * The IWDG resets the MCU unless it is fed within its timeout (board.h: 5 ms nominal,
 * 3.4 to 9.4 ms over the LSI's 17-47 kHz), and a reset means 0 V: the reset handler drives
 * the bridge inputs low before anything else (startup.c). So the feed must prove that the
 * main loop, which alone applies voltages, is still doing its job. It is fed only from a
 * healthy tick, judged here after each scara_drive_tick() that the main loop ran:
 *   - the main loop keeps up: at most CM_WDG_MAX_BACKLOG SysTick periods still wait to be
 *     ticked (a loop stuck elsewhere, or starved by an interrupt storm, falls behind);
 *   - playback advances: while RUNNING, once sample 0 has been played (index > 0), every
 *     tick plays the next sample or leaves RUNNING; a playback that holds one sample without
 *     advancing is a hang with the voltage on.
 * Never fed from an interrupt: the SysTick handler keeps running when the main loop hangs.
 *
 * Pure C, caller-owned state, no registers: the board code writes the IWDG key when
 * cm_wdg_healthy_tick() says so; tests/firmware/test_fw_cortexm.c runs the policy on the host
 * (QEMU does not model the IWDG).
 */
#ifndef CM_WDG_H
#define CM_WDG_H

#include <stdbool.h>
#include <stdint.h>

#include "scara_drive.h"

/* SysTick periods that may still wait when a tick has run: the main loop may be one period
 * behind (a burst of CAN frames drained before the tick), not two. */
#define CM_WDG_MAX_BACKLOG 1u

typedef struct
{
    bool running;    /* the previous tick left the drive RUNNING */
    uint32_t index;  /* its scara_drive_index() */
} cm_wdg_t;

/* Start state (before the first tick). */
void cm_wdg_init(cm_wdg_t *w);

/* After one tick: the drive's state and index after it, and the SysTick periods still
 * pending. True if the watchdog may be fed now. Updates *w. */
bool cm_wdg_healthy_tick(cm_wdg_t *w, scara_drive_state_t state, uint32_t index,
                         uint32_t backlog);

#endif /* CM_WDG_H */
