// i2c.cpp: register access on the Teensy Wire bus (see i2c.h).
#include "i2c.h"

#include <Wire.h>

bool i2c_write_reg(uint8_t addr, uint8_t reg, uint8_t value)
{
    Wire.beginTransmission(addr);
    Wire.write(reg);
    Wire.write(value);
    return Wire.endTransmission() == 0;
}

bool i2c_read_regs(uint8_t addr, uint8_t reg, uint8_t *buf, uint8_t n)
{
    Wire.beginTransmission(addr);
    Wire.write(reg);
    if (Wire.endTransmission(false) != 0 || Wire.requestFrom(addr, n) != n) {
        return false;
    }
    for (uint8_t i = 0; i < n; ++i) {
        buf[i] = static_cast<uint8_t>(Wire.read());
    }
    return true;
}
