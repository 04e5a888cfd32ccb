/* st3m_tick: the fixed-rate control tick of a main loop, and its overrun count.
 *
 *     if (st3m_tick_begin(&t, micros())) { ...one tick...; st3m_tick_end(&t, start, micros()); }
 *
 * A tick is due every period_us. An overrun is one stall of the loop: a tick
 * that ran for a period or more, or a tick that started a period or more late
 * although the one before it ended in time (something outside the loop held
 * the CPU). A tick that ran long makes the next one start late; that is the
 * same stall and is counted once. After a late start the schedule restarts
 * from that tick (no burst of catch-up ticks). Time: u32 us of any clock.
 */
#ifndef ST3M_TICK_H
#define ST3M_TICK_H

#include <stdbool.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    uint32_t period_us;
    uint32_t next_us;     /* when the next tick is due */
    uint32_t overruns;    /* stalls counted (wraps mod 2^32) */
    bool last_long;       /* the previous tick ran a period or more */
} st3m_tick_t;

/* First tick due at now_us. period_us > 0. */
void st3m_tick_init(st3m_tick_t *t, uint32_t period_us, uint32_t now_us);

/* True if a tick is due at now_us (then run it and call st3m_tick_end). */
bool st3m_tick_begin(st3m_tick_t *t, uint32_t now_us);

/* The tick begun at start_us ended at end_us. */
void st3m_tick_end(st3m_tick_t *t, uint32_t start_us, uint32_t end_us);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_TICK_H */
