/* cm_wdg.c: the watchdog feeding policy (cm_wdg.h). */
#include "cm_wdg.h"

void cm_wdg_init(cm_wdg_t *w)
{
    w->running = false;
    w->index = 0u;
}

bool cm_wdg_healthy_tick(cm_wdg_t *w, scara_drive_state_t state, uint32_t index,
                         uint32_t backlog)
{
    const bool running = state == SCARA_DRV_RUNNING;
    /* RUNNING before and after, past sample 0, and the index did not move: stuck */
    const bool stalled = running && w->running && w->index > 0u && index == w->index;
    w->running = running;
    w->index = index;
    return !stalled && backlog <= CM_WDG_MAX_BACKLOG;
}
