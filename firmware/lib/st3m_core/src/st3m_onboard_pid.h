/* st3m_onboard_pid: the dual-loop PID (st3m_pid.h) flying on the on-board state (st3m_onboard.h).
 *
 * What the PID sees on board, at each 100 Hz control period: the navigation
 * filter's position, velocity and attitude, the IMU's body rates, and as its
 * target the uplinked reference evaluated at the vehicle's own time
 * (st3m_onboard_reference: ref_pos + ref_vel dt + ref_acc dt^2 / 2), exactly
 * as the ST3M policy's observation is built. The PID differentiates its
 * target itself (the feed-forward of DualLoopPID); it holds yaw north, so the
 * uplink's ref_yaw is not used (the ground station uplinks 0 for it). No
 * target damping: the PID's derivative terms act on the velocity already.
 * Plain C99, no globals, no heap; time is an argument.
 */
#ifndef ST3M_ONBOARD_PID_H
#define ST3M_ONBOARD_PID_H

#include <stdbool.h>
#include <stdint.h>

#include "st3m_onboard.h"
#include "st3m_pid.h"

#ifdef __cplusplus
extern "C" {
#endif

/* One control period at now_us (of ST3M_ONBOARD_PERIOD_US): writes out[0..2] throttles and
 * out[3..4] tilts (rad) and *landed (the PID's land detector idled the motors). False when the
 * on-board state is not ready (st3m_onboard_ready) or st3m_pid_step refuses (non-finite state). */
bool st3m_onboard_pid_step(st3m_pid_t *pid, const st3m_pid_config_t *cfg, const st3m_onboard_t *ob,
                           const float gyro[3], uint32_t now_us, float out[5], bool *landed);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_ONBOARD_PID_H */
