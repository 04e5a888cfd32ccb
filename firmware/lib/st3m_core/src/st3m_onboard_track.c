#include "st3m_onboard_track.h"

#include <math.h>
#include <string.h>

#include "st3m_nav.h"
#include "st3m_obs.h"

#if defined(ST3M_WITH_TRACK_POLICY)
/* The exported track policy, in this translation unit only: its arrays and functions are static
 * and its macros (ST3M_POLICY_*) stay here, so the ST3M policy's header in st3m_fw.c never meets it. */
#ifndef ST3M_TRACK_POLICY_HEADER
#define ST3M_TRACK_POLICY_HEADER "track_policy.h"
#endif
#include ST3M_TRACK_POLICY_HEADER
#if !defined(ST3M_POLICY_OBS_DIM) || ST3M_POLICY_OBS_DIM != ST3M_OBS_TRACK_DIM
#error "ST3M_TRACK_POLICY_HEADER must be an exported policy of observation v2 (ST3M_POLICY_OBS_DIM 32)"
#endif
#endif

bool st3m_onboard_track_builtin(void)
{
#if defined(ST3M_WITH_TRACK_POLICY)
    return true;
#else
    return false;
#endif
}

const char *st3m_onboard_track_policy_layout(void)
{
#if defined(ST3M_WITH_TRACK_POLICY)
    return ST3M_POLICY_OBS_LAYOUT;
#else
    return "";
#endif
}

void st3m_onboard_track_forward(const float *obs, float *act)
{
#if defined(ST3M_WITH_TRACK_POLICY)
    st3m_policy_forward(obs, act);
#else
    int k;
    (void)obs;
    for (k = 0; k < 5; ++k) {
        act[k] = NAN;
    }
#endif
}

void st3m_onboard_track_init(st3m_onboard_track_t *t)
{
    memset(t, 0, sizeof *t);
    t->policy = st3m_onboard_track_builtin() ? st3m_onboard_track_forward : NULL;
}

void st3m_onboard_track_prepare(st3m_onboard_track_t *t, const st3m_onboard_t *ob, uint32_t now_us,
                                bool fresh, float quat_obs[4])
{
    st3m_nav_output_t o;
    float rp[3], rv[3];
    const float *q;
    float R[3][3];
    double dt;
    int i, k;
    st3m_nav_output(&ob->nav, &o);
    q = o.q;
    /* R body -> NED of q (w x y z), as st3m.sim.frames.rotmat */
    R[0][0] = 1.0f - 2.0f * (q[2] * q[2] + q[3] * q[3]);
    R[0][1] = 2.0f * (q[1] * q[2] - q[0] * q[3]);
    R[0][2] = 2.0f * (q[1] * q[3] + q[0] * q[2]);
    R[1][0] = 2.0f * (q[1] * q[2] + q[0] * q[3]);
    R[1][1] = 1.0f - 2.0f * (q[1] * q[1] + q[3] * q[3]);
    R[1][2] = 2.0f * (q[2] * q[3] - q[0] * q[1]);
    R[2][0] = 2.0f * (q[1] * q[3] - q[0] * q[2]);
    R[2][1] = 2.0f * (q[2] * q[3] + q[0] * q[1]);
    R[2][2] = 1.0f - 2.0f * (q[1] * q[1] + q[2] * q[2]);
    for (i = 0; i < 3; ++i) { /* v_body = R^T v_ned */
        t->v_body[i] = R[0][i] * o.v[0] + R[1][i] * o.v[1] + R[2][i] * o.v[2];
        t->pos[i] = o.p[i];
    }
    for (k = 0; k < 4; ++k) {
        quat_obs[k] = q[k];
    }
    st3m_onboard_reference(ob, now_us, rp, rv);
    if (fresh) { /* TrackController's start: the reference now, the vehicle's own heading */
        st3m_obs_track_reset(&t->mem, rp, atan2f(R[1][0], R[0][0]), rv);
        t->last_us = now_us - ST3M_ONBOARD_PERIOD_US; /* then one period's update, as its first tick */
    }
    dt = (double)(uint32_t)(now_us - t->last_us) / 1e6;
    dt = dt < ST3M_ONBOARD_TRACK_DT_MIN_S ? ST3M_ONBOARD_TRACK_DT_MIN_S
                                          : (dt > ST3M_ONBOARD_TRACK_DT_MAX_S ? ST3M_ONBOARD_TRACK_DT_MAX_S : dt);
    st3m_obs_track_update(&t->mem, rp, t->pos, dt);
    t->last_us = now_us;
}

void st3m_onboard_track_observe(const st3m_onboard_track_t *t, const float quat[4], const float gyro[3],
                                const float last_command[5], float tilt_min_rad, float tilt_max_rad,
                                float obs[ST3M_OBS_TRACK_DIM])
{
    float prev[5];
    st3m_obs_action_from_command(last_command, tilt_min_rad, tilt_max_rad, prev);
    st3m_obs_track_build(&t->mem, quat, t->v_body, gyro, t->pos, prev, obs);
}
