// mpu6050.h: the one IMU driver of the glue (InvenSense MPU-6050 over I2C).
// Returns body-FRD values: see the axis mapping in firmware/README.md.
#pragma once

#include <stdint.h>

// Wake the part, 1 kHz sample rate, 44 Hz DLPF, +-8 g, +-1000 deg/s.
// Returns false if WHO_AM_I does not answer 0x68.
bool mpu6050_begin(uint8_t addr);

// One sample: specific force (m/s^2) and angular rate (rad/s), body FRD.
// Returns false on an I2C error (the core flags an IMU fault after 20 ms).
bool mpu6050_read(uint8_t addr, float accel_frd[3], float gyro_frd[3]);
