/* The track controller on board (st3m_onboard_track.h, cfg.onboard_controller = TRACK):
 * the config check refuses it in a build without the track policy, the dispatch runs the
 * track policy (here a fake installed in fw.track.policy) at 100 Hz on observation v2 with
 * its memory, the reference comes from the uplinked preview, and the ST3M path is untouched.
 * Known answers by hand; clock stepped by hand (1 ms ticks, IMU at 1 kHz). */
#include <math.h>
#include <string.h>

#include "fw_test.h"
#include "st3m_fw.h"
#include "st3m_obs.h"
#include "st3m_obs_track.h"
#include "st3m_vehicle_config.h"

#define MS 1000u

static st3m_fw_t fw;
static st3m_fw_outputs_t out;
static uint32_t now;
static uint16_t seq;
static uint32_t track_calls, st3m_calls;
static float last_obs[ST3M_OBS_TRACK_DIM];

/* A track policy whose throttle says what it saw: 0.5 + 0.1 * obs[12] (p_ref - p along the yaw x). */
static void fake_track(const float *obs, float *act)
{
    int k;
    track_calls++;
    for (k = 0; k < ST3M_OBS_TRACK_DIM; ++k) last_obs[k] = obs[k];
    act[0] = act[1] = act[2] = 0.5f + 0.1f * obs[12];
    act[3] = act[4] = ST3M_VC_HOVER_TILT_RAD;
}

static void fake_st3m(const float *obs, float *act)
{
    (void)obs;
    st3m_calls++;
    act[0] = act[1] = act[2] = 0.3f;
    act[3] = act[4] = ST3M_VC_HOVER_TILT_RAD;
}

static void send_msg(const st3m_msg_t *m)
{
    uint8_t frame[ST3M_PROTO_MAX_FRAME];
    size_t n = st3m_encode(m, frame, sizeof frame);
    FW_CHECK(n > 0u);
    st3m_fw_rx(&fw, frame, n, now);
}

/* The vehicle at rest at p; the reference ref moving at ref_vel (its preview from now). */
static float pos[3], ref[3], ref_vel[3];
static void send_uplink(void)
{
    st3m_msg_t m;
    int k;
    memset(&m, 0, sizeof m);
    m.type = ST3M_MSG_NAV_UPLINK;
    m.seq = seq++;
    m.u.nav_uplink.t_meas_us = now;
    m.u.nav_uplink.t_ref_us = now;
    for (k = 0; k < 3; ++k) {
        m.u.nav_uplink.pos[k] = pos[k];
        m.u.nav_uplink.ref_pos[k] = ref[k];
        m.u.nav_uplink.ref_vel[k] = ref_vel[k];
    }
    m.u.nav_uplink.pos_sigma = 0.02f;
    m.u.nav_uplink.vel_sigma = 0.05f;
    m.u.nav_uplink.ref_yaw = 2.0f; /* the ST3M heading frame: the track controller ignores it */
    send_msg(&m);
}

static void send_arm(void)
{
    st3m_msg_t m;
    memset(&m, 0, sizeof m);
    m.type = ST3M_MSG_ARM;
    m.seq = seq++;
    m.u.arm.arm = 1u;
    send_msg(&m);
}

/* ms ticks; an uplink every 10 ms, every `every` th of them when every > 1 (a lossy radio). The
 * reference advances at ref_vel between uplinks (the ground's reference). */
static void run(uint32_t ms, uint32_t every)
{
    const float f[3] = {0.0f, 0.0f, -ST3M_GRAVITY}, w[3] = {0.0f, 0.0f, 0.0f};
    uint32_t i;
    int k;
    for (i = 0; i < ms; ++i) {
        now += MS;
        for (k = 0; k < 3; ++k) ref[k] += ref_vel[k] * 1e-3f;
        st3m_fw_imu_sample(&fw, f, w, now);
        if ((now / MS) % (10u * every) == 0u) send_uplink();
        st3m_fw_update(&fw, now, &out);
    }
}

static void start(uint32_t controller)
{
    now = 3000000u;
    seq = 0;
    track_calls = st3m_calls = 0;
    FW_CHECK(st3m_fw_init(&fw, NULL, now));
    st3m_fw_set_policy(&fw, st3m_obs_fw_fn, fake_st3m, NULL);
    fw.track.policy = fake_track; /* what ST3M_WITH_TRACK_POLICY installs, a fake here */
    fw.cfg.onboard_controller = controller;
    memset(pos, 0, sizeof pos);
    memset(ref_vel, 0, sizeof ref_vel);
    pos[2] = -0.1f;
    memcpy(ref, pos, sizeof ref);
}

static void test_config_check(void)
{
    st3m_fw_config_t c;
    st3m_fw_default_config(&c);
    FW_CHECK(!st3m_onboard_track_builtin()); /* the host tests build the core without the policies */
    c.onboard_controller = ST3M_FW_ONBOARD_TRACK;
    FW_CHECK_EQ_INT(st3m_fw_config_check(&c), ST3M_FW_CONFIG_BAD(onboard_controller));
    c.onboard_controller = ST3M_FW_ONBOARD_ST3M;
    FW_CHECK_EQ_INT(st3m_fw_config_check(&c), 0);
    FW_CHECK(st3m_fw_init(&fw, NULL, 0u));
    FW_CHECK(fw.track.policy == NULL);
    fw.cfg.onboard_controller = ST3M_FW_ONBOARD_TRACK;
    FW_CHECK(!st3m_fw_onboard_available(&fw)); /* no track policy: uplinks are refused */
    FW_CHECK_EQ_INT(strcmp(st3m_onboard_track_policy_layout(), ""), 0);
}

static void test_track_flies_on_board(void)
{
    uint32_t calls;
    start(ST3M_FW_ONBOARD_TRACK);
    FW_CHECK(st3m_fw_onboard_available(&fw));
    run(300, 1);
    FW_CHECK(st3m_fw_onboard_active(&fw));
    send_arm();
    st3m_fw_update(&fw, now, &out);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    calls = track_calls;
    run(1000, 1);
    FW_CHECK(track_calls - calls >= 99u && track_calls - calls <= 101u); /* 100 Hz */
    FW_CHECK_EQ_INT(st3m_calls, 0);
    FW_CHECK_NEAR(out.throttle[0], 0.5, 0.01); /* at the reference */
    /* the integral of a zero error and the heading held (the vehicle's own, north) */
    FW_CHECK_NEAR(fw.track.mem.integral[0], 0.0, 1e-3);
    FW_CHECK_NEAR(fw.track.mem.psi, 0.0, 1e-3);
    FW_CHECK_NEAR(last_obs[0], 1.0, 1e-3); /* level, facing north: body x = yaw x */
    FW_CHECK_NEAR(last_obs[5], 1.0, 1e-3);
    /* the reference jumps 2 m north: obs[12] = 0.25 sc10(2), throttle 0.5 + 0.1 obs[12] */
    ref[0] += 2.0f;
    run(30, 1);
    FW_CHECK_NEAR(last_obs[12], 0.25 * 10.0 * tanh(0.2), 0.02);
    FW_CHECK_NEAR(out.throttle[0], 0.5 + 0.1 * 0.25 * 10.0 * tanh(0.2), 0.003);
    /* the integral grows by dt * clip(e, 1) = 0.01 m s per period */
    FW_CHECK(fw.track.mem.integral[0] > 0.02 && fw.track.mem.integral[0] < 0.04);
}

/* The reference moves east at 5 m/s; uplinks arrive at 20 Hz (every 5th): between them the
 * vehicle extrapolates the preview, so v_ref is 5 m/s east without the 10 Hz steps a held
 * reference would give, and the yaw frame turns east (psi -> pi/2). */
static void test_preview_and_heading(void)
{
    start(ST3M_FW_ONBOARD_TRACK);
    run(300, 1);
    send_arm();
    run(100, 1);
    ref_vel[1] = 5.0f;
    run(3000, 5);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    FW_CHECK_NEAR(fw.track.mem.v[1], 5.0, 1e-3);
    FW_CHECK_NEAR(fw.track.mem.v[0], 0.0, 1e-3);
    FW_CHECK_NEAR(fw.track.mem.a[1], 0.0, 1e-2);
    FW_CHECK_NEAR(fw.track.mem.psi, 1.5707963, 1e-3);
    FW_CHECK_NEAR(last_obs[15], 0.1 * 30.0 * tanh(5.0 / 30.0), 1e-3); /* v_ref along yaw x */
    FW_CHECK_NEAR(last_obs[16], 0.0, 1e-3);
}

static void test_st3m_path_unchanged(void)
{
    start(ST3M_FW_ONBOARD_ST3M);
    run(300, 1);
    send_arm();
    run(500, 1);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    FW_CHECK(st3m_calls >= 49u);
    FW_CHECK_EQ_INT(track_calls, 0);
    FW_CHECK_NEAR(out.throttle[0], 0.3, 1e-6);
}

/* A policy output that fails validation is held over (counted), as on the ST3M path. */
static void bad_track(const float *obs, float *act)
{
    int k;
    (void)obs;
    for (k = 0; k < 5; ++k) act[k] = NAN;
}

static void test_rejected_output_holds(void)
{
    st3m_fw_counters_t k;
    start(ST3M_FW_ONBOARD_TRACK);
    run(300, 1);
    send_arm();
    run(200, 1);
    fw.track.policy = bad_track;
    run(100, 1);
    st3m_fw_get_counters(&fw, &k);
    FW_CHECK(k.policy_rejected >= 9u);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    FW_CHECK_NEAR(out.throttle[0], 0.5, 0.01); /* the last good output */
}

int main(void)
{
    test_config_check();
    test_track_flies_on_board();
    test_preview_and_heading();
    test_st3m_path_unchanged();
    test_rejected_output_holds();
    return fw_test_finish("test_fw_onboard_track");
}
