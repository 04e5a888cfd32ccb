/* st3m_params: the vehicle's calibration as a stored image (EEPROM), with a
 * version and a CRC, and its application to the firmware.
 *
 * What is stored (v1): the ESC range, per tilt servo its centre, slope and
 * travel limits, the hover throttle, the accelerometer's bias and scale per
 * body axis (a six-position calibration), and the IMU axis mapping (chip ->
 * body FRD). Not stored: the gyro bias, which drifts with temperature and is
 * measured at every power-on while the vehicle is still (st3m_imu_health.h).
 *
 * Image, little-endian, ST3M_PARAMS_IMAGE_SIZE bytes:
 *     0  u32  magic ST3M_PARAMS_MAGIC ("S3MP")
 *     4  u16  version ST3M_PARAMS_VERSION
 *     6  u16  payload length (ST3M_PARAMS_PAYLOAD_SIZE for this version)
 *     8  payload: f32 esc_min_us, esc_max_us, servo_center_us[2],
 *        servo_us_per_rad[2], servo_min_us[2], servo_max_us[2], hover_throttle,
 *        accel_bias_m_s2[3], accel_scale[3]; i8 axis_map[3]; u8 0
 *     8+n u32 CRC-32 (st3m_crc32) of bytes 0 .. 8+n-1
 *
 * Loading never fails: a blank, corrupt, other-version or out-of-range image
 * gives the compiled defaults and a status saying which (st3m_params_load).
 */
#ifndef ST3M_PARAMS_H
#define ST3M_PARAMS_H

#include <stddef.h>
#include <stdint.h>

#include "st3m_fw.h"

#ifdef __cplusplus
extern "C" {
#endif

#define ST3M_PARAMS_MAGIC 0x504D3353u /* bytes 'S' '3' 'M' 'P' */
#define ST3M_PARAMS_VERSION 1u
#define ST3M_PARAMS_PAYLOAD_SIZE 72u
#define ST3M_PARAMS_IMAGE_SIZE (8u + ST3M_PARAMS_PAYLOAD_SIZE + 4u)

/* Default IMU mounting (firmware/README.md): chip x forward, y left, z up ->
 * body x = +chip x, y = -chip y, z = -chip z. Entry k: body axis k is chip
 * axis |m| - 1 with the sign of m. */
#ifndef ST3M_PARAMS_DEFAULT_AXIS_MAP
#define ST3M_PARAMS_DEFAULT_AXIS_MAP {1, -2, -3}
#endif

/* Plausibility bounds of the IMU calibration (beyond them the image is refused). */
#define ST3M_PARAMS_ACCEL_BIAS_MAX_M_S2 3.0f
#define ST3M_PARAMS_ACCEL_SCALE_MIN 0.8f
#define ST3M_PARAMS_ACCEL_SCALE_MAX 1.2f

typedef struct {
    float esc_min_us;          /* ESC pulse at throttle 0, standard-PWM us */
    float esc_max_us;          /* ESC pulse at throttle 1, standard-PWM us */
    float servo_center_us[2];  /* tilt servo pulse at tilt 0 (right, left), us */
    float servo_us_per_rad[2]; /* tilt servo slope, us/rad (sign = direction) */
    float servo_min_us[2];     /* tilt servo travel limits, us */
    float servo_max_us[2];
    float hover_throttle;      /* failsafe hold throttle, fraction */
    float accel_bias_m_s2[3];  /* subtracted from the body-frame specific force, m/s^2 */
    float accel_scale[3];      /* then multiplied, per body axis (1 = none) */
    int8_t axis_map[3];        /* chip -> body FRD (see ST3M_PARAMS_DEFAULT_AXIS_MAP) */
} st3m_params_t;

typedef enum {
    ST3M_PARAMS_OK = 0,
    ST3M_PARAMS_BLANK,          /* erased (all 0xFF) or never written (all 0x00) */
    ST3M_PARAMS_BAD_MAGIC,      /* something else is stored there */
    ST3M_PARAMS_OTHER_VERSION,  /* written by another firmware version */
    ST3M_PARAMS_BAD_LENGTH,     /* too short, or a payload length not this version's */
    ST3M_PARAMS_BAD_CRC,        /* corrupt */
    ST3M_PARAMS_BAD_VALUES      /* intact but out of range (st3m_params_check) */
} st3m_params_status_t;

/* The parameters a config holds, with no IMU correction and the default mounting. */
void st3m_params_from_config(const st3m_fw_config_t *cfg, st3m_params_t *p);

/* cfg with p's fields written over it. */
void st3m_params_apply(const st3m_params_t *p, st3m_fw_config_t *cfg);

/* 0 if p is usable on top of base (axis map a signed permutation, IMU
 * calibration finite and within the bounds above, and the resulting config
 * passes st3m_fw_config_check); otherwise a positive number: 100 + the axis
 * map / IMU problem, or the config check's field number. */
int st3m_params_check(const st3m_params_t *p, const st3m_fw_config_t *base);

/* Write the image of p into buf; returns ST3M_PARAMS_IMAGE_SIZE, or 0 if cap is too small. */
size_t st3m_params_encode(const st3m_params_t *p, uint8_t *buf, size_t cap);

/* Read an image (len bytes at buf) into p. Anything but ST3M_PARAMS_OK
 * leaves p untouched. Values are not judged (see st3m_params_load). */
st3m_params_status_t st3m_params_decode(const uint8_t *buf, size_t len, st3m_params_t *p);

/* What the firmware does at power-on: decode and check the image; on
 * success p and cfg are the stored parameters over defaults, otherwise p
 * and cfg are the defaults (cfg = *defaults, p from it) and the status says
 * why. */
st3m_params_status_t st3m_params_load(const uint8_t *buf, size_t len, const st3m_fw_config_t *defaults,
                                      st3m_params_t *p, st3m_fw_config_t *cfg);

/* One-word name of a status ("ok", "blank", "bad-magic", "other-version",
 * "bad-length", "bad-crc", "bad-values"). */
const char *st3m_params_status_name(st3m_params_status_t s);

/* A chip-frame IMU sample to body FRD with the accelerometer calibration
 * applied (the gyro is only remapped: its bias is st3m_imu_health's). */
void st3m_params_map_imu(const st3m_params_t *p, const float accel_chip[3], const float gyro_chip[3],
                         float accel_body[3], float gyro_body[3]);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_PARAMS_H */
