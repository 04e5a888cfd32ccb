// mpu6050.cpp: register-level MPU-6050 driver on the Teensy Wire library.
#include "mpu6050.h"

#include <Arduino.h>
#include <Wire.h>

namespace {

constexpr uint8_t kRegSmplrtDiv = 0x19;
constexpr uint8_t kRegConfig = 0x1A;
constexpr uint8_t kRegGyroConfig = 0x1B;
constexpr uint8_t kRegAccelConfig = 0x1C;
constexpr uint8_t kRegAccelXoutH = 0x3B; // 14 bytes: accel xyz, temperature, gyro xyz
constexpr uint8_t kRegPwrMgmt1 = 0x6B;
constexpr uint8_t kRegWhoAmI = 0x75;

constexpr float kG = 9.80665f;
constexpr float kAccelLsbPerG = 4096.0f;  // AFS_SEL = 2: +-8 g
constexpr float kGyroLsbPerDps = 32.8f;   // FS_SEL = 2: +-1000 deg/s
constexpr float kDegToRad = 0.017453292519943295f;

bool write_reg(uint8_t addr, uint8_t reg, uint8_t value)
{
    Wire.beginTransmission(addr);
    Wire.write(reg);
    Wire.write(value);
    return Wire.endTransmission() == 0;
}

bool read_regs(uint8_t addr, uint8_t reg, uint8_t *buf, uint8_t n)
{
    Wire.beginTransmission(addr);
    Wire.write(reg);
    if (Wire.endTransmission(false) != 0) {
        return false;
    }
    if (Wire.requestFrom(addr, n) != n) {
        return false;
    }
    for (uint8_t i = 0; i < n; ++i) {
        buf[i] = static_cast<uint8_t>(Wire.read());
    }
    return true;
}

int16_t be16(const uint8_t *p) { return static_cast<int16_t>((p[0] << 8) | p[1]); }

} // namespace

bool mpu6050_begin(uint8_t addr)
{
    uint8_t who = 0;
    if (!write_reg(addr, kRegPwrMgmt1, 0x80)) { // device reset
        return false;
    }
    delay(100);
    if (!write_reg(addr, kRegPwrMgmt1, 0x01)) { // wake, clock = PLL on gyro X
        return false;
    }
    delay(10);
    if (!read_regs(addr, kRegWhoAmI, &who, 1) || (who & 0x7E) != 0x68) {
        return false;
    }
    return write_reg(addr, kRegConfig, 0x03)         // DLPF 44 Hz -> 1 kHz internal rate
           && write_reg(addr, kRegSmplrtDiv, 0x00)   // 1 kHz / (1 + 0)
           && write_reg(addr, kRegGyroConfig, 0x10)  // +-1000 deg/s
           && write_reg(addr, kRegAccelConfig, 0x10); // +-8 g
}

bool mpu6050_read(uint8_t addr, float accel_frd[3], float gyro_frd[3])
{
    uint8_t b[14];
    if (!read_regs(addr, kRegAccelXoutH, b, sizeof b)) {
        return false;
    }
    // chip axes (x forward, y left, z up when mounted as in the README) -> FRD
    const float ax = be16(&b[0]) * (kG / kAccelLsbPerG);
    const float ay = be16(&b[2]) * (kG / kAccelLsbPerG);
    const float az = be16(&b[4]) * (kG / kAccelLsbPerG);
    const float gx = be16(&b[8]) * (kDegToRad / kGyroLsbPerDps);
    const float gy = be16(&b[10]) * (kDegToRad / kGyroLsbPerDps);
    const float gz = be16(&b[12]) * (kDegToRad / kGyroLsbPerDps);
    accel_frd[0] = ax;
    accel_frd[1] = -ay;
    accel_frd[2] = -az;
    gyro_frd[0] = gx;
    gyro_frd[1] = -gy;
    gyro_frd[2] = -gz;
    return true;
}
