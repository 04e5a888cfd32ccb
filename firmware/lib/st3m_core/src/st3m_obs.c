#include "st3m_obs.h"

#include <math.h>

static double st3m_obs_softclip_(double x, double c);

static double st3m_obs_softclip_(double x, double c) { return c * tanh(x / c); }

const char *st3m_obs_layout(void) { return ST3M_OBS_LAYOUT; }

void st3m_obs_onboard_init(st3m_obs_onboard_t *ob)
{
    int k;
    for (k = 0; k < 3; ++k) {
        ob->v_body[k] = 0.0f;
        ob->delta_p_ned[k] = 0.0f;
    }
}

void st3m_obs_build(const float quat[4], const float v_body[3], const float omega_body[3],
                    const float delta_p_ned[3], const float prev_action[5], float obs[ST3M_OBS_DIM])
{
    /* the same expressions, in the same order, as st3m.sim.frames.rotmat */
    const double w = (double)quat[0], x = (double)quat[1], y = (double)quat[2], z = (double)quat[3];
    int k;
    obs[0] = (float)(1.0 - 2.0 * (y * y + z * z)); /* R[0][0] */
    obs[1] = (float)(2.0 * (x * y + w * z));       /* R[1][0] */
    obs[2] = (float)(2.0 * (x * z - w * y));       /* R[2][0] */
    obs[3] = (float)(2.0 * (x * z + w * y));       /* R[0][2] */
    obs[4] = (float)(2.0 * (y * z - w * x));       /* R[1][2] */
    obs[5] = (float)(1.0 - 2.0 * (x * x + y * y)); /* R[2][2] */
    for (k = 0; k < 3; ++k) {
        obs[6 + k] = (float)(0.25 * st3m_obs_softclip_((double)v_body[k], ST3M_OBS_V_CLIP));
        obs[9 + k] = (float)st3m_obs_softclip_((double)omega_body[k], ST3M_OBS_W_CLIP);
        obs[12 + k] = (float)(0.25 * st3m_obs_softclip_((double)delta_p_ned[k], ST3M_OBS_DP_CLIP));
    }
    for (k = 0; k < 5; ++k) {
        obs[15 + k] = prev_action[k];
    }
}

void st3m_obs_action_from_command(const float command[5], float tilt_min_rad, float tilt_max_rad,
                                  float action[5])
{
    const double half = 0.5 * ((double)tilt_max_rad - (double)tilt_min_rad);
    const double mid = 0.5 * ((double)tilt_max_rad + (double)tilt_min_rad);
    int k;
    for (k = 0; k < 5; ++k) {
        const double off = k < 3 ? 0.5 : mid;
        const double scale = k < 3 ? 0.5 : half;
        double a = ((double)command[k] - off) / scale;
        a = a < -1.0 ? -1.0 : (a > 1.0 ? 1.0 : a); /* NaN stays NaN */
        action[k] = (float)a;
    }
}

size_t st3m_obs_fw_fn(const st3m_fw_obs_input_t *in, float *obs, size_t cap, void *ctx)
{
    static const st3m_obs_onboard_t none = {{0.0f, 0.0f, 0.0f}, {0.0f, 0.0f, 0.0f}};
    const st3m_obs_onboard_t *ob = ctx != NULL ? (const st3m_obs_onboard_t *)ctx : &none;
    float prev[5];
    if (cap < (size_t)ST3M_OBS_DIM) {
        return 0u;
    }
    st3m_obs_action_from_command(in->last_command, in->tilt_min_rad, in->tilt_max_rad, prev);
    st3m_obs_build(in->quat, ob->v_body, in->gyro, ob->delta_p_ned, prev, obs);
    return (size_t)ST3M_OBS_DIM;
}
