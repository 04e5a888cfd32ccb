/* test_tick.c: the control tick and its overrun count (st3m_tick.h), with the
 * clock stepped: one stall is one overrun however long it lasts. */
#include "fw_test.h"
#include "st3m_tick.h"

#define P 1000u

/* Run one tick starting at *t that takes dur_us; returns whether it ran. */
static bool tick(st3m_tick_t *k, uint32_t *t, uint32_t dur_us)
{
    uint32_t start = *t;
    if (!st3m_tick_begin(k, start)) {
        return false;
    }
    *t = start + dur_us;
    st3m_tick_end(k, start, *t);
    return true;
}

/* Poll like Arduino's loop(): advance by step until the next tick is due. */
static void wait_due(st3m_tick_t *k, uint32_t *t)
{
    while ((int32_t)(*t - k->next_us) < 0) {
        *t += 10u;
    }
}

static void test_on_time(void)
{
    st3m_tick_t k;
    uint32_t t = 0u;
    int i;
    st3m_tick_init(&k, P, t);
    for (i = 0; i < 1000; ++i) {
        wait_due(&k, &t);
        FW_CHECK(tick(&k, &t, 300u));
    }
    FW_CHECK_EQ_INT(k.overruns, 0u);
    FW_CHECK(!st3m_tick_begin(&k, t)); /* next one is not due yet */
}

/* A tick that stalls 2 ms (or 5 ms) is one overrun, not one for running long
 * and another for the late start it causes. */
static void test_long_tick_counts_once(void)
{
    const uint32_t stalls[3] = {1000u, 2000u, 5000u};
    int i;
    for (i = 0; i < 3; ++i) {
        st3m_tick_t k;
        uint32_t t = 0u;
        int j;
        st3m_tick_init(&k, P, t);
        FW_CHECK(tick(&k, &t, 200u));
        wait_due(&k, &t);
        FW_CHECK(tick(&k, &t, stalls[i]));
        for (j = 0; j < 10; ++j) {
            wait_due(&k, &t);
            FW_CHECK(tick(&k, &t, 200u));
        }
        FW_CHECK_EQ_INT(k.overruns, 1u);
    }
}

/* 1.5 ms: past the deadline (one overrun); the next tick starts 0.5 ms late,
 * inside the period, and is not another. */
static void test_tick_just_over_period(void)
{
    st3m_tick_t k;
    uint32_t t = 0u;
    st3m_tick_init(&k, P, t);
    FW_CHECK(tick(&k, &t, 1500u));
    FW_CHECK(tick(&k, &t, 200u)); /* due at 1000, starts at 1500 */
    FW_CHECK_EQ_INT(k.overruns, 1u);
    FW_CHECK_EQ_INT(k.next_us, 2000u); /* phase kept: not a whole period late */
}

/* Held up outside the loop (the tick itself was short): one overrun, and the
 * schedule restarts from the late tick instead of bursting to catch up. */
static void test_late_start_counts_once(void)
{
    st3m_tick_t k;
    uint32_t t = 0u;
    int n = 0;
    st3m_tick_init(&k, P, t);
    FW_CHECK(tick(&k, &t, 200u));
    t = 3700u; /* 2.7 ms late for the tick due at 1000 */
    FW_CHECK(tick(&k, &t, 200u));
    FW_CHECK_EQ_INT(k.overruns, 1u);
    FW_CHECK_EQ_INT(k.next_us, 4700u);
    while (st3m_tick_begin(&k, t)) { /* no catch-up burst at 3900 */
        n++;
    }
    FW_CHECK_EQ_INT(n, 0);
}

/* The u32 clock wraps (71.6 min): nothing changes. */
static void test_clock_wrap(void)
{
    st3m_tick_t k;
    uint32_t t = 0xFFFFFFFFu - 2500u;
    int i;
    st3m_tick_init(&k, P, t);
    for (i = 0; i < 10; ++i) {
        wait_due(&k, &t);
        FW_CHECK(tick(&k, &t, 300u));
    }
    FW_CHECK_EQ_INT(k.overruns, 0u);
    FW_CHECK(t < 10000u);
    wait_due(&k, &t);
    FW_CHECK(tick(&k, &t, 2000u));
    wait_due(&k, &t);
    FW_CHECK(tick(&k, &t, 300u));
    FW_CHECK_EQ_INT(k.overruns, 1u);
}

int main(void)
{
    test_on_time();
    test_long_tick_counts_once();
    test_tick_just_over_period();
    test_late_start_counts_once();
    test_clock_wrap();
    return fw_test_finish("test_tick");
}
