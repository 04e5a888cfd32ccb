/* On-board mode flown by the dual-loop PID (cfg.onboard_controller = ST3M_FW_ONBOARD_PID) through
 * the real codec: the config check takes it, the mode is available without a policy, the PID's land
 * detector idles the motors on the ground, a reference above climbs, a hover at the reference gives
 * the hover throttle, the uplinked preview is evaluated at the vehicle's time, the link-loss
 * failsafe is today's, and a bad PID config is refused. Clock stepped by hand: 1 ms ticks. */
#include <math.h>
#include <string.h>

#include "fw_test.h"
#include "st3m_fw.h"
#include "st3m_vehicle_config.h"

#define MS 1000u

static st3m_fw_t fw;
static st3m_fw_outputs_t out;
static uint32_t now;
static uint16_t seq;
static float p0[3], ref[3], ref_vel[3];

static void send_msg(const st3m_msg_t *m)
{
    uint8_t frame[ST3M_PROTO_MAX_FRAME];
    size_t n = st3m_encode(m, frame, sizeof frame);
    FW_CHECK(n > 0u);
    st3m_fw_rx(&fw, frame, n, now);
}

/* the vehicle still at p0, measured now; the reference ref moving at ref_vel from now */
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
        m.u.nav_uplink.pos[k] = p0[k];
        m.u.nav_uplink.ref_pos[k] = ref[k];
        m.u.nav_uplink.ref_vel[k] = ref_vel[k];
    }
    m.u.nav_uplink.pos_sigma = 0.02f;
    m.u.nav_uplink.vel_sigma = 0.05f;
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

/* ms 1-ms ticks of a level, still IMU; an uplink every 10 ms when up */
static void run(uint32_t ms, int up)
{
    uint32_t i;
    for (i = 0; i < ms; ++i) {
        const float f[3] = {0.0f, 0.0f, -ST3M_GRAVITY}, w[3] = {0.0f, 0.0f, 0.0f};
        now += MS;
        st3m_fw_imu_sample(&fw, f, w, now);
        if (up && (now / MS) % 10u == 0u) send_uplink();
        st3m_fw_update(&fw, now, &out);
    }
}

/* a PID vehicle at rest at (0, 0, z) m, its reference there too */
static void start(float z)
{
    st3m_fw_config_t c;
    st3m_fw_default_config(&c);
    c.onboard_controller = ST3M_FW_ONBOARD_PID;
    now = 3000000u;
    seq = 0;
    FW_CHECK(st3m_fw_init(&fw, &c, now));
    memset(p0, 0, sizeof p0);
    memset(ref_vel, 0, sizeof ref_vel);
    p0[2] = z;
    memcpy(ref, p0, sizeof ref);
}

static float mean_throttle(void) { return (out.throttle[0] + out.throttle[1] + out.throttle[2]) / 3.0f; }

static void test_config(void)
{
    st3m_fw_config_t c;
    st3m_fw_default_config(&c);
    FW_CHECK_EQ_INT(c.onboard_controller, ST3M_FW_ONBOARD_ST3M);
    c.onboard_controller = ST3M_FW_ONBOARD_PID;
    FW_CHECK_EQ_INT(st3m_fw_config_check(&c), 0);
    c.onboard_controller = ST3M_FW_ONBOARD_TRACK; /* not carried by this build */
    FW_CHECK_EQ_INT(st3m_fw_config_check(&c), ST3M_FW_CONFIG_BAD(onboard_controller));
    /* without a policy: on-board mode only with the PID */
    FW_CHECK(st3m_fw_init(&fw, NULL, 0u));
    FW_CHECK(!st3m_fw_onboard_available(&fw));
    start(-0.1f);
    FW_CHECK(st3m_fw_onboard_available(&fw));
}

static void test_ground_idle_then_climb(void)
{
    st3m_fw_counters_t k;
    start(-0.1f); /* on the gear: the PID's land detector says landed */
    run(300, 1);
    FW_CHECK(st3m_fw_onboard_active(&fw));
    send_arm();
    run(500, 1);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    FW_CHECK_NEAR(mean_throttle(), 0.0, 0.0);
    FW_CHECK_NEAR(out.tilt[0], fw.pid_cfg.idle_tilt_1_rad, 1e-6);
    FW_CHECK_NEAR(out.tilt[1], fw.pid_cfg.idle_tilt_2_rad, 1e-6);
    /* the reference rises at 1 m/s from 0.5 m up: the PID climbs with more than the hover thrust */
    ref[2] = -0.5f;
    ref_vel[2] = -1.0f;
    run(50, 1);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    FW_CHECK(out.throttle[0] > ST3M_VC_HOVER_THROTTLE && out.throttle[1] > ST3M_VC_HOVER_THROTTLE &&
             out.throttle[2] > ST3M_VC_HOVER_THROTTLE);
    /* the preview is evaluated at the vehicle's time: 100 ms after the last uplink (t_ref) the
     * PID's target has risen 9-10 cm (1 m/s, its last period within 10 ms) */
    while ((now / MS) % 10u != 0u) run(1, 0);
    send_uplink();
    run(100, 0);
    FW_CHECK(fw.pid.has_prev);
    FW_CHECK(fw.pid.prev_target[2] <= ref[2] - 0.089f && fw.pid.prev_target[2] >= ref[2] - 0.101f);
    st3m_fw_get_counters(&fw, &k);
    FW_CHECK_EQ_INT(k.policy_rejected, 0);
    FW_CHECK_EQ_INT(k.commands_ok, 0);
}

static void test_hover_at_reference(void)
{
    start(-10.0f);
    run(300, 1);
    send_arm();
    run(1000, 1);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    FW_CHECK_NEAR(mean_throttle(), ST3M_VC_HOVER_THROTTLE, 0.01);
    /* the reference 1 m north: nose down, the front rotor gives less than the rear ones */
    ref[0] = 1.0f;
    run(20, 1);
    FW_CHECK(out.throttle[0] < out.throttle[1] - 0.01f && out.throttle[0] < out.throttle[2] - 0.01f);
}

static void test_stale_estimate_is_link_loss(void)
{
    start(-10.0f);
    run(300, 1);
    send_arm();
    run(500, 1);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    run(ST3M_FW_DEFAULT_ONBOARD_LINK_TIMEOUT_US / MS - 5u, 0);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED); /* the filter bridges the gap */
    run(10, 0);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_HOLD);
    FW_CHECK_NEAR(mean_throttle(), ST3M_VC_HOVER_THROTTLE, 0.05); /* today's failsafe */
    run(400, 1);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    FW_CHECK(st3m_fw_onboard_active(&fw));
    /* the PID started afresh on re-entry: its integrators were cleared */
    FW_CHECK(fabsf(fw.pid.i_pos[2]) < 0.5f);
}

static void test_bad_pid_config_refused(void)
{
    st3m_pid_config_t c;
    start(-0.1f);
    c = fw.pid_cfg;
    c.v_trans_hi_m_s = c.v_trans_lo_m_s - 1.0f;
    FW_CHECK(!st3m_fw_set_pid_config(&fw, &c));
    FW_CHECK(fw.pid_cfg.v_trans_hi_m_s > fw.pid_cfg.v_trans_lo_m_s);
    c = fw.pid_cfg;
    c.pos_z_kp *= 2.0f;
    FW_CHECK(st3m_fw_set_pid_config(&fw, &c));
    FW_CHECK_NEAR(fw.pid_cfg.pos_z_kp, c.pos_z_kp, 0.0);
}

int main(void)
{
    test_config();
    test_ground_idle_then_climb();
    test_hover_at_reference();
    test_stale_estimate_is_link_loss();
    test_bad_pid_config_refused();
    return fw_test_finish("test_fw_onboard_pid");
}
