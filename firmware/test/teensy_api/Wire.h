// Wire.h (teensy_api): the TwoWire members of PaulStoffregen/Wire WireIMXRT.h
// (Teensy 4, LPI2C) that the glue uses on Wire (pins 18/19). Declarations only.
#pragma once

#include <stddef.h>
#include <stdint.h>

#include "Stream.h"

class TwoWire : public Stream {
public:
    void begin();
    void setClock(uint32_t frequency);
    void beginTransmission(uint8_t address);
    uint8_t endTransmission(uint8_t sendStop);
    uint8_t endTransmission(void) { return endTransmission(1); }
    uint8_t requestFrom(uint8_t address, uint8_t quantity, uint8_t sendStop);
    uint8_t requestFrom(uint8_t address, uint8_t quantity) { return requestFrom(address, quantity, (uint8_t)1); }
    virtual size_t write(uint8_t data);
    virtual size_t write(const uint8_t *data, size_t quantity);
    virtual int available(void);
    virtual int read(void);
    virtual int peek(void);
    using Print::write;
};

extern TwoWire Wire;
