// mpu6050.h: register-level driver of the InvenSense MPU-6050 / MPU-6500 /
// MPU-9250 family on Wire. It only performs the I2C operation it is given;
// st3m_imu_health (the portable core) decides which one, when, and what the
// result means (back-off, stale data, re-initialisation, gyro calibration).
// Samples are in the chip's axes; the glue maps them to body FRD with the
// stored parameters (st3m_params_map_imu; README "IMU axis mapping").
#pragma once

#include <stdint.h>

#include "st3m_imu_health.h"

// Perform op on the part at addr and fill io (io->ok = the transaction
// completed). READ gives specific force (m/s^2) and angular rate (rad/s) in
// the chip's axes. CONFIGURE sets 1 kHz sampling, a 44 Hz low-pass filter (gyro and,
// on the MPU-6500 family, accelerometer), +-8 g, +-1000 deg/s and the DATA_RDY
// status bit, for the chip family given. NONE does nothing.
void mpu6050_do(uint8_t addr, st3m_imu_op_t op, st3m_imu_chip_t chip, st3m_imu_io_t *io);
