#include "st3m_nav.h"

#include "st3m_ahrs.h"

#include <math.h>
#include <string.h>

#define N_ ST3M_NAV_N
#define IP_ 0  /* error-state offsets */
#define IV_ 3
#define IT_ 6
#define IBA_ 9
#define IBG_ 12
#define IBB_ 15
#define IGP_ 16 /* GPS position bias (Gauss-Markov), 3 */

static void st3m_nav_qmul_(const float a[4], const float b[4], float out[4]);
static void st3m_nav_qexp_(const float th[3], float q[4]);
static void st3m_nav_qlog_(const float q[4], float th[3]);
static void st3m_nav_qrot_(const float q[4], float R[9]);
static void st3m_nav_mat3v_(const float R[9], const float x[3], float y[3]);
static float st3m_nav_clampf_(float x, float lo, float hi);
static void st3m_nav_reset_(st3m_nav_t *nav);
static void st3m_nav_cov_fix_(st3m_nav_t *nav);
static bool st3m_nav_finite_(const st3m_nav_t *nav);
static void st3m_nav_nominal_(float p[3], float v[3], float q[4], const float ba[3],
                              const float bg[3], const st3m_nav_slot_t *s);
static void st3m_nav_delayed_step_(st3m_nav_t *nav, const st3m_nav_slot_t *s);
static void st3m_nav_fuse_due_(st3m_nav_t *nav);
static void st3m_nav_update_(st3m_nav_t *nav, const st3m_nav_meas_t *m);
static bool st3m_nav_gm_source_(st3m_nav_t *nav, const st3m_nav_meas_t *m);
static void st3m_nav_inject_(st3m_nav_t *nav, const float dx[ST3M_NAV_N]);
static bool st3m_nav_update1_(st3m_nav_t *nav, const float h[ST3M_NAV_N], float y, float r, float *nis);
static void st3m_nav_update_height_(st3m_nav_t *nav, const st3m_nav_meas_t *m);
static bool st3m_nav_queue_(st3m_nav_t *nav, uint8_t kind, const float z[3], const float sigma[3],
                            float tau_s, uint32_t t_meas_us, uint32_t now_us);

static void st3m_nav_qmul_(const float a[4], const float b[4], float out[4])
{
    float r[4];
    r[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
    r[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
    r[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
    r[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
    memcpy(out, r, sizeof r);
}

/* rotation vector -> unit quaternion */
static void st3m_nav_qexp_(const float th[3], float q[4])
{
    float a = sqrtf(th[0] * th[0] + th[1] * th[1] + th[2] * th[2]);
    float k;
    if (a < 1e-6f) {
        q[0] = 1.0f;
        k = 0.5f;
    } else {
        q[0] = cosf(0.5f * a);
        k = sinf(0.5f * a) / a;
    }
    q[1] = k * th[0];
    q[2] = k * th[1];
    q[3] = k * th[2];
    st3m_quat_normalise(q);
}

/* unit quaternion (w >= 0) -> rotation vector */
static void st3m_nav_qlog_(const float q[4], float th[3])
{
    float s = sqrtf(q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    float k = s < 1e-6f ? 2.0f / (q[0] > 1e-6f ? q[0] : 1.0f) : 2.0f * atan2f(s, q[0]) / s;
    th[0] = k * q[1];
    th[1] = k * q[2];
    th[2] = k * q[3];
}

/* R (row-major) with v_ned = R v_body */
static void st3m_nav_qrot_(const float q[4], float R[9])
{
    float w = q[0], x = q[1], y = q[2], z = q[3];
    R[0] = 1.0f - 2.0f * (y * y + z * z);
    R[1] = 2.0f * (x * y - w * z);
    R[2] = 2.0f * (x * z + w * y);
    R[3] = 2.0f * (x * y + w * z);
    R[4] = 1.0f - 2.0f * (x * x + z * z);
    R[5] = 2.0f * (y * z - w * x);
    R[6] = 2.0f * (x * z - w * y);
    R[7] = 2.0f * (y * z + w * x);
    R[8] = 1.0f - 2.0f * (x * x + y * y);
}

static void st3m_nav_mat3v_(const float R[9], const float x[3], float y[3])
{
    int i;
    for (i = 0; i < 3; ++i) {
        y[i] = R[3 * i] * x[0] + R[3 * i + 1] * x[1] + R[3 * i + 2] * x[2];
    }
}

static float st3m_nav_clampf_(float x, float lo, float hi)
{
    return x > hi ? hi : (x < lo ? lo : x);
}

void st3m_nav_default_config(st3m_nav_config_t *cfg)
{
    cfg->acc_noise = 0.004f * ST3M_GRAVITY * 0.1f * 10.0f; /* MPU-6050: 400 ug/sqrt(Hz) */
    cfg->gyro_noise = 0.005f * 0.0174532925f * 10.0f;     /* 0.005 dps/sqrt(Hz), x10 margin */
    cfg->acc_bias_rw = 0.002f;
    cfg->gyro_bias_rw = 0.0001f;
    cfg->sigma_vel0 = 0.5f;
    cfg->sigma_tilt0 = 0.1f;
    cfg->sigma_yaw0 = 0.05f;
    cfg->sigma_acc_bias0 = 0.3f;
    cfg->sigma_gyro_bias0 = 0.05f;
    cfg->acc_bias_max = 1.0f;
    cfg->gyro_bias_max = ST3M_AHRS_BIAS_MAX_RAD_S;
    cfg->yaw0_rad = 0.0f;
    cfg->gate_nis = ST3M_NAV_GATE_NIS;
    cfg->baro_bias_rw = 0.01f; /* st3m.sim.altsensors' BMP388 drift */
    cfg->rng_offset_m = 0.05f; /* st3m.sim.altsensors' VL53L1X mount */
    cfg->pos_v_scale_baro = 10.0f;
}

/* filter state back to its start (clock and counters kept) */
static void st3m_nav_reset_(st3m_nav_t *nav)
{
    const st3m_nav_config_t *c = &nav->cfg;
    int i;
    memset(nav->p, 0, sizeof nav->p);
    memset(nav->v, 0, sizeof nav->v);
    memset(nav->a_del, 0, sizeof nav->a_del);
    memset(nav->ba, 0, sizeof nav->ba);
    memset(nav->bg, 0, sizeof nav->bg);
    nav->bb = 0.0f;
    memset(nav->bp, 0, sizeof nav->bp);
    nav->gm_tau_s = 0.0f;
    memset(nav->gm_var, 0, sizeof nav->gm_var);
    nav->q[0] = 1.0f;
    nav->q[1] = nav->q[2] = nav->q[3] = 0.0f;
    memset(nav->P, 0, sizeof nav->P);
    for (i = 0; i < 3; ++i) {
        nav->P[(IP_ + i) * N_ + IP_ + i] = 1e4f; /* unknown until the first sample */
        nav->P[(IV_ + i) * N_ + IV_ + i] = c->sigma_vel0 * c->sigma_vel0;
        nav->P[(IT_ + i) * N_ + IT_ + i] =
            i < 2 ? c->sigma_tilt0 * c->sigma_tilt0 : c->sigma_yaw0 * c->sigma_yaw0;
        nav->P[(IBA_ + i) * N_ + IBA_ + i] = c->sigma_acc_bias0 * c->sigma_acc_bias0;
        nav->P[(IBG_ + i) * N_ + IBG_ + i] = c->sigma_gyro_bias0 * c->sigma_gyro_bias0;
    }
    nav->P[IBB_ * N_ + IBB_] = 1e4f; /* unknown until the first baro sample */
    for (i = 0; i < 3; ++i) {
        nav->P[(IGP_ + i) * N_ + IGP_ + i] = ST3M_NAV_VAR_MIN; /* off until a correlated source */
    }
    nav->aligned = false;
    nav->pos_valid = false;
    nav->baro_valid = false;
    nav->rej_run_baro = 0;
    nav->rej_run_rng = 0;
    memset(&nav->acc, 0, sizeof nav->acc);
    nav->acc_q[0] = 1.0f;
    nav->acc_q[1] = nav->acc_q[2] = nav->acc_q[3] = 0.0f;
    nav->acc_us = 0;
    nav->ring_head = 0;
    nav->ring_count = 0;
    nav->queue_count = 0;
    nav->t_del_us = nav->t_us;
}

void st3m_nav_init(st3m_nav_t *nav, const st3m_nav_config_t *cfg)
{
    memset(nav, 0, sizeof *nav);
    nav->cfg = *cfg;
    if (!(nav->cfg.gate_nis > 0.0f)) {
        nav->cfg.gate_nis = ST3M_NAV_GATE_NIS;
    }
    st3m_nav_reset_(nav);
}

/* symmetrise P and clamp its diagonal to [VAR_MIN, block maximum] */
static void st3m_nav_cov_fix_(st3m_nav_t *nav)
{
    float vmax[7];
    int i, j;
    vmax[0] = 1e6f;
    vmax[1] = 1e4f;
    vmax[2] = 1.0f;
    vmax[3] = nav->cfg.sigma_acc_bias0 * nav->cfg.sigma_acc_bias0;
    vmax[4] = nav->cfg.sigma_gyro_bias0 * nav->cfg.sigma_gyro_bias0;
    vmax[5] = 1e4f; /* bb (index 15) */
    vmax[6] = 1e4f; /* the GPS bias (16..18) */
    for (i = 0; i < N_; ++i) {
        for (j = i + 1; j < N_; ++j) {
            float m = 0.5f * (nav->P[i * N_ + j] + nav->P[j * N_ + i]);
            nav->P[i * N_ + j] = m;
            nav->P[j * N_ + i] = m;
        }
        nav->P[i * N_ + i] =
            st3m_nav_clampf_(nav->P[i * N_ + i], ST3M_NAV_VAR_MIN, vmax[i < IGP_ ? i / 3 : 6]);
    }
    for (i = 0; i < 3; ++i) {
        nav->ba[i] = st3m_nav_clampf_(nav->ba[i], -nav->cfg.acc_bias_max, nav->cfg.acc_bias_max);
        nav->bg[i] = st3m_nav_clampf_(nav->bg[i], -nav->cfg.gyro_bias_max, nav->cfg.gyro_bias_max);
    }
}

static bool st3m_nav_finite_(const st3m_nav_t *nav)
{
    int i;
    for (i = 0; i < 3; ++i) {
        if (!isfinite(nav->p[i]) || !isfinite(nav->v[i]) || !isfinite(nav->ba[i]) ||
            !isfinite(nav->bg[i])) {
            return false;
        }
    }
    if (!isfinite(nav->bb) || !isfinite(nav->bp[0]) || !isfinite(nav->bp[1]) || !isfinite(nav->bp[2])) {
        return false;
    }
    for (i = 0; i < 4; ++i) {
        if (!isfinite(nav->q[i])) {
            return false;
        }
    }
    for (i = 0; i < N_ * N_; ++i) {
        if (!isfinite(nav->P[i])) {
            return false;
        }
    }
    return true;
}

/* nominal-state kinematics over one slot (biases removed) */
static void st3m_nav_nominal_(float p[3], float v[3], float q[4], const float ba[3],
                              const float bg[3], const st3m_nav_slot_t *s)
{
    float R[9], dvc[3], dac[3], dvn[3], dq[4];
    int i;
    for (i = 0; i < 3; ++i) {
        dvc[i] = s->dvel[i] - ba[i] * s->dt;
        dac[i] = s->dang[i] - bg[i] * s->dt;
    }
    st3m_nav_qrot_(q, R);
    st3m_nav_mat3v_(R, dvc, dvn);
    dvn[2] += ST3M_GRAVITY * s->dt;
    for (i = 0; i < 3; ++i) {
        p[i] += v[i] * s->dt + 0.5f * dvn[i] * s->dt;
        v[i] += dvn[i];
    }
    st3m_nav_qexp_(dac, dq);
    st3m_nav_qmul_(q, dq, q);
    st3m_quat_normalise(q);
}

/* the delayed filter: one slot of prediction, then the measurements now due */
static void st3m_nav_delayed_step_(st3m_nav_t *nav, const st3m_nav_slot_t *s)
{
    float F[N_ * N_], FP[N_ * N_], R[9], dvc[3], dac[3], T = s->dt;
    int i, j, k;
    if (!nav->aligned && T > 0.0f) {
        float fx = s->dvel[0] / T, fy = s->dvel[1] / T, fz = s->dvel[2] / T;
        float roll = atan2f(-fy, -fz);
        float pitch = atan2f(fx, sqrtf(fy * fy + fz * fz));
        st3m_quat_from_euler(roll, pitch, nav->cfg.yaw0_rad, nav->q);
        nav->aligned = true;
    }
    for (i = 0; i < 3; ++i) {
        dvc[i] = s->dvel[i] - nav->ba[i] * T;
        dac[i] = s->dang[i] - nav->bg[i] * T;
    }
    st3m_nav_qrot_(nav->q, R);
    /* F = I + A T, discrete (Sola 2017, eq. 269, local angle error) */
    memset(F, 0, sizeof F);
    for (i = 0; i < N_; ++i) {
        F[i * N_ + i] = 1.0f;
    }
    for (i = 0; i < 3; ++i) {
        F[(IP_ + i) * N_ + IV_ + i] = T;
        F[(IT_ + i) * N_ + IBG_ + i] = -T;
        for (j = 0; j < 3; ++j) {
            F[(IV_ + i) * N_ + IBA_ + j] = -R[3 * i + j] * T;
        }
    }
    /* dv block: -R [dvc]x ; dtheta block: I - [dac]x */
    for (i = 0; i < 3; ++i) {
        float c0[3]; /* row i of R [dvc]x */
        c0[0] = R[3 * i + 1] * dvc[2] - R[3 * i + 2] * dvc[1];
        c0[1] = R[3 * i + 2] * dvc[0] - R[3 * i + 0] * dvc[2];
        c0[2] = R[3 * i + 0] * dvc[1] - R[3 * i + 1] * dvc[0];
        F[(IV_ + i) * N_ + IT_ + 0] = -c0[0];
        F[(IV_ + i) * N_ + IT_ + 1] = -c0[1];
        F[(IV_ + i) * N_ + IT_ + 2] = -c0[2];
    }
    F[(IT_ + 0) * N_ + IT_ + 1] = dac[2];
    F[(IT_ + 0) * N_ + IT_ + 2] = -dac[1];
    F[(IT_ + 1) * N_ + IT_ + 0] = -dac[2];
    F[(IT_ + 1) * N_ + IT_ + 2] = dac[0];
    F[(IT_ + 2) * N_ + IT_ + 0] = dac[1];
    F[(IT_ + 2) * N_ + IT_ + 1] = -dac[0];
    if (nav->gm_tau_s > 0.0f) {
        const float phi = expf(-T / nav->gm_tau_s);
        for (i = 0; i < 3; ++i) {
            F[(IGP_ + i) * N_ + IGP_ + i] = phi;
        }
    }
    /* P = F P F' + Q */
    for (i = 0; i < N_; ++i) {
        for (j = 0; j < N_; ++j) {
            float acc = 0.0f;
            for (k = 0; k < N_; ++k) {
                acc += F[i * N_ + k] * nav->P[k * N_ + j];
            }
            FP[i * N_ + j] = acc;
        }
    }
    for (i = 0; i < N_; ++i) {
        for (j = 0; j < N_; ++j) {
            float acc = 0.0f;
            for (k = 0; k < N_; ++k) {
                acc += FP[i * N_ + k] * F[j * N_ + k];
            }
            nav->P[i * N_ + j] = acc;
        }
    }
    for (i = 0; i < 3; ++i) {
        nav->P[(IV_ + i) * N_ + IV_ + i] += nav->cfg.acc_noise * nav->cfg.acc_noise * T;
        nav->P[(IT_ + i) * N_ + IT_ + i] += nav->cfg.gyro_noise * nav->cfg.gyro_noise * T;
        nav->P[(IBA_ + i) * N_ + IBA_ + i] += nav->cfg.acc_bias_rw * nav->cfg.acc_bias_rw * T;
        nav->P[(IBG_ + i) * N_ + IBG_ + i] += nav->cfg.gyro_bias_rw * nav->cfg.gyro_bias_rw * T;
    }
    nav->P[IBB_ * N_ + IBB_] += nav->cfg.baro_bias_rw * nav->cfg.baro_bias_rw * T;
    if (nav->gm_tau_s > 0.0f) { /* first-order Gauss-Markov: decays by phi, driven to its variance */
        const float phi = expf(-T / nav->gm_tau_s);
        for (i = 0; i < 3; ++i) {
            nav->P[(IGP_ + i) * N_ + IGP_ + i] += nav->gm_var[i] * (1.0f - phi * phi);
            nav->bp[i] *= phi;
        }
    }
    if (T > 0.0f) { /* the slot's NED acceleration: a velocity sample is v(t_meas) = v - a dtm */
        float an[3];
        st3m_nav_mat3v_(R, dvc, an);
        for (i = 0; i < 3; ++i) {
            nav->a_del[i] = an[i] / T + (i == 2 ? ST3M_GRAVITY : 0.0f);
        }
    }
    st3m_nav_nominal_(nav->p, nav->v, nav->q, nav->ba, nav->bg, s);
    nav->t_del_us += (uint32_t)(T * 1e6f + 0.5f);
    st3m_nav_cov_fix_(nav);
    st3m_nav_fuse_due_(nav);
    if (!st3m_nav_finite_(nav)) {
        nav->n_resets++;
        st3m_nav_reset_(nav);
    }
}

/* fuse, oldest first, every queued sample the delayed state has reached */
static void st3m_nav_fuse_due_(st3m_nav_t *nav)
{
    for (;;) {
        int i, best = -1;
        int32_t best_age = 0;
        for (i = 0; i < nav->queue_count; ++i) {
            int32_t age = (int32_t)(nav->t_del_us - nav->queue[i].t_us);
            if (age >= 0 && (best < 0 || age > best_age)) {
                best = i;
                best_age = age;
            }
        }
        if (best < 0) {
            return;
        }
        {
            st3m_nav_meas_t m = nav->queue[best];
            nav->queue[best] = nav->queue[nav->queue_count - 1];
            nav->queue_count--;
            st3m_nav_update_(nav, &m);
        }
    }
}

/* a position sample's error model: with corr_time > 0 the bias state on (set to its stationary
 * variance when it was off) and its parameters from the sample; with 0 the bias state off.
 * True when the sample's error is correlated (fused with the bias state). */
static bool st3m_nav_gm_source_(st3m_nav_t *nav, const st3m_nav_meas_t *m)
{
    int i, j;
    const bool on = m->tau_s > 0.0f;
    if (!on && !(nav->gm_tau_s > 0.0f)) {
        return false;
    }
    if (on != (nav->gm_tau_s > 0.0f)) { /* switched on or off: the bias starts afresh */
        for (i = 0; i < 3; ++i) {
            for (j = 0; j < N_; ++j) {
                nav->P[(IGP_ + i) * N_ + j] = 0.0f;
                nav->P[j * N_ + IGP_ + i] = 0.0f;
            }
            nav->P[(IGP_ + i) * N_ + IGP_ + i] =
                on ? m->var[i] * (1.0f - ST3M_NAV_GM_WHITE * ST3M_NAV_GM_WHITE) : ST3M_NAV_VAR_MIN;
            nav->bp[i] = 0.0f;
        }
    }
    nav->gm_tau_s = m->tau_s;
    for (i = 0; i < 3; ++i) {
        nav->gm_var[i] = on ? m->var[i] * (1.0f - ST3M_NAV_GM_WHITE * ST3M_NAV_GM_WHITE) : 0.0f;
    }
    return on;
}

/* one 3-D measurement update at the delayed state */
static void st3m_nav_update_(st3m_nav_t *nav, const st3m_nav_meas_t *m)
{
    float dtm = (float)(int32_t)(nav->t_del_us - m->t_us) * 1e-6f;
    float y[3], H[3 * N_], PHt[N_ * 3], S[9], Si[9], K[N_ * 3], dx[N_], HP[3 * N_], det, nis;
    float var[3];
    int i, j, k, r;
    if (m->kind >= 2) {
        st3m_nav_update_height_(nav, m);
        return;
    }
    memset(H, 0, sizeof H);
    if (m->kind == 0) {
        const bool gm = st3m_nav_gm_source_(nav, m);
        if (!nav->pos_valid) { /* the first position sample sets the position */
            for (i = 0; i < 3; ++i) {
                nav->p[i] = m->z[i] - nav->bp[i] + nav->v[i] * dtm;
                for (j = 0; j < N_; ++j) {
                    nav->P[(IP_ + i) * N_ + j] = 0.0f;
                    nav->P[j * N_ + IP_ + i] = 0.0f;
                }
                nav->P[(IP_ + i) * N_ + IP_ + i] = m->var[i];
                if (gm) { /* p = z - b - white: anticorrelated with the bias */
                    nav->P[(IP_ + i) * N_ + IGP_ + i] = -nav->P[(IGP_ + i) * N_ + IGP_ + i];
                    nav->P[(IGP_ + i) * N_ + IP_ + i] = -nav->P[(IGP_ + i) * N_ + IGP_ + i];
                }
            }
            nav->pos_valid = true;
            nav->n_fused_pos++;
            nav->nis_pos = 0.0f;
            st3m_nav_cov_fix_(nav);
            return;
        }
        if (gm) { /* the correlated part is the bias state's; the white rest is R */
            for (i = 0; i < 3; ++i) {
                var[i] = m->var[i] * ST3M_NAV_GM_WHITE * ST3M_NAV_GM_WHITE;
            }
        } else {
            for (i = 0; i < 3; ++i) {
                var[i] = m->var[i];
            }
            if (nav->baro_valid && nav->cfg.pos_v_scale_baro > 1.0f &&
                m->var[2] >= ST3M_NAV_POS_V_SCALE_MIN_M * ST3M_NAV_POS_V_SCALE_MIN_M) {
                var[2] *= nav->cfg.pos_v_scale_baro * nav->cfg.pos_v_scale_baro;
            }
        }
        for (i = 0; i < 3; ++i) { /* h = p(t_meas) + bp = p - v dtm + bp */
            y[i] = m->z[i] - (nav->p[i] - nav->v[i] * dtm + (gm ? nav->bp[i] : 0.0f));
            H[i * N_ + IP_ + i] = 1.0f;
            H[i * N_ + IV_ + i] = -dtm;
            H[i * N_ + IGP_ + i] = gm ? 1.0f : 0.0f;
        }
    } else {
        for (i = 0; i < 3; ++i) { /* h = v(t_meas) = v - a dtm */
            y[i] = m->z[i] - (nav->v[i] - nav->a_del[i] * dtm);
            H[i * N_ + IV_ + i] = 1.0f;
            var[i] = m->var[i];
        }
    }
    /* PHt = P H', HP = H P, S = H P H' + R */
    for (i = 0; i < N_; ++i) {
        for (r = 0; r < 3; ++r) {
            float acc = 0.0f;
            for (k = 0; k < N_; ++k) {
                acc += nav->P[i * N_ + k] * H[r * N_ + k];
            }
            PHt[i * 3 + r] = acc;
            HP[r * N_ + i] = acc; /* P symmetric */
        }
    }
    for (r = 0; r < 3; ++r) {
        for (j = 0; j < 3; ++j) {
            float acc = 0.0f;
            for (k = 0; k < N_; ++k) {
                acc += H[r * N_ + k] * PHt[k * 3 + j];
            }
            S[r * 3 + j] = acc + (r == j ? var[r] : 0.0f);
        }
    }
    Si[0] = S[4] * S[8] - S[5] * S[7];
    Si[1] = S[2] * S[7] - S[1] * S[8];
    Si[2] = S[1] * S[5] - S[2] * S[4];
    Si[3] = S[5] * S[6] - S[3] * S[8];
    Si[4] = S[0] * S[8] - S[2] * S[6];
    Si[5] = S[2] * S[3] - S[0] * S[5];
    Si[6] = S[3] * S[7] - S[4] * S[6];
    Si[7] = S[1] * S[6] - S[0] * S[7];
    Si[8] = S[0] * S[4] - S[1] * S[3];
    det = S[0] * Si[0] + S[1] * Si[3] + S[2] * Si[6];
    if (!(det > 0.0f) || !isfinite(det)) {
        return;
    }
    for (i = 0; i < 9; ++i) {
        Si[i] /= det;
    }
    nis = 0.0f;
    for (r = 0; r < 3; ++r) {
        for (j = 0; j < 3; ++j) {
            nis += y[r] * Si[r * 3 + j] * y[j];
        }
    }
    if (m->kind == 0) {
        nav->nis_pos = nis;
    } else {
        nav->nis_vel = nis;
    }
    if (!(nis <= nav->cfg.gate_nis)) {
        if (m->kind == 0) {
            nav->n_rej_pos++;
        } else {
            nav->n_rej_vel++;
        }
        return;
    }
    /* K = P H' S^-1, dx = K y, P -= K H P */
    for (i = 0; i < N_; ++i) {
        for (j = 0; j < 3; ++j) {
            K[i * 3 + j] = PHt[i * 3 + 0] * Si[0 * 3 + j] + PHt[i * 3 + 1] * Si[1 * 3 + j] +
                           PHt[i * 3 + 2] * Si[2 * 3 + j];
        }
        dx[i] = K[i * 3 + 0] * y[0] + K[i * 3 + 1] * y[1] + K[i * 3 + 2] * y[2];
    }
    for (i = 0; i < N_; ++i) {
        for (j = 0; j < N_; ++j) {
            nav->P[i * N_ + j] -= K[i * 3 + 0] * HP[0 * N_ + j] + K[i * 3 + 1] * HP[1 * N_ + j] +
                                  K[i * 3 + 2] * HP[2 * N_ + j];
        }
    }
    st3m_nav_inject_(nav, dx);
    st3m_nav_cov_fix_(nav);
    if (m->kind == 0) {
        nav->n_fused_pos++;
    } else {
        nav->n_fused_vel++;
    }
}

/* the error state into the nominal state */
static void st3m_nav_inject_(st3m_nav_t *nav, const float dx[ST3M_NAV_N])
{
    float dq[4];
    int i;
    for (i = 0; i < 3; ++i) {
        nav->p[i] += dx[IP_ + i];
        nav->v[i] += dx[IV_ + i];
        nav->ba[i] += dx[IBA_ + i];
        nav->bg[i] += dx[IBG_ + i];
    }
    nav->bb += dx[IBB_];
    if (nav->gm_tau_s > 0.0f) {
        for (i = 0; i < 3; ++i) {
            nav->bp[i] += dx[IGP_ + i];
        }
    }
    st3m_nav_qexp_(&dx[IT_], dq);
    st3m_nav_qmul_(nav->q, dq, nav->q);
    st3m_quat_normalise(nav->q);
}

/* one scalar update y = z - h(x), H row h, variance r, gated at ST3M_NAV_GATE_NIS1;
 * false (nothing changed) when gated out or S is not positive */
static bool st3m_nav_update1_(st3m_nav_t *nav, const float h[ST3M_NAV_N], float y, float r, float *nis)
{
    float PHt[N_], K[N_], dx[N_], S = r;
    int i, j, k;
    for (i = 0; i < N_; ++i) {
        float acc = 0.0f;
        for (k = 0; k < N_; ++k) {
            acc += nav->P[i * N_ + k] * h[k];
        }
        PHt[i] = acc;
    }
    for (k = 0; k < N_; ++k) {
        S += h[k] * PHt[k];
    }
    if (!(S > 0.0f) || !isfinite(S)) {
        return false;
    }
    *nis = y * y / S;
    if (!(*nis <= ST3M_NAV_GATE_NIS1)) {
        return false;
    }
    for (i = 0; i < N_; ++i) {
        K[i] = PHt[i] / S;
        dx[i] = K[i] * y;
    }
    for (i = 0; i < N_; ++i) {
        for (j = 0; j < N_; ++j) {
            nav->P[i * N_ + j] -= K[i] * PHt[j];
        }
    }
    st3m_nav_inject_(nav, dx);
    st3m_nav_cov_fix_(nav);
    return true;
}

/* a baro (kind 2) or range (kind 3) sample at the delayed state */
static void st3m_nav_update_height_(st3m_nav_t *nav, const st3m_nav_meas_t *m)
{
    float dtm = (float)(int32_t)(nav->t_del_us - m->t_us) * 1e-6f;
    float h[N_], pd = nav->p[2] - nav->v[2] * dtm; /* p_d at the measurement time */
    float nis = 0.0f;
    int i;
    memset(h, 0, sizeof h);
    if (!nav->pos_valid) { /* no height to work from yet (P_dd 1e4: no float32 update from there) */
        if (m->kind == 2) {
            nav->n_rej_baro++;
        } else if (m->kind == 3) {
            nav->n_rej_rng++;
        } else {
            nav->n_rej_hgt++;
        }
        return;
    }
    if (m->kind == 4) {
        h[IP_ + 2] = 1.0f; /* z = p_d(t_meas) */
        h[IV_ + 2] = -dtm;
        if (st3m_nav_update1_(nav, h, m->z[0] - pd, m->var[0], &nis)) {
            nav->n_fused_hgt++;
        } else {
            nav->n_rej_hgt++;
        }
        return;
    }
    if (m->kind == 2) {
        if (!nav->baro_valid) { /* bb = z + p_d(t_meas): its covariance from p_d's */
            float g[N_], Pbb = m->var[0];
            memset(g, 0, sizeof g);
            g[IP_ + 2] = 1.0f;
            g[IV_ + 2] = -dtm;
            for (i = 0; i < N_; ++i) {
                float acc = nav->P[i * N_ + IP_ + 2] - dtm * nav->P[i * N_ + IV_ + 2];
                h[i] = i == IBB_ ? 0.0f : acc; /* row of cov(bb, x) */
            }
            for (i = 0; i < N_; ++i) {
                Pbb += g[i] * h[i];
            }
            for (i = 0; i < N_; ++i) {
                nav->P[IBB_ * N_ + i] = h[i];
                nav->P[i * N_ + IBB_] = h[i];
            }
            nav->P[IBB_ * N_ + IBB_] = Pbb;
            nav->bb = m->z[0] + pd;
            nav->baro_valid = true;
            nav->rej_run_baro = 0;
            nav->nis_baro = 0.0f;
            nav->n_fused_baro++;
            st3m_nav_cov_fix_(nav);
            return;
        }
        h[IP_ + 2] = -1.0f; /* z = -p_d(t_meas) + bb */
        h[IV_ + 2] = dtm;
        h[IBB_] = 1.0f;
        if (st3m_nav_update1_(nav, h, m->z[0] - (-pd + nav->bb), m->var[0], &nis)) {
            nav->n_fused_baro++;
            nav->rej_run_baro = 0;
        } else {
            nav->n_rej_baro++;
            if (++nav->rej_run_baro >= ST3M_NAV_BARO_REINIT_N) {
                nav->baro_valid = false; /* the next sample sets the offset again */
                nav->rej_run_baro = 0;
            }
        }
        nav->nis_baro = nis;
        return;
    }
    {
        float R[9], c;
        st3m_nav_qrot_(nav->q, R);
        c = R[8];
        if (!(c >= ST3M_NAV_RNG_COS_MIN)) {
            nav->n_rej_rng++;
            return;
        }
        h[IP_ + 2] = -1.0f / c; /* z = (-p_d(t_meas) + offset) / c */
        h[IV_ + 2] = dtm / c;
        if (st3m_nav_update1_(nav, h, m->z[0] - (-pd + nav->cfg.rng_offset_m) / c, m->var[0], &nis)) {
            nav->n_fused_rng++;
            nav->rej_run_rng = 0;
        } else {
            nav->n_rej_rng++;
            if (++nav->rej_run_rng >= ST3M_NAV_RNG_RESET_N) { /* the height to the range */
                float pd_new = nav->cfg.rng_offset_m - m->z[0] * c + nav->v[2] * dtm;
                float shift = pd_new - nav->p[2];
                for (i = 0; i < N_; ++i) {
                    nav->P[(IP_ + 2) * N_ + i] = 0.0f;
                    nav->P[i * N_ + IP_ + 2] = 0.0f;
                }
                nav->P[(IP_ + 2) * N_ + IP_ + 2] = m->var[0] * c * c;
                nav->p[2] = pd_new;
                if (nav->baro_valid) {
                    nav->bb += shift; /* the baro keeps agreeing with the height */
                }
                nav->n_rng_resets++;
                nav->rej_run_rng = 0;
                st3m_nav_cov_fix_(nav);
            }
        }
        nav->nis_rng = nis;
    }
}

bool st3m_nav_predict(st3m_nav_t *nav, const float accel_frd[3], const float gyro_frd[3], float dt)
{
    float R[9], f[3], th[3], dq[4];
    uint32_t dt_us;
    int i;
    for (i = 0; i < 3; ++i) {
        if (!isfinite(accel_frd[i]) || !isfinite(gyro_frd[i])) {
            nav->n_bad_input++;
            return false;
        }
    }
    if (!isfinite(dt)) {
        nav->n_bad_input++;
        return false;
    }
    dt = st3m_nav_clampf_(dt, 0.0f, ST3M_NAV_DT_MAX_S);
    dt_us = (uint32_t)(dt * 1e6f + 0.5f);
    /* accumulate the slot in its start frame */
    st3m_nav_qrot_(nav->acc_q, R);
    for (i = 0; i < 3; ++i) {
        f[i] = accel_frd[i] * dt;
        th[i] = gyro_frd[i] * dt;
    }
    {
        float fr[3];
        st3m_nav_mat3v_(R, f, fr);
        for (i = 0; i < 3; ++i) {
            nav->acc.dvel[i] += fr[i];
        }
    }
    st3m_nav_qexp_(th, dq);
    st3m_nav_qmul_(nav->acc_q, dq, nav->acc_q);
    st3m_quat_normalise(nav->acc_q);
    nav->acc.dt += dt;
    nav->acc_us += dt_us;
    nav->t_us += dt_us;
    if (nav->acc_us >= ST3M_NAV_SLOT_US) {
        int slot;
        st3m_nav_qlog_(nav->acc_q, nav->acc.dang);
        if (nav->ring_count == ST3M_NAV_BUF_SLOTS) { /* cannot happen with HORIZON < BUF */
            st3m_nav_delayed_step_(nav, &nav->ring[nav->ring_head]);
            nav->ring_head = (nav->ring_head + 1) % ST3M_NAV_BUF_SLOTS;
            nav->ring_count--;
        }
        slot = (nav->ring_head + nav->ring_count) % ST3M_NAV_BUF_SLOTS;
        nav->ring[slot] = nav->acc;
        nav->ring_end_us[slot] = nav->t_us;
        nav->ring_count++;
        memset(&nav->acc, 0, sizeof nav->acc);
        nav->acc_q[0] = 1.0f;
        nav->acc_q[1] = nav->acc_q[2] = nav->acc_q[3] = 0.0f;
        nav->acc_us = 0;
    }
    /* slots older than the horizon go to the delayed filter */
    while (nav->ring_count > 0 &&
           (int32_t)(nav->t_us - nav->ring_end_us[nav->ring_head]) >= (int32_t)ST3M_NAV_HORIZON_US) {
        st3m_nav_slot_t s = nav->ring[nav->ring_head];
        nav->ring_head = (nav->ring_head + 1) % ST3M_NAV_BUF_SLOTS;
        nav->ring_count--;
        st3m_nav_delayed_step_(nav, &s);
    }
    return true;
}

static bool st3m_nav_queue_(st3m_nav_t *nav, uint8_t kind, const float z[3], const float sigma[3],
                            float tau_s, uint32_t t_meas_us, uint32_t now_us)
{
    st3m_nav_meas_t *m;
    int32_t age = (int32_t)(now_us - t_meas_us);
    uint32_t t;
    int i, n = kind >= 2 ? 1 : 3;
    for (i = 0; i < n; ++i) {
        if (!isfinite(z[i]) || !isfinite(sigma[i]) || !(sigma[i] > 0.0f)) {
            nav->n_bad_input++;
            return false;
        }
    }
    if (!isfinite(tau_s) || tau_s < 0.0f || tau_s > ST3M_NAV_GM_TAU_MAX_S) {
        nav->n_bad_input++;
        return false;
    }
    if (age < 0) {
        age = 0;
    }
    t = nav->t_us - (uint32_t)age;
    if ((int32_t)(nav->t_del_us - t) > (int32_t)ST3M_NAV_SLOT_US) {
        nav->n_late++;
        return false;
    }
    if (nav->queue_count == ST3M_NAV_MEAS_QUEUE) {
        nav->n_full++;
        return false;
    }
    m = &nav->queue[nav->queue_count++];
    m->kind = kind;
    m->t_us = t;
    m->tau_s = tau_s;
    for (i = 0; i < 3; ++i) {
        m->z[i] = i < n ? z[i] : 0.0f;
        m->var[i] = i < n ? sigma[i] * sigma[i] : 0.0f;
    }
    st3m_nav_fuse_due_(nav);
    if (!st3m_nav_finite_(nav)) {
        nav->n_resets++;
        st3m_nav_reset_(nav);
    }
    return true;
}

bool st3m_nav_fuse_pos(st3m_nav_t *nav, const float pos_ned[3], const float sigma[3],
                       uint32_t t_meas_us, uint32_t now_us)
{
    return st3m_nav_queue_(nav, 0, pos_ned, sigma, 0.0f, t_meas_us, now_us);
}

bool st3m_nav_fuse_pos_corr(st3m_nav_t *nav, const float pos_ned[3], const float sigma[3],
                            float corr_time_s, uint32_t t_meas_us, uint32_t now_us)
{
    return st3m_nav_queue_(nav, 0, pos_ned, sigma, corr_time_s, t_meas_us, now_us);
}

bool st3m_nav_fuse_vel(st3m_nav_t *nav, const float vel_ned[3], const float sigma[3],
                       uint32_t t_meas_us, uint32_t now_us)
{
    return st3m_nav_queue_(nav, 1, vel_ned, sigma, 0.0f, t_meas_us, now_us);
}

bool st3m_nav_fuse_baro(st3m_nav_t *nav, float alt_m, float sigma_m, uint32_t t_meas_us, uint32_t now_us)
{
    float z[3] = {alt_m, 0.0f, 0.0f}, s[3] = {sigma_m, 1.0f, 1.0f};
    return st3m_nav_queue_(nav, 2, z, s, 0.0f, t_meas_us, now_us);
}

bool st3m_nav_fuse_height(st3m_nav_t *nav, float pos_d_m, float sigma_m, uint32_t t_meas_us, uint32_t now_us)
{
    float z[3] = {pos_d_m, 0.0f, 0.0f}, s[3] = {sigma_m, 1.0f, 1.0f};
    return st3m_nav_queue_(nav, 4, z, s, 0.0f, t_meas_us, now_us);
}

bool st3m_nav_fuse_range(st3m_nav_t *nav, float range_m, float sigma_m, uint32_t t_meas_us,
                         uint32_t now_us)
{
    float z[3] = {range_m, 0.0f, 0.0f}, s[3] = {sigma_m, 1.0f, 1.0f};
    return st3m_nav_queue_(nav, 3, z, s, 0.0f, t_meas_us, now_us);
}

void st3m_nav_output(const st3m_nav_t *nav, st3m_nav_output_t *out)
{
    int i;
    memcpy(out->p, nav->p, sizeof out->p);
    memcpy(out->v, nav->v, sizeof out->v);
    memcpy(out->q, nav->q, sizeof out->q);
    if (!nav->aligned) {
        return;
    }
    for (i = 0; i < nav->ring_count; ++i) {
        st3m_nav_nominal_(out->p, out->v, out->q, nav->ba, nav->bg,
                          &nav->ring[(nav->ring_head + i) % ST3M_NAV_BUF_SLOTS]);
    }
    if (nav->acc.dt > 0.0f) {
        st3m_nav_slot_t s = nav->acc;
        st3m_nav_qlog_(nav->acc_q, s.dang);
        st3m_nav_nominal_(out->p, out->v, out->q, nav->ba, nav->bg, &s);
    }
}

void st3m_nav_get_state(const st3m_nav_t *nav, float x[20])
{
    memcpy(&x[0], nav->p, sizeof nav->p);
    memcpy(&x[3], nav->v, sizeof nav->v);
    memcpy(&x[6], nav->q, sizeof nav->q);
    memcpy(&x[10], nav->ba, sizeof nav->ba);
    memcpy(&x[13], nav->bg, sizeof nav->bg);
    x[16] = nav->bb;
    memcpy(&x[17], nav->bp, sizeof nav->bp);
}

void st3m_nav_get_diag(const st3m_nav_t *nav, float d[20])
{
    d[0] = nav->nis_pos;
    d[1] = nav->nis_vel;
    d[2] = (float)nav->n_fused_pos;
    d[3] = (float)nav->n_fused_vel;
    d[4] = (float)nav->n_rej_pos;
    d[5] = (float)nav->n_rej_vel;
    d[6] = (float)nav->n_late;
    d[7] = (float)nav->n_full;
    d[8] = (float)nav->n_bad_input;
    d[9] = (float)nav->n_resets;
    d[10] = nav->nis_baro;
    d[11] = nav->nis_rng;
    d[12] = (float)nav->n_fused_baro;
    d[13] = (float)nav->n_fused_rng;
    d[14] = (float)nav->n_rej_baro;
    d[15] = (float)nav->n_rej_rng;
    d[16] = (float)nav->n_rng_resets;
    d[17] = nav->baro_valid ? 1.0f : 0.0f;
    d[18] = (float)nav->n_fused_hgt;
    d[19] = (float)nav->n_rej_hgt;
}

void st3m_nav_get_cov(const st3m_nav_t *nav, float P[ST3M_NAV_N * ST3M_NAV_N])
{
    memcpy(P, nav->P, sizeof nav->P);
}

uint32_t st3m_nav_sizeof(void)
{
    return (uint32_t)sizeof(st3m_nav_t);
}
