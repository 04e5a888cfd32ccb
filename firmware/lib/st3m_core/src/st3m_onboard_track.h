/* st3m_onboard_track: the track controller flying on board (cfg.onboard_controller
 * ST3M_FW_ONBOARD_TRACK; protocol/SPEC.md section 10).
 *
 * The track controller is the exported track policy plus the observation v2
 * builder with its memory (st3m_obs_track.h), nothing else: on board it runs
 * exactly what python/st3m/control/track.py runs on the ground, each 100 Hz
 * control period, on the vehicle's own navigation filter:
 *
 *   - the reference: the uplinked one-point preview evaluated at the vehicle's
 *     time, ref(now) = ref_pos + ref_vel dt + ref_acc dt^2 / 2
 *     (st3m_onboard_reference, dt = now - t_ref clamped to 0..500 ms). The
 *     ground's controller is given the exact reference each tick; on board the
 *     reference between uplinks and over the round trip is this quadratic. For
 *     the track controller the ground uplinks its memory's low-passed a_ref as
 *     ref_acc (st3m.link.onboard), and the quadratic then stays within mean
 *     0.2 / 1.1 cm, max 2.1 / 8.2 cm of the exact BalancePath reference at
 *     100 / 300 ms on the transition (climb-turn: 0.5 / 2.5, max 2.6 / 12.7 cm);
 *     the raw difference of differences would give max 9.8 / 84 cm. v_ref and
 *     a_ref are then the builder's own filtered differences of ref(now), as in
 *     training; ref_yaw is not used: the builder turns its own yaw frame;
 *   - the vehicle: position, velocity and attitude from st3m_nav, the rates
 *     from the gyro, the previous action from the command applied last tick;
 *   - the memory is reset when the mode is (re)entered ARMED: reference now,
 *     the vehicle's own heading, the preview's velocity (zero on the ground, as
 *     the Python controller starts), integral zero, then advanced one period,
 *     as TrackController's first tick. Each later period advances it by the
 *     time since the previous run (0.01 s at 100 Hz).
 *
 * The policy is the exported track_policy.h, linked in its own translation
 * unit (st3m_onboard_track.c with ST3M_WITH_TRACK_POLICY; its symbols are
 * static, so it sits beside the ST3M policy's st3m_policy.h in one firmware).
 * Its output goes through the caller's command validation (st3m_fw.c).
 *
 * Compile-time options:
 *     ST3M_WITH_TRACK_POLICY    link the exported track policy header
 *     ST3M_TRACK_POLICY_HEADER  its name (default "track_policy.h"); it must define
 *                               ST3M_POLICY_OBS_DIM 32 (observation v2)
 * Plain C99, no globals, no heap; time is an argument.
 */
#ifndef ST3M_ONBOARD_TRACK_H
#define ST3M_ONBOARD_TRACK_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "st3m_obs_track.h"
#include "st3m_onboard.h"

#ifdef __cplusplus
extern "C" {
#endif

#define ST3M_ONBOARD_TRACK_DT_MIN_S 0.001 /* the memory's step is the time since the last run, */
#define ST3M_ONBOARD_TRACK_DT_MAX_S 0.05  /* clamped to this range (s) */

typedef struct {
    st3m_obs_track_mem_t mem;
    void (*policy)(const float *obs, float *act); /* the track policy; NULL: not carried */
    uint32_t last_us;                             /* the previous run */
    float pos[3];                                 /* m NED, the filter's position this period */
    float v_body[3];                              /* m/s, the filter's velocity in body axes */
} st3m_onboard_track_t;

/* The build carries the track policy (ST3M_WITH_TRACK_POLICY). */
bool st3m_onboard_track_builtin(void);

/* The carried policy's observation layout ("" without one): ST3M_OBS_TRACK_LAYOUT when it fits. */
const char *st3m_onboard_track_policy_layout(void);

/* Power-on: policy = the built-in track policy (or NULL), memory cleared. */
void st3m_onboard_track_init(st3m_onboard_track_t *t);

/* The carried policy, for bindings: obs[ST3M_OBS_TRACK_DIM] -> act[5] (NaN without one). */
void st3m_onboard_track_forward(const float *obs, float *act);

/* Once per control period at now_us, before the policy runs: the reference and the filter's state
 * as the header comment says, the memory advanced (or reset when `fresh`: the first run since the
 * mode was entered ARMED). quat_obs: the filter's attitude (w x y z, body -> NED) for the builder. */
void st3m_onboard_track_prepare(st3m_onboard_track_t *t, const st3m_onboard_t *ob, uint32_t now_us,
                                bool fresh, float quat_obs[4]);

/* Observation v2 of the prepared state (after st3m_onboard_track_prepare) with the attitude quat
 * (w x y z), the gyro (rad/s) and the command applied last tick (mapped to actions with the tilt
 * range, as st3m_obs_action_from_command) -> obs[ST3M_OBS_TRACK_DIM]. st3m_fw.c wraps it as the
 * st3m_obs_fn of the track controller. */
void st3m_onboard_track_observe(const st3m_onboard_track_t *t, const float quat[4], const float gyro[3],
                                const float last_command[5], float tilt_min_rad, float tilt_max_rad,
                                float obs[ST3M_OBS_TRACK_DIM]);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_ONBOARD_TRACK_H */
