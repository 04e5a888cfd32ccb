#include "st3m_tick.h"

void st3m_tick_init(st3m_tick_t *t, uint32_t period_us, uint32_t now_us)
{
    t->period_us = period_us;
    t->next_us = now_us;
    t->overruns = 0u;
    t->last_long = false;
}

bool st3m_tick_begin(st3m_tick_t *t, uint32_t now_us)
{
    uint32_t late = now_us - t->next_us;
    if ((int32_t)late < 0) {
        return false;
    }
    if (late >= t->period_us) {
        if (!t->last_long) {
            t->overruns++; /* held up outside the loop */
        }
        t->next_us = now_us; /* resynchronise */
    }
    t->next_us += t->period_us;
    return true;
}

void st3m_tick_end(st3m_tick_t *t, uint32_t start_us, uint32_t end_us)
{
    t->last_long = (uint32_t)(end_us - start_us) >= t->period_us;
    if (t->last_long) {
        t->overruns++;
    }
}
