// HardwareSerial.h (teensy_api): the members of teensy4/HardwareSerial.h the glue
// uses on Serial1 (LPUART6, pins 0/1). Declarations only.
#pragma once

#include <stddef.h>
#include <stdint.h>

#include "Stream.h"

class HardwareSerial : public Stream {
public:
    void begin(uint32_t baud, uint16_t format = 0);
    virtual int available(void);
    virtual int peek(void);
    virtual size_t write(uint8_t c);
    virtual int read(void);
    int availableForWrite(void);
    // Extends the receive ring with caller-owned storage (Teensyduino >= 1.57;
    // older cores named it addStorageForRead).
    void addMemoryForRead(void *buffer, size_t length);
    using Print::write;
};

extern HardwareSerial Serial1;
