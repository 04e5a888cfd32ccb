/* st3m_obs: the policy observation built on board, the C mirror of
 * python/st3m/envs/observation.py (build_observation, OBS_LAYOUT "st3m-obs-v1").
 *
 *   O = [R[:,0], R[:,2], 0.25 sc30(v_body), sc10(omega_body), 0.25 sc10(dP), a_prev]
 *   sc_c(x) = c tanh(x / c),  R = rotation body -> NED of the quaternion (w x y z)
 *
 * 20 floats, computed in double and rounded once to float, as the Python does
 * (tests/test_firmware_obs.py holds the two equal to float32 rounding on
 * random inputs through the host build, so they cannot drift).
 *
 * On board there is no position source: st3m_obs_fw_fn, the builder the
 * firmware's policy fallback uses, takes v_body and dP from a caller-owned
 * st3m_obs_onboard_t (zero by default: "still, at the target", i.e. hold
 * where the link was lost; the policy then levels and holds altitude rate
 * from attitude and gyro alone and drifts with any wind) and a_prev from
 * the command applied on the previous tick, mapped back to [-1, 1] with the
 * vehicle's action map (throttle = (a + 1) / 2, tilt over the servo travel).
 * Plain C99, no globals, no heap.
 */
#ifndef ST3M_OBS_H
#define ST3M_OBS_H

#include <stddef.h>

#include "st3m_fw.h"

#ifdef __cplusplus
extern "C" {
#endif

#define ST3M_OBS_DIM 20
#define ST3M_OBS_LAYOUT                                                                            \
    "st3m-obs-v1:R[:,0](3),R[:,2](3),0.25*sc30(v_body)(3),sc10(omega_body)(3),"                 \
    "0.25*sc10(p_target-p)(3),prev_action(5)"
#define ST3M_OBS_V_CLIP 30.0   /* m/s */
#define ST3M_OBS_W_CLIP 10.0   /* rad/s */
#define ST3M_OBS_DP_CLIP 10.0  /* m */

/* What the board knows besides attitude and rates (caller-owned, zero = none). */
typedef struct {
    float v_body[3];       /* m/s, FRD body velocity estimate */
    float delta_p_ned[3];  /* m, P_target - P in NED */
} st3m_obs_onboard_t;

void st3m_obs_onboard_init(st3m_obs_onboard_t *ob);

/* ST3M_OBS_LAYOUT, for bindings and a check against the policy's ST3M_POLICY_OBS_LAYOUT. */
const char *st3m_obs_layout(void);

/* build_observation for one sample: quat (w x y z, unit, body -> NED), v_body m/s,
 * omega_body rad/s, delta_p_ned m, prev_action in [-1, 1] -> obs[ST3M_OBS_DIM]. */
void st3m_obs_build(const float quat[4], const float v_body[3], const float omega_body[3],
                    const float delta_p_ned[3], const float prev_action[5], float obs[ST3M_OBS_DIM]);

/* ActionMap.to_action: command (throttle 0..1 x3, tilt rad x2) -> action, clipped to [-1, 1]. */
void st3m_obs_action_from_command(const float command[5], float tilt_min_rad, float tilt_max_rad,
                                  float action[5]);

/* The st3m_obs_fn for st3m_fw_set_policy(); ctx is a const st3m_obs_onboard_t * or NULL (zeros).
 * Returns ST3M_OBS_DIM, or 0 when cap is too small. */
size_t st3m_obs_fw_fn(const st3m_fw_obs_input_t *in, float *obs, size_t cap, void *ctx);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_OBS_H */
