/* Actuator mapping at known points and at the limits; failsafe mixer signs. */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "fw_test.h"
#include "st3m_fw.h"
#include "st3m_level.h"
#include "st3m_outputs.h"

static void test_esc(void)
{
    st3m_esc_cal_t c = {1000.0f, 2000.0f, ST3M_ESC_PWM400};
    FW_CHECK_NEAR(st3m_esc_pulse_us(&c, 0.0f), 1000.0, 1e-3);
    FW_CHECK_NEAR(st3m_esc_pulse_us(&c, 0.25f), 1250.0, 1e-3);
    FW_CHECK_NEAR(st3m_esc_pulse_us(&c, 0.5f), 1500.0, 1e-3);
    FW_CHECK_NEAR(st3m_esc_pulse_us(&c, 1.0f), 2000.0, 1e-3);
    FW_CHECK_NEAR(st3m_esc_pulse_us(&c, -0.5f), 1000.0, 0.0);
    FW_CHECK_NEAR(st3m_esc_pulse_us(&c, 7.0f), 2000.0, 0.0);
    FW_CHECK_NEAR(st3m_esc_pulse_us(&c, NAN), 1000.0, 0.0);
    FW_CHECK_NEAR(st3m_esc_pulse_us(&c, INFINITY), 2000.0, 0.0);
    FW_CHECK_NEAR(st3m_esc_pulse_us(&c, -INFINITY), 1000.0, 0.0);
    FW_CHECK_NEAR(st3m_esc_frame_hz(ST3M_ESC_PWM400), 400.0, 0.0);

    c.protocol = ST3M_ESC_ONESHOT125;
    FW_CHECK_NEAR(st3m_esc_pulse_us(&c, 0.0f), 125.0, 1e-4);
    FW_CHECK_NEAR(st3m_esc_pulse_us(&c, 0.5f), 187.5, 1e-4);
    FW_CHECK_NEAR(st3m_esc_pulse_us(&c, 1.0f), 250.0, 1e-4);
    FW_CHECK_NEAR(st3m_esc_pulse_us(&c, NAN), 125.0, 0.0);
    FW_CHECK_NEAR(st3m_esc_frame_hz(ST3M_ESC_ONESHOT125), 2000.0, 0.0);
    /* 2 kHz frame = 500 us period > 250 us longest pulse */
    FW_CHECK(1e6f / st3m_esc_frame_hz(ST3M_ESC_ONESHOT125) > 250.0f);
    FW_CHECK(1e6f / st3m_esc_frame_hz(ST3M_ESC_PWM400) > 2000.0f);
}

static void test_servo(void)
{
    const float half_pi = 1.57079633f;
    st3m_servo_cal_t r = {1500.0f, 381.97f, 900.0f, 2100.0f, -half_pi, half_pi};
    st3m_servo_cal_t l = {1500.0f, -381.97f, 900.0f, 2100.0f, -half_pi, half_pi};
    st3m_servo_cal_t trim = {1520.0f, 400.0f, 1000.0f, 2000.0f, -0.5f, 1.2f};
    FW_CHECK_NEAR(st3m_servo_pulse_us(&r, 0.0f, 0.0f), 1500.0, 1e-3);
    FW_CHECK_NEAR(st3m_servo_pulse_us(&r, 0.5f, 0.0f), 1500.0 + 190.985, 1e-2);
    FW_CHECK_NEAR(st3m_servo_pulse_us(&l, 0.5f, 0.0f), 1500.0 - 190.985, 1e-2);
    FW_CHECK_NEAR(st3m_servo_pulse_us(&r, half_pi, 0.0f), 2100.0, 0.05);
    FW_CHECK_NEAR(st3m_servo_pulse_us(&l, half_pi, 0.0f), 900.0, 0.05);
    FW_CHECK_NEAR(st3m_servo_pulse_us(&r, -half_pi, 0.0f), 900.0, 0.05);
    /* beyond the tilt travel: clamped to it */
    FW_CHECK_NEAR(st3m_servo_pulse_us(&r, 3.0f, 0.0f), st3m_servo_pulse_us(&r, half_pi, 0.0f), 0.0);
    FW_CHECK_NEAR(st3m_servo_pulse_us(&l, -9.0f, 0.0f), st3m_servo_pulse_us(&l, -half_pi, 0.0f), 0.0);
    /* NaN -> fallback; NaN fallback -> centre */
    FW_CHECK_NEAR(st3m_servo_pulse_us(&r, NAN, 0.25f), st3m_servo_pulse_us(&r, 0.25f, 0.0f), 0.0);
    FW_CHECK_NEAR(st3m_servo_pulse_us(&r, NAN, NAN), 1500.0, 1e-3);
    FW_CHECK(st3m_servo_pulse_us(&r, INFINITY, 0.0f) <= 2100.0f);
    FW_CHECK(st3m_servo_pulse_us(&r, -INFINITY, 0.0f) >= 900.0f);
    /* trim and pulse limits: 1520 + 400 * 1.2 = 2000 (limit); 1520 - 0.5 * 400 = 1320 */
    FW_CHECK_NEAR(st3m_servo_pulse_us(&trim, 0.0f, 0.0f), 1520.0, 1e-3);
    FW_CHECK_NEAR(st3m_servo_pulse_us(&trim, 1.0f, 0.0f), 1920.0, 1e-3);
    FW_CHECK_NEAR(st3m_servo_pulse_us(&trim, 1.5f, 0.0f), 2000.0, 1e-3);
    FW_CHECK_NEAR(st3m_servo_pulse_us(&trim, -2.0f, 0.0f), 1320.0, 1e-3);
    {
        /* sweep: never outside the pulse limits */
        int i;
        int outside = 0;
        for (i = -4000; i <= 4000; ++i) {
            float us = st3m_servo_pulse_us(&trim, (float)i * 1e-3f, 0.0f);
            if (us < 1000.0f || us > 2000.0f) {
                outside++;
            }
        }
        FW_CHECK_EQ_INT(outside, 0);
    }
}

static void test_level(void)
{
    st3m_level_gains_t g = {0.2f, 0.05f, 0.3f, 0.06f, 0.25f};
    float rates0[3] = {0.0f, 0.0f, 0.0f};
    float t[3];
    /* level and still: all at base */
    st3m_level_mix(&g, 0.5f, 0.0f, 0.0f, rates0, 1, t);
    FW_CHECK_NEAR(t[0], 0.5, 1e-7);
    FW_CHECK_NEAR(t[1], 0.5, 1e-7);
    FW_CHECK_NEAR(t[2], 0.5, 1e-7);
    /* rolled right (positive roll): the right rotor (2) must push harder */
    st3m_level_mix(&g, 0.5f, 0.1f, 0.0f, rates0, 1, t);
    FW_CHECK_NEAR(t[0], 0.5, 1e-7);
    FW_CHECK_NEAR(t[1], 0.5 + 0.5 * 0.02, 1e-6);
    FW_CHECK_NEAR(t[2], 0.5 - 0.5 * 0.02, 1e-6);
    /* nose up (positive pitch): front rotor (1) less, rear more */
    st3m_level_mix(&g, 0.5f, 0.0f, 0.1f, rates0, 1, t);
    FW_CHECK_NEAR(t[0], 0.5 - 0.03, 1e-6);
    FW_CHECK_NEAR(t[1], 0.5 + 0.015, 1e-6);
    FW_CHECK_NEAR(t[2], 0.5 + 0.015, 1e-6);
    /* rate damping: rolling right at 1 rad/s acts like a right roll */
    {
        float p[3] = {1.0f, 0.0f, 0.0f};
        st3m_level_mix(&g, 0.5f, 0.0f, 0.0f, p, 1, t);
        FW_CHECK_NEAR(t[1] - t[2], 0.05, 1e-6);
    }
    /* authority limit */
    st3m_level_mix(&g, 0.5f, 3.0f, 0.0f, rates0, 1, t);
    FW_CHECK_NEAR(t[1] - t[2], 0.25, 1e-6);
    /* IMU fault or NaN attitude: all at base */
    st3m_level_mix(&g, 0.4f, 0.3f, 0.3f, rates0, 0, t);
    FW_CHECK_NEAR(t[0], 0.4f, 0.0);
    FW_CHECK_NEAR(t[2], 0.4f, 0.0);
    st3m_level_mix(&g, 0.4f, NAN, 0.3f, rates0, 1, t);
    FW_CHECK_NEAR(t[1], 0.4f, 0.0);
    /* throttles never leave 0..1 */
    st3m_level_mix(&g, 0.95f, 0.0f, -3.0f, rates0, 1, t);
    FW_CHECK(t[0] <= 1.0f && t[1] >= 0.0f && t[2] >= 0.0f);
}

static void test_config_check(void)
{
    st3m_fw_config_t c;
    st3m_fw_t fw;
    st3m_fw_default_config(&c);
    FW_CHECK_EQ_INT(st3m_fw_config_check(&c), 0);
    c.esc_max_us = 900.0f;
    FW_CHECK_EQ_INT(st3m_fw_config_check(&c), ST3M_FW_CONFIG_BAD(esc_min_us));
    FW_CHECK(!st3m_fw_init(&fw, &c, 0u));
    st3m_fw_default_config(&c);
    c.esc_protocol = 7u;
    FW_CHECK_EQ_INT(st3m_fw_config_check(&c), ST3M_FW_CONFIG_BAD(esc_protocol));
    st3m_fw_default_config(&c);
    c.servo_us_per_rad[1] = 0.0f;
    FW_CHECK_EQ_INT(st3m_fw_config_check(&c), ST3M_FW_CONFIG_BAD(servo_us_per_rad));
    st3m_fw_default_config(&c);
    c.hover_tilt_rad = 2.0f;
    FW_CHECK_EQ_INT(st3m_fw_config_check(&c), ST3M_FW_CONFIG_BAD(hover_tilt_rad));
    st3m_fw_default_config(&c);
    c.hover_throttle = NAN;
    FW_CHECK_EQ_INT(st3m_fw_config_check(&c), ST3M_FW_CONFIG_BAD(hover_throttle));
    st3m_fw_default_config(&c);
    c.link_timeout_us = 0u;
    FW_CHECK_EQ_INT(st3m_fw_config_check(&c), ST3M_FW_CONFIG_BAD(link_timeout_us));
    st3m_fw_default_config(&c);
    c.policy_fallback = 2u;
    FW_CHECK_EQ_INT(st3m_fw_config_check(&c), ST3M_FW_CONFIG_BAD(policy_fallback));
    st3m_fw_default_config(&c);
    c.onboard_link_timeout_us = 0u;
    FW_CHECK_EQ_INT(st3m_fw_config_check(&c), ST3M_FW_CONFIG_BAD(onboard_link_timeout_us));
    st3m_fw_default_config(&c);
    c.onboard_recovery_max_gap_us = c.onboard_link_timeout_us + 1u;
    FW_CHECK_EQ_INT(st3m_fw_config_check(&c), ST3M_FW_CONFIG_BAD(onboard_recovery_max_gap_us));
    st3m_fw_default_config(&c);
    c.onboard_controller = ST3M_FW_ONBOARD_PID + 1u;
    FW_CHECK_EQ_INT(st3m_fw_config_check(&c), ST3M_FW_CONFIG_BAD(onboard_controller));
    {   /* the field table names every field in order, each after the last */
        const char *name = NULL;
        size_t i = 0, off = 0, size = 0, end = 0;
        while (st3m_fw_config_field(i, &name, &off, &size)) {
            FW_CHECK(off >= end && size > 0u);
            end = off + size;
            ++i;
        }
        FW_CHECK_EQ_INT((int)i, 44);
        FW_CHECK(end == sizeof(st3m_fw_config_t));
        FW_CHECK(st3m_fw_config_field(25, &name, &off, &size));
        FW_CHECK(strcmp(name, "td_still_us") == 0 && off == offsetof(st3m_fw_config_t, td_still_us));
    }
    FW_CHECK(st3m_fw_init(&fw, NULL, 0u));
    FW_CHECK_EQ_INT(fw.fs.state, ST3M_STATE_DISARMED);
    FW_CHECK(st3m_fw_sizeof(ST3M_FW_SIZEOF_DEVICE) == sizeof(st3m_fw_t));
    FW_CHECK(st3m_fw_sizeof(99) == 0u);
}

int main(void)
{
    test_esc();
    test_servo();
    test_level();
    test_config_check();
    return fw_test_finish("test_fw_outputs");
}
