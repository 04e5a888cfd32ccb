/* st3m_ahrs: Mahony complementary filter (Mahony, Hamel, Pflimlin 2008,
 * "Nonlinear complementary filters on the special orthogonal group"),
 * quaternion form, for an IMU without magnetometer.
 *
 * Frames: body FRD, world NED; q = (w, x, y, z) rotates body vectors into
 * NED (the protocol's TELEMETRY attitude). The accelerometer measures
 * specific force, so a level vehicle at rest reads (0, 0, -g). Yaw is not
 * observable here and only integrates the gyro. Call it at every IMU sample
 * (the Teensy runs it at 1 kHz; >= 500 Hz is the design point).
 *
 * The accelerometer is gravity only when the vehicle does not accelerate.
 * With nothing on board that measures velocity, a sustained acceleration
 * a_h tilts the apparent gravity by atan(a_h / g) (the transition's
 * 3.75 m/s^2 is 21 deg) and a plain Mahony filter leans towards it with time
 * constant 1/kp. So the accelerometer correction is weighted:
 *
 *   w = w_norm(| |f| / g - 1 |) * w_innov(angle(measured down, estimated down))
 *
 *   w_norm:  1 up to ST3M_AHRS_NORM_FULL (5 %), linear to 0 at
 *            ST3M_AHRS_NORM_ZERO (20 %): coordinated turns, climbs, bumps.
 *   w_innov: 1 up to ST3M_AHRS_INNOV_FULL_DEG (5 deg), linear to 0 at
 *            ST3M_AHRS_INNOV_ZERO_DEG (15 deg): a horizontal acceleration
 *            changes |f| only to second order (0.5 g is +11.8 %) but turns
 *            the measured down at once, while a gyro-propagated estimate
 *            drifts by bias / kp, a few degrees at most.
 *
 * In flight the gyro-bias integral (ki) learns only while w = 1 (frozen
 * otherwise, and while recovering); the bias is clamped to
 * +-ST3M_AHRS_BIAS_MAX_RAD_S. Two exceptions to the innovation gate:
 *
 *   initial alignment: at rest (|gyro| < ST3M_AHRS_STILL_GYRO_RAD_S,
 *     | |f| / g - 1 | < ST3M_AHRS_STILL_NORM and f within
 *     ST3M_AHRS_STILL_ACC_M_S2 of its ST3M_AHRS_STILL_LPF_S low-pass, all
 *     for ST3M_AHRS_STILL_S) and before the vehicle has first been in motion
 *     for ST3M_AHRS_MOVED_S in a row (take-off), i.e. on the ground before
 *     flight, kp is at least ST3M_AHRS_KP_ALIGN and the innovation gate is
 *     off (a 20 deg error converges in about 2 s), and the gyro bias of all
 *     three axes is the gyro reading itself, low-passed over
 *     ST3M_AHRS_BIAS_REST_S (if ki > 0; the accel-driven integral is not
 *     used there, so an acceleration the rest test misses is not learnt as
 *     a bias). The low-pass test catches a horizontal acceleration that
 *     neither |f| nor the gyro shows (0.3 m/s^2, 1.7 deg of apparent tilt).
 *   recovery: if the innovation gate has rejected an accelerometer whose
 *     norm is fully trusted (w_norm = 1) for ST3M_AHRS_RECOVERY_S in a row,
 *     the estimate is taken to be wrong (no acceleration lasts that long
 *     within 5 % of g at this vehicle's speeds) and the gate is off, at gain
 *     kp, until the innovation is back under ST3M_AHRS_INNOV_FULL_DEG.
 *
 * Every option below can be overridden with -D at build time.
 */
#ifndef ST3M_AHRS_H
#define ST3M_AHRS_H

#include <stdbool.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define ST3M_GRAVITY 9.80665f

#ifndef ST3M_AHRS_NORM_FULL
#define ST3M_AHRS_NORM_FULL 0.05f        /* | |f|/g - 1 | for full accel weight */
#endif
#ifndef ST3M_AHRS_NORM_ZERO
#define ST3M_AHRS_NORM_ZERO 0.20f        /* ... and for none */
#endif
#ifndef ST3M_AHRS_INNOV_FULL_DEG
#define ST3M_AHRS_INNOV_FULL_DEG 5.0f    /* measured vs estimated down, full weight */
#endif
#ifndef ST3M_AHRS_INNOV_ZERO_DEG
#define ST3M_AHRS_INNOV_ZERO_DEG 15.0f   /* ... and none */
#endif
#ifndef ST3M_AHRS_RECOVERY_S
#define ST3M_AHRS_RECOVERY_S 5.0f        /* trusted norm, rejected direction: estimate wrong */
#endif
#ifndef ST3M_AHRS_KP_ALIGN
#define ST3M_AHRS_KP_ALIGN 5.0f          /* 1/s, initial alignment at rest */
#endif
#ifndef ST3M_AHRS_BIAS_REST_S
#define ST3M_AHRS_BIAS_REST_S 1.0f       /* s: gyro bias = low-passed -gyro at rest */
#endif
#ifndef ST3M_AHRS_STILL_GYRO_RAD_S
#define ST3M_AHRS_STILL_GYRO_RAD_S 0.1f  /* |gyro| below this (bias included) is at rest */
#endif
#ifndef ST3M_AHRS_STILL_NORM
#define ST3M_AHRS_STILL_NORM 0.05f       /* | |f|/g - 1 | below this is at rest */
#endif
#ifndef ST3M_AHRS_STILL_ACC_M_S2
#define ST3M_AHRS_STILL_ACC_M_S2 0.3f    /* |f - low-pass(f)| below this is at rest */
#endif
#ifndef ST3M_AHRS_STILL_LPF_S
#define ST3M_AHRS_STILL_LPF_S 0.5f       /* time constant of that low-pass, s */
#endif
#ifndef ST3M_AHRS_STILL_S
#define ST3M_AHRS_STILL_S 0.5f           /* at rest this long before the fast gains */
#endif
#ifndef ST3M_AHRS_MOVED_S
#define ST3M_AHRS_MOVED_S 2.0f           /* in motion this long: alignment over for good */
#endif
#ifndef ST3M_AHRS_BIAS_MAX_RAD_S
#define ST3M_AHRS_BIAS_MAX_RAD_S 0.35f   /* MPU-6050 zero-rate tolerance, +-20 deg/s */
#endif

typedef struct {
    float q[4];          /* w, x, y, z: body -> NED */
    float bias[3];       /* integral term, rad/s (gyro bias estimate, sign flipped) */
    float kp;            /* proportional gain, 1/s */
    float ki;            /* integral gain, 1/s^2 */
    bool initialised;    /* roll/pitch taken from the first valid accel sample */
    bool aligning;       /* initial alignment: not yet in motion for ST3M_AHRS_MOVED_S */
    bool recovering;     /* innovation gate off after ST3M_AHRS_RECOVERY_S of rejection */
    float reject_s;      /* time the gate has rejected a trusted-norm accelerometer, s */
    float acc_weight;    /* w of the last update, 0..1 (diagnostic) */
    float f_lpf[3];      /* low-passed accel, m/s^2 (rest detection) */
    float still_s;       /* time at rest, s */
    float moving_s;      /* time not at rest, s */
} st3m_ahrs_t;

void st3m_ahrs_init(st3m_ahrs_t *a, float kp, float ki);

/* One filter step. accel in m/s^2 (specific force, FRD), gyro in rad/s
 * (FRD), dt in s (clamped to 0..0.05; 0 only re-normalises). The accel
 * correction is weighted as described above (none beyond 20 % of g).
 * Returns false (state unchanged) if any input is NaN or infinite. */
bool st3m_ahrs_update(st3m_ahrs_t *a, const float accel[3], const float gyro[3], float dt);

/* Roll, pitch, yaw (Z-Y-X Tait-Bryan, rad) of the current estimate. */
void st3m_ahrs_euler(const st3m_ahrs_t *a, float *roll, float *pitch, float *yaw);

/* Quaternion (w, x, y, z) from Z-Y-X Euler angles (rad). */
void st3m_quat_from_euler(float roll, float pitch, float yaw, float q[4]);

/* Scale q (w, x, y, z) to unit length; a zero, tiny or non-finite q becomes the identity. */
void st3m_quat_normalise(float q[4]);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_AHRS_H */
