// i2c.h: register access on the Teensy Wire bus, shared by the IMU and the height-sensor drivers.
#pragma once

#include <stdint.h>

// Write one register; true when the device acknowledged.
bool i2c_write_reg(uint8_t addr, uint8_t reg, uint8_t value);

// Read n consecutive registers from reg into buf (repeated start); true when all n arrived.
bool i2c_read_regs(uint8_t addr, uint8_t reg, uint8_t *buf, uint8_t n);
