/* Mahony AHRS: known answers (static attitudes, pure rotations) and bad input. */
#include <math.h>

#include "fw_test.h"
#include "st3m_ahrs.h"

#define G ST3M_GRAVITY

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
    test_bad_input();
    return fw_test_finish("test_fw_ahrs");
}
