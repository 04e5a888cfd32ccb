// mpu6050.cpp: register-level MPU-6050 / MPU-6500 family driver on the Teensy Wire library.
#include "mpu6050.h"

#include <Arduino.h>
#include <Wire.h>

#include "board.h"
#include "i2c.h"

namespace {

constexpr float kG = 9.80665f;
constexpr float kAccelLsbPerG = 4096.0f;  // AFS_SEL = 2: +-8 g
constexpr float kGyroLsbPerDps = 32.8f;   // FS_SEL = 2: +-1000 deg/s
constexpr float kDegToRad = 0.017453292519943295f;
constexpr uint8_t kBurst = 15;            // INT_STATUS, accel xyz, temperature, gyro xyz

int16_t be16(const uint8_t *p) { return static_cast<int16_t>((p[0] << 8) | p[1]); }

bool configure(uint8_t addr, st3m_imu_chip_t chip)
{
    bool ok = i2c_write_reg(addr, ST3M_MPU_REG_CONFIG, 0x03)          // DLPF 44 Hz (6500: 41 Hz) -> 1 kHz internal rate
              && i2c_write_reg(addr, ST3M_MPU_REG_SMPLRT_DIV, 0x00)   // 1 kHz / (1 + 0)
              && i2c_write_reg(addr, ST3M_MPU_REG_GYRO_CONFIG, 0x10)  // +-1000 deg/s (6500: FCHOICE_B = 0)
              && i2c_write_reg(addr, ST3M_MPU_REG_ACCEL_CONFIG, 0x10) // +-8 g
              && i2c_write_reg(addr, ST3M_MPU_REG_INT_ENABLE, 0x01);  // DATA_RDY in INT_STATUS
    if (ok && chip == ST3M_IMU_CHIP_MPU6500) {
        ok = i2c_write_reg(addr, ST3M_MPU_REG_ACCEL_CONFIG2, 0x03);   // accelerometer DLPF 44.8 Hz, 1 kHz
    }
    return ok;
}

bool read_sample(uint8_t addr, st3m_imu_io_t *io)
{
    uint8_t b[kBurst];
    if (!i2c_read_regs(addr, ST3M_MPU_REG_INT_STATUS, b, kBurst)) {
        return false;
    }
    // b[0] INT_STATUS, then accel xyz, temperature, gyro xyz, in the chip's axes
    io->value = b[0];
    for (int k = 0; k < 3; ++k) {
        io->accel[k] = be16(&b[1 + 2 * k]) * (kG / kAccelLsbPerG);
        io->gyro[k] = be16(&b[9 + 2 * k]) * (kDegToRad / kGyroLsbPerDps);
    }
    return true;
}

} // namespace

void mpu6050_do(uint8_t addr, st3m_imu_op_t op, st3m_imu_chip_t chip, st3m_imu_io_t *io)
{
    io->ok = false;
    io->value = 0;
    io->value2 = 0;
    for (int k = 0; k < 3; ++k) {
        io->accel[k] = 0.0f;
        io->gyro[k] = 0.0f;
    }
    switch (op) {
    case ST3M_IMU_OP_RESET:
        // restart the LPI2C peripheral too (begin() resets it and sets 100 kHz)
        Wire.begin();
        Wire.setClock(ST3M_I2C_HZ);
        io->ok = i2c_write_reg(addr, ST3M_MPU_REG_PWR_MGMT_1, ST3M_MPU_PWR_RESET);
        break;
    case ST3M_IMU_OP_WAKE:
        io->ok = i2c_write_reg(addr, ST3M_MPU_REG_PWR_MGMT_1, ST3M_MPU_PWR_RUN);
        break;
    case ST3M_IMU_OP_IDENTIFY:
        io->ok = i2c_read_regs(addr, ST3M_MPU_REG_WHO_AM_I, &io->value, 1);
        break;
    case ST3M_IMU_OP_CONFIGURE:
        io->ok = configure(addr, chip);
        break;
    case ST3M_IMU_OP_READ:
        io->ok = read_sample(addr, io);
        break;
    case ST3M_IMU_OP_CHECK:
        io->ok = i2c_read_regs(addr, ST3M_MPU_REG_PWR_MGMT_1, &io->value, 1) &&
                 i2c_read_regs(addr, ST3M_MPU_REG_INT_ENABLE, &io->value2, 1);
        break;
    case ST3M_IMU_OP_NONE:
    default:
        break;
    }
}
