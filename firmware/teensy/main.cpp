// main.cpp: Teensy 4.0 glue of the st3m firmware. It only moves bytes, pulses
// and IMU samples; every decision (validation, arming, failsafe, outputs,
// telemetry) is the portable core's (lib/st3m_core, the same C code the host
// tests and the sim-device run).
//
//   loop, every ST3M_LOOP_US (1 kHz):
//     link bytes -> st3m_fw_rx_byte;  MPU-6050 sample -> st3m_fw_imu_sample
//     st3m_fw_update(micros()) -> ESC / servo pulses;  st3m_fw_tx -> link
//     feed the watchdog; count overruns (late ticks or ticks longer than the period)
//
// Built with -DST3M_WITH_POLICY (and the exported st3m_policy.h on the include
// path), FAILSAFE_HOLD is flown by the on-board policy: observation from the
// AHRS quaternion and the gyro (st3m_obs.h), no velocity or position source on
// board, so V = 0 and dP = 0 (hold where the link was lost; see firmware/README.md).
#include <Arduino.h>
#include <Wire.h>

#include "board.h"
#include "mpu6050.h"
#include "st3m_fw.h"
#if defined(ST3M_WITH_POLICY)
#include "st3m_obs.h"
#endif

namespace {

st3m_fw_t g_fw;                 // the device (glue-owned; the core has no globals)
#if defined(ST3M_WITH_POLICY)
st3m_obs_onboard_t g_onboard;   // velocity / position estimate for the policy: none (zeros)
#endif
uint32_t g_next_tick_us = 0;
uint32_t g_overruns = 0;
uint32_t g_loop_us_max = 0;     // longest tick seen, for bench readings over USB
float g_gyro_bias[3] = {0.0f, 0.0f, 0.0f};
bool g_imu_ok = false;
float g_esc_period_us = 2500.0f;
const float kServoPeriodUs = 1e6f / ST3M_SERVO_HZ;
const uint8_t kEscPins[3] = {ST3M_PIN_ESC1, ST3M_PIN_ESC2, ST3M_PIN_ESC3};
const uint8_t kServoPins[2] = {ST3M_PIN_SERVO1, ST3M_PIN_SERVO2};

void write_pulse(uint8_t pin, float pulse_us, float period_us)
{
    const float full = static_cast<float>(1u << ST3M_PWM_BITS);
    float duty = pulse_us / period_us * full + 0.5f;
    if (duty < 0.0f) {
        duty = 0.0f;
    } else if (duty > full - 1.0f) {
        duty = full - 1.0f;
    }
    analogWrite(pin, static_cast<int>(duty));
}

void write_outputs(const st3m_fw_outputs_t &out)
{
    for (int k = 0; k < 3; ++k) {
        write_pulse(kEscPins[k], out.esc_us[k], g_esc_period_us);
    }
    for (int k = 0; k < 2; ++k) {
        write_pulse(kServoPins[k], out.servo_us[k], kServoPeriodUs);
    }
}

// i.MX RT1062 WDOG1: once enabled (WDE is write-once) it resets the chip unless
// fed within (WT + 1) * 0.5 s. After that reset setup() runs again and the core
// starts DISARMED; until then the PWM pins are idle (no pulses: ESCs disarm).
void watchdog_feed()
{
    WDOG1_WSR = 0x5555;
    WDOG1_WSR = 0xAAAA;
}

void watchdog_begin()
{
    CCM_CCGR3 |= CCM_CCGR3_WDOG1(CCM_CCGR_ON);
    WDOG1_WMCR = 0; // power-down counter off
    WDOG1_WCR |= WDOG_WCR_SRS | WDOG_WCR_WT(ST3M_WDOG_WT);
    WDOG1_WCR |= WDOG_WCR_WDE | WDOG_WCR_WDT | WDOG_WCR_SRE;
    watchdog_feed();
}

bool read_imu(float accel[3], float gyro[3])
{
    if (!g_imu_ok || !mpu6050_read(ST3M_MPU6050_ADDR, accel, gyro)) {
        return false;
    }
    for (int k = 0; k < 3; ++k) {
        gyro[k] -= g_gyro_bias[k];
    }
    return true;
}

// Average the gyro for 0.5 s at power-on (the vehicle sits still while disarmed).
void calibrate_gyro()
{
    float sum[3] = {0.0f, 0.0f, 0.0f};
    int n = 0;
    for (int i = 0; i < 500; ++i) {
        float a[3], w[3];
        if (mpu6050_read(ST3M_MPU6050_ADDR, a, w)) {
            for (int k = 0; k < 3; ++k) {
                sum[k] += w[k];
            }
            ++n;
        }
        delayMicroseconds(1000);
    }
    if (n > 0) {
        for (int k = 0; k < 3; ++k) {
            g_gyro_bias[k] = sum[k] / static_cast<float>(n);
        }
    }
}

uint16_t battery_mv()
{
#if ST3M_BATTERY_PIN >= 0
    const float v = analogRead(ST3M_BATTERY_PIN) * (3.3f / 1023.0f) * ST3M_BATTERY_DIVIDER;
    return static_cast<uint16_t>(v * 1000.0f);
#else
    return 0;
#endif
}

// (Re)start the device: DISARMED, with the policy fallback when built in.
void device_init()
{
#if defined(ST3M_WITH_POLICY)
    st3m_fw_config_t cfg;
    st3m_fw_default_config(&cfg);
    cfg.policy_fallback = 1u;
    st3m_fw_init(&g_fw, &cfg, micros());
    st3m_obs_onboard_init(&g_onboard);
    st3m_fw_set_policy(&g_fw, st3m_obs_fw_fn, g_fw.policy_fn, &g_onboard);
#else
    st3m_fw_init(&g_fw, nullptr, micros());
#endif
}

} // namespace

void setup()
{
    st3m_fw_outputs_t out;

    // 1. Outputs first, at their disarmed pulses.
    device_init();
    g_esc_period_us = 1e6f / st3m_esc_frame_hz(static_cast<uint8_t>(g_fw.cfg.esc_protocol));
    analogWriteResolution(ST3M_PWM_BITS);
    for (uint8_t pin : kEscPins) {
        analogWriteFrequency(pin, st3m_esc_frame_hz(static_cast<uint8_t>(g_fw.cfg.esc_protocol)));
    }
    for (uint8_t pin : kServoPins) {
        analogWriteFrequency(pin, ST3M_SERVO_HZ);
    }
    st3m_fw_update(&g_fw, micros(), &out);
    write_outputs(out);

    // 2. Link and IMU.
    ST3M_LINK.begin(ST3M_LINK_BAUD);
    Wire.begin();
    Wire.setClock(ST3M_I2C_HZ);
    g_imu_ok = mpu6050_begin(ST3M_MPU6050_ADDR);
    if (g_imu_ok) {
        calibrate_gyro();
    }

    // 3. Start the device clean (DISARMED) and the watchdog.
    device_init();
    watchdog_begin();
    g_next_tick_us = micros();
}

void loop()
{
    const uint32_t now = micros();
    if (static_cast<int32_t>(now - g_next_tick_us) < 0) {
        return; // not yet: Arduino calls loop() again at once
    }
    if (static_cast<uint32_t>(now - g_next_tick_us) >= ST3M_LOOP_US) {
        ++g_overruns;            // a whole period late: resynchronise
        g_next_tick_us = now;
    }
    g_next_tick_us += ST3M_LOOP_US;

    int avail = ST3M_LINK.available();
    while (avail-- > 0) {
        st3m_fw_rx_byte(&g_fw, static_cast<uint8_t>(ST3M_LINK.read()), now);
    }

    float accel[3], gyro[3];
    if (read_imu(accel, gyro)) {
        st3m_fw_imu_sample(&g_fw, accel, gyro, now);
    }

    st3m_fw_set_health(&g_fw, g_overruns, battery_mv());
    st3m_fw_outputs_t out;
    st3m_fw_update(&g_fw, now, &out);
    write_outputs(out);

    uint8_t buf[128];
    int room = ST3M_LINK.availableForWrite();
    if (room > static_cast<int>(sizeof buf)) {
        room = sizeof buf;
    }
    if (room > 0) {
        const size_t n = st3m_fw_tx(&g_fw, buf, static_cast<size_t>(room));
        if (n > 0) {
            ST3M_LINK.write(buf, n);
        }
    }

    watchdog_feed();
    const uint32_t took = micros() - now;
    if (took > g_loop_us_max) {
        g_loop_us_max = took;
    }
    if (took >= ST3M_LOOP_US) {
        ++g_overruns;
    }
}
