/* cm_wdg.c: the watchdog feeding policy (cm_wdg.h). */
#include "cm_wdg.h"

cm_wdg_view_t cm_wdg_view(const scara_drive_t *d)
{
    const cm_wdg_view_t v = {scara_drive_state(d), scara_drive_index(d), d->n_samples};
    return v;
}

bool cm_wdg_healthy_tick(const cm_wdg_view_t *before, const cm_wdg_view_t *after, uint32_t backlog)
{
    const bool due =
        before->state == SCARA_DRV_RUNNING && before->index > 0u && before->index < before->n_samples;
    const bool played = after->state != SCARA_DRV_RUNNING || after->index == before->index + 1u;
    return (!due || played) && backlog <= CM_WDG_MAX_BACKLOG;
}
