/* st3m_vz: the failsafe's vertical speed, from the IMU alone, and its controller.
 *
 * Estimate (NED, positive down, m/s). Each IMU sample, with q the AHRS
 * attitude after that sample (body -> NED) and f the specific force:
 *
 *   a_z = (R(q) f)_z + g - offset          vertical acceleration, m/s^2
 *   v  += a_z dt                            clamped to +-v_max_m_s
 *
 * `offset` is what a_z reads at rest: the accelerometer's bias along the
 * vertical plus the AHRS's tilt error. It is learnt on the ground: while the
 * caller says the vehicle is at rest (DISARMED and the AHRS's rest test), v
 * is zero (a zero-velocity update) and offset is the mean of the samples at
 * rest (after cal_tau_s of them a low-pass of that time constant, so it
 * follows a slow change of the bias); after cal_min_s at rest the estimate is
 * valid.
 * From then on v is pure integration: a vehicle that takes off from rest
 * knows its vertical speed for as long as the integral stays good.
 *
 * Its limits (firmware/README.md, "Failsafe descent"):
 *   - there is no measurement of velocity, so nothing corrects a drift: an
 *     offset error of e m/s^2 becomes e * t m/s after t s (0.01 m/s^2, the
 *     noise of 1 s of averaging at rest plus a changed tilt error, is 0.6 m/s
 *     after 60 s); a sustained horizontal acceleration a_h seen with an
 *     attitude error eps adds a_h * eps;
 *   - a gap in the IMU samples longer than gap_max_s loses the integral: the
 *     estimate is invalid until the next calibration at rest (the failsafe then
 *     flies the open-loop throttles, st3m_fw.h);
 *   - a device powered on in the air never calibrates: invalid.
 * A leak towards zero (leak_tau_s > 0) bounds a drift at e * leak_tau_s but
 * turns a steady descent into an accelerating one (a constant velocity reads
 * as zero after a few leak_tau_s), so the default is no leak and the bound
 * is the clamp.
 *
 * Controller (PI on the vertical speed, around the hover throttle):
 *
 *   e = v - v_set                 (> 0: sinking faster than wanted)
 *   u = hover + kp e + i,   i += ki e dt   (frozen while u is saturated the same way)
 *   u clamped to [u_min, u_max]
 *
 * With b = d(vertical acceleration)/d(throttle) = 2 g / hover (thrust grows
 * with the square of the throttle), the loop is e'' + b kp e' + b ki e = 0;
 * the vehicle file's generator (python/st3m/firmware/config_header.py) places
 * it at wn, zeta. Time is an argument (dt); nothing here reads a clock.
 */
#ifndef ST3M_VZ_H
#define ST3M_VZ_H

#include <stdbool.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    float cal_tau_s;  /* offset low-pass at rest, s */
    float cal_min_s;  /* at rest this long before the estimate is valid, s */
    float v_max_m_s;  /* bound of |v|, m/s */
    float gap_max_s;  /* a sample interval longer than this invalidates the estimate, s */
    float leak_tau_s; /* 0: no leak (see above) */
} st3m_vz_config_t;

typedef struct {
    st3m_vz_config_t cfg;
    float v_m_s;       /* vertical speed estimate, NED (down +), m/s */
    float a_m_s2;      /* the last vertical acceleration, offset removed, m/s^2 */
    float offset_m_s2; /* a_z at rest (learnt), m/s^2 */
    float rest_s;      /* time at rest so far, s */
    uint32_t rest_n;   /* samples at rest so far */
    bool have_offset;  /* offset has been seeded by a sample at rest */
    bool valid;        /* calibrated at rest and integrated without a gap since */
} st3m_vz_t;

typedef struct {
    float kp;      /* throttle per m/s of vertical speed error */
    float ki;      /* throttle per m (integrated speed error) */
    float hover;   /* feed-forward, throttle fraction */
    float u_min;   /* output range, throttle fraction */
    float u_max;
    float integ;   /* integral term, throttle */
} st3m_vzc_t;

void st3m_vz_init(st3m_vz_t *e, const st3m_vz_config_t *cfg);

/* One IMU sample: q (w, x, y, z) the attitude after this sample, accel the
 * specific force (m/s^2, body FRD), dt s since the previous sample (0 for the
 * first), at_rest the caller's verdict (on the ground, disarmed, still).
 * Non-finite inputs invalidate the estimate. */
void st3m_vz_update(st3m_vz_t *e, const float q[4], const float accel[3], float dt, bool at_rest);

/* Forget the integral (an IMU gap noticed by the caller): invalid until the next rest. */
void st3m_vz_invalidate(st3m_vz_t *e);

/* The controller: gains, hover feed-forward and range; integral zero. */
void st3m_vzc_init(st3m_vzc_t *c, float kp, float ki, float hover, float u_min, float u_max);
void st3m_vzc_reset(st3m_vzc_t *c);
/* One step: the throttle that drives v (m/s, NED) towards v_set over dt s. */
float st3m_vzc_step(st3m_vzc_t *c, float v_set, float v, float dt);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_VZ_H */
