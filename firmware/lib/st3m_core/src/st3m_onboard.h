/* st3m_onboard: the on-board flight mode's state (protocol/SPEC.md section 10).
 *
 * In on-board mode the ground station sends NAV_UPLINK frames (the position
 * source's position and velocity with their vehicle-clock measurement time,
 * and a one-point reference preview) instead of COMMANDs, and the exported
 * policy flies the vehicle at 100 Hz on the vehicle's own state estimate.
 * This module holds that estimate and the reference:
 *
 *   - the navigation filter st3m_nav runs on every IMU sample; each uplinked
 *     sample is fused at its true measurement time (t_meas_us, the filter's
 *     delayed horizon), so a sample that spent 150 ms on the radio is fused
 *     against the state of 150 ms ago and the IMU propagates it to now;
 *   - the reference is evaluated at the vehicle's own time from the preview
 *     (ref_pos + ref_vel dt + ref_acc dt^2 / 2, dt = now - t_ref_us clamped
 *     to 0..ST3M_ONBOARD_REF_DT_MAX_US), then damped with the velocity error
 *     on board (the ST3M controller's target damping, st3m.control.target_damping:
 *     the target moves by clip(k (ref_vel - v), +-max)), and the observation
 *     is seen from the heading frame ref_yaw (st3m.control.heading.yaw_frame).
 *
 * What the observation builder (st3m_obs.h) then gets: v_body (the filter's
 * velocity in body axes), delta_p (the damped target minus the filter's
 * position, turned into the heading frame) and the quaternion of the heading
 * frame's attitude (qz(-ref_yaw) * q). Plain C99, no globals, no heap; time
 * is an argument (u32 us of the firmware's clock).
 */
#ifndef ST3M_ONBOARD_H
#define ST3M_ONBOARD_H

#include <stdbool.h>
#include <stdint.h>

#include "st3m_nav.h"
#include "st3m_protocol.h"

#ifdef __cplusplus
extern "C" {
#endif

#define ST3M_ONBOARD_PERIOD_US 10000u      /* the policy's control period (100 Hz, as trained) */
#define ST3M_ONBOARD_REF_DT_MAX_US 500000u /* the preview is extrapolated this far at most */
#define ST3M_ONBOARD_SIGMA_MAX 100.0f      /* sigmas above this (m, m/s) are refused as nonsense */
#define ST3M_ONBOARD_POS_MAX_M 100000.0f   /* |position| and |reference| beyond this are refused */
#define ST3M_ONBOARD_VEL_MAX_M_S 200.0f    /* |velocity|, |ref_vel|; |ref_acc| < 10x this in m/s^2 */
#define ST3M_ONBOARD_REST_PERIOD_US 100000u /* the resting height at most at 10 Hz */
#define ST3M_ONBOARD_REST_SIGMA_M 0.02f    /* ... with this 1-sigma, m (as the ground station's) */

/* Target damping on board (st3m.control.target_damping.TargetDamping). */
typedef struct {
    float gain_h_s;    /* s, target shift per m/s of north/east velocity error */
    float gain_v_s;    /* s, the same for down */
    float shift_max_m; /* m, per axis */
} st3m_onboard_damping_t;

typedef struct {
    st3m_nav_t nav;
    st3m_nav_uplink_t up;     /* the last accepted uplink */
    bool have_up;
    bool up_new;              /* the last accepted uplink carried a new t_meas_us (not a repeat) */
    bool active;              /* on-board mode selected (the last valid steering frame was an uplink) */
    bool have_imu;
    uint32_t imu_us;          /* the newest IMU sample fed to the filter */
    uint32_t last_meas_us;    /* t_meas_us of the last sample handed to the filter */
    bool have_meas;
    bool policy_ran;          /* the policy has run since the mode was (re)entered */
    uint32_t policy_us;       /* when it last ran */
    float held[5];            /* its last output, held between control periods */
    uint32_t uplinks_ok;
    uint32_t uplinks_rejected;
    uint32_t rest_us;         /* when the resting height was last handed to the filter */
    bool have_rest;
    uint32_t n_rest;          /* resting heights handed to the filter */
} st3m_onboard_t;

/* Forget everything (power-on): the filter re-aligns from the next IMU samples. */
void st3m_onboard_init(st3m_onboard_t *ob);

/* One IMU sample (body FRD, m/s^2 and rad/s) at now_us: the filter's prediction. */
void st3m_onboard_imu(st3m_onboard_t *ob, const float accel[3], const float gyro[3], uint32_t now_us);

/* The vehicle rests on its gear (the caller: DISARMED and still), so its navigated point is at
 * NED down rest_pd_m (minus the gear height: the flight frame's ground is z = 0). Once the
 * filter has a position and a baro offset, this height is fused (st3m_nav_fuse_height, sigma
 * ST3M_ONBOARD_REST_SIGMA_M) at most every ST3M_ONBOARD_REST_PERIOD_US: it ties the baro's
 * offset to the ground, as the ground station's filter does (st3m.link.navstate.GroundNav),
 * rather than to the GPS's height. Returns true when a height was handed to the filter. */
bool st3m_onboard_rest(st3m_onboard_t *ob, float rest_pd_m, uint32_t now_us);

/* Whether an uplink is usable: every float finite, sigmas in (0, ST3M_ONBOARD_SIGMA_MAX],
 * magnitudes within the ST3M_ONBOARD_*_MAX bounds. */
bool st3m_onboard_uplink_valid(const st3m_nav_uplink_t *u);

/* A received uplink: refused (false, counted, nothing changed) unless valid; else the
 * reference is kept and the sample handed to the filter at t_meas_us (once per distinct
 * t_meas_us: the ground may repeat a sample with a new reference). A sample the filter
 * refuses (older than its horizon, gated out) still brings its reference. */
bool st3m_onboard_uplink(st3m_onboard_t *ob, const st3m_nav_uplink_t *u);

/* The filter has a position (a sample was fused) and there is a reference. */
bool st3m_onboard_ready(const st3m_onboard_t *ob);

/* The reference at now_us (the preview evaluated), NED m and m/s. */
void st3m_onboard_reference(const st3m_onboard_t *ob, uint32_t now_us, float pos[3], float vel[3]);

/* What the observation builder needs at now_us (see the header comment):
 * quat_obs (w x y z, the heading frame's attitude), v_body m/s, delta_p m. */
void st3m_onboard_observe(const st3m_onboard_t *ob, uint32_t now_us, const st3m_onboard_damping_t *damping,
                          float quat_obs[4], float v_body[3], float delta_p[3]);

/* 100 Hz: true when the policy is due at now_us (the first call after the mode is
 * entered, then every ST3M_ONBOARD_PERIOD_US); st3m_onboard_mark_ran records a run. */
bool st3m_onboard_policy_due(const st3m_onboard_t *ob, uint32_t now_us);
void st3m_onboard_mark_ran(st3m_onboard_t *ob, uint32_t now_us, const float out[5]);

/* sizeof(st3m_onboard_t): host bindings allocate it as opaque bytes (its filter comes first). */
uint32_t st3m_onboard_sizeof(void);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_ONBOARD_H */
