/* cm_clock.c: the SysTick microsecond clock without the pending-reload race (cm_clock.h). */
#include "cm_clock.h"

uint32_t cm_clock_us(const cm_clock_hw_t *hw, uint32_t reload, uint32_t cycles_per_us)
{
    uint32_t ms, cvr;
    for (;;)
    {
        const uint32_t ms0 = hw->ms(hw->user);
        ms = ms0;
        cvr = hw->cvr(hw->user);
        if (hw->pending(hw->user))
        {
            /* The counter has reached 0 since the handler last ran, and the handler has not
             * counted it: count it here. The cvr read above may predate that reload; one
             * read now cannot (the next reload is 1 ms away). */
            cvr = hw->cvr(hw->user);
            ms++;
        }
        if (hw->ms(hw->user) == ms0)
        {
            break; /* the handler did not run in between: ms, cvr and pending agree */
        }
    }
    const uint32_t cycles = cvr == 0u ? 0u : reload + 1u - cvr;
    return ms * 1000u + cycles / cycles_per_us;
}
