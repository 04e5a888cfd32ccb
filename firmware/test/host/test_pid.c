/* st3m_pid, the on-board dual-loop PID: known answers (the hover trim at zero error, the sign of
 * the response to a step in each position axis, the land detector, the integrator's limit) and bad
 * input. Parity with the Python controller is tests/test_firmware_pid.py. */
#include <math.h>
#include <string.h>

#include "fw_test.h"
#include "st3m_pid.h"
#include "st3m_vehicle_config.h"

static st3m_pid_config_t cfg;
static st3m_pid_t pid;

/* at rest level at (0, 0, -10) m, facing north */
static st3m_pid_state_t hover_state(void)
{
    st3m_pid_state_t s;
    memset(&s, 0, sizeof s);
    s.pos[2] = -10.0f;
    s.q[0] = 1.0f;
    return s;
}

/* one fresh step with the target offset by (dn, de, dd) m from the hover state */
static void step_offset(float dn, float de, float dd, float out[5])
{
    st3m_pid_state_t s = hover_state();
    const float tgt[3] = {dn, de, -10.0f + dd};
    bool landed = true;
    st3m_pid_reset(&pid);
    FW_CHECK(st3m_pid_step(&pid, &cfg, &s, tgt, 0.01f, out, &landed));
    FW_CHECK(!landed);
}

static void test_config(void)
{
    st3m_pid_config_t c;
    FW_CHECK_EQ_INT(st3m_pid_sizeof(1), ST3M_PID_CONFIG_FLOATS * sizeof(float));
    st3m_pid_default_config(&c);
    FW_CHECK(st3m_pid_config_valid(&c));
    FW_CHECK(c.v_trans_hi_m_s > c.v_trans_lo_m_s);
    c.att_rp_kp = NAN;
    FW_CHECK(!st3m_pid_config_valid(&c));
    st3m_pid_default_config(&c);
    c.v_trans_hi_m_s = c.v_trans_lo_m_s;
    FW_CHECK(!st3m_pid_config_valid(&c));
    st3m_pid_default_config(&c);
    c.mass_kg = 0.0f;
    FW_CHECK(!st3m_pid_config_valid(&c));
    st3m_pid_default_config(&c);
    c.pos_z_kd = -1.0f;
    FW_CHECK(!st3m_pid_config_valid(&c));
    st3m_pid_default_config(&c);
    c.landed_height_m = INFINITY;
    FW_CHECK(!st3m_pid_config_valid(&c));
}

static void test_hover_trim(void)
{
    float out[5], out2[5];
    st3m_pid_state_t s = hover_state();
    const float tgt[3] = {0.0f, 0.0f, -10.0f};
    bool landed = true;
    int k;
    st3m_pid_reset(&pid);
    FW_CHECK(st3m_pid_step(&pid, &cfg, &s, tgt, 0.01f, out, &landed));
    FW_CHECK(!landed);
    /* the trim command: its mean throttle is the firmware's hover throttle (the same trim), its
     * tilts the trim's (the mixer plus the feed-forward is exact at zero demand) */
    FW_CHECK_NEAR((out[0] + out[1] + out[2]) / 3.0f, ST3M_VC_HOVER_THROTTLE, 2e-6);
    FW_CHECK_NEAR(out[3], cfg.idle_tilt_1_rad, 1e-6);
    FW_CHECK_NEAR(out[4], cfg.idle_tilt_2_rad, 1e-6);
    /* a second period: no error, nothing integrates, the same command */
    FW_CHECK(st3m_pid_step(&pid, &cfg, &s, tgt, 0.01f, out2, &landed));
    for (k = 0; k < 5; ++k) {
        FW_CHECK_NEAR(out2[k], out[k], 1e-7);
    }
    for (k = 0; k < 3; ++k) {
        FW_CHECK_NEAR(pid.i_pos[k], 0.0f, 0.0);
        FW_CHECK_NEAR(pid.i_att[k], 0.0f, 0.0);
    }
}

static void test_steps(void)
{
    float h[5], o[5];
    step_offset(0.0f, 0.0f, 0.0f, h);
    /* target 1 m north: the nose goes down (pitch moment < 0): less front, more rear thrust; the
     * rotors stay at the hover tilt in multicopter style (beta = 0: gamma = alpha_f + theta = 0) */
    step_offset(1.0f, 0.0f, 0.0f, o);
    FW_CHECK(o[0] < h[0] - 0.01f);
    FW_CHECK(o[1] > h[1] + 0.01f && o[2] > h[2] + 0.01f);
    FW_CHECK_NEAR(0.5f * (o[3] + o[4]), 0.5f * (h[3] + h[4]), 0.02);
    /* target 1 m south: the opposite */
    step_offset(-1.0f, 0.0f, 0.0f, o);
    FW_CHECK(o[0] > h[0] + 0.01f);
    FW_CHECK(o[1] < h[1] - 0.01f && o[2] < h[2] - 0.01f);
    /* target 1 m above (NED down -1): every rotor gives more; 1 m below: less */
    step_offset(0.0f, 0.0f, -1.0f, o);
    FW_CHECK(o[0] > h[0] + 0.01f && o[1] > h[1] + 0.01f && o[2] > h[2] + 0.01f);
    step_offset(0.0f, 0.0f, 1.0f, o);
    FW_CHECK(o[0] < h[0] - 0.01f && o[1] < h[1] - 0.01f && o[2] < h[2] - 0.01f);
    /* target 1 m east: roll right (Mx > 0 = l3 (t3 - t2) at the hover tilt): the left rear rotor
     * (3) gives more than the right one (2) */
    step_offset(0.0f, 1.0f, 0.0f, o);
    FW_CHECK(o[2] - o[1] > (h[2] - h[1]) + 0.01f);
    step_offset(0.0f, -1.0f, 0.0f, o);
    FW_CHECK(o[1] - o[2] > (h[1] - h[2]) + 0.01f);
}

static void test_integrator_limit(void)
{
    /* 1 m below the target for 60 s: the down integrator stops at 2 m/s^2 / ki */
    st3m_pid_state_t s = hover_state();
    const float tgt[3] = {0.0f, 0.0f, -11.0f};
    float out[5];
    bool landed;
    int i;
    st3m_pid_reset(&pid);
    for (i = 0; i < 6000; ++i) {
        FW_CHECK(st3m_pid_step(&pid, &cfg, &s, tgt, 0.01f, out, &landed));
    }
    FW_CHECK_NEAR(pid.i_pos[2], -ST3M_PID_I_ACC_MAX / cfg.pos_z_ki, 1e-3);
    FW_CHECK_NEAR(pid.i_pos[0], 0.0f, 0.0);
}

static void test_landed(void)
{
    st3m_pid_state_t s;
    float tgt[3] = {0.0f, 0.0f, 0.0f};
    float out[5];
    bool landed = false;
    int i;
    memset(&s, 0, sizeof s);
    s.q[0] = 1.0f;
    s.pos[2] = -0.05f; /* resting on the gear, the target on the ground */
    st3m_pid_reset(&pid);
    pid.i_pos[2] = 1.0f;
    pid.i_att[0] = 0.1f;
    FW_CHECK(st3m_pid_step(&pid, &cfg, &s, tgt, 0.01f, out, &landed));
    FW_CHECK(landed);
    FW_CHECK_NEAR(out[0] + out[1] + out[2], 0.0f, 0.0);
    FW_CHECK_NEAR(out[3], cfg.idle_tilt_1_rad, 0.0);
    FW_CHECK_NEAR(out[4], cfg.idle_tilt_2_rad, 0.0);
    FW_CHECK_NEAR(pid.i_pos[2], 0.0f, 0.0);
    FW_CHECK_NEAR(pid.i_att[0], 0.0f, 0.0);
    /* the target rising (take-off): no longer landed once its filtered velocity climbs */
    for (i = 0; i < 20 && landed; ++i) {
        tgt[2] -= 0.01f; /* 1 m/s up */
        FW_CHECK(st3m_pid_step(&pid, &cfg, &s, tgt, 0.01f, out, &landed));
    }
    FW_CHECK(!landed);
    FW_CHECK(i <= 2);
    FW_CHECK(out[0] > 0.3f);
    /* a vehicle moving at 1 m/s on the ground is not resting */
    st3m_pid_reset(&pid);
    tgt[2] = 0.0f;
    s.vel[0] = 1.0f;
    FW_CHECK(st3m_pid_step(&pid, &cfg, &s, tgt, 0.01f, out, &landed));
    FW_CHECK(!landed);
}

static void test_bad_input(void)
{
    st3m_pid_state_t s = hover_state();
    const float tgt[3] = {1.0f, 0.0f, -10.0f};
    const float bad_tgt[3] = {NAN, 0.0f, -10.0f};
    float out[5] = {7.0f, 7.0f, 7.0f, 7.0f, 7.0f};
    bool landed = true;
    st3m_pid_t before;
    st3m_pid_reset(&pid);
    FW_CHECK(st3m_pid_step(&pid, &cfg, &s, tgt, 0.01f, out, &landed));
    before = pid;
    out[0] = 7.0f;
    s.pos[1] = NAN;
    FW_CHECK(!st3m_pid_step(&pid, &cfg, &s, tgt, 0.01f, out, &landed));
    FW_CHECK(memcmp(&before, &pid, sizeof pid) == 0);
    FW_CHECK_NEAR(out[0], 7.0f, 0.0);
    s = hover_state();
    FW_CHECK(!st3m_pid_step(&pid, &cfg, &s, bad_tgt, 0.01f, out, &landed));
    FW_CHECK(!st3m_pid_step(&pid, &cfg, &s, tgt, 0.0f, out, &landed));
    FW_CHECK(!st3m_pid_step(&pid, &cfg, &s, tgt, -0.01f, out, &landed));
    s.omega[2] = INFINITY;
    FW_CHECK(!st3m_pid_step(&pid, &cfg, &s, tgt, 0.01f, out, &landed));
    FW_CHECK(memcmp(&before, &pid, sizeof pid) == 0);
    /* huge but finite inputs: finite, clipped outputs */
    s = hover_state();
    s.omega[0] = 1e30f;
    if (st3m_pid_step(&pid, &cfg, &s, tgt, 0.01f, out, &landed)) {
        FW_CHECK(out[0] >= 0.0f && out[0] <= 1.0f && out[3] >= cfg.mu_min_rad && out[3] <= cfg.mu_max_rad);
    }
}

int main(void)
{
    st3m_pid_default_config(&cfg);
    test_config();
    test_hover_trim();
    test_steps();
    test_integrator_limit();
    test_landed();
    test_bad_input();
    return fw_test_finish("test_pid");
}
