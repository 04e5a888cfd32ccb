// main.cpp: Teensy 4.0 glue of the st3m firmware. It only moves bytes, pulses
// and IMU samples; every decision (validation, arming, failsafe, outputs,
// telemetry, IMU fault handling and calibration, loop overruns) is the
// portable core's (lib/st3m_core, the same C code the host tests and the
// sim-device run).
//
//   setup: the session S from the TRNG (trng.cpp), the link key from EEPROM
//     (st3m_keystore) -> st3m_fw_auth_begin
//   loop, every ST3M_LOOP_US (1 kHz, st3m_tick):
//     link bytes -> st3m_fw_rx_byte (the radio port; the USB port in a USB-link build)
//     USB bytes -> st3m_fw_rx_port(USB): KEY_SET / KEY_CLEAR are taken only there;
//       a changed key is written to EEPROM and KEY_INFO answered on USB
//     one IMU operation chosen by st3m_imu_health (a burst read, most ticks)
//       -> a fresh, calibrated sample -> st3m_fw_imu_sample
//     st3m_fw_update(micros()) -> ESC / servo pulses;  st3m_fw_tx -> link
//     feed the watchdog
//
// Built with -DST3M_WITH_POLICY (and the exported st3m_policy.h on the include
// path), FAILSAFE_HOLD is flown by the on-board policy: observation from the
// AHRS quaternion and the gyro (st3m_obs.h), no velocity or position source on
// board, so V = 0 and dP = 0 (hold where the link was lost; see firmware/README.md).
#include <Arduino.h>
#include <Wire.h>
#include <avr/eeprom.h>

#include "altsensors.h"
#include "board.h"
#include "mpu6050.h"
#include "st3m_fw.h"
#include "st3m_imu_health.h"
#include "st3m_keystore.h"
#include "st3m_params.h"
#include "st3m_setup.h"
#include "st3m_tick.h"
#include "trng.h"
#if defined(ST3M_WITH_POLICY)
#include "st3m_obs.h"
#endif

namespace {

st3m_fw_t g_fw;                 // the device (glue-owned; the core has no globals)
st3m_imu_health_t g_imu;        // IMU bring-up, fault handling, gyro bias
st3m_tick_t g_tick;             // the 1 kHz schedule and its overrun count
st3m_params_t g_params;         // calibration from EEPROM (or the compiled defaults), at power-on
st3m_params_status_t g_params_status = ST3M_PARAMS_BLANK; // why not, if the defaults
st3m_setup_t g_setup;           // parameters and bench outputs over USB (live calibration)
#if defined(ST3M_WITH_POLICY)
st3m_obs_onboard_t g_onboard;   // velocity / position estimate for the policy: none (zeros)
#endif
#if !defined(ST3M_LINK_USB)
// Serial1's own receive ring is 64 bytes, 5.5 ms at 115200 baud; this holds
// ST3M_LINK_RX_EXTRA more (1024: 94 ms with it), longer than the longest
// stall of a failed I2C transaction (Wire: about 16 + 50 ms).
uint8_t g_link_rx_extra[ST3M_LINK_RX_EXTRA];
#else
int g_usb_room_idle = 0;        // availableForWrite() with no USB transfer in flight
uint32_t g_usb_blocked_since = 0;
bool g_usb_blocked = false;
#endif
float g_esc_period_us = 2500.0f;
const float kServoPeriodUs = 1e6f / ST3M_SERVO_HZ;
const uint8_t kEscPins[3] = {ST3M_PIN_ESC1, ST3M_PIN_ESC2, ST3M_PIN_ESC3};
const uint8_t kServoPins[2] = {ST3M_PIN_SERVO1, ST3M_PIN_SERVO2};
#if defined(ST3M_LINK_USB)
const int kLinkPort = ST3M_FW_PORT_USB; // the link is the USB port: it may also provision
#else
const int kLinkPort = ST3M_FW_PORT_RADIO;
#endif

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
    // WT is an 8-bit field: clear it, then set it (OR-ing alone is right only while
    // it still holds its reset value 0). SRS and WDA are kept 1: 0 would request a
    // software reset / assert WDOG_B. The timeout is set before WDE enables it.
    uint16_t wcr = static_cast<uint16_t>(WDOG1_WCR & ~WDOG_WCR_WT(0xFF));
    wcr = static_cast<uint16_t>(wcr | WDOG_WCR_WT(ST3M_WDOG_WT) | WDOG_WCR_SRS | WDOG_WCR_WDA | WDOG_WCR_WDT |
                                WDOG_WCR_SRE);
    WDOG1_WCR = wcr;
    WDOG1_WCR = static_cast<uint16_t>(wcr | WDOG_WCR_WDE);
    watchdog_feed();
}

// One IMU operation per tick, chosen by the core's health state machine; a
// fresh calibrated sample (gyro bias removed) goes to the device. Without one
// for imu_timeout_us (20 ms) the device reports an IMU fault and refuses ARM;
// that is also how "not calibrated yet" shows in TELEMETRY (flags bit 1).
void imu_tick(uint32_t now)
{
    st3m_imu_io_t io;
    float gyro[3];
    const st3m_imu_op_t op = st3m_imu_health_next(&g_imu, now);
    if (op == ST3M_IMU_OP_NONE) {
        return;
    }
    mpu6050_do(ST3M_MPU6050_ADDR, op, st3m_imu_health_chip(&g_imu), &io);
    if (op == ST3M_IMU_OP_READ && io.ok) {
        float a[3], w[3];
        st3m_params_map_imu(st3m_setup_params(&g_setup), io.accel, io.gyro, a, w); // chip -> body FRD, accel cal
        for (int k = 0; k < 3; ++k) {
            io.accel[k] = a[k];
            io.gyro[k] = w[k];
        }
    }
    const bool may_calibrate = g_fw.fs.state == ST3M_STATE_DISARMED;
    if (st3m_imu_health_result(&g_imu, op, &io, micros(), may_calibrate, gyro)) {
        st3m_fw_imu_sample(&g_fw, io.accel, gyro, now);
    }
}

// Queued TELEMETRY / STATUS bytes to the link.
void link_tx(uint32_t now)
{
    uint8_t buf[128];
#if defined(ST3M_LINK_USB)
    // usb_serial's availableForWrite() is the sum of its free 2 KB transfer
    // buffers (not bytes, and not the one being filled): a host that stops
    // reading leaves about 8 KB, 1.4 s of telemetry, to arrive stale later.
    // Send only while no transfer is waiting for the host (room at its idle
    // value); blocked longer than ST3M_USB_STALE_US, drop what the core has
    // queued meanwhile, so the host gets fresh frames when it reads again.
    const int room = ST3M_LINK.availableForWrite();
    if (room > g_usb_room_idle) {
        g_usb_room_idle = room;
    }
    if (room <= 0 || room < g_usb_room_idle) {
        if (!g_usb_blocked) {
            g_usb_blocked = true;
            g_usb_blocked_since = now;
        } else if (static_cast<uint32_t>(now - g_usb_blocked_since) >= ST3M_USB_STALE_US) {
            while (st3m_fw_tx(&g_fw, buf, sizeof buf) > 0) {
            }
        }
        return;
    }
    g_usb_blocked = false;
    // room is at least one whole buffer: the queue (ST3M_FW_TX_BUFFER) goes at once
    size_t n;
    while ((n = st3m_fw_tx(&g_fw, buf, sizeof buf)) > 0) {
        ST3M_LINK.write(buf, n);
    }
#else
    (void)now;
    // Serial1 counts bytes: the UART drains at the baud rate, frames never go stale.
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
#endif
}

// PARAM_SAVE (st3m_setup.h, DISARMED only): the parameter image to EEPROM, read back to check it.
// Teensy 4's EEPROM is emulated in flash; a write may take milliseconds, well inside the watchdog.
bool params_store(const uint8_t *image, size_t len, uint32_t now_us, void *ctx)
{
    (void)now_us;
    (void)ctx;
    uint8_t back[ST3M_PARAMS_IMAGE_SIZE];
    if (len != sizeof back) {
        return false;
    }
    eeprom_write_block(image, reinterpret_cast<void *>(ST3M_PARAMS_EEPROM_ADDR), static_cast<uint32_t>(len));
    eeprom_read_block(back, reinterpret_cast<const void *>(ST3M_PARAMS_EEPROM_ADDR), static_cast<uint32_t>(len));
    return memcmp(back, image, len) == 0;
}

// A changed key goes to EEPROM (with its CRC); KEY_INFO answers go out on USB.
void key_store_and_answer()
{
    uint8_t image[ST3M_KEYSTORE_IMAGE_SIZE];
    if (st3m_fw_take_key_image(&g_fw, image)) {
        eeprom_write_block(image, reinterpret_cast<void *>(ST3M_KEY_EEPROM_ADDR), sizeof image);
        memset(image, 0, sizeof image);
    }
    uint8_t buf[ST3M_FW_USB_TX_BUFFER];
    const size_t n = st3m_fw_tx_port(&g_fw, ST3M_FW_PORT_USB, buf, sizeof buf);
    if (n > 0) {
        Serial.write(buf, n);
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

// (Re)start the device: DISARMED, with the stored calibration over the compiled
// defaults (st3m_params_load: a blank, corrupt, other-version or out-of-range
// image gives the defaults, and g_params_status says which), and the policy
// fallback when built in.
void device_init()
{
    uint8_t image[ST3M_PARAMS_IMAGE_SIZE];
    st3m_fw_config_t defaults, cfg;
    st3m_fw_default_config(&defaults);
#if defined(ST3M_WITH_POLICY)
    defaults.policy_fallback = 1u;
#endif
    eeprom_read_block(image, reinterpret_cast<const void *>(ST3M_PARAMS_EEPROM_ADDR), sizeof image);
    g_params_status = st3m_params_load(image, sizeof image, &defaults, &g_params, &cfg);
    st3m_fw_init(&g_fw, &cfg, micros());
    // Authentication: a fresh session S every boot, the key as provisioned over USB.
    uint8_t key_image[ST3M_KEYSTORE_IMAGE_SIZE];
    uint8_t key[ST3M_KEY_SIZE];
    eeprom_read_block(key_image, reinterpret_cast<const void *>(ST3M_KEY_EEPROM_ADDR), sizeof key_image);
    const bool have_key = st3m_keystore_unpack(key_image, sizeof key_image, key) == ST3M_KEYSTORE_KEY;
    st3m_fw_auth_begin(&g_fw, st3m_trng_session(), have_key ? key : nullptr);
    memset(key, 0, sizeof key);
    // Setup over USB: the load status goes to the ground in every PARAM_VALUE / SETUP_ACK.
    st3m_setup_attach(&g_setup, &g_fw, &g_params, g_params_status, params_store, nullptr);
#if defined(ST3M_WITH_POLICY)
    st3m_obs_onboard_init(&g_onboard);
    st3m_fw_set_policy(&g_fw, st3m_obs_fw_fn, g_fw.policy_fn, &g_onboard);
#endif
}

} // namespace

void setup()
{
    st3m_fw_outputs_t out;

    // 1. Outputs first, at their disarmed pulses; the device starts DISARMED.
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

    // 2. Link and I2C. The IMU is brought up by the loop (st3m_imu_health: reset,
    //    wake, identify, configure, settle, calibrate when still), without blocking.
#if !defined(ST3M_LINK_USB)
    ST3M_LINK.addMemoryForRead(g_link_rx_extra, sizeof g_link_rx_extra);
    Serial.begin(115200); // USB: provisioning only
#endif
    ST3M_LINK.begin(ST3M_LINK_BAUD);
    Wire.begin();
    Wire.setClock(ST3M_I2C_HZ);
    st3m_imu_health_init(&g_imu, nullptr, micros());
    altsensors_begin(&g_fw); // optional baro and range finder: absent ones are not fused

    // 3. The watchdog and the schedule.
    watchdog_begin();
    st3m_tick_init(&g_tick, ST3M_LOOP_US, micros());
}

void loop()
{
    const uint32_t now = micros();
    if (!st3m_tick_begin(&g_tick, now)) {
        return; // not yet: Arduino calls loop() again at once
    }

    int avail = ST3M_LINK.available();
    while (avail-- > 0) {
        const uint8_t b = static_cast<uint8_t>(ST3M_LINK.read());
        st3m_fw_rx_port(&g_fw, kLinkPort, &b, 1, now);
    }
#if !defined(ST3M_LINK_USB)
    // USB serial: provisioning (KEY_SET / KEY_CLEAR) and its KEY_INFO answers.
    avail = Serial.available();
    while (avail-- > 0) {
        const uint8_t b = static_cast<uint8_t>(Serial.read());
        st3m_fw_rx_port(&g_fw, ST3M_FW_PORT_USB, &b, 1, now);
    }
#endif
    key_store_and_answer();

    imu_tick(now);
    altsensors_tick(&g_fw, now);

    st3m_fw_set_health(&g_fw, g_tick.overruns, battery_mv());
    st3m_fw_outputs_t out;
    st3m_fw_update(&g_fw, now, &out);
    write_outputs(out);

    link_tx(now);

    watchdog_feed();
    st3m_tick_end(&g_tick, now, micros());
}
