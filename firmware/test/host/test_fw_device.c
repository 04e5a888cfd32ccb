/* The whole device through the real codec: arming rules, link timeout,
 * hold -> descend -> touchdown, recovery, validation, telemetry cadence.
 * Clock stepped by hand (PX4 failsafe tests' habit): 1 ms loop ticks. */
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
static uint32_t tick;
static uint8_t txbuf[4096];

static void send_msg(const st3m_msg_t *m)
{
    uint8_t frame[ST3M_PROTO_MAX_FRAME];
    size_t n = st3m_encode(m, frame, sizeof frame);
    FW_CHECK(n > 0u);
    st3m_fw_rx(&fw, frame, n, now);
}

static void send_cmd(float t1, float t2, float t3, float mu1, float mu2)
{
    st3m_msg_t m;
    memset(&m, 0, sizeof m);
    m.type = ST3M_MSG_COMMAND;
    m.seq = seq++;
    m.u.command.throttle[0] = t1;
    m.u.command.throttle[1] = t2;
    m.u.command.throttle[2] = t3;
    m.u.command.tilt[0] = mu1;
    m.u.command.tilt[1] = mu2;
    send_msg(&m);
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

/* advance the clock by `ms` 1-ms ticks with IMU samples; commands every 10 ms if cmd */
static void run(uint32_t ms, int cmd, float thr)
{
    uint32_t i;
    for (i = 0; i < ms; ++i) {
        now += MS;
        imu_level();
        if (cmd && ++tick % 10u == 0u) {
            send_cmd(thr, thr, thr, 0.1f, -0.1f);
        }
        st3m_fw_update(&fw, now, &out);
    }
}

static void reset(void)
{
    now = 1000000u;
    seq = 0;
    FW_CHECK(st3m_fw_init(&fw, NULL, now));
    imu_level();
    st3m_fw_update(&fw, now, &out);
    (void)st3m_fw_tx(&fw, txbuf, sizeof txbuf);
}

static void test_disarmed_outputs(void)
{
    reset();
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_DISARMED);
    FW_CHECK_NEAR(out.esc_us[0], 1000.0, 0.0);
    FW_CHECK_NEAR(out.esc_us[2], 1000.0, 0.0);
    FW_CHECK_NEAR(out.servo_us[0], 1500.0, 1e-3); /* hover tilt 0 */
    FW_CHECK_NEAR(out.servo_us[1], 1500.0, 1e-3);
    /* commands while disarmed move nothing */
    run(300, 1, 0.8f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_DISARMED);
    FW_CHECK_NEAR(out.esc_us[1], 1000.0, 0.0);
    FW_CHECK_NEAR(out.servo_us[0], 1500.0, 1e-3);
}

static void test_arming_rules(void)
{
    st3m_fw_counters_t c;
    reset();
    /* no link yet: refused */
    send_arm(1);
    st3m_fw_update(&fw, now, &out);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_DISARMED);
    /* link fresh but throttle not idle: refused */
    run(50, 1, 0.3f);
    send_arm(1);
    st3m_fw_update(&fw, now, &out);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_DISARMED);
    /* idle: accepted */
    run(50, 1, 0.0f);
    send_arm(1);
    st3m_fw_update(&fw, now, &out);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    st3m_fw_get_counters(&fw, &c);
    FW_CHECK_EQ_INT(c.arms_refused, 2);
    /* armed: outputs follow the command */
    run(20, 1, 0.5f);
    FW_CHECK_NEAR(out.esc_us[0], 1500.0, 1e-3);
    FW_CHECK_NEAR(out.tilt[0], 0.1, 1e-6);
    FW_CHECK_NEAR(out.servo_us[0], 1500.0 + 38.197, 1e-2);
    FW_CHECK_NEAR(out.servo_us[1], 1500.0 + 38.197, 1e-2); /* mirrored servo, mirrored command */
    /* disarm: immediate */
    send_arm(0);
    st3m_fw_update(&fw, now, &out);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_DISARMED);
    FW_CHECK_NEAR(out.esc_us[0], 1000.0, 0.0);
    /* an ARM value other than 0/1 is a rejected command */
    send_arm(7);
    st3m_fw_get_counters(&fw, &c);
    FW_CHECK_EQ_INT(c.rejected_commands, 1);
    /* stale link: refused */
    run(150, 0, 0.0f);
    send_arm(1);
    st3m_fw_update(&fw, now, &out);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_DISARMED);
}

static void test_imu_needed_to_arm(void)
{
    reset();
    now += 100u * MS; /* IMU silent for 100 ms */
    send_cmd(0.0f, 0.0f, 0.0f, 0.0f, 0.0f);
    send_arm(1);
    st3m_fw_update(&fw, now, &out);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_DISARMED);
    FW_CHECK(out.flags & ST3M_TLM_FLAG_IMU_FAULT);
}

static void arm_now(void)
{
    run(30, 1, 0.0f);
    send_arm(1);
    st3m_fw_update(&fw, now, &out);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
}

static void test_timeout_hold_descend_touchdown(void)
{
    uint32_t t_last, i;
    reset();
    arm_now();
    run(100, 1, 0.6f);
    now += MS;
    send_cmd(0.6f, 0.6f, 0.6f, 0.1f, -0.1f); /* the last command */
    st3m_fw_update(&fw, now, &out);
    t_last = now;
    for (i = 0; i < 99; ++i) {
        now += MS;
        imu_level();
        st3m_fw_update(&fw, now, &out);
        FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    }
    now += MS;
    imu_level();
    st3m_fw_update(&fw, now, &out);
    FW_CHECK_EQ_INT(now - t_last, 100u * MS);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_HOLD);
    /* hold: hover throttle (level, still IMU: no correction), tilts at hover */
    FW_CHECK_NEAR(out.throttle[0], ST3M_VC_HOVER_THROTTLE, 1e-6);
    FW_CHECK_NEAR(out.throttle[1], ST3M_VC_HOVER_THROTTLE, 1e-6);
    FW_CHECK_NEAR(out.tilt[0], ST3M_VC_HOVER_TILT_RAD, 0.0);
    FW_CHECK_NEAR(out.esc_us[2], 1000.0 + 1000.0 * (double)ST3M_VC_HOVER_THROTTLE, 1e-2);
    /* 1 s later: descend */
    run(999, 0, 0.0f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_HOLD);
    run(1, 0, 0.0f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_DESCEND);
    FW_CHECK_NEAR(out.throttle[0], ST3M_VC_DESCENT_THROTTLE, 1e-6);
    /* still at 1 g but no impact: no touchdown */
    run(1000, 0, 0.0f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_DESCEND);
    /* descending (|f| 0.7 g) then an impact spike (3 g for 30 ms), then still */
    for (i = 0; i < 200; ++i) {
        float f[3] = {0.0f, 0.0f, -0.7f * ST3M_GRAVITY}, w[3] = {0.0f, 0.0f, 0.0f};
        now += MS;
        st3m_fw_imu_sample(&fw, f, w, now);
        st3m_fw_update(&fw, now, &out);
    }
    for (i = 0; i < 30; ++i) {
        float f[3] = {0.0f, 0.0f, -3.0f * ST3M_GRAVITY}, w[3] = {0.0f, 0.0f, 0.0f};
        now += MS;
        st3m_fw_imu_sample(&fw, f, w, now);
        st3m_fw_update(&fw, now, &out);
    }
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_DESCEND);
    run(200, 0, 0.0f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_DESCEND); /* still for < 250 ms + settle */
    FW_CHECK_NEAR(out.throttle[0], ST3M_VC_DESCENT_THROTTLE, 1e-6);
    run(200, 0, 0.0f);
    /* still for 250 ms: the spool-down probe, the throttle cut; on the gear |f| stays at g */
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_DESCEND);
    FW_CHECK_NEAR(out.throttle[0], ST3M_FW_TD_PROBE_THROTTLE_FRAC * ST3M_VC_DESCENT_THROTTLE, 1e-6);
    FW_CHECK_NEAR(out.throttle[2], ST3M_FW_TD_PROBE_THROTTLE_FRAC * ST3M_VC_DESCENT_THROTTLE, 1e-6);
    run(ST3M_FW_TD_PROBE_US / MS, 0, 0.0f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_DISARMED);
    FW_CHECK_NEAR(out.esc_us[0], 1000.0, 0.0);
    /* commands coming back do not re-arm */
    run(500, 1, 0.0f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_DISARMED);
}

/* feed `ms` ticks of a vertical specific force of `g_units` g (no rotation), no commands */
static void run_force(uint32_t ms, float g_units)
{
    uint32_t i;
    for (i = 0; i < ms; ++i) {
        float f[3] = {0.0f, 0.0f, -g_units * ST3M_GRAVITY}, w[3] = {0.0f, 0.0f, 0.0f};
        now += MS;
        st3m_fw_imu_sample(&fw, f, w, now);
        st3m_fw_update(&fw, now, &out);
    }
}

static void test_touchdown_probe_in_the_air(void)
{
    /* an over-g in the descent (a gust) and then a steady descent reads like a touchdown (|f| = g,
     * no rotation); the probe's throttle cut tells them apart: in the air |f| falls */
    uint32_t i;
    reset();
    arm_now();
    run(100, 0, 0.0f);
    run(1000, 0, 0.0f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_DESCEND);
    run_force(30, 2.0f);
    run_force(400, 1.0f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_DESCEND);
    FW_CHECK_NEAR(out.throttle[1], ST3M_FW_TD_PROBE_THROTTLE_FRAC * ST3M_VC_DESCENT_THROTTLE, 1e-6);
    run_force(40, 0.4f); /* thrust cut, nothing else holds the vehicle: |f| drops */
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_DESCEND);
    FW_CHECK_NEAR(out.throttle[1], ST3M_VC_DESCENT_THROTTLE, 1e-6); /* back to the descent */
    /* the impact is forgotten: a long steady descent afterwards never probes or disarms */
    for (i = 0; i < 3000u; ++i) {
        run_force(1, 1.0f);
        FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_DESCEND);
        FW_CHECK_NEAR(out.throttle[1], ST3M_VC_DESCENT_THROTTLE, 1e-6);
    }
}

static void test_impact_before_the_descent_does_not_count(void)
{
    /* an over-g while holding (rotors swinging back to vertical from cruise), then steady flight: the
     * descent must not take it for a touchdown the moment it begins */
    uint32_t i;
    reset();
    arm_now();
    run(100, 0, 0.0f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_HOLD);
    run_force(40, 1.6f);
    run_force(960, 1.0f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_DESCEND);
    for (i = 0; i < 2000u; ++i) {
        run_force(1, 1.0f);
        FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_DESCEND);
        FW_CHECK_NEAR(out.throttle[0], ST3M_VC_DESCENT_THROTTLE, 1e-6); /* no probe either */
    }
}

static void test_impact_just_before_the_descent_does_not_count(void)
{
    /* the same 3 ms before the descent begins: the over-g is still in the low-passed |f| (20 ms) when
     * the detector is re-armed, and must not count as the descent's impact (found by fuzz_core's
     * touchdown invariant: the vehicle disarmed 0.59 s into the descent, at rest the whole time) */
    uint32_t i;
    reset();
    arm_now();
    run(100, 0, 0.0f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_HOLD);
    while ((uint32_t)(now + 4u * MS - fw.fs.state_since_us) < fw.cfg.hold_us) {
        run_force(1, 1.0f);
    }
    run_force(3, 6.0f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_HOLD);
    run_force(1, 1.0f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_DESCEND);
    for (i = 0; i < 2000u; ++i) {
        run_force(1, 1.0f);
        FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_DESCEND);
    }
}

static void test_implausible_imu_sample_rejected(void)
{
    /* finite but absurd components (their squares overflow) would poison the filters for good */
    st3m_fw_counters_t c;
    float f[3] = {3e38f, 3e38f, 3e38f}, w[3] = {0.0f, 0.0f, 0.0f}, w_big[3] = {0.0f, 80.0f, 0.0f};
    float g[3] = {0.0f, 0.0f, -ST3M_GRAVITY};
    reset();
    now += MS;
    st3m_fw_imu_sample(&fw, f, w, now);
    st3m_fw_imu_sample(&fw, g, w_big, now);
    st3m_fw_get_counters(&fw, &c);
    FW_CHECK_EQ_INT(c.imu_rejected, 2);
    FW_CHECK(isfinite(fw.td.f_fast));
    FW_CHECK_NEAR(fw.td.f_fast, ST3M_GRAVITY, 1e-3);
    /* at the range limits a sample is still taken */
    g[2] = -ST3M_FW_IMU_ACCEL_MAX_M_S2;
    st3m_fw_imu_sample(&fw, g, w, now);
    st3m_fw_get_counters(&fw, &c);
    FW_CHECK_EQ_INT(c.imu_rejected, 2);
}

static void test_descend_max_time(void)
{
    reset();
    arm_now();
    run(100, 0, 0.0f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_HOLD);
    run(1000, 0, 0.0f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_DESCEND);
    run(ST3M_VC_DESCEND_MAX_US / MS - 1u, 0, 0.0f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_DESCEND);
    run(1, 0, 0.0f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_DISARMED);
}

static void test_recovery(void)
{
    uint32_t first = 0u, i;
    reset();
    arm_now();
    run(150, 0, 0.0f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_HOLD);
    /* commands resume: the first at `first`; ARMED only once they span 200 ms */
    for (i = 0; i < 400; ++i) {
        now += MS;
        imu_level();
        if (++tick % 10u == 0u) {
            send_cmd(0.5f, 0.5f, 0.5f, 0.0f, 0.0f);
            if (fw.fs.streak_start_us == now) {
                first = now;
            }
        }
        st3m_fw_update(&fw, now, &out);
        if (out.state == ST3M_STATE_ARMED) {
            break;
        }
    }
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    FW_CHECK_EQ_INT(now - first, 200u * MS);
    FW_CHECK_NEAR(out.throttle[0], 0.5, 1e-6);

    /* a rejected command restarts the run */
    run(150, 0, 0.0f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_HOLD);
    run(150, 1, 0.5f);
    send_cmd(NAN, 0.5f, 0.5f, 0.0f, 0.0f);
    run(120, 1, 0.5f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_HOLD);
    run(100, 1, 0.5f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
}

static void test_validation(void)
{
    st3m_fw_counters_t c;
    const float bad[][5] = {
        {NAN, 0.2f, 0.2f, 0.0f, 0.0f},        {0.2f, INFINITY, 0.2f, 0.0f, 0.0f},
        {0.2f, 0.2f, -INFINITY, 0.0f, 0.0f},  {0.2f, 0.2f, 0.2f, NAN, 0.0f},
        {0.2f, 0.2f, 0.2f, 0.0f, INFINITY},   {1.0001f, 0.2f, 0.2f, 0.0f, 0.0f},
        {0.2f, -0.0001f, 0.2f, 0.0f, 0.0f},   {0.2f, 0.2f, 0.2f, 1.6f, 0.0f},
        {0.2f, 0.2f, 0.2f, 0.0f, -1.6f},
    };
    size_t i;
    reset();
    arm_now();
    run(10, 1, 0.3f);
    FW_CHECK_NEAR(out.throttle[0], 0.3, 1e-6);
    for (i = 0; i < sizeof bad / sizeof bad[0]; ++i) {
        send_cmd(bad[i][0], bad[i][1], bad[i][2], bad[i][3], bad[i][4]);
        st3m_fw_update(&fw, now, &out);
        FW_CHECK(out.flags & ST3M_TLM_FLAG_CMD_REJECTED);
        FW_CHECK_NEAR(out.throttle[0], 0.3, 1e-6); /* previous valid command stays */
        FW_CHECK_NEAR(out.throttle[1], 0.3, 1e-6);
        FW_CHECK_NEAR(out.tilt[0], 0.1, 1e-6);
    }
    st3m_fw_get_counters(&fw, &c);
    FW_CHECK_EQ_INT(c.rejected_commands, sizeof bad / sizeof bad[0]);
    /* edges are valid */
    send_cmd(0.0f, 1.0f, 0.5f, ST3M_VC_TILT_MAX_RAD, ST3M_VC_TILT_MIN_RAD);
    st3m_fw_update(&fw, now, &out);
    FW_CHECK(!(out.flags & ST3M_TLM_FLAG_CMD_REJECTED));
    FW_CHECK_NEAR(out.esc_us[1], 2000.0, 1e-3);
    FW_CHECK(out.servo_us[0] <= 2100.0f && out.servo_us[1] <= 2100.0f);
    /* rejected commands alone do not keep the link alive */
    {
        uint32_t i2;
        for (i2 = 0; i2 < 12; ++i2) {
            run(10, 0, 0.0f);
            send_cmd(NAN, 0.0f, 0.0f, 0.0f, 0.0f);
        }
        st3m_fw_update(&fw, now, &out);
        FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_HOLD);
    }
}

static void test_telemetry_cadence(void)
{
    st3m_parser_t p;
    st3m_msg_t m;
    size_t n, i;
    int telem = 0, status = 0;
    uint32_t last_t = 0;
    int monotonic = 1;
    reset();
    st3m_parser_init(&p);
    arm_now();
    (void)st3m_fw_tx(&fw, txbuf, sizeof txbuf);
    for (i = 0; i < 1000; ++i) {
        run(1, 1, 0.2f);
        n = st3m_fw_tx(&fw, txbuf, sizeof txbuf);
        {
            size_t j;
            for (j = 0; j < n; ++j) {
                if (st3m_parser_feed(&p, txbuf[j], &m) == ST3M_PARSE_MESSAGE) {
                    if (m.type == ST3M_MSG_TELEMETRY) {
                        telem++;
                        if (telem > 1 && m.u.telemetry.time_us - last_t != 10u * MS) {
                            monotonic = 0;
                        }
                        last_t = m.u.telemetry.time_us;
                        FW_CHECK_EQ_INT(m.u.telemetry.state, ST3M_STATE_ARMED);
                        FW_CHECK_NEAR(m.u.telemetry.accel[2], -ST3M_GRAVITY, 1e-5);
                        FW_CHECK_NEAR(m.u.telemetry.quat[0], 1.0, 1e-5);
                        FW_CHECK_EQ_INT(m.u.telemetry.last_cmd_seq, (uint16_t)(seq - 1u));
                    } else if (m.type == ST3M_MSG_STATUS) {
                        status++;
                        FW_CHECK(m.u.status.frames_ok > 0u);
                    }
                }
            }
        }
    }
    FW_CHECK_EQ_INT(telem, 100);
    FW_CHECK_EQ_INT(status, 1);
    FW_CHECK(monotonic);
    FW_CHECK_EQ_INT(p.counters.crc_errors + st3m_parser_framing_errors(&p), 0);
}

static void test_garbage_and_counters(void)
{
    st3m_fw_counters_t c;
    uint8_t junk[64];
    size_t i;
    reset();
    for (i = 0; i < sizeof junk; ++i) {
        junk[i] = (uint8_t)(i * 37u + 1u);
    }
    junk[20] = 0x00;
    st3m_fw_rx(&fw, junk, sizeof junk, now);
    junk[0] = 0x00;
    st3m_fw_rx(&fw, junk, 1, now);
    send_cmd(0.0f, 0.0f, 0.0f, 0.0f, 0.0f); /* a good frame right after garbage */
    st3m_fw_get_counters(&fw, &c);
    FW_CHECK_EQ_INT(c.commands_ok, 1);
    FW_CHECK(c.framing_errors + c.parser.crc_errors >= 1u);
    FW_CHECK_EQ_INT(c.parser.frames_ok, 1);
}

static uint32_t fake_obs_calls;
static size_t fake_obs(const st3m_fw_obs_input_t *in, float *obs, size_t cap, void *ctx)
{
    (void)ctx;
    fake_obs_calls++;
    if (cap < 4u) {
        return 0u;
    }
    obs[0] = in->quat[0];
    obs[1] = in->hover_throttle;
    obs[2] = (float)in->since_link_loss_us;
    obs[3] = in->last_command[0];
    return 4u;
}
static void fake_policy(const float *obs, float *act)
{
    act[0] = 0.61f;
    act[1] = obs[1];
    act[2] = obs[3] > 0.0f ? 0.62f : NAN; /* NaN when the last command was idle */
    act[3] = 0.2f;
    act[4] = -0.2f;
}

static void test_policy_fallback(void)
{
    st3m_fw_config_t c;
    st3m_fw_counters_t k;
    st3m_fw_default_config(&c);
    c.policy_fallback = 1u;
    now = 5000000u;
    FW_CHECK(st3m_fw_init(&fw, &c, now));
    st3m_fw_set_policy(&fw, fake_obs, fake_policy, NULL);
    imu_level();
    arm_now();
    FW_CHECK_EQ_INT(fake_obs_calls, 0); /* not used while the link is up */
    run(30, 1, 0.4f);
    run(100, 0, 0.0f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_HOLD);
    FW_CHECK(fake_obs_calls > 0u);
    FW_CHECK_NEAR(out.throttle[0], 0.61, 1e-6);
    FW_CHECK_NEAR(out.throttle[1], ST3M_VC_HOVER_THROTTLE, 1e-6);
    FW_CHECK_NEAR(out.throttle[2], 0.62, 1e-6);
    FW_CHECK_NEAR(out.tilt[0], 0.2, 1e-6);
    /* an IMU dropout in the hold: the policy would steer on a frozen attitude, the levelling loop
     * takes over (its corrections off without the IMU) until samples return */
    {
        uint32_t calls = fake_obs_calls;
        now += 30u * MS;
        st3m_fw_update(&fw, now, &out);
        FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_HOLD);
        FW_CHECK(out.flags & ST3M_TLM_FLAG_IMU_FAULT);
        FW_CHECK_EQ_INT(fake_obs_calls, calls);
        FW_CHECK_NEAR(out.throttle[0], ST3M_VC_HOVER_THROTTLE, 1e-6);
        FW_CHECK_NEAR(out.throttle[2], ST3M_VC_HOVER_THROTTLE, 1e-6);
        run(1, 0, 0.0f);
        FW_CHECK_NEAR(out.throttle[0], 0.61, 1e-6);
    }
    /* the descent phase is the attitude loop's */
    run(1000, 0, 0.0f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_DESCEND);
    FW_CHECK_NEAR(out.throttle[0], ST3M_VC_DESCENT_THROTTLE, 1e-6);

    /* invalid policy output falls back to the attitude loop */
    now = 9000000u;
    FW_CHECK(st3m_fw_init(&fw, &c, now));
    st3m_fw_set_policy(&fw, fake_obs, fake_policy, NULL);
    imu_level();
    arm_now(); /* last command idle -> policy emits NaN */
    run(100, 0, 0.0f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_HOLD);
    FW_CHECK_NEAR(out.throttle[0], ST3M_VC_HOVER_THROTTLE, 1e-6);
    st3m_fw_get_counters(&fw, &k);
    FW_CHECK(k.policy_rejected > 0u);

    /* off by default: the hooks are ignored */
    now = 12000000u;
    FW_CHECK(st3m_fw_init(&fw, NULL, now));
    st3m_fw_set_policy(&fw, fake_obs, fake_policy, NULL);
    imu_level();
    fake_obs_calls = 0;
    arm_now();
    run(30, 1, 0.4f);
    run(100, 0, 0.0f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_HOLD);
    FW_CHECK_EQ_INT(fake_obs_calls, 0);
}

static void test_clock_wrap(void)
{
    /* micros() wraps every 71.6 min: timeouts still hold across the wrap */
    now = 0xFFFFFFFFu - 50u * MS;
    FW_CHECK(st3m_fw_init(&fw, NULL, now));
    imu_level();
    arm_now();
    run(60, 1, 0.2f);
    FW_CHECK(now < 0x10000000u); /* wrapped */
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    run(100, 0, 0.0f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_HOLD);

    /* a command older than the wrap period must not read fresh again when the clock comes round:
     * disarmed on the ground for 71.6 min, an ARM in that window would otherwise be taken */
    reset();
    run(30, 1, 0.0f);
    now += 200u * MS; /* the link goes quiet */
    st3m_fw_update(&fw, now, &out);
    now += 0xFFFFFFFFu - 190u * MS + 1u; /* 2^32 us + 10..19 ms after the last command: aliases fresh */
    imu_level();
    st3m_fw_update(&fw, now, &out);
    send_arm(1);
    st3m_fw_update(&fw, now, &out);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_DISARMED);
    now += 10u * MS;
    run(20, 0, 0.0f);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_DISARMED);
}

int main(void)
{
    test_disarmed_outputs();
    test_arming_rules();
    test_imu_needed_to_arm();
    test_timeout_hold_descend_touchdown();
    test_touchdown_probe_in_the_air();
    test_impact_before_the_descent_does_not_count();
    test_impact_just_before_the_descent_does_not_count();
    test_implausible_imu_sample_rejected();
    test_descend_max_time();
    test_recovery();
    test_validation();
    test_telemetry_cadence();
    test_garbage_and_counters();
    test_policy_fallback();
    test_clock_wrap();
    return fw_test_finish("test_fw_device");
}
