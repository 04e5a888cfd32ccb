#include "st3m_onboard_pid.h"

bool st3m_onboard_pid_step(st3m_pid_t *pid, const st3m_pid_config_t *cfg, const st3m_onboard_t *ob,
                           const float gyro[3], uint32_t now_us, float out[5], bool *landed)
{
    st3m_nav_output_t o;
    st3m_pid_state_t s;
    float target[3], ref_vel[3];
    int k;
    if (!st3m_onboard_ready(ob)) {
        return false;
    }
    st3m_nav_output(&ob->nav, &o);
    for (k = 0; k < 3; ++k) {
        s.pos[k] = o.p[k];
        s.vel[k] = o.v[k];
        s.omega[k] = gyro[k];
    }
    for (k = 0; k < 4; ++k) {
        s.q[k] = o.q[k];
    }
    st3m_onboard_reference(ob, now_us, target, ref_vel);
    return st3m_pid_step(pid, cfg, &s, target, (float)ST3M_ONBOARD_PERIOD_US * 1e-6f, out, landed);
}
