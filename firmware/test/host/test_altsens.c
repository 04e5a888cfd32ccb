/* st3m_altsens and its st3m_fw entry points: presence, validity, the on-board
 * filter's fusion and ALT_SENSORS on the link at 10 Hz. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fw_test.h"
#include "st3m_altsens.h"
#include "st3m_fw.h"
#include "st3m_vehicle_config.h"

static void test_absent_sensors_are_never_fused_nor_sent(void)
{
    st3m_altsens_t a;
    st3m_nav_t nav;
    st3m_nav_config_t c;
    st3m_alt_sensors_t out;
    st3m_nav_default_config(&c);
    st3m_nav_init(&nav, &c);
    st3m_altsens_init(&a);
    st3m_altsens_baro(&a, &nav, 12.0f, true, 1000u);
    st3m_altsens_range(&a, &nav, 1.0f, true, 1000u);
    FW_CHECK(a.n_baro == 0u && a.n_range == 0u && a.n_invalid == 2u);
    FW_CHECK(nav.queue_count == 0);
    FW_CHECK(!st3m_altsens_due(&a, 200000u, &out));
}

static void test_readings_flags_and_rate(void)
{
    st3m_altsens_t a;
    st3m_nav_t nav;
    st3m_nav_config_t c;
    st3m_alt_sensors_t out;
    uint32_t t, sent = 0;
    st3m_nav_default_config(&c);
    st3m_nav_init(&nav, &c);
    st3m_altsens_init(&a);
    st3m_altsens_present(&a, true, false);
    st3m_altsens_baro(&a, &nav, 12.5f, true, 40000u);
    FW_CHECK(a.n_baro == 1u && nav.n_rej_baro == 1u); /* handed to the filter (no position yet) */
    FW_CHECK(st3m_altsens_due(&a, 40000u, &out));
    FW_CHECK_EQ_INT(out.flags, ST3M_ALT_FLAG_BARO_PRESENT | ST3M_ALT_FLAG_BARO_VALID);
    FW_CHECK(out.baro_alt_m == 12.5f && out.baro_t_us == 40000u && isnan(out.range_m));
    FW_CHECK(!st3m_altsens_due(&a, 41000u, &out)); /* nothing new */
    /* a range reading from an absent range finder, and bad baro readings: refused, flagged */
    st3m_altsens_range(&a, &nav, 1.0f, true, 50000u);
    st3m_altsens_baro(&a, &nav, NAN, true, 60000u);
    FW_CHECK(a.n_invalid == 2u);
    FW_CHECK(!st3m_altsens_due(&a, 100000u, &out)); /* 60 ms after the last one */
    FW_CHECK(st3m_altsens_due(&a, 140000u, &out));
    FW_CHECK_EQ_INT(out.flags, ST3M_ALT_FLAG_BARO_PRESENT);
    FW_CHECK(isnan(out.baro_alt_m));
    /* 25 Hz baro for 2 s: ALT_SENSORS at 10 Hz */
    for (t = 200000u; t < 2200000u; t += 1000u) {
        if (t % 40000u == 0u) {
            st3m_altsens_baro(&a, NULL, 12.0f, true, t);
        }
        if (st3m_altsens_due(&a, t, &out)) {
            sent++;
        }
    }
    FW_CHECK(sent >= 19u && sent <= 21u);
    /* range: beyond its 4 m, or the glue's invalid status, is refused */
    st3m_altsens_present(&a, false, true);
    st3m_altsens_range(&a, NULL, 4.5f, true, 3000000u);
    st3m_altsens_range(&a, NULL, 1.0f, false, 3010000u);
    FW_CHECK(a.n_range == 0u);
    st3m_altsens_range(&a, NULL, 1.0f, true, 3020000u);
    FW_CHECK(a.n_range == 1u && (a.last.flags & ST3M_ALT_FLAG_RANGE_VALID) != 0u);
}

/* Through the device: readings reach the on-board filter and ALT_SENSORS goes out on the link. */
static void test_device_sends_alt_sensors(void)
{
    static st3m_fw_t fw;
    st3m_fw_config_t cfg;
    st3m_fw_outputs_t out;
    st3m_parser_t p;
    uint8_t buf[4096];
    size_t n, i;
    uint32_t t, seen = 0;
    st3m_msg_t m;
    st3m_fw_default_config(&cfg);
    FW_CHECK(st3m_fw_init(&fw, &cfg, 0u));
    st3m_fw_alt_present(&fw, true, true);
    st3m_parser_init(&p);
    for (t = 1000u; t <= 1000000u; t += 1000u) {
        float a[3] = {0.0f, 0.0f, -ST3M_GRAVITY}, w[3] = {0.0f, 0.0f, 0.0f};
        st3m_fw_imu_sample(&fw, a, w, t);
        if (t % 40000u == 0u) {
            st3m_fw_baro_sample(&fw, 3.0f, true, t);
        }
        if (t % 33000u == 0u) {
            st3m_fw_range_sample(&fw, 0.05f, true, t);
        }
        st3m_fw_update(&fw, t, &out);
        n = st3m_fw_tx(&fw, buf, sizeof buf);
        for (i = 0; i < n; ++i) {
            if (st3m_parser_feed(&p, buf[i], &m) == ST3M_PARSE_MESSAGE && m.type == ST3M_MSG_ALT_SENSORS) {
                seen++;
                FW_CHECK(m.u.alt_sensors.flags == 0x0Fu || m.u.alt_sensors.flags == 0x07u ||
                         m.u.alt_sensors.flags == 0x0Du || m.u.alt_sensors.flags == 0x05u);
            }
        }
    }
    FW_CHECK(seen >= 9u && seen <= 11u);
    FW_CHECK(fw.altsens.n_baro == 25u && fw.altsens.n_range == 30u);
    /* the on-board filter got them (no position yet: counted as rejected, not fused) */
    FW_CHECK(fw.onboard.nav.n_rej_baro + fw.onboard.nav.n_fused_baro > 15u);
}

/* DISARMED and still with a baro: the on-board filter is told the vehicle rests on its gear,
 * so its height is the ground's, not the GPS's (0.8 m off here); without a baro it is not. */
static float rest_height(bool baro, uint32_t *n_rest, uint32_t *n_hgt)
{
    static st3m_fw_t fw;
    st3m_fw_config_t cfg;
    st3m_fw_outputs_t out;
    st3m_nav_output_t o;
    static uint8_t buf[4096];
    uint32_t t;
    st3m_fw_default_config(&cfg);
    FW_CHECK(st3m_fw_init(&fw, &cfg, 0u));
    st3m_fw_alt_present(&fw, baro, false);
    for (t = 1000u; t <= 20000000u; t += 1000u) {
        float a[3] = {0.0f, 0.0f, -ST3M_GRAVITY}, w[3] = {0.0f, 0.0f, 0.0f};
        st3m_fw_imu_sample(&fw, a, w, t);
        if (t % 100000u == 0u) { /* a GPS uplink, 100 ms old, its height 0.8 m low */
            st3m_nav_uplink_t u;
            memset(&u, 0, sizeof u);
            u.t_meas_us = t - 100000u;
            u.t_ref_us = t;
            u.pos[2] = -ST3M_VC_GEAR_HEIGHT_M + 0.8f;
            u.pos_sigma = 0.8f;
            u.vel_sigma = 0.1f;
            FW_CHECK(st3m_onboard_uplink(&fw.onboard, &u));
        }
        if (baro && t % 40000u == 0u) {
            st3m_fw_baro_sample(&fw, 3.0f, true, t);
        }
        st3m_fw_update(&fw, t, &out);
        (void)st3m_fw_tx(&fw, buf, sizeof buf);
    }
    *n_rest = fw.onboard.n_rest;
    *n_hgt = fw.onboard.nav.n_fused_hgt;
    st3m_nav_output(&fw.onboard.nav, &o);
    return o.p[2];
}

static void test_resting_height_on_board(void)
{
    uint32_t n_rest, n_hgt;
    float pd = rest_height(true, &n_rest, &n_hgt);
    printf("  on board, resting 20 s on a GPS 0.8 m off: height %.3f m with a baro (gear %.2f m)", (double)pd,
           (double)-ST3M_VC_GEAR_HEIGHT_M);
    FW_CHECK(fabsf(pd + ST3M_VC_GEAR_HEIGHT_M) < 0.05f);
    FW_CHECK(n_rest >= 150u && n_rest <= 200u && n_hgt >= 150u); /* 10 Hz once baro and position are set */
    pd = rest_height(false, &n_rest, &n_hgt);
    printf(", %.3f m without\n", (double)pd);
    FW_CHECK(n_rest == 0u && n_hgt == 0u);
    FW_CHECK(fabsf(pd - (-ST3M_VC_GEAR_HEIGHT_M + 0.8f)) < 0.3f); /* on the GPS's height */
}

int main(void)
{
    test_absent_sensors_are_never_fused_nor_sent();
    test_readings_flags_and_rate();
    test_device_sends_alt_sensors();
    test_resting_height_on_board();
    return fw_test_finish("test_altsens");
}
