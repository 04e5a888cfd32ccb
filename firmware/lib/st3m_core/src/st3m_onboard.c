#include "st3m_onboard.h"

#include <math.h>
#include <string.h>

static bool st3m_onboard_finite_(const float *x, int n, float bound);
static float st3m_onboard_clip_(float x, float lim);

static bool st3m_onboard_finite_(const float *x, int n, float bound)
{
    int k;
    for (k = 0; k < n; ++k) {
        if (!(isfinite(x[k]) && fabsf(x[k]) <= bound)) {
            return false;
        }
    }
    return true;
}

static float st3m_onboard_clip_(float x, float lim) { return x > lim ? lim : (x < -lim ? -lim : x); }

void st3m_onboard_init(st3m_onboard_t *ob)
{
    st3m_nav_config_t nc;
    memset(ob, 0, sizeof *ob);
    st3m_nav_default_config(&nc);
    st3m_nav_init(&ob->nav, &nc);
}

void st3m_onboard_imu(st3m_onboard_t *ob, const float accel[3], const float gyro[3], uint32_t now_us)
{
    if (ob->have_imu) {
        const float dt = (float)(uint32_t)(now_us - ob->imu_us) * 1e-6f;
        if (!st3m_nav_predict(&ob->nav, accel, gyro, dt)) {
            return;
        }
    }
    ob->imu_us = now_us;
    ob->have_imu = true;
}

bool st3m_onboard_rest(st3m_onboard_t *ob, float rest_pd_m, uint32_t now_us)
{
    if (!ob->have_imu || !ob->nav.pos_valid || !ob->nav.baro_valid || !isfinite(rest_pd_m)) {
        return false;
    }
    if (ob->have_rest && (uint32_t)(now_us - ob->rest_us) < ST3M_ONBOARD_REST_PERIOD_US) {
        return false;
    }
    ob->rest_us = now_us;
    ob->have_rest = true;
    ob->n_rest++;
    (void)st3m_nav_fuse_height(&ob->nav, rest_pd_m, ST3M_ONBOARD_REST_SIGMA_M, ob->imu_us, ob->imu_us);
    return true;
}

bool st3m_onboard_uplink_valid(const st3m_nav_uplink_t *u)
{
    return st3m_onboard_finite_(u->pos, 3, ST3M_ONBOARD_POS_MAX_M) &&
           st3m_onboard_finite_(u->ref_pos, 3, ST3M_ONBOARD_POS_MAX_M) &&
           st3m_onboard_finite_(u->vel, 3, ST3M_ONBOARD_VEL_MAX_M_S) &&
           st3m_onboard_finite_(u->ref_vel, 3, ST3M_ONBOARD_VEL_MAX_M_S) &&
           st3m_onboard_finite_(u->ref_acc, 3, 10.0f * ST3M_ONBOARD_VEL_MAX_M_S) &&
           st3m_onboard_finite_(&u->ref_yaw, 1, 4.0f * 3.14159265f) && isfinite(u->pos_sigma) &&
           u->pos_sigma > 0.0f && u->pos_sigma <= ST3M_ONBOARD_SIGMA_MAX && isfinite(u->vel_sigma) &&
           u->vel_sigma > 0.0f && u->vel_sigma <= ST3M_ONBOARD_SIGMA_MAX;
}

bool st3m_onboard_uplink(st3m_onboard_t *ob, const st3m_nav_uplink_t *u)
{
    if (!st3m_onboard_uplink_valid(u)) {
        ob->uplinks_rejected++;
        return false;
    }
    /* one position and one velocity sample per distinct t_meas_us, while the filter's queue has
     * room for both: it holds ST3M_NAV_MEAS_QUEUE samples until its delayed horizon reaches them,
     * so a 100 Hz source is decimated to what that queue carries (SPEC.md section 10) */
    if (ob->have_imu && !(ob->have_meas && u->t_meas_us == ob->last_meas_us) &&
        ob->nav.queue_count <= ST3M_NAV_MEAS_QUEUE - 2) {
        const float sp[3] = {u->pos_sigma, u->pos_sigma, u->pos_sigma};
        const float sv[3] = {u->vel_sigma, u->vel_sigma, u->vel_sigma};
        (void)st3m_nav_fuse_pos(&ob->nav, u->pos, sp, u->t_meas_us, ob->imu_us);
        (void)st3m_nav_fuse_vel(&ob->nav, u->vel, sv, u->t_meas_us, ob->imu_us);
        ob->last_meas_us = u->t_meas_us;
        ob->have_meas = true;
    }
    ob->up_new = !(ob->have_up && u->t_meas_us == ob->up.t_meas_us);
    ob->up = *u;
    ob->have_up = true;
    ob->uplinks_ok++;
    return true;
}

bool st3m_onboard_ready(const st3m_onboard_t *ob) { return ob->have_up && ob->nav.pos_valid; }

void st3m_onboard_reference(const st3m_onboard_t *ob, uint32_t now_us, float pos[3], float vel[3])
{
    const int32_t d = (int32_t)(uint32_t)(now_us - ob->up.t_ref_us);
    const int32_t dmax = (int32_t)ST3M_ONBOARD_REF_DT_MAX_US;
    const float dt = (float)(d < 0 ? 0 : (d > dmax ? dmax : d)) * 1e-6f;
    int k;
    for (k = 0; k < 3; ++k) {
        pos[k] = ob->up.ref_pos[k] + ob->up.ref_vel[k] * dt + 0.5f * ob->up.ref_acc[k] * dt * dt;
        vel[k] = ob->up.ref_vel[k] + ob->up.ref_acc[k] * dt;
    }
}

void st3m_onboard_observe(const st3m_onboard_t *ob, uint32_t now_us, const st3m_onboard_damping_t *damping,
                          float quat_obs[4], float v_body[3], float delta_p[3])
{
    st3m_nav_output_t o;
    float rp[3], rv[3], dp[3];
    float R[3][3];
    const float *q;
    float c, s, hc, hs;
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
        v_body[i] = R[0][i] * o.v[0] + R[1][i] * o.v[1] + R[2][i] * o.v[2];
    }
    st3m_onboard_reference(ob, now_us, rp, rv);
    for (k = 0; k < 3; ++k) {
        float tgt = rp[k];
        if (damping != NULL) {
            const float g = k < 2 ? damping->gain_h_s : damping->gain_v_s;
            tgt += st3m_onboard_clip_(g * (rv[k] - o.v[k]), damping->shift_max_m);
        }
        dp[k] = tgt - o.p[k];
    }
    /* the heading frame: Rz(psi)^T applied to delta_p and to the attitude */
    c = cosf(ob->up.ref_yaw);
    s = sinf(ob->up.ref_yaw);
    delta_p[0] = c * dp[0] + s * dp[1];
    delta_p[1] = -s * dp[0] + c * dp[1];
    delta_p[2] = dp[2];
    hc = cosf(0.5f * ob->up.ref_yaw);
    hs = -sinf(0.5f * ob->up.ref_yaw); /* qz(-psi) = (cos(psi/2), 0, 0, -sin(psi/2)) */
    quat_obs[0] = hc * q[0] - hs * q[3];
    quat_obs[1] = hc * q[1] - hs * q[2];
    quat_obs[2] = hc * q[2] + hs * q[1];
    quat_obs[3] = hc * q[3] + hs * q[0];
}

bool st3m_onboard_policy_due(const st3m_onboard_t *ob, uint32_t now_us)
{
    return !ob->policy_ran || (uint32_t)(now_us - ob->policy_us) >= ST3M_ONBOARD_PERIOD_US;
}

void st3m_onboard_mark_ran(st3m_onboard_t *ob, uint32_t now_us, const float out[5])
{
    int k;
    /* keep the 100 Hz phase while on time; resynchronise after a stall */
    if (ob->policy_ran && (uint32_t)(now_us - ob->policy_us) < 2u * ST3M_ONBOARD_PERIOD_US) {
        ob->policy_us += ST3M_ONBOARD_PERIOD_US;
    } else {
        ob->policy_us = now_us;
    }
    ob->policy_ran = true;
    for (k = 0; k < 5; ++k) {
        ob->held[k] = out[k];
    }
}

uint32_t st3m_onboard_sizeof(void) { return (uint32_t)sizeof(st3m_onboard_t); }
