/* The failsafe's vertical speed: the IMU-only estimate (st3m_vz), its PI
 * controller, and the whole device landing a 1-D vehicle with it. Clock
 * stepped by hand, 1 ms ticks. */
#include <math.h>
#include <string.h>

#include "fw_link.h"
#include "fw_test.h"
#include "st3m_fw.h"
#include "st3m_vehicle_config.h"
#include "st3m_vz.h"

#define MS 1000u

static const float q_level[4] = {1.0f, 0.0f, 0.0f, 0.0f};

static st3m_vz_config_t vz_cfg(void)
{
    st3m_vz_config_t c;
    c.cal_tau_s = 5.0f;
    c.cal_min_s = 1.0f;
    c.v_max_m_s = 10.0f;
    c.gap_max_s = 0.05f;
    c.leak_tau_s = 0.0f;
    return c;
}

/* `n` samples of a level vehicle whose accelerometer reads f_z (m/s^2, body z) */
static void feed(st3m_vz_t *e, int n, float f_z, bool at_rest)
{
    float f[3] = {0.0f, 0.0f, 0.0f};
    int i;
    f[2] = f_z;
    for (i = 0; i < n; ++i) {
        st3m_vz_update(e, q_level, f, 0.001f, at_rest);
    }
}

static void test_estimate_known_answers(void)
{
    st3m_vz_t e;
    st3m_vz_config_t c = vz_cfg();
    float bias = 0.12f; /* accelerometer bias along the vertical, m/s^2 */
    st3m_vz_init(&e, &c);
    /* not yet calibrated: nothing is integrated */
    feed(&e, 500, -ST3M_GRAVITY + bias - 2.0f, false);
    FW_CHECK(!e.valid);
    FW_CHECK_NEAR(e.v_m_s, 0.0, 0.0);
    /* 0.9 s at rest: the offset is learnt, not yet valid; 1.0 s: valid */
    feed(&e, 900, -ST3M_GRAVITY + bias, true);
    FW_CHECK(!e.valid);
    FW_CHECK_NEAR(e.offset_m_s2, bias, 1e-4);
    feed(&e, 101, -ST3M_GRAVITY + bias, true);
    FW_CHECK(e.valid);
    /* 1 m/s^2 downwards (the rotors carry 1 m/s^2 less than g) for 1.5 s: v = 1.5 m/s */
    feed(&e, 1500, -ST3M_GRAVITY + bias + 1.0f, false);
    FW_CHECK_NEAR(e.v_m_s, 1.5, 2e-3);
    FW_CHECK_NEAR(e.a_m_s2, 1.0, 1e-4);
    /* 2 m/s^2 upwards for 1 s: v = -0.5 m/s */
    feed(&e, 1000, -ST3M_GRAVITY + bias - 2.0f, false);
    FW_CHECK_NEAR(e.v_m_s, -0.5, 2e-3);
    /* back at rest: zero-velocity update */
    feed(&e, 1, -ST3M_GRAVITY + bias, true);
    FW_CHECK_NEAR(e.v_m_s, 0.0, 0.0);
}

static void test_estimate_rotated(void)
{
    /* pitched 30 deg nose up, at rest: the gravity reading is along the tilted body axes; a_z = 0 */
    st3m_vz_t e;
    st3m_vz_config_t c = vz_cfg();
    float q[4], f[3];
    float th = 0.5235988f;
    int i;
    st3m_quat_from_euler(0.0f, th, 0.0f, q);
    f[0] = ST3M_GRAVITY * sinf(th); /* specific force at rest: -R^T g */
    f[1] = 0.0f;
    f[2] = -ST3M_GRAVITY * cosf(th);
    st3m_vz_init(&e, &c);
    for (i = 0; i < 1500; ++i) {
        st3m_vz_update(&e, q, f, 0.001f, true);
    }
    FW_CHECK(e.valid);
    FW_CHECK_NEAR(e.offset_m_s2, 0.0, 1e-4);
    /* climbing: thrust along the tilted body z of 1.2 g, of which the vertical part is 1.2 g cos(th) */
    f[0] = 0.0f;
    f[2] = -1.2f * ST3M_GRAVITY;
    for (i = 0; i < 1000; ++i) {
        st3m_vz_update(&e, q, f, 0.001f, false);
    }
    FW_CHECK_NEAR(e.v_m_s, (double)(ST3M_GRAVITY - 1.2f * ST3M_GRAVITY * cosf(th)), 2e-3);
}

static void test_estimate_noise_averaged_at_rest(void)
{
    /* a noisy accelerometer (+-0.05 m/s^2 alternating, a worst case of white noise) must not leave the
     * first sample's error in the offset */
    st3m_vz_t e;
    st3m_vz_config_t c = vz_cfg();
    float f[3] = {0.0f, 0.0f, 0.0f};
    int i;
    st3m_vz_init(&e, &c);
    for (i = 0; i < 2000; ++i) {
        f[2] = -ST3M_GRAVITY + ((i & 1) ? -0.05f : 0.05f) + 0.2f;
        st3m_vz_update(&e, q_level, f, 0.001f, true);
    }
    FW_CHECK_NEAR(e.offset_m_s2, 0.2, 1e-3);
}

static void test_estimate_limits(void)
{
    st3m_vz_t e;
    st3m_vz_config_t c = vz_cfg();
    float f[3] = {0.0f, 0.0f, -ST3M_GRAVITY};
    float q_nan[4] = {NAN, 0.0f, 0.0f, 0.0f};
    st3m_vz_init(&e, &c);
    feed(&e, 1200, -ST3M_GRAVITY, true);
    FW_CHECK(e.valid);
    /* free fall (|f| = 0) for 3 s: 29 m/s, clamped at 10 */
    feed(&e, 3000, 0.0f, false);
    FW_CHECK_NEAR(e.v_m_s, 10.0, 1e-6);
    /* a gap in the samples: the integral is lost */
    st3m_vz_update(&e, q_level, f, 0.2f, false);
    FW_CHECK(!e.valid);
    FW_CHECK_NEAR(e.v_m_s, 0.0, 0.0);
    /* it comes back only after a new calibration at rest */
    feed(&e, 500, -ST3M_GRAVITY, true);
    FW_CHECK(!e.valid);
    feed(&e, 600, -ST3M_GRAVITY, true);
    FW_CHECK(e.valid);
    /* non-finite inputs invalidate */
    st3m_vz_update(&e, q_nan, f, 0.001f, false);
    FW_CHECK(!e.valid);
}

static void test_leak_bounds_a_drift(void)
{
    /* documented trade: with a leak an offset error of 0.1 m/s^2 settles at 0.1 * tau; without, it grows */
    st3m_vz_t e;
    st3m_vz_config_t c = vz_cfg();
    c.leak_tau_s = 10.0f;
    st3m_vz_init(&e, &c);
    feed(&e, 1200, -ST3M_GRAVITY, true);
    feed(&e, 60000, -ST3M_GRAVITY + 0.1f, false);
    FW_CHECK_NEAR(e.v_m_s, 1.0, 0.01);
}

static void test_controller(void)
{
    st3m_vzc_t c;
    float u;
    int i;
    st3m_vzc_init(&c, 0.07f, 0.05f, 0.5f, 0.25f, 0.8f);
    /* on the set point: the hover throttle */
    u = st3m_vzc_step(&c, 1.0f, 1.0f, 0.01f);
    FW_CHECK_NEAR(u, 0.5, 1e-7);
    /* sinking 1 m/s too fast: kp e now, the integral grows by ki e dt */
    u = st3m_vzc_step(&c, 1.0f, 2.0f, 0.01f);
    FW_CHECK_NEAR(c.integ, 0.0005, 1e-7);
    FW_CHECK_NEAR(u, 0.5 + 0.07 + 0.0005, 1e-6);
    /* far too slow for long: the output saturates low and the integral stops there */
    for (i = 0; i < 10000; ++i) {
        u = st3m_vzc_step(&c, 1.0f, -5.0f, 0.01f);
    }
    FW_CHECK_NEAR(u, 0.25, 1e-7);
    FW_CHECK_NEAR(c.integ, 0.0005, 1e-7); /* the P term alone saturates: the integral waits */
    /* and answers at once when the error turns (no wind-up to unwind) */
    u = st3m_vzc_step(&c, 1.0f, 2.0f, 0.01f);
    FW_CHECK(u > 0.3f);
    st3m_vzc_reset(&c);
    FW_CHECK_NEAR(st3m_vzc_step(&c, 0.0f, 0.0f, 0.01f), 0.5, 1e-7);
    FW_CHECK_NEAR(st3m_vzc_step(&c, 0.0f, NAN, 0.01f), 0.5, 1e-7); /* bad input: feed-forward */
}

/* ---------------------------------------------------------------- the device on a 1-D plant */

static st3m_fw_t fw;
static st3m_fw_outputs_t out;
static uint32_t now;
static uint16_t seq;

static void send_cmd(float t) { fw_link_command(&fw, &seq, t, now); }

static void send_arm(uint8_t a) { fw_link_arm(&fw, &seq, a, now); }

/* A level vehicle that moves only vertically: thrust = m g (mean throttle / plant hover)^2, first-order
 * motor lag of 30 ms, a gear spring-damper on the ground, an accelerometer bias. NED, z down. */
typedef struct {
    double h;       /* height of the gear above the ground, m */
    double v;       /* vertical speed, down +, m/s */
    double thrust;  /* m/s^2 (per unit mass), lagged */
    double hover;   /* the plant's true hover throttle */
    double bias;    /* accelerometer bias along body z, m/s^2 */
    double f_z;     /* what the accelerometer reads, m/s^2 */
    double touchdown_v;
    int touched;
} plant_t;

static void plant_step(plant_t *p, double throttle_mean, double dt)
{
    double g = (double)ST3M_GRAVITY, t_cmd = g * (throttle_mean / p->hover) * (throttle_mean / p->hover);
    double ground = 0.0, a;
    p->thrust += (t_cmd - p->thrust) * dt / 0.03;
    if (p->h <= 0.0) {
        ground = 9000.0 * (-p->h) - 180.0 * (-p->v); /* 3 points: 3000 N/m, 60 N s/m each, 1 kg */
        if (ground < 0.0) {
            ground = 0.0;
        }
        if (!p->touched) {
            p->touched = 1;
            p->touchdown_v = p->v;
        }
    }
    a = g - p->thrust - ground; /* down + */
    p->v += a * dt;
    p->h -= p->v * dt;
    p->f_z = -(p->thrust + ground) + p->bias;
}

/* the test's ground station: a P loop on the plant's true vertical speed towards v_set (down +) */
static float station(const plant_t *p, double v_set)
{
    return (float)(p->hover * (1.0 + 0.1 * (p->v - v_set)));
}

static void device_tick(plant_t *p, int cmd, float thr)
{
    float f[3] = {0.0f, 0.0f, 0.0f}, w[3] = {0.0f, 0.0f, 0.0f};
    int k;
    now += MS;
    f[2] = (float)p->f_z;
    st3m_fw_imu_sample(&fw, f, w, now);
    if (cmd && now % (10u * MS) == 0u) {
        send_cmd(thr);
    }
    st3m_fw_update(&fw, now, &out);
    for (k = 0; k < 4; ++k) {
        plant_step(p, (double)(out.throttle[0] + out.throttle[1] + out.throttle[2]) / 3.0, 0.00025);
    }
}

static void land_from(double height_m, double plant_hover, double bias)
{
    plant_t p;
    float v_est;
    uint32_t i;
    memset(&p, 0, sizeof p);
    p.hover = plant_hover;
    p.bias = bias;
    p.f_z = -(double)ST3M_GRAVITY + bias;
    now = 5000000u;
    seq = 0;
    FW_CHECK(st3m_fw_init(&fw, NULL, now));
    for (i = 0; i < 2000u; ++i) { /* 2 s on the ground, idle commands: the estimate calibrates */
        device_tick(&p, 1, 0.0f);
    }
    FW_CHECK(st3m_fw_get_vz(&fw, &v_est));
    FW_CHECK_NEAR(v_est, 0.0, 0.0);
    send_arm(1);
    /* the ground station climbs at 2 m/s, then hovers */
    while (p.h < height_m) {
        device_tick(&p, 1, station(&p, -2.0));
    }
    for (i = 0; i < 3000u; ++i) {
        device_tick(&p, 1, station(&p, 0.0));
    }
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    FW_CHECK(st3m_fw_get_vz(&fw, &v_est));
    FW_CHECK_NEAR(v_est, p.v, 0.05);
    /* link lost: hold (0 m/s), descend (1 m/s), touch down, disarm */
    for (i = 0; i < 1000u; ++i) {
        device_tick(&p, 0, 0.0f);
    }
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_HOLD);
    FW_CHECK_NEAR(p.v, 0.0, 0.7); /* a 10 % hover-throttle error settles within the hold */
    p.touched = 0;
    i = 0;
    while (out.state != ST3M_STATE_DISARMED && i++ < 60000u) {
        device_tick(&p, 0, 0.0f);
        if (!p.touched && p.h < 0.5 * height_m && p.h > 0.3) {
            FW_CHECK(fabs(p.v - 1.0) < 0.1); /* steady at the descent rate */
        }
    }
    FW_CHECK(p.touched);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_DISARMED);
    FW_CHECK(p.touchdown_v > 0.8 && p.touchdown_v < 1.2);
    FW_CHECK(p.h > -0.01); /* on its gear */
}

static void test_device_lands_at_the_descent_rate(void)
{
    land_from(10.0, (double)ST3M_VC_HOVER_THROTTLE, 0.0);
    land_from(30.0, 1.1 * (double)ST3M_VC_HOVER_THROTTLE, 0.15); /* 21 % heavier than the trim, a biased IMU */
    land_from(3.0, 0.9 * (double)ST3M_VC_HOVER_THROTTLE, -0.2);
}

static void test_device_without_calibration_flies_open_loop(void)
{
    /* powered on and armed without 1 s at rest: the estimate is not valid, the open-loop throttles fly */
    plant_t p;
    uint32_t i;
    float v_est;
    memset(&p, 0, sizeof p);
    p.hover = (double)ST3M_VC_HOVER_THROTTLE;
    p.f_z = -(double)ST3M_GRAVITY;
    now = 5000000u;
    FW_CHECK(st3m_fw_init(&fw, NULL, now));
    for (i = 0; i < 300u; ++i) {
        device_tick(&p, 1, 0.0f);
    }
    send_arm(1);
    for (i = 0; i < 200u; ++i) {
        device_tick(&p, 1, (float)ST3M_VC_HOVER_THROTTLE);
    }
    FW_CHECK(!st3m_fw_get_vz(&fw, &v_est));
    for (i = 0; i < 1500u; ++i) {
        device_tick(&p, 0, 0.0f);
    }
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_DESCEND);
    FW_CHECK_NEAR(out.throttle[0], ST3M_VC_DESCENT_THROTTLE, 0.02); /* levelling correction only */
}

static void test_failsafe_ahrs_gains(void)
{
    /* in failsafe the attitude runs on the gyro: kp weak, no bias learning; back to normal when armed */
    plant_t p;
    uint32_t i;
    memset(&p, 0, sizeof p);
    p.hover = (double)ST3M_VC_HOVER_THROTTLE;
    p.f_z = -(double)ST3M_GRAVITY;
    now = 5000000u;
    FW_CHECK(st3m_fw_init(&fw, NULL, now));
    for (i = 0; i < 300u; ++i) {
        device_tick(&p, 1, 0.0f);
    }
    FW_CHECK_NEAR(fw.ahrs.kp, ST3M_FW_DEFAULT_AHRS_KP, 0.0);
    send_arm(1);
    for (i = 0; i < 200u; ++i) {
        device_tick(&p, 1, station(&p, 0.0));
    }
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    FW_CHECK_NEAR(fw.ahrs.ki, ST3M_FW_DEFAULT_AHRS_KI, 0.0);
    for (i = 0; i < 150u; ++i) {
        device_tick(&p, 0, 0.0f);
    }
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_HOLD);
    FW_CHECK_NEAR(fw.ahrs.kp, ST3M_FW_FAILSAFE_AHRS_KP, 0.0);
    FW_CHECK_NEAR(fw.ahrs.ki, 0.0, 0.0);
    for (i = 0; i < 300u; ++i) { /* the link is back: recovered to ARMED, normal gains */
        device_tick(&p, 1, station(&p, 0.0));
    }
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    FW_CHECK_NEAR(fw.ahrs.kp, ST3M_FW_DEFAULT_AHRS_KP, 0.0);
    FW_CHECK_NEAR(fw.ahrs.ki, ST3M_FW_DEFAULT_AHRS_KI, 0.0);
}

int main(void)
{
    test_estimate_known_answers();
    test_estimate_rotated();
    test_estimate_noise_averaged_at_rest();
    test_estimate_limits();
    test_leak_bounds_a_drift();
    test_controller();
    test_device_lands_at_the_descent_rate();
    test_device_without_calibration_flies_open_loop();
    test_failsafe_ahrs_gains();
    return fw_test_finish("test_fw_vz");
}
