#include "st3m_level.h"

#include <math.h>

#include "st3m_outputs.h"

void st3m_level_mix(const st3m_level_gains_t *g, float base, float roll, float pitch,
                    const float rates[3], int attitude_ok, float throttle[3])
{
    float ur = 0.0f, up = 0.0f;
    float lim = g->max_correction;
    if (attitude_ok && isfinite(roll) && isfinite(pitch) && isfinite(rates[0]) &&
        isfinite(rates[1])) {
        ur = st3m_clampf(-(g->kp_roll * roll + g->kd_roll * rates[0]), -lim, lim);
        up = st3m_clampf(-(g->kp_pitch * pitch + g->kd_pitch * rates[1]), -lim, lim);
    }
    throttle[0] = st3m_clampf(base + up, 0.0f, 1.0f);
    throttle[1] = st3m_clampf(base - 0.5f * up - 0.5f * ur, 0.0f, 1.0f);
    throttle[2] = st3m_clampf(base - 0.5f * up + 0.5f * ur, 0.0f, 1.0f);
}
