/* cm_wdg.h: when the Cortex-M port may feed its independent watchdog (IWDG).
 *
 * The IWDG resets the MCU unless it is fed within its timeout (board.h: 5 ms nominal,
 * 3.4 to 9.4 ms over the LSI's 17-47 kHz), and a reset means 0 V: the reset handler drives
 * the bridge inputs low before anything else (startup.c). So the feed must show that the main
 * loop, which alone applies voltages, is still doing its job. It is fed only from a healthy
 * tick, judged after each scara_drive_tick() that the main loop ran:
 *   - the main loop keeps up: at most CM_WDG_MAX_BACKLOG SysTick periods still wait to be
 *     ticked (a loop stuck elsewhere, or starved by an interrupt storm, falls behind);
 *   - a tick that had a sample to play played it: RUNNING with 0 < index < n_samples before
 *     the tick means the index advances by one, or the drive leaves RUNNING. Waiting for
 *     sample 0 (index 0) and holding past the end (index == n_samples, version-2 tables) do
 *     not advance the index and are healthy.
 * Never fed from an interrupt: the SysTick handler keeps running when the main loop hangs.
 *
 * Pure C, no state, no registers: the board code writes the IWDG key when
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

/* What the policy looks at, before and after a tick. */
typedef struct
{
    scara_drive_state_t state; /* scara_drive_state() */
    uint32_t index;            /* scara_drive_index(): the next sample to play */
    uint32_t n_samples;        /* samples of the loaded table (the drive object's n_samples) */
} cm_wdg_view_t;

/* The drive as the policy sees it. */
cm_wdg_view_t cm_wdg_view(const scara_drive_t *d);

/* True if the watchdog may be fed after a tick that took the drive from *before to *after,
 * with backlog SysTick periods still pending. */
bool cm_wdg_healthy_tick(const cm_wdg_view_t *before, const cm_wdg_view_t *after, uint32_t backlog);

#endif /* CM_WDG_H */
