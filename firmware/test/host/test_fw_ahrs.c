/* Mahony AHRS: known answers (static attitudes, pure rotations, sustained
 * acceleration, alignment, recovery) and bad input. */
#include <math.h>

#include "fw_test.h"
#include "st3m_ahrs.h"

#define G ST3M_GRAVITY
#define DEG 0.017453292519943295
#define KP 0.3f  /* ST3M_FW_DEFAULT_AHRS_KP */
#define KI 0.02f /* ST3M_FW_DEFAULT_AHRS_KI */

static void accel_for(float roll, float pitch, float f[3])
{
    /* specific force at rest = -g * (body-frame "down") = -g * third row of R */
    f[0] = G * sinf(pitch);
    f[1] = -G * sinf(roll) * cosf(pitch);
    f[2] = -G * cosf(roll) * cosf(pitch);
}

static void test_static(float roll, float pitch)
{
    st3m_ahrs_t a;
    float f[3], w[3] = {0.0f, 0.0f, 0.0f};
    float r, p, y;
    int i;
    accel_for(roll, pitch, f);
    st3m_ahrs_init(&a, 1.0f, 0.0f);
    FW_CHECK(st3m_ahrs_update(&a, f, w, 0.0f));
    FW_CHECK(a.initialised);
    st3m_ahrs_euler(&a, &r, &p, &y);
    FW_CHECK_NEAR(r, roll, 1e-4);
    FW_CHECK_NEAR(p, pitch, 1e-4);
    FW_CHECK_NEAR(y, 0.0, 1e-5);
    for (i = 0; i < 1000; ++i) {
        FW_CHECK(st3m_ahrs_update(&a, f, w, 0.001f));
    }
    st3m_ahrs_euler(&a, &r, &p, &y);
    FW_CHECK_NEAR(r, roll, 1e-4);
    FW_CHECK_NEAR(p, pitch, 1e-4);
}

static void test_converges(void)
{
    /* initialised level, then the vehicle reads a 0.3 rad roll / -0.2 rad pitch */
    st3m_ahrs_t a;
    float level[3], f[3], w[3] = {0.0f, 0.0f, 0.0f};
    float r, p, y;
    int i;
    accel_for(0.0f, 0.0f, level);
    accel_for(0.3f, -0.2f, f);
    st3m_ahrs_init(&a, 2.0f, 0.0f);
    st3m_ahrs_update(&a, level, w, 0.0f);
    for (i = 0; i < 5000; ++i) { /* 5 s at 1 kHz, kp = 2: e^-10 */
        st3m_ahrs_update(&a, f, w, 0.001f);
    }
    st3m_ahrs_euler(&a, &r, &p, &y);
    FW_CHECK_NEAR(r, 0.3, 2e-3);
    FW_CHECK_NEAR(p, -0.2, 2e-3);
}

static void test_yaw_rotation(void)
{
    /* level, 1 rad/s about body z for 1 s: yaw 1 rad, roll/pitch unchanged */
    st3m_ahrs_t a;
    float f[3], w[3] = {0.0f, 0.0f, 1.0f};
    float r, p, y;
    int i;
    accel_for(0.0f, 0.0f, f);
    st3m_ahrs_init(&a, 1.0f, 0.0f);
    st3m_ahrs_update(&a, f, w, 0.0f);
    for (i = 0; i < 1000; ++i) {
        st3m_ahrs_update(&a, f, w, 0.001f);
    }
    st3m_ahrs_euler(&a, &r, &p, &y);
    FW_CHECK_NEAR(y, 1.0, 1e-3);
    FW_CHECK_NEAR(r, 0.0, 1e-4);
    FW_CHECK_NEAR(p, 0.0, 1e-4);
    FW_CHECK_NEAR(a.q[0] * a.q[0] + a.q[1] * a.q[1] + a.q[2] * a.q[2] + a.q[3] * a.q[3], 1.0, 1e-5);
}

static void test_gyro_roll(void)
{
    /* no usable accel (free fall: |f| = 0), 0.5 rad/s roll for 1 s: roll 0.5 rad */
    st3m_ahrs_t a;
    float f0[3], zero[3] = {0.0f, 0.0f, 0.0f}, w[3] = {0.5f, 0.0f, 0.0f};
    float r, p, y;
    int i;
    accel_for(0.0f, 0.0f, f0);
    st3m_ahrs_init(&a, 1.0f, 0.0f);
    st3m_ahrs_update(&a, f0, zero, 0.0f);
    for (i = 0; i < 500; ++i) {
        st3m_ahrs_update(&a, zero, w, 0.002f);
    }
    st3m_ahrs_euler(&a, &r, &p, &y);
    FW_CHECK_NEAR(r, 0.5, 1e-3);
    FW_CHECK_NEAR(p, 0.0, 1e-4);
}

static void test_bias(void)
{
    /* a constant roll-gyro bias is learnt by the integral term: roll error -> ~0 */
    st3m_ahrs_t a;
    float f[3], w[3] = {0.05f, 0.0f, 0.0f};
    float r, p, y;
    int i;
    accel_for(0.0f, 0.0f, f);
    st3m_ahrs_init(&a, 1.0f, 0.2f);
    st3m_ahrs_update(&a, f, w, 0.0f);
    for (i = 0; i < 60000; ++i) {
        st3m_ahrs_update(&a, f, w, 0.001f);
    }
    st3m_ahrs_euler(&a, &r, &p, &y);
    FW_CHECK_NEAR(r, 0.0, 2e-3);
    FW_CHECK_NEAR(a.bias[0], -0.05, 5e-3);
}

static float tilt_deg(const st3m_ahrs_t *a, float roll, float pitch)
{
    float r, p, y;
    st3m_ahrs_euler(a, &r, &p, &y);
    return (float)(sqrt((double)((r - roll) * (r - roll) + (p - pitch) * (p - pitch))) / DEG);
}

static void test_sustained_accel(float kp)
{
    /* level, perfect gyro, 2 s at rest, then 0.5 g forward for 10 s: the
     * specific force (0.5 g, 0, -g) points 26.6 deg = atan(0.5) off the true
     * down, |f| = 1.118 g. A plain Mahony filter leans by 26.6 (1 - e^-10 kp);
     * this one must stay level, learn no bias, and be level once it stops. */
    st3m_ahrs_t a;
    float rest[3], acc[3] = {0.5f * G, 0.0f, -G}, w[3] = {0.0f, 0.0f, 0.0f};
    float worst = 0.0f;
    int i;
    accel_for(0.0f, 0.0f, rest);
    st3m_ahrs_init(&a, kp, KI);
    FW_CHECK(st3m_ahrs_update(&a, rest, w, 0.0f));
    for (i = 0; i < 2000; ++i) {
        st3m_ahrs_update(&a, rest, w, 0.001f);
    }
    for (i = 0; i < 10000; ++i) {
        float e;
        st3m_ahrs_update(&a, acc, w, 0.001f);
        e = tilt_deg(&a, 0.0f, 0.0f);
        worst = e > worst ? e : worst;
    }
    FW_CHECK(worst < 2.0f);
    FW_CHECK_NEAR(a.bias[0], 0.0, 1e-6);
    FW_CHECK_NEAR(a.bias[1], 0.0, 1e-6);
    for (i = 0; i < 2000; ++i) {
        st3m_ahrs_update(&a, rest, w, 0.001f);
    }
    FW_CHECK(tilt_deg(&a, 0.0f, 0.0f) < 2.0f);
}

static void test_transition_accel(void)
{
    /* the transition's speed change 0 -> 12 m/s in 6 s (quintic: peak 3.75
     * m/s^2, 21 deg of apparent tilt) straight from rest at level attitude,
     * perfect gyro, default gains: within 5 deg (4.7; a plain kp = 1 filter
     * leans 21 deg). What is left is the part of the ramp inside the 5 deg
     * innovation window, which an IMU alone cannot tell from an attitude
     * error. */
    st3m_ahrs_t a;
    float rest[3], acc[3], w[3] = {0.0f, 0.0f, 0.0f};
    float worst = 0.0f;
    int i;
    accel_for(0.0f, 0.0f, rest);
    st3m_ahrs_init(&a, KP, KI);
    st3m_ahrs_update(&a, rest, w, 0.0f);
    for (i = 0; i < 2000; ++i) {
        st3m_ahrs_update(&a, rest, w, 0.001f);
    }
    for (i = 0; i < 16000; ++i) { /* accelerate 6 s, cruise 4 s, decelerate 6 s */
        float tau, ax = 0.0f, e;
        if (i < 6000) {
            tau = (float)i / 6000.0f;
            ax = 2.0f * 30.0f * tau * tau * (1.0f - tau) * (1.0f - tau);
        } else if (i >= 10000) {
            tau = (float)(i - 10000) / 6000.0f;
            ax = -2.0f * 30.0f * tau * tau * (1.0f - tau) * (1.0f - tau);
        }
        acc[0] = ax;
        acc[1] = 0.0f;
        acc[2] = -G;
        st3m_ahrs_update(&a, acc, w, 0.001f);
        e = tilt_deg(&a, 0.0f, 0.0f);
        worst = e > worst ? e : worst;
    }
    FW_CHECK(worst < 5.0f);
}

static void test_alignment(void)
{
    /* initialised level, then at rest reading a 20 deg roll (first sample taken
     * while being handled): once at rest again (0.5 s) the at-rest gain (5/s)
     * aligns it, at the default kp, well within 3 s; a 0.02 rad/s roll-gyro
     * bias is learnt from the gyro meanwhile (1 s low-pass) */
    st3m_ahrs_t a;
    float level[3], f[3], w[3] = {0.02f, 0.0f, 0.0f};
    int i;
    accel_for(0.0f, 0.0f, level);
    accel_for(20.0f * (float)DEG, 0.0f, f);
    st3m_ahrs_init(&a, KP, KI);
    st3m_ahrs_update(&a, level, w, 0.0f);
    for (i = 0; i < 3000; ++i) {
        st3m_ahrs_update(&a, f, w, 0.001f);
    }
    FW_CHECK(a.aligning);
    FW_CHECK(tilt_deg(&a, 20.0f * (float)DEG, 0.0f) < 0.5f);
    for (i = 0; i < 2000; ++i) {
        st3m_ahrs_update(&a, f, w, 0.001f);
    }
    FW_CHECK(tilt_deg(&a, 20.0f * (float)DEG, 0.0f) < 0.1f);
    FW_CHECK_NEAR(a.bias[0], -0.02, 1e-3);
    /* ST3M_AHRS_MOVED_S of motion ends the alignment for good */
    {
        float spin[3] = {0.0f, 0.0f, 0.5f};
        for (i = 0; i < (int)(ST3M_AHRS_MOVED_S * 1000.0f) + 1; ++i) {
            st3m_ahrs_update(&a, f, spin, 0.001f);
        }
        FW_CHECK(!a.aligning);
        for (i = 0; i < 2000; ++i) {
            st3m_ahrs_update(&a, f, w, 0.001f);
        }
        FW_CHECK(!a.aligning);
    }
}

static void test_recovery(void)
{
    /* after the alignment, the estimate is 20 deg off (say the gyro saturated)
     * while the accelerometer reads exactly g: the gate rejects it for
     * ST3M_AHRS_RECOVERY_S, then the filter recovers at kp */
    st3m_ahrs_t a;
    float level[3], f[3], w[3] = {0.0f, 0.0f, 0.0f}, spin[3] = {0.0f, 0.0f, 0.5f};
    int i;
    accel_for(0.0f, 0.0f, level);
    accel_for(0.0f, -20.0f * (float)DEG, f);
    st3m_ahrs_init(&a, KP, KI);
    st3m_ahrs_update(&a, level, w, 0.0f);
    for (i = 0; i < (int)(ST3M_AHRS_MOVED_S * 1000.0f) + 1; ++i) { /* flying: alignment over */
        st3m_ahrs_update(&a, level, spin, 0.001f);
    }
    FW_CHECK(!a.aligning);
    st3m_quat_from_euler(0.0f, 0.0f, 0.0f, a.q);
    for (i = 0; i < (int)(ST3M_AHRS_RECOVERY_S * 1000.0f) - 10; ++i) {
        st3m_ahrs_update(&a, f, w, 0.001f);
    }
    FW_CHECK(!a.recovering);
    FW_CHECK(a.acc_weight == 0.0f);
    FW_CHECK(tilt_deg(&a, 0.0f, 0.0f) < 1e-3f);
    for (i = 0; i < 20; ++i) {
        st3m_ahrs_update(&a, f, w, 0.001f);
    }
    FW_CHECK(a.recovering);
    for (i = 0; i < 15000; ++i) { /* 15 s at kp = 0.3: to 5 deg in ~4.6 s, then plain Mahony */
        st3m_ahrs_update(&a, f, w, 0.001f);
    }
    FW_CHECK(!a.recovering);
    /* the integral picks up a little of the last 5 deg (plain Mahony PI) */
    FW_CHECK(tilt_deg(&a, 0.0f, -20.0f * (float)DEG) < 1.0f);
    FW_CHECK_NEAR(a.bias[0], 0.0, 1e-6);
    FW_CHECK_NEAR(a.bias[1], 0.0, 5e-3);
}

static void test_norm_weight(void)
{
    /* the accel weight: 1 within 5 % of g, 0 beyond 20 %, linear between
     * (aligned, moved, innovation zero: only the norm counts) */
    static const float scale[] = {1.0f, 1.05f, 0.95f, 1.125f, 0.875f, 1.2f, 1.3f, 0.5f};
    static const float expect[] = {1.0f, 1.0f, 1.0f, 0.5f, 0.5f, 0.0f, 0.0f, 0.0f};
    st3m_ahrs_t a;
    float f[3], w[3] = {0.0f, 0.0f, 0.0f}, spin[3] = {0.0f, 0.0f, 0.5f};
    size_t k;
    for (k = 0; k < sizeof scale / sizeof scale[0]; ++k) {
        accel_for(0.0f, 0.0f, f);
        st3m_ahrs_init(&a, KP, KI);
        st3m_ahrs_update(&a, f, w, 0.0f);
        st3m_ahrs_update(&a, f, spin, 0.0f);
        a.aligning = false; /* as after take-off */
        f[2] *= scale[k];
        st3m_ahrs_update(&a, f, w, 0.001f);
        FW_CHECK_NEAR(a.acc_weight, expect[k], 1e-5);
    }
}

static void test_bad_input(void)
{
    st3m_ahrs_t a;
    float f[3], w[3] = {0.0f, 0.0f, 0.0f}, bad[3] = {0.0f, NAN, 0.0f};
    float q0[4];
    int k;
    accel_for(0.1f, 0.1f, f);
    st3m_ahrs_init(&a, 1.0f, 0.1f);
    st3m_ahrs_update(&a, f, w, 0.0f);
    for (k = 0; k < 4; ++k) {
        q0[k] = a.q[k];
    }
    FW_CHECK(!st3m_ahrs_update(&a, bad, w, 0.001f));
    FW_CHECK(!st3m_ahrs_update(&a, f, bad, 0.001f));
    FW_CHECK(!st3m_ahrs_update(&a, f, w, INFINITY));
    for (k = 0; k < 4; ++k) {
        FW_CHECK(a.q[k] == q0[k]);
    }
    /* huge dt is clamped to 50 ms: 100 rad/s cannot spin it by more than 5 rad */
    {
        float fast[3] = {0.0f, 0.0f, 100.0f};
        float r, p, y;
        st3m_ahrs_update(&a, f, fast, 1000.0f);
        st3m_ahrs_euler(&a, &r, &p, &y);
        FW_CHECK(isfinite(y));
        FW_CHECK_NEAR(a.q[0] * a.q[0] + a.q[1] * a.q[1] + a.q[2] * a.q[2] + a.q[3] * a.q[3], 1.0, 1e-5);
    }
}

int main(void)
{
    test_static(0.0f, 0.0f);
    test_static(0.4f, 0.0f);
    test_static(0.0f, -0.6f);
    test_static(-0.7f, 0.5f);
    test_converges();
    test_yaw_rotation();
    test_gyro_roll();
    test_bias();
    test_sustained_accel(KP);
    test_sustained_accel(1.0f);
    test_transition_accel();
    test_alignment();
    test_recovery();
    test_norm_weight();
    test_bad_input();
    return fw_test_finish("test_fw_ahrs");
}
