#include "st3m_obs_track.h"

#include <math.h>
#include <stddef.h>

#define ST3M_OBS_TRACK_PI 3.14159265358979323846
#define ST3M_OBS_TRACK_V_CLIP 30.0  /* m/s, as st3m_obs.h */
#define ST3M_OBS_TRACK_W_CLIP 10.0  /* rad/s */
#define ST3M_OBS_TRACK_DP_CLIP 10.0 /* m */

static double st3m_obs_track_clip_(double x, double lo, double hi);
static double st3m_obs_track_wrap_(double x);
static double st3m_obs_track_sc_(double x, double c);

/* min(max(x, lo), hi) as Python's min/max: NaN in x stays NaN */
static double st3m_obs_track_clip_(double x, double lo, double hi)
{
    double y = x < lo ? lo : x;
    return y > hi ? hi : y;
}

/* (x + pi) % (2 pi) - pi with Python's float modulo (the result takes the divisor's sign) */
static double st3m_obs_track_wrap_(double x)
{
    const double tau = 2.0 * ST3M_OBS_TRACK_PI;
    double r = fmod(x + ST3M_OBS_TRACK_PI, tau);
    if (r < 0.0) {
        r += tau;
    } else if (r == 0.0) {
        r = 0.0; /* +0, as Python gives */
    }
    return r - ST3M_OBS_TRACK_PI;
}

static double st3m_obs_track_sc_(double x, double c) { return c * tanh(x / c); }

const char *st3m_obs_track_layout(void) { return ST3M_OBS_TRACK_LAYOUT; }

unsigned st3m_obs_track_mem_sizeof(void) { return (unsigned)sizeof(st3m_obs_track_mem_t); }

void st3m_obs_track_reset(st3m_obs_track_mem_t *m, const float ref[3], float psi, const float v_ref[3])
{
    int k;
    for (k = 0; k < 3; ++k) {
        m->ref[k] = (double)ref[k];
        m->v[k] = v_ref != NULL ? (double)v_ref[k] : 0.0;
        m->a[k] = 0.0;
        m->integral[k] = 0.0;
    }
    m->psi = (double)psi;
}

void st3m_obs_track_update(st3m_obs_track_mem_t *m, const float ref[3], const float pos[3], double dt)
{
    const double av = dt / (ST3M_OBS_TRACK_TAU_V + dt);
    const double aa = dt / (ST3M_OBS_TRACK_TAU_A + dt);
    const double ap = dt / ST3M_OBS_TRACK_TAU_PSI < 1.0 ? dt / ST3M_OBS_TRACK_TAU_PSI : 1.0;
    double s, w;
    int j;
    for (j = 0; j < 3; ++j) {
        const double r = (double)ref[j];
        const double raw = st3m_obs_track_clip_((r - m->ref[j]) / dt, -ST3M_OBS_TRACK_VREF_CLIP,
                                                ST3M_OBS_TRACK_VREF_CLIP);
        const double v_new = m->v[j] + av * (raw - m->v[j]);
        const double acc = st3m_obs_track_clip_((v_new - m->v[j]) / dt, -ST3M_OBS_TRACK_AREF_CLIP,
                                                ST3M_OBS_TRACK_AREF_CLIP);
        const double e = st3m_obs_track_clip_(r - (double)pos[j], -ST3M_OBS_TRACK_I_ERR_CLIP,
                                              ST3M_OBS_TRACK_I_ERR_CLIP);
        m->a[j] += aa * (acc - m->a[j]);
        m->v[j] = v_new;
        m->ref[j] = r;
        m->integral[j] = st3m_obs_track_clip_(m->integral[j] + dt * e, -ST3M_OBS_TRACK_I_MAX,
                                              ST3M_OBS_TRACK_I_MAX);
    }
    s = sqrt(m->v[0] * m->v[0] + m->v[1] * m->v[1]);
    w = st3m_obs_track_clip_((s - ST3M_OBS_TRACK_PSI_SPEED_LO) /
                                 (ST3M_OBS_TRACK_PSI_SPEED_HI - ST3M_OBS_TRACK_PSI_SPEED_LO),
                             0.0, 1.0);
    if (w > 0.0) {
        const double d = st3m_obs_track_wrap_(atan2(m->v[1], m->v[0]) - m->psi);
        m->psi = st3m_obs_track_wrap_(m->psi + w * ap * d);
    }
}

void st3m_obs_track_build(const st3m_obs_track_mem_t *m, const float quat[4], const float v_body[3],
                          const float omega_body[3], const float pos[3], const float prev_action[5],
                          float obs[ST3M_OBS_TRACK_DIM])
{
    /* R body -> NED, the same expressions as st3m.sim.frames.rotmat9 */
    const double w = (double)quat[0], x = (double)quat[1], y = (double)quat[2], z = (double)quat[3];
    const double R[3][3] = {
        {1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)},
        {2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)},
        {2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)},
    };
    const double c = cos(m->psi), s = sin(m->psi);
    const double vb[3] = {(double)v_body[0], (double)v_body[1], (double)v_body[2]};
    double vn[3];
    double e[5][3];
    int j, k;
    for (j = 0; j < 3; ++j) {
        vn[j] = R[j][0] * vb[0] + R[j][1] * vb[1] + R[j][2] * vb[2];
    }
    obs[0] = (float)(c * R[0][0] + s * R[1][0]);
    obs[1] = (float)(-s * R[0][0] + c * R[1][0]);
    obs[2] = (float)R[2][0];
    obs[3] = (float)(c * R[0][2] + s * R[1][2]);
    obs[4] = (float)(-s * R[0][2] + c * R[1][2]);
    obs[5] = (float)R[2][2];
    for (j = 0; j < 3; ++j) {
        obs[6 + j] = (float)(0.25 * st3m_obs_track_sc_(vb[j], ST3M_OBS_TRACK_V_CLIP));
        obs[9 + j] = (float)st3m_obs_track_sc_((double)omega_body[j], ST3M_OBS_TRACK_W_CLIP);
        e[0][j] = m->ref[j] - (double)pos[j];
        e[1][j] = m->v[j];
        e[2][j] = m->v[j] - vn[j];
        e[3][j] = m->a[j];
        e[4][j] = m->integral[j];
    }
    for (k = 0; k < 5; ++k) { /* into the yaw frame */
        const double ex = c * e[k][0] + s * e[k][1];
        const double ey = -s * e[k][0] + c * e[k][1];
        e[k][0] = ex;
        e[k][1] = ey;
    }
    for (j = 0; j < 3; ++j) {
        obs[12 + j] = (float)(0.25 * st3m_obs_track_sc_(e[0][j], ST3M_OBS_TRACK_DP_CLIP));
        obs[15 + j] = (float)(0.1 * st3m_obs_track_sc_(e[1][j], ST3M_OBS_TRACK_V_CLIP));
        obs[18 + j] = (float)(0.25 * st3m_obs_track_sc_(e[2][j], ST3M_OBS_TRACK_DP_CLIP));
        obs[21 + j] = (float)(0.25 * st3m_obs_track_sc_(e[3][j], ST3M_OBS_TRACK_DP_CLIP));
        obs[24 + j] = (float)(0.5 * e[4][j]);
    }
    for (k = 0; k < 5; ++k) {
        obs[27 + k] = prev_action[k];
    }
}
