/* st3m_outputs: actuator mapping of the portable firmware core.
 *
 * Throttle fraction (0..1) -> ESC pulse, tilt angle (rad) -> servo pulse.
 * Every function clamps: whatever it is given (NaN and infinity included),
 * the pulse it returns lies inside the calibrated range, so nothing outside
 * that range can reach a pin. Pure functions over caller-owned calibration.
 */
#ifndef ST3M_OUTPUTS_H
#define ST3M_OUTPUTS_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* ESC output protocols. The calibration (min/max) is always given in
 * standard-PWM microseconds (e.g. 1000..2000); OneShot125 sends one eighth of
 * that pulse (125..250 us) at a faster frame rate. */
typedef enum {
    ST3M_ESC_PWM400 = 0,     /* 400 Hz frame, pulse = min..max us       */
    ST3M_ESC_ONESHOT125 = 1  /* 2 kHz frame, pulse = (min..max) / 8 us  */
} st3m_esc_protocol_t;

#define ST3M_ESC_PWM400_HZ 400.0f
#define ST3M_ESC_ONESHOT125_HZ 2000.0f
#define ST3M_SERVO_HZ 50.0f

typedef struct {
    float min_us;      /* calibrated pulse at throttle 0, standard-PWM us */
    float max_us;      /* calibrated pulse at throttle 1, standard-PWM us */
    uint8_t protocol;  /* st3m_esc_protocol_t */
} st3m_esc_cal_t;

typedef struct {
    float center_us;   /* pulse at tilt 0 (trim) */
    float us_per_rad;  /* slope; its sign is the mounting direction */
    float min_us;      /* hard travel limits of the pulse */
    float max_us;
    float tilt_min;    /* tilt travel limits, rad */
    float tilt_max;
} st3m_servo_cal_t;

/* Frame rate of an ESC protocol, Hz (unknown protocol: the 400 Hz PWM rate). */
float st3m_esc_frame_hz(uint8_t protocol);

/* Pulse width on the pin, us, for a throttle fraction. Throttle is clamped to
 * 0..1; NaN maps to the minimum pulse. */
float st3m_esc_pulse_us(const st3m_esc_cal_t *cal, float throttle);

/* Pulse width on the pin, us, for a tilt angle (rad from vertical). The tilt
 * is clamped to [tilt_min, tilt_max] and the pulse to [min_us, max_us]; a
 * NaN tilt maps to `fallback_rad` (itself clamped; NaN fallback -> centre). */
float st3m_servo_pulse_us(const st3m_servo_cal_t *cal, float tilt_rad, float fallback_rad);

/* Clamp helper shared by the core: NaN -> lo. */
float st3m_clampf(float x, float lo, float hi);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_OUTPUTS_H */
