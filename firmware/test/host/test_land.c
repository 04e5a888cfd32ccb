/* st3m_land, the one land detector: the clock stepped by hand (10 ms ticks, the TELEMETRY rate the
 * ground station runs it at, and 1 ms ticks, the Teensy's), known verdicts for a landing, a gust, a
 * hard manoeuvre, a steady descent, a gentle touchdown, gaps and bad input. */
#include <math.h>
#include <string.h>

#include "fw_test.h"
#include "st3m_ahrs.h"
#include "st3m_land.h"

static st3m_land_t ld;
static uint32_t now;
static uint32_t tick_us = 10000u;

/* `n` ticks of a vertical specific force of `g_units` g, rate `w` rad/s about x; the verdict of the last */
static uint8_t run(int n, float g_units, float w, bool hint)
{
    uint8_t v = ST3M_LAND_AIRBORNE;
    int i;
    for (i = 0; i < n; ++i) {
        const float f[3] = {0.0f, 0.0f, -g_units * ST3M_GRAVITY};
        const float g[3] = {w, 0.0f, 0.0f};
        now += tick_us;
        FW_CHECK(st3m_land_feed(&ld, f, g, now));
        v = st3m_land_step(&ld, now, hint);
    }
    return v;
}

/* ticks until the verdict is `want` (at most `max`), flying `g_units` g; -1 if never */
static int until(uint8_t want, int max, float g_units, bool hint)
{
    int i;
    for (i = 1; i <= max; ++i) {
        if (run(1, g_units, 0.0f, hint) == want) {
            return i;
        }
    }
    return -1;
}

/* the failsafe's mode (probe_on_impact 0: impact, stillness, then the probe) unless `on_impact` */
static void reset_mode(uint32_t tick, bool on_impact)
{
    st3m_land_config_t c;
    st3m_land_default_config(&c);
    c.probe_on_impact = on_impact ? 1u : 0u;
    tick_us = tick;
    now = 5000000u;
    FW_CHECK(st3m_land_init(&ld, &c));
}

static void reset(uint32_t tick) { reset_mode(tick, false); }

static void test_defaults_and_bad_config(void)
{
    st3m_land_config_t c;
    st3m_land_default_config(&c);
    FW_CHECK(st3m_land_config_valid(&c));
    FW_CHECK_NEAR(c.impact_m_s2, 4.0, 0.0);
    FW_CHECK_EQ_INT(c.bucket_us * ST3M_LAND_BUCKETS, 100000);
    FW_CHECK_EQ_INT(c.probe_us, 300000);
    FW_CHECK_EQ_INT(c.probe_on_impact, 1);
    c.probe_on_impact = 2u;
    FW_CHECK(!st3m_land_config_valid(&c));
    st3m_land_default_config(&c);
    c.accel_tol_m_s2 = 0.0f;
    FW_CHECK(!st3m_land_config_valid(&c));
    FW_CHECK(!st3m_land_init(&ld, &c)); /* refused: the defaults instead */
    FW_CHECK_NEAR(ld.cfg.accel_tol_m_s2, 1.0, 0.0);
    st3m_land_default_config(&c);
    c.bucket_us = 0u;
    FW_CHECK(!st3m_land_config_valid(&c));
    st3m_land_default_config(&c);
    c.impact_m_s2 = NAN;
    FW_CHECK(!st3m_land_config_valid(&c));
    st3m_land_default_config(&c);
    c.probe_us = 0u; /* LANDED on stillness alone: refused */
    FW_CHECK(!st3m_land_config_valid(&c));
    c.probe_us = ST3M_LAND_PROBE_MIN_US;
    FW_CHECK(st3m_land_config_valid(&c));
    c.lpf_tau_s = 0.05f; /* a 100 ms probe is two time constants of a 50 ms low-pass: too short */
    FW_CHECK(!st3m_land_config_valid(&c));
    FW_CHECK(!st3m_land_init(&ld, NULL));
}

/* A corrupt sample far beyond any IMU's range is refused: it would make the low-pass infinite, then
 * NaN for ever, and no impact or fall would show again. */
static void test_absurd_sample_is_refused(void)
{
    const float huge[3] = {0.0f, 0.0f, -2e19f}, ok[3] = {0.0f, 0.0f, 0.0f}, spin[3] = {500.0f, 0.0f, 0.0f};
    const float g1[3] = {0.0f, 0.0f, -ST3M_GRAVITY};
    reset(10000u);
    run(50, 1.0f, 0.0f, true);
    FW_CHECK(!st3m_land_feed(&ld, huge, ok, now + 1u));
    FW_CHECK(!st3m_land_feed(&ld, g1, spin, now + 2u));
    FW_CHECK(isfinite(ld.f_fast));
    run(3, 3.0f, 0.0f, true);
    FW_CHECK(ld.impact_seen); /* impacts still register */
    FW_CHECK(until(ST3M_LAND_LANDED, 200, 1.0f, true) > 0);
}

/* Through a lossy link the ground gets about half of the TELEMETRY frames: a window thinned below
 * one sample per bucket keeps its verdict, so a vehicle resting on the gear is still found still
 * and landed (before, the stillness flickered and a landing without an impact never probed). */
static void test_lossy_samples_stay_still(void)
{
    uint32_t lcg = 12345u;
    int i, landed = -1;
    reset_mode(10000u, true);
    for (i = 0; i < 600 && landed < 0; ++i) {
        const float f[3] = {0.0f, 0.0f, -ST3M_GRAVITY}, w[3] = {0.0f, 0.0f, 0.0f};
        now += 10000u;
        lcg = lcg * 1664525u + 1013904223u;
        if ((lcg >> 24) < 115u) continue; /* 45 % of the frames lost */
        FW_CHECK(st3m_land_feed(&ld, f, w, now));
        if (st3m_land_step(&ld, now, true) == ST3M_LAND_LANDED) landed = i;
    }
    FW_CHECK(landed > 0);
    FW_CHECK(landed < 300); /* the no-impact path: 1.5 s of stillness, then the probe */
}

/* Without a recent sample nothing is still: a stepped clock alone never lands, and a probe is
 * abandoned (the caller's IMU stopped). */
static void test_no_recent_sample_is_never_landed(void)
{
    int i;
    uint8_t v = ST3M_LAND_AIRBORNE;
    reset_mode(10000u, true);
    run(100, 1.0f, 0.0f, true);
    run(3, 3.0f, 0.0f, true);
    FW_CHECK_EQ_INT(run(1, 1.0f, 0.0f, true), ST3M_LAND_PROBING);
    for (i = 0; i < 100 && v != ST3M_LAND_LANDED; ++i) { /* 1 s of steps, no samples */
        now += 10000u;
        v = st3m_land_step(&ld, now, true);
    }
    FW_CHECK_EQ_INT(v, ST3M_LAND_AIRBORNE);
    FW_CHECK(!ld.probing && !ld.still);
}

static void test_landing_impact_still_probe(uint32_t tick)
{
    /* descending at 1 g (steady), the gear meets the ground (3 g for 30 ms), then at rest:
     * probe after the window clears (100 ms) plus still_us (250 ms), LANDED after probe_us */
    const uint32_t n_imp = 30000u / tick;
    uint32_t t_probe, t_landed, t_contact;
    int k;
    reset(tick);
    FW_CHECK_EQ_INT(run((int)(1000000u / tick), 1.0f, 0.0f, true), ST3M_LAND_AIRBORNE); /* no impact */
    run((int)n_imp, 3.0f, 0.0f, true);
    t_contact = now;
    FW_CHECK(ld.impact_seen);
    k = until(ST3M_LAND_PROBING, (int)(2000000u / tick), 1.0f, true);
    FW_CHECK(k > 0);
    t_probe = now;
    FW_CHECK((t_probe - t_contact) >= 250000u && (t_probe - t_contact) <= 400000u);
    k = until(ST3M_LAND_LANDED, (int)(2000000u / tick), 1.0f, true); /* on the gear |f| stays at g */
    FW_CHECK(k > 0);
    t_landed = now;
    FW_CHECK((t_landed - t_probe) >= 300000u && (t_landed - t_probe) <= 300000u + tick);
    FW_CHECK_EQ_INT(run(10, 1.0f, 0.0f, true), ST3M_LAND_LANDED); /* it stays landed */
    {
        uint32_t info[4];
        st3m_land_info(&ld, info);
        FW_CHECK_EQ_INT(info[0], 1);
        FW_CHECK_EQ_INT(info[1], 1);
        FW_CHECK_EQ_INT(info[2], 0);
        FW_CHECK_EQ_INT(info[3] & 7u, 7u);
    }
}

static void test_gust_then_hover_is_airborne(void)
{
    /* a gust (2.5 g, 40 ms) in a hover, still afterwards: the probe starts, the thrust cut drops |f|
     * to 0.5 g within 20-30 ms, the verdict is AIRBORNE and the impact forgotten. Hovering on (the
     * hint true), a probe every 1.5 s of stillness finds it airborne each time: never LANDED */
    int i, landed = 0, k;
    uint32_t info[4];
    reset(10000u);
    run(100, 1.0f, 0.0f, true);
    run(4, 2.5f, 0.0f, true);
    k = until(ST3M_LAND_PROBING, 100, 1.0f, true);
    FW_CHECK(k > 0);
    FW_CHECK_EQ_INT(run(3, 0.5f, 0.0f, true), ST3M_LAND_AIRBORNE); /* the probe in the air */
    FW_CHECK(!ld.impact_seen && !ld.probing);
    for (i = 0; i < 1000; ++i) { /* 10 s of steady flight afterwards; in the air a probe loses thrust */
        landed |= run(1, ld.probing ? 0.5f : 1.0f, 0.0f, true) == ST3M_LAND_LANDED;
    }
    FW_CHECK(!landed);
    st3m_land_info(&ld, info);
    FW_CHECK(info[1] >= 6 && info[1] <= 7); /* 1 + one per 1.6 s of stillness */
    FW_CHECK_EQ_INT(info[2], info[1]);
}

static void test_hard_manoeuvre_is_never_still(void)
{
    /* impacts and 1 g on average, but rolling at 1 rad/s: never still, never a probe */
    int i, probed = 0;
    reset(10000u);
    for (i = 0; i < 300; ++i) {
        run(1, (i % 20) == 0 ? 2.0f : 1.0f, 1.0f, true);
        probed |= ld.probing;
    }
    FW_CHECK(ld.impact_seen && !ld.still && !probed);
    /* vibrating (|f| std above 1 m/s^2) at 1 g mean, no rotation: not still either */
    for (i = 0; i < 300; ++i) {
        run(1, (i % 2) ? 1.2f : 0.8f, 0.0f, true);
        probed |= ld.probing;
    }
    FW_CHECK(!ld.still && !probed);
}

static void test_hint_false_never_probes(void)
{
    int k;
    reset(10000u);
    run(100, 1.0f, 0.0f, false);
    run(3, 3.0f, 0.0f, false);
    FW_CHECK_EQ_INT(until(ST3M_LAND_PROBING, 500, 1.0f, false), -1);
    /* the hint comes (the caller did not re-arm): the impact was seen, the probe follows */
    k = until(ST3M_LAND_PROBING, 5, 1.0f, true);
    FW_CHECK(k == 1);
}

static void test_gentle_touchdown_without_an_impact(void)
{
    /* no impact at all: a probe only after still_noimpact_us (1.5 s), with the hint */
    int k;
    reset(10000u);
    k = until(ST3M_LAND_PROBING, 400, 1.0f, true);
    FW_CHECK(k >= 150 + 10 && k <= 150 + 10 + 3); /* window (100 ms) + 1.5 s */
    /* and with still_noimpact_us = 0 (the failsafe's setting): never */
    reset(10000u);
    ld.cfg.still_noimpact_us = 0u;
    FW_CHECK_EQ_INT(until(ST3M_LAND_PROBING, 1000, 1.0f, true), -1);
}

static void test_bounce_during_the_probe_restarts(void)
{
    int k;
    reset(10000u);
    run(100, 1.0f, 0.0f, true);
    run(3, 3.0f, 0.0f, true);
    FW_CHECK(until(ST3M_LAND_PROBING, 100, 1.0f, true) > 0);
    run(2, 1.0f, 1.5f, true); /* a tip: not still */
    FW_CHECK(!ld.probing);
    k = until(ST3M_LAND_LANDED, 200, 1.0f, true); /* the impact still stands: probe again, land */
    FW_CHECK(k > 30 && k < 80);
}

static void test_gaps_and_bad_input(void)
{
    const float nan3[3] = {NAN, 0.0f, 0.0f}, inf3[3] = {0.0f, INFINITY, 0.0f}, ok[3] = {0.0f, 0.0f, -ST3M_GRAVITY};
    float m, s, g;
    reset(10000u);
    st3m_land_window(&ld, &m, &s, &g);
    FW_CHECK(isnan(m) && isnan(s) && isnan(g)); /* no window yet */
    run(20, 1.0f, 0.0f, true);
    st3m_land_window(&ld, &m, &s, &g);
    FW_CHECK_NEAR(m, 0.0, 1e-4);
    FW_CHECK_NEAR(s, 0.0, 1e-3);
    FW_CHECK(!st3m_land_feed(&ld, nan3, ok, now + 1u));
    FW_CHECK(!st3m_land_feed(&ld, ok, inf3, now + 2u));
    st3m_land_window(&ld, &m, &s, &g);
    FW_CHECK(isfinite(m)); /* refused samples change nothing */
    FW_CHECK(ld.still);
    /* a 1 s gap in the samples: the window is empty, not still, until it refills */
    now += 1000000u;
    FW_CHECK(st3m_land_feed(&ld, ok, ok, now));
    FW_CHECK(!ld.still);
    run(12, 1.0f, 0.0f, true);
    FW_CHECK(ld.still);
    /* the u32 clock wrapping changes nothing */
    reset(10000u);
    now = 0xFFFFFFFFu - 500000u;
    run(100, 1.0f, 0.0f, true);
    run(3, 3.0f, 0.0f, true);
    FW_CHECK(until(ST3M_LAND_LANDED, 200, 1.0f, true) > 0);
    FW_CHECK(now < 3000000u);
    FW_CHECK_EQ_INT(st3m_land_sizeof(), sizeof(st3m_land_t));
}

static void test_probe_on_impact_landing(void)
{
    /* the controlled landing's mode: the probe begins at the impact, LANDED once the window is still
     * for still_us (100 ms + 250 ms after the impact) and probe_us (300 ms) have passed */
    uint32_t t_imp;
    int k;
    reset_mode(10000u, true);
    FW_CHECK_EQ_INT(run(100, 1.0f, 0.0f, true), ST3M_LAND_AIRBORNE);
    FW_CHECK_EQ_INT(run(1, 3.0f, 0.0f, true), ST3M_LAND_PROBING); /* at once */
    t_imp = now;
    run(2, 3.0f, 0.0f, true);
    k = until(ST3M_LAND_LANDED, 200, 1.0f, true);
    FW_CHECK(k > 0);
    FW_CHECK((now - t_imp) >= 350000u && (now - t_imp) <= 420000u);
}

static void test_probe_on_impact_gust_and_rocking(void)
{
    uint32_t info[4];
    int i, landed = 0;
    /* a gust in the air: the probe at the impact; the lost thrust says airborne within 60 ms (the
     * fast low-pass falls from the gust's 2.5 g) */
    reset_mode(10000u, true);
    run(100, 1.0f, 0.0f, true);
    FW_CHECK_EQ_INT(run(3, 2.5f, 0.0f, true), ST3M_LAND_PROBING);
    i = until(ST3M_LAND_AIRBORNE, 10, 0.5f, true);
    FW_CHECK(i >= 1 && i <= 6);
    FW_CHECK(!ld.impact_seen);
    for (i = 0; i < 1000; ++i) { /* hovering on: no-impact probes (hint true) all find air */
        landed |= run(1, ld.probing ? 0.5f : 1.0f, 0.0f, true) == ST3M_LAND_LANDED;
    }
    FW_CHECK(!landed);
    st3m_land_info(&ld, info);
    FW_CHECK_EQ_INT(info[2], info[1]);
    /* on the gear but rocking (1 rad/s) under the probe: it gives up after probe_max_us (1.5 s) */
    reset_mode(10000u, true);
    run(100, 1.0f, 0.0f, true);
    FW_CHECK_EQ_INT(run(1, 3.0f, 0.0f, true), ST3M_LAND_PROBING);
    for (i = 0; i < 149; ++i) {
        FW_CHECK_EQ_INT(run(1, 1.0f, 1.0f, true), ST3M_LAND_PROBING);
    }
    FW_CHECK_EQ_INT(run(1, 1.0f, 1.0f, true), ST3M_LAND_AIRBORNE);
    FW_CHECK(!ld.impact_seen && !ld.probing);
    /* tipped onto two legs (static) with no impact: the no-impact probe after 1.5 s; the airframe
     * drops back onto three legs under it (a rate for 50 ms), settles, and is LANDED */
    reset_mode(10000u, true);
    FW_CHECK_EQ_INT(until(ST3M_LAND_PROBING, 400, 1.0f, true) > 0, 1);
    FW_CHECK_EQ_INT(run(5, 1.0f, 2.0f, true), ST3M_LAND_PROBING);
    i = until(ST3M_LAND_LANDED, 100, 1.0f, true);
    FW_CHECK(i >= 30 && i <= 40); /* the window clears (100 ms), then still_us (250 ms) */
    /* the hint false: no probe at an impact */
    reset_mode(10000u, true);
    run(100, 1.0f, 0.0f, false);
    FW_CHECK_EQ_INT(run(3, 3.0f, 0.0f, false), ST3M_LAND_AIRBORNE);
}

int main(void)
{
    test_defaults_and_bad_config();
    test_landing_impact_still_probe(10000u);
    test_landing_impact_still_probe(1000u);
    test_gust_then_hover_is_airborne();
    test_hard_manoeuvre_is_never_still();
    test_hint_false_never_probes();
    test_gentle_touchdown_without_an_impact();
    test_bounce_during_the_probe_restarts();
    test_gaps_and_bad_input();
    test_absurd_sample_is_refused();
    test_no_recent_sample_is_never_landed();
    test_lossy_samples_stay_still();
    test_probe_on_impact_landing();
    test_probe_on_impact_gust_and_rocking();
    return fw_test_finish("test_land");
}
