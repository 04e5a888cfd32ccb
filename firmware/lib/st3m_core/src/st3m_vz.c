#include "st3m_vz.h"

#include <math.h>

#include "st3m_ahrs.h"
#include "st3m_outputs.h"

void st3m_vz_init(st3m_vz_t *e, const st3m_vz_config_t *cfg)
{
    e->cfg = *cfg;
    e->v_m_s = 0.0f;
    e->a_m_s2 = 0.0f;
    e->offset_m_s2 = 0.0f;
    e->rest_s = 0.0f;
    e->rest_n = 0u;
    e->have_offset = false;
    e->valid = false;
}

void st3m_vz_invalidate(st3m_vz_t *e)
{
    e->valid = false;
    e->v_m_s = 0.0f;
    e->rest_s = 0.0f;
    e->rest_n = 0u;
}

void st3m_vz_update(st3m_vz_t *e, const float q[4], const float accel[3], float dt, bool at_rest)
{
    float w = q[0], x = q[1], y = q[2], z = q[3];
    /* third row of R(q): the NED down component of a body vector */
    float az = 2.0f * (x * z - w * y) * accel[0] + 2.0f * (y * z + w * x) * accel[1] +
               (1.0f - 2.0f * (x * x + y * y)) * accel[2] + ST3M_GRAVITY;
    if (!isfinite(az) || !isfinite(dt) || dt < 0.0f) {
        st3m_vz_invalidate(e);
        return;
    }
    if (dt > e->cfg.gap_max_s) {
        st3m_vz_invalidate(e); /* the acceleration in the gap is unknown */
        dt = 0.0f;
    }
    if (at_rest) {
        /* the mean of this rest's samples, then (after cal_tau_s) a low-pass of time
         * constant cal_tau_s: a single noisy first sample must not set the offset */
        float alpha = e->cfg.cal_tau_s > 0.0f ? dt / (e->cfg.cal_tau_s + dt) : 1.0f;
        e->rest_n = e->rest_n < 1000000u ? e->rest_n + 1u : e->rest_n;
        if (alpha < 1.0f / (float)e->rest_n) {
            alpha = 1.0f / (float)e->rest_n;
        }
        e->offset_m_s2 += alpha * (az - e->offset_m_s2);
        e->have_offset = true;
        e->v_m_s = 0.0f;
        e->a_m_s2 = 0.0f;
        e->rest_s += dt;
        if (e->rest_s >= e->cfg.cal_min_s) {
            e->valid = true;
        }
        return;
    }
    e->rest_s = 0.0f;
    e->rest_n = 0u;
    e->a_m_s2 = az - e->offset_m_s2;
    if (!e->valid) {
        return;
    }
    e->v_m_s += e->a_m_s2 * dt;
    if (e->cfg.leak_tau_s > 0.0f) {
        e->v_m_s -= e->v_m_s * (dt / (e->cfg.leak_tau_s + dt));
    }
    e->v_m_s = st3m_clampf(e->v_m_s, -e->cfg.v_max_m_s, e->cfg.v_max_m_s);
}

void st3m_vzc_init(st3m_vzc_t *c, float kp, float ki, float hover, float u_min, float u_max)
{
    c->kp = kp;
    c->ki = ki;
    c->hover = hover;
    c->u_min = u_min;
    c->u_max = u_max;
    c->integ = 0.0f;
}

void st3m_vzc_reset(st3m_vzc_t *c) { c->integ = 0.0f; }

float st3m_vzc_step(st3m_vzc_t *c, float v_set, float v, float dt)
{
    float e = v - v_set;
    float u = c->hover + c->kp * e + c->integ;
    bool high = u >= c->u_max, low = u <= c->u_min;
    if (!isfinite(e) || !isfinite(dt) || dt < 0.0f) {
        return st3m_clampf(c->hover + c->integ, c->u_min, c->u_max);
    }
    /* conditional integration: no wind-up against a limit */
    if (!((high && e > 0.0f) || (low && e < 0.0f))) {
        c->integ += c->ki * e * dt;
        c->integ = st3m_clampf(c->integ, c->u_min - c->hover, c->u_max - c->hover);
    }
    return st3m_clampf(c->hover + c->kp * e + c->integ, c->u_min, c->u_max);
}
