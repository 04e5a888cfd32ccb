#include "st3m_pid.h"

#include <math.h>
#include <string.h>

#include "st3m_pid_config.h"

#define ST3M_PID_DEG_ 0.017453292519943295f /* np.radians' factor */

static float st3m_pid_clip_(float x, float lo, float hi);
static float st3m_pid_max_(float x, float lo);
static bool st3m_pid_finite_(const float *x, int n);
static void st3m_pid_mix_(const st3m_pid_config_t *c, float T, float g, float mx, float my, float mz,
                          float out[5]);

/* np.clip of one float: NaN stays NaN */
static float st3m_pid_clip_(float x, float lo, float hi) { return x < lo ? lo : (x > hi ? hi : x); }

/* np.maximum of one float and a bound: NaN stays NaN */
static float st3m_pid_max_(float x, float lo) { return x < lo ? lo : x; }

static bool st3m_pid_finite_(const float *x, int n)
{
    int k;
    for (k = 0; k < n; ++k) {
        if (!isfinite(x[k])) {
            return false;
        }
    }
    return true;
}

void st3m_pid_default_config(st3m_pid_config_t *c)
{
    c->pos_xy_kp = ST3M_PC_POS_XY_KP;
    c->pos_xy_ki = ST3M_PC_POS_XY_KI;
    c->pos_xy_kd = ST3M_PC_POS_XY_KD;
    c->pos_z_kp = ST3M_PC_POS_Z_KP;
    c->pos_z_ki = ST3M_PC_POS_Z_KI;
    c->pos_z_kd = ST3M_PC_POS_Z_KD;
    c->vel_ff = ST3M_PC_VEL_FF;
    c->att_rp_kp = ST3M_PC_ATT_RP_KP;
    c->att_rp_ki = ST3M_PC_ATT_RP_KI;
    c->att_rp_kd = ST3M_PC_ATT_RP_KD;
    c->att_yaw_kp = ST3M_PC_ATT_YAW_KP;
    c->att_yaw_ki = ST3M_PC_ATT_YAW_KI;
    c->att_yaw_kd = ST3M_PC_ATT_YAW_KD;
    c->tilt_max_deg = ST3M_PC_TILT_MAX_DEG;
    c->acc_xy_max_m_s2 = ST3M_PC_ACC_XY_MAX_M_S2;
    c->v_trans_lo_m_s = ST3M_PC_V_TRANS_LO_M_S;
    c->v_trans_hi_m_s = ST3M_PC_V_TRANS_HI_M_S;
    c->cruise_pitch_deg = ST3M_PC_CRUISE_PITCH_DEG;
    c->gravity_m_s2 = ST3M_PC_GRAVITY_M_S2;
    c->mass_kg = ST3M_PC_MASS_KG;
    c->ixx_kgm2 = ST3M_PC_IXX_KGM2;
    c->iyy_kgm2 = ST3M_PC_IYY_KGM2;
    c->izz_kgm2 = ST3M_PC_IZZ_KGM2;
    c->gamma_max_rad = ST3M_PC_GAMMA_MAX_RAD;
    c->l1_m = ST3M_PC_L1_M;
    c->l2_m = ST3M_PC_L2_M;
    c->l3_m = ST3M_PC_L3_M;
    c->c_m = ST3M_PC_C_M;
    c->spin_1 = ST3M_PC_SPIN_1;
    c->spin_2 = ST3M_PC_SPIN_2;
    c->spin_3 = ST3M_PC_SPIN_3;
    c->thrust_max_n = ST3M_PC_THRUST_MAX_N;
    c->mu_min_rad = ST3M_PC_MU_MIN_RAD;
    c->mu_max_rad = ST3M_PC_MU_MAX_RAD;
    c->max_delta_rad = ST3M_PC_MAX_DELTA_RAD;
    c->trim_corr_1 = ST3M_PC_TRIM_CORR_1;
    c->trim_corr_2 = ST3M_PC_TRIM_CORR_2;
    c->trim_corr_3 = ST3M_PC_TRIM_CORR_3;
    c->trim_corr_4 = ST3M_PC_TRIM_CORR_4;
    c->trim_corr_5 = ST3M_PC_TRIM_CORR_5;
    c->idle_tilt_1_rad = ST3M_PC_IDLE_TILT_1_RAD;
    c->idle_tilt_2_rad = ST3M_PC_IDLE_TILT_2_RAD;
    c->landed_height_m = ST3M_PC_LANDED_HEIGHT_M;
}

bool st3m_pid_config_valid(const st3m_pid_config_t *c)
{
    /* the struct is ST3M_PID_CONFIG_FLOATS floats and nothing else */
    const float *f = (const float *)(const void *)c;
    const float gains[] = {c->pos_xy_kp, c->pos_xy_ki, c->pos_xy_kd, c->pos_z_kp, c->pos_z_ki, c->pos_z_kd,
                           c->vel_ff, c->att_rp_kp, c->att_rp_ki, c->att_rp_kd, c->att_yaw_kp, c->att_yaw_ki,
                           c->att_yaw_kd, c->acc_xy_max_m_s2};
    const float positive[] = {c->gravity_m_s2, c->mass_kg, c->ixx_kgm2, c->iyy_kgm2, c->izz_kgm2,
                              c->l1_m, c->l2_m, c->l3_m, c->thrust_max_n, c->tilt_max_deg, c->gamma_max_rad};
    unsigned k;
    if (!st3m_pid_finite_(f, (int)ST3M_PID_CONFIG_FLOATS)) {
        return false;
    }
    for (k = 0; k < sizeof gains / sizeof gains[0]; ++k) {
        if (gains[k] < 0.0f) {
            return false;
        }
    }
    for (k = 0; k < sizeof positive / sizeof positive[0]; ++k) {
        if (!(positive[k] > 0.0f)) {
            return false;
        }
    }
    return c->v_trans_hi_m_s > c->v_trans_lo_m_s && c->mu_min_rad < c->mu_max_rad && c->max_delta_rad >= 0.0f &&
           c->c_m >= 0.0f && c->landed_height_m >= 0.0f;
}

void st3m_pid_reset(st3m_pid_t *p) { memset(p, 0, sizeof *p); }

/* mixer.py mix_row: thrust T (N) along gamma (rad), body moments (N m) -> throttles and tilts */
static void st3m_pid_mix_(const st3m_pid_config_t *c, float T, float g, float mx, float my, float mz,
                          float out[5])
{
    const float l1 = c->l1_m, l2 = c->l2_m, l3 = c->l3_m, cc = c->c_m;
    const float s1 = c->spin_1, h = 0.5f * (c->spin_2 - c->spin_3), q = 0.5f * (c->spin_2 + c->spin_3);
    const float fx = T * sinf(g);
    const float fu = T * cosf(g);
    const float t1 = st3m_pid_max_((l2 * fu + my) / (l1 + l2), 0.0f);
    const float cz = st3m_pid_max_((l1 * fu - my) / (l1 + l2), 1e-3f * fabsf(fx) + 1e-6f); /* S cos mu > 0 */
    const float S = hypotf(cz, fx);
    const float mu = atan2f(fx, cz);
    const float sm = sinf(mu), cm = cosf(mu);
    const float a11 = -l3 * cm - cc * h * sm;
    const float a12 = (l3 * sm - cc * h * cm) * S;
    const float a21 = -l3 * sm + cc * h * cm;
    const float a22 = -(l3 * cm + cc * h * sm) * S;
    const float b1 = mx + cc * sm * q * S;
    const float b2 = mz - cc * s1 * t1 - cc * q * cm * S;
    float det = a11 * a22 - a12 * a21;
    float D, delta;
    if (fabsf(det) < 1e-12f) {
        det = 1e-12f;
    }
    D = st3m_pid_clip_((b1 * a22 - a12 * b2) / det, -S, S);
    delta = st3m_pid_clip_((a11 * b2 - a21 * b1) / det, -c->max_delta_rad, c->max_delta_rad);
    out[0] = sqrtf(st3m_pid_clip_(t1 / c->thrust_max_n, 0.0f, 1.0f));
    out[1] = sqrtf(st3m_pid_clip_(0.5f * (S + D) / c->thrust_max_n, 0.0f, 1.0f));
    out[2] = sqrtf(st3m_pid_clip_(0.5f * (S - D) / c->thrust_max_n, 0.0f, 1.0f));
    out[3] = st3m_pid_clip_(mu + delta, c->mu_min_rad, c->mu_max_rad);
    out[4] = st3m_pid_clip_(mu - delta, c->mu_min_rad, c->mu_max_rad);
}

bool st3m_pid_step(st3m_pid_t *p, const st3m_pid_config_t *c, const st3m_pid_state_t *s, const float target[3],
                   float dt_s, float out[5], bool *landed)
{
    const float G = c->gravity_m_s2;
    const float *q = s->q, *v = s->vel, *w = s->omega;
    const st3m_pid_t saved = *p;
    const float kp[3] = {c->pos_xy_kp, c->pos_xy_kp, c->pos_z_kp};
    const float ki[3] = {c->pos_xy_ki, c->pos_xy_ki, c->pos_z_ki};
    const float kd[3] = {c->pos_xy_kd, c->pos_xy_kd, c->pos_z_kd};
    const float kpa[3] = {c->att_rp_kp, c->att_rp_kp, c->att_yaw_kp};
    const float kia[3] = {c->att_rp_ki, c->att_rp_ki, c->att_yaw_ki};
    const float kda[3] = {c->att_rp_kd, c->att_rp_kd, c->att_yaw_kd};
    const float corr[5] = {c->trim_corr_1, c->trim_corr_2, c->trim_corr_3, c->trim_corr_4, c->trim_corr_5};
    static const int rc[3][2] = {{2, 1}, {0, 2}, {1, 0}};
    float R[3][3], Rd[3][3];
    float a[3], f[3], e_att[3], alpha[3], cmd[5];
    float axy, sc, alpha_f, u, beta, tmax, theta_d, gamma_d, phi_d, sg, cg, proj, thrust;
    float cr, sr, cp, sp, jw0, jw1, jw2, mx, my, mz, speed;
    bool is_landed;
    int j, k;

    if (!(st3m_pid_finite_(s->pos, 3) && st3m_pid_finite_(s->vel, 3) && st3m_pid_finite_(s->q, 4) &&
          st3m_pid_finite_(s->omega, 3) && st3m_pid_finite_(target, 3) && isfinite(dt_s) && dt_s > 0.0f)) {
        return false;
    }
    /* R body -> NED of q (st3m.sim.frames.rotmat) */
    R[0][0] = 1.0f - 2.0f * (q[2] * q[2] + q[3] * q[3]);
    R[0][1] = 2.0f * (q[1] * q[2] - q[0] * q[3]);
    R[0][2] = 2.0f * (q[1] * q[3] + q[0] * q[2]);
    R[1][0] = 2.0f * (q[1] * q[2] + q[0] * q[3]);
    R[1][1] = 1.0f - 2.0f * (q[1] * q[1] + q[3] * q[3]);
    R[1][2] = 2.0f * (q[2] * q[3] - q[0] * q[1]);
    R[2][0] = 2.0f * (q[1] * q[3] - q[0] * q[2]);
    R[2][1] = 2.0f * (q[2] * q[3] + q[0] * q[1]);
    R[2][2] = 1.0f - 2.0f * (q[1] * q[1] + q[2] * q[2]);

    /* target velocity (feed-forward): the first-order filtered difference */
    if (p->has_prev) {
        for (j = 0; j < 3; ++j) {
            const float raw = st3m_pid_clip_((target[j] - p->prev_target[j]) / dt_s, -ST3M_PID_TV_MAX_M_S,
                                             ST3M_PID_TV_MAX_M_S);
            p->v_target[j] += (dt_s / (ST3M_PID_TV_TAU_S + dt_s)) * (raw - p->v_target[j]);
        }
    }
    /* ---- outer loop: three position PIDs -> acceleration demand (NED) */
    for (j = 0; j < 3; ++j) {
        const float e = target[j] - s->pos[j];
        const float ilim = ST3M_PID_I_ACC_MAX / (ki[j] > 1e-6f ? ki[j] : 1e-6f);
        p->i_pos[j] = st3m_pid_clip_(p->i_pos[j] + e * dt_s, -ilim, ilim);
        a[j] = kp[j] * e + ki[j] * p->i_pos[j] + kd[j] * (c->vel_ff * p->v_target[j] - v[j]);
    }
    axy = hypotf(a[0], a[1]);
    sc = c->acc_xy_max_m_s2 / (axy < 1e-9f ? 1e-9f : axy);
    sc = sc > 1.0f ? 1.0f : sc;
    a[0] *= sc;
    a[1] *= sc;
    a[2] = st3m_pid_clip_(a[2], -0.8f * G, 0.6f * G);
    f[0] = a[0];
    f[1] = a[1];
    f[2] = a[2] - G; /* specific force the rotors must give, NED */
    /* ---- references: the transition schedule (yaw held north: heading frame = NED) */
    alpha_f = atan2f(f[0], -f[2]);
    u = st3m_pid_clip_((v[0] - c->v_trans_lo_m_s) / (c->v_trans_hi_m_s - c->v_trans_lo_m_s), 0.0f, 1.0f);
    beta = u * u * (3.0f - 2.0f * u);
    tmax = c->tilt_max_deg * ST3M_PID_DEG_;
    theta_d = st3m_pid_clip_(beta * (c->cruise_pitch_deg * ST3M_PID_DEG_) - (1.0f - beta) * alpha_f, -tmax, tmax);
    gamma_d = st3m_pid_clip_(alpha_f + theta_d, -c->gamma_max_rad, c->gamma_max_rad);
    phi_d = st3m_pid_clip_(atan2f(f[1], hypotf(f[0], f[2])), -tmax, tmax);
    /* thrust: the demand projected on the rotor force direction at the actual attitude */
    sg = sinf(gamma_d);
    cg = cosf(gamma_d);
    proj = 0.0f;
    for (j = 0; j < 3; ++j) {
        proj += f[j] * (R[j][0] * sg - R[j][2] * cg);
    }
    thrust = c->mass_kg * st3m_pid_clip_(proj, 0.15f * G, 3.0f * G);
    /* ---- inner loop: three attitude PIDs (geometric error), rate damping */
    cr = cosf(phi_d);
    sr = sinf(phi_d);
    cp = cosf(theta_d);
    sp = sinf(theta_d);
    Rd[0][0] = cp;
    Rd[0][1] = sp * sr;
    Rd[0][2] = sp * cr;
    Rd[1][0] = 0.0f;
    Rd[1][1] = cr;
    Rd[1][2] = -sr;
    Rd[2][0] = -sp;
    Rd[2][1] = cp * sr;
    Rd[2][2] = cp * cr;
    /* E = Rd^T R - R^T Rd; e_att = 0.5 (E21, E02, E10) */
    for (j = 0; j < 3; ++j) {
        const int r = rc[j][0], cc = rc[j][1];
        float x = 0.0f, y = 0.0f;
        for (k = 0; k < 3; ++k) {
            x += Rd[k][r] * R[k][cc];
            y += R[k][r] * Rd[k][cc];
        }
        e_att[j] = 0.5f * (x - y);
    }
    for (j = 0; j < 3; ++j) {
        p->i_att[j] = st3m_pid_clip_(p->i_att[j] + e_att[j] * dt_s, -ST3M_PID_I_ATT_MAX, ST3M_PID_I_ATT_MAX);
        alpha[j] = -kpa[j] * e_att[j] - kia[j] * p->i_att[j] - kda[j] * w[j];
    }
    jw0 = c->ixx_kgm2 * w[0];
    jw1 = c->iyy_kgm2 * w[1];
    jw2 = c->izz_kgm2 * w[2];
    mx = c->ixx_kgm2 * alpha[0] + (w[1] * jw2 - w[2] * jw1);
    my = c->iyy_kgm2 * alpha[1] + (w[2] * jw0 - w[0] * jw2);
    mz = c->izz_kgm2 * alpha[2] + (w[0] * jw1 - w[1] * jw0);
    st3m_pid_mix_(c, thrust, gamma_d, mx, my, mz, cmd);
    for (k = 0; k < 5; ++k) {
        cmd[k] += corr[k];
    }
    /* ---- landed (control/land.py): idle the motors, clear the integrators */
    speed = sqrtf(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    is_landed = -target[2] <= c->landed_height_m && -s->pos[2] <= c->landed_height_m &&
                speed < ST3M_PID_LAND_SLOW_M_S && p->v_target[2] >= -ST3M_PID_LAND_CLIMB_M_S;
    if (is_landed) {
        cmd[0] = cmd[1] = cmd[2] = 0.0f;
        cmd[3] = c->idle_tilt_1_rad;
        cmd[4] = c->idle_tilt_2_rad;
        for (j = 0; j < 3; ++j) {
            p->i_pos[j] = 0.0f;
            p->i_att[j] = 0.0f;
        }
    }
    if (!st3m_pid_finite_(cmd, 5)) {
        *p = saved;
        return false;
    }
    for (k = 0; k < 3; ++k) {
        out[k] = st3m_pid_clip_(cmd[k], 0.0f, 1.0f);
        p->prev_target[k] = target[k];
    }
    out[3] = st3m_pid_clip_(cmd[3], c->mu_min_rad, c->mu_max_rad);
    out[4] = st3m_pid_clip_(cmd[4], c->mu_min_rad, c->mu_max_rad);
    p->has_prev = true;
    *landed = is_landed;
    return true;
}

uint32_t st3m_pid_sizeof(int which)
{
    switch (which) {
    case 0:
        return (uint32_t)sizeof(st3m_pid_t);
    case 1:
        return (uint32_t)sizeof(st3m_pid_config_t);
    default:
        return 0u;
    }
}
