/* On-board mode (st3m_onboard.h, SPEC.md section 9) through the real codec:
 * mode entry by NAV_UPLINK, the policy at 100 Hz, the position propagated by
 * the IMU between uplinks and fused at its true (old) measurement time, a
 * stale estimate -> the link-loss failsafe, bad uplinks refused, a COMMAND
 * back to ground mode, the reference preview and the heading frame.
 * Clock stepped by hand: 1 ms loop ticks, IMU at 1 kHz. */
#include <math.h>
#include <string.h>

#include "fw_test.h"
#include "st3m_fw.h"
#include "st3m_obs.h"
#include "st3m_vehicle_config.h"

#define MS 1000u

static st3m_fw_t fw;
static st3m_fw_outputs_t out;
static uint32_t now;
static uint16_t seq;
static uint32_t policy_calls;
static float last_obs[ST3M_OBS_DIM];

/* A policy whose output says what it saw: throttle 0.5 + 0.1 * obs[12] (delta_p north, scaled). */
static void fake_policy(const float *obs, float *act)
{
    int k;
    policy_calls++;
    for (k = 0; k < ST3M_OBS_DIM; ++k) last_obs[k] = obs[k];
    act[0] = act[1] = act[2] = 0.5f + 0.1f * obs[12];
    act[3] = act[4] = ST3M_VC_HOVER_TILT_RAD;
}

static void send_msg(const st3m_msg_t *m)
{
    uint8_t frame[ST3M_PROTO_MAX_FRAME];
    size_t n = st3m_encode(m, frame, sizeof frame);
    FW_CHECK(n > 0u);
    st3m_fw_rx(&fw, frame, n, now);
}

/* An uplink: the vehicle at p with velocity v measured at t_meas, the reference ref (still), yaw psi. */
static void send_uplink_meas(const float p[3], const float v[3], uint32_t t_meas, const float ref[3],
                             float psi)
{
    st3m_msg_t m;
    int k;
    memset(&m, 0, sizeof m);
    m.type = ST3M_MSG_NAV_UPLINK;
    m.seq = seq++;
    m.u.nav_uplink.t_meas_us = t_meas;
    m.u.nav_uplink.t_ref_us = now;
    for (k = 0; k < 3; ++k) {
        m.u.nav_uplink.pos[k] = p[k];
        m.u.nav_uplink.vel[k] = v[k];
        m.u.nav_uplink.ref_pos[k] = ref[k];
    }
    m.u.nav_uplink.pos_sigma = 0.02f;
    m.u.nav_uplink.vel_sigma = 0.05f;
    m.u.nav_uplink.ref_yaw = psi;
    send_msg(&m);
}

/* An uplink measured age_us ago. */
static void send_uplink(const float p[3], const float v[3], uint32_t age_us, const float ref[3], float psi)
{
    send_uplink_meas(p, v, now - age_us, ref, psi);
}

static void send_arm(uint8_t a)
{
    st3m_msg_t m;
    memset(&m, 0, sizeof m);
    m.type = ST3M_MSG_ARM;
    m.seq = seq++;
    m.u.arm.arm = a;
    send_msg(&m);
}

static void imu_level(void)
{
    float f[3] = {0.0f, 0.0f, -ST3M_GRAVITY}, w[3] = {0.0f, 0.0f, 0.0f};
    st3m_fw_imu_sample(&fw, f, w, now);
}

/* ms 1-ms ticks; an uplink every 10 ms when up: the vehicle moving at v from p0 (at time t0),
 * each sample age_us old. */
static const float zero3[3] = {0.0f, 0.0f, 0.0f};
static float p0[3], vel[3], ref[3];
static uint32_t t0_us, age_us;
static void run(uint32_t ms, int up)
{
    uint32_t i;
    for (i = 0; i < ms; ++i) {
        now += MS;
        imu_level();
        if (up && (now / MS) % 10u == 0u) {
            float p[3];
            const float t = (float)(uint32_t)(now - age_us - t0_us) * 1e-6f;
            int k;
            for (k = 0; k < 3; ++k) p[k] = p0[k] + vel[k] * t;
            send_uplink(p, vel, age_us, ref, 0.0f);
        }
        st3m_fw_update(&fw, now, &out);
    }
}

static void start(int with_policy)
{
    now = 3000000u;
    seq = 0;
    policy_calls = 0;
    FW_CHECK(st3m_fw_init(&fw, NULL, now));
    if (with_policy) st3m_fw_set_policy(&fw, st3m_obs_fw_fn, fake_policy, NULL);
    memcpy(p0, zero3, sizeof p0);
    p0[2] = -0.1f;
    memcpy(vel, zero3, sizeof vel);
    memcpy(ref, p0, sizeof ref);
    t0_us = now;
    age_us = 0u;
}

static void test_entry_and_rate(void)
{
    st3m_fw_counters_t k;
    uint32_t calls;
    start(1);
    FW_CHECK(st3m_fw_onboard_available(&fw));
    FW_CHECK(!st3m_fw_onboard_active(&fw));
    run(300, 1); /* uplinks select the mode and keep the link fresh: ARM is taken */
    FW_CHECK(st3m_fw_onboard_active(&fw));
    send_arm(1);
    st3m_fw_update(&fw, now, &out);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    FW_CHECK_EQ_INT(fw.last_cmd_seq, seq - 2u); /* TELEMETRY acknowledges the last uplink */
    calls = policy_calls;
    run(1000, 1);
    /* 100 Hz on a 1 kHz loop: 100 calls per second, output held in between */
    FW_CHECK(policy_calls - calls >= 99u && policy_calls - calls <= 101u);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    FW_CHECK_NEAR(out.throttle[0], 0.5, 0.01); /* at the target: delta_p = 0 */
    st3m_fw_get_counters(&fw, &k);
    FW_CHECK(k.uplinks_ok >= 120u);
    FW_CHECK_EQ_INT(k.uplinks_rejected, 0);
    FW_CHECK_EQ_INT(k.commands_ok, 0);
}

static void test_unavailable_without_policy(void)
{
    st3m_fw_counters_t k;
    start(0);
    FW_CHECK(!st3m_fw_onboard_available(&fw));
    run(300, 1);
    FW_CHECK(!st3m_fw_onboard_active(&fw));
    st3m_fw_get_counters(&fw, &k);
    FW_CHECK_EQ_INT(k.uplinks_ok, 0);
    FW_CHECK(k.uplinks_rejected >= 29u);
    FW_CHECK(out.flags & ST3M_TLM_FLAG_CMD_REJECTED);
    send_arm(1);
    st3m_fw_update(&fw, now, &out);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_DISARMED);
    FW_CHECK_EQ_INT((out.flags & ST3M_TLM_ARM_REFUSAL_MASK) >> ST3M_TLM_ARM_REFUSAL_SHIFT,
                    ST3M_ARM_REFUSED_LINK_STALE);
}

/* The vehicle moves north at 2 m/s (level, unaccelerated); its samples are 150 ms old when they
 * arrive. The filter fuses each at its measurement time and the IMU carries it to now; the same
 * samples taken as current would leave it 0.3 m behind. */
static void test_propagation_with_old_samples(void)
{
    st3m_nav_output_t o;
    float truth;
    start(1);
    vel[0] = 2.0f;
    age_us = 150000u;
    run(3000, 1);
    st3m_nav_output(&fw.onboard.nav, &o);
    truth = p0[0] + vel[0] * (float)(uint32_t)(now - t0_us) * 1e-6f;
    FW_CHECK(fw.onboard.nav.pos_valid);
    FW_CHECK_NEAR(o.p[0], truth, 0.05);
    FW_CHECK_NEAR(o.v[0], 2.0, 0.05);
    /* 80 ms without uplinks (less than the 100 ms link timeout): the IMU propagates */
    run(80, 0);
    st3m_nav_output(&fw.onboard.nav, &o);
    truth = p0[0] + vel[0] * (float)(uint32_t)(now - t0_us) * 1e-6f;
    FW_CHECK_NEAR(o.p[0], truth, 0.05);
    /* only samples measured before the filter started are late */
    /* only samples measured before the filter started are late; none is dropped for a full queue */
    FW_CHECK(fw.onboard.nav.n_late <= 30u && fw.onboard.nav.n_full == 0u);
    FW_CHECK(fw.onboard.nav.n_fused_pos >= 150u && fw.onboard.nav.n_rej_pos == 0u);
}

static void test_stale_estimate_is_link_loss(void)
{
    start(1);
    run(300, 1);
    send_arm(1);
    run(500, 1);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    run(ST3M_FW_DEFAULT_ONBOARD_LINK_TIMEOUT_US / MS - 5u, 0);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED); /* within the on-board timeout: still on board */
    run(10, 0);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_HOLD);
    FW_CHECK_NEAR(out.throttle[0], ST3M_VC_HOVER_THROTTLE, 0.05); /* today's failsafe, not the policy */
    /* uplinks again for the recovery time: back to ARMED, on board */
    run(400, 1);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    FW_CHECK(st3m_fw_onboard_active(&fw));
}

/* The ground repeats its last sample when it has no fresh one (a position source that stopped):
 * those repeats keep the radio busy but must not keep the link alive, or the vehicle would fly on
 * IMU dead reckoning for ever. */
static void test_repeated_sample_is_link_loss(void)
{
    uint32_t i, t_meas;
    start(1);
    run(300, 1);
    send_arm(1);
    run(500, 1);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    t_meas = now;
    for (i = 0; i < ST3M_FW_DEFAULT_ONBOARD_LINK_TIMEOUT_US / MS + 20u; ++i) {
        now += MS;
        imu_level();
        if (i % 10u == 0u) send_uplink_meas(p0, vel, t_meas, ref, 0.0f);
        st3m_fw_update(&fw, now, &out);
        if (i + 10u < ST3M_FW_DEFAULT_ONBOARD_LINK_TIMEOUT_US / MS) FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    }
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_HOLD);
    FW_CHECK(fw.onboard.uplinks_ok > 50u); /* every repeat was accepted, none refreshed the link */
}

/* A lossy radio: uplinks with gaps of up to 400 ms keep the on-board mode ARMED (the estimate
 * is propagated by the IMU), where the ground mode's 100 ms would have failed safe; and after a
 * real loss, uplinks 150 ms apart recover it (the ground mode's 50 ms gap limit never would). */
static void test_lossy_radio_on_board(void)
{
    static const uint32_t gaps_ms[] = {30u, 120u, 250u, 60u, 400u, 10u, 180u, 90u, 300u, 20u};
    uint32_t i;
    start(1);
    run(300, 1);
    send_arm(1);
    run(300, 1);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    for (i = 0; i < sizeof gaps_ms / sizeof gaps_ms[0]; ++i) {
        run(gaps_ms[i], 0);
        FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
        send_uplink(p0, vel, 0u, ref, 0.0f);
        run(1, 0);
    }
    FW_CHECK(st3m_fw_onboard_active(&fw));
    FW_CHECK(fw.onboard.nav.pos_valid);
    run(ST3M_FW_DEFAULT_ONBOARD_LINK_TIMEOUT_US / MS + 10u, 0);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_HOLD);
    for (i = 0; i < 5u && out.state != ST3M_STATE_ARMED; ++i) {
        run(150, 0);
        send_uplink(p0, vel, 0u, ref, 0.0f);
        run(1, 0);
    }
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    FW_CHECK(st3m_fw_onboard_active(&fw));
}

static void test_bad_uplinks_refused(void)
{
    st3m_msg_t m;
    st3m_fw_counters_t k0, k1;
    float keep[3];
    int i;
    start(1);
    run(300, 1);
    send_arm(1);
    run(300, 1);
    memcpy(keep, fw.onboard.up.ref_pos, sizeof keep);
    st3m_fw_get_counters(&fw, &k0);
    for (i = 0; i < 6; ++i) {
        memset(&m, 0, sizeof m);
        m.type = ST3M_MSG_NAV_UPLINK;
        m.seq = seq++;
        m.u.nav_uplink.t_meas_us = now;
        m.u.nav_uplink.t_ref_us = now;
        m.u.nav_uplink.pos_sigma = 0.02f;
        m.u.nav_uplink.vel_sigma = 0.05f;
        m.u.nav_uplink.ref_pos[0] = 50.0f;
        switch (i) {
        case 0: m.u.nav_uplink.pos[1] = NAN; break;
        case 1: m.u.nav_uplink.ref_pos[2] = INFINITY; break;
        case 2: m.u.nav_uplink.pos_sigma = 0.0f; break;
        case 3: m.u.nav_uplink.vel_sigma = NAN; break;
        case 4: m.u.nav_uplink.vel[0] = 1e6f; break;
        default: m.u.nav_uplink.ref_yaw = NAN; break;
        }
        send_msg(&m);
        FW_CHECK(fw.flags & ST3M_TLM_FLAG_CMD_REJECTED);
    }
    st3m_fw_get_counters(&fw, &k1);
    FW_CHECK_EQ_INT(k1.uplinks_rejected - k0.uplinks_rejected, 6);
    FW_CHECK_EQ_INT(k1.rejected_commands - k0.rejected_commands, 6);
    FW_CHECK_EQ_INT(k1.uplinks_ok, k0.uplinks_ok);
    FW_CHECK(memcmp(keep, fw.onboard.up.ref_pos, sizeof keep) == 0); /* the reference is not taken */
    FW_CHECK(fw.onboard.nav.n_bad_input == 0u);
    /* bad uplinks do not keep the link up */
    for (i = 0; i < (int)(ST3M_FW_DEFAULT_ONBOARD_LINK_TIMEOUT_US / MS) + 50; ++i) {
        now += MS;
        imu_level();
        if (i % 10 == 0) send_msg(&m);
        st3m_fw_update(&fw, now, &out);
    }
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_HOLD);
}

static void test_command_returns_to_ground_mode(void)
{
    st3m_msg_t m;
    start(1);
    run(300, 1);
    FW_CHECK(st3m_fw_onboard_active(&fw));
    memset(&m, 0, sizeof m);
    m.type = ST3M_MSG_COMMAND;
    m.seq = seq++;
    m.u.command.tilt[0] = m.u.command.tilt[1] = ST3M_VC_HOVER_TILT_RAD;
    send_msg(&m);
    FW_CHECK(!st3m_fw_onboard_active(&fw));
    send_arm(1);
    st3m_fw_update(&fw, now, &out);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    FW_CHECK_NEAR(out.throttle[0], 0.0, 1e-9); /* the COMMAND flies, not the policy */
}

/* The preview at the vehicle's time, and the heading frame of the observation. */
static void test_reference_and_heading(void)
{
    st3m_nav_uplink_t *u = &fw.onboard.up;
    float p[3], v[3], q[4], vb[3], dp[3];
    const st3m_onboard_damping_t none = {0.0f, 0.0f, 0.0f};
    const double h = sqrt(0.5);
    start(1);
    run(1000, 1); /* at rest at p0, the reference p0 */
    u->t_ref_us = now - 100000u;
    u->ref_pos[0] = 1.0f;
    u->ref_pos[1] = 2.0f;
    u->ref_pos[2] = 3.0f;
    u->ref_vel[0] = 1.0f;
    u->ref_vel[1] = 0.0f;
    u->ref_vel[2] = 0.0f;
    u->ref_acc[0] = 0.0f;
    u->ref_acc[1] = 2.0f;
    u->ref_acc[2] = 0.0f;
    st3m_onboard_reference(&fw.onboard, now, p, v);
    FW_CHECK_NEAR(p[0], 1.1, 1e-5);
    FW_CHECK_NEAR(p[1], 2.01, 1e-5);
    FW_CHECK_NEAR(p[2], 3.0, 1e-6);
    FW_CHECK_NEAR(v[1], 0.2, 1e-5);
    u->t_ref_us = now - 2000000u; /* a 2 s old reference is extrapolated 0.5 s at most */
    st3m_onboard_reference(&fw.onboard, now, p, v);
    FW_CHECK_NEAR(p[0], 1.5, 1e-5);
    u->t_ref_us = now + 5000u; /* from the future (clock skew): no extrapolation */
    st3m_onboard_reference(&fw.onboard, now, p, v);
    FW_CHECK_NEAR(p[0], 1.0, 1e-6);
    /* target 1 m north of the vehicle seen from the frame turned 90 deg: 1 m to its left */
    u->t_ref_us = now;
    u->ref_pos[0] = p0[0] + 1.0f;
    u->ref_pos[1] = p0[1];
    u->ref_pos[2] = p0[2];
    u->ref_vel[0] = u->ref_acc[1] = 0.0f;
    u->ref_yaw = (float)(0.5 * 3.14159265358979);
    st3m_onboard_observe(&fw.onboard, now, &none, q, vb, dp);
    FW_CHECK_NEAR(dp[0], 0.0, 0.02);
    FW_CHECK_NEAR(dp[1], -1.0, 0.02);
    FW_CHECK_NEAR(dp[2], 0.0, 0.02);
    FW_CHECK_NEAR(q[0], h, 0.01);
    FW_CHECK_NEAR(q[3], -h, 0.01);
    /* damping: a target moving north at 1 m/s and a vehicle at rest shift it 1.5 s * 1 m/s */
    {
        const st3m_onboard_damping_t d = {1.5f, 1.5f, 2.0f};
        u->ref_yaw = 0.0f;
        u->ref_vel[0] = 1.0f;
        st3m_onboard_observe(&fw.onboard, now, &d, q, vb, dp);
        FW_CHECK_NEAR(dp[0], 2.5, 0.02);
        u->ref_vel[0] = 10.0f; /* clipped at 2 m */
        st3m_onboard_observe(&fw.onboard, now, &d, q, vb, dp);
        FW_CHECK_NEAR(dp[0], 3.0, 0.02);
    }
}

/* Uplinks that begin in the air (the vehicle under thrust in ground mode) before the filter has a
 * position: the level hold flies, not the idle output of a vehicle on its gear. */
static void test_uplinks_from_the_air_never_idle(void)
{
    st3m_msg_t m;
    int i;
    start(1);
    run(300, 0); /* the IMU settles, no uplink */
    memset(&m, 0, sizeof m);
    m.type = ST3M_MSG_COMMAND;
    m.u.command.tilt[0] = m.u.command.tilt[1] = ST3M_VC_HOVER_TILT_RAD;
    m.seq = seq++;
    send_msg(&m);
    send_arm(1); /* armed at idle, then the ground's COMMANDs lift it */
    st3m_fw_update(&fw, now, &out);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    m.u.command.throttle[0] = m.u.command.throttle[1] = m.u.command.throttle[2] = 0.6f;
    for (i = 0; i < 50; ++i) {
        now += MS;
        imu_level();
        if (i % 10 == 0) {
            m.seq = seq++;
            send_msg(&m);
        }
        st3m_fw_update(&fw, now, &out);
    }
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    FW_CHECK_NEAR(out.throttle[0], 0.6, 1e-6);
    now += MS;
    imu_level();
    send_uplink(p0, zero3, 0u, ref, 0.0f);
    st3m_fw_update(&fw, now, &out);
    FW_CHECK(st3m_fw_onboard_active(&fw));
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    FW_CHECK(out.throttle[0] > 0.2f && out.throttle[1] > 0.2f && out.throttle[2] > 0.2f);
}

int main(void)
{
    test_entry_and_rate();
    test_unavailable_without_policy();
    test_propagation_with_old_samples();
    test_stale_estimate_is_link_loss();
    test_repeated_sample_is_link_loss();
    test_lossy_radio_on_board();
    test_bad_uplinks_refused();
    test_command_returns_to_ground_mode();
    test_reference_and_heading();
    test_uplinks_from_the_air_never_idle();
    return fw_test_finish("test_fw_onboard");
}
