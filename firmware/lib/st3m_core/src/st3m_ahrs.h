/* st3m_ahrs: Mahony complementary filter (Mahony, Hamel, Pflimlin 2008,
 * "Nonlinear complementary filters on the special orthogonal group"),
 * quaternion form, for an IMU without magnetometer.
 *
 * Frames: body FRD, world NED; q = (w, x, y, z) rotates body vectors into
 * NED (the protocol's TELEMETRY attitude). The accelerometer measures
 * specific force, so a level vehicle at rest reads (0, 0, -g). Yaw is not
 * observable here and only integrates the gyro. Call it at every IMU sample
 * (the Teensy runs it at 1 kHz; >= 500 Hz is the design point).
 */
#ifndef ST3M_AHRS_H
#define ST3M_AHRS_H

#include <stdbool.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define ST3M_GRAVITY 9.80665f

typedef struct {
    float q[4];          /* w, x, y, z: body -> NED */
    float bias[3];       /* integral term, rad/s (gyro bias estimate, sign flipped) */
    float kp;            /* proportional gain, 1/s */
    float ki;            /* integral gain, 1/s^2 */
    bool initialised;    /* roll/pitch taken from the first valid accel sample */
} st3m_ahrs_t;

void st3m_ahrs_init(st3m_ahrs_t *a, float kp, float ki);

/* One filter step. accel in m/s^2 (specific force, FRD), gyro in rad/s
 * (FRD), dt in s (clamped to 0..0.05; 0 only re-normalises). The accel
 * correction is used only when |accel| is within 0.5..1.5 g. Returns false
 * (state unchanged) if any input is NaN or infinite. */
bool st3m_ahrs_update(st3m_ahrs_t *a, const float accel[3], const float gyro[3], float dt);

/* Roll, pitch, yaw (Z-Y-X Tait-Bryan, rad) of the current estimate. */
void st3m_ahrs_euler(const st3m_ahrs_t *a, float *roll, float *pitch, float *yaw);

/* Quaternion (w, x, y, z) from Z-Y-X Euler angles (rad). */
void st3m_quat_from_euler(float roll, float pitch, float yaw, float q[4]);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_AHRS_H */
