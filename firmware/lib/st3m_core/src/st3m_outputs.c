#include "st3m_outputs.h"

static int st3m_isnan_(float x);

static int st3m_isnan_(float x) { return x != x; }

float st3m_clampf(float x, float lo, float hi)
{
    if (st3m_isnan_(x) || x < lo) {
        return lo;
    }
    if (x > hi) {
        return hi;
    }
    return x;
}

float st3m_esc_frame_hz(uint8_t protocol)
{
    return protocol == (uint8_t)ST3M_ESC_ONESHOT125 ? ST3M_ESC_ONESHOT125_HZ : ST3M_ESC_PWM400_HZ;
}

float st3m_esc_pulse_us(const st3m_esc_cal_t *cal, float throttle)
{
    float t = st3m_clampf(throttle, 0.0f, 1.0f);
    float us = cal->min_us + t * (cal->max_us - cal->min_us);
    us = st3m_clampf(us, cal->min_us, cal->max_us);
#if defined(ST3M_FUZZ_BREAK_BOUNDS) /* test-only (fuzz/README.md): full throttle overshoots */
    if (t > 0.99f) us = cal->max_us + 10.0f;
#endif
    if (cal->protocol == (uint8_t)ST3M_ESC_ONESHOT125) {
        us *= 0.125f;
    }
    return us;
}

float st3m_servo_pulse_us(const st3m_servo_cal_t *cal, float tilt_rad, float fallback_rad)
{
    float mu = tilt_rad;
    if (st3m_isnan_(mu)) {
        mu = st3m_isnan_(fallback_rad) ? 0.0f : fallback_rad;
    }
    mu = st3m_clampf(mu, cal->tilt_min, cal->tilt_max);
    return st3m_clampf(cal->center_us + cal->us_per_rad * mu, cal->min_us, cal->max_us);
}
